"""VotingDrosoEnsemble: the vote, the stacked fast path, seeds, parallelism, caching."""

import joblib
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from sklearn.linear_model import LogisticRegression
from sklearn.model_selection import GridSearchCV
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.utils._param_validation import InvalidParameterError

from skdroso import DrosoNetClassifier, FlyNetClassifier, VotingDrosoEnsemble
from skdroso.model_selection import TraversalSplit

N_PLACES, N_PIXELS = 40, 128  # the shape of the shared ``route`` fixture


def small_member(**params):
    return DrosoNetClassifier(n_neurons=16, **params)


@pytest.fixture(scope="module")
def ensemble(route):
    X, y, _ = route
    return VotingDrosoEnsemble(
        small_member(), n_estimators=8, vote_range=3, random_state=0
    ).fit(X, y)


def member_scores(ens, X):
    return np.stack([m.predict_proba(X) for m in ens.estimators_])


def test_outputs_follow_the_vote_of_the_members(ensemble, route, reference_vote):
    _, _, query = route
    f = reference_vote(member_scores(ensemble, query), ensemble.vote_range_)
    np.testing.assert_allclose(
        ensemble.decision_function(query), f / ensemble.n_estimators, rtol=1e-5, atol=1e-7
    )
    np.testing.assert_allclose(
        ensemble.predict_proba(query), f / f.sum(axis=1, keepdims=True), rtol=1e-5, atol=1e-7
    )
    np.testing.assert_array_equal(ensemble.predict(query), ensemble.classes_[np.argmax(f, axis=1)])
    np.testing.assert_allclose(ensemble.predict_proba(query).sum(axis=1), 1, rtol=1e-6)


def test_vote_range_resolved_at_fit(route):
    X, y, _ = route
    base = dict(estimator=small_member(max_iter=2), n_estimators=2, random_state=0)
    assert VotingDrosoEnsemble(vote_range=0.5, **base).fit(X, y).vote_range_ == 20
    assert VotingDrosoEnsemble(vote_range=None, **base).fit(X, y).vote_range_ == N_PLACES


@pytest.mark.parametrize("member", [small_member(), FlyNetClassifier(max_iter=20)])
def test_stacked_fast_path_equals_members_own_scores(member, route):
    X, y, query = route
    ens = VotingDrosoEnsemble(member, n_estimators=5, random_state=1).fit(X, y)
    assert ens._stack() is not None
    # int8 members: integer sums, bit-identical; float members: float64 sums
    np.testing.assert_array_equal(ens._member_scores(query), member_scores(ens, query))


@pytest.mark.parametrize("member", [small_member(), FlyNetClassifier(max_iter=20)])
def test_single_frames_equal_the_batch_exactly(member, route):
    X, y, query = route
    ens = VotingDrosoEnsemble(member, n_estimators=4, vote_range=5, random_state=2).fit(X, y)
    batch_scores = ens.decision_function(query)
    batch_proba = ens.predict_proba(query)
    for i in range(0, N_PLACES, 7):
        frame = query[i : i + 1]
        np.testing.assert_array_equal(ens.decision_function(frame), batch_scores[i : i + 1])
        np.testing.assert_array_equal(ens.predict_proba(frame), batch_proba[i : i + 1])
        np.testing.assert_array_equal(
            ens.estimators_[0].predict_proba(frame),
            ens.estimators_[0].predict_proba(query)[i : i + 1],
        )


def test_ensemble_of_16_is_the_first_16_members_of_64(route):
    X, y, query = route
    params = dict(estimator=small_member(max_iter=3), vote_range=4, random_state=7)
    small = VotingDrosoEnsemble(n_estimators=16, **params).fit(X, y)
    large = VotingDrosoEnsemble(n_estimators=64, **params).fit(X, y)
    assert small.seeds_ == large.seeds_[:16]
    for a, b in zip(small.estimators_, large.estimators_[:16]):
        assert a.projection_seed_ == b.projection_seed_
        np.testing.assert_array_equal(a.weights_, b.weights_)
        np.testing.assert_array_equal(a.weight_scale_, b.weight_scale_)
        np.testing.assert_array_equal(a.intercept_, b.intercept_)
    assert len({m.projection_seed_ for m in large.estimators_}) == 64
    truncated = VotingDrosoEnsemble(n_estimators=16, **params).fit(X[:2], y[:2])
    truncated.estimators_ = large.estimators_[:16]
    truncated.classes_ = large.classes_
    truncated.vote_range_ = large.vote_range_
    truncated._reset_derived_state()
    np.testing.assert_array_equal(small.decision_function(query), truncated.decision_function(query))
    np.testing.assert_array_equal(small.predict(query), truncated.predict(query))


