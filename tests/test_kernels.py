"""The compiled kernels give the bits of the numpy and scipy path, and check their input."""

import multiprocessing
import os
import sys
import warnings
from contextlib import contextmanager

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skdroso import DrosoNetClassifier, FlyNetClassifier, VotingDrosoEnsemble
from skdroso._core import kernels
from skdroso._core.encoding import fly_projection_indices, n_connections, project
from skdroso._core.kernels import (
    _MEMBER_BLOCK,
    GROUP_BITS,
    Int8Layers,
    Projection,
    _binary_product_compiled,
    adam_update,
    available,
    binary_product,
    floyd_indices,
    pack_codes,
    range_vote,
    shared_rows,
    shift_rows,
    softmax_rows,
    softmax_vote,
    splitmix64,
    streamed_softmax_vote,
    top_k,
)
from skdroso._core.softmax import softmax
from skdroso._core.stack import FlyStack

needs_kernels = pytest.mark.skipif(
    not available(), reason="skdroso._core._ckernels did not build (no C compiler at install)"
)


@pytest.mark.skipif(
    not (os.environ.get("CI") or os.environ.get("SKDROSO_REQUIRE_KERNELS")),
    reason="only CI (.ci/run sets SKDROSO_REQUIRE_KERNELS) must have a C compiler",
)
def test_kernels_build_in_ci():
    # the build is optional: a C file that stopped compiling would otherwise
    # pass CI silently on the slow path
    assert available()


def _stack(rng, n_members, n_features, n_neurons, ratio, n_classes, n_active, quantized=True):
    seeds = [int(s) for s in rng.integers(0, 2**31, n_members)]
    indices = fly_projection_indices(n_features, n_neurons, ratio, seeds)
    if quantized:
        weights = rng.integers(-127, 128, (n_members, n_neurons, n_classes), dtype=np.int8)
        scale = rng.uniform(0.01, 1, n_members).astype(np.float32)
    else:
        weights = rng.standard_normal((n_members, n_neurons, n_classes))
        scale = None
    bias = rng.standard_normal((n_members, n_classes)).astype(np.float32)
    args = (list(indices), n_features, n_active, weights, scale, bias)
    fast = FlyStack(*args)
    with kernels.backend("numpy"):
        reference = FlyStack(*args)
    assert fast.compiled and not reference.compiled
    return fast, reference


def numpy_reference(function, *args):
    """``function(*args)`` on the numpy references of the kernels layer."""
    with kernels.backend("numpy"):
        return function(*args)


@needs_kernels
@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_members=st.integers(1, 5),
    n_features=st.integers(1, 300),
    n_neurons=st.integers(1, 40),
    n_samples=st.integers(1, 20),
    integer_pixels=st.booleans(),
    quantized=st.booleans(),
)
def test_compiled_stack_matches_reference_bit_for_bit(
    seed, n_members, n_features, n_neurons, n_samples, integer_pixels, quantized
):
    rng = np.random.default_rng(seed)
    n_active = int(rng.integers(1, n_neurons + 1))
    fast, reference = _stack(
        rng, n_members, n_features, n_neurons, 0.3, int(rng.integers(2, 30)), n_active,
        quantized,
    )
    if integer_pixels:
        # few distinct values: activations tie, and the tie rule must agree
        X = rng.integers(0, 3, (n_samples, n_features)).astype(np.float32)
    else:
        X = (rng.standard_normal((n_samples, n_features)) * 10.0 ** rng.integers(-3, 4)).astype(
            np.float32
        )
    np.testing.assert_array_equal(fast.codes(X), numpy_reference(reference.codes, X))
    logits = fast.logits(X)
    np.testing.assert_array_equal(logits, numpy_reference(reference.logits, X))
    # one row at a time (the frame-by-frame kernel) gives the batch's bits
    for i in range(n_samples):
        np.testing.assert_array_equal(fast.logits(X[i : i + 1])[:, 0], logits[:, i])


@needs_kernels
@pytest.mark.parametrize("n_samples", [1, 8, 9, 37, 64, 65, 130])  # blocks of 64 samples
def test_lane_projection_is_the_sparse_product(n_samples):
    rng = np.random.default_rng(n_samples)
    parts = fly_projection_indices(257, 21, 0.1, [3, 4, 5])
    X = rng.random((n_samples, 257), dtype=np.float32)
    F = project(X, Projection(list(parts), 257))
    assert F.shape == (n_samples, 63) and F.dtype == np.float32
    reference = numpy_reference(Projection, list(parts), 257)
    assert not reference.compiled
    np.testing.assert_array_equal(F, project(X, reference))


@needs_kernels
@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_features=st.integers(1, 700),  # up to three blocks of PIXEL_BLOCK pixels
    n_neurons=st.integers(1, 40),
    ratio=st.sampled_from([0.02, 0.1, 0.5, 1.0]),
    n_samples=st.integers(9, 100),  # batches: tiles of 32 samples, full and ragged
    values=st.sampled_from(["uniform", "signed zeros", "wide"]),
)
def test_tile_projection_is_the_sparse_product(
    seed, n_features, n_neurons, ratio, n_samples, values
):
    # the batch kernel over L1 tiles: the neurons of a group with fewer
    # pixels in a block add the zero row, which must change no bit (signed
    # zeros and sums that cancel to zero included); any part of the neurons.
    # Forced where the CPU would keep project_many (no AVX-512): the same bits
    from skdroso._core import _ckernels

    assert _ckernels.PIXEL_BLOCK < 700 and 9 > kernels._ONE_MAX_ROWS
    rng = np.random.default_rng(seed)
    parts = list(fly_projection_indices(n_features, n_neurons, ratio, [seed % 7, 11]))
    if values == "uniform":
        X = rng.random((n_samples, n_features), dtype=np.float32)
    elif values == "signed zeros":
        X = rng.choice(np.array([-0.0, 0.0, 1.0, -1.0, 0.5], np.float32), (n_samples, n_features))
    else:
        X = (rng.standard_normal((n_samples, n_features)) * 10.0 ** rng.integers(-30, 30)).astype(
            np.float32
        )
    projection = Projection(parts, n_features)
    reference = numpy_reference(Projection, parts, n_features)
    total = 2 * n_neurons
    ranges = [(1, total), (n_neurons, total), (total - 1, total)]
    saved = kernels._TILES, kernels._QUADS
    kernels._TILES, kernels._QUADS = True, False
    try:
        with np.errstate(over="ignore"):
            F = projection(X)
            assert projection._tiles is not None  # the tiles ran
            parts_F = [projection(X, neurons) for neurons in ranges]
            expected = reference(X)
            kernels._QUADS = True  # all the neurons in sorted quads
            quads = Projection(parts, n_features)
            F_quads = quads(X)
            assert quads._quads is not None and quads._tiles is None
    finally:
        kernels._TILES, kernels._QUADS = saved
    for got in (F_quads, _quads_portable(quads, X)[:, :total]):
        np.testing.assert_array_equal(got, expected)
        np.testing.assert_array_equal(np.signbit(got), np.signbit(expected))
    np.testing.assert_array_equal(F, expected)
    for part, (lo, hi) in zip(parts_F, ranges):
        np.testing.assert_array_equal(part, expected[:, lo:hi])
    # the signs of zero sums too (assert_array_equal takes -0.0 for 0.0)
    np.testing.assert_array_equal(np.signbit(F), np.signbit(expected))
    # the compiled loop, which the CPUs with AVX2 but not AVX-512 trade for
    # its AVX2 twin (the default above): the same bits
    steps, offsets = projection._tile_layout()
    n_groups = projection.n_groups
    compiled_loop = np.empty((n_samples, n_groups * _ckernels.LANES), np.float32)
    with np.errstate(over="ignore"):
        _ckernels.project_tiles(kernels._sample_tiles(X), n_samples, n_features, steps, offsets,
                                n_groups, 0, n_groups, compiled_loop, True)
    np.testing.assert_array_equal(compiled_loop[:, :total], expected)
    np.testing.assert_array_equal(np.signbit(compiled_loop[:, :total]), np.signbit(expected))


def _quads_portable(projection, X):
    # project_quads' portable loop on the projection's quad layout
    from skdroso._core import _ckernels

    steps, offsets, neurons = projection._quad_layout()
    F = np.empty((len(X), projection.n_groups * _ckernels.LANES), np.float32)
    with np.errstate(over="ignore"):
        _ckernels.project_quads(kernels._sample_tiles(X), len(X), projection.n_features, steps,
                                offsets, neurons, projection.n_groups, F, True)
    return F


@needs_kernels
@pytest.mark.parametrize("n_features, n_neurons", [(300, 150), (1000, 200), (2048, 192)])
def test_quad_projection_sorts_many_windows_and_blocks(n_features, n_neurons):
    # quads chosen in several windows of neurons and blocks of pixels: each
    # neuron of the layout once a block, the quads' first neurons with the
    # most pixels, padding only where counts differ; the sums' bits
    from skdroso._core import _ckernels

    rng = np.random.default_rng(n_neurons)
    parts = list(fly_projection_indices(n_features, n_neurons, 0.1, [3, 4, 5]))
    X = (rng.standard_normal((70, n_features)) * 100).astype(np.float32)
    projection = Projection(parts, n_features)
    steps, offsets, neurons = projection._quad_layout()
    width = projection.n_groups * _ckernels.LANES
    n_blocks = -(-n_features // _ckernels.QUAD_BLOCK)
    by_block = neurons.reshape(n_blocks, -1)
    for b in range(n_blocks):
        np.testing.assert_array_equal(np.sort(by_block[b]), np.arange(width))
    lengths = np.diff(offsets)
    pixels = 3 * n_neurons * parts[0].shape[1]
    assert int(lengths.sum()) * 4 < 1.1 * pixels  # against project_tiles' quarter more
    expected = numpy_reference(Projection, parts, n_features)(X)
    saved, kernels._QUADS = kernels._QUADS, True
    try:
        F = projection(X)
    finally:
        kernels._QUADS = saved
    np.testing.assert_array_equal(F, expected)
    np.testing.assert_array_equal(_quads_portable(projection, X)[:, : 3 * n_neurons], expected)


@needs_kernels
def test_raw_quad_kernels_check_their_input():
    from skdroso._core import _ckernels

    projection = Projection(list(fly_projection_indices(300, 16, 0.2, [1])), 300)
    steps, offsets, neurons = projection._quad_layout()
    G = projection.n_groups
    tiles = kernels._sample_tiles(np.ones((9, 300), np.float32))
    F = np.empty((9, G * _ckernels.LANES), np.float32)
    with pytest.raises(ValueError, match="offsets"):
        _ckernels.project_quads(tiles, 9, 300, steps, offsets[:-1], neurons, G, F)
    with pytest.raises(ValueError, match="neurons"):
        _ckernels.project_quads(tiles, 9, 300, steps, offsets, neurons[:-1], G, F)
    with pytest.raises(ValueError, match="XT"):
        _ckernels.project_quads(tiles[:, :-1], 9, 300, steps, offsets, neurons, G, F)
    with pytest.raises(ValueError, match="n_groups >= 1"):
        _ckernels.project_quads(tiles, 9, 300, steps, offsets, neurons, 0, F)
    with pytest.raises(ValueError, match="n_features < 65536"):
        _ckernels.quad_layout(projection._layout, projection.c, G, 16, 70000, offsets, neurons,
                              steps)
    # a damaged layout (steps past the end, neurons outside the row) reads
    # and writes nothing outside the buffers
    bad_offsets = offsets.copy()
    bad_offsets[1:] = 10**9
    bad_neurons = np.full_like(neurons, 10**6)
    _ckernels.project_quads(tiles, 9, 300, steps, bad_offsets, bad_neurons, G, F)


@needs_kernels
def test_projection_of_unordered_indices_keeps_their_order():
    # the tiles add each neuron's pixels in ascending order: indices in
    # another order of summation take the lanes kernel, which keeps it
    rng = np.random.default_rng(0)
    parts = [ix[:, ::-1].copy() for ix in fly_projection_indices(300, 16, 0.3, [1, 2])]
    projection = Projection(parts, 300)
    assert projection.compiled and not projection._ascending
    X = (rng.standard_normal((40, 300)) * 1e6).astype(np.float32)
    np.testing.assert_array_equal(projection(X), numpy_reference(Projection, parts, 300)(X))
    assert projection._tiles is None and projection._quads is None


@needs_kernels
@pytest.mark.parametrize("n_neurons", [5, 8, 24, 31, 32, 40, 57, 72])
def test_frame_projection_groups_and_parts_are_the_sparse_product(n_neurons):
    # one frame: groups of LANES neurons four at a time (AVX2 gathers) and
    # the ragged rest (the portable loop); any part (lo, hi) of the neurons
    rng = np.random.default_rng(n_neurons)
    parts = fly_projection_indices(300, n_neurons, 0.2, [7, 8])
    X = rng.random((3, 300), dtype=np.float32)
    projection = Projection(list(parts), 300)
    reference = numpy_reference(Projection, list(parts), 300)
    total = 2 * n_neurons
    for n_samples in (1, 3):
        F = project(X[:n_samples], projection)
        np.testing.assert_array_equal(F, project(X[:n_samples], reference))
        for lo, hi in [(0, total), (1, total - 1), (n_neurons, total), (3, 4)]:
            np.testing.assert_array_equal(project(X[:n_samples], projection, (lo, hi)),
                                          F[:, lo:hi])
            np.testing.assert_array_equal(project(X[:n_samples], reference, (lo, hi)),
                                          F[:, lo:hi])
    with pytest.raises(ValueError, match=r"neurons must be \(lo, hi\)"):
        projection(X, (4, total + 1))


@needs_kernels
@pytest.mark.parametrize("n_neurons", [5, 32, 57, 72])  # whole blocks of 4 groups and the rest
@pytest.mark.parametrize("values", ["uniform", "signed zeros", "wide"])
def test_frame_projection_loops_give_the_same_bits(n_neurons, values):
    # each loop of project_one, whichever this CPU runs: the portable loop,
    # AVX2 gathers and AVX2 loads (where the CPU has AVX2), the scalar loop
    # and its bextr twin (where the CPU has BMI1),
    # against the sparse product, signed zeros and sums that cancel included
    from skdroso._core import _ckernels

    rng = np.random.default_rng(n_neurons)
    parts = list(fly_projection_indices(300, n_neurons, 0.2, [7, 8]))
    if values == "uniform":
        X = rng.random((3, 300), dtype=np.float32)
    elif values == "signed zeros":
        X = rng.choice(np.array([-0.0, 0.0, 1.0, -1.0, 0.5], np.float32), (3, 300))
    else:
        X = (rng.standard_normal((3, 300)) * 10.0 ** rng.integers(-30, 30)).astype(np.float32)
    projection = Projection(parts, 300)
    with np.errstate(over="ignore"):
        expected = np.asarray(numpy_reference(Projection, parts, 300)(X))
    n_groups = projection.n_groups
    assert _ckernels.FRAME_PATH in (1, 2, 4, 5)
    for path in (0, 1, 2, 3, 4, 5):
        F = np.empty((3, n_groups * _ckernels.LANES), np.float32)
        _ckernels.project_one(X, 3, 300, projection._layout, projection.c, n_groups, F, path)
        np.testing.assert_array_equal(F[:, : 2 * n_neurons], expected)
        np.testing.assert_array_equal(np.signbit(F[:, : 2 * n_neurons]), np.signbit(expected))
    with pytest.raises(ValueError, match="path must be 0 to 5"):
        _ckernels.project_one(X, 3, 300, projection._layout, projection.c, n_groups, F, 6)


@needs_kernels
@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    shape=st.tuples(st.integers(1, 6), st.integers(2, 300)),
    values=st.sampled_from(["normal", "ties", "equal", "signed zeros", "huge"]),
    k_fraction=st.floats(0.0, 1.0),
)
def test_compiled_top_k_is_the_reference_and_the_rule(seed, shape, values, k_fraction):
    rng = np.random.default_rng(seed)
    n_rows, n = shape
    k = min(n, 1 + int(k_fraction * n))
    if values == "normal":
        F = rng.standard_normal(shape)
    elif values == "ties":
        F = rng.integers(0, 3, shape).astype(float)  # many values equal the k-th
    elif values == "equal":
        F = np.full(shape, rng.standard_normal())  # keys that share every bit
    elif values == "signed zeros":
        F = rng.choice([-0.0, 0.0, 1.0, -1.0], shape)  # -0 and +0 tie
    else:
        F = rng.choice([np.inf, -np.inf, 3e38, -3e38, 1.0], shape)
    F = F.astype(np.float32)
    O = top_k(F, k)
    assert O.dtype == bool and O.shape == shape
    np.testing.assert_array_equal(O, numpy_reference(top_k, F, k))
    if k < n:
        # the portable bit steps where the AVX-512 masks would run
        from skdroso._core import _ckernels

        portable = np.empty(shape, np.uint8)
        _ckernels.top_k(F, n_rows, n, k, portable, True)
        np.testing.assert_array_equal(portable.view(bool), O)
    # the rule itself: the first k of a stable sort by decreasing value
    for row, o in zip(F, O):
        order = sorted(range(n), key=lambda j: -float(row[j]))
        assert set(np.flatnonzero(o)) == set(order[:k])


