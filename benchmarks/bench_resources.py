"""The paper's resources table on this machine, beside what a user might pick instead.

FlyNet, DrosoNet and the 64-member voting ensemble, bare classifiers fitted on
1000 places of 2048 pixels (random rows, as ``python -m skdroso bench``), beside
the paper's figures (Ryzen 7 4000 CPU) and, measured in the same run on the
same rows, a numpy cosine 1-NN (normalised references, one matrix product),
scikit-learn's ``KNeighborsClassifier(1, algorithm="brute")`` and a
``BaggingClassifier`` of 64 sparse random projections (192 dimensions) +
logistic regressions. The measuring code is :func:`skdroso._bench.resource_rows`,
shared with the command line; this script repeats it and reports the median of
every figure over the repeats, and each model's time relative to the voting
ensemble's within each repeat (median of those ratios).

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_resources.py
"""

import argparse
import os

import numpy as np

from _common import header, markdown_table
from skdroso._bench import resource_rows

NUMBERS = (
    "fit_s", "ms_per_frame", "ms_per_frame_batched", "fps", "fps_batched", "size_mb",
    "recall_at_1", "pr_auc",
)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--n-jobs", type=int, default=2, help="jobs of the ensembles")
    parser.add_argument("--n-places", type=int, default=1000)
    parser.add_argument("--n-pixels", type=int, default=2048)
    parser.add_argument("--n-estimators", type=int, default=64)
    parser.add_argument("--no-peers", action="store_true", help="the fly models only")
    args = parser.parse_args()
    print(header())
    runs = []
    for repeat in range(args.repeats):
        runs.append(resource_rows(args.n_places, args.n_pixels, n_estimators=args.n_estimators,
                                  random_state=repeat, n_jobs=args.n_jobs,
                                  peers=not args.no_peers))
        print(f"  repeat {repeat} (load {os.getloadavg()[0]:.1f}): " + ", ".join(
            f"{row['method']} {row['ms_per_frame']:.2f} ms" for row in runs[-1]),
            flush=True)
    voting = f"Voting ({args.n_estimators})"
    rows = []
    for per_method in zip(*runs):
        row = dict(per_method[0])
        row.update({key: float(np.median([r[key] for r in per_method])) for key in NUMBERS})
        # ratios to the voting ensemble within each repeat, then their median
        for key in ("ms_per_frame", "ms_per_frame_batched"):
            row[f"{key}_vs_voting"] = float(np.median([
                r[key] / next(v[key] for v in run if v["method"] == voting)
                for r, run in zip(per_method, runs)
            ]))
        if row["paper_ms"] is not None:
            row["speedup"] = row["paper_ms"] / row["ms_per_frame"]
            row["size_vs_paper"] = 100 * (row["size_mb"] / row["paper_mb"] - 1)
        rows.append(row)
    print(
        f"\n### Resources: {args.n_places} places x {args.n_pixels} pixels, "
        f"{args.n_estimators} voting members; median of "
        f"{args.repeats} repeats (random_state 0..{args.repeats - 1})\n\n"
        "ms/frame: predict one row at a time (median of 50 rows); batched: all rows in "
        "one call, per row; FPS = 1000 / ms/frame. x voting: time / the voting "
        "ensemble's time in the same repeat. Size: bytes of the skdroso.io file "
        "(pickle for the scikit-learn models) / 10**6. recall@1, PR-AUC: the rows "
        f"with noise (sd 0.05) as queries. Fit and the voting ensemble's batched "
        f"prediction with n_jobs={args.n_jobs} (threads); the bagging ensemble "
        "predicts on one job (BLAS threads as in the header).\n"
    )
    print(markdown_table(rows, [
        ("method", "method", ""),
        ("ms_per_frame", "ms/frame", ".3f"),
        ("ms_per_frame_vs_voting", "x voting", ".2f"),
        ("ms_per_frame_batched", "ms/frame batched", ".3f"),
        ("ms_per_frame_batched_vs_voting", "x voting", ".2f"),
        ("fps", "FPS", ".0f"),
        ("fps_batched", "FPS batched", ".0f"),
        ("size_mb", "size (MB)", ".3f"),
        ("fit_s", "fit (s)", ".1f"),
        ("recall_at_1", "recall@1", ".3f"),
        ("pr_auc", "PR-AUC", ".3f"),
        ("paper_ms", "paper ms/frame", ".0f"),
        ("paper_mb", "paper MB", ".2f"),
        ("speedup", "x faster than paper", ".1f"),
        ("size_vs_paper", "size vs paper (%)", "+.1f"),
    ]))
    voting_row = next(row for row in rows if row["method"] == voting)
    print(
        f"\nVoting: {voting_row['ms_per_frame']:.3f} ms/frame "
        f"({'at most' if voting_row['ms_per_frame'] <= 0.5 else 'MORE than'} 0.5 ms), "
        f"{voting_row['fps_batched']:.0f} frames/s batched "
        f"({'at least' if voting_row['fps_batched'] >= 5000 else 'FEWER than'} 5000), "
        f"fit {voting_row['fit_s']:.1f} s "
        f"({'at most' if voting_row['fit_s'] <= 5 else 'MORE than'} 5 s); "
        f"{voting_row['size_mb']:.3f} MB, {voting_row['size_vs_paper']:+.1f}% from the "
        f"paper's 12.16 MB."
    )


if __name__ == "__main__":
    main()
