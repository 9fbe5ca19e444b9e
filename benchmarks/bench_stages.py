"""Where the ensemble's prediction time goes, with and without the compiled kernels.

Fits a 64-member ensemble on 1000 random rows of 2048 pixels (as
``bench_resources.py``) and times each stage of its stacked prediction, one
frame at a time and in chunks of 128 queries (the chunk the ensemble's threads
share), once with the compiled kernels of ``skdroso._core._ckernels`` and once with
the numpy and scipy implementations they replace. Both paths give the same
bits (checked here too); the ratio column is numpy time / kernel time,
measured in the same run. The stages run one after the other on one thread
(the logits of every member at once); the rows "as predict" time
``FlyStack.vote``, the path of ``predict``: the logits a few members at a
time, each part normalised and voted while in cache, and with two threads
(one frame: half the members each; a chunk: half the rows each). Medians
over the frames (or chunks).

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_stages.py
"""

import argparse
import os
import time

import numpy as np
from threadpoolctl import threadpool_limits

from _common import header, markdown_table
from skdroso import VotingDrosoEnsemble
from skdroso._core import kernels
from skdroso._core.encoding import binarize_top, project
from skdroso._core.kernels import softmax_vote
from skdroso._core.stack import FlyStack

# compiled, the logits kernel scales and shifts in its pass, and the softmax's
# normalisation runs inside the vote's pass: those stages are timed together
STAGES = ("projection", "binarisation", "logits, scale and bias", "softmax and vote")
AS_PREDICT = {1: "as predict, one thread", 2: "as predict, two threads"}


def _stage_times(stack, X, r, n_rows, repeats):
    """Median seconds per query of each stage over ``repeats`` calls of ``n_rows`` rows."""
    times = {stage: [] for stage in (*STAGES, *AS_PREDICT.values())}
    times["total"] = []
    outputs = []
    for i in range(repeats):
        x = X[(i * n_rows) % len(X):][:n_rows]
        start = t = time.perf_counter()

        def lap(stage):
            nonlocal t
            now = time.perf_counter()
            times[stage].append((now - t) / len(x))
            t = now

        F = project(x, stack._projection)
        lap("projection")
        O = binarize_top(F.reshape(-1, stack.n_neurons), stack.n_active)
        codes = O.reshape(len(x), stack.n_members, stack.n_neurons)
        lap("binarisation")
        acc = stack.logits_of_codes(codes)
        lap("logits, scale and bias")
        f = softmax_vote(acc, r)
        lap("softmax and vote")
        times["total"].append((time.perf_counter() - start) / len(x))
        for n_threads in (1, 2):
            t = time.perf_counter()
            voted = stack.vote(x, r, n_threads=n_threads)
            lap(AS_PREDICT[n_threads])
            if i < 3:
                outputs.append(voted)
        if i < 3:
            outputs.append(f)
    medians = {stage: float(np.median(v)) for stage, v in times.items()}
    best = {stage: float(np.min(v)) for stage, v in times.items()}
    return medians, outputs, best


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-places", type=int, default=1000)
    parser.add_argument("--n-pixels", type=int, default=2048)
    parser.add_argument("--n-estimators", type=int, default=64)
    parser.add_argument("--frames", type=int, default=200, help="single frames timed")
    parser.add_argument("--chunks", type=int, default=15, help="chunks of 128 timed")
    args = parser.parse_args(argv)
    if not kernels.available():
        raise SystemExit("skdroso._core._ckernels is not built: nothing to compare with.")

    rng = np.random.default_rng(0)
    X = rng.random((args.n_places, args.n_pixels), dtype=np.float32)
    X_query = X + np.float32(0.05) * rng.standard_normal(X.shape, dtype=np.float32)
    ensemble = VotingDrosoEnsemble(
        n_estimators=args.n_estimators, random_state=0, n_jobs=2
    ).fit(X, np.arange(args.n_places))
    r = ensemble.vote_range_

    rows = []
    with threadpool_limits(limits=1, user_api="blas"):
        for label, n_rows, repeats in (("one frame", 1, args.frames),
                                       ("chunk of 128", 128, args.chunks)):
            measured = {}
            for compiled, backend in ((True, "auto"), (False, "numpy")):
                with kernels.backend(backend):
                    stack = FlyStack.from_classifiers(ensemble.estimators_)
                    measured[compiled] = _stage_times(stack, X_query, r, n_rows, repeats)
                del stack
            for a, b in zip(measured[True][1], measured[False][1]):
                np.testing.assert_array_equal(a, b)  # the same bits on both paths
            for stage in (*STAGES, "total", *AS_PREDICT.values()):
                fast, slow = measured[True][0][stage], measured[False][0][stage]
                rows.append({
                    "rows": label, "stage": stage, "kernels": 1e3 * fast,
                    "best": 1e3 * measured[True][2][stage],
                    "numpy": 1e3 * slow, "ratio": slow / fast,
                })

    print(header())
    print(
        f"\n{args.n_estimators} members, {args.n_places} places, {args.n_pixels} pixels;"
        f" vote range {r}; ms per query, medians of {args.frames} frames and"
        f" {args.chunks} chunks (best: the fastest of them, what the code does when it has a"
        " core to itself); one thread but the last row of each. 'numpy': the numpy and"
        " scipy path"
        f" (vote in blocks of {kernels._MEMBER_BLOCK} members); the bits of both paths, and"
        f" of the rows as predict, are checked equal; load {os.getloadavg()[0]:.1f} at the"
        " end.\n"
    )
    print(markdown_table(rows, [
        ("rows", "rows", ""), ("stage", "stage", ""), ("kernels", "kernels (ms)", ".3f"),
        ("best", "kernels, best (ms)", ".3f"),
        ("numpy", "numpy, scipy (ms)", ".3f"), ("ratio", "numpy / kernels", ".1f"),
    ]))


if __name__ == "__main__":
    main()
