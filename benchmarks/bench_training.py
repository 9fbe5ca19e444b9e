"""Training cost of the 64-member ensemble, before and after, and where one member's fit goes.

Fits ``VotingDrosoEnsemble(n_estimators=64, n_jobs=2)`` on the resources
benchmark's rows (1000 random places of 2048 pixels, as
``bench_resources.py``) and on Nordland summer places 1000-1999
(``ImagePreprocessor()``). Each fit runs in a fresh Python process (the same
start for every trainer), the trainers alternately in each repeat: this tree
("after"), and with ``--before DIR`` the source tree of an earlier commit
whose extension is built in place ("before"; see docs/results.rst, "Training
cost", for the commands that prepare it), and with ``--blas`` this tree with
the trainer's products run by BLAS (``kernels.backend("blas")``, the
arithmetic before the subset sums). Reports the median wall-clock and CPU
time (of the fitting process: both threads) of each, and the medians of the
per-repeat ratios to the first trainer; on a shared machine the CPU time is
the steadier of the two, half of it the wall clock of two free cores. Then times where
one member's fit goes, in this process (CPU time of the thread, so that a
busy machine's preemptions are left out): one DrosoNet fit, its projection and
binarisation (transposing its pixels itself, and with the transposed pixels
shared as an ensemble's members share them), and one full-batch step's
parts (medians of 30 calls), their sum over the fit's steps beside the fit.

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_training.py \\
        --before /tmp/skdroso-before

Then, the same way, ``VotingDrosoEnsemble(n_estimators=8, n_jobs=1)``: the
members one after another on one thread, whose CPU time per member a busy
machine disturbs least.

Options: ``--repeats N`` (default 3), ``--datasets random nordland``,
``--n-estimators N`` (64), ``--n-jobs N`` (2), ``--before DIR``, ``--blas``,
``--serial-repeats N`` (5; 0 leaves the one-thread fits out).
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import header, load_dataset, markdown_table
from skdroso import DrosoNetClassifier
from skdroso._core import kernels
from skdroso._core.blas import one_blas_thread
from skdroso._core.encoding import fly_encode, fly_projection_indices, n_active
from skdroso._core.training import _Adam, _as_codes, _target_part

ROOT = Path(__file__).resolve().parents[1]
# members of the fit on one thread (n_jobs=1), timed in CPU per member
SERIAL_MEMBERS = 8

# one ensemble fit, in a process of its own: prints its wall-clock and CPU seconds
FIT = """
import sys, time
import numpy as np
from skdroso import VotingDrosoEnsemble
from skdroso._core import kernels
data = np.load(sys.argv[1])
X, y = data["X"], data["y"]
model = VotingDrosoEnsemble(n_estimators=int(sys.argv[2]), n_jobs=int(sys.argv[3]),
                            random_state=int(sys.argv[4]))
with kernels.backend(sys.argv[5]):
    start, cpu = time.perf_counter(), time.process_time()
    model.fit(X, y)
    print(time.perf_counter() - start, time.process_time() - cpu)
"""


def random_rows(n_places=1000, n_pixels=2048, seed=0):
    """The resources benchmark's rows: uniform pixels, one row a place."""
    X = np.random.default_rng(seed).random((n_places, n_pixels), dtype=np.float32)
    return X, np.arange(n_places)


def nordland_rows():
    """Nordland summer, places 1000-1999, preprocessed as the accuracy benchmark."""
    X_ref, y_ref, _, _, _ = load_dataset("nordland")
    return X_ref, y_ref


def median_time(func, repeats=30):
    """Median CPU seconds of this thread per call (a busy machine's preemptions left out)."""
    times = []
    for _ in range(repeats):
        start = time.thread_time()
        func()
        times.append(time.thread_time() - start)
    return float(np.median(times))


def trainers(args):
    """label -> (source tree on sys.path, kernels backend), the first one the baseline."""
    chosen = {}
    if args.before:
        chosen["before (--before)"] = (Path(args.before).resolve(), "auto")
    if args.blas:
        chosen["BLAS products"] = (ROOT, "blas")
    chosen["after (this tree)"] = (ROOT, "auto")
    return chosen


