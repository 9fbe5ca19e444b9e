"""Growing a map with partial_fit against fitting all places at once.

Nordland summer -> winter, places 1000-1999, tolerance 1: DrosoNet and the
voting ensemble fitted on all 1000 places (the reference), and fitted on the
first 500 places then grown with ``partial_fit`` by the other 500 in one step,
or in 10 steps of 50, for each of ``--seeds`` (``random_state``). Recall@1 and
PR-AUC (recall convention "matches") of the grown models on all 1000 winter
queries, as fractions of the full fit's of the same seed; the time of the
growth alone (the first fit of 500 excluded) against the full fit's time of
the same seed, in the same run (each the median of ``--repeats``); the share
of the first 500 places' queries matched to one of the other 500 and the
other way (the join between old and new places); and the size of the
``skdroso.io`` file. The first table gives the median over the seeds of each
column (ratios: the median of the per-seed ratios), the second the per-seed
values. The last table times single growth steps of 50 to 500 places from the
500-place model of the first seed, to see how the cost scales with the places
added.

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_growing.py
"""

import argparse
import copy
import os
import tempfile
import time

import numpy as np
from sklearn.base import clone

from _common import evaluate, header, load_dataset, markdown_table
from skdroso import DrosoNetClassifier, VotingDrosoEnsemble
from skdroso import io as model_io

FIRST = 500
STEP_SIZES = (50, 100, 250, 500)


def _file_size(model):
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "model.skdroso")
        model_io.save(model, path)
        return os.path.getsize(path)


def _timed(call):
    start = time.perf_counter()
    call()
    return time.perf_counter() - start


def _grow(model, X, y, steps):
    """Fit ``model`` on the first ``FIRST`` places, then grow it in ``steps`` steps.

    Returns the grown model and the seconds of the growth calls only.
    """
    model.fit(X[:FIRST], y[:FIRST])
    bounds = np.linspace(FIRST, len(X), steps + 1).astype(int)
    seconds = sum(
        _timed(lambda lo=lo, hi=hi: model.partial_fit(X[lo:hi], y[lo:hi]))
        for lo, hi in zip(bounds[:-1], bounds[1:])
    )
    return model, seconds


def _accuracy(model, X_q, y_q, tolerance, first_new):
    """Recall@1 and PR-AUC, and how many queries cross the join between old and new places."""
    row, y_pred, _ = evaluate(model, None, None, X_q, y_q, tolerance, fit=False)
    old = y_q < first_new
    row["old_to_new"] = float(np.mean(y_pred[old] >= first_new))
    row["new_to_old"] = float(np.mean(y_pred[~old] < first_new))
    return row


def _median_of(repeats, run):
    """``run()`` ``repeats`` times: the last result and the median of the seconds it returns."""
    results = [run() for _ in range(repeats)]
    return results[-1][0], float(np.median([seconds for _, seconds in results]))


def compare(name, base, data, repeats):
    """The full fit and both growths of one seed: one row each, ratios to the full fit."""
    X, y, X_q, y_q, tolerance = data

    def fit_all():
        model = clone(base)
        return model, _timed(lambda: model.fit(X, y))

    full, full_s = _median_of(repeats, fit_all)
    reference = _accuracy(full, X_q, y_q, tolerance, y[FIRST])
    seed = base.random_state
    rows = [{
        "model": name, "seed": seed, "how": f"fit on all {len(X)} places", **reference,
        "recall_ratio": 1.0, "pr_ratio": 1.0, "seconds": full_s, "time_ratio": 1.0,
        "size_kb": _file_size(full) / 1000,
    }]
    for steps in (1, 10):
        grown, seconds = _median_of(repeats, lambda steps=steps: _grow(clone(base), X, y, steps))
        accuracy = _accuracy(grown, X_q, y_q, tolerance, y[FIRST])
        added = len(X) - FIRST
        rows.append({
            "model": name, "seed": seed,
            "how": f"fit {FIRST}, grown by {added}"
            + (f" in {steps} steps of {added // steps}" if steps > 1 else ""),
            **accuracy,
            "recall_ratio": accuracy["recall_at_1"] / reference["recall_at_1"],
            "pr_ratio": accuracy["pr_auc_matches"] / reference["pr_auc_matches"],
            "seconds": seconds, "time_ratio": seconds / full_s,
            "size_kb": _file_size(grown) / 1000,
        })
        print(f"  {name}, seed {seed}: {rows[-1]['how']}: recall@1 {accuracy['recall_at_1']:.3f}"
              f" ({rows[-1]['recall_ratio']:.2f} of the full fit's), PR-AUC"
              f" {rows[-1]['pr_ratio']:.2f} of the full fit's, growth {seconds:.2f} s", flush=True)
    return rows, full_s


