"""This version's prediction against an earlier commit's, interleaved in one process.

On a shared machine two separate runs a minute apart can differ by a factor
of two; this script loads both versions in one process and alternates them
call by call, so that both see the same load. The earlier version is a copy
of its package renamed ``skdroso_old`` (its extension built in place)::

    git archive f7ec8f0 skdroso | tar -x -C /tmp/before
    mv /tmp/before/skdroso /tmp/before/skdroso_old
    grep -rl skdroso --include=*.py /tmp/before/skdroso_old | xargs sed -i -E \\
        's/\\bfrom skdroso([. ])/from skdroso_old\\1/g; s/\\bimport skdroso\\b/import skdroso_old/g;
         s/"skdroso\\._/"skdroso_old._/g'
    gcc -O3 -fPIC -shared -ffp-contract=off $(python3-config --includes) \\
        /tmp/before/skdroso_old/_core/_ckernels.c \\
        -o /tmp/before/skdroso_old/_core/_ckernels$(python3-config --extension-suffix)
    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_before_after.py \\
        --before /tmp/before [--block 100]

Both fit the same 64-member ensemble on 1000 random rows of 2048 pixels (as
``bench_resources.py``); the script checks that they predict the same places
and decision scores to the bit, then times ``predict`` on single frames
(``n_jobs=1``, and ``n_jobs=2`` for this version: the frame shared by two
threads), on chunks of 128 rows (``n_jobs=1``) and on all 1000 rows
(``n_jobs=2``), the two versions alternating (single frames ``--block`` at
a time). Medians, the best of each,
and the median of the per-pair ratios (before / after).
"""

import argparse
import copy
import importlib
import os
import sys
import time

import numpy as np
from threadpoolctl import threadpool_limits

from _common import header, markdown_table
from skdroso import VotingDrosoEnsemble


def _fitted(cls, X, n_estimators):
    return cls(n_estimators=n_estimators, random_state=0, n_jobs=2).fit(X, np.arange(len(X)))


def clone_fitted(model, n_jobs):
    """A copy of a fitted model that predicts with ``n_jobs``."""
    return copy.deepcopy(model).set_params(n_jobs=n_jobs)


def _paired(calls, n, block=1):
    """Seconds of each call, ``n`` calls each, the calls alternating.

    Each call runs ``block`` times in a row before the other takes its turn
    (1: call by call), the order of the two reversed every turn; both see
    the same arguments (``i``) in the same order, so that ``times[0][j]``
    and ``times[1][j]`` pair.
    """
    times = [[] for _ in calls]
    for turn in range(-(-n // block)):
        order = range(len(calls)) if turn % 2 == 0 else range(len(calls) - 1, -1, -1)
        for k in order:
            for i in range(turn * block, min(n, (turn + 1) * block)):
                start = time.perf_counter()
                calls[k](i)
                times[k].append(time.perf_counter() - start)
    return [np.array(t) for t in times]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", required=True, help="folder holding the package skdroso_old")
    parser.add_argument("--n-places", type=int, default=1000)
    parser.add_argument("--n-pixels", type=int, default=2048)
    parser.add_argument("--n-estimators", type=int, default=64)
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--chunks", type=int, default=20)
    parser.add_argument("--batches", type=int, default=7)
    parser.add_argument(
        "--block", type=int, default=1,
        help="single frames: each version predicts this many in a row before the other"
        " (1: call by call, each call after the other version's, whose model evicts part of"
        " this one's from the caches; 100: each model warm, as on a robot)",
    )
    args = parser.parse_args()
    sys.path.insert(0, args.before)
    old = importlib.import_module("skdroso_old")

    rng = np.random.default_rng(0)
    X = rng.random((args.n_places, args.n_pixels), dtype=np.float32)
    Xq = X + np.float32(0.05) * rng.standard_normal(X.shape, dtype=np.float32)
    before = _fitted(old.VotingDrosoEnsemble, X, args.n_estimators)
    after = _fitted(VotingDrosoEnsemble, X, args.n_estimators)
    np.testing.assert_array_equal(after.predict(Xq), before.predict(Xq))
    np.testing.assert_array_equal(after.decision_function(Xq[:300]),
                                  before.decision_function(Xq[:300]))
    for i in range(5):  # frame by frame too
        np.testing.assert_array_equal(after.decision_function(Xq[i:i + 1]),
                                      before.decision_function(Xq[i:i + 1]))
    loads = [os.getloadavg()[0]]

    def predictor(model, n_jobs, rows):
        model = clone_fitted(model, n_jobs)  # set once, outside the timed calls
        return lambda i: model.predict(rows(i))

    frame = lambda i: Xq[i % len(Xq):][:1]  # noqa: E731
    chunk = lambda i: Xq[(128 * i) % (len(Xq) - 127):][:128]  # noqa: E731
    every = lambda i: Xq  # noqa: E731
    cases = [
        ("one frame, n_jobs=1", 1, [predictor(before, 1, frame), predictor(after, 1, frame)],
         args.frames, args.block),
        ("one frame, n_jobs=2", 1, [predictor(before, 2, frame), predictor(after, 2, frame)],
         args.frames, args.block),
        ("chunk of 128, n_jobs=1", 128,
         [predictor(before, 1, chunk), predictor(after, 1, chunk)], args.chunks, 1),
        (f"{args.n_places} rows, n_jobs=2", args.n_places,
         [predictor(before, 2, every), predictor(after, 2, every)], args.batches, 1),
    ]
    rows = []
    with threadpool_limits(limits=1, user_api="blas"):
        for label, n_rows, calls, n, block in cases:
            for call in calls:
                call(0)  # caches built, threads started
            slow, fast = _paired(calls, n, block)
            loads.append(os.getloadavg()[0])
            rows.append({
                "case": label,
                "before": 1e3 * np.median(slow) / n_rows, "after": 1e3 * np.median(fast) / n_rows,
                "before_best": 1e3 * slow.min() / n_rows, "after_best": 1e3 * fast.min() / n_rows,
                "ratio": float(np.median(slow / fast)),
                "fps": n_rows / np.median(fast), "fps_best": n_rows / fast.min(),
            })
    print(header())
    print(
        f"\n{args.n_estimators} members, {args.n_places} places, {args.n_pixels} pixels; "
        f"before: {os.path.dirname(old.__file__)}; ms per frame, medians of {args.frames} "
        f"frames, {args.chunks} chunks, {args.batches} batches, the versions alternating"
        + (f" (frames {args.block} at a time)" if args.block > 1 else "") + "; "
        "best: the fastest call; ratio: median of before / after over the pairs; the same "
        "places and decision scores checked; load "
        + " -> ".join(f"{v:.1f}" for v in loads) + ".\n"
    )
    print(markdown_table(rows, [
        ("case", "case", ""), ("before", "before (ms)", ".3f"), ("after", "after (ms)", ".3f"),
        ("ratio", "before / after", ".2f"), ("before_best", "before, best", ".3f"),
        ("after_best", "after, best", ".3f"), ("fps", "after FPS", ".0f"),
        ("fps_best", "after FPS, best", ".0f"),
    ]))


if __name__ == "__main__":
    main()