def fit_seconds(tree, backend, data_file, repeat, n_estimators, n_jobs):
    path = os.pathsep.join([str(tree), os.environ.get("PYTHONPATH", "")])
    env = dict(os.environ, PYTHONPATH=path)
    out = subprocess.run(
        [sys.executable, "-c", FIT, data_file, str(n_estimators), str(n_jobs), str(repeat),
         backend],
        env=env, cwd=tempfile.gettempdir(), check=True, capture_output=True, text=True,
    )
    wall, cpu = out.stdout.split()[-2:]
    return float(wall), float(cpu)


def fit_rows(name, X, y, args, n_estimators, n_jobs, repeats):
    """Ensemble fit times (wall clock, CPU) of every trainer, alternating within each repeat."""
    chosen = trainers(args)
    times = {label: [] for label in chosen}
    cpu = {label: [] for label in chosen}
    with tempfile.TemporaryDirectory() as folder:
        data_file = os.path.join(folder, "rows.npz")
        np.savez(data_file, X=X, y=y)
        for repeat in range(repeats):
            order = list(chosen.items())
            if repeat % 2:
                order.reverse()  # none always runs first on a drifting machine
            for label, (tree, backend) in order:
                wall, seconds = fit_seconds(tree, backend, data_file, repeat, n_estimators,
                                            n_jobs)
                times[label].append(wall)
                cpu[label].append(seconds)
            print(f"  {name} repeat {repeat} (load {os.getloadavg()[0]:.1f}): " + ", ".join(
                f"{label} {times[label][-1]:.2f} s ({cpu[label][-1]:.2f} s CPU)"
                for label in chosen), flush=True)
    first, first_cpu = (np.array(next(iter(t.values()))) for t in (times, cpu))
    return [{
        "data": name,
        "method": label,
        "fit_s": float(np.median(times[label])),
        "vs_first": float(np.median(np.array(times[label]) / first)),
        "cpu_s": float(np.median(cpu[label])),
        "cpu_member_s": float(np.median(cpu[label])) / n_estimators,
        "cpu_vs_first": float(np.median(np.array(cpu[label]) / first_cpu)),
        "load": os.getloadavg()[0],
    } for label in chosen], float(np.median(times["after (this tree)"]))