@needs_kernels
@pytest.mark.parametrize("row, k", [
    ([2.0, 2.0, 1.0, 1.0, 0.0], 2),  # the k largest tie among themselves
    ([3.0, 1.0, 1.0, 1.0, 0.5], 1),  # one key above the rest: the first bit decides
    ([1.0, 1.0 + 2**-23, 1.0, 1.0 + 2**-22, 1.0], 2),  # the last bits decide
    ([1.0, 1.0, 1.0, 1.0 + 2**-23, 1.0], 3),  # no exact k: ties at the k-th, in index order
])
def test_top_k_stopping_when_exactly_k_keys_reach_the_threshold(row, k):
    # the portable loop stops once exactly k keys are at or above the
    # threshold: the same ones as the full search over every bit
    from skdroso._core import _ckernels

    F = np.tile(np.array(row, np.float32), (2, 1))
    O = np.empty(F.shape, np.uint8)
    _ckernels.top_k(F, 2, F.shape[1], k, O, True)
    np.testing.assert_array_equal(O.view(bool), numpy_reference(top_k, F, k))
    order = sorted(range(len(row)), key=lambda j: -row[j])
    assert set(np.flatnonzero(O[0])) == set(order[:k])


@needs_kernels
def test_lane_projection_memory_is_two_bytes_per_connection():
    parts = fly_projection_indices(2048, 192, 0.1, list(range(64)))
    lanes = Projection(list(parts), 2048)
    assert lanes.compiled and lanes.nbytes == 64 * 192 * 205 * 2
    # the reference: a float32 weight and an int32 index per connection, and indptr
    reference = numpy_reference(Projection, list(parts), 2048)
    assert reference.nbytes == 64 * 192 * 205 * 8 + (64 * 192 + 1) * 4


@needs_kernels
def test_lane_projection_rejects_overflow_like_the_reference():
    parts = fly_projection_indices(50, 8, 0.5, [1])
    X = np.full((1, 50), 3e37, dtype=np.float32)
    with pytest.raises(ValueError, match="overflows float32"):
        project(X, Projection(list(parts), 50))
    with pytest.raises(ValueError, match="overflows float32"):
        project(X, numpy_reference(Projection, list(parts), 50))


def _unit_layers(weights):
    # logits with scale 1 and bias 0: the integer sums themselves
    n_members, _, n_classes = weights.shape
    return Int8Layers(weights, np.ones(n_members), np.zeros((n_members, n_classes)))


@needs_kernels
@pytest.mark.parametrize("n_active", [1, 255, 256, 257, 600])
def test_int8_layers_exact_in_int16_and_int32(n_active):
    # above 255 ones, int16 could overflow (257 weights of -128 sum to
    # -2**15 - 128): the kernels switch to int32
    rng = np.random.default_rng(n_active)
    n_neurons = 600
    weights = np.full((2, n_neurons, 3), 127, dtype=np.int8)
    weights[1] = -128
    codes = np.zeros((40, 2, n_neurons), dtype=bool)  # batches too: the reference uses BLAS there
    for s in range(40):
        for m in range(2):
            codes[s, m, rng.choice(n_neurons, n_active, replace=False)] = True
    layers = _unit_layers(weights)
    assert layers.compiled
    sums = layers(codes)
    for kernel in ("rows", "stream"):  # the frames' kernels, on a few codes
        with logits_kernel(kernel):
            np.testing.assert_array_equal(layers(codes[:3]), sums[:, :3])
    reference = numpy_reference(_unit_layers, weights)
    for rows in (slice(0, 3), slice(None)):  # the reference's gathers, then BLAS
        np.testing.assert_array_equal(reference(codes[rows]), sums[:, rows])
    expected = np.einsum("smj,mjk->msk", codes.astype(np.int64), weights.astype(np.int64))
    np.testing.assert_array_equal(sums, expected.astype(np.float32))
    assert sums[0, 0, 0] == 127 * n_active


@contextmanager
def logits_kernel(name):
    """Int8Layers' compiled logits: the row sums (a block of classes at a time, or
    "stream": each row read whole), the tables of subset sums, the dot products,
    AMX tiles or AVX2's madd."""
    from skdroso._core import _ckernels

    if name in ("dot", "amx") and not _ckernels.DOT:
        pytest.skip("this CPU has no AVX-512 VNNI: the dot-product kernels never run here")
    if name == "amx" and not _ckernels.amx():
        pytest.skip("this CPU (or its kernel) has no AMX-INT8 tiles: logits_amx never runs here")
    if name == "madd" and not _ckernels.MADD:
        pytest.skip("this CPU has no AVX2: logits_madd's AVX2 loop never runs here")
    if name in ("stream", "tables") and not _ckernels.STREAM:
        pytest.skip(f"this CPU has no AVX2: logits_{name}'s AVX2 loop never runs here")
    saved = (kernels._DOT_MIN_ROWS, kernels._AMX_MIN_ROWS, kernels._MADD_MIN_ROWS,
             kernels._STREAM, kernels._TABLES_MIN_ROWS)
    kernels._DOT_MIN_ROWS = 0 if name in ("dot", "amx") else 2**62
    kernels._AMX_MIN_ROWS = 0 if name == "amx" else 2**62
    kernels._MADD_MIN_ROWS = 0 if name == "madd" else 2**62
    kernels._STREAM = name == "stream"
    kernels._TABLES_MIN_ROWS = 0 if name == "tables" else 2**62
    try:
        yield
    finally:
        (kernels._DOT_MIN_ROWS, kernels._AMX_MIN_ROWS, kernels._MADD_MIN_ROWS,
         kernels._STREAM, kernels._TABLES_MIN_ROWS) = saved


@needs_kernels
@pytest.mark.parametrize("kernel", ["rows", "stream", "tables", "dot", "amx", "madd"])
@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    # members, neurons (quads and ragged ends), classes (blocks of 256, 128,
    # 64, vectors of 16 and ragged ends), samples (blocks of 8 and ragged ends)
    shape=st.tuples(st.integers(1, 4), st.integers(1, 50), st.integers(1, 700),
                    st.integers(0, 19)),
    density=st.floats(0.0, 1.0),
)
def test_int8_layers_match_plain_loops(kernel, seed, shape, density):
    # the slow reference: the formula, one sample, member and class at a time,
    # with codes of any number of ones (the numpy path's per-member gathers)
    n_members, n_neurons, n_classes, n_samples = shape
    rng = np.random.default_rng(seed)
    weights = rng.integers(-127, 128, (n_members, n_neurons, n_classes), dtype=np.int8)
    codes = rng.random((n_samples, n_members, n_neurons)) < density
    scale = rng.uniform(1e-4, 1, n_members).astype(np.float32)
    bias = rng.standard_normal((n_members, n_classes)).astype(np.float32)
    with logits_kernel(kernel):
        fast = Int8Layers(weights, scale, bias)(codes)
    assert fast.shape == (n_members, n_samples, n_classes) and fast.dtype == np.float32
    expected = np.empty_like(fast)
    for m in range(n_members):
        for s in range(n_samples):
            rows = np.flatnonzero(codes[s, m])
            for k in range(n_classes):
                total = np.float32(sum(int(weights[m, j, k]) for j in rows))
                expected[m, s, k] = np.float32(total * scale[m]) + bias[m, k]
    np.testing.assert_array_equal(fast, expected)
    reference = numpy_reference(Int8Layers, weights, scale, bias)
    np.testing.assert_array_equal(reference(codes), expected)


@needs_kernels
@pytest.mark.parametrize("kernel", ["rows", "stream", "tables", "dot", "amx", "madd"])
def test_int8_layers_of_some_members_are_their_rows_of_all(kernel):
    # a thread's or a fused part's members: the same bits as all members' logits
    rng = np.random.default_rng(1)
    weights = rng.integers(-127, 128, (6, 23, 90), dtype=np.int8)
    scale = rng.uniform(1e-3, 1, 6).astype(np.float32)
    bias = rng.standard_normal((6, 90)).astype(np.float32)
    codes = rng.random((11, 6, 23)) < 0.4
    with logits_kernel(kernel):
        layers = Int8Layers(weights, scale, bias)
        every = layers(codes)
        for lo, hi in [(0, 1), (2, 5), (5, 6), (0, 6)]:
            np.testing.assert_array_equal(layers(codes[:, lo:hi], (lo, hi)), every[lo:hi])
        with pytest.raises(ValueError, match=r"members must be \(lo, hi\)"):
            layers(codes[:, :0], (3, 3))
        with pytest.raises(ValueError, match=r"codes of shape \(n_samples, 2, 23\)"):
            layers(codes, (1, 3))
    reference = numpy_reference(Int8Layers, weights, scale, bias)
    np.testing.assert_array_equal(reference(codes[:, 2:5], (2, 5)), every[2:5])


@needs_kernels
@pytest.mark.parametrize("n_neurons", [63, 64, 65, 192, 300])  # whole tiles of 64 and the rest
@pytest.mark.parametrize("n_samples, n_classes", [(16, 32), (17, 33), (40, 1000)])
def test_amx_tiles_give_the_row_sums_bits(n_neurons, n_samples, n_classes):
    # the tiles of 16 codes x 64 neurons x 16 classes, two of classes at a
    # time: every whole and ragged tile against the row sums
    rng = np.random.default_rng(n_neurons + n_samples)
    weights = rng.integers(-127, 128, (3, n_neurons, n_classes), dtype=np.int8)
    codes = rng.random((n_samples, 3, n_neurons)) < 0.5
    scale = rng.uniform(1e-4, 1, 3).astype(np.float32)
    bias = rng.standard_normal((3, n_classes)).astype(np.float32)
    with logits_kernel("rows"):
        expected = Int8Layers(weights, scale, bias)(codes)
    with logits_kernel("amx"):
        np.testing.assert_array_equal(Int8Layers(weights, scale, bias)(codes), expected)


