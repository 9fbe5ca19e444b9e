"""What patch normalisation does: recall@1 and PR-AUC with and without it.

Nordland summer -> winter (places 1000-1999, tolerance 1) and Corridor
(tolerance 2), for 1-NN on the preprocessed pixels and for the 64-member
voting ensemble (random_state 0), with ``ImagePreprocessor(patch_normalization=P)``
for P in None (raw scaled pixels), 4, 8 (the default) and 16.

Run from the repository root::

    python benchmarks/bench_preprocessing.py
"""

import argparse

from _common import DATASETS, NearestReferenceClassifier, evaluate, header, load_dataset
from _common import markdown_table
from skdroso import VotingDrosoEnsemble


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-estimators", type=int, default=64)
    parser.add_argument("--n-jobs", type=int, default=2)
    args = parser.parse_args(argv)
    print(header())
    for name in DATASETS:
        rows = []
        for patch in (None, 4, 8, 16):
            X_ref, y_ref, X_q, y_q, tolerance = load_dataset(name, patch_normalization=patch)
            models = {
                "1-NN (cosine)": NearestReferenceClassifier(),
                f"voting ({args.n_estimators})": VotingDrosoEnsemble(
                    n_estimators=args.n_estimators, n_jobs=args.n_jobs, random_state=0
                ),
            }
            for method, model in models.items():
                row, _, _ = evaluate(model, X_ref, y_ref, X_q, y_q, tolerance)
                rows.append({"patch": "none" if patch is None else f"{patch}x{patch}",
                             "method": method, **row})
        print(f"\n### {DATASETS[name]['title']} (tolerance {tolerance})\n")
        print(markdown_table(rows, [
            ("patch", "patch normalisation", ""),
            ("method", "method", ""),
            ("recall_at_1", "recall@1", ".3f"),
            ("pr_auc_matches", "PR-AUC (matches)", ".3f"),
            ("pr_auc_queries", "PR-AUC (queries)", ".3f"),
        ]))


if __name__ == "__main__":
    main()
