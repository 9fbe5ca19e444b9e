"""numpy's float32 exp against the extension's copy of it: every bit, and the time.

The softmax kernels run their exp in the same pass as the shift and the sums
(``kernels.exp_variant``: the copy of numpy's own loop, or libm's ``expf``,
whichever gives ``np.exp``'s bits here). This script checks that claim on
every float32 (``--all``: all 2**32 bit patterns, about 30 s; by default
every ``--every``-th block of 2**24 of them), then times ``np.exp`` and the
compiled copy on arrays that stay in L1, in L2 and in memory (medians of
``--repeats``, the copy's time subtracted), and the two softmax kernels of
prediction on a chunk's logits with numpy's exp between passes against the
compiled exp inside them::

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_exp.py --all
"""

import argparse
import os
import time

import numpy as np

from _common import header, markdown_table
from skdroso._core import kernels

BLOCK = 1 << 24


def _mismatches(variant, every):
    """Bit patterns whose compiled exp differs from ``np.exp``, over the blocks checked."""
    checked = bad = 0
    with np.errstate(all="ignore"):
        for start in range(0, 1 << 32, BLOCK * every):
            x = np.arange(start, start + BLOCK, dtype=np.uint64).astype(np.uint32).view(np.float32)
            got = x.copy()
            kernels._ckernels.exp_rows(got, 1, got.size, variant)
            bad += int((got.view(np.uint32) != np.exp(x).view(np.uint32)).sum())
            checked += x.size
    return checked, bad


def _median_ns(run, reset, n, repeats):
    """Median ns per value of ``run`` after ``reset``, ``reset``'s own time subtracted."""
    calls = max(3, (1 << 23) // n)
    both, alone = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            reset()
            run()
        both.append(time.perf_counter() - start)
        start = time.perf_counter()
        for _ in range(calls):
            reset()
        alone.append(time.perf_counter() - start)
    return 1e9 * (np.median(both) - np.median(alone)) / calls / n


def _exp_rows(sizes, variant, repeats):
    rng = np.random.default_rng(0)
    rows = []
    for where, n in sizes:
        base = -20 * rng.random(n, dtype=np.float32)
        x = base.copy()

        def reset():
            x[:] = base

        numpy_ns = _median_ns(lambda: np.exp(x, out=x), reset, n, repeats)
        ours_ns = _median_ns(lambda: kernels._ckernels.exp_rows(x, 1, n, variant), reset, n,
                             repeats)
        rows.append({"case": f"exp of {n} values ({where})", "numpy": numpy_ns,
                     "ours": ours_ns, "ratio": numpy_ns / ours_ns})
    return rows


def _softmax_rows(variant, repeats, n_members=64, n_queries=128, n_places=1000):
    rng = np.random.default_rng(1)
    logits = (3 * rng.standard_normal((n_members, n_queries, n_places))).astype(np.float32)
    rows = []
    cases = [
        ("softmax and vote, 64 x 128 x 1000", lambda: kernels.softmax_vote(x, 4)),
        ("softmax of rows, 64 x 128 x 1000", lambda: kernels.softmax_rows(x)),
    ]
    for name, run in cases:
        x = logits.copy()

        def reset():
            x[:] = logits

        timed = {}
        for label, found in (("numpy", 0), ("ours", variant)):
            saved = list(kernels._exp_found)
            kernels._exp_found[:] = [found]
            try:
                ns = _median_ns(run, reset, logits.size, repeats)
                timed[label] = ns * n_members * n_places / 1e3
            finally:
                kernels._exp_found[:] = saved
        rows.append({"case": name + " (us a query)", **timed,
                     "ratio": timed["numpy"] / timed["ours"]})
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--all", action="store_true", help="check every float32")
    parser.add_argument("--every", type=int, default=16, help="check every N-th block of 2**24")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    variant = kernels.exp_variant()
    print(header())
    if not variant:
        print("\nNo compiled exp gives np.exp's bits here: the kernels use numpy's exp.")
        return
    loads = [os.getloadavg()[0]]
    checked, bad = _mismatches(variant, 1 if args.all else args.every)
    loads.append(os.getloadavg()[0])
    rows = _exp_rows([("L1", 4000), ("L2", 64000), ("memory", 1 << 24)], variant, args.repeats)
    rows += _softmax_rows(variant, args.repeats)
    loads.append(os.getloadavg()[0])
    name = {1: "numpy's own loop", 2: "libm's expf"}[variant]
    print(
        f"\nCompiled exp: variant {variant} ({name}); {checked} float32 bit patterns checked"
        f" against np.exp, {bad} differ. Medians of {args.repeats} (ns a value, or us a query"
        " of a chunk for the softmax kernels); numpy: np.exp between the kernels' passes;"
        " ours: the compiled exp; load " + " -> ".join(f"{v:.1f}" for v in loads) + ".\n"
    )
    print(markdown_table(rows, [
        ("case", "case", ""), ("numpy", "numpy", ".3f"), ("ours", "compiled", ".3f"),
        ("ratio", "numpy / compiled", ".2f"),
    ]))


if __name__ == "__main__":
    main()
