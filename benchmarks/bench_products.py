"""The trainer's two products, timed with several builds of the compiled kernels in one process.

Loads each given build of ``skdroso._core._ckernels`` (a compiled extension
file, for instance this tree's and that of an earlier commit prepared as
docs/results.rst, "Training cost", describes) side by side in this process
and times, alternately in each repeat, the two products of one full-batch
step of a member's fit (1000 random places of 2048 pixels as
``bench_training.py``, DrosoNet's 192 neurons): the logits ``O W + b``
(codes 1000 x 192 bits, ``W`` 192 x 1000) and the gradient ``O^T G`` with the
row weights (codes 192 x 1000 bits, ``G`` the 1000 x 1000 probabilities),
each through the extension's ``binary_product`` as
:func:`skdroso._core.kernels.binary_product` calls it, with the loop the
machine runs (AVX-512, else AVX2, else portable). Reports the median and
the best CPU time of the thread per call (ms), the medians of the per-repeat
ratios to the first build, and whether every build gives the first one's
bits.

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_products.py \\
        /tmp/skdroso-before/skdroso/_core/_ckernels.cpython-311-x86_64-linux-gnu.so \\
        skdroso/_core/_ckernels.cpython-311-x86_64-linux-gnu.so

Options: ``--repeats N`` (default 41).
"""

import argparse
import importlib.util
import os
import time

import numpy as np

from _common import header, markdown_table
from skdroso import DrosoNetClassifier
from skdroso._core import kernels
from skdroso._core.encoding import fly_encode, fly_projection_indices, n_active
from skdroso._core.kernels import pack_codes


def load_build(path, tag):
    """The extension file at ``path`` as a module of its own (``tag``.\\_ckernels)."""
    spec = importlib.util.spec_from_file_location(f"{tag}._ckernels", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def step_operands(n_places=1000, n_pixels=2048, seed=0):
    """A member's codes, packed both ways, and one step's W, b, probabilities and row weights."""
    X = np.random.default_rng(seed).random((n_places, n_pixels), dtype=np.float32)
    model = DrosoNetClassifier(random_state=0)
    indices = fly_projection_indices(n_pixels, model.n_neurons, model.sampling_ratio, 1)
    projection = kernels.Projection([indices], n_pixels)
    O = fly_encode(X, projection, n_active(model.n_neurons, model.binarize_ratio)) != 0
    rng = np.random.RandomState(0)
    W = rng.uniform(-0.07, 0.07, (O.shape[1], n_places)).astype(np.float32)
    b = np.zeros(n_places, dtype=np.float32)
    logits = (O.astype(np.float32) @ W + b).astype(np.float32)
    G = np.exp(logits - logits.max(axis=1, keepdims=True)).astype(np.float32)
    weights = (1.0 / n_places / G.sum(axis=1)).astype(np.float32)
    return pack_codes(O), np.ascontiguousarray(pack_codes(O.T)), W, b, G, weights


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("builds", nargs="+", help="compiled extension files")
    parser.add_argument("--repeats", type=int, default=41)
    args = parser.parse_args()
    print(header())
    modules = [load_build(os.path.abspath(path), f"build{i}") for i, path in enumerate(args.builds)]
    codes, codes_t, W, b, G, weights = step_operands()
    n_places, n_bits = codes.shape[0], W.shape[0]
    none = np.empty(0, dtype=np.float32)

    def logits(module, out):
        module.binary_product(codes, n_places, n_bits, W, none, False, n_places, b, True, False,
                              0, out)

    def gradient(module, out):
        module.binary_product(codes_t, n_bits, n_places, G, weights, True, n_places, none, False,
                              False, 0, out)

    products = {"logits": (logits, (n_places, n_places)), "gradient": (gradient, (n_bits, n_places))}
    outs = {(i, name): np.empty(shape, dtype=np.float32)
            for i in range(len(modules)) for name, (_, shape) in products.items()}
    times = {key: [] for key in outs}
    for _ in range(args.repeats):
        for i, module in enumerate(modules):
            for name, (product, _) in products.items():
                start = time.thread_time()
                product(module, outs[i, name])
                times[i, name].append(time.thread_time() - start)
    rows = []
    for i, path in enumerate(args.builds):
        row = {"build": path, "same": all(
            np.array_equal(outs[i, name].view(np.uint32), outs[0, name].view(np.uint32))
            for name in products)}
        for name in products:
            t = np.array(times[i, name])
            row[name] = 1e3 * float(np.median(t))
            row[name + "_best"] = 1e3 * float(t.min())
            row[name + "_ratio"] = float(np.median(t / np.array(times[0, name])))
        rows.append(row)
    print(f"\n### The trainer's two products, {args.repeats} alternating repeats, ms of CPU per"
          f" call (load {os.getloadavg()[0]:.1f} at the end)\n")
    print(markdown_table(rows, [
        ("build", "build", ""),
        ("logits", "O W + b", ".3f"), ("logits_best", "best", ".3f"),
        ("logits_ratio", "x first", ".2f"),
        ("gradient", "O^T G", ".3f"), ("gradient_best", "best", ".3f"),
        ("gradient_ratio", "x first", ".2f"),
        ("same", "first's bits", ""),
    ]))


if __name__ == "__main__":
    main()