@needs_kernels
@pytest.mark.parametrize("n_neurons", [1, 5, 192, 508, 509, 700])  # one and two int16 chunks
@pytest.mark.parametrize("n_samples, n_classes", [(1, 7), (4, 16), (7, 33), (13, 1000)])
def test_madd_loops_give_the_row_sums_bits(n_neurons, n_samples, n_classes):
    # logits_madd's AVX2 loop (blocks of 4 codes x 16 classes, int16 pairs
    # added over at most 127 quads, then int32) and its portable twin
    # against the row sums, with the extreme weights -128 and 127 in every
    # code's rows, so that an int16 overflow would show
    from skdroso._core import _ckernels

    rng = np.random.default_rng(n_neurons + 3 * n_samples)
    weights = rng.choice(np.array([-128, 127, -127, 5], np.int8), (3, n_neurons, n_classes),
                         p=[0.45, 0.45, 0.05, 0.05])
    weights[1] = -128  # the most negative sums
    codes = rng.random((n_samples, 3, n_neurons)) < 0.9
    codes[0, 1] = True
    scale = rng.uniform(1e-4, 1, 3).astype(np.float32)
    bias = rng.standard_normal((3, n_classes)).astype(np.float32)
    sums = np.einsum("smj,mjk->msk", codes.astype(np.int64), weights.astype(np.int64))
    expected = sums.astype(np.float32) * scale[:, None, None] + bias[:, None, :]
    layers = Int8Layers(weights, scale, bias)
    with logits_kernel("rows"):
        np.testing.assert_array_equal(layers(codes[:, :, :]), expected)
    stride = layers._padded.shape[2]
    raw = np.ascontiguousarray(codes).view(np.uint8)
    for portable in (True, False):
        if not portable and not _ckernels.MADD:
            continue
        out = np.empty(expected.shape, np.float32)
        _ckernels.logits_madd(layers._quads(), 3, n_neurons, n_classes, stride, raw, n_samples,
                              scale, bias, out, portable)
        np.testing.assert_array_equal(out, expected)


def _check_int16_rows_kernel(kernel, weights, codes, rng):
    # a kernel over the padded rows (logits_stream, logits_tables): its AVX2
    # loop where the CPU has AVX2, and its portable twin, against the exact
    # integer sums scaled and shifted as numpy does
    from skdroso._core import _ckernels

    n_members, n_neurons, n_classes = weights.shape
    scale = rng.uniform(1e-4, 1, n_members).astype(np.float32)
    bias = rng.standard_normal((n_members, n_classes)).astype(np.float32)
    sums = np.einsum("smj,mjk->msk", codes.astype(np.int64), weights.astype(np.int64))
    expected = sums.astype(np.float32) * scale[:, None, None] + bias[:, None, :]
    layers = Int8Layers(weights, scale, bias)
    raw = np.ascontiguousarray(codes).view(np.uint8)
    for portable in (True, False) if _ckernels.STREAM else (True,):
        out = np.full(expected.shape, np.nan, np.float32)
        kernel(layers._padded, n_members, n_neurons, n_classes, layers._padded.shape[2], raw,
               len(codes), scale, bias, out, portable)
        np.testing.assert_array_equal(out, expected)


@needs_kernels
@pytest.mark.parametrize("n_neurons", [1, 7, 8, 9, 192, 255, 256])  # blocks of 8 rows, ragged
@pytest.mark.parametrize("n_samples, n_classes", [(1, 1), (1, 1000), (2, 33), (3, 64), (5, 65)])
def test_stream_loops_give_the_row_sums_bits(n_neurons, n_samples, n_classes):
    # logits_stream's AVX2 loop (8 rows at a time, 16 classes a step, rows
    # prefetched ahead, the next member's too) and its portable twin against
    # the exact sums, every code full (up to the 255 ones that int16 holds)
    # of the extreme weights -128 and 127, and a member whose codes are empty
    from skdroso._core import _ckernels

    rng = np.random.default_rng(n_neurons + 7 * n_samples + n_classes)
    weights = rng.choice(np.array([-128, 127, -127, 3], np.int8), (4, n_neurons, n_classes))
    weights[1] = -128
    weights[2] = 127
    codes = rng.random((n_samples, 4, n_neurons)) < 0.7
    codes[:, 1:3] = True
    codes[:, 3] = False
    _check_int16_rows_kernel(_ckernels.logits_stream, weights, codes, rng)


@needs_kernels
@pytest.mark.parametrize("n_neurons", [1, 4, 5, 192, 193, 384, 510])  # quads, ragged, chunks
@pytest.mark.parametrize("n_samples, n_classes", [(1, 1), (7, 16), (8, 17), (9, 1000), (21, 40)])
def test_table_loops_give_the_row_sums_bits(n_neurons, n_samples, n_classes):
    # logits_tables' AVX2 loop (a quad's 16 subset sums of 16 classes built
    # in registers, 8 codes' sums side by side, the rest one by one, chunks
    # of 48 quads whose sums continue from the last chunk's, masked stores
    # in the last block of classes) and its portable twin against the exact
    # sums, with the extreme weights; codes of up to 255 ones in int16, more
    # through the int32 row sums
    from skdroso._core import _ckernels

    rng = np.random.default_rng(n_neurons + 11 * n_samples + n_classes)
    weights = rng.choice(np.array([-128, 127, -127, 3], np.int8), (3, n_neurons, n_classes))
    weights[1] = -128
    codes = rng.random((n_samples, 3, n_neurons)) < 0.4
    codes[:, 1, :255] = True
    codes[-1, 2] = n_neurons > 255  # past int16's 255 ones where there are neurons for it
    _check_int16_rows_kernel(_ckernels.logits_tables, weights, codes, rng)


@needs_kernels
def test_int8_layers_pad_rows_to_the_kernel_alignment():
    weights = np.arange(2 * 3 * 70, dtype=np.int64).reshape(2, 3, 70).astype(np.int8)
    layers = _unit_layers(weights)
    np.testing.assert_array_equal(layers.weights, weights)
    assert layers.weights.base.shape == (2, 3, 128) and not layers.weights.base[..., 70:].any()
    assert layers.nbytes == 2 * 3 * 128 + 2 * 4 + 2 * 70 * 4
    assert numpy_reference(_unit_layers, weights).weights.base is None


def test_int8_layers_reject_mismatched_input():
    with pytest.raises(ValueError, match="needs int8 weights"):
        _unit_layers(np.zeros((2, 5, 3), dtype=np.int16))
    layers = _unit_layers(np.zeros((2, 5, 3), dtype=np.int8))
    with pytest.raises(ValueError, match=r"boolean codes of shape \(n_samples, 2, 5\)"):
        layers(np.zeros((1, 3, 5), bool))
    with pytest.raises(ValueError, match="boolean codes"):
        layers(np.zeros((1, 2, 5), np.uint8))


@needs_kernels
def test_raw_kernels_check_buffer_lengths():
    from skdroso._core import _ckernels

    X = np.zeros((2, 10), np.float32)
    lanes = np.zeros((1, 3, _ckernels.LANES), np.uint16)
    F = np.zeros((2, _ckernels.LANES), np.float32)
    with pytest.raises(ValueError, match="X has 80 bytes, expected 120"):
        _ckernels.project_one(X, 3, 10, lanes, 3, 1, F)
    with pytest.raises(ValueError, match="F has"):
        _ckernels.project_many(np.zeros((10, 64), np.float32), 2, 10, lanes, 3, 1,
                               np.zeros(3, np.float32))
    one, zero = np.ones(1, np.float32), np.zeros(3, np.float32)
    # the row sums, the rows read whole and the tables share their checks
    for rows in (_ckernels.logits, _ckernels.logits_stream, _ckernels.logits_tables):
        with pytest.raises(ValueError, match="codes has"):
            rows(np.zeros(128, np.int8), 1, 2, 3, 64, np.zeros(3, np.uint8), 1, one, zero, zero)
        with pytest.raises(ValueError, match="stride a multiple of 64"):
            rows(np.zeros(6, np.int8), 1, 2, 3, 3, np.zeros(2, np.uint8), 1, one, zero, zero)
        with pytest.raises(TypeError):  # read-only output
            rows(np.zeros(128, np.int8), 1, 2, 3, 64, np.zeros(2, np.uint8), 1, one, zero,
                 zero.tobytes())
    mix = kernels._SPLITMIX64_C.copy()
    with pytest.raises(ValueError, match="splitmix64 has 40 bytes, expected 48"):
        _ckernels.floyd_indices(mix[:5], np.zeros(1, np.uint64), 1, 2, 4, 2,
                                np.zeros(4, np.int32))
    mix[4] = 64
    with pytest.raises(ValueError, match="shifts must be below 64"):
        _ckernels.floyd_indices(mix, np.zeros(1, np.uint64), 1, 2, 4, 2, np.zeros(4, np.int32))
    with pytest.raises(TypeError):
        _ckernels.project_one(X, 2, 10, lanes, 3, 1, F.tobytes())  # read-only output
    if _ckernels.DOT:
        with pytest.raises(ValueError, match="W has 128 bytes, expected 512"):
            _ckernels.logits_dot(np.zeros(128, np.int8), 1, 5, 3, 64, np.zeros(5, np.uint8), 1,
                                 one, zero, zero)
        with pytest.raises(ValueError, match="stride a multiple of 64"):
            _ckernels.logits_dot(np.zeros(12, np.int8), 1, 2, 3, 3, np.zeros(2, np.uint8), 1,
                                 one, zero, zero)
        if _ckernels.amx():
            with pytest.raises(ValueError, match="W has 128 bytes, expected 512"):
                _ckernels.logits_amx(np.zeros(128, np.int8), 1, 5, 3, 64, np.zeros(5, np.uint8),
                                     1, one, zero, zero)
        else:
            with pytest.raises(RuntimeError, match="AMX-INT8"):
                _ckernels.logits_amx(np.zeros(512, np.int8), 1, 5, 3, 64, np.zeros(5, np.uint8),
                                     1, one, zero, zero)
    else:
        with pytest.raises(RuntimeError, match="AVX-512 VNNI"):
            _ckernels.logits_dot(np.zeros(512, np.int8), 1, 5, 3, 64, np.zeros(5, np.uint8), 1,
                                 one, zero, zero)
    with pytest.raises(ValueError, match="offsets has 8 bytes, expected 16"):
        _ckernels.tile_layout(lanes, 3, 1, 8, 10, np.zeros(1, np.int64), np.zeros(0, np.uint16))
    with pytest.raises(ValueError, match="n_neurons <= n_groups"):
        _ckernels.tile_layout(lanes, 3, 1, 9, 10, np.zeros(2, np.int64), np.zeros(0, np.uint16))
    with pytest.raises(ValueError, match="XT has"):
        _ckernels.project_tiles(X, 2, 10, np.zeros(8, np.uint16), np.zeros(2, np.int64), 1, 0, 1,
                                F)
    with pytest.raises(ValueError, match="0 <= g0 < g1 <= n_groups"):
        _ckernels.project_tiles(X, 2, 10, np.zeros(8, np.uint16), np.zeros(2, np.int64), 1, 1, 1,
                                F)
    with pytest.raises(ValueError, match="O has 5 bytes, expected 6"):
        _ckernels.top_k(np.zeros(6, np.float32), 2, 3, 1, np.zeros(5, np.uint8))
    with pytest.raises(ValueError, match="need 1 <= k < n"):
        _ckernels.top_k(np.zeros(6, np.float32), 2, 3, 3, np.zeros(6, np.uint8))
    with pytest.raises(ValueError, match="scores has"):
        _ckernels.vote_members(np.zeros(5, np.float32), 1, 1, 6, 1, np.zeros(6, np.float32))
    with pytest.raises(ValueError, match="block has"):
        _ckernels.vote_members(np.zeros(6, np.float32), 1, 1, 6, 1, np.zeros(5, np.float32))
    with pytest.raises(ValueError, match="r >= 0"):
        _ckernels.vote_members(np.zeros(6, np.float32), 1, 1, 6, -1, np.zeros(6, np.float32))


@needs_kernels
@settings(max_examples=60, deadline=None)
@given(
    seeds=st.lists(st.integers(0, 2**63 - 1), min_size=1, max_size=4),
    n_neurons=st.integers(1, 30),
    n_features=st.integers(1, 3000),
    ratio=st.floats(0.0005, 1.0),
)
def test_compiled_floyd_draws_the_reference_pixels(seeds, n_neurons, n_features, ratio):
    # both sorting strategies of the kernel (scan of the pixels, insertion sort)
    seeds = np.array(seeds, dtype=np.uint64)
    c = n_connections(n_features, ratio)
    fast = floyd_indices(seeds, n_neurons, n_features, c)
    assert fast.dtype == np.int32 and fast.shape == (len(seeds), n_neurons, c)
    reference = numpy_reference(floyd_indices, seeds, n_neurons, n_features, c)
    np.testing.assert_array_equal(fast, reference)


@needs_kernels
@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_members=st.integers(1, 20),
    n_queries=st.integers(0, 5),
    n_places=st.integers(1, 40),
    r=st.integers(0, 45),
    ties=st.booleans(),
)
def test_compiled_vote_adds_like_the_reference(seed, n_members, n_queries, n_places, r, ties):
    rng = np.random.default_rng(seed)
    if ties:
        # equal maxima: both must open the window at the first one
        scores = rng.integers(0, 3, (n_members, n_queries, n_places)).astype(np.float32) / 4
    else:
        scores = rng.dirichlet(np.ones(n_places), (n_members, n_queries)).astype(np.float32)
    f = range_vote(scores, r)
    assert f.dtype == np.float32
    np.testing.assert_array_equal(f, numpy_reference(range_vote, scores, r))


