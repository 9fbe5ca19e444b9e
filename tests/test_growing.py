"""Growing a map: partial_fit appends places to fitted DrosoNets, FlyNets and ensembles."""

import pickle

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from sklearn.linear_model import LogisticRegression

from skdroso import DrosoNetClassifier, FlyNetClassifier, VotingDrosoEnsemble
from skdroso import io as model_io
from skdroso._base import check_new_places
from skdroso._cli import main
from skdroso._core.quantize import dequantize_int8, extend_int8, quantize_int8
from skdroso._core.softmax import softmax
from skdroso._core.training import (
    _full_batch_steps,
    _mini_batch_steps,
    log_normaliser,
    match_logit_scale,
)
from skdroso.datasets import load_traversal_pair, make_traversals
from skdroso.preprocessing import ImagePreprocessor


def _net(step):
    """A schedule's step as ``(gradient of W, gradient of b, loss)``, less its target parts."""
    grad_W, minus_W, grad_b, minus_b, loss = step
    return grad_W - minus_W, grad_b - minus_b, loss


def _codes(n_samples, n_neurons, seed=0):
    rng = np.random.RandomState(seed)
    return (rng.rand(n_samples, n_neurons) > 0.5).astype(np.float32)


def _frozen_problem(n=30, n_neurons=10, n_frozen=7, n_trained=5, seed=0):
    """Codes, a frozen layer, a trained layer and labels over both (frozen first)."""
    rng = np.random.RandomState(seed)
    O = _codes(n, n_neurons, seed)
    W_frozen = rng.normal(0, 1, (n_neurons, n_frozen)).astype(np.float32)
    b_frozen = rng.normal(0, 1, n_frozen).astype(np.float32)
    W = rng.normal(0, 0.5, (n_neurons, n_trained)).astype(np.float32)
    b = rng.normal(0, 0.5, n_trained).astype(np.float32)
    y_all = rng.randint(0, n_frozen + n_trained, n)
    w = rng.rand(n).astype(np.float32)
    return O, W_frozen, b_frozen, W, b, y_all, w


def _reference_gradient(O, W_frozen, b_frozen, W, b, y_all, w):
    """Gradient of ``mean_i w_i CE_i`` over all columns, restricted to the trained ones."""
    O64 = O.astype(np.float64)
    logits = np.hstack([O64 @ W_frozen + b_frozen, O64 @ W + b])
    P = softmax(logits)
    P[np.arange(len(y_all)), y_all] -= 1.0
    P *= (w / len(y_all))[:, None]
    trained = P[:, W_frozen.shape[1]:]
    loss = float(-(w * np.log(softmax(logits)[np.arange(len(y_all)), y_all])).sum())
    return O64.T @ trained, trained.sum(axis=0), loss / len(y_all)


def _split(O, W_frozen, b_frozen, y_all):
    n_frozen = W_frozen.shape[1]
    fixed = np.logaddexp.reduce(O @ W_frozen + b_frozen, axis=1).astype(np.float32)
    y = np.where(y_all < n_frozen, -1, y_all - n_frozen)
    return fixed, y


