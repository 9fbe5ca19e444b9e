"""RegionDrosoEnsemble: regions, region members, the stacked path, cache, files."""

import joblib
import numpy as np
import pytest
from sklearn.base import clone
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.linear_model import LogisticRegression
from sklearn.utils._param_validation import InvalidParameterError
from test_ensemble import CountingDrosoNet, n_fits
from test_vote import reference_candidate_vote

from skdroso import DrosoNetClassifier, RegionDrosoEnsemble, VotingDrosoEnsemble, io
from skdroso._core.vote import candidate_vote
from skdroso._region import region_boxes, region_pixels, shifted_view_columns
from skdroso.preprocessing import ImagePreprocessor

SHAPE = (8, 16)  # the 128 pixels of the shared ``route`` fixture as an image


def small_member(**params):
    return DrosoNetClassifier(n_neurons=16, **params)


def make(**params):
    defaults = dict(
        estimator=small_member(), regions=((1, 1), (3, 1), (1, 2)), image_shape=SHAPE,
        n_estimators_per_region=2, vote_range=3, random_state=0,
    )
    return RegionDrosoEnsemble(**{**defaults, **params})


@pytest.fixture(scope="module")
def ensemble(route):
    X, y, _ = route
    return make(n_candidates=2).fit(X, y)


def own_scores(ens, X):
    """Each member's predict_proba on its own region's columns."""
    return np.stack([
        m.predict_proba(X[:, region_pixels(ens.regions_[r], ens.image_shape_)])
        for m, r in zip(ens.estimators_, ens.member_regions_)
    ])


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 12), st.integers(1, 12), st.integers(1, 5), st.integers(1, 5))
def test_a_grid_cuts_the_image_into_disjoint_cells(height, width, n_rows, n_cols):
    boxes = region_boxes((n_rows, n_cols), (height, width))
    assert len(boxes) == n_rows * n_cols
    count = np.zeros((height, width), dtype=int)
    for top, bottom, left, right in boxes:
        assert bottom > top and right > left  # no cell is empty
        count[top:bottom, left:right] += 1
    if n_rows <= height and n_cols <= width:
        assert np.all(count == 1)  # a partition
    else:
        assert np.all(count >= 1)  # more cells than pixels: cells share pixels


def test_overlap_grows_cells_inside_the_image():
    assert region_boxes((2, 1), (10, 4), overlap=0.5).tolist() == [[0, 7, 0, 4], [3, 10, 0, 4]]
    assert region_boxes([(1, 1), (0, 2, 1, 3)], (10, 4)).tolist() == [[0, 10, 0, 4], [0, 2, 1, 3]]


def test_region_pixels_are_row_major_like_image_preprocessor():
    # an image whose top band is white: ImagePreprocessor's rows put it in region (0, 8)
    image = np.zeros((32, 64), dtype=np.uint8)
    image[:8] = 255
    row = ImagePreprocessor(patch_normalization=None).fit_transform([image])[0]
    top = region_pixels((0, 8, 0, 64), (32, 64))
    assert np.all(row[top] == 1) and np.all(np.delete(row, top) == 0)
    np.testing.assert_array_equal(
        region_pixels((1, 3, 2, 5), (4, 6)), np.arange(24).reshape(4, 6)[1:3, 2:5].ravel()
    )


def test_members_are_droso_nets_fitted_on_their_regions(ensemble, route):
    X, y, _ = route
    assert len(ensemble.regions_) == 6 and len(ensemble.estimators_) == 12
    np.testing.assert_array_equal(ensemble.member_regions_, np.arange(12) % 6)
    for member, region in zip(ensemble.estimators_, ensemble.member_regions_):
        columns = region_pixels(ensemble.regions_[region], SHAPE)
        alone = small_member(random_state=member.random_state).fit(X[:, columns], y)
        np.testing.assert_array_equal(member.weights_, alone.weights_)
        assert member.n_features_in_ == len(columns)