@needs_kernels
def test_compiled_vote_blocks_members_like_the_reference():
    # float sums depend on their order: 20 members span three blocks of 8
    rng = np.random.default_rng(0)
    scores = rng.random((20, 7, 300), dtype=np.float32) * 10.0 ** rng.integers(-8, 8, (20, 1, 1))
    assert 20 > 2 * _MEMBER_BLOCK
    for r in (0, 5, 298, 299, 10**6):
        np.testing.assert_array_equal(range_vote(scores, r), numpy_reference(range_vote, scores, r))


@needs_kernels
@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 3000), seed=st.integers(0, 2**32 - 1), scale=st.integers(-20, 20))
def test_compiled_pairwise_sum_is_numpys(n, seed, scale):
    # the fused vote's row sums must be numpy's to the bit: its pairwise order
    from skdroso._core import _ckernels

    rng = np.random.default_rng(seed)
    rows = (rng.standard_normal((3, n)) * 2.0**scale).astype(np.float32)
    for row, total in zip(rows, rows.sum(axis=1, keepdims=True)[:, 0]):
        assert np.float32(_ckernels.pairwise_sum(row, n)) == total


def _random_logits(rng, shape, ties=False):
    if ties:
        # equal logits: equal maxima, and the first opens the window on both paths
        return rng.integers(-2, 3, shape).astype(np.float32)
    return (rng.standard_normal(shape) * 10.0 ** rng.integers(-2, 3)).astype(np.float32)


@needs_kernels
@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    shape=st.tuples(st.integers(1, 20), st.integers(1, 4), st.integers(1, 300)),
    r=st.integers(0, 310),
    ties=st.booleans(),
)
def test_compiled_softmax_vote_is_softmax_then_vote(seed, shape, r, ties):
    logits = _random_logits(np.random.default_rng(seed), shape, ties)
    scores = logits.copy()
    f = softmax_vote(scores, r)
    expected_scores = logits.copy()
    expected = numpy_reference(softmax_vote, expected_scores, r)
    assert f.dtype == np.float32
    np.testing.assert_array_equal(f, expected)
    np.testing.assert_array_equal(scores, expected_scores)  # the softmax, in place


@needs_kernels
@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    shape=st.tuples(st.integers(1, 5), st.integers(1, 4), st.integers(1, 300)),
    ties=st.booleans(),
)
def test_compiled_softmax_rows_is_the_softmax(seed, shape, ties):
    logits = _random_logits(np.random.default_rng(seed), shape, ties)
    scores = softmax_rows(logits.copy())
    assert scores.dtype == np.float32 and scores.shape == shape
    expected = softmax(logits.reshape(-1, shape[-1])).reshape(shape)
    np.testing.assert_array_equal(scores, expected)
    np.testing.assert_array_equal(numpy_reference(softmax_rows, logits.copy()), expected)


@needs_kernels
@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    shape=st.tuples(st.integers(1, 20), st.integers(1, 4), st.integers(1, 60)),
    r=st.integers(0, 70),
    part_bytes=st.sampled_from([1, 500, 10**9]),
    ties=st.booleans(),
)
def test_streamed_softmax_vote_is_softmax_then_vote(seed, shape, r, part_bytes, ties):
    # the logits handed over a part of members at a time (one member, a few,
    # all): the bits of the softmax of all of them, then the vote
    logits = _random_logits(np.random.default_rng(seed), shape, ties)
    asked = []

    def member_logits(lo, hi):
        asked.append((lo, hi))
        return logits[lo:hi].copy()

    saved, kernels._PART_BYTES = kernels._PART_BYTES, part_bytes
    try:
        f = streamed_softmax_vote(member_logits, shape, r)
    finally:
        kernels._PART_BYTES = saved
    np.testing.assert_array_equal(f, numpy_reference(softmax_vote, logits.copy(), r))
    # every member once, in order
    assert [m for lo, hi in asked for m in range(lo, hi)] == list(range(shape[0]))


@needs_kernels
def test_compiled_softmax_vote_needs_writable_scores():
    from skdroso._core import _ckernels

    scores = np.zeros(6, np.float32)
    with pytest.raises(TypeError):
        _ckernels.normalise_vote_members(scores.tobytes(), 1, 1, 6, 1, np.zeros(6, np.float32))
    with pytest.raises(ValueError, match="A has 24 bytes, expected 28"):
        _ckernels.shift_rows(scores, 1, 7)


def _plain_normalise_vote(E, r):
    # the fused normalisation and vote of one member's rows, in plain loops
    # over the formulas: each row divided by its (numpy, pairwise) sum, the
    # window of the first argmax of the quotients added
    block = np.zeros(E.shape, dtype=np.float32)
    with np.errstate(all="ignore"):
        for row, out in zip(E, block):
            row /= row.sum()
            best = int(np.argmax(row))
            for i in range(max(0, best - r), min(len(row), best + r + 1)):
                out[i] += row[i]
    return block


# values of a row for the fused vote's argmax: near-ties of the peak that the
# division may or may not merge, and the rows it leaves to the plain scan
_PEAK = np.float32(0.7)
_NEAR = [np.nextafter(_PEAK, np.float32(0), dtype=np.float32)]
for _ in range(7):
    _NEAR.append(np.nextafter(_NEAR[-1], np.float32(0), dtype=np.float32))
_SPECIAL = [np.float32(v) for v in (0.0, -0.0, -0.5, np.nan, np.inf, 1e-40, 3e38)]


@needs_kernels
@settings(max_examples=150, deadline=None)
@given(
    kinds=st.lists(st.integers(0, 11), min_size=1, max_size=300),
    seed=st.integers(0, 2**32 - 1),
    special=st.booleans(),
    scale=st.sampled_from([1.0, 2.0**-120, 2.0**100]),
    r=st.integers(0, 310),
)
def test_fused_normalise_vote_finds_the_argmax_of_the_quotients(kinds, seed, special, scale, r):
    # the compiled vote finds each row's best place before dividing it: the
    # same place, the same quotients and the same window's additions as
    # dividing first, even where the division merges or keeps near-ties
    from skdroso._core import _ckernels

    rng = np.random.default_rng(seed)
    values = []
    for kind in kinds:
        if kind == 0:
            values.append(_PEAK)
        elif kind <= len(_NEAR):
            values.append(_NEAR[kind - 1])
        elif kind == 9 and special:
            values.append(_SPECIAL[rng.integers(len(_SPECIAL))])
        else:
            values.append(np.float32(rng.random()) * _PEAK)
    block = np.zeros((2, len(values)), dtype=np.float32)
    with np.errstate(all="ignore"):  # 3e38 scaled up: inf, on both paths
        E = np.array([values, values[::-1]], dtype=np.float32) * np.float32(scale)
        expected = _plain_normalise_vote(E.copy(), r)
        scores = E.copy()
        _ckernels.normalise_vote_members(scores, 1, 2, E.shape[1], r, block)
        np.testing.assert_array_equal(block, expected)
        np.testing.assert_array_equal(scores, E / E.sum(axis=1, keepdims=True))


@needs_kernels
def test_compiled_floyd_rejects_impossible_sizes():
    with pytest.raises(ValueError, match="need 1 <= c <= n_features"):
        floyd_indices(np.zeros(1, np.uint64), 3, 10, 11)


def test_stack_falls_back_where_the_kernels_do_not_apply():
    # more pixels than uint16 indices address: scipy's product, same answers
    parts = fly_projection_indices(70000, 4, 0.001, [9])
    args = (list(parts), 70000, 2, np.ones((1, 4, 3), np.int8), np.ones(1, np.float32),
            np.zeros((1, 3), np.float32))
    stack = FlyStack(*args)
    assert not stack.compiled
    X = np.random.default_rng(0).random((3, 70000), dtype=np.float32)
    np.testing.assert_array_equal(stack.logits(X), numpy_reference(stack.logits, X))


def test_numpy_backend_is_scoped_and_checked():
    before = kernels.compiled()
    with kernels.backend("numpy"):
        assert not kernels.compiled()
        with kernels.backend("auto"):
            assert kernels.compiled() == available()
    assert kernels.compiled() == before
    with pytest.raises(ValueError, match="'auto', 'numpy' or 'blas'"):
        with kernels.backend("cuda"):
            pass


@needs_kernels
def test_splitmix64_constants_are_the_compiled_ones():
    # the numpy reference and C draw the same pixels only with the same mixing
    seeds = np.arange(5, dtype=np.uint64) * np.uint64(0x123456789)
    np.testing.assert_array_equal(
        floyd_indices(seeds, 3, 5000, 40), numpy_reference(floyd_indices, seeds, 3, 5000, 40)
    )


def test_splitmix64_constants_are_the_published_ones():
    # Vigna's splitmix64.c: its first outputs from the state 0 (golden increments)
    golden = np.uint64(kernels.SPLITMIX64_GOLDEN)
    with np.errstate(over="ignore"):
        states = np.arange(1, 4, dtype=np.uint64) * golden
    assert [hex(int(v)) for v in splitmix64(states)] == [
        "0xe220a8397b1dcdaf", "0x6e789e6aa1b965f4", "0x6c45d188009454f",
    ]


@needs_kernels
def test_compiled_floyd_uses_the_constants_it_is_given():
    # the C kernel holds no constant of its own: other constants, other pixels
    from skdroso._core import _ckernels

    seeds = np.arange(3, dtype=np.uint64)
    out = np.empty((3, 4, 5), np.int32)
    mix = kernels._SPLITMIX64_C.copy()
    _ckernels.floyd_indices(mix, seeds, 3, 4, 50, 5, out)
    np.testing.assert_array_equal(out, numpy_reference(floyd_indices, seeds, 4, 50, 5))
    mix[1] += np.uint64(2)
    _ckernels.floyd_indices(mix, seeds, 3, 4, 50, 5, out)
    assert not np.array_equal(out, numpy_reference(floyd_indices, seeds, 4, 50, 5))


@needs_kernels
@pytest.mark.parametrize(
    "estimator",
    [
        DrosoNetClassifier(n_neurons=37, max_iter=3, random_state=0),
        FlyNetClassifier(max_iter=3, random_state=0),
        VotingDrosoEnsemble(
            DrosoNetClassifier(n_neurons=24, max_iter=3), n_estimators=5, random_state=0
        ),
    ],
    ids=["DrosoNet", "FlyNet", "Voting"],
)
def test_estimators_predict_the_same_with_and_without_kernels(estimator, monkeypatch):
    rng = np.random.default_rng(0)
    X = rng.random((40, 120), dtype=np.float32)
    y = np.arange(40)
    estimator.fit(X, y)
    X_query = X + np.float32(0.1) * rng.standard_normal(X.shape, dtype=np.float32)
    fast = estimator.predict_proba(X_query)
    assert estimator._stack().compiled
    monkeypatch.setattr("skdroso._core.kernels._ckernels", None)
    estimator._reset_derived_state()
    assert not estimator._stack().compiled  # and the pixels are drawn by numpy
    np.testing.assert_array_equal(estimator.predict_proba(X_query), fast)


# ---- the trainer's products on binary codes, and its Adam step ----


def _bits(a):
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


