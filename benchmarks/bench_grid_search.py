"""Cost of tuning the ensemble: a 4 x 3 grid with GridSearchCV against one 64-member fit.

With ``memory=`` the ensemble caches member fits keyed by the member's
parameters, its seed and one hash of the data, and member ``k`` does not depend
on ``n_estimators``: a grid over ``vote_range`` x ``n_estimators`` (16, 32, 64)
trains the 64 members once. Random rows of 2048 pixels stand in for images
(timing does not depend on the pixel values); the query is a noisy copy.

Run from the repository root::

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_grid_search.py
"""

import argparse
import tempfile
import time

import joblib
import numpy as np
from sklearn.model_selection import GridSearchCV

from _common import header, markdown_table
from skdroso import VotingDrosoEnsemble
from skdroso.metrics import make_sequential_pr_scorer
from skdroso.model_selection import TraversalSplit


def _one_run(X_ref, places, X, y, n_jobs):
    """Seconds of one 64-member fit and of the grid search, measured back to back."""
    start = time.perf_counter()
    VotingDrosoEnsemble(n_estimators=64, n_jobs=n_jobs, random_state=0).fit(X_ref, places)
    one_fit = time.perf_counter() - start

    grid = {"vote_range": [0, 3, 0.1, 0.5], "n_estimators": [16, 32, 64]}
    with tempfile.TemporaryDirectory() as cache:
        ensemble = VotingDrosoEnsemble(
            n_jobs=n_jobs, random_state=0, memory=joblib.Memory(cache, verbose=0)
        )
        search = GridSearchCV(
            ensemble,
            grid,
            cv=TraversalSplit(n_reference=len(X_ref)),
            scoring=make_sequential_pr_scorer(tolerance=1),
            refit=False,
        )
        start = time.perf_counter()
        search.fit(X, y)
        grid_time = time.perf_counter() - start
    return one_fit, grid_time, search.best_params_


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-places", type=int, default=1000)
    parser.add_argument("--n-pixels", type=int, default=2048)
    parser.add_argument("--n-jobs", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3,
                        help="fit and grid pairs; medians are reported")
    args = parser.parse_args(argv)

    rng = np.random.RandomState(0)
    X_ref = rng.rand(args.n_places, args.n_pixels).astype(np.float32)
    X_query = (X_ref + 0.3 * rng.rand(*X_ref.shape)).astype(np.float32)
    places = np.arange(args.n_places)
    X = np.vstack([X_ref, X_query])
    y = np.concatenate([places, places])

    runs = []
    for repeat in range(args.repeats):
        runs.append(_one_run(X_ref, places, X, y, args.n_jobs))
        print(f"  repeat {repeat}: one fit {runs[-1][0]:.1f} s, grid {runs[-1][1]:.1f} s,"
              f" ratio {runs[-1][1] / runs[-1][0]:.2f}", flush=True)
    one_fit = float(np.median([r[0] for r in runs]))
    grid_time = float(np.median([r[1] for r in runs]))
    ratio = float(np.median([r[1] / r[0] for r in runs]))
    best_params = runs[-1][2]

    print(header())
    print()
    print(
        markdown_table(
            [
                {"what": "one fit, 64 members", "seconds": one_fit, "ratio": 1.0},
                {
                    "what": "GridSearchCV, 4 vote ranges x (16, 32, 64) members",
                    "seconds": grid_time,
                    "ratio": ratio,
                },
            ],
            [("what", "what", ""), ("seconds", "seconds", ".1f"), ("ratio", "x one fit", ".2f")],
        )
    )
    print(f"\n{args.n_places} places x {args.n_pixels} pixels, n_jobs={args.n_jobs};"
          f" medians of {args.repeats} repeats (x one fit: median of the repeats' ratios,"
          f" each fit and grid measured back to back); best: {best_params}")


if __name__ == "__main__":
    main()
