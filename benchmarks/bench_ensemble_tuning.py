"""Settings of the voting ensemble, within the paper's method, against the baselines.

Nordland summer -> winter, places 1000-1999, tolerance 1, ImagePreprocessor()
(8 x 8 patches), random_state 0 and 1. The variants change only parameters the paper
tunes or leaves open (members, neurons, vote range, the members' training and
code);
the library defaults are not changed by this script. 1-NN cosine is recomputed
for reference; the bagging baseline is in bench_accuracy.py.

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_ensemble_tuning.py
"""

import argparse
import tempfile

from joblib import Memory

from _common import (
    SPREAD_COLUMNS,
    NearestReferenceClassifier,
    evaluate,
    header,
    load_dataset,
    markdown_table,
    mean_std_rows,
)
from skdroso import DrosoNetClassifier, VotingDrosoEnsemble

#: name -> (ensemble parameters, member parameters)
VARIANTS = {
    # the 128-member fit first: the 64 members of the paper's setting then come
    # from the cache
    "128 x 192 neurons, r=0.5": ({"n_estimators": 128}, {}),
    "paper: 64 x 192 neurons, r=0.5": ({}, {}),
    "64 x 192, members 100 epochs (lr 0.01)": ({}, {"max_iter": 100}),
    "64 x 192, members sampling_ratio 0.05": ({}, {"sampling_ratio": 0.05}),
    "64 x 192, members float (quantize=False)": ({}, {"quantize": False}),
    "64 x 192, members L2 alpha=1e-4": ({}, {"alpha": 1e-4}),
    "64 x 192, members binarize_ratio 0.35": ({}, {"binarize_ratio": 0.35}),
}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--cache", default=None,
                        help="joblib cache folder of member fits (default: a temporary one)")
    args = parser.parse_args()
    print(header())
    data = load_dataset("nordland")
    keys = ("recall_at_1", "pr_auc_matches", "pr_auc_queries", "fit_s")
    rows = [{"method": "1-NN cosine", **mean_std_rows([evaluate(
        NearestReferenceClassifier(), *data)[0]], keys)}]
    with tempfile.TemporaryDirectory(prefix="skdroso-tuning-") as tmp:
        memory = Memory(args.cache or tmp, verbose=0)
        for name, (params, member) in VARIANTS.items():
            runs = []
            for seed in range(args.seeds):
                model = VotingDrosoEnsemble(
                    estimator=DrosoNetClassifier(**member), n_jobs=2, random_state=seed,
                    memory=memory, **params)
                runs.append(evaluate(model, *data)[0])
                print(f"  {name}, seed {seed}: recall@1 {runs[-1]['recall_at_1']:.3f}, "
                      f"PR-AUC {runs[-1]['pr_auc_matches']:.3f} / "
                      f"{runs[-1]['pr_auc_queries']:.3f}, fit {runs[-1]['fit_s']:.0f} s",
                      flush=True)
            rows.append({"method": name, **mean_std_rows(runs, keys)})
    print(f"\n### Ensemble variants, Nordland summer -> winter, places 1000-1999, "
          f"tolerance 1; mean ± std over random_state 0..{args.seeds - 1}\n")
    print(markdown_table(rows, [
        ("method", "method", ""),
        *SPREAD_COLUMNS,
        ("fit_s", "fit (s, mean; cached members are free)", ".0f"),
    ]))


if __name__ == "__main__":
    main()