def _subset_sum_loops(B, D, bias):
    """binary_product by its definition, in plain loops of float32 additions."""
    n_rows, n_bits = B.shape
    n_out = D.shape[1]
    n_groups = -(-n_bits // GROUP_BITS)
    out = np.zeros((n_rows, n_out), dtype=np.float32)
    for c in range(n_out):
        tables = []
        for g in range(n_groups):
            T = [np.float32(0.0)] * (1 << GROUP_BITS)
            for t in range(GROUP_BITS):
                k = g * GROUP_BITS + t
                w = D[k, c] if k < n_bits else np.float32(0.0)
                for v in range(1 << t, 2 << t):
                    T[v] = np.float32(T[v - (1 << t)] + w)
            tables.append(T)
        for i in range(n_rows):
            acc = np.float32(0.0)
            for g in range(n_groups):
                bits = B[i, g * GROUP_BITS : (g + 1) * GROUP_BITS]
                acc = np.float32(acc + tables[g][int(sum(int(x) << t for t, x in enumerate(bits)))])
            out[i, c] = acc if bias is None else np.float32(acc + bias[c])
    return out


def _product_loops():
    """The compiled loops of binary_product to compare beside the best one."""
    from skdroso._core import _ckernels

    return ["portable"] + (["avx2"] if _ckernels.AVX2_PRODUCT else [])


def _binary_case(rng, n_rows, n_bits, n_out, kind):
    if kind == "random":
        B = rng.random((n_rows, n_bits)) < 0.5
    elif kind == "zeros":
        B = np.zeros((n_rows, n_bits), dtype=bool)
    elif kind == "ones":
        B = np.ones((n_rows, n_bits), dtype=bool)
    else:  # tied: few distinct rows and values
        B = rng.random((2, n_bits))[rng.integers(0, 2, n_rows)] < 0.5
    if kind == "tied":
        D = rng.integers(-2, 3, (n_bits, n_out)).astype(np.float32) / 4
    else:
        D = rng.standard_normal((n_bits, n_out)).astype(np.float32)
    return B, D


@needs_kernels
@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_rows=st.integers(1, 70),  # blocks of 4 rows
    n_bits=st.integers(1, 300),  # groups of 4 bits, chunks of 16 and 32 groups
    n_out=st.integers(1, 40),  # 16 columns a table row, vectors of 8 and 16
    kind=st.sampled_from(["random", "zeros", "ones", "tied"]),
    with_bias=st.booleans(),
)
def test_binary_product_gives_the_references_bits(seed, n_rows, n_bits, n_out, kind, with_bias):
    rng = np.random.default_rng(seed)
    B, D = _binary_case(rng, n_rows, n_bits, n_out, kind)
    bias = rng.standard_normal(n_out).astype(np.float32) if with_bias else None
    packed = pack_codes(B)
    fast = binary_product(packed, n_bits, D, bias)
    reference = numpy_reference(binary_product, packed, n_bits, D, bias)
    assert fast.shape == (n_rows, n_out) and fast.dtype == np.float32
    np.testing.assert_array_equal(_bits(fast), _bits(reference))
    # each loop where the best one would run (AVX-512, AVX2): the portable
    # loop, and the AVX2 one where the processor has AVX2
    for loop in _product_loops():
        twin = _binary_product_compiled(packed, n_bits, D, bias, None, None, loop)
        np.testing.assert_array_equal(_bits(twin), _bits(reference))
    exact = B.astype(np.float64) @ D + (0 if bias is None else bias)
    np.testing.assert_allclose(fast, exact, rtol=1e-5, atol=1e-4)
    # continuing partial sums (the trainer's blocks of rows), -0 included
    partial = rng.standard_normal((n_rows, n_out)).astype(np.float32)
    partial[:, 0] = -0.0
    expected = numpy_reference(lambda: binary_product(packed, n_bits, D, bias, out=partial.copy()))
    results = [binary_product(packed, n_bits, D, bias, out=partial.copy())] + [
        _binary_product_compiled(packed, n_bits, D, bias, partial.copy(), None, loop)
        for loop in _product_loops()
    ]
    for result in results:
        np.testing.assert_array_equal(_bits(result), _bits(expected))
    np.testing.assert_allclose(results[0], exact + partial, rtol=1e-5, atol=1e-4)
    # rows of D weighted while the tables are built: the bits of weighting first
    scale = rng.uniform(-2, 2, n_bits).astype(np.float32)
    weighted = numpy_reference(binary_product, packed, n_bits, D * scale[:, None], bias)
    for result in [
        binary_product(packed, n_bits, D, bias, row_scale=scale),
        numpy_reference(lambda: binary_product(packed, n_bits, D, bias, row_scale=scale)),
    ] + [_binary_product_compiled(packed, n_bits, D, bias, None, scale, loop)
         for loop in _product_loops()]:
        np.testing.assert_array_equal(_bits(result), _bits(weighted))


@pytest.mark.parametrize(
    "n_rows, n_bits, n_out, kind",
    [(1, 1, 1, "random"), (5, 13, 17, "random"), (9, 130, 3, "tied"), (3, 8, 16, "ones"),
     (6, 7, 2, "zeros")],
)
def test_binary_product_follows_its_definition(n_rows, n_bits, n_out, kind):
    # plain loops over the formulas (tables by the highest bit, groups in
    # order): every backend makes exactly these float32 additions
    rng = np.random.default_rng(n_rows * 1000 + n_bits)
    B, D = _binary_case(rng, n_rows, n_bits, n_out, kind)
    bias = rng.standard_normal(n_out).astype(np.float32)
    expected = _bits(_subset_sum_loops(B, D, bias))
    packed = pack_codes(B)
    np.testing.assert_array_equal(_bits(binary_product(packed, n_bits, D, bias)), expected)
    np.testing.assert_array_equal(
        _bits(numpy_reference(binary_product, packed, n_bits, D, bias)), expected
    )


@needs_kernels
@pytest.mark.parametrize(
    "n_rows, n_bits, n_out",
    # the trainer's shapes, scaled down: whole blocks of rows inside whole
    # column chunks (the AVX2 loop's specialised path) beside partial ones;
    # 192 bits: 48 groups, whole words (AVX2: one chunk of all groups; the
    # AVX-512 loop: chunks of 32 and 16); 188 bits: one chunk ending inside a
    # word; 196 bits: 49 groups, past the AVX2 loop's one chunk (32 and 17);
    # 1000 bits: 250 groups, the last chunk ending inside a word
    [(64, 192, 48), (66, 192, 40), (40, 188, 33), (64, 196, 48), (48, 1000, 32),
     (47, 1000, 35)],
)
def test_binary_product_loops_agree_on_the_trainers_shapes(n_rows, n_bits, n_out):
    rng = np.random.default_rng(n_rows + n_bits + n_out)
    B, D = _binary_case(rng, n_rows, n_bits, n_out, "random")
    packed = pack_codes(B)
    bias = rng.standard_normal(n_out).astype(np.float32)
    scale = rng.uniform(0, 1, n_bits).astype(np.float32)
    partial = rng.standard_normal((n_rows, n_out)).astype(np.float32)
    cases = [
        (bias, None, None, numpy_reference(binary_product, packed, n_bits, D, bias)),
        (None, scale, None,
         numpy_reference(binary_product, packed, n_bits, D * scale[:, None], None)),
        (bias, None, partial, numpy_reference(
            lambda: binary_product(packed, n_bits, D, bias, out=partial.copy()))),
    ]
    for b, s, p, expected in cases:
        for loop in ["best"] + _product_loops():
            result = _binary_product_compiled(
                packed, n_bits, D, b, None if p is None else p.copy(), s, loop
            )
            np.testing.assert_array_equal(_bits(result), _bits(expected))


def test_binary_product_of_integers_is_exact():
    # integer-valued rows: every partial sum is an exact float32 integer
    rng = np.random.default_rng(3)
    B = rng.random((33, 192)) < 0.5
    D = rng.integers(-100, 100, (192, 50)).astype(np.float32)
    exact = (B.astype(np.int64) @ D.astype(np.int64)).astype(np.float32)
    np.testing.assert_array_equal(binary_product(pack_codes(B), 192, D), exact)
    np.testing.assert_array_equal(numpy_reference(binary_product, pack_codes(B), 192, D), exact)


def test_binary_product_and_pack_codes_check_their_input():
    with pytest.raises(ValueError, match="binary codes"):
        pack_codes(np.array([[0.0, 0.5]]))
    with pytest.raises(ValueError, match=r"shape \(n_rows, n_bits >= 1\)"):
        pack_codes(np.zeros(3))
    packed = pack_codes(np.ones((2, 9), dtype=bool))
    with pytest.raises(ValueError, match=r"for 17 bits must be uint8 of shape \(n_rows, 3\)"):
        binary_product(packed, 17, np.zeros((17, 2)))
    with pytest.raises(ValueError, match=r"D must have shape \(9, n_out\)"):
        binary_product(packed, 9, np.zeros((8, 2)))
    with pytest.raises(ValueError, match="uint8"):
        binary_product(packed.astype(np.int16), 9, np.zeros((9, 2)))
    with pytest.raises(ValueError, match=r"out must be C-contiguous float32 of shape \(2, 2\)"):
        binary_product(packed, 9, np.zeros((9, 2)), out=np.zeros((2, 2)))


@needs_kernels
def test_raw_binary_product_checks_buffer_lengths():
    from skdroso._core import _ckernels

    B, D, none = np.zeros(2, np.uint8), np.zeros((9, 3), np.float32), np.zeros(0, np.float32)
    out = np.zeros((2, 3), np.float32)
    with pytest.raises(ValueError, match="B has 2 bytes, expected 4"):
        _ckernels.binary_product(B, 2, 9, D, none, False, 3, none, False, False, False, out)
    with pytest.raises(ValueError, match="out has"):
        _ckernels.binary_product(B, 1, 9, D, none, False, 3, none, False, False, False,
                                 out[0, :2])
    with pytest.raises(ValueError, match="bias has"):
        _ckernels.binary_product(B, 1, 9, D, none, False, 3, none, True, False, False, out[0])
    with pytest.raises(ValueError, match="row_scale has"):
        _ckernels.binary_product(B, 1, 9, D, none, True, 3, none, False, False, False, out[0])
    with pytest.raises(ValueError, match="n_bits >= 1"):
        _ckernels.binary_product(B, 1, 0, D[:0], none, False, 3, none, False, False, False,
                                 out[0])
    with pytest.raises(ValueError, match="loop 3 is not one this machine runs"):
        _ckernels.binary_product(B, 1, 9, D, none, False, 3, none, False, False, 3, out[0])
    if not _ckernels.AVX2_PRODUCT:
        with pytest.raises(ValueError, match="loop 2 is not one"):
            _ckernels.binary_product(B, 1, 9, D, none, False, 3, none, False, False, 2, out[0])


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), size=st.integers(1, 3000), t=st.integers(1, 500),
       with_minus=st.booleans())
def test_adam_update_gives_numpys_bits(seed, size, t, with_minus):
    rng = np.random.default_rng(seed)
    arrays = [rng.standard_normal(size).astype(np.float32) * s for s in (1.0, 0.01, 0.01)]
    arrays.append((rng.random(size) * 1e-4).astype(np.float32))  # v >= 0
    minus = (rng.standard_normal(size) * 0.01).astype(np.float32) if with_minus else None
    step = 0.01 * np.sqrt(1.0 - 0.999**t) / (1.0 - 0.9**t)  # a numpy float64, as _Adam's
    fast, reference = [a.copy() for a in arrays], [a.copy() for a in arrays]
    adam_update(*fast, beta1=0.9, beta2=0.999, step=step, eps=1e-8, minus=minus)
    numpy_reference(lambda: adam_update(*reference, beta1=0.9, beta2=0.999, step=step, eps=1e-8,
                                        minus=minus))
    for a, b in zip(fast, reference):
        np.testing.assert_array_equal(_bits(a), _bits(b))
    assert not np.array_equal(fast[0], arrays[0])
    np.testing.assert_array_equal(fast[1], arrays[1])  # the gradient is read, not written
    if with_minus:
        # the same step as on the difference computed first, by numpy
        explicit = [a.copy() for a in arrays]
        explicit[1] = arrays[1] - minus
        adam_update(*explicit, beta1=0.9, beta2=0.999, step=step, eps=1e-8)
        np.testing.assert_array_equal(_bits(explicit[0]), _bits(fast[0]))


def test_adam_update_checks_its_arrays():
    p = np.zeros(3, np.float32)
    with pytest.raises(ValueError, match="C-contiguous float32 arrays of one shape"):
        adam_update(p, np.zeros(3), p.copy(), p.copy(), beta1=0.9, beta2=0.9, step=1, eps=1)
    with pytest.raises(ValueError, match="C-contiguous float32 arrays of one shape"):
        adam_update(p, p[:2], p.copy(), p.copy(), beta1=0.9, beta2=0.9, step=1, eps=1)
    with pytest.raises(ValueError, match="C-contiguous float32 arrays of one shape"):
        adam_update(p, p.copy(), p.copy(), p.copy(), beta1=0.9, beta2=0.9, step=1, eps=1,
                    minus=np.zeros(3))


def _awkward_rows(rng, n_rows, n):
    """float32 rows with ties, signed zeros, infinities and a NaN now and then."""
    A = rng.standard_normal((n_rows, n)).astype(np.float32)
    A[rng.random(A.shape) < 0.1] = 0.0
    A[rng.random(A.shape) < 0.1] = -0.0
    A[rng.random(A.shape) < 0.02] = np.inf
    A[rng.random(A.shape) < 0.02] = -np.inf
    A[rng.random(A.shape) < 0.01] = np.nan
    return A


@needs_kernels
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_rows=st.integers(1, 40), n=st.integers(1, 300),
       with_floor=st.booleans())
def test_shift_rows_gives_numpys_bits(seed, n_rows, n, with_floor):
    rng = np.random.default_rng(seed)
    A = _awkward_rows(rng, n_rows, n)
    floor = _awkward_rows(rng, 1, n_rows)[0] if with_floor else None
    fast, reference = A.copy(), A.copy()
    with np.errstate(invalid="ignore"):  # inf - inf is NaN on both paths
        peak = shift_rows(fast, floor)
        expected = numpy_reference(shift_rows, reference, floor)
    np.testing.assert_array_equal(_bits(peak), _bits(expected))
    np.testing.assert_array_equal(_bits(fast), _bits(reference))


def test_shift_rows_follows_its_definition():
    # a plain loop over the rows: each row minus its maximum, or the floor
    A = np.array([[1.0, 5.0, 2.0], [-1.0, -3.0, -2.0], [0.0, np.nan, 1.0]], np.float32)
    floor = np.array([6.0, -np.inf, 0.0], np.float32)
    for f in (None, floor):
        for run in (lambda g: g(), numpy_reference):
            shifted = A.copy()
            peak = run(lambda: shift_rows(shifted, f))
            for row in range(3):
                top = max(A[row]) if not np.isnan(A[row]).any() else np.nan
                if f is not None and not np.isnan(top):
                    top = max(top, f[row])
                assert _bits(peak[row]) == _bits(np.float32(top))
                np.testing.assert_array_equal(shifted[row], A[row] - np.float32(top))


@pytest.mark.parametrize("with_floor", [False, True])
def test_shift_rows_makes_a_zero_peak_positive(with_floor):
    # which zero numpy's max returns among -0 and +0 depends on its order of
    # comparisons: the shift's peak is +0 on both paths, so their bits agree
    rows = np.array([[-0.0, 0.0, -1.0], [0.0, -0.0, -1.0], [-0.0, -0.0, -2.0],
                     [-3.0, -0.0, 0.0]], np.float32)
    floor = np.array([-0.0, 0.0, -0.0, -5.0], np.float32) if with_floor else None
    for run in (lambda f: f(), numpy_reference):
        shifted = rows.copy()
        peak = run(lambda: shift_rows(shifted, floor))
        np.testing.assert_array_equal(_bits(peak), np.zeros(4, np.uint32))  # +0 each
        np.testing.assert_array_equal(_bits(shifted), _bits(rows - np.float32(0.0)))