def test_stacked_path_equals_members_on_their_own_columns(ensemble, route):
    X, _, query = route
    stack = ensemble._stack()
    assert len(stack.groups) > 1  # regions of different sizes: several FlyStacks
    assert stack.n_members == len(ensemble.estimators_)
    np.testing.assert_array_equal(ensemble._member_scores(query), own_scores(ensemble, query))
    plain = clone(ensemble).set_params(region_norm=None).fit(*route[:2])
    f = reference_candidate_vote(own_scores(ensemble, query).astype(np.float64), 3, 2)
    np.testing.assert_array_equal(plain.predict(query), ensemble.classes_[np.argmax(f, 1)])
    np.testing.assert_allclose(plain.decision_function(query), f / (12 * 1.5), rtol=1e-5)


def reference_standardised_vote(ens, scores, weights=None):
    """The region-normalised vote, one region, query and place at a time.

    Region g's vote f^g (the candidate vote of its members); z^g_i = (f^g_i -
    mean f^g) / std f^g over the places (0 for a flat vote); f = sum_g w_g z^g
    less its minimum (w_g = 1 without weights); decision_function = f / sum_g w_g.
    """
    n_regions, (n_voters, n_queries, n_places) = len(ens.regions_), scores.shape
    weights = [1.0] * n_regions if weights is None else list(weights)
    regions = np.tile(ens.member_regions_, n_voters // len(ens.estimators_))
    z = np.zeros((n_queries, n_places))
    for g in range(n_regions):
        f = reference_candidate_vote(scores[regions == g].astype(np.float64), ens.vote_range_,
                                     ens.n_candidates)
        for q in range(n_queries):
            mean = sum(f[q]) / n_places
            std = (sum((v - mean) ** 2 for v in f[q]) / n_places) ** 0.5
            for i in range(n_places):
                z[q, i] += weights[g] * ((f[q, i] - mean) / std if std > 0 else 0.0)
    return (z - z.min(axis=1, keepdims=True)) / sum(weights)


@pytest.mark.parametrize("shifts", [(0,), (-2, 0, 3)])
def test_region_normalised_vote_equals_the_reference(ensemble, route, shifts):
    X, y, query = route
    model = clone(ensemble).set_params(query_shifts=shifts).fit(X, y)
    scores = model._member_scores(query)
    assert scores.shape[0] == len(shifts) * len(model.estimators_)
    expected = reference_standardised_vote(model, scores)
    np.testing.assert_allclose(model.decision_function(query), expected, rtol=1e-4, atol=1e-5)
    np.testing.assert_array_equal(model.predict(query), model.classes_[np.argmax(expected, 1)])
    proba = model.predict_proba(query)
    np.testing.assert_allclose(proba.sum(axis=1), 1, rtol=1e-6)
    assert np.all(proba >= 0)


@pytest.mark.parametrize("shifts", [(0,), (-2, 0, 3)])
def test_region_weights_weight_the_standardised_votes_as_the_reference(ensemble, route, shifts):
    X, y, query = route
    weights = (1.5, 0.25, 1.0, 3.0, 0.5, 2.0)  # one per region of make(): 1 + 3 + 2
    model = clone(ensemble).set_params(query_shifts=shifts, region_weights=weights).fit(X, y)
    scores = model._member_scores(query)
    expected = reference_standardised_vote(model, scores, weights)
    np.testing.assert_allclose(model.decision_function(query), expected, rtol=1e-4, atol=1e-5)
    np.testing.assert_array_equal(model.predict(query), model.classes_[np.argmax(expected, 1)])
    plain = clone(ensemble).set_params(query_shifts=shifts).fit(X, y)
    assert not np.allclose(model.decision_function(query), plain.decision_function(query))
    proba = model.predict_proba(query)
    np.testing.assert_allclose(proba.sum(axis=1), 1, rtol=1e-6)
    assert np.all(proba >= 0)


def test_no_region_weights_are_todays_vote_bit_for_bit(ensemble, route):
    X, y, query = route
    assert ensemble.region_weights is None
    n_regions = len(ensemble.regions_)
    scores = ensemble._member_scores(query)
    votes = [candidate_vote(scores[ensemble.member_regions_ == g], ensemble.vote_range_,
                            ensemble.n_candidates) for g in range(n_regions)]
    # the sum before region_weights existed: the standardised votes added as they are
    total = np.zeros(votes[0].shape)
    for f in votes:
        f = f.astype(np.float64)
        mean, std = f.mean(axis=1, keepdims=True), f.std(axis=1, keepdims=True)
        total += np.divide(f - mean, std, out=np.zeros_like(f), where=std > 0)
    total -= total.min(axis=1, keepdims=True)
    total[~total.any(axis=1)] = 1.0
    np.testing.assert_array_equal(ensemble._vote_rows(query), total.astype(np.float32))
    np.testing.assert_array_equal(
        ensemble.decision_function(query), total.astype(np.float32) / np.float32(n_regions))
    ones = clone(ensemble).set_params(region_weights=[1] * n_regions).fit(X, y)
    np.testing.assert_array_equal(ones.predict_proba(query), ensemble.predict_proba(query))
    np.testing.assert_array_equal(ones.decision_function(query), ensemble.decision_function(query))


def test_weights_scaled_all_alike_change_nothing_in_predict(ensemble, route):
    X, y, query = route
    weights = (1.5, 1.5, 1.0, 0.75, 1.25, 1.0)
    model = clone(ensemble).set_params(region_weights=weights).fit(X, y)
    scaled = clone(ensemble).set_params(region_weights=[4 * w for w in weights]).fit(X, y)
    np.testing.assert_array_equal(scaled.predict(query), model.predict(query))
    np.testing.assert_allclose(scaled.decision_function(query), model.decision_function(query),
                               rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize(
    "weights, message",
    [
        ((1.0, 1.0), r"one number per region \(6 regions\)"),
        ((1.0,) * 7, r"one number per region \(6 regions\)"),
        ((1.0, 1.0, "a", 1.0, 1.0, 1.0), "one number per region"),
        ((1.0, 1.0, True, 1.0, 1.0, 1.0), "one number per region"),
        ((1.0, 0.0, 1.0, 1.0, 1.0, 1.0), "positive and finite"),
        ((1.0, -1.0, 1.0, 1.0, 1.0, 1.0), "positive and finite"),
        ((1.0, np.nan, 1.0, 1.0, 1.0, 1.0), "positive and finite"),
        ((1.0, np.inf, 1.0, 1.0, 1.0, 1.0), "positive and finite"),
    ],
)
def test_bad_region_weights_are_clear_errors(weights, message, route):
    X, y, _ = route
    ens = make(region_weights=weights)
    with pytest.raises(ValueError, match=message):
        ens.fit(X, y)
    assert not [key for key in vars(ens) if key.endswith("_")]  # nothing half-fitted


def test_region_weights_need_the_standardised_vote(route):
    X, y, _ = route
    with pytest.raises(ValueError, match="region_weights .* needs region_norm='zscore'"):
        make(region_weights=(1.0,) * 6, region_norm=None).fit(X, y)
    with pytest.raises(InvalidParameterError, match="'region_weights' parameter"):
        make(region_weights=2.0).fit(X, y)


def test_region_weights_set_after_fit_are_checked_when_voting(ensemble, route):
    X, y, query = route
    model = clone(ensemble).fit(X, y).set_params(region_weights=(1.0, 2.0))
    with pytest.raises(ValueError, match="one number per region"):
        model.predict(query)


def test_region_weights_survive_the_model_file(ensemble, route, tmp_path):
    X, y, query = route
    model = clone(ensemble).set_params(region_weights=(1.5, 1.5, 1, 1, 2, 0.5)).fit(X, y)
    io.save(model, tmp_path / "weighted.skdroso")
    loaded = io.load(tmp_path / "weighted.skdroso")
    assert tuple(loaded.region_weights) == (1.5, 1.5, 1, 1, 2, 0.5)
    np.testing.assert_array_equal(loaded.predict_proba(query), model.predict_proba(query))


def reference_moved(rows, shape, shift, horizon=None):
    """Each row-major image of ``rows`` moved ``shift`` pixels left, row by row (plain loops).

    Row ``r`` moves by ``round(shift * share_r)``, its edge pixels repeated:
    ``share_r = 1`` without a horizon, else 0 down to the horizon row
    ``horizon * (height - 1)`` and rising linearly to 1 at the bottom row.
    """
    height, width = shape
    images = rows.reshape(len(rows), height, width)
    moved = np.empty_like(images)
    for r in range(height):
        if horizon is None:
            share = 1.0
        else:
            top = horizon * (height - 1)
            share = min(1.0, max(0.0, (r - top) / max(height - 1 - top, 1e-9)))
        offset = round(shift * share)
        for c in range(width):
            moved[:, r, c] = images[:, r, min(max(c + offset, 0), width - 1)]
    return moved.reshape(len(rows), -1)


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 9), st.integers(1, 9), st.integers(-8, 8),
    st.one_of(st.none(), st.floats(0, 1)),
)
def test_shifted_view_columns_move_each_row_by_its_share(height, width, shift, horizon):
    rows = np.arange(3 * height * width, dtype=np.float64).reshape(3, -1)
    columns = shifted_view_columns((height, width), shift, horizon)
    np.testing.assert_array_equal(
        rows[:, columns], reference_moved(rows, (height, width), shift, horizon)
    )