def member_parts(X, y):
    """ms of one member's fit and of its stages (this tree)."""
    model = DrosoNetClassifier(random_state=0)
    n_samples, n_features = X.shape
    indices = fly_projection_indices(n_features, model.n_neurons, model.sampling_ratio, 1)
    projection = kernels.Projection([indices], n_features)
    k = n_active(model.n_neurons, model.binarize_ratio)
    codes = _as_codes(fly_encode(X, projection, k))
    y_index = np.searchsorted(np.unique(y), y)
    n_classes = int(y_index.max()) + 1
    rng = np.random.RandomState(0)
    W = rng.uniform(-0.07, 0.07, (codes.values.shape[1], n_classes)).astype(np.float32)
    b = np.zeros(n_classes, dtype=np.float32)
    w = np.ones(n_samples, dtype=np.float32)
    target_W, target_b = _target_part(codes.values, y_index, w / n_samples, n_classes)
    logits = codes.logits(W, b)
    expd = logits.copy()
    total = kernels.shifted_exp(expd)[1]
    grad = codes.gradient(expd, row_weight=(w / n_samples / total).astype(np.float32))
    optimizer = _Adam([W.copy(), b.copy()], 0.01)

    def loss_and_weights():  # as training._softmax_part, after the row sums
        own = expd[np.arange(n_samples), y_index] / total
        float(-(w * np.log(own + 1e-12)).sum())
        (w / n_samples / total).astype(np.float32)

    with one_blas_thread():
        with kernels.shared_rows(X):
            projection(X)  # the first member transposes the pixels
            shared = median_time(lambda: fly_encode(X, projection, k), 5)
        parts = {
            "fit": median_time(lambda: DrosoNetClassifier(random_state=0).fit(X, y), 5),
            "encode": median_time(lambda: fly_encode(X, projection, k), 5),
            "encode_shared": shared,
            "forward": median_time(lambda: codes.logits(W, b)),
            # the trainer's pass: the shift, exp and row sums of each row at once
            "exp": median_time(lambda: kernels.shifted_exp(logits.copy())),
            "copy": median_time(lambda: logits.copy()),
            "sums": median_time(loss_and_weights),
            "gradient": median_time(
                lambda: codes.gradient(expd, row_weight=(w / n_samples / total).astype(np.float32))
            ),
            # Adam's pass subtracts the target part O^T Y
            "adam": median_time(
                lambda: optimizer.step([grad[:-1], grad[-1]], [target_W, target_b])
            ),
        }
    parts["exp"] -= parts.pop("copy")
    step = sum(parts[key] for key in ("forward", "exp", "sums", "gradient", "adam"))
    parts["steps"] = model.max_iter * step
    parts["rest"] = parts["fit"] - parts["steps"] - parts["encode"]
    return {key: 1e3 * value for key, value in parts.items()}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--datasets", nargs="+", default=["random", "nordland"],
                        choices=["random", "nordland"])
    parser.add_argument("--n-estimators", type=int, default=64)
    parser.add_argument("--n-jobs", type=int, default=2)
    parser.add_argument("--before", help="source tree of an earlier commit, extension built")
    parser.add_argument("--blas", action="store_true",
                        help="also time this tree with the trainer's products run by BLAS")
    parser.add_argument("--serial-repeats", type=int, default=5,
                        help="repeats of the 8-member fit on one thread (0: none)")
    args = parser.parse_args()
    print(header())
    print(f"- AVX-512 loop of kernels.binary_product: "
          f"{'in use' if kernels.compiled() and kernels._ckernels.AVX512_PRODUCT else 'no'}")
    avx2 = kernels.compiled() and getattr(kernels._ckernels, "AVX2_PRODUCT", 0)
    print(f"- AVX2 loop of kernels.binary_product: "
          f"{'available' if avx2 else 'no'} (runs where the AVX-512 one does not)")
    loaders = {"random": ("1000 random places x 2048 pixels", random_rows),
               "nordland": ("Nordland summer 1000-1999", nordland_rows)}
    fits, serial, parts = [], [], []
    for key in args.datasets:
        name, load = loaders[key]
        X, y = load()
        rows, after = fit_rows(name, X, y, args, args.n_estimators, args.n_jobs, args.repeats)
        fits += rows
        if args.serial_repeats:
            # members one after another on one thread: CPU per member, steadier under load
            serial += fit_rows(name, X, y, args, SERIAL_MEMBERS, 1, args.serial_repeats)[0]
        parts.append({"data": name, **member_parts(X, y), "load": os.getloadavg()[0]})
        print(f"  {name}: fit {after:.2f} s "
              f"({'at most' if after <= 5 else 'MORE than'} 5 s)", flush=True)
    print(
        f"\n### Fit of VotingDrosoEnsemble(n_estimators={args.n_estimators}, "
        f"n_jobs={args.n_jobs}); median of {args.repeats} repeats (random_state "
        f"0..{args.repeats - 1}), the trainers alternately in each repeat, each fit in a "
        "fresh process\n"
    )
    print(markdown_table(fits, [
        ("data", "data", ""), ("method", "trainer", ""), ("fit_s", "fit (s)", ".2f"),
        ("vs_first", "x first", ".2f"), ("cpu_s", "CPU (s)", ".2f"),
        ("cpu_vs_first", "CPU x first", ".2f"), ("load", "load after", ".1f"),
    ]))
    if serial:
        print(f"\n### Fit of VotingDrosoEnsemble(n_estimators={SERIAL_MEMBERS}, n_jobs=1) "
              f"(members one after another): median of {args.serial_repeats} repeats, CPU "
              "seconds per member\n")
        print(markdown_table(serial, [
            ("data", "data", ""), ("method", "trainer", ""), ("fit_s", "fit (s)", ".2f"),
            ("cpu_member_s", "CPU per member (s)", ".3f"),
            ("cpu_vs_first", "CPU x first", ".2f"), ("load", "load after", ".1f"),
        ]))
    print("\n### Where one member's fit goes (DrosoNet, 192 neurons, 30 full-batch steps; "
          "ms of CPU, medians): the fit, its projection, one step's parts, the steps' sum\n")
    print(markdown_table(parts, [
        ("data", "data", ""), ("fit", "fit", ".0f"),
        ("encode", "projection", ".1f"), ("encode_shared", "shared pixels", ".1f"),
        ("forward", "O W + b", ".2f"), ("exp", "shift, exp, row sums", ".2f"),
        ("sums", "loss, weights", ".2f"), ("gradient", "O^T G", ".2f"),
        ("adam", "- O^T Y, Adam", ".2f"),
        ("steps", "30 steps", ".0f"), ("rest", "rest", ".0f"), ("load", "load", ".1f"),
    ]))


if __name__ == "__main__":
    main()
