"""The paper's resources table on this machine: time per frame, FPS, model size, fit time.

FlyNet, DrosoNet and the 64-member voting ensemble, bare classifiers fitted on
1000 places of 2048 pixels (random rows, as ``python -m skdroso bench``), beside
the paper's figures (Ryzen 7 4000 CPU). The measuring code is
:func:`skdroso._bench.resource_rows`, shared with the command line; this script
repeats it and reports the median of every figure over the repeats.

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_resources.py
"""

import argparse

import numpy as np

from _common import header, markdown_table
from skdroso._bench import resource_rows

NUMBERS = ("fit_s", "ms_per_frame", "ms_per_frame_batched", "fps", "size_mb")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--n-jobs", type=int, default=2, help="jobs of the ensemble's fit")
    parser.add_argument("--n-places", type=int, default=1000)
    parser.add_argument("--n-pixels", type=int, default=2048)
    parser.add_argument("--n-estimators", type=int, default=64)
    args = parser.parse_args()
    print(header())
    runs = []
    for repeat in range(args.repeats):
        runs.append(resource_rows(args.n_places, args.n_pixels, n_estimators=args.n_estimators,
                                  random_state=repeat,
                                  n_jobs=args.n_jobs))
        print(f"  repeat {repeat}: " + ", ".join(
            f"{row['method']} {row['ms_per_frame']:.2f} ms" for row in runs[-1]),
            flush=True)
    rows = []
    for per_method in zip(*runs):
        row = dict(per_method[0])
        row.update({key: float(np.median([r[key] for r in per_method])) for key in NUMBERS})
        row["paper_fps"] = 1e3 / row["paper_ms"]
        row["speedup"] = row["paper_ms"] / row["ms_per_frame"]
        row["size_vs_paper"] = 100 * (row["size_mb"] / row["paper_mb"] - 1)
        rows.append(row)
    print(
        f"\n### Resources: {args.n_places} places x {args.n_pixels} pixels, "
        f"{args.n_estimators} voting members; median of "
        f"{args.repeats} repeats (random_state 0..{args.repeats - 1})\n\n"
        "ms/frame: predict one row at a time (median of 50 rows); batched: all rows in "
        "one call, per row; FPS = 1000 / ms/frame. Size: bytes of the "
        f"skdroso.io file / 10**6. Fit: ensemble with n_jobs={args.n_jobs}."
        " Prediction runs in the main process (BLAS threads as in the header).\n"
    )
    print(markdown_table(rows, [
        ("method", "method", ""),
        ("ms_per_frame", "ms/frame", ".2f"),
        ("ms_per_frame_batched", "ms/frame batched", ".3f"),
        ("fps", "FPS", ".0f"),
        ("size_mb", "size (MB)", ".3f"),
        ("fit_s", "fit (s)", ".1f"),
        ("paper_ms", "paper ms/frame", ".0f"),
        ("paper_fps", "paper FPS", ".0f"),
        ("paper_mb", "paper MB", ".2f"),
        ("speedup", "x faster than paper", ".1f"),
        ("size_vs_paper", "size vs paper (%)", "+.1f"),
    ]))
    voting = rows[-1]
    print(
        f"\nVoting: {voting['ms_per_frame']:.2f} ms/frame, "
        f"{'at most' if voting['ms_per_frame'] <= 5 else 'MORE than'} 5 ms "
        f"(6x faster than the paper's 30 ms: {voting['speedup']:.1f}x); "
        f"{voting['size_mb']:.3f} MB, {voting['size_vs_paper']:+.1f}% from the paper's "
        f"12.16 MB ({'within' if abs(voting['size_vs_paper']) <= 5 else 'NOT within'} 5%)."
    )


if __name__ == "__main__":
    main()
