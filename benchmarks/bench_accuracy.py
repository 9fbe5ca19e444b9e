"""Accuracy table of the paper's Results section, with two scikit-learn baselines.

Nordland summer -> winter (places 1000-1999, tolerance 1) and Corridor
ref -> query (111 places, tolerance 2). Every method sees the same rows:
``ImagePreprocessor()`` (64 x 32 grey, 8 x 8 patch normalisation). PR-AUC in
both recall conventions and recall@1; mean ± std over random states 0-4 (the
deterministic 1-NN runs once). Writes ``docs/images/pr_<dataset>.png`` (PR
curves, recall convention "matches", random_state 0).

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_accuracy.py

Options: ``--seeds N`` (default 5), ``--datasets nordland corridor``,
``--methods flynet drosonet voting bagging 1nn``, ``--bagging-members N`` (16).
"""

import argparse
import time
import warnings
from pathlib import Path

from _common import (
    DATASETS,
    SPREAD_COLUMNS,
    NearestReferenceClassifier,
    evaluate,
    header,
    load_dataset,
    markdown_table,
    mean_std_rows,
)
from skdroso import DrosoNetClassifier, FlyNetClassifier, VotingDrosoEnsemble
from skdroso._bench import bagging_peer

IMAGES = Path(__file__).resolve().parents[1] / "docs" / "images"

#: Members of the scikit-learn bagging baseline; see ``bagging`` for why not 64.
BAGGING_MEMBERS = 16
METHODS = ("flynet", "drosonet", "voting", "bagging", "1nn")


def bagging(random_state, n_members=BAGGING_MEMBERS):
    """:func:`skdroso._bench.bagging_peer` with two jobs (its docstring says why ``max_iter=10``).

    16 members, not 64, kept the five seeds within the time budget of this
    machine while it was loaded (about 5 s per member); ``--bagging-members
    64`` runs the full-size baseline.
    """
    return bagging_peer(n_estimators=n_members, random_state=random_state, n_jobs=2)


def methods(random_state, selected=METHODS, bagging_members=BAGGING_MEMBERS):
    """Unfitted models keyed by display name; the 1-NN only for random_state 0."""
    models = {
        "flynet": ("FlyNet", lambda: FlyNetClassifier(random_state=random_state)),
        "drosonet": ("DrosoNet", lambda: DrosoNetClassifier(random_state=random_state)),
        "voting": ("Voting (64, r=0.5)", lambda: VotingDrosoEnsemble(
            n_estimators=64, vote_range=0.5, n_jobs=2, random_state=random_state
        )),
        "bagging": (f"Bagging SRP+LogReg ({bagging_members})",
                    lambda: bagging(random_state, bagging_members)),
        "1nn": ("1-NN cosine", NearestReferenceClassifier),
    }
    return {
        name: make() for key, (name, make) in models.items()
        if key in selected and (key != "1nn" or random_state == 0)
    }


def plot_curves(y_q, curves, tolerance, title, path):
    from matplotlib.figure import Figure

    from skdroso.metrics import SequentialPRDisplay

    figure = Figure(figsize=(6.4, 4.8))
    ax = figure.subplots()
    for name, (y_pred, confidence) in curves.items():
        SequentialPRDisplay.from_predictions(
            y_q, y_pred, confidence, tolerance=tolerance, recall="matches", name=name,
            ax=ax,
        )
    ax.legend(loc="upper right", fontsize="small")
    ax.set_title(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110, bbox_inches="tight")


def run(name, n_seeds, selected, bagging_members):
    X_ref, y_ref, X_q, y_q, tolerance = load_dataset(name)
    runs, curves = {}, {}
    for seed in range(n_seeds):
        for method, model in methods(seed, selected, bagging_members).items():
            start = time.perf_counter()
            row, y_pred, confidence = evaluate(model, X_ref, y_ref, X_q, y_q, tolerance)
            print(
                f"  {name} seed {seed} {method}: recall@1 {row['recall_at_1']:.3f}, "
                f"PR-AUC {row['pr_auc_matches']:.3f} / {row['pr_auc_queries']:.3f}, "
                f"fit {row['fit_s']:.1f} s, total {time.perf_counter() - start:.1f} s",
                flush=True,
            )
            runs.setdefault(method, []).append(row)
            if seed == 0:
                curves[method] = (y_pred, confidence)
    keys = ("recall_at_1", "pr_auc_matches", "pr_auc_queries", "fit_s")
    rows = [{"method": m, **mean_std_rows(r, keys)} for m, r in runs.items()]
    spec = DATASETS[name]
    path = IMAGES / f"pr_{name}.png"
    if set(selected) == set(METHODS):  # a subset must not overwrite the figure
        plot_curves(y_q, curves, tolerance, f"{spec['title']}, tolerance {tolerance}",
                    path)
    print(f"\n### {spec['title']} (tolerance {tolerance}, {len(y_ref)} places,"
          f" {len(y_q)} queries)\n")
    print(markdown_table(rows, [
        ("method", "method", ""),
        *SPREAD_COLUMNS,
        ("fit_s", "fit (s, mean)", ".1f"),
        ("n_runs", "runs", "d"),
    ]))
    if set(selected) == set(METHODS):
        print(f"\nPR curves (recall 'matches', random_state 0): {path}\n", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--datasets", nargs="+", default=list(DATASETS),
                        choices=list(DATASETS))
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    parser.add_argument("--bagging-members", type=int, default=BAGGING_MEMBERS)
    args = parser.parse_args()
    # lbfgs stopped early on purpose, and 1000 classes of one sample each
    warnings.filterwarnings("ignore", module="sklearn")
    print(header())
    print(
        "\nSame rows for every method: ImagePreprocessor() (64x32 grey, 8x8 patch "
        "normalisation). PR-AUC: area under the sequential PR curve; 'matches' = "
        "VPR-Bench / paper convention (recall over correct matches), 'queries' = recall "
        "over all queries. Mean ± std (population) over random_state 0.."
        f"{args.seeds - 1}; 1-NN is deterministic (one run).\n"
    )
    for name in args.datasets:
        run(name, args.seeds, args.methods, args.bagging_members)


if __name__ == "__main__":
    main()
