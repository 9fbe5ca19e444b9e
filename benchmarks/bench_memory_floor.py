"""The memory floor of one frame: the bytes it must read over this machine's bandwidth.

One frame of the benchmark model (64 members of 192 neurons, 205 of 2048
pixels each, 1000 places, codes of 96 ones, as ``bench_resources.py``'s
ensemble) reads, whatever the loops: the projection's pixel indices (the
frame kernel's lanes, uint16) and the int8 rows its codes select (each row
padded to the kernels' alignment). Where the model is not in the caches
(12.6 MB of weights and 5 MB of indices, on a machine whose last-level
cache is shared with other work), those bytes come from memory; the floor
of a frame is their size over the read bandwidth.

Two read bandwidths from memory, best of ``--repeats``: numpy's
``add.reduce`` over a uint64 array of ``--mb`` MiB (far larger than any
cache), on one thread and on two (one reduction each: numpy releases the
GIL), and the frame's own row loop, ``logits_stream``, over a model of the
same shape but 16384 classes (every neuron's row selected: 201 MB of rows
a call), on one thread::

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_memory_floor.py

Compare with ``bench_stages.py`` (the frame as ``predict`` runs it) and
``bench_kernel_paths.py`` (each kernel's loops).
"""

import argparse
import os
import threading
import time

import numpy as np

from _common import header, markdown_table
from skdroso._core import kernels
from skdroso._core.encoding import fly_projection_indices

N_MEMBERS, N_NEURONS, N_PIXELS, N_PLACES, N_ACTIVE = 64, 192, 2048, 1000, 96


def _bandwidth(n_bytes, n_threads, repeats):
    """Best read bandwidth (bytes/s) of ``n_threads`` reductions over ``n_bytes`` each."""
    arrays = [np.ones(n_bytes // 8, np.uint64) for _ in range(n_threads)]
    best = np.inf
    for _ in range(repeats):
        threads = [threading.Thread(target=np.add.reduce, args=(a,)) for a in arrays]
        start = time.perf_counter()
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        best = min(best, time.perf_counter() - start)
    return n_threads * n_bytes / best


def _stream_bandwidth(repeats, n_classes=16384):
    """Best bytes/s of the compiled row loop reading every row of a 201 MB model."""
    from skdroso._core import _ckernels

    rng = np.random.default_rng(0)
    weights = rng.integers(-127, 128, (N_MEMBERS, N_NEURONS, n_classes), dtype=np.int8)
    layers = kernels.Int8Layers(weights, np.ones(N_MEMBERS, np.float32),
                                np.zeros((N_MEMBERS, n_classes), np.float32))
    del weights
    codes = np.ones((1, N_MEMBERS, N_NEURONS), np.uint8)
    out = np.empty((N_MEMBERS, 1, n_classes), np.float32)
    stride = layers._padded.shape[2]
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        _ckernels.logits_stream(layers._padded, N_MEMBERS, N_NEURONS, n_classes, stride, codes,
                                1, layers.scale, layers.bias, out)
        best = min(best, time.perf_counter() - start)
    return layers._padded.nbytes / best


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mb", type=int, default=256, help="MiB read by each thread")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    parts = list(fly_projection_indices(N_PIXELS, N_NEURONS, 0.1, list(range(N_MEMBERS))))
    projection = kernels.Projection(parts, N_PIXELS)
    stride = -(-N_PLACES // kernels.ROW_ALIGN) * kernels.ROW_ALIGN
    index_bytes = projection._layout.nbytes
    row_bytes = N_MEMBERS * N_ACTIVE * stride
    frame_bytes = index_bytes + row_bytes + 4 * N_PIXELS
    loads = [os.getloadavg()[0]]
    rows = []
    measured = [(f"numpy add.reduce, {args.mb} MiB a thread", n_threads,
                 _bandwidth(args.mb << 20, n_threads, args.repeats)) for n_threads in (1, 2)]
    if kernels.compiled():
        measured.append(("logits_stream, 201 MB of rows", 1, _stream_bandwidth(args.repeats)))
    for where, n_threads, bandwidth in measured:
        rows.append({
            "where": where, "threads": n_threads, "gbs": bandwidth / 1e9,
            "floor": 1e3 * frame_bytes / bandwidth, "rows": 1e3 * row_bytes / bandwidth,
            "index": 1e3 * index_bytes / bandwidth,
        })
    loads.append(os.getloadavg()[0])

    print(header())
    print(
        f"\n{N_MEMBERS} members of {N_NEURONS} neurons, {N_PIXELS} pixels, {N_PLACES} places,"
        f" {N_ACTIVE} ones a code: one frame reads {index_bytes / 1e6:.2f} MB of indices and"
        f" {row_bytes / 1e6:.2f} MB of selected rows ({frame_bytes / 1e6:.2f} MB with the"
        " pixels); ms at each read bandwidth below (best of"
        f" {args.repeats}); load " + " -> ".join(f"{v:.1f}" for v in loads) + ".\n"
    )
    print(markdown_table(rows, [
        ("where", "read from", ""), ("threads", "threads", ""), ("gbs", "GB/s", ".1f"),
        ("floor", "frame floor (ms)", ".3f"), ("rows", "of it rows (ms)", ".3f"),
        ("index", "of it indices (ms)", ".3f"),
    ]))


if __name__ == "__main__":
    main()