@pytest.mark.parametrize("horizon", [None, 0.5])
def test_query_shifts_read_the_region_moved_sideways(ensemble, route, horizon):
    # member k at shift t sees its region of the query moved t pixels, edges
    # repeated (with a horizon: the rows below it, by their share)
    X, y, query = route
    model = clone(ensemble).set_params(query_shifts=(0, 2, -3), shift_horizon=horizon).fit(X, y)
    scores = model._member_scores(query[:4])
    n = len(model.estimators_)
    for t, shift in enumerate((0, 2, -3)):
        moved = reference_moved(query[:4], SHAPE, shift, horizon)
        np.testing.assert_array_equal(scores[t * n : (t + 1) * n], own_scores(model, moved))
    # a shifted view is not the unshifted one (the test would pass without shifts otherwise)
    assert not np.array_equal(scores[:n], scores[n : 2 * n])
    if horizon is not None:  # the rows above the horizon do not move: the top band reads them
        top = [k for k, r in enumerate(model.member_regions_)
               if model.regions_[r][1] <= horizon * (SHAPE[0] - 1)]
        assert top
        np.testing.assert_array_equal(scores[top], scores[[n + k for k in top]])


@pytest.mark.parametrize("horizon", [None, 0.25])
def test_train_shifts_train_every_member_on_the_shifted_references(route, horizon):
    # each member's training set is its region of every reference at every
    # train shift, each view one more sample of the row's place (weights too)
    X, y, query = route
    weights = np.linspace(0.5, 2, len(y))
    shifts = (0, 3, -2)
    model = make(regions=(2, 1), train_shifts=shifts, shift_horizon=horizon).fit(
        X, y, sample_weight=weights
    )
    views = np.concatenate([reference_moved(X, SHAPE, d, horizon) for d in shifts])
    for member, region in zip(model.estimators_, model.member_regions_):
        columns = region_pixels(model.regions_[region], SHAPE)
        expected = clone(member).fit(
            views[:, columns], np.tile(y, len(shifts)), sample_weight=np.tile(weights, 3)
        )
        np.testing.assert_array_equal(member.weights_, expected.weights_)
        np.testing.assert_array_equal(member.intercept_, expected.intercept_)
    # the views changed what the members learned, and prediction reads the query as is
    plain = make(regions=(2, 1)).fit(X, y, sample_weight=weights)
    assert not np.array_equal(plain.estimators_[0].weights_, model.estimators_[0].weights_)
    np.testing.assert_array_equal(model._member_scores(query), own_scores(model, query))
    one = np.concatenate([model.predict_proba(query[i : i + 1]) for i in range(5)])
    np.testing.assert_array_equal(one, model.predict_proba(query[:5]))


