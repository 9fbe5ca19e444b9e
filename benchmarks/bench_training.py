"""Training cost of the 64-member ensemble: the subset-sum products against BLAS, same run.

Fits ``VotingDrosoEnsemble(n_estimators=64, n_jobs=2)`` on the resources
benchmark's rows (1000 random places of 2048 pixels, as
``bench_resources.py``) and on Nordland summer places 1000-1999
(``ImagePreprocessor()``), once with the trainer's products run by BLAS
(``kernels.backend("blas")``: the BLAS products and numpy's Adam, the
arithmetic before the subset sums) and once as shipped, alternately in each
repeat; reports the median fit time of each and the median of the per-repeat
ratios. Then times where one member's fit goes: one DrosoNet fit, its
projection and binarisation, and one full-batch step's parts (the forward
product ``O @ W + b``, the softmax, the gradient ``O.T @ G``, Adam) under
both, medians of 30 calls (the gradient includes the row weights, which the
shipped product applies while it builds its tables and BLAS in a pass of its
own).

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_training.py

Options: ``--repeats N`` (default 3), ``--datasets random nordland``,
``--n-estimators N`` (64), ``--n-jobs N`` (2).
"""

import argparse
import os
import time

import numpy as np

from _common import header, load_dataset, markdown_table
from skdroso import DrosoNetClassifier, VotingDrosoEnsemble
from skdroso._core import kernels
from skdroso._core.blas import one_blas_thread
from skdroso._core.training import _Adam, _Codes, _shifted_exp

BACKENDS = {"BLAS products (before)": "blas", "subset sums (after)": "auto"}


def random_rows(n_places=1000, n_pixels=2048, seed=0):
    """The resources benchmark's rows: uniform pixels, one row a place."""
    X = np.random.default_rng(seed).random((n_places, n_pixels), dtype=np.float32)
    return X, np.arange(n_places)


def nordland_rows():
    """Nordland summer, places 1000-1999, preprocessed as the accuracy benchmark."""
    X_ref, y_ref, _, _, _ = load_dataset("nordland")
    return X_ref, y_ref


def timed_fit(model, X, y):
    start = time.perf_counter()
    model.fit(X, y)
    return time.perf_counter() - start


def median_time(func, repeats=30):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def fit_rows(name, X, y, args):
    """Ensemble fit times under both backends, alternating within each repeat."""
    times = {label: [] for label in BACKENDS}
    for repeat in range(args.repeats):
        order = list(BACKENDS.items())
        if repeat % 2:
            order.reverse()  # neither always runs first on a drifting machine
        for label, backend in order:
            model = VotingDrosoEnsemble(
                n_estimators=args.n_estimators, n_jobs=args.n_jobs, random_state=repeat
            )
            with kernels.backend(backend):
                times[label].append(timed_fit(model, X, y))
        print(f"  {name} repeat {repeat} (load {os.getloadavg()[0]:.1f}): " + ", ".join(
            f"{label} {times[label][-1]:.2f} s" for label in BACKENDS), flush=True)
    before, after = (np.array(times[label]) for label in BACKENDS)
    return [{
        "data": name,
        "method": label,
        "fit_s": float(np.median(times[label])),
        "vs_before": float(np.median(np.array(times[label]) / before)),
        "load": os.getloadavg()[0],
    } for label in BACKENDS], float(np.median(after))


def member_parts(X, y):
    """Seconds of one member's fit and of one full-batch step's parts, per backend."""
    rows = []
    model = DrosoNetClassifier(random_state=0)
    codes = _Codes(model.fit(X, y)._stack().codes(X)[0].astype(np.float32))
    n_classes = len(np.unique(y))
    rng = np.random.RandomState(0)
    W = rng.uniform(-0.07, 0.07, (codes.values.shape[1], n_classes)).astype(np.float32)
    b = np.zeros(n_classes, dtype=np.float32)
    w = np.ones(len(y), dtype=np.float32)
    expd, total, _ = _shifted_exp(codes, W, b)
    row_weight = (w / len(y) / total).astype(np.float32)
    for label, backend in BACKENDS.items():
        with kernels.backend(backend), one_blas_thread():
            optimizer = _Adam([W.copy(), b.copy()], 0.01)
            grads = [W * 0.01, b + 0.01]

            def softmax_only():
                # as _softmax_part: the row weights go into the gradient's tables
                _, t, _ = _shifted_exp(codes, W, b)
                (w / len(y) / t).astype(np.float32)

            forward = median_time(lambda: codes.logits(W, b))
            parts = {
                "fit_s": median_time(lambda: DrosoNetClassifier(random_state=0).fit(X, y), 3),
                "encode_s": median_time(lambda: model._stack().codes(X), 3),
                "forward_s": forward,
                "softmax_s": median_time(softmax_only) - forward,
                "gradient_s": median_time(lambda: codes.gradient(expd, row_weight=row_weight)),
                "adam_s": median_time(lambda: optimizer.step(grads)),
            }
        rows.append({"method": label, **{k: 1e3 * v for k, v in parts.items()}})
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--datasets", nargs="+", default=["random", "nordland"],
                        choices=["random", "nordland"])
    parser.add_argument("--n-estimators", type=int, default=64)
    parser.add_argument("--n-jobs", type=int, default=2)
    args = parser.parse_args()
    print(header())
    print(f"- AVX-512 loop of kernels.binary_product: "
          f"{'in use' if kernels.compiled() and kernels._ckernels.AVX512_PRODUCT else 'no'}")
    loaders = {"random": ("1000 random places x 2048 pixels", random_rows),
               "nordland": ("Nordland summer 1000-1999", nordland_rows)}
    fits, parts = [], []
    for key in args.datasets:
        name, load = loaders[key]
        X, y = load()
        rows, after = fit_rows(name, X, y, args)
        fits += rows
        parts += [{"data": name, **row} for row in member_parts(X, y)]
        print(f"  {name}: fit {after:.2f} s "
              f"({'at most' if after <= 5 else 'MORE than'} 5 s)", flush=True)
    print(
        f"\n### Fit of VotingDrosoEnsemble(n_estimators={args.n_estimators}, "
        f"n_jobs={args.n_jobs}); median of {args.repeats} repeats (random_state "
        f"0..{args.repeats - 1}), both trainers alternately in each repeat\n"
    )
    print(markdown_table(fits, [
        ("data", "data", ""), ("method", "trainer", ""), ("fit_s", "fit (s)", ".2f"),
        ("vs_before", "x before (median of repeats)", ".2f"), ("load", "load after", ".1f"),
    ]))
    print("\n### One member (DrosoNet, 192 neurons, 30 full-batch steps): ms, medians; "
          "a step's parts on the member's codes\n")
    print(markdown_table(parts, [
        ("data", "data", ""), ("method", "trainer", ""), ("fit_s", "fit", ".0f"),
        ("encode_s", "projection + binarisation", ".1f"), ("forward_s", "O @ W + b", ".2f"),
        ("softmax_s", "softmax", ".2f"), ("gradient_s", "O.T @ G", ".2f"),
        ("adam_s", "Adam", ".2f"),
    ]))


if __name__ == "__main__":
    main()