@pytest.mark.parametrize(
    "n_jobs, backend",
    [(2, "threading"), (-1, "threading"), (2, "loky"), (-1, "loky")],
)
def test_same_model_whatever_n_jobs_and_backend(ensemble, route, n_jobs, backend):
    X, y, query = route
    with joblib.parallel_config(backend=backend):
        parallel = VotingDrosoEnsemble(
            small_member(), n_estimators=8, vote_range=3, random_state=0, n_jobs=n_jobs
        ).fit(X, y)
    assert parallel.seeds_ == ensemble.seeds_
    np.testing.assert_array_equal(parallel.predict(query), ensemble.predict(query))
    np.testing.assert_array_equal(
        parallel.decision_function(query), ensemble.decision_function(query)
    )


# LogisticRegression warns on one image per class; that is the normal VPR case
_MANY_CLASSES = pytest.mark.filterwarnings("ignore:The number of unique classes:UserWarning")


@_MANY_CLASSES
@pytest.mark.parametrize(
    "base",
    [
        LogisticRegression(max_iter=200),
        make_pipeline(StandardScaler(), LogisticRegression(max_iter=200)),
    ],
    ids=["LogisticRegression", "Pipeline"],
)
def test_generic_base_estimator_votes_through_its_predict_proba(base, route, reference_vote):
    X, y, query = route
    ens = VotingDrosoEnsemble(base, n_estimators=3, vote_range=2, random_state=0).fit(X, y)
    assert ens._stack() is None
    f = reference_vote(member_scores(ens, query), 2)
    np.testing.assert_allclose(ens.decision_function(query), f / 3, rtol=1e-5, atol=1e-7)
    np.testing.assert_array_equal(ens.predict(query), ens.classes_[np.argmax(f, axis=1)])


class CountingDrosoNet(DrosoNetClassifier):
    """A small DrosoNet that appends a line to ``log_file`` at every fit."""

    def __init__(self, log_file=None, n_neurons=16, max_iter=5, random_state=None):
        super().__init__(n_neurons=n_neurons, max_iter=max_iter, random_state=random_state)
        self.log_file = log_file

    def fit(self, X, y, sample_weight=None):
        with open(self.log_file, "a") as log:
            log.write(f"{self.random_state}\n")
        return super().fit(X, y, sample_weight=sample_weight)


def n_fits(log_file):
    return len(log_file.read_text().splitlines()) if log_file.exists() else 0


def test_memory_reuses_members_across_vote_range_and_n_estimators(tmp_path, route):
    X, y, query = route
    log = tmp_path / "fits.log"
    memory = joblib.Memory(tmp_path / "cache", verbose=0)
    params = dict(estimator=CountingDrosoNet(log_file=str(log)), random_state=0, memory=memory)
    first = VotingDrosoEnsemble(n_estimators=6, vote_range=2, **params).fit(X, y)
    assert n_fits(log) == 6
    assert any((tmp_path / "cache").rglob("output.pkl"))
    again = VotingDrosoEnsemble(n_estimators=6, vote_range=None, **params).fit(X, y)
    fewer = VotingDrosoEnsemble(n_estimators=4, vote_range=2, **params).fit(X, y)
    assert n_fits(log) == 6  # nothing retrained
    np.testing.assert_array_equal(again.estimators_[0].weights_, first.estimators_[0].weights_)
    more = VotingDrosoEnsemble(n_estimators=7, vote_range=2, **params).fit(X, y)
    assert n_fits(log) == 7  # only the new member
    uncached = VotingDrosoEnsemble(n_estimators=4, vote_range=2, **{**params, "memory": None})
    uncached.fit(X, y)
    np.testing.assert_array_equal(fewer.decision_function(query), uncached.decision_function(query))
    np.testing.assert_array_equal(more.seeds_[:6], first.seeds_)


class _DictMemory:
    """A memory in scikit-learn's duck-typed sense: only a ``cache`` method."""

    def __init__(self):
        self.calls = 0

    def cache(self, func, ignore=None):
        def cached(*args, **kwargs):
            self.calls += 1
            return func(*args, **kwargs)

        return cached


def test_memory_without_joblib_api_still_fits(route):
    # no check_call_in_cache: every member goes through the object's cache
    X, y, query = route
    memory = _DictMemory()
    ens = VotingDrosoEnsemble(small_member(), n_estimators=3, random_state=0, memory=memory)
    ens.fit(X, y)
    plain = VotingDrosoEnsemble(small_member(), n_estimators=3, random_state=0).fit(X, y)
    assert memory.calls == 3
    np.testing.assert_array_equal(ens.decision_function(query), plain.decision_function(query))


def test_grid_search_with_memory_trains_each_member_once(tmp_path, route):
    X, y, query = route
    log = tmp_path / "fits.log"
    ens = VotingDrosoEnsemble(
        CountingDrosoNet(log_file=str(log)),
        random_state=0,
        memory=joblib.Memory(tmp_path / "cache", verbose=0),
    )
    search = GridSearchCV(
        ens,
        {"vote_range": [1, 5, None], "n_estimators": [2, 4]},
        cv=TraversalSplit(n_reference=N_PLACES),
        refit=False,
    )
    search.fit(np.vstack([X, query]), np.concatenate([y, y]))
    assert len(search.cv_results_["params"]) == 6
    assert n_fits(log) == 4  # the members of the largest ensemble, once each