def test_shift_rows_takes_the_reference_for_other_layouts():
    # float64 rows and a float64 floor are shifted as numpy does, in their dtype
    A = np.array([[1.0, 3.0], [4.0, 2.0]])
    peak = shift_rows(A, np.array([0.0, 9.0]))
    assert peak.dtype == np.float64
    np.testing.assert_array_equal(A, [[-2.0, 0.0], [-5.0, -7.0]])


@needs_kernels
def test_raw_shift_rows_checks_buffer_lengths():
    A, peak, none = np.zeros((2, 3), np.float32), np.zeros(2, np.float32), np.empty(0, np.float32)
    with pytest.raises(ValueError, match="peak"):
        kernels._ckernels.shift_rows_peak(A, 2, 3, none, False, peak[:1], none, 0)
    with pytest.raises(ValueError, match="floor"):
        kernels._ckernels.shift_rows_peak(A, 2, 3, peak[:1], True, peak, none, 0)
    with pytest.raises(ValueError, match="at least one value"):
        kernels._ckernels.shift_rows_peak(A[:, :0], 2, 0, none, False, peak, none, 0)
    with pytest.raises(ValueError, match="total"):
        kernels._ckernels.shift_rows_peak(A, 2, 3, none, False, peak, peak[:1], 1)
    with pytest.raises(ValueError, match="exp variant must be 0, 1 or 2, got 3"):
        kernels._ckernels.shift_rows_peak(A, 2, 3, none, False, peak, peak, 3)


def _count_transposes(monkeypatch):
    # the rows given to either builder of the batch projection's transposed
    # copy (project_many's, or the tiles' where the CPU runs them)
    calls = []
    for name in ("_padded_transpose", "_sample_tiles"):
        build = getattr(kernels, name)
        monkeypatch.setattr(kernels, name, lambda A, build=build: calls.append(A) or build(A))
    return calls


def test_shared_rows_transposes_once_and_gives_the_same_bits(monkeypatch):
    rng = np.random.default_rng(5)
    X = rng.random((40, 60), dtype=np.float32)
    indices = fly_projection_indices(60, 16, 0.2, [1, 2])
    projections = [Projection([ix], 60) for ix in indices]
    alone = [p(X) for p in projections]
    calls = _count_transposes(monkeypatch)
    with shared_rows(X), shared_rows(X):  # blocks of one X nest
        shared = [p(X) for p in projections]
        copied = projections[0](X.copy())  # another array: projected as usual
    after = projections[0](X)
    for a, b in zip(alone, shared):
        np.testing.assert_array_equal(_bits(a), _bits(b))
    np.testing.assert_array_equal(_bits(copied), _bits(alone[0]))
    np.testing.assert_array_equal(_bits(after), _bits(alone[0]))
    compiled_projection = projections[0].compiled
    # shared: one transpose for both projections; the copy and the call after
    # the block transpose their own
    assert len(calls) == (3 if compiled_projection else 0)
    assert kernels._shared == {}


def test_ensemble_members_share_one_transpose_on_threads(monkeypatch):
    # 1000 rows: the members go to two threads (_ensemble._SERIAL_BELOW), each
    # projects the same X; the fit is the one of members fitted alone
    rng = np.random.default_rng(6)
    X = rng.random((1000, 520), dtype=np.float32)
    y = np.arange(1000)
    calls = _count_transposes(monkeypatch)
    base = DrosoNetClassifier(n_neurons=16, max_iter=1)
    ensemble = VotingDrosoEnsemble(base, n_estimators=3, n_jobs=2, random_state=0).fit(X, y)
    assert len(calls) == (1 if kernels.compiled() else 0)
    # rows in Fortran order (or float64) are made C-contiguous float32 once, then shared
    fortran = VotingDrosoEnsemble(base, n_estimators=3, n_jobs=2, random_state=0)
    fortran.fit(np.asfortranarray(X, dtype=np.float64), y)
    assert len(calls) == (2 if kernels.compiled() else 0)
    for a, b in zip(ensemble.estimators_, fortran.estimators_):
        np.testing.assert_array_equal(a.weights_, b.weights_)
    for member in ensemble.estimators_:
        alone = DrosoNetClassifier(**member.get_params()).fit(X, y)
        np.testing.assert_array_equal(alone.weights_, member.weights_)
        np.testing.assert_array_equal(_bits(alone.intercept_), _bits(member.intercept_))
    assert kernels._shared == {}


_SCHEDULES = {
    "exact full batch": dict(),
    "exact in blocks": dict(),  # blocks of 16 rows, below
    "estimated steps": dict(softmax_rows=16),
    "mini-batches": dict(batch_size=7),
    "alpha": dict(alpha=0.01),
}


def _fitted_weights(estimator, X, y, sample_weight=None):
    estimator.fit(X, y, sample_weight=sample_weight)
    return estimator.weights_.copy(), estimator.intercept_.copy()


@pytest.mark.parametrize("schedule", list(_SCHEDULES))
@pytest.mark.parametrize("estimator", [DrosoNetClassifier, FlyNetClassifier])
def test_fits_are_bit_reproducible_across_backends(estimator, schedule, monkeypatch):
    # every schedule runs the same products: fitting twice, and with the
    # numpy references, gives identical weights (not merely close ones)
    if schedule == "exact in blocks":
        monkeypatch.setattr("skdroso._core.training._BLOCK_ROWS", 16)
    rng = np.random.default_rng(1)
    X = rng.random((50, 90), dtype=np.float32)
    y = np.arange(50) % 40
    weights = rng.uniform(0.2, 3.0, 50) if schedule == "alpha" else None
    params = dict(n_neurons=37, max_iter=4, random_state=0, **_SCHEDULES[schedule])
    first = _fitted_weights(estimator(**params), X, y, weights)
    again = _fitted_weights(estimator(**params), X, y, weights)
    with kernels.backend("numpy"):
        reference = _fitted_weights(estimator(**params), X, y, weights)
    for a, b, c in zip(first, again, reference):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(_bits(a), _bits(c))
    with kernels.backend("blas"):
        blas = _fitted_weights(estimator(**params), X, y, weights)
    # BLAS adds in another order: other last bits, the same fit
    assert not all(np.array_equal(a, b) for a, b in zip(first, blas))
    np.testing.assert_allclose(first[1], blas[1], atol=1e-3)


def test_growing_is_bit_reproducible_across_backends():
    rng = np.random.default_rng(2)
    X = rng.random((30, 80), dtype=np.float32)

    def grown():
        model = DrosoNetClassifier(max_iter=3, random_state=0).fit(X[:20], np.arange(20))
        return model.partial_fit(X[20:], np.arange(20, 30))

    fast = grown()
    with kernels.backend("numpy"):
        reference = grown()
    np.testing.assert_array_equal(fast.weights_, reference.weights_)
    np.testing.assert_array_equal(_bits(fast.intercept_), _bits(reference.intercept_))


def test_ensemble_fit_is_the_same_on_one_and_two_threads():
    rng = np.random.default_rng(4)
    X = rng.random((40, 100), dtype=np.float32)
    y = np.arange(40)
    fits = [
        VotingDrosoEnsemble(
            DrosoNetClassifier(n_neurons=24, max_iter=3), n_estimators=4, n_jobs=n_jobs,
            random_state=0,
        ).fit(X, y)
        for n_jobs in (1, 2)
    ]
    for one, two in zip(*(f.estimators_ for f in fits)):
        np.testing.assert_array_equal(one.weights_, two.weights_)
        np.testing.assert_array_equal(_bits(one.intercept_), _bits(two.intercept_))

def _split_stack(rng, n_members=5):
    fast, _ = _stack(rng, n_members, 200, 36, 0.2, 40, 9)
    return fast


@needs_kernels
@pytest.mark.parametrize("n_rows", [1, 2, 7])
def test_stack_vote_on_two_threads_gives_the_bits_of_one(n_rows, monkeypatch):
    # one frame: members split between two threads; more rows: rows split
    monkeypatch.setattr("skdroso._core.stack._SPLIT_MIN_CONNECTIONS", 0)
    rng = np.random.default_rng(n_rows)
    stack = _split_stack(rng)
    X = rng.random((n_rows, 200), dtype=np.float32)
    expected = stack.vote(X, 3)
    np.testing.assert_array_equal(stack.vote(X, 3, n_threads=2), expected)
    np.testing.assert_array_equal(stack.vote(X, 3, n_threads=8), expected)
    np.testing.assert_array_equal(expected, range_vote(stack.proba(X), 3))


@needs_kernels
@pytest.mark.parametrize("pair", [True, False])
def test_one_frame_shares_two_cores_only_when_n_jobs_allows(pair, monkeypatch):
    # the vote of 30 places covers the route (one block of the vote): the
    # module's helper thread shares its members as well; Python threads
    # take half the members' scores each
    if pair and not kernels.frame_vote_pair_available():
        pytest.skip("the compiled module has no helper thread")
    monkeypatch.setattr("skdroso._core.stack._SPLIT_MIN_CONNECTIONS", 0)
    if not pair:
        monkeypatch.setattr("skdroso._core.stack.frame_vote_pair_available", lambda: False)
    rng = np.random.default_rng(0)
    X = rng.random((30, 120), dtype=np.float32)
    ensemble = VotingDrosoEnsemble(
        DrosoNetClassifier(n_neurons=24, max_iter=3), n_estimators=6, random_state=0
    ).fit(X, np.arange(30))
    expected = ensemble.predict_proba(X[:1])
    handed = []
    real = ensemble._stack()._member_proba
    monkeypatch.setattr(ensemble._stack(), "_member_proba",
                        lambda *args: handed.append(args[1]) or real(*args))
    real_pair = kernels.frame_vote_pair
    monkeypatch.setattr("skdroso._core.stack.frame_vote_pair",
                        lambda *args: handed.append("pair") or real_pair(*args))
    np.testing.assert_array_equal(ensemble.predict_proba(X[:1]), expected)
    assert handed == []  # n_jobs=None: one core
    ensemble.set_params(n_jobs=2)
    np.testing.assert_array_equal(ensemble.predict_proba(X[:1]), expected)
    assert sorted(handed) == (["pair"] if pair else [(0, 3), (3, 6)])


@needs_kernels
@pytest.mark.parametrize("n_rows", [1, 5])
def test_a_helper_without_a_core_leaves_its_half_to_the_caller(n_rows, monkeypatch):
    # the helper never starts (a loaded machine): the caller does both halves
    from concurrent.futures import Future

    class Busy:
        def submit(self, function, *args):
            return Future()  # pending for ever, so cancel() succeeds

    monkeypatch.setattr("skdroso._core.stack._SPLIT_MIN_CONNECTIONS", 0)
    monkeypatch.setattr("skdroso._core.stack._worker", Busy)
    rng = np.random.default_rng(n_rows)
    stack = _split_stack(rng)
    X = rng.random((n_rows, 200), dtype=np.float32)
    np.testing.assert_array_equal(stack.vote(X, 3, n_threads=2), stack.vote(X, 3))


def _vote_in_child(stack, X, expected, queue):
    queue.put(bool((stack.vote(X, 3, n_threads=2) == expected).all()))


@needs_kernels
@pytest.mark.skipif(sys.platform != "linux", reason="fork is the default start only on Linux")
@pytest.mark.filterwarnings("ignore:This process .* is multi-threaded")  # Python 3.12+
def test_two_thread_vote_works_in_a_forked_child(monkeypatch):
    # the parent's helper thread does not exist in a child: it must start its own
    monkeypatch.setattr("skdroso._core.stack._SPLIT_MIN_CONNECTIONS", 0)
    rng = np.random.default_rng(0)
    stack = _split_stack(rng)
    X = rng.random((1, 200), dtype=np.float32)
    expected = stack.vote(X, 3, n_threads=2)  # the parent's thread started
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=_vote_in_child, args=(stack, X, expected, queue))
    child.start()
    child.join(60)
    assert child.exitcode == 0, "the child hung or failed"
    assert queue.get(timeout=5)


# ---- one frame's vote in one call (frame_vote) ----


@needs_kernels
@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_members=st.sampled_from([1, 7, 8, 13, 24]),  # one block, a part block, several
    n_neurons=st.sampled_from([8, 16, 40]),
    n_classes=st.integers(1, 70),
    r=st.sampled_from([0, 1, 3, 10**6]),  # 10**6: the unbounded soft vote
    k_fraction=st.floats(0.0, 1.0),
    threads=st.sampled_from([1, 2]),
    lead=st.integers(0, 9),  # the helper's last block whole, begun, or all pending
    pair=st.booleans(),  # two threads: the module's helper thread, or a Python thread's
)
def test_frame_vote_gives_the_bits_of_the_calls_it_stands_for(
    seed, n_members, n_neurons, n_classes, r, k_fraction, threads, lead, pair
):
    # the fused call against the numpy references of every step, and against
    # the compiled steps made one by one (softmax of every member, range_vote)
    rng = np.random.default_rng(seed)
    k = 1 + int(k_fraction * (n_neurons - 2))
    fast, reference = _stack(rng, n_members, 90, n_neurons, 0.2, n_classes, k)
    assert kernels.frame_vote_fits(fast._projection, fast._layers, k)
    x = rng.random((1, 90), dtype=np.float32)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr("skdroso._core.stack._SPLIT_MIN_CONNECTIONS", 0)
        patch.setattr("skdroso._core.stack._FRAME_LEAD", lead)
        if not pair:
            patch.setattr("skdroso._core.stack.frame_vote_pair_available", lambda: False)
        voted = fast.vote(x, r, n_threads=threads)
    _assert_same_bits(voted, numpy_reference(reference.vote, x, r))
    _assert_same_bits(voted, range_vote(fast.proba(x), r))


