"""Each compiled kernel's loops on this CPU, paired in one process.

The benchmark model's layouts (64 members of 192 neurons, 205 of 2048
pixels each, as ``bench_resources.py``'s ensemble; 1000 places, int8
weights, codes of 96 ones), without a fit: the frame projection's loops
(``project_one``: the portable loop, AVX2 gathers, AVX2 loads, scalar
additions), the batch projection's (``project_many`` against the tiles,
``project_tiles``: its AVX2 twin where the CPU has AVX2 but not AVX-512,
and its compiled loop; ``project_quads``, the neurons in quads of similar
pixel counts a block, and its portable loop) and the logits' (the row sums, ``logits``, against the
selected rows read whole, ``logits_stream``, the tables of subset sums,
``logits_tables``, their portable loops, AVX2's dot products,
``logits_madd``, and AVX-512 VNNI's, ``logits_dot``, where the CPU has
them). The calls alternate, so that both see the same load; each pair
is checked to give the same bits. Every call of the logits takes other
codes (64 sets in turn), so that, as in a stream of frames, the rows it
selects are not those the last call left in cache. ms a row, medians and
the fastest call, and the median of the paired ratios (the first loop's
time over each other's)::

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_kernel_paths.py
"""

import argparse
import os
import time

import numpy as np

from _common import header, markdown_table
from skdroso._core import _ckernels, kernels
from skdroso._core.encoding import fly_projection_indices

N_MEMBERS, N_NEURONS, N_PIXELS, N_PLACES, N_ACTIVE = 64, 192, 2048, 1000, 96


def _paired(calls, n):
    """Seconds of each call, ``n`` rounds, the order reversed every other round."""
    times = [[] for _ in calls]
    for i in range(n):
        order = range(len(calls)) if i % 2 == 0 else reversed(range(len(calls)))
        for k in order:
            start = time.perf_counter()
            calls[k]()
            times[k].append(time.perf_counter() - start)
    return [np.array(t) for t in times]