def test_single_frames_equal_the_batch_exactly(ensemble, route):
    _, _, query = route
    batch = ensemble.predict_proba(query)
    one = np.concatenate([ensemble.predict_proba(query[i : i + 1]) for i in range(len(query))])
    np.testing.assert_array_equal(one, batch)


def test_whole_image_region_is_the_voting_ensemble_bit_for_bit(route):
    X, y, query = route
    region = make(
        regions=(1, 1), image_shape=None, n_estimators_per_region=5, n_candidates=1,
        region_norm=None,
    )
    region.fit(X, y)
    voting = VotingDrosoEnsemble(small_member(), n_estimators=5, vote_range=3, random_state=0)
    voting.fit(X, y)
    np.testing.assert_array_equal(region.decision_function(query), voting.decision_function(query))
    assert region.seeds_ == voting.seeds_


def test_more_candidates_change_the_vote_not_the_members(ensemble, route):
    X, y, query = route
    one = make(n_candidates=1).fit(X, y)
    for a, b in zip(one.estimators_, ensemble.estimators_):
        np.testing.assert_array_equal(a.weights_, b.weights_)
    assert not np.array_equal(one.decision_function(query), ensemble.decision_function(query))
    plain = clone(ensemble).set_params(region_norm=None).fit(X, y)
    assert np.all(plain.decision_function(query) <= 1 + 1e-6)  # f / (n_members * W)