@needs_kernels
@pytest.mark.parametrize("threads", [1, 2])
def test_frame_vote_is_what_one_frame_runs(threads, monkeypatch):
    # one call for one core; two calls, the members split at a block of the
    # vote, for two cores (here on Python threads); batches do not take it
    monkeypatch.setattr("skdroso._core.stack._SPLIT_MIN_CONNECTIONS", 0)
    monkeypatch.setattr("skdroso._core.stack.frame_vote_pair_available", lambda: False)
    rng = np.random.default_rng(threads)
    fast, _ = _stack(rng, 20, 120, 16, 0.2, 30, 8)
    calls = []
    real = kernels.frame_vote
    monkeypatch.setattr(
        "skdroso._core.stack.frame_vote",
        lambda plan, x, blocks, pending=None: calls.append(
            (plan[5], len(blocks), 0 if pending is None else len(pending))
        ) or real(plan, x, blocks, pending),
    )
    monkeypatch.setattr("skdroso._core.stack._FRAME_LEAD", 3)
    X = rng.random((4, 120), dtype=np.float32)  # two threads: two rows each
    expected = range_vote(fast.proba(X), 3)
    _assert_same_bits(fast.vote(X[:1], 3, n_threads=threads), expected[:1])
    # (members, blocks, pending): 20 members in blocks of 8, one call; or the
    # helper's 7 (10 - 3: block 1 begun), ours 13, the first of them pending
    # (the end of block 1), blocks 2 and 3
    assert sorted(calls) == ([(20, 3, 0)] if threads == 1 else [(7, 1, 0), (13, 2, 1)])
    calls.clear()
    _assert_same_bits(fast.vote(X, 3, n_threads=threads), expected)
    assert calls == []


needs_helper = pytest.mark.skipif(
    not kernels.frame_vote_pair_available(), reason="the compiled module has no helper thread"
)


@needs_helper
def test_frame_vote_pair_is_what_two_threads_run(monkeypatch):
    # one call of every member, shared with the module's thread as it goes;
    # no frame_vote call from Python
    monkeypatch.setattr("skdroso._core.stack._SPLIT_MIN_CONNECTIONS", 0)
    rng = np.random.default_rng(5)
    fast, _ = _stack(rng, 20, 120, 16, 0.2, 30, 8)
    pairs = []
    real = kernels.frame_vote_pair
    monkeypatch.setattr(
        "skdroso._core.stack.frame_vote_pair",
        lambda plan, x, blocks: pairs.append((plan[5], len(blocks))) or real(plan, x, blocks),
    )
    monkeypatch.setattr("skdroso._core.stack.frame_vote", None)  # not called
    x = rng.random((1, 120), dtype=np.float32)
    _assert_same_bits(fast.vote(x, 3, n_threads=2), range_vote(fast.proba(x), 3))
    assert pairs == [(20, 3)]  # 20 members, 3 blocks of the vote


@needs_helper
@pytest.mark.parametrize("r", [0, 3, 10**6])  # 10**6: one block of the vote
def test_frame_vote_pair_shares_its_helper_between_callers(r, monkeypatch):
    # frames voted at once by many Python threads, two stacks: the helper
    # serves one frame at a time, the other callers score all their members,
    # a caller done before the helper began takes the job back, the two
    # threads meet wherever their speeds put them; every vote has the bits of
    # one thread's
    from concurrent.futures import ThreadPoolExecutor

    monkeypatch.setattr("skdroso._core.stack._SPLIT_MIN_CONNECTIONS", 0)
    rng = np.random.default_rng(6)
    stacks = [_stack(rng, n, 120, 16, 0.2, 30, 8)[0] for n in (24, 13)]
    X = rng.random((40, 120), dtype=np.float32)
    expected = [[s.vote(x[None], r, n_threads=1) for x in X] for s in stacks]

    def vote(i):
        s = i % 2
        return s, i % len(X), stacks[s].vote(X[i % len(X)][None], r, n_threads=2)

    with ThreadPoolExecutor(6) as pool:
        for s, i, voted in pool.map(vote, range(400)):
            _assert_same_bits(voted, expected[s][i])
    for s, stack in enumerate(stacks):  # and alone
        for i in range(len(X)):
            _assert_same_bits(stack.vote(X[i][None], r, n_threads=2), expected[s][i])


@needs_helper
@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
def test_frame_vote_pair_runs_in_a_forked_child(monkeypatch):
    # the child has no helper thread (fork copies one thread): it starts its own
    monkeypatch.setattr("skdroso._core.stack._SPLIT_MIN_CONNECTIONS", 0)
    rng = np.random.default_rng(7)
    fast, _ = _stack(rng, 20, 120, 16, 0.2, 30, 8)
    x = rng.random((1, 120), dtype=np.float32)
    expected = fast.vote(x, 3, n_threads=2)  # the parent's helper is running
    read, write = os.pipe()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # fork with threads (3.12+)
        pid = os.fork()
    if pid == 0:  # pragma: no cover (the child)
        try:
            os.write(write, b"".join(fast.vote(x, 3, n_threads=2).tobytes() for _ in range(5)))
        finally:
            os._exit(0)
    os.close(write)
    with os.fdopen(read, "rb") as child:
        got = child.read()
    os.waitpid(pid, 0)
    assert got == expected.tobytes() * 5


@needs_helper
def test_compiled_frame_vote_pair_checks_its_arguments():
    from skdroso._core import _ckernels

    rng = np.random.default_rng(8)
    fast, _ = _stack(rng, 20, 120, 16, 0.2, 30, 8)
    x = rng.random((1, 120), dtype=np.float32)

    def args(defer=0, n_blocks=3, change=lambda plan: None):
        # plan: n_features, lanes, c, n_groups, first, n_members, n_neurons, k,
        # W, n_classes, stride, scale, bias, r, per_block
        plan = list(kernels.frame_vote_plan(fast._projection, fast._layers, 8, 3, (0, 20)))
        change(plan)
        return (x, *plan, kernels.exp_variant(), kernels._STREAM, defer,
                np.empty((defer, 30), np.float32), np.empty((n_blocks, 30), np.float32))

    def from_member_1(plan):  # members 1 to 19 of the groups: first = 16
        plan[4], plan[5] = 16, 19
        plan[8], plan[11], plan[12] = plan[8][1:], plan[11][1:], plan[12][1:]

    out = np.full((1, 30), -1.0, np.float32)
    assert _ckernels.frame_vote_pair(args(), out) is True
    _assert_same_bits(out, range_vote(fast.proba(x), 3))
    for bad in ((args(defer=1), out), (args(), out[:, :29]), (args(change=from_member_1), out)):
        with pytest.raises(ValueError, match="frame_vote_pair: needs"):
            _ckernels.frame_vote_pair(*bad)
    with pytest.raises(ValueError, match="blocks has"):
        _ckernels.frame_vote_pair(args(n_blocks=2), out)
    with pytest.raises(ValueError, match="frame_vote: need"):
        _ckernels.frame_vote_pair(args(change=lambda plan: plan.__setitem__(7, 16)), out)
    with pytest.raises(TypeError, match="tuple of arguments"):
        _ckernels.frame_vote_pair(list(args()), out)
    # an activation that overflows: False, out untouched
    x[0, :] = 3e37
    out[:] = -1.0
    assert _ckernels.frame_vote_pair(args(), out) is False
    assert (out == -1.0).all()


@needs_kernels
@pytest.mark.parametrize("threads", [1, 2])
def test_frame_vote_overflow_is_the_projections_error(threads, monkeypatch):
    monkeypatch.setattr("skdroso._core.stack._SPLIT_MIN_CONNECTIONS", 0)
    rng = np.random.default_rng(0)
    fast, _ = _stack(rng, 16, 120, 16, 0.2, 30, 8)
    x = np.full((1, 120), 3e37, np.float32)
    with pytest.raises(ValueError, match="Pixel values are too large"):
        fast.vote(x, 3, n_threads=threads)
    # and the next frame is voted as if nothing happened
    y = rng.random((1, 120), dtype=np.float32)
    _assert_same_bits(fast.vote(y, 3, n_threads=threads), range_vote(fast.proba(y), 3))


@needs_kernels
def test_frame_vote_fits_only_what_it_computes_exactly(monkeypatch):
    rng = np.random.default_rng(1)
    fast, _ = _stack(rng, 3, 120, 16, 0.2, 30, 8)
    projection, layers = fast._projection, fast._layers
    assert kernels.frame_vote_fits(projection, layers, 8)
    assert not kernels.frame_vote_fits(projection, layers, 16)  # every neuron on: no top_k
    assert not kernels.frame_vote_fits(projection, layers, 0)
    odd, _ = _stack(rng, 3, 120, 12, 0.2, 30, 6)  # members' neurons across groups of 8
    assert not kernels.frame_vote_fits(odd._projection, odd._layers, 6)
    wide, _ = _stack(rng, 1, 400, 512, 0.2, 5, 300)  # 300 ones: int16 sums could overflow
    assert not kernels.frame_vote_fits(wide._projection, wide._layers, 300)
    monkeypatch.setattr(kernels, "_exp_found", [0])  # a numpy whose exp is neither variant
    assert not kernels.frame_vote_fits(projection, layers, 8)
    x = rng.random((1, 120), dtype=np.float32)
    _assert_same_bits(fast.vote(x, 3), range_vote(fast.proba(x), 3))
    with kernels.backend("numpy"):
        assert not kernels.frame_vote_fits(projection, layers, 8)


@needs_kernels
def test_compiled_frame_vote_checks_its_arguments():
    from skdroso._core import _ckernels

    rng = np.random.default_rng(2)
    fast, _ = _stack(rng, 2, 120, 16, 0.2, 30, 8)
    projection, layers = fast._projection, fast._layers
    x = rng.random(120, dtype=np.float32)
    blocks = np.empty((1, 30), np.float32)

    def call(**changes):
        args = dict(x=x, n_features=120, lanes=projection._layout, c=projection.c,
                    n_groups=projection.n_groups, first=0, n_members=2, n_neurons=16, k=8,
                    W=layers._padded, n_classes=30, stride=layers._padded.shape[2],
                    scale=layers.scale, bias=layers.bias, r=3, per_block=8,
                    exp_variant=kernels.exp_variant(), stream=kernels._STREAM, defer=0,
                    pending=np.empty((0, 30), np.float32), blocks=blocks)
        args.update(changes)
        return _ckernels.frame_vote(*args.values())

    assert call() is True
    for bad in (dict(k=16), dict(k=0), dict(per_block=0), dict(r=-1), dict(first=1),
                dict(n_classes=0), dict(stride=30)):
        with pytest.raises(ValueError, match="frame_vote: need"):
            call(**bad)
    with pytest.raises(ValueError, match="exp variant"):
        call(exp_variant=0)
    with pytest.raises(ValueError, match="blocks has"):
        call(blocks=np.empty((2, 30), np.float32))
    with pytest.raises(ValueError, match="frame_vote: need"):
        call(defer=3, pending=np.empty((3, 30), np.float32))
    with pytest.raises(ValueError, match="pending has"):
        call(defer=1)
    # one member pending, the other voted: its logits are the layers' own
    pending = np.empty((1, 30), np.float32)
    assert call(defer=1, pending=pending) is True
    codes = top_k(projection(x[None])[:, :16], 8)[None]
    np.testing.assert_array_equal(pending, layers(codes, (0, 1))[0])
    with pytest.raises(ValueError, match="x has"):
        call(x=x[:100])
    x[0] = np.inf
    assert call() is False


# ---- the multi-candidate vote ----


def _candidate_scores(rng, shape, ties):
    if ties:
        # equal scores: the candidates must be the lowest of the tied places
        return rng.integers(0, 3, shape).astype(np.float32) / 4
    return rng.dirichlet(np.ones(shape[2]), shape[:2]).astype(np.float32)


def _assert_same_bits(fast, reference):
    assert fast.dtype == reference.dtype == np.float32
    np.testing.assert_array_equal(fast, reference)
    assert fast.tobytes() == reference.tobytes()  # the signs of zeros too


@needs_kernels
@settings(max_examples=120, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_members=st.integers(1, 20),
    n_queries=st.integers(0, 4),
    n_places=st.integers(1, 40),
    r=st.one_of(st.integers(0, 45), st.just(10**6)),
    n_candidates=st.integers(1, 45),
    ties=st.booleans(),
)
def test_compiled_candidate_vote_is_the_reference(
    seed, n_members, n_queries, n_places, r, n_candidates, ties
):
    rng = np.random.default_rng(seed)
    scores = _candidate_scores(rng, (n_members, n_queries, n_places), ties)
    f = kernels.candidate_vote(scores, r, n_candidates)
    _assert_same_bits(f, numpy_reference(kernels.candidate_vote, scores, r, n_candidates))


