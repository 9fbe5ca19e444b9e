"""ONNX export: onnxruntime gives skdroso's labels and probabilities."""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.linear_model import LogisticRegression
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import MinMaxScaler

from skdroso import DrosoNetClassifier, FlyNetClassifier, VotingDrosoEnsemble
from skdroso.datasets import load_traversal_pair
from skdroso.preprocessing import ImagePreprocessor

ort = pytest.importorskip("onnxruntime", reason="onnxruntime (test extra) is not installed")
skl2onnx = pytest.importorskip("skl2onnx", reason="the 'onnx' extra is not installed")
from skdroso.onnx import to_onnx  # noqa: E402
from skdroso.onnx._graph import resize_matrices  # noqa: E402


def _run(onx, X):
    session = ort.InferenceSession(onx.SerializeToString(), providers=["CPUExecutionProvider"])
    assert [o.name for o in session.get_outputs()] == ["label", "probabilities"]
    return session.run(None, {"X": X})


def assert_parity(model, X, onx=None, sample=None):
    """onnxruntime's labels are skdroso's, its probabilities within 1e-5."""
    onx = to_onnx(model, sample) if onx is None else onx
    label, proba = _run(onx, np.asarray(X))
    np.testing.assert_array_equal(label, model.predict(X))
    np.testing.assert_allclose(proba, model.predict_proba(X), rtol=0, atol=1e-5)
    return label, proba


@pytest.fixture(scope="module")
def rows():
    rng = np.random.RandomState(0)
    X = rng.rand(30, 200).astype(np.float32)
    return X, np.arange(30), (X + 0.08 * rng.rand(30, 200)).astype(np.float32)


MODELS = {
    "drosonet": DrosoNetClassifier(max_iter=10, random_state=0),
    "flynet": FlyNetClassifier(max_iter=20, random_state=0),
    "drosonet-float": DrosoNetClassifier(quantize=False, max_iter=10, random_state=0),
    "voting": VotingDrosoEnsemble(DrosoNetClassifier(max_iter=10), n_estimators=6,
                                  vote_range=3, random_state=0),
    "voting-flynet-unbounded": VotingDrosoEnsemble(FlyNetClassifier(max_iter=10),
                                                   n_estimators=3, vote_range=None,
                                                   random_state=0),
}


@pytest.mark.parametrize("name", list(MODELS))
def test_parity_on_rows(rows, name):
    X, y, query = rows
    model = MODELS[name].fit(X, y)
    assert_parity(model, query)
    assert_parity(model, query[:1])  # one frame, as on the robot


@pytest.mark.parametrize("name", ["drosonet", "voting"])
def test_ties_are_broken_as_skdroso_breaks_them(name):
    # binary pixels: activations are small integers, so most codes have ties at
    # the threshold, resolved by the lowest neuron index in both
    rng = np.random.RandomState(1)
    X = (rng.rand(25, 60) < 0.5).astype(np.float32)
    model = MODELS[name].fit(X, np.arange(25))
    query = X.copy()
    query[:, :6] = 1 - query[:, :6]
    assert_parity(model, query)


def test_string_and_two_class_labels(rows):
    X, _, query = rows
    names = np.array([f"place-{i % 7}" for i in range(30)])
    model = VotingDrosoEnsemble(DrosoNetClassifier(max_iter=5), n_estimators=3,
                                random_state=0).fit(X, names)
    label, _ = assert_parity(model, query)
    assert label.dtype == object
    binary = DrosoNetClassifier(max_iter=5, random_state=0).fit(X, np.arange(30) % 2)
    assert_parity(binary, query)


def test_onnx_file_is_compact(rows):
    X, y, _ = rows
    model = VotingDrosoEnsemble(DrosoNetClassifier(max_iter=2), n_estimators=8,
                                random_state=0).fit(X, y)
    size = len(to_onnx(model).SerializeToString())
    member = model.estimators_[0]
    # 2-byte pixel indices and int8 weights, not a dense float32 projection
    compact = 8 * member.n_neurons * (2 * member.n_connections_ + len(model.classes_))
    dense = 8 * member.n_neurons * 4 * X.shape[1]
    assert size < 1.2 * compact + 20_000
    assert size < dense / 2