def test_parallel_fit_gives_the_same_model(ensemble, route):
    X, y, query = route
    parallel = make(n_candidates=2, n_jobs=2).fit(X, y)
    np.testing.assert_array_equal(parallel.predict_proba(query), ensemble.predict_proba(query))


@pytest.mark.filterwarnings("ignore:The number of unique classes:UserWarning")
def test_generic_members_predict_on_their_region_columns(route):
    X, y, query = route
    ens = make(estimator=LogisticRegression(max_iter=200), regions=(2, 1)).fit(X, y)
    assert ens._stack() is None
    scores = np.stack([
        m.predict_proba(query[:, region_pixels(ens.regions_[r], SHAPE)])
        for m, r in zip(ens.estimators_, ens.member_regions_)
    ])
    np.testing.assert_allclose(ens._member_scores(query), scores, rtol=1e-6)


def test_memory_reuses_members_across_candidates_and_members_per_region(tmp_path, route):
    X, y, query = route
    log = tmp_path / "fits.log"
    memory = joblib.Memory(tmp_path / "cache", verbose=0)
    params = dict(estimator=CountingDrosoNet(log_file=str(log)), regions=(2, 1), memory=memory)
    first = make(n_estimators_per_region=3, **params).fit(X, y)
    assert n_fits(log) == 6
    make(n_estimators_per_region=3, n_candidates=3, **params).fit(X, y)
    fewer = make(n_estimators_per_region=2, **params).fit(X, y)
    assert n_fits(log) == 6  # nothing retrained
    uncached = make(n_estimators_per_region=2, **{**params, "memory": None}).fit(X, y)
    np.testing.assert_array_equal(fewer.decision_function(query), uncached.decision_function(query))
    make(n_estimators_per_region=3, regions=(1, 2), memory=memory,
         estimator=params["estimator"]).fit(X, y)
    assert n_fits(log) == 6 + 4 + 6  # the uncached fit, then other regions: other members
    # a horizon without train shifts trains the same members; train shifts other ones
    make(n_estimators_per_region=3, shift_horizon=0.5, **params).fit(X, y)
    assert n_fits(log) == 16
    make(n_estimators_per_region=3, train_shifts=(0, 1), **params).fit(X, y)
    assert n_fits(log) == 22
    assert first.seeds_[:4] == fewer.seeds_


def test_model_file_round_trip(ensemble, route, tmp_path):
    _, _, query = route
    io.save(ensemble, tmp_path / "region.skdroso")
    loaded = io.load(tmp_path / "region.skdroso")
    assert type(loaded) is RegionDrosoEnsemble
    np.testing.assert_array_equal(loaded.predict_proba(query), ensemble.predict_proba(query))
    np.testing.assert_array_equal(loaded.regions_, ensemble.regions_)


def test_image_shape_that_does_not_match_fails_before_fitting(route):
    X, y, _ = route
    ens = RegionDrosoEnsemble(n_estimators_per_region=1)
    with pytest.raises(ValueError, match=r"X has 128 pixels per row, but image_shape=\(32, 64\)"):
        ens.fit(X, y)
    assert not [key for key in vars(ens) if key.endswith("_")]  # nothing half-fitted


@pytest.mark.parametrize(
    "regions, message",
    [
        ([(0, 1)], r"Region \(0, 1\) is neither a grid"),
        ([(0, 9, 0, 4)], r"box \(top, bottom, left, right\)"),
        ([], "non-empty list"),
    ],
)
def test_bad_regions_are_clear_errors(regions, message, route):
    X, y, _ = route
    with pytest.raises(ValueError, match=message):
        make(regions=regions).fit(X, y)


