"""DrosoNet and FlyNet as encoded models: seeds, quantisation, weights, pickles, errors."""

import pickle
import warnings

import numpy as np
import pytest
from sklearn.utils._param_validation import InvalidParameterError

from skdroso import DrosoNetClassifier, FlyNetClassifier, VotingDrosoEnsemble
from skdroso._core.quantize import INT8_MAX

N_PLACES, N_PIXELS = 40, 128  # the shape of the shared ``route`` fixture


def small(**params):
    return DrosoNetClassifier(n_neurons=32, **params)


def fitted_state(clf):
    return (clf.projection_seed_, clf.weights_, clf.weight_scale_, clf.intercept_)


def assert_same_state(a, b):
    assert a.projection_seed_ == b.projection_seed_
    for x, y in zip(fitted_state(a)[1:], fitted_state(b)[1:]):
        np.testing.assert_array_equal(x, y)


def test_same_random_state_same_model(route):
    X, y, query = route
    a, b = small(random_state=3).fit(X, y), small(random_state=3).fit(X, y)
    assert_same_state(a, b)
    np.testing.assert_array_equal(a.decision_function(query), b.decision_function(query))
    np.testing.assert_array_equal(a.encode(query), b.encode(query))


def test_other_random_state_other_model(route):
    X, y, query = route
    a, b = small(random_state=3).fit(X, y), small(random_state=4).fit(X, y)
    assert a.projection_seed_ != b.projection_seed_
    assert not np.array_equal(a.encode(query), b.encode(query))
    assert not np.array_equal(a.weights_, b.weights_)


def test_quantisation_error_is_at_most_half_a_step(route):
    X, y, _ = route
    exact = small(random_state=0, quantize=False).fit(X, y)
    quantised = small(random_state=0, quantize=True).fit(X, y)
    assert exact.weight_scale_ is None and exact.weights_.dtype == np.float32
    assert quantised.weights_.dtype == np.int8
    assert quantised.projection_seed_ == exact.projection_seed_
    np.testing.assert_array_equal(quantised.intercept_, exact.intercept_)
    scale = quantised.weight_scale_
    error = np.abs(quantised.weights_ * scale - exact.weights_)
    assert np.all(error <= scale / 2 * (1 + 1e-5))
    # symmetric: the largest weight maps to +-127
    assert np.abs(quantised.weights_).max() == INT8_MAX