def _plain_candidate_vote(scores, r, n_candidates):
    # the formula with plain loops, float64: coverage of each place times its score
    n_members, n_queries, n_places = scores.shape
    f = np.zeros((n_queries, n_places))
    for d in range(n_members):
        for q in range(n_queries):
            s = [float(v) for v in scores[d, q]]
            order = sorted(range(n_places), key=lambda i: (-s[i], i))[:n_candidates]
            for j, p in enumerate(order):
                for i in range(max(0, p - r), min(n_places - 1, p + r) + 1):
                    f[q, i] += s[i] / (j + 1)
    return f


@needs_kernels
@pytest.mark.parametrize("r", [0, 1, 7, 298, 299, 10**6])
@pytest.mark.parametrize("n_candidates", [2, 3, 10, 300, 301])
def test_compiled_candidate_vote_blocks_members_like_the_reference(r, n_candidates):
    # float sums depend on their order: 20 members span three blocks of 8, the
    # scores span 16 orders of magnitude; candidates at both ends of the
    # route open windows clipped to it; 300 or more candidates are all places
    rng = np.random.default_rng(r + n_candidates)
    scale = 10.0 ** rng.integers(-8, 8, (20, 1, 1))
    scores = (rng.random((20, 3, 300)) * scale).astype(np.float32)
    scores[:5, :, 0] = 20.0  # first candidates at the first place
    scores[5:10, :, -1] = 20.0  # and at the last
    scores[10:12, :, -2:] = 19.0  # tied second and third candidates at the end
    assert 20 > 2 * _MEMBER_BLOCK
    f = kernels.candidate_vote(scores, r, n_candidates)
    _assert_same_bits(f, numpy_reference(kernels.candidate_vote, scores, r, n_candidates))
    if n_candidates <= 10:  # the plain loops over every place of 300 windows take seconds
        np.testing.assert_allclose(f, _plain_candidate_vote(scores, r, n_candidates), rtol=1e-5)


@needs_kernels
@pytest.mark.parametrize("n_places", [2, 3, 9])
def test_compiled_candidate_vote_of_few_places_is_the_reference(n_places):
    # short rows: the reference's sums over members must still be member by member
    rng = np.random.default_rng(n_places)
    scale = 10.0 ** rng.integers(-6, 6, (17, 1, 1))
    scores = (rng.random((17, 2, n_places)) * scale).astype(np.float32)
    for r, n in [(0, 2), (1, 2), (0, n_places), (10**6, n_places)]:
        f = kernels.candidate_vote(scores, r, n)
        _assert_same_bits(f, numpy_reference(kernels.candidate_vote, scores, r, n))
        np.testing.assert_allclose(f, _plain_candidate_vote(scores, r, n), rtol=1e-5)


@needs_kernels
def test_compiled_candidate_vote_of_non_finite_scores_is_the_reference():
    # not softmax scores, but the same answer: a NaN is every argmax's first
    # choice, -inf ties with the masked places, 0 * NaN is NaN
    rng = np.random.default_rng(0)
    scores = rng.random((10, 2, 12), dtype=np.float32)
    scores[1, 0, 3] = scores[2, 1, [4, 9]] = np.nan
    scores[3, 0, :] = -np.inf
    scores[4, 1, 5:] = -np.inf
    for r, n in [(0, 3), (2, 3), (1, 12)]:
        f = kernels.candidate_vote(scores, r, n)
        np.testing.assert_array_equal(f, numpy_reference(kernels.candidate_vote, scores, r, n))


def test_candidate_vote_of_one_candidate_is_the_range_vote():
    rng = np.random.default_rng(1)
    scores = _candidate_scores(rng, (11, 3, 30), ties=False)
    for r in (0, 4, 10**6):
        np.testing.assert_array_equal(kernels.candidate_vote(scores, r, 1), range_vote(scores, r))
    one_place = _candidate_scores(rng, (11, 3, 1), ties=False)
    np.testing.assert_array_equal(kernels.candidate_vote(one_place, 0, 5),
                                  range_vote(one_place, 0))


@needs_kernels
def test_raw_candidate_vote_checks_its_input():
    from skdroso._core import _ckernels

    scores, weights, f = np.zeros(12, np.float32), np.ones(1, np.float32), np.zeros(6, np.float32)
    _ckernels.candidate_votes(scores, 2, 1, 6, 1, 2, weights, 8, f)
    with pytest.raises(ValueError, match="scores has 48 bytes, expected 72"):
        _ckernels.candidate_votes(scores, 3, 1, 6, 1, 2, weights, 8, f)
    with pytest.raises(ValueError, match="weights has 4 bytes, expected 8"):
        _ckernels.candidate_votes(scores, 2, 1, 6, 1, 3, weights, 8, f)
    with pytest.raises(ValueError, match="f has"):
        _ckernels.candidate_votes(scores, 2, 1, 6, 1, 2, weights, 8, f[:5])
    for r, n, block in [(-1, 2, 8), (1, 1, 8), (1, 7, 8), (1, 2, 0)]:
        with pytest.raises(ValueError, match="2 <= n_candidates <= n_places"):
            _ckernels.candidate_votes(scores, 2, 1, 6, r, n, np.ones(max(n - 1, 0), np.float32),
                                      block, f)
    with pytest.raises(TypeError):
        _ckernels.candidate_votes(scores, 2, 1, 6, 1, 2, weights, 8, f.tobytes())  # read-only f


# ---- numpy's exp, compiled (exp_variant, exp_inplace, the fused softmax) ----


def _libm_expf():
    # libm's expf through ctypes: the reference of exp variant 2
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("m")
    if name is None:
        pytest.skip("no libm to load")
    expf = ctypes.CDLL(name).expf
    expf.restype, expf.argtypes = ctypes.c_float, [ctypes.c_float]
    return lambda x: np.array([expf(float(v)) for v in x], dtype=np.float32)


def _exp_test_values(n_random, seed=0):
    # random bit patterns (every exponent, NaNs and denormals among them),
    # the finite range's dense grid, and the values near the branches' edges
    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 1 << 32, n_random, dtype=np.uint64).astype(np.uint32)
    dense = rng.uniform(-110.0, 95.0, n_random).astype(np.float32)
    return np.concatenate([bits.view(np.float32), dense, kernels._exp_probe()])


@contextmanager
def _exp_found(variant):
    # run the kernels as if exp_variant() had found `variant` (0: numpy's exp)
    saved = list(kernels._exp_found)
    kernels._exp_found[:] = [variant]
    try:
        yield
    finally:
        kernels._exp_found[:] = saved


@needs_kernels
def test_exp_variant_is_numpys_loop_where_numpy_runs_it():
    # numpy runs its own float32 exp loop on x86-64 CPUs with AVX2 and FMA3
    # (its AVX-512F loop rounds the same products): the extension finds it
    import platform

    from numpy._core._multiarray_umath import __cpu_features__ as features

    variant = kernels.exp_variant()
    assert variant in (0, 1, 2)
    if platform.machine() in ("x86_64", "AMD64") and features.get("AVX2") and features.get("FMA3"):
        assert variant == 1


@needs_kernels
@pytest.mark.parametrize("portable", [False, True])
def test_exp_numpy_loop_gives_numpys_bits(portable):
    # where numpy's exp is its own loop, both of the extension's loops (the
    # AVX2 one and its portable twin) give its bits on every kind of float32
    # (benchmarks/bench_exp.py checks every one of the 2**32)
    if kernels.exp_variant() != 1:
        pytest.skip("numpy's float32 exp is not its own vector loop here")
    x = _exp_test_values(1 << 18)
    fast = x.copy()
    kernels._ckernels.exp_rows(fast, 1, fast.size, 1, portable)
    with np.errstate(all="ignore"):
        np.testing.assert_array_equal(_bits(fast), _bits(np.exp(x)))


@needs_kernels
@pytest.mark.parametrize("portable", [False, True])
def test_exp_libm_variant_is_libms_expf(portable):
    x = _exp_test_values(1 << 11, seed=1)
    values = x.copy()
    kernels._ckernels.exp_rows(values, 1, values.size, 2, portable)
    np.testing.assert_array_equal(_bits(values), _bits(_libm_expf()(x)))


@needs_kernels
def test_exp_loops_agree_on_rows_of_any_length():
    # the AVX2 loop's last values go through a padded copy: every length and
    # every row of a few gives the portable twin's bits, values past the rows
    # untouched
    rng = np.random.default_rng(2)
    for n in range(1, 40):
        rows = (rng.standard_normal((3, n)) * 30).astype(np.float32)
        fast, slow = rows.copy(), rows.copy()
        kernels._ckernels.exp_rows(fast, 3, n, 1)
        kernels._ckernels.exp_rows(slow, 3, n, 1, True)
        np.testing.assert_array_equal(_bits(fast), _bits(slow))
    buffer = np.full(20, 7.0, np.float32)
    kernels._ckernels.exp_rows(buffer[:9], 1, 9, 1)
    np.testing.assert_array_equal(buffer[9:], 7.0)


def test_matching_exp_takes_the_variant_with_every_bit_or_none():
    if not available():
        pytest.skip("no compiled kernels")
    assert kernels._matching_exp(_libm_expf()) == 2
    with np.errstate(all="ignore"):
        assert kernels._matching_exp(lambda x: np.nextafter(np.exp(x), np.inf)) == 0
        assert kernels._matching_exp(np.exp) == kernels.exp_variant()


@settings(max_examples=80, deadline=None)
@given(st.lists(st.floats(width=32, allow_nan=True, allow_infinity=True), min_size=1,
                max_size=40))
def test_exp_inplace_gives_numpys_bits(values):
    x = np.array(values, dtype=np.float32)
    with np.errstate(all="ignore"):
        expected = np.exp(x)
        got = kernels.exp_inplace(x.copy())
    np.testing.assert_array_equal(_bits(got), _bits(expected))


def test_exp_inplace_of_other_layouts_is_numpys():
    x = np.linspace(-3, 3, 12).reshape(3, 4)
    np.testing.assert_array_equal(kernels.exp_inplace(x.copy()), np.exp(x))  # float64
    y = np.linspace(-3, 3, 12, dtype=np.float32).reshape(3, 4)[:, ::2]  # strided
    np.testing.assert_array_equal(kernels.exp_inplace(y.copy()), np.exp(y))


@needs_kernels
@pytest.mark.parametrize("variant", ["found", 0])
def test_fused_softmax_kernels_give_the_bits_of_numpys_exp(variant):
    # the softmax, the softmax and vote and the trainer's terms, with the
    # compiled exp in their pass and with numpy's exp between passes: the
    # bits of the numpy references either way
    rng = np.random.default_rng(3)
    logits = _random_logits(rng, (9, 3, 257))
    chosen = kernels.exp_variant() if variant == "found" else 0
    with _exp_found(chosen):
        scores = softmax_rows(logits.copy())
        f = softmax_vote(logits.copy(), 4)
        A = _awkward_rows(rng, 30, 101)
        floor = _awkward_rows(rng, 1, 30)[0]
        fast = A.copy()
        with np.errstate(all="ignore"):
            peak, total = kernels.shifted_exp(fast, floor)
    np.testing.assert_array_equal(_bits(scores), _bits(numpy_reference(softmax_rows,
                                                                       logits.copy())))
    np.testing.assert_array_equal(_bits(f), _bits(numpy_reference(softmax_vote, logits.copy(), 4)))
    slow = A.copy()
    with np.errstate(all="ignore"):
        expected_peak, expected_total = numpy_reference(kernels.shifted_exp, slow, floor)
    for got, expected in ((peak, expected_peak), (total, expected_total), (fast, slow)):
        np.testing.assert_array_equal(_bits(got), _bits(expected))


@needs_kernels
def test_fused_softmax_kernels_portable_twin_gives_the_same_bits():
    from skdroso._core import _ckernels

    variant = kernels.exp_variant() or 2
    rng = np.random.default_rng(4)
    logits = _random_logits(rng, (5, 2, 77))
    outputs = []
    for portable in (False, True):
        rows = logits.copy()
        _ckernels.softmax_rows(rows, 10, 77, variant, portable)
        scores, block = logits.copy(), np.zeros((2, 77), np.float32)
        _ckernels.normalise_vote_members(scores, 5, 2, 77, 3, block, variant, portable)
        A = _awkward_rows(np.random.default_rng(9), 6, 77)
        peak, total = np.empty(6, np.float32), np.empty(6, np.float32)
        with np.errstate(all="ignore"):
            _ckernels.shift_rows_peak(A, 6, 77, np.empty(0, np.float32), False, peak, total,
                                      variant, portable)
        outputs.append([rows, scores, block, A, peak, total])
    for fast, slow in zip(*outputs):
        np.testing.assert_array_equal(_bits(fast), _bits(slow))


@needs_kernels
def test_raw_exp_kernels_check_their_input():
    from skdroso._core import _ckernels

    A = np.zeros((2, 3), np.float32)
    with pytest.raises(ValueError, match="need an exp variant"):
        _ckernels.exp_rows(A, 2, 3, 0)
    with pytest.raises(ValueError, match="exp variant must be 0, 1 or 2, got 5"):
        _ckernels.softmax_rows(A, 2, 3, 5)
    with pytest.raises(ValueError, match="A has 24 bytes, expected 28"):
        _ckernels.exp_rows(A, 1, 7, 1)
    with pytest.raises(ValueError, match="at least one value"):
        _ckernels.softmax_rows(A, 2, 0, 1)
    with pytest.raises(TypeError):
        _ckernels.exp_rows(A.tobytes(), 2, 3, 1)
    with pytest.raises(ValueError, match="exp variant must be 0, 1 or 2, got -1"):
        _ckernels.normalise_vote_members(A, 1, 2, 3, 1, np.zeros(6, np.float32), -1)