def step_times(name, base, data, repeats, full_s):
    """Seconds of one growth step of each of ``STEP_SIZES`` places from the first model."""
    X, y = data[:2]
    start = clone(base).fit(X[:FIRST], y[:FIRST])
    rows = []
    for size in STEP_SIZES:
        times = []
        for _ in range(repeats):
            model = copy.deepcopy(start)
            rows_new = slice(FIRST, FIRST + size)
            times.append(_timed(lambda: model.partial_fit(X[rows_new], y[rows_new])))
        seconds = float(np.median(times))
        rows.append({"model": name, "added": size, "seconds": seconds,
                     "ms_per_place": 1000 * seconds / size, "time_ratio": seconds / full_s})
    return rows


_MEDIAN_KEYS = ("recall_at_1", "recall_ratio", "pr_auc_matches", "pr_ratio", "seconds",
                "time_ratio", "size_kb", "old_to_new", "new_to_old")


def median_rows(rows):
    """One row per (model, how): the median over the seeds of every number."""
    groups = {}
    for row in rows:
        groups.setdefault((row["model"], row["how"]), []).append(row)
    return [
        {"model": model, "how": how, "seeds": len(group),
         **{key: float(np.median([row[key] for row in group])) for key in _MEDIAN_KEYS}}
        for (model, how), group in groups.items()
    ]


_COLUMNS = [
    ("recall_at_1", "recall@1", ".3f"),
    ("recall_ratio", "/ full", ".2f"),
    ("pr_auc_matches", "PR-AUC", ".3f"),
    ("pr_ratio", "/ full", ".2f"),
    ("seconds", "time (s)", ".2f"),
    ("time_ratio", "/ full fit", ".2f"),
    ("size_kb", "file (kB)", ".1f"),
    ("old_to_new", "old q. -> new", ".2f"),
    ("new_to_old", "new q. -> old", ".2f"),
]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-estimators", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=1,
                        help="timings of each fit and growth per seed; medians are reported")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2],
                        help="random_state of each run; the first table gives medians")
    args = parser.parse_args()
    print(header())
    data = load_dataset("nordland")
    models = {
        "DrosoNet": lambda seed: DrosoNetClassifier(random_state=seed),
        f"Voting ({args.n_estimators})": lambda seed: VotingDrosoEnsemble(
            n_estimators=args.n_estimators, random_state=seed
        ),
    }
    rows, step_rows = [], []
    for name, make in models.items():
        for seed in args.seeds:
            more, full_s = compare(name, make(seed), data, args.repeats)
            rows += more
            if seed == args.seeds[0]:
                step_rows += step_times(name, make(seed), data, args.repeats, full_s)
    seeds = ", ".join(map(str, args.seeds))
    print(f"\n### Nordland summer -> winter, places 1000-1999, tolerance 1: median over"
          f" random_state {seeds}; time: median of {args.repeats} per seed, growth calls"
          " only, one job\n")
    print(markdown_table(median_rows(rows), [("model", "model", ""), ("how", "how", "")]
                         + _COLUMNS))
    print("\n### Each seed\n")
    print(markdown_table(rows, [("model", "model", ""), ("seed", "seed", "d"),
                                ("how", "how", "")] + _COLUMNS))
    print(f"\n### One growth step from the {FIRST}-place model (random_state"
          f" {args.seeds[0]})\n")
    print(markdown_table(step_rows, [
        ("model", "model", ""),
        ("added", "places added", "d"),
        ("seconds", "time (s)", ".3f"),
        ("ms_per_place", "ms per place", ".2f"),
        ("time_ratio", "/ full fit", ".3f"),
    ]))


if __name__ == "__main__":
    main()