def test_predictions_use_the_quantised_weights(route):
    X, y, query = route
    clf = small(random_state=0).fit(X, y)
    codes = clf.encode(query).astype(np.float64)
    assert np.all(codes.sum(axis=1) == clf.n_active_)
    logits = codes @ (clf.weights_ * clf.weight_scale_.astype(np.float64)) + clf.intercept_
    np.testing.assert_allclose(clf.decision_function(query), logits, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(clf.predict(query), clf.classes_[np.argmax(logits, axis=1)])
    exact = small(random_state=0, quantize=False).fit(X, y)
    assert not np.array_equal(exact.decision_function(query), clf.decision_function(query))


def test_flynet_float_inference_is_the_softmax_of_codes_times_weights_plus_bias(route):
    """Float layers (quantize=False) against softmax(codes @ W + b), written out here."""
    X, y, query = route
    clf = FlyNetClassifier(max_iter=30, random_state=0).fit(X, y)
    assert clf.weight_scale_ is None and np.abs(clf.intercept_).max() > 0
    codes = clf.encode(query).astype(np.float64)
    logits = codes @ clf.weights_.astype(np.float64) + clf.intercept_.astype(np.float64)
    np.testing.assert_allclose(clf.decision_function(query), logits, rtol=1e-5, atol=1e-6)
    exp = np.exp(logits - logits.max(axis=1, keepdims=True))
    np.testing.assert_allclose(
        clf.predict_proba(query), exp / exp.sum(axis=1, keepdims=True), rtol=1e-5, atol=1e-7
    )
    np.testing.assert_array_equal(clf.predict(query), clf.classes_[np.argmax(logits, axis=1)])
    # the bias matters: without it, other places win
    assert not np.array_equal(
        np.argmax(logits, axis=1), np.argmax(logits - clf.intercept_, axis=1)
    )


@pytest.mark.parametrize("cls", [DrosoNetClassifier, FlyNetClassifier])
def test_mini_batch_training_fits_the_places(route, cls):
    X, y, _ = route
    clf = cls(batch_size=8, max_iter=30, learning_rate=0.01, random_state=0).fit(X, y)
    assert clf.score(X, y) > 0.9


def test_alpha_shrinks_the_weights(route):
    X, y, _ = route
    norms = [
        np.linalg.norm(FlyNetClassifier(alpha=alpha, max_iter=50, random_state=0).fit(X, y).weights_)
        for alpha in (0.0, 1.0)
    ]
    assert norms[1] < 0.5 * norms[0]


def test_sample_weight_is_honoured(route):
    X, y, _ = route
    plain = small(random_state=0).fit(X, y)
    ones = small(random_state=0).fit(X, y, sample_weight=np.ones(N_PLACES))
    assert_same_state(plain, ones)
    weights = np.ones(N_PLACES)
    weights[5] = 0.0
    unseen = small(random_state=0).fit(X, y, sample_weight=weights)
    plain_logits = plain.decision_function(X[5:6])[0]
    unseen_logits = unseen.decision_function(X[5:6])[0]
    # with zero weight place 5 is never pushed up by its own image
    assert unseen_logits[5] - np.median(unseen_logits) < plain_logits[5] - np.median(plain_logits)
    assert plain.predict(X[5:6])[0] == 5


MODELS = [
    small(random_state=0),
    FlyNetClassifier(random_state=0, max_iter=30),
    VotingDrosoEnsemble(small(max_iter=5), n_estimators=3, vote_range=2, random_state=0),
]


@pytest.mark.parametrize("model", MODELS, ids=lambda m: type(m).__name__)
def test_pickle_round_trip_keeps_predictions(model, route):
    X, y, query = route
    model = model.fit(X, y)
    before = model.predict_proba(query)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        copy = pickle.loads(pickle.dumps(model))
    np.testing.assert_array_equal(copy.predict_proba(query), before)
    np.testing.assert_array_equal(copy.predict(query), model.predict(query))
    np.testing.assert_array_equal(copy.decision_function(query), model.decision_function(query))


def test_projection_is_rebuilt_not_stored():
    rng = np.random.RandomState(0)
    X = rng.rand(1000, 2048).astype(np.float32)
    clf = DrosoNetClassifier(random_state=0, max_iter=1).fit(X, np.arange(1000))
    codes = clf.encode(X[:50])
    state = clf.__getstate__()
    assert "_derived" not in state
    blob = pickle.dumps(clf)
    # the int8 weights alone are 192 * 1000 bytes; H would add 192 * 205 indices
    assert len(blob) < 210_000
    copy = pickle.loads(blob)
    assert copy._derived == {}
    np.testing.assert_array_equal(copy.encode(X[:50]), codes)


@pytest.mark.parametrize(
    "bad, match",
    [
        (lambda X: np.where(X > 0.9, np.nan, X), "Input X contains NaN"),
        (lambda X: np.where(X > 0.9, np.inf, X), "Input X contains infinity"),
        (lambda X: X[:, :100], "X has 100 features, but DrosoNetClassifier is expecting 128"),
        (lambda X: X[:0], "Found array with 0 sample"),
    ],
    ids=["nan", "inf", "n_features", "empty"],
)
def test_bad_input_at_predict_fails_clearly(bad, match, route):
    X, y, _ = route
    clf = small(random_state=0, max_iter=2).fit(X, y)
    for method in (clf.predict, clf.predict_proba, clf.decision_function, clf.encode):
        with pytest.raises(ValueError, match=match):
            method(bad(X))


@pytest.mark.parametrize(
    "bad, match",
    [
        (lambda X: np.where(X > 0.9, np.nan, X), "Input X contains NaN"),
        (lambda X: np.where(X > 0.9, -np.inf, X), "Input X contains infinity"),
        (lambda X: X[:0], "Found array with 0 sample"),
    ],
    ids=["nan", "inf", "empty"],
)
def test_bad_input_at_fit_fails_clearly(bad, match, route):
    X, y, _ = route
    with pytest.raises(ValueError, match=match):
        small().fit(bad(X), y[: len(bad(X))])


@pytest.mark.parametrize(
    "params, name",
    [
        ({"n_neurons": 0}, "n_neurons"),
        ({"sampling_ratio": 1.5}, "sampling_ratio"),
        ({"binarize_ratio": 1.0}, "binarize_ratio"),
        ({"quantize": "yes"}, "quantize"),
        ({"learning_rate": -1.0}, "learning_rate"),
        ({"max_iter": 0}, "max_iter"),
    ],
)
def test_invalid_parameters_are_named(params, name, route):
    X, y, _ = route
    with pytest.raises(InvalidParameterError, match=f"'{name}' parameter"):
        DrosoNetClassifier(**params).fit(X, y)


def test_single_class_fails_clearly(route):
    X, _, _ = route
    with pytest.raises(ValueError, match="only one class"):
        small().fit(X, np.zeros(N_PLACES, dtype=int))
    weights = np.zeros(N_PLACES)
    weights[0] = 1.0
    with pytest.raises(ValueError, match="Only one class has a positive sample_weight"):
        small().fit(X, np.arange(N_PLACES), sample_weight=weights)


@pytest.mark.parametrize(
    "labels",
    [
        np.array([f"place-{i:02d}" for i in range(N_PLACES)]),
        np.arange(N_PLACES) - 15,
        np.arange(N_PLACES) * 2.0,  # integer-valued floats are place labels
        np.array([f"p{i}" for i in range(N_PLACES)], dtype=object),
    ],
    ids=["str", "negative", "float", "object"],
)
def test_labels_of_any_type_round_trip(labels, route):
    X, _, query = route
    clf = small(random_state=0).fit(X, labels)
    np.testing.assert_array_equal(clf.classes_, np.unique(labels))
    assert set(clf.predict(query)) <= set(labels)
    np.testing.assert_array_equal(clf.predict(X), labels)


@pytest.mark.parametrize("model", MODELS, ids=lambda m: type(m).__name__)
def test_one_image_per_place_is_not_a_warning(model, route):
    X, y, _ = route
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.fit(X, y)


@pytest.mark.parametrize("model", MODELS, ids=lambda m: type(m).__name__)
def test_binary_decision_function_is_1d_and_agrees_with_predict(model, route):
    X, _, query = route
    y = np.where(np.arange(N_PLACES) < 15, "left", "right")
    model = model.fit(X, y)
    scores = model.decision_function(query)
    assert scores.shape == (N_PLACES,)
    np.testing.assert_array_equal(model.predict(query), model.classes_[(scores > 0).astype(int)])
    proba = model.predict_proba(query)
    np.testing.assert_array_equal(proba[:, 1] > proba[:, 0], scores > 0)


@pytest.mark.parametrize(
    "make_rows, message",
    [
        (lambda X: np.where(np.arange(X.shape[1]) == 3, np.nan, X[:2]), "NaN"),
        (lambda X: np.where(np.arange(X.shape[1]) == 3, np.inf, X[:2]), "infinity"),
        (lambda X: X[:2, :-1], "features"),
        (lambda X: X[:0], "0 sample"),
    ],
)
def test_float32_fast_path_keeps_every_input_check(route, make_rows, message):
    """float32 ndarrays skip validate_data only when it would change nothing."""
    X, y, _ = route
    clf = DrosoNetClassifier(n_neurons=16, random_state=0).fit(X, y)
    rows = np.ascontiguousarray(make_rows(X), dtype=np.float32)
    with pytest.raises(ValueError, match=message):
        clf.predict(rows)


def test_float32_fast_path_equals_validated_input(route):
    X, y, query = route
    clf = DrosoNetClassifier(n_neurons=16, random_state=0).fit(X, y)
    fast = clf.decision_function(query.astype(np.float32))
    np.testing.assert_array_equal(fast, clf.decision_function(query.astype(np.float64)))
    np.testing.assert_array_equal(fast, clf.decision_function(query.tolist()))


@pytest.mark.parametrize("cls", [DrosoNetClassifier, VotingDrosoEnsemble])
def test_check_fitted_answers_as_check_is_fitted(cls):
    from sklearn.exceptions import NotFittedError
    from sklearn.utils.validation import check_is_fitted

    from skdroso._base import check_fitted

    model = cls()
    for check in (check_fitted, check_is_fitted):
        with pytest.raises(NotFittedError, match="is not fitted yet"):
            check(model)
    with pytest.raises(NotFittedError, match="is not fitted yet"):
        model.predict(np.zeros((1, 4), np.float32))
    model.classes_ = np.arange(3)  # what fit sets: both pass
    check_fitted(model)
    check_is_fitted(model)

    class SaysNotFitted(cls):  # a subclass that decides for itself: it is asked
        def __sklearn_is_fitted__(self):
            return False

    odd = SaysNotFitted()
    odd.classes_ = np.arange(3)
    for check in (check_fitted, check_is_fitted):
        with pytest.raises(NotFittedError):
            check(odd)