def test_skl2onnx_converts_pipelines_with_skdroso_estimators(rows):
    X, y, query = rows
    pipe = make_pipeline(MinMaxScaler(), DrosoNetClassifier(max_iter=5, random_state=0))
    pipe.fit(X, y)
    # skl2onnx's own entry point, with its defaults (ZipMap'ed probabilities)
    onx = skl2onnx.to_onnx(pipe, X[:1])
    session = ort.InferenceSession(onx.SerializeToString(), providers=["CPUExecutionProvider"])
    label, proba = session.run(None, {session.get_inputs()[0].name: query})
    np.testing.assert_array_equal(label, pipe.predict(query))
    expected = pipe.predict_proba(query)
    assert proba[0] == pytest.approx(dict(enumerate(expected[0])), abs=1e-5)
    assert_parity(pipe, query)  # skdroso.onnx.to_onnx: a plain probability tensor


@pytest.mark.parametrize("interpolation", ["area", "linear", "nearest", "cubic"])
@pytest.mark.parametrize("in_size", [(64, 32), (160, 120), (50, 21), (30, 15)])
def test_resize_matrices_are_opencv_resize(interpolation, in_size):
    from skdroso._utils.images import INTERPOLATIONS

    flag = INTERPOLATIONS[interpolation]
    image = np.random.RandomState(0).rand(in_size[1], in_size[0]).astype(np.float32)
    Ry, RxT = resize_matrices(in_size, (40, 20), flag)
    np.testing.assert_allclose(Ry @ image @ RxT, cv2.resize(image, (40, 20), interpolation=flag),
                               atol=2e-6)


@pytest.mark.parametrize("shape, dtype", [((24, 40), np.uint8), ((24, 40, 3), np.uint8),
                                          ((24, 40, 4), np.uint16), ((20, 30), np.float32)])
@pytest.mark.parametrize("patch", [None, 5, 8])
def test_preprocessor_in_the_graph(shape, dtype, patch):
    rng = np.random.RandomState(0)
    high = 1 if dtype == np.float32 else np.iinfo(dtype).max
    frames = (rng.rand(12, *shape) * high).astype(dtype)
    pipe = make_pipeline(ImagePreprocessor(size=(16, 8), patch_normalization=patch),
                         DrosoNetClassifier(max_iter=3, random_state=0))
    pipe.fit(list(frames), np.arange(12))
    onx = to_onnx(pipe, frames[:1])
    # the rows themselves: the same up to rounding
    rows_onnx = skl2onnx.to_onnx(pipe[0], frames[:1], target_opset=17)
    session = ort.InferenceSession(rows_onnx.SerializeToString(),
                                   providers=["CPUExecutionProvider"])
    got = session.run(None, {session.get_inputs()[0].name: frames})[0]
    np.testing.assert_allclose(got, pipe[0].transform(frames), atol=1e-4)
    label, _ = _run(onx, frames)
    assert np.mean(label == pipe.predict(frames)) >= 0.9
    props = {p.key: p.value for p in onx.metadata_props}
    assert props["skdroso_model"] == "DrosoNetClassifier" and props["n_places"] == "12"
    assert props["input"].startswith(f"X: frames of shape (n, {', '.join(map(str, shape))})")


def _load(shared_data, name, n_corridor=80):
    if name == "nordland":
        return load_traversal_pair(shared_data / "nordland/summer",
                                   shared_data / "nordland/winter", places=range(1000, 1100))
    return load_traversal_pair(shared_data / "corridor/ref", shared_data / "corridor/query",
                               pairing="index", places=range(n_corridor))


@pytest.mark.parametrize("dataset", ["nordland", "corridor"])
def test_parity_on_real_traversals(shared_data, dataset):
    data = _load(shared_data, dataset)
    prep = ImagePreprocessor().fit()
    X, query = prep.transform(data.X_reference), prep.transform(data.X_query)
    for model in (
        DrosoNetClassifier(random_state=0),
        FlyNetClassifier(max_iter=30, random_state=0),
        VotingDrosoEnsemble(n_estimators=64, random_state=0),
    ):
        model.fit(X, data.y_reference)
        assert_parity(model, query)


@pytest.mark.parametrize("dataset", ["nordland", "corridor"])
def test_pipeline_from_camera_frames_on_real_traversals(shared_data, dataset):
    data = _load(shared_data, dataset, n_corridor=111)
    frames = np.stack(data.X_query)  # Nordland: 32 x 64 grey; Corridor: 120 x 160 RGB
    pipe = make_pipeline(ImagePreprocessor(),
                         VotingDrosoEnsemble(n_estimators=16, random_state=0))
    pipe.fit(data.X_reference, data.y_reference)
    label, proba = _run(to_onnx(pipe, frames[:1]), frames)
    same = label == pipe.predict(frames)
    assert same.mean() >= 0.99, np.flatnonzero(~same)
    # the rows differ by rounding; where that flips a bit of a member's code
    # (measured: a few frames of Corridor, none of Nordland) a probability moves
    # by about 1e-3
    assert np.abs(proba - pipe.predict_proba(frames)).max() < 1e-2


@pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")
def test_refusals(rows, tmp_path):
    X, y, _ = rows
    mixed = VotingDrosoEnsemble(LogisticRegression(max_iter=20), n_estimators=2,
                                random_state=0).fit(X, y)
    with pytest.raises(ValueError, match="Only an ensemble of fly classifiers.*LogisticRegression"):
        to_onnx(mixed)
    with pytest.raises(Exception, match="not fitted"):
        to_onnx(DrosoNetClassifier())
    clf = DrosoNetClassifier(max_iter=2, random_state=0).fit(X, y)
    with pytest.raises(ValueError, match="rows of 200 features"):
        to_onnx(clf, X[:, :10])
    with pytest.raises(ValueError, match="at least 13"):
        to_onnx(clf, target_opset=12)
    frames = [np.zeros((8, 10), np.uint8)] * 3
    pipe = make_pipeline(ImagePreprocessor(size=(5, 4)), DrosoNetClassifier(max_iter=2))
    pipe.fit(frames, [0, 1, 2])
    with pytest.raises(ValueError, match="needs sample frames"):
        to_onnx(pipe)
    with pytest.raises(ValueError, match="one fixed size"):
        to_onnx(pipe, [np.zeros((8, 10), np.uint8), np.zeros((9, 10), np.uint8)])
    with pytest.raises(TypeError, match="not an image array.*not paths"):
        to_onnx(pipe, [str(tmp_path / "frame.png")])
    colour = make_pipeline(ImagePreprocessor(size=(5, 4), grayscale=False),
                           DrosoNetClassifier(max_iter=2)).fit(frames, [0, 1, 2])
    with pytest.raises(ValueError, match="grayscale=False"):
        to_onnx(colour, frames[:1])
    from skdroso import RegionDrosoEnsemble

    region = RegionDrosoEnsemble(
        DrosoNetClassifier(n_neurons=8, max_iter=2), regions=(2, 1), image_shape=(20, 10),
        n_estimators_per_region=1, n_candidates=1, random_state=0,
    ).fit(X, y)
    with pytest.raises(ValueError, match="RegionDrosoEnsemble cannot be exported"):
        to_onnx(region)
    # weighted regions too: the graph neither slices regions nor weights their votes
    with pytest.raises(ValueError, match="RegionDrosoEnsemble cannot be exported"):
        to_onnx(region.set_params(region_weights=(1.5, 1.0)))
    late = make_pipeline(MinMaxScaler(), ImagePreprocessor())
    late.steps[1][1].fit()
    late.steps[0][1].fit(X)
    with pytest.raises(ValueError, match="only be the first step"):
        to_onnx(late, X[:1])


def test_sequence_matcher_is_refused(rows):
    sequence = pytest.importorskip("skdroso.sequence", reason="skdroso.sequence not merged")
    X, y, _ = rows
    matcher = sequence.SequenceMatcher(DrosoNetClassifier(max_iter=2), sequence_length=3)
    matcher.fit(X, y)
    with pytest.raises(TypeError, match="depends on the frames before it"):
        to_onnx(matcher)


@pytest.fixture(scope="module")
def fitted_sessions(rows):
    X, y, _ = rows
    models = [DrosoNetClassifier(max_iter=5, random_state=0).fit(X, y),
              VotingDrosoEnsemble(DrosoNetClassifier(max_iter=5), n_estimators=4,
                                  vote_range=2, random_state=0).fit(X, y)]
    return [(m, ort.InferenceSession(to_onnx(m).SerializeToString(),
                                     providers=["CPUExecutionProvider"])) for m in models]


@settings(max_examples=60, deadline=None)
@given(
    values=st.sampled_from([(0.0, 1.0), (-1.0, 0.0, 1.0), (0.25, 0.5), None]),
    seed=st.integers(0, 2**31 - 1),
    n_rows=st.integers(1, 5),
)
def test_parity_property(fitted_sessions, values, seed, n_rows):
    # rows of few distinct values tie many activations; None draws floats of
    # any sign and size, constant rows included
    rng = np.random.RandomState(seed)
    if values is None:
        Q = (rng.randn(n_rows, 200) * 10.0 ** rng.uniform(-3, 3)).astype(np.float32)
        Q[0] = Q[0, 0]
    else:
        Q = rng.choice(np.array(values, np.float32), size=(n_rows, 200))
    for model, session in fitted_sessions:
        label, proba = session.run(None, {"X": Q})
        np.testing.assert_array_equal(label, model.predict(Q))
        np.testing.assert_allclose(proba, model.predict_proba(Q), rtol=0, atol=1e-5)