@pytest.mark.parametrize("name", ["query_shifts", "train_shifts"])
@pytest.mark.parametrize("shifts", [(), (0, 0), (0.5,), (16,), (True,)])
def test_bad_shifts_are_clear_errors(name, shifts, route):
    X, y, _ = route
    ens = make(**{name: shifts})
    with pytest.raises(ValueError, match=f"{name} must be distinct ints"):
        ens.fit(X, y)
    assert not [key for key in vars(ens) if key.endswith("_")]  # nothing half-fitted


def test_bad_parameter_types_are_parameter_errors(route):
    X, y, _ = route
    with pytest.raises(InvalidParameterError, match="'overlap' parameter"):
        make(overlap=2.0).fit(X, y)
    with pytest.raises(InvalidParameterError, match="'regions' parameter"):
        make(regions="bands").fit(X, y)
    with pytest.raises(InvalidParameterError, match="'region_norm' parameter"):
        make(region_norm="max").fit(X, y)
    with pytest.raises(InvalidParameterError, match="'shift_horizon' parameter"):
        make(shift_horizon=1.5).fit(X, y)
    with pytest.raises(InvalidParameterError, match="'train_shifts' parameter"):
        make(train_shifts=2).fit(X, y)


@pytest.mark.parametrize(
    "attribute, value, message",
    [
        ("member_regions_", np.zeros(12, dtype=int), "member_regions_"),
        ("regions_", np.zeros((6, 4), dtype=np.int64), "regions_"),
        ("image_shape_", (16, 8), "image_shape_"),
    ],
)
def test_a_tampered_region_state_is_refused(ensemble, attribute, value, message):
    import copy

    from skdroso._fitted_state import StateError, check_fitted_state

    check_fitted_state(ensemble, True)  # the fitted state itself passes
    tampered = copy.copy(ensemble)
    setattr(tampered, attribute, value)
    with pytest.raises(StateError, match=message):
        check_fitted_state(tampered, True)


def test_region_ensemble_cannot_grow_and_says_so():
    from skdroso import RegionDrosoEnsemble

    model = RegionDrosoEnsemble()
    assert not hasattr(model, "partial_fit")
    with pytest.raises(AttributeError, match="partial_fit") as info:
        model.partial_fit
    assert "refit on all places" in str(info.value.__cause__ or info.value)


def test_fit_validates_the_parameters_and_lays_out_the_regions_once(route, monkeypatch):
    X, y, _ = route
    calls = {"_validate_params": 0, "_layout": 0}
    for name in calls:
        original = getattr(RegionDrosoEnsemble, name)

        def counted(self, *args, _original=original, _name=name):
            calls[_name] += 1
            return _original(self, *args)

        monkeypatch.setattr(RegionDrosoEnsemble, name, counted)
    model = make().fit(X, y)
    assert calls == {"_validate_params": 1, "_layout": 1}
    assert len(model.estimators_) == 6 * 2


@pytest.mark.parametrize("case", ["memory without seed", "string labels"])
def test_fit_warnings_point_at_the_callers_line(case, route, tmp_path):
    X, y, _ = route
    if case == "memory without seed":
        model, match = make(random_state=None, memory=str(tmp_path)), "random_state=None"
    else:
        model, match, y = make(), "non-numeric labels", np.array([f"p{i}" for i in y])
    with pytest.warns(UserWarning, match=match) as record:
        model.fit(X, y)
    assert [w.filename for w in record if match in str(w.message)] == [__file__]


def test_the_stack_answers_for_every_member_in_order(ensemble, route):
    # one contract with VotingDrosoEnsemble: _stack() has proba over all members
    _, _, query = route
    stack = ensemble._stack()
    scores = stack.proba(query[:3])
    assert scores.shape == (len(ensemble.estimators_), 3, len(ensemble.classes_))
    assert sorted(np.concatenate([ks for ks, _ in stack.groups]).tolist()) == list(range(12))
    np.testing.assert_array_equal(scores, own_scores(ensemble, query[:3]))


