"""The range vote against a plain-loop transcription of the paper's formulas."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from skdroso._core.vote import (
    candidate_vote,
    candidate_vote_bytes,
    range_vote,
    resolve_vote_range,
    standardised_sum,
    top_candidates,
)


def assert_matches_reference(reference_vote, scores, r):
    f = range_vote(scores, r)
    expected = reference_vote(scores, r)
    np.testing.assert_allclose(f, expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(np.argmax(f, axis=1), np.argmax(expected, axis=1))


# Scores are drawn from a small grid, so ties (in s^d and in f) are frequent
# and the argmax of f is never decided by float rounding.
@st.composite
def vote_cases(draw):
    n_members = draw(st.integers(1, 12))
    n_queries = draw(st.integers(1, 4))
    n_places = draw(st.integers(1, 15))
    grid = st.integers(0, 8).map(lambda k: k / 8)
    scores = draw(arrays(np.float64, (n_members, n_queries, n_places), elements=grid))
    vote_range = draw(
        st.one_of(
            st.integers(0, 2 * n_places + 1),
            st.floats(0.01, 1.0),
            st.none(),
        )
    )
    return scores, resolve_vote_range(vote_range, n_places)


@settings(max_examples=150, deadline=None)
@given(vote_cases())
def test_range_vote_equals_reference(reference_vote, case):
    scores, r = case
    assert_matches_reference(reference_vote, scores, r)


@pytest.mark.parametrize("r", [0, 1, 3, 9, 10, 50])
@pytest.mark.parametrize("best", ["first", "last", "mixed"])
def test_window_clipped_at_both_ends_of_the_route(reference_vote, r, best):
    rng = np.random.RandomState(r)
    n_members, n_places = 9, 10
    scores = rng.uniform(0.0, 0.5, size=(n_members, 3, n_places))
    ends = {"first": [0] * n_members, "last": [n_places - 1] * n_members}
    ends["mixed"] = [0, n_places - 1] * 4 + [0]
    for d, p in enumerate(ends[best]):
        scores[d, :, p] = 1.0
    assert_matches_reference(reference_vote, scores, r)
    f = range_vote(scores, r)
    if best == "first":
        # nothing beyond place r can receive a vote
        assert np.all(f[:, r + 1 :] == 0)
        assert np.all(np.argmax(f, axis=1) == 0)
    elif best == "last":
        assert np.all(f[:, : max(0, n_places - 1 - r)] == 0)
        assert np.all(np.argmax(f, axis=1) == n_places - 1)


def test_radius_zero_counts_only_each_members_best_score():
    scores = np.array([[[0.2, 0.5, 0.3]], [[0.4, 0.1, 0.5]], [[0.1, 0.6, 0.3]]])
    np.testing.assert_allclose(range_vote(scores, 0), [[0.0, 1.1, 0.5]])


def test_unbounded_vote_is_the_sum_of_scores():
    scores = np.random.RandomState(0).rand(5, 4, 7)
    r = resolve_vote_range(None, 7)
    np.testing.assert_allclose(range_vote(scores, r), scores.sum(axis=0))


def test_ties_in_member_scores_go_to_the_first_place():
    # both places 1 and 3 are best; the window opens around place 1 only
    scores = np.array([[[0.0, 0.4, 0.0, 0.4, 0.2]]])
    np.testing.assert_allclose(range_vote(scores, 1), [[0.0, 0.4, 0.0, 0.0, 0.0]])


def test_range_vote_keeps_float32():
    scores = np.random.RandomState(0).rand(3, 2, 5).astype(np.float32)
    assert range_vote(scores, 1).dtype == np.float32


@pytest.mark.parametrize(
    "vote_range, n_places, expected",
    [
        (3, 1000, 3),  # an int is a number of places
        (0, 1000, 0),
        (5000, 1000, 1000),  # clipped to n_places: the window is the route
        (0.5, 1000, 500),  # a float is a fraction, floored
        (0.5, 7, 3),
        (0.999, 10, 9),
        (0.001, 100, 0),
        (None, 1000, 1000),  # unbounded soft vote
        (1, 40, 1),  # the int 1 is one place ...
        (1.0, 40, 40),  # ... the float 1.0 the whole route
        (np.int64(2), 40, 2),
    ],
)
def test_resolve_vote_range(vote_range, n_places, expected):
    r = resolve_vote_range(vote_range, n_places)
    assert r == expected
    assert type(r) is int


def reference_candidate_vote(scores, r, n_candidates):
    """The multi-candidate vote, one member, candidate and place at a time.

    Candidates: the places sorted by score, highest first, lower place first
    on ties; the j-th (j = 1..n) opens [p_j - r, p_j + r] with weight 1 / j;
    f_i = sum_d sum_j s^d_i / j [i in window j].
    """
    n_members, n_queries, n_places = scores.shape
    n = min(n_candidates, n_places)
    f = np.zeros((n_queries, n_places), dtype=np.float64)
    for q in range(n_queries):
        for d in range(n_members):
            s = scores[d, q]
            ranked = sorted(range(n_places), key=lambda i: (-s[i], i))
            for j, p in enumerate(ranked[:n], start=1):
                for i in range(max(0, p - r), min(n_places - 1, p + r) + 1):
                    f[q, i] += s[i] / j
    return f


@st.composite
def candidate_cases(draw):
    scores, r = draw(vote_cases())
    return scores, r, draw(st.integers(1, 12))


@settings(max_examples=150, deadline=None)
@given(candidate_cases())
def test_candidate_vote_equals_reference(case):
    scores, r, n = case
    f = candidate_vote(scores, r, n)
    expected = reference_candidate_vote(scores, r, n)
    np.testing.assert_allclose(f, expected, rtol=1e-5, atol=1e-6)
    # bounds of the formula: at least the paper's vote, at most H_n times the soft vote
    harmonic = sum(1 / j for j in range(1, min(n, scores.shape[2]) + 1))
    assert np.all(f >= range_vote(scores, r) - 1e-9)
    assert np.all(f <= harmonic * scores.sum(axis=0) + 1e-9)


@settings(max_examples=100, deadline=None)
@given(vote_cases(), st.sampled_from([np.float32, np.float64]))
def test_one_candidate_is_the_papers_vote_bit_for_bit(reference_vote, case, dtype):
    scores, r = case
    scores = scores.astype(dtype)
    np.testing.assert_array_equal(candidate_vote(scores, r, 1), range_vote(scores, r))
    assert_matches_reference(reference_vote, scores, r)  # and so the plain-loop paper's vote


def test_top_candidates_order_and_ties():
    scores = np.array([[[0.2, 0.4, 0.1, 0.4, 0.2]]])
    assert top_candidates(scores, 1).tolist() == [[[1]]]
    assert top_candidates(scores, 3).tolist() == [[[1, 3, 0]]]
    assert top_candidates(scores, 5).tolist() == [[[1, 3, 0, 4, 2]]]


def test_second_candidate_rescues_a_member_whose_best_place_is_wrong():
    # the members' best places are 0, 3 and 4; their second 3, 4 and 3
    scores = np.array([[[0.5, 0.0, 0.0, 0.45, 0.05]],
                       [[0.2, 0.15, 0.0, 0.35, 0.3]],
                       [[0.1, 0.0, 0.12, 0.38, 0.4]]])
    assert np.argmax(candidate_vote(scores, 0, 1)) == 0  # 0.5 against 0.35 and 0.4
    assert np.argmax(candidate_vote(scores, 0, 2)) == 3  # 0.45/2 + 0.35 + 0.38/2


def test_candidates_outside_every_window_get_exactly_zero():
    scores = np.random.RandomState(0).rand(6, 3, 40).astype(np.float32)
    f = candidate_vote(scores, 1, 3)
    assert f.dtype == np.float32
    places = top_candidates(scores, 3)
    covered = np.zeros(f.shape, dtype=bool)
    for d in range(6):
        for q in range(3):
            for p in places[d, q]:
                covered[q, max(0, p - 1) : p + 2] = True
    assert np.all(f[~covered] == 0) and np.all(f[covered] > 0)



def _peak_bytes(function, *args):
    import tracemalloc

    tracemalloc.start()
    try:
        function(*args)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("n_candidates", [1, 3, 10])
def test_candidate_vote_holds_no_copy_of_the_scores(n_candidates):
    # 64 members: the temporaries are those of a block of members (counted by
    # candidate_vote_bytes), not copies and masks of all the scores (2.5 times
    # their size before); numpy's ufunc buffers add a fixed 128 KiB
    n_members, n_queries, n_places = 64, 8, 2000
    scores = np.random.RandomState(0).dirichlet(np.ones(n_places), (n_members, n_queries))
    scores = scores.astype(np.float32)
    peak = _peak_bytes(candidate_vote, scores, 30, n_candidates)
    counted = n_queries * candidate_vote_bytes(n_members, n_places, n_candidates)
    assert peak <= counted - scores.nbytes + 2**17
    assert peak < 0.4 * scores.nbytes


def test_standardised_sum_weights_each_standardised_vote():
    rng = np.random.RandomState(0)
    votes = [rng.rand(4, 7), rng.rand(4, 7), np.ones((4, 7))]  # the last one flat
    weights = (1.5, 0.5, 2.0)
    expected = np.zeros((4, 7))
    for w, f in zip(weights, votes):
        for q in range(4):
            mean, std = f[q].mean(), f[q].std()
            expected[q] += w * ((f[q] - mean) / std if std > 0 else 0.0)
    expected -= expected.min(axis=1, keepdims=True)
    np.testing.assert_allclose(standardised_sum(votes, weights), expected, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(standardised_sum(votes, (1, 1, 1)), standardised_sum(votes))