def _rows(kernel, n_rows, named_calls, outputs, n):
    # the same bits from every loop, then their paired times
    for out in outputs[1:]:
        np.testing.assert_array_equal(out, outputs[0])
    times = _paired([call for _, call in named_calls], n)
    return [{
        "kernel": kernel, "rows": n_rows, "loop": name,
        "ms": 1e3 * np.median(t) / n_rows, "best": 1e3 * t.min() / n_rows,
        "ratio": float(np.median(times[0] / t)),
    } for (name, _), t in zip(named_calls, times)]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=40, help="paired calls of each size")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    parts = list(fly_projection_indices(N_PIXELS, N_NEURONS, 0.1, list(range(N_MEMBERS))))
    projection = kernels.Projection(parts, N_PIXELS)
    steps, offsets = projection._tile_layout()
    quad_steps, quad_offsets, quad_neurons = projection._quad_layout()
    lanes, c, n_groups = projection._layout, projection.c, projection.n_groups
    X = rng.random((512, N_PIXELS), dtype=np.float32)
    weights = rng.integers(-127, 128, (N_MEMBERS, N_NEURONS, N_PLACES), dtype=np.int8)
    layers = kernels.Int8Layers(weights, rng.uniform(1e-3, 1, N_MEMBERS).astype(np.float32),
                                rng.standard_normal((N_MEMBERS, N_PLACES)).astype(np.float32))
    loads = [os.getloadavg()[0]]
    rows = []

    paths = [("portable", 1)]
    if _ckernels.MADD:  # AVX2
        paths += [("AVX2 gathers", 2), ("AVX2 loads", 3)]
    paths.append(("scalar", 4))
    for n_rows in (1, 8):
        x = X[:n_rows]
        outputs = [np.empty((n_rows, n_groups * kernels.LANES), np.float32) for _ in paths]
        calls = [(name, lambda x=x, out=out, path=path: _ckernels.project_one(
            x, len(x), N_PIXELS, lanes, c, n_groups, out, path))
            for (name, path), out in zip(paths, outputs)]
        for _, call in calls:
            call()
        rows += _rows("frame projection", n_rows, calls, outputs, args.repeats * 4 // n_rows)
    loads.append(os.getloadavg()[0])

    for n_rows in (128, 512):
        x = X[:n_rows]
        outputs = [np.empty((n_rows, n_groups * kernels.LANES), np.float32) for _ in range(2)]

        def many(x=x, out=outputs[0]):
            _ckernels.project_many(kernels._padded_transpose(x), len(x), N_PIXELS, lanes, c,
                                   n_groups, out)

        def tiles(x=x, out=outputs[1], portable=False):
            _ckernels.project_tiles(kernels._sample_tiles(x), len(x), N_PIXELS, steps, offsets,
                                    n_groups, 0, n_groups, out, portable)

        def quads(x=x, out=None, portable=False):
            _ckernels.project_quads(kernels._sample_tiles(x), len(x), N_PIXELS, quad_steps,
                                    quad_offsets, quad_neurons, n_groups, out, portable)

        outputs += [np.empty_like(outputs[0]) for _ in range(3)]
        many()
        tiles()
        tiles(out=outputs[2], portable=True)
        quads(out=outputs[3])
        quads(out=outputs[4], portable=True)
        rows += _rows("batch projection", n_rows, [
            ("project_many", many), ("project_tiles", tiles),
            ("project_tiles, compiled loop",
             lambda x=x, out=outputs[2]: tiles(x, out, portable=True)),
            ("project_quads", lambda x=x, out=outputs[3]: quads(x, out)),
            ("project_quads, portable",
             lambda x=x, out=outputs[4]: quads(x, out, portable=True)),
        ], outputs, max(5, args.repeats * 32 // n_rows))
    loads.append(os.getloadavg()[0])

    stride = layers._padded.shape[2]
    scale, bias = layers.scale, layers.bias
    loops = [("row sums", lambda *a: _ckernels.logits(layers._padded, *a)),
             ("rows read whole", lambda *a: _ckernels.logits_stream(layers._padded, *a)),
             ("rows read whole, portable",
              lambda *a: _ckernels.logits_stream(layers._padded, *a, True)),
             ("tables", lambda *a: _ckernels.logits_tables(layers._padded, *a)),
             ("tables, portable", lambda *a: _ckernels.logits_tables(layers._padded, *a, True))]
    if _ckernels.MADD:
        loops.append(("AVX2 madd", lambda *a: _ckernels.logits_madd(layers._quads(), *a)))
    if _ckernels.DOT:
        loops.append(("AVX-512 VNNI", lambda *a: _ckernels.logits_dot(layers._quads(), *a)))
    for n_rows in (1, 2, 3, 4, 8, 128):
        F = rng.random((64, n_rows, N_MEMBERS, N_NEURONS))
        code_sets = np.ascontiguousarray(
            F >= np.sort(F, axis=3)[..., N_NEURONS - N_ACTIVE, None]).view(np.uint8)
        outputs = [np.empty((N_MEMBERS, n_rows, N_PLACES), np.float32) for _ in loops]
        # each loop's calls take the code sets in turn; the outputs compared
        # are those of the set each loop's last call took: the same set
        turns = [iter(range(10**9)) for _ in loops]
        calls = [(name, lambda loop=loop, out=out, turn=turn, n_rows=n_rows: loop(
            N_MEMBERS, N_NEURONS, N_PLACES, stride, code_sets[next(turn) % 64], n_rows, scale,
            bias, out))
            for (name, loop), out, turn in zip(loops, outputs, turns)]
        for _, call in calls:
            call()
        rows += _rows("logits", n_rows, calls, outputs, max(10, args.repeats * 8 // n_rows))
    loads.append(os.getloadavg()[0])

    print(header())
    print(
        f"\n{N_MEMBERS} members of {N_NEURONS} neurons, {N_PIXELS} pixels, {N_PLACES} places;"
        f" ms a row, medians and best of paired calls; ratio: median of the first loop's time"
        f" over this one's, pair by pair; the same bits checked; load "
        + " -> ".join(f"{v:.1f}" for v in loads) + ".\n"
    )
    print(markdown_table(rows, [
        ("kernel", "kernel", ""), ("rows", "rows", ""), ("loop", "loop", ""),
        ("ms", "ms a row", ".3f"), ("best", "best", ".3f"), ("ratio", "first / this", ".2f"),
    ]))


if __name__ == "__main__":
    main()