def test_chunks_sized_by_what_the_vote_holds_give_the_same_votes(ensemble, route):
    # a small working_memory splits the queries into chunks sized for the
    # region vote (shifted views, per-region copies): the votes do not change
    from sklearn import config_context

    from skdroso._base import chunk_slices

    X, y, query = route
    model = clone(ensemble).set_params(query_shifts=(0, 1)).fit(X, y)
    expected = model.decision_function(query)
    row_bytes = model._vote_row_bytes()
    assert row_bytes > 4 * 2 * len(model.estimators_) * len(model.classes_)  # scores and a copy
    with config_context(working_memory=0.02):
        assert len(chunk_slices(len(query), row_bytes)) > 2
        np.testing.assert_array_equal(model.decision_function(query), expected)


def _member_parts(model, monkeypatch):
    """Record the (lo, hi) members each group's stack scores (monkeypatched)."""
    parts = []
    for _, stack in model._stack().groups:
        real = stack._member_proba
        monkeypatch.setattr(stack, "_member_proba",
                            lambda X, members, real=real: parts.append(members) or real(X, members))
    return parts


@pytest.mark.parametrize("shifts", [(0,), (-2, 0, 3)])
@pytest.mark.parametrize("region_norm", ["zscore", None])
def test_two_threads_give_the_bits_of_one(ensemble, route, shifts, region_norm, monkeypatch):
    # a large model shares one frame's members (all its shifted views, one
    # batch) between two threads, half of every group's members each; more
    # rows split the rows: the same bits
    X, y, query = route
    model = clone(ensemble).set_params(query_shifts=shifts, region_norm=region_norm).fit(X, y)
    expected = model.decision_function(query[:5])
    monkeypatch.setattr("skdroso._core.stack._SPLIT_MIN_CONNECTIONS", 0)
    parts = _member_parts(model, monkeypatch)
    model.set_params(n_jobs=2)
    for i in range(2):
        np.testing.assert_array_equal(model.decision_function(query[i : i + 1]), expected[i : i + 1])
    sizes = [len(ks) for ks, _ in model._stack().groups]
    halves = sorted(p for n in sizes for p in [(0, n // 2), (n // 2, n)] if p[0] < p[1])
    assert sorted(parts) == sorted(halves * 2)  # two frames
    parts.clear()
    np.testing.assert_array_equal(model.decision_function(query[:5]), expected)
    assert sorted(parts) == sorted([(0, n) for n in sizes] * 2)  # the rows split in two
    model.set_params(n_jobs=8)  # at most two threads share the work
    np.testing.assert_array_equal(model.decision_function(query[:1]), expected[:1])
    parts.clear()
    model.set_params(n_jobs=None)
    np.testing.assert_array_equal(model.decision_function(query[:1]), expected[:1])
    assert sorted(parts) == sorted((0, n) for n in sizes)  # one thread


def test_a_small_model_scores_a_frame_on_one_thread(ensemble, route, monkeypatch):
    # below kernels._SPLIT_MIN_CONNECTIONS the hand-off would cost more than it saves
    _, _, query = route
    from skdroso._core.kernels import _SPLIT_MIN_CONNECTIONS

    assert ensemble._stack().n_connections < _SPLIT_MIN_CONNECTIONS
    parts = _member_parts(ensemble, monkeypatch)
    model = ensemble.set_params(n_jobs=2)
    try:
        model.predict(query[:1])
    finally:
        ensemble.set_params(n_jobs=None)
    assert sorted(parts) == sorted((0, len(ks)) for ks, _ in ensemble._stack().groups)


def test_a_helper_without_a_core_leaves_its_half_to_the_caller(ensemble, route, monkeypatch):
    from concurrent.futures import Future

    class Busy:
        def submit(self, function, *args):
            return Future()  # pending for ever, so cancel() succeeds

    _, _, query = route
    expected = ensemble.decision_function(query[:3])
    monkeypatch.setattr("skdroso._core.stack._SPLIT_MIN_CONNECTIONS", 0)
    monkeypatch.setattr("skdroso._core.stack._worker", Busy)
    stack = ensemble._stack()
    for rows in (slice(0, 1), slice(0, 3)):
        np.testing.assert_array_equal(stack.proba(query[rows], n_threads=2),
                                      stack.proba(query[rows]))
    ensemble.set_params(n_jobs=2)
    try:
        np.testing.assert_array_equal(ensemble.decision_function(query[:3]), expected)
    finally:
        ensemble.set_params(n_jobs=None)