def test_frozen_mass_gives_the_exact_gradient_of_the_whole_layer():
    O, W_frozen, b_frozen, W, b, y_all, w = _frozen_problem()
    fixed, y = _split(O, W_frozen, b_frozen, y_all)
    steps = _full_batch_steps(O, y, W.shape[1], w, 1024, np.random.RandomState(0), fixed)
    (grad_W, grad_b, loss), = map(_net, steps(W, b))
    exact_W, exact_b, exact_loss = _reference_gradient(O, W_frozen, b_frozen, W, b, y_all, w)
    np.testing.assert_allclose(grad_W, exact_W, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(grad_b, exact_b, rtol=1e-4, atol=1e-6)
    # the loss of a frozen row is -log of the frozen mass: its own term is a constant
    frozen = y < 0
    assert frozen.any() and (~frozen).any()
    assert loss < exact_loss


def test_frozen_mass_cycled_blocks_average_to_the_exact_gradient():
    O, W_frozen, b_frozen, W, b, y_all, w = _frozen_problem(n=48, seed=1)
    fixed, y = _split(O, W_frozen, b_frozen, y_all)
    steps = _full_batch_steps(O, y, W.shape[1], w, 16, np.random.RandomState(0), fixed)
    grads = [_net(next(steps(W, b))) for _ in range(3)]  # one pass: 3 blocks of 16 rows
    exact_W, exact_b, _ = _reference_gradient(O, W_frozen, b_frozen, W, b, y_all, w)
    np.testing.assert_allclose(sum(g[0] for g in grads) / 3, exact_W, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(sum(g[1] for g in grads) / 3, exact_b, rtol=1e-4, atol=1e-6)


def test_frozen_mass_mini_batch_of_all_rows_is_exact():
    O, W_frozen, b_frozen, W, b, y_all, w = _frozen_problem(seed=2)
    fixed, y = _split(O, W_frozen, b_frozen, y_all)
    steps = _mini_batch_steps(O, y, w, len(O), np.random.RandomState(0), fixed)
    (grad_W, grad_b, _), = map(_net, steps(W, b))
    exact_W, exact_b, _ = _reference_gradient(O, W_frozen, b_frozen, W, b, y_all, w)
    np.testing.assert_allclose(grad_W, exact_W, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(grad_b, exact_b, rtol=1e-4, atol=1e-6)


def test_log_normaliser_is_exact_up_to_256_classes_and_close_above():
    rng = np.random.RandomState(0)
    O = _codes(40, 12)
    for n_classes, rtol in ((200, 1e-5), (2000, 0.05)):
        W = rng.normal(0, 0.3, (12, n_classes)).astype(np.float32)
        b = rng.normal(0, 0.3, n_classes).astype(np.float32)
        y = rng.randint(0, n_classes, 40)
        exact = np.logaddexp.reduce((O @ W + b).astype(np.float64), axis=1)
        got = log_normaliser(O, y, W, b, np.random.RandomState(1))
        np.testing.assert_allclose(got, exact, rtol=rtol)


def _reference_prototype_logit_and_level(W, b, n_active):
    """Plain loops: each column's bias plus its n_active largest weights, and plus its mean."""
    tops, levels = [], []
    for c in range(W.shape[1]):
        column = sorted((float(w) for w in W[:, c]), reverse=True)
        tops.append(float(b[c]) + sum(column[:n_active]))
        levels.append(float(b[c]) + n_active * sum(column) / len(column))
    return np.array(tops), np.array(levels)


_weights = st.floats(-3, 3, width=32, allow_subnormal=False)


@settings(max_examples=60, deadline=None)
@given(
    W_known=arrays(np.float32, (6, 5), elements=_weights),
    b_known=arrays(np.float32, 5, elements=_weights),
    W_new=arrays(np.float32, (6, 3), elements=_weights),
    b_new=arrays(np.float32, 3, elements=_weights),
    n_active=st.integers(1, 6),
)
def test_new_logits_are_mapped_to_the_known_scale_and_level(
    W_known, b_known, W_new, b_new, n_active
):
    W, b = match_logit_scale(W_new, b_new, W_known, b_known, n_active)
    assert W.dtype == b.dtype == np.float32
    top_known, level_known = _reference_prototype_logit_and_level(W_known, b_known, n_active)
    top_new, level_new = _reference_prototype_logit_and_level(W_new, b_new, n_active)
    spread_known = (top_known - level_known).mean()
    spread_new = (top_new - level_new).mean()
    if min(spread_known, spread_new) < 1e-3:
        # no scale to match (a group's columns flat): left as it is
        if min(spread_known, spread_new) <= 0:
            np.testing.assert_array_equal(W, W_new)
            np.testing.assert_array_equal(b, b_new)
        return
    # one positive factor and one shift for the whole group: the order of the
    # new places on any code is kept
    scale = spread_known / spread_new
    np.testing.assert_allclose(W, scale * W_new, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(
        b, scale * (b_new - level_new.mean()) + level_known.mean(), rtol=1e-4, atol=1e-4
    )
    top, level = _reference_prototype_logit_and_level(W, b, n_active)
    atol = 1e-4 * (1 + scale) * (1 + np.abs(W_new).sum() + np.abs(b_new).sum())
    np.testing.assert_allclose(level.mean(), level_known.mean(), atol=atol)
    np.testing.assert_allclose((top - level).mean(), spread_known, atol=atol)


def test_flat_columns_have_no_scale_to_match():
    flat = np.full((192, 3), 0.1, dtype=np.float32)
    b = np.array([0.5, -0.5, 0.1], dtype=np.float32)
    trained = np.random.RandomState(0).normal(0, 1, (192, 3)).astype(np.float32)
    W, b_out = match_logit_scale(flat, b, trained, b, n_active=96)
    np.testing.assert_array_equal(W, flat)
    np.testing.assert_array_equal(b_out, b)
    # and the other way: flat known columns give no scale for the new ones
    W, b_out = match_logit_scale(trained, b, flat, b, n_active=96)
    np.testing.assert_array_equal(W, trained)


@settings(max_examples=40, deadline=None)
@given(
    old=arrays(np.float32, (3, 4), elements=st.floats(-2, 2, width=32, allow_subnormal=False)),
    new=arrays(np.float32, (3, 2), elements=st.floats(-6, 6, width=32, allow_subnormal=False)),
)
def test_extend_int8_keeps_the_scale_or_requantises_within_half_a_step(old, new):
    Wq, scale = quantize_int8(old)
    grown, grown_scale = extend_int8(Wq, scale, new)
    assert grown.dtype == np.int8 and grown.shape == (3, 6)
    assert np.abs(grown.astype(int)).max() <= 127
    if np.abs(np.rint(new / scale)).max() <= 127:
        assert grown_scale == scale
        np.testing.assert_array_equal(grown[:, :4], Wq)  # old places bit for bit
    else:
        assert grown_scale > scale
        np.testing.assert_allclose(grown_scale, np.abs(new).max() / 127, rtol=1e-6)
        # old weights move by at most half a step of the new scale
        moved = np.abs(dequantize_int8(grown[:, :4], grown_scale) - dequantize_int8(Wq, scale))
        assert moved.max() <= grown_scale / 2 * (1 + 1e-5)
    error = np.abs(dequantize_int8(grown[:, 4:], grown_scale) - new)
    assert error.max() <= grown_scale / 2 * (1 + 1e-5)


@pytest.mark.parametrize(
    "classes, y, message",
    [
        ([0, 1, 5], [2, 6], "the new place 2 would sort after known place 1"),
        ([3, 4], [1, 5], "the new place 1 would sort before the first known place"),
        ([0, 1], ["a", "b"], "y holds string labels but the model's places are numeric"),
        (["a", "b"], [3], "y holds numeric labels"),
        (np.array([0, 1], dtype=np.uint8), [300], "not of the model's label type"),
        ([0, 1], [[2, 3]], "Unknown label type"),
    ],
)
def test_labels_that_break_place_order_are_refused(classes, y, message):
    with pytest.raises(ValueError, match=message):
        check_new_places(np.array(classes), np.array(y))


def test_new_places_are_appended_and_known_rows_marked():
    grown, y_index = check_new_places(np.array([10, 20]), np.array([30, 20, 40, 30]))
    np.testing.assert_array_equal(grown, [10, 20, 30, 40])
    np.testing.assert_array_equal(y_index, [2, 1, 3, 2])
    grown, _ = check_new_places(np.array(["a", "b"]), np.array(["c"]), ["a", "b", "c"])
    assert list(grown) == ["a", "b", "c"]
    with pytest.raises(ValueError, match="differs from the places of the grown model"):
        check_new_places(np.array([0, 1]), np.array([2]), classes_arg=[0, 1, 2, 3])


def _small(cls=DrosoNetClassifier, **params):
    return cls(n_neurons=32, random_state=0, **params)


def _model_bytes(model, tmp_path, name="model.skdroso"):
    path = tmp_path / name
    model_io.save(model, path)
    return path.read_bytes()


def test_partial_fit_on_an_unfitted_classifier_is_fit(route):
    X, y, _ = route
    fitted = _small().fit(X, y)
    grown = _small().partial_fit(X, y, classes=np.unique(y))
    assert pickle.dumps(fitted) == pickle.dumps(grown)


def test_first_call_classes_must_be_the_places_of_y(route):
    X, y, _ = route
    model = _small()
    with pytest.raises(ValueError, match=r"no image in y for \[40, 41\]"):
        model.partial_fit(X, y, classes=np.arange(42))
    assert not hasattr(model, "classes_")


@pytest.mark.parametrize("cls", [DrosoNetClassifier, FlyNetClassifier])
def test_growth_appends_places_and_keeps_known_ones(route, cls):
    X, y, query = route
    model = _small(cls).fit(X[:20], y[:20])
    before = model.decision_function(query)
    weights, intercept = model.weights_.copy(), model.intercept_.copy()
    assert model.partial_fit(X[20:], y[20:]) is model
    np.testing.assert_array_equal(model.classes_, y)
    assert model.weights_.shape == (32, 40) and model.intercept_.shape == (40,)
    assert model.weights_.dtype == weights.dtype
    np.testing.assert_array_equal(model.intercept_[:20], intercept)
    if model.weight_scale_ is None or np.array_equal(model.weights_[:, :20], weights):
        # known places score every image exactly as before
        np.testing.assert_array_equal(model.weights_[:, :20], weights)
        np.testing.assert_array_equal(model.decision_function(query)[:, :20], before)
    # the new places are recognised, and the known ones still are
    assert (model.predict(query) == y).mean() >= 0.9
    assert (model.predict(query[20:]) >= 20).mean() >= 0.9


def test_growth_is_deterministic_and_depends_on_the_data(route):
    X, y, _ = route

    def grown(X_new, y_new):
        return _small().fit(X[:20], y[:20]).partial_fit(X_new, y_new)

    a, b = grown(X[20:], y[20:]), grown(X[20:], y[20:])
    assert pickle.dumps(a) == pickle.dumps(b)
    # images of known places, given with the new ones, are negatives of the new places
    with_known = grown(X[15:], y[15:])
    np.testing.assert_array_equal(with_known.intercept_[:20], a.intercept_[:20])
    assert not np.array_equal(with_known.intercept_[20:], a.intercept_[20:])


def test_steps_of_growth_label_places_in_order(route):
    X, y, query = route
    model = _small().fit(X[:10], y[:10])
    for lo in range(10, 40, 10):
        model.partial_fit(X[lo : lo + 10], y[lo : lo + 10])
    np.testing.assert_array_equal(model.classes_, y)
    assert (model.predict(query) == y).mean() >= 0.9


def test_larger_new_weights_move_the_layer_to_a_larger_scale(route):
    X, y, _ = route
    model = _small().fit(X[:20], y[:20])
    old = dequantize_int8(model.weights_, model.weight_scale_)
    scale = model.weight_scale_
    model.set_params(learning_rate=0.2).partial_fit(X[20:], y[20:])
    assert model.weight_scale_ > scale
    moved = np.abs(dequantize_int8(model.weights_[:, :20], model.weight_scale_) - old)
    assert moved.max() <= model.weight_scale_ / 2 * (1 + 1e-5)


def test_bad_input_leaves_the_classifier_unchanged(route, tmp_path):
    X, y, _ = route
    model = _small().fit(X[:20], 2 * y[:20])  # places 0, 2, ..., 38
    before = _model_bytes(model, tmp_path)
    bad = [
        ((X[20:, :-1], y[20:] + 20), ValueError, "X has 127 features"),
        ((X[20:22], [5, 40]), ValueError, "the new place 5 would sort after known place 4"),
        ((X[20:22], [-1, 40]), ValueError, "before the first known place"),
        ((X[20:22], [np.nan, 41.0]), ValueError, "NaN"),
        ((X[20:22], [40, 41]), ValueError, "no image with a positive sample_weight"),
        ((X[20:22], ["a", "b"]), ValueError, "string labels"),
    ]
    with pytest.warns(UserWarning, match="already a place of the model, so partial_fit left"):
        model.partial_fit(X[:5], 2 * y[:5])
    assert _model_bytes(model, tmp_path) == before
    for (X_bad, y_bad), error, message in bad:
        kwargs = {"sample_weight": [0, 1]} if "sample_weight" in message else {}
        with pytest.raises(error, match=message):
            model.partial_fit(X_bad, y_bad, **kwargs)
        assert _model_bytes(model, tmp_path) == before


def test_grown_ensemble_members_are_grown_members_and_prefix_stable(route):
    X, y, query = route
    member = DrosoNetClassifier(n_neurons=32)

    def grown(n_estimators, n_jobs=None):
        ensemble = VotingDrosoEnsemble(
            member, n_estimators=n_estimators, random_state=0, n_jobs=n_jobs
        )
        return ensemble.fit(X[:20], y[:20]).partial_fit(X[20:], y[20:])

    small, large = grown(2), grown(4, n_jobs=2)
    for k in range(2):
        for name in ("weights_", "weight_scale_", "intercept_", "classes_"):
            np.testing.assert_array_equal(
                getattr(small.estimators_[k], name), getattr(large.estimators_[k], name)
            )
    # member k grows exactly as the same DrosoNet grown alone
    alone = VotingDrosoEnsemble(member, n_estimators=2, random_state=0).fit(X[:20], y[:20])
    first = alone.estimators_[0]
    first.partial_fit(X[20:], y[20:])
    np.testing.assert_array_equal(first.weights_, small.estimators_[0].weights_)
    np.testing.assert_array_equal(large.classes_, y)
    assert large.vote_range_ == 20  # 0.5 of the grown 40 places
    assert (large.predict(query) == y).mean() >= 0.9


def test_ensemble_partial_fit_on_unfitted_is_fit(route):
    X, y, _ = route
    a = VotingDrosoEnsemble(n_estimators=2, random_state=0).fit(X, y)
    b = VotingDrosoEnsemble(n_estimators=2, random_state=0).partial_fit(X, y)
    assert pickle.dumps(a) == pickle.dumps(b)


@pytest.mark.filterwarnings("ignore:The number of unique classes:UserWarning")
def test_ensemble_of_generic_members_cannot_grow(route):
    X, y, _ = route
    ensemble = VotingDrosoEnsemble(LogisticRegression(), n_estimators=2)
    assert not hasattr(ensemble, "partial_fit")
    ensemble.fit(X, y)
    ensemble.set_params(estimator=None)  # the fitted members are still generic
    with pytest.raises(AttributeError, match="has no attribute 'partial_fit'") as error:
        ensemble.partial_fit(X, y + 40)
    assert "members are LogisticRegression" in str(error.value.__cause__)


def test_bad_input_leaves_the_ensemble_unchanged(route, tmp_path):
    X, y, _ = route
    ensemble = VotingDrosoEnsemble(n_estimators=2, random_state=0).fit(X[:20], y[:20])
    before = _model_bytes(ensemble, tmp_path)
    with pytest.raises(ValueError, match="X has 127 features"):
        ensemble.partial_fit(X[20:, :-1], y[20:])
    with pytest.raises(ValueError, match="would sort before"):
        ensemble.partial_fit(X[20:], y[20:] - 30)
    with pytest.raises(ValueError, match="positive sample_weight"):
        ensemble.partial_fit(X[20:22], y[20:22], sample_weight=[1, 0])
    assert _model_bytes(ensemble, tmp_path) == before


def test_grown_models_save_and_load_bit_for_bit(route, tmp_path):
    X, y, query = route
    ensemble = VotingDrosoEnsemble(n_estimators=2, random_state=0).fit(X[:20], y[:20])
    ensemble.partial_fit(X[20:30], y[20:30])
    saved = _model_bytes(ensemble, tmp_path)
    loaded = model_io.load(tmp_path / "model.skdroso")
    assert _model_bytes(loaded, tmp_path, "again.skdroso") == saved
    np.testing.assert_array_equal(
        loaded.decision_function(query), ensemble.decision_function(query)
    )
    # a loaded model grows on exactly as the one in memory
    loaded.partial_fit(X[30:], y[30:])
    ensemble.partial_fit(X[30:], y[30:])
    assert _model_bytes(loaded, tmp_path, "a.skdroso") == _model_bytes(ensemble, tmp_path)


def _run(capsys, *args, expect=0):
    """``skdroso ARGS`` in this process (a subprocess per call costs seconds)."""
    status = main([str(arg) for arg in args])
    out, err = capsys.readouterr()
    assert status == expect, err
    return out, err


def _write_images(folder, images, first):
    folder.mkdir()
    for i, image in enumerate(images):
        cv2.imwrite(str(folder / f"frame{first + i}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    return folder


def test_cli_grows_a_saved_model(tmp_path, capsys):
    data = make_traversals(24, random_state=0)
    old = _write_images(tmp_path / "old", data.X_reference[:16], 0)
    new = _write_images(tmp_path / "new", data.X_reference[16:], 16)
    model = tmp_path / "m.skdroso"
    _run(capsys, "train", "--reference", old, "--out", model, "--model", "drosonet", "-q")
    before = model.read_bytes()
    out, _ = _run(capsys, "train", "--model", model, "--add-reference", new, "-q")
    assert "DrosoNet grown from 16 to 24 places" in out and "places 16 .. 23" in out
    assert model.read_bytes() != before
    # the new reference images are matched to their new places
    out, _ = _run(capsys, "predict", "--model", model, new)
    assert [int(line.split("\t")[1]) for line in out.splitlines()] == list(range(16, 24))
    # a failure leaves the file as it was
    grown = model.read_bytes()
    for args, message in [
        (("--model", model, "--add-reference", tmp_path / "none"), "folder does not exist"),
        (("--model", "ensemble", "--add-reference", new), "model file not found"),
        (("--reference", old, "--add-reference", new, "--model", model), "without --reference"),
        (("--model", model, "--out", model), "train needs --reference"),
        (("--reference", old, "--out", model, "--model", "svm"), "--model must be one of"),
    ]:
        _, err = _run(capsys, "train", *args, expect=2)
        assert err.startswith("skdroso: error: ") and message in err
        assert model.read_bytes() == grown


def test_cli_grows_a_sequence_model(tmp_path, capsys):
    data = make_traversals(24, random_state=0)
    old = _write_images(tmp_path / "old", data.X_reference[:16], 0)
    new = _write_images(tmp_path / "new", data.X_reference[16:], 16)
    model = tmp_path / "m.skdroso"
    _run(capsys, "train", "--reference", old, "--out", model, "--model", "drosonet",
         "--sequence-length", 2, "-q")
    out, _ = _run(capsys, "train", "--model", model, "--add-reference", new, "-q")
    assert "grown from 16 to 24 places" in out
    grown = model_io.load(model)
    np.testing.assert_array_equal(grown.classes_, np.arange(24))
    np.testing.assert_array_equal(grown.estimator_[-1].classes_, np.arange(24))


def test_prototype_codes_stand_for_the_reference_images(route):
    """The top n_active_ weights of a trained column are its place's code (growth relies on it)."""
    from skdroso._core.encoding import binarize_top

    X, y, _ = route
    model = DrosoNetClassifier(random_state=0).fit(X, y)
    weights = dequantize_int8(model.weights_, model.weight_scale_)
    prototypes = binarize_top(weights.T, model.n_active_)
    shared = (prototypes & model.encode(X)).sum(axis=1) / model.n_active_
    assert shared.mean() >= 0.95


@pytest.mark.parametrize("params", [{"softmax_rows": 8}, {"batch_size": 8}])
def test_growth_through_the_sampled_and_mini_batch_steps(route, params):
    X, y, query = route
    model = _small(**params).fit(X[:20], y[:20]).partial_fit(X[20:], y[20:])
    assert (model.predict(query) == y).mean() >= 0.9


def test_growth_is_the_same_for_any_scale_of_the_weights():
    rng = np.random.RandomState(0)
    X = rng.rand(40, 64).astype(np.float32)
    grown = []
    for weight in (None, 1e3, 1e-3):
        model = DrosoNetClassifier(n_neurons=16, max_iter=5, random_state=0).fit(X[:30], np.arange(30))
        sample_weight = None if weight is None else np.full(10, weight)
        grown.append(model.partial_fit(X[30:], np.arange(30, 40), sample_weight=sample_weight))
    for other in grown[1:]:
        np.testing.assert_array_equal(other.weights_, grown[0].weights_)
        np.testing.assert_array_equal(other.intercept_, grown[0].intercept_)


@pytest.mark.parametrize("cls", [DrosoNetClassifier, FlyNetClassifier])
def test_grown_columns_share_the_known_columns_scale_and_level(route, cls):
    """The new places' logits are calibrated to the known places' (match_logit_scale)."""
    X, y, _ = route
    model = _small(cls).fit(X[:20], y[:20])
    known = _float_weights(model)
    model.partial_fit(X[20:], y[20:])
    weights = _float_weights(model)
    np.testing.assert_array_equal(model.intercept_[:20], known[1])  # known places untouched
    top, level = _reference_prototype_logit_and_level(*weights, model.n_active_)
    step = 0 if model.weight_scale_ is None else float(model.weight_scale_)
    tolerance = 1e-4 + model.n_active_ * step / 2  # int8 rounding of a weight sum
    assert abs(level[20:].mean() - level[:20].mean()) <= tolerance
    spread = top - level
    assert abs(spread[20:].mean() - spread[:20].mean()) <= 2 * tolerance


def _float_weights(model):
    if model.weight_scale_ is None:
        return model.weights_.copy(), model.intercept_.copy()
    return dequantize_int8(model.weights_, model.weight_scale_), model.intercept_.copy()


def test_growth_on_nordland_balances_the_join(shared_data):
    """One step of as many places as known: the join leans no way (it did: 0.54 / 0.17).

    Nordland summer -> winter places 1000-1199, 8 members fitted on 100 places
    and grown by 100: without the calibration of the new logits, 54% of the
    first 100 places' winter queries went to the new places and 17% the other
    way (the full fit of the 200: 21% and 31%).
    """
    data = load_traversal_pair(
        shared_data / "nordland/summer", shared_data / "nordland/winter",
        places=range(1000, 1200),
    )
    pre = ImagePreprocessor()
    X, y = pre.fit_transform(data.X_reference), data.y_reference
    X_q, y_q = pre.transform(data.X_query), data.y_query
    model = VotingDrosoEnsemble(n_estimators=8, random_state=0)
    model.fit(X[:100], y[:100]).partial_fit(X[100:], y[100:])
    predicted = model.predict(X_q)
    old = y_q < y[100]
    old_to_new = np.mean(predicted[old] >= y[100])
    new_to_old = np.mean(predicted[~old] < y[100])
    assert abs(old_to_new - new_to_old) <= 0.15, (old_to_new, new_to_old)
    # and it still recognises places: the full fit matches 26% within one place
    assert np.mean(np.abs(predicted - y_q) <= 1) >= 0.2
