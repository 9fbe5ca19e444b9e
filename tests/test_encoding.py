"""The fly encoding: projection construction, binarisation, invariances."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from skdroso._core.encoding import (
    binarize_top,
    fly_encode,
    fly_projection_indices,
    n_active,
    n_connections,
    project,
)
from skdroso._core.kernels import Projection


def fly_projection(n_features, n_neurons, ratio, seed):
    """One fly projection in the kernels' layout."""
    return Projection([fly_projection_indices(n_features, n_neurons, ratio, seed)], n_features)


def dense_projection(n_features, n_neurons, ratio, seed):
    """The paper's H (transposed) as a dense 0/1 matrix, from the indices."""
    indices = fly_projection_indices(n_features, n_neurons, ratio, seed)
    HT = np.zeros((n_neurons, n_features))
    HT[np.arange(n_neurons)[:, None], indices] = 1.0
    return HT


def _reference_binarize(F, k):
    """Plain loops: the k largest of each row, ties to the lowest index."""
    O = np.zeros(F.shape, dtype=bool)
    for i, row in enumerate(F):
        order = sorted(range(len(row)), key=lambda j: (-row[j], j))
        for j in order[:k]:
            O[i, j] = True
    return O


@pytest.mark.parametrize(
    "n_features, ratio, expected",
    [(2048, 0.1, 205), (10, 0.01, 1), (10, 1.0, 10), (3, 0.5, 2), (1, 0.1, 1)],
)
def test_n_connections_rounds_with_a_floor_of_one(n_features, ratio, expected):
    assert n_connections(n_features, ratio) == expected


@given(
    n_features=st.integers(1, 300),
    n_neurons=st.integers(1, 40),
    ratio=st.floats(0.001, 1.0),
    seed=st.integers(0, 2**63 - 1),
)
@settings(max_examples=60, deadline=None)
def test_each_neuron_connects_to_exactly_c_distinct_pixels(
    n_features, n_neurons, ratio, seed
):
    indices = fly_projection_indices(n_features, n_neurons, ratio, seed)
    c = n_connections(n_features, ratio)
    assert indices.shape == (n_neurons, c)
    assert indices.min() >= 0 and indices.max() < n_features
    for row in indices:
        assert len(np.unique(row)) == c
        assert np.all(np.diff(row) > 0)
    dense = dense_projection(n_features, n_neurons, ratio, seed)
    np.testing.assert_array_equal(dense.sum(axis=1), c)  # c distinct pixels each


def test_projection_is_frozen_across_versions():
    """Pinned output: a change here would silently change every saved model."""
    indices = fly_projection_indices(2048, 192, 0.1, 12345)
    assert indices[0, :5].tolist() == [3, 7, 11, 13, 15]
    assert indices[191, -3:].tolist() == [2027, 2030, 2034]
    assert int(indices.sum()) == 40308303
    assert fly_projection_indices(10, 3, 0.3, 7).tolist() == [
        [1, 8, 9],
        [2, 4, 8],
        [5, 7, 9],
    ]


def test_vectorised_seeds_equal_one_call_per_seed():
    seeds = [0, 1, 2**40, 99]
    together = fly_projection_indices(500, 17, 0.2, seeds)
    for seed, member in zip(seeds, together):
        np.testing.assert_array_equal(member, fly_projection_indices(500, 17, 0.2, seed))


def test_different_seeds_give_different_projections():
    a = fly_projection_indices(2048, 192, 0.1, 0)
    b = fly_projection_indices(2048, 192, 0.1, 1)
    assert not np.array_equal(a, b)


def test_pixel_usage_is_close_to_uniform():
    indices = fly_projection_indices(200, 2000, 0.1, 3)
    counts = np.bincount(indices.ravel(), minlength=200)
    # 2000 neurons x 20 connections over 200 pixels: 200 per pixel on average
    assert counts.min() > 140 and counts.max() < 260


@given(
    F=arrays(
        np.float32,
        st.tuples(st.integers(1, 6), st.integers(1, 12)),
        elements=st.sampled_from([-1.0, 0.0, 0.5, 1.0, 2.0]),
    ),
    data=st.data(),
)
@settings(max_examples=150, deadline=None)
def test_binarize_matches_plain_loop_reference_with_ties(F, data):
    k = data.draw(st.integers(1, F.shape[1]))
    O = binarize_top(F, k)
    np.testing.assert_array_equal(O, _reference_binarize(F, k))
    np.testing.assert_array_equal(O.sum(axis=1), k)


def test_n_active_is_half_by_default():
    assert n_active(192, 0.5) == 96
    assert n_active(3, 0.01) == 1


@given(
    pixels=arrays(
        np.float32, st.tuples(st.integers(1, 5), st.just(64)), elements=st.integers(0, 255)
    ),
    shift=st.integers(-1000, 1000),
    log2_scale=st.integers(-6, 6),
    seed=st.integers(0, 2**32),
)
@settings(max_examples=80, deadline=None)
def test_code_is_invariant_to_shift_and_positive_scale(pixels, shift, log2_scale, seed):
    # integer pixels, integer shifts and power-of-two scales keep the sums
    # exact, so the invariance must hold bit for bit
    HT = fly_projection(64, 48, 0.25, seed)
    k = n_active(48, 0.5)
    codes = fly_encode(pixels, HT, k)
    np.testing.assert_array_equal(fly_encode(pixels + shift, HT, k), codes)
    np.testing.assert_array_equal(fly_encode(pixels * 2.0**log2_scale, HT, k), codes)


def test_project_matches_dense_product_and_is_batch_independent():
    rng = np.random.RandomState(0)
    X = rng.rand(50, 300).astype(np.float32)
    HT = fly_projection(300, 40, 0.1, 5)
    F = project(X, HT)
    np.testing.assert_allclose(F, X @ dense_projection(300, 40, 0.1, 5).T, rtol=1e-5)
    for i in (0, 17, 49):
        np.testing.assert_array_equal(project(X[i : i + 1], HT)[0], F[i])


def test_stacked_projections_encode_every_member_at_once():
    rng = np.random.RandomState(1)
    X = rng.rand(7, 120).astype(np.float32)
    parts = [fly_projection_indices(120, 10, 0.2, s) for s in (4, 5, 6)]
    F = project(X, Projection(parts, 120))
    for m, part in enumerate(parts):
        alone = project(X, Projection([part], 120))
        np.testing.assert_array_equal(F[:, 10 * m : 10 * (m + 1)], alone)