@pytest.mark.parametrize("vote_range", [-1, 1.5, "wide", 0.0])
def test_invalid_vote_range_is_a_clear_parameter_error(vote_range, route):
    X, y, _ = route
    ens = VotingDrosoEnsemble(small_member(), n_estimators=2, vote_range=vote_range)
    with pytest.raises(InvalidParameterError, match="'vote_range' parameter"):
        ens.fit(X, y)


class PlaceDroppingClassifier(LogisticRegression):
    """Learns from every image but the first: it never sees place 0."""

    def fit(self, X, y, sample_weight=None):
        return super().fit(X[1:], y[1:])


@_MANY_CLASSES
def test_member_that_misses_a_place_fails_clearly(route):
    X, y, _ = route
    ens = VotingDrosoEnsemble(PlaceDroppingClassifier(), n_estimators=2)
    with pytest.raises(ValueError, match="every member must see every place"):
        ens.fit(X, y)


def test_verbose_prints_progress(route, capfd):
    X, y, _ = route
    VotingDrosoEnsemble(small_member(max_iter=2), n_estimators=3, verbose=1).fit(X, y)
    out, err = capfd.readouterr()
    assert out == "" and "VotingDrosoEnsemble: members fitted: 3/3" in err
    VotingDrosoEnsemble(small_member(max_iter=2), n_estimators=3, verbose=0).fit(X, y)
    out, err = capfd.readouterr()
    assert out + err == ""


def test_sample_weight_reaches_every_member(route):
    X, y, _ = route
    weights = np.ones(N_PLACES)
    weights[0] = 0.0
    params = dict(estimator=small_member(), n_estimators=2, random_state=0)
    weighted = VotingDrosoEnsemble(**params).fit(X, y, sample_weight=weights)
    plain = VotingDrosoEnsemble(**params).fit(X, y)
    for a, b in zip(weighted.estimators_, plain.estimators_):
        assert not np.array_equal(a.intercept_, b.intercept_)


def test_threaded_chunked_prediction_equals_one_by_one(route):
    """Large predictions go in chunks shared by threads; the bits do not change."""
    X, y, query = route
    rng = np.random.RandomState(3)
    many = (np.repeat(query, 15, axis=0) + 0.01 * rng.rand(600, X.shape[1])).astype(
        np.float32
    )
    ensemble = VotingDrosoEnsemble(
        DrosoNetClassifier(n_neurons=32), n_estimators=5, n_jobs=2, random_state=0
    ).fit(X, y)
    together = ensemble.decision_function(many)
    ensemble.set_params(n_jobs=1)
    for i in (0, 255, 256, 599):
        np.testing.assert_array_equal(ensemble.decision_function(many[i : i + 1])[0], together[i])
    np.testing.assert_array_equal(ensemble.decision_function(many), together)


@given(n_rows=st.integers(0, 2000), step=st.integers(1, 300), threads=st.integers(1, 5))
def test_even_chunks_cover_the_rows_in_order_and_differ_by_one_at_most(n_rows, step, threads):
    # the ensemble's chunks of a prediction, shared by threads: as many as the
    # bounds ask for (rounded up to a multiple of the threads where they are
    # fewer, rows permitting), contiguous, within the bound, of sizes within
    # one
    from skdroso._base import chunk_slices

    plain = chunk_slices(n_rows, 1, max_rows=step)
    assert len(chunk_slices(n_rows, 1, max_rows=step, even=True)) == len(plain)
    even = chunk_slices(n_rows, 1, max_rows=step, even=True, multiple_of=threads)
    multiple = min(threads, len(plain)) or 1
    expected = min(n_rows, -(-len(plain) // multiple) * multiple)
    assert len(plain) == -(-n_rows // step) and len(even) == expected
    assert [s.start for s in even[1:]] == [s.stop for s in even[:-1]]
    sizes = [s.stop - s.start for s in even]
    if n_rows:
        assert even[0].start == 0 and even[-1].stop == n_rows
        assert max(sizes) <= step and max(sizes) - min(sizes) <= 1 and min(sizes) >= 1


def test_grid_search_with_traversal_split_and_scorer_picks_the_better_setting(route):
    """Two neurons per member carry about one bit per image: clearly worse than 64."""
    from skdroso.metrics import make_sequential_pr_scorer

    X, y, query = route
    search = GridSearchCV(
        VotingDrosoEnsemble(DrosoNetClassifier(), n_estimators=4, random_state=0),
        {"estimator__n_neurons": [2, 64]},
        scoring=make_sequential_pr_scorer(tolerance=1, recall="queries"),
        cv=TraversalSplit(n_reference=N_PLACES),
        refit=False,
    ).fit(np.vstack([X, query]), np.concatenate([y, y]))
    poor, good = search.cv_results_["mean_test_score"]
    assert search.best_params_ == {"estimator__n_neurons": 64}
    assert good > 0.8 and poor < 0.5 * good
