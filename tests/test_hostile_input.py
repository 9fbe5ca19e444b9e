"""Hostile input for the whole public API: it works correctly or says what to fix.

Every case either gives the right answer or raises an error whose message is
asserted; the fuzz tests allow only ValueError or TypeError with a message.
"""

import hashlib
import json
import os
import struct
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from sklearn.utils._testing import create_memmap_backed_data

from skdroso import DrosoNetClassifier, FlyNetClassifier, VotingDrosoEnsemble, io
from skdroso.exceptions import ModelFileError
from skdroso.metrics import (
    make_sequential_pr_scorer,
    recall_at_1,
    sequential_pr_auc,
    sequential_precision_recall_curve,
)
from skdroso.preprocessing import ImagePreprocessor

N_PLACES, N_PIXELS = 40, 128  # the shape of the shared ``route`` fixture
FUZZ = settings(
    max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)


def make_estimators():
    return [
        DrosoNetClassifier(n_neurons=32, random_state=0),
        FlyNetClassifier(max_iter=30, random_state=0),
        VotingDrosoEnsemble(
            DrosoNetClassifier(n_neurons=32, max_iter=10), n_estimators=3, random_state=0
        ),
    ]


NAMES = [type(e).__name__ for e in make_estimators()]


@pytest.fixture(scope="module")
def data(route):
    return route


@pytest.fixture(scope="module")
def fitted(data):
    X, y, query = data
    models = {type(m).__name__: m.fit(X, y) for m in make_estimators()}
    return {name: (m, m.predict(query), m.predict_proba(query)) for name, m in models.items()}


def assert_same_predictions(model, X, expected):
    np.testing.assert_array_equal(model.predict(X), expected[1])
    np.testing.assert_array_equal(model.predict_proba(X), expected[2])


# --- estimators: bad values and shapes -------------------------------------------


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize(
    "make_bad, error, match",
    [
        (lambda q: np.where(q > 0.95, np.nan, q), ValueError, "Input X contains NaN"),
        (lambda q: np.where(q > 0.95, np.inf, q), ValueError, "Input X contains infinity"),
        (lambda q: q[:, :64], ValueError, "X has 64 features, but .* is expecting 128"),
        (lambda q: q[0], ValueError, "Expected 2D array, got 1D array"),
        (lambda q: q.reshape(N_PLACES, 8, 16), ValueError, "Found array with dim 3"),
        (lambda q: q[:0], ValueError, "Found array with 0 sample"),
        (lambda q: q.astype(str).astype(object), None, None),  # numeric strings convert
        (lambda q: np.full(q.shape, "pixel", dtype=object), ValueError, "could not convert string to float"),
        (lambda q: q.astype(np.complex64), ValueError, "Complex data not supported"),
        (lambda q: q.astype(np.float64) * 1e39, ValueError, "infinity or a value too large"),
        (lambda q: q * np.float32(1e38), ValueError, "Pixel values are too large.*Scale the images"),
    ],
    ids=[
        "nan", "inf", "n_features", "1d", "3d", "empty", "numeric-str-objects",
        "str-objects", "complex", "beyond-float32", "sum-overflow",
    ],
)
@pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")
def test_bad_query_fails_clearly(fitted, data, name, make_bad, error, match):
    model, *_ = fitted[name]
    bad = make_bad(data[2])
    if error is None:
        np.testing.assert_array_equal(model.predict(bad), fitted[name][1])
        return
    for method in (model.predict, model.predict_proba, model.decision_function):
        with pytest.raises(error, match=match):
            method(bad)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize(
    "make_bad, match",
    [
        (lambda X, y: (np.where(X > 0.95, np.nan, X), y), "Input X contains NaN"),
        (lambda X, y: (X[:1], y[:1]), "y has only one class"),
        (lambda X, y: (X[:0], y[:0]), "Found array with 0 sample"),
        (lambda X, y: (X, np.zeros_like(y)), "y has only one class"),
        (lambda X, y: (X, y + 0.5), "Unknown label type: 'continuous'"),
        (lambda X, y: (X, np.column_stack([y, y])), "y should be a 1d array|Unknown label type"),
        (lambda X, y: (X, y[:-1]), "inconsistent numbers of samples"),
        (lambda X, y: (X[:, :0], y), "0 feature"),
        (lambda X, y: (X * np.float32(1e38), y), "Pixel values are too large"),
    ],
    ids=["nan", "one-sample", "no-sample", "one-class", "continuous", "2d-y", "lengths", "no-pixels", "overflow"],
)
def test_bad_training_data_fails_clearly(data, name, make_bad, match):
    X, y, _ = data
    model = {type(m).__name__: m for m in make_estimators()}[name]
    with pytest.raises(ValueError, match=match):
        model.fit(*make_bad(X, y))


@pytest.mark.parametrize("name", NAMES)
def test_huge_but_finite_pixels_give_the_same_places(fitted, data, name):
    # codes are invariant to scaling an image, so 1e30-scaled frames match alike
    model, expected, _ = fitted[name]
    for scale in (2.0**100, 1e30, 1e-30):
        assert np.mean(model.predict(data[2] * np.float32(scale)) == expected) >= 0.95
    np.testing.assert_array_equal(model.predict(data[2] * np.float32(2.0**100)), expected)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize(
    "layout",
    ["float16", "float64", "uint8-range", "fortran", "read-only", "memmap", "objects", "list"],
)
def test_any_array_layout_gives_the_same_answer(fitted, data, name, layout, tmp_path):
    model, *_ = fitted[name]
    query = data[2]
    as_float32 = {
        "float16": query.astype(np.float16),
        "uint8-range": np.rint(query * 255).astype(np.uint8),
    }
    if layout in as_float32:
        # the model sees the same values as float32
        converted = as_float32[layout]
        reference = converted.astype(np.float32)
        np.testing.assert_array_equal(model.predict_proba(converted), model.predict_proba(reference))
        return
    variants = {
        "float64": lambda: query.astype(np.float64),
        "fortran": lambda: np.asfortranarray(query),
        "read-only": lambda: read_only(query),
        "memmap": lambda: create_memmap_backed_data(query),
        "objects": lambda: query.astype(object),
        "list": lambda: query.tolist(),
    }
    assert_same_predictions(model, variants[layout](), fitted[name])


def read_only(array):
    array = array.copy()
    array.setflags(write=False)
    return array


@pytest.mark.parametrize("name", NAMES)
def test_non_contiguous_and_memmapped_training_data(data, name):
    X, y, query = data
    wide = np.repeat(X, 2, axis=1)  # X is every other column of wide
    strided = {type(m).__name__: m for m in make_estimators()}[name].fit(wide[:, ::2], y)
    plain = {type(m).__name__: m for m in make_estimators()}[name].fit(X, y)
    memmapped = {type(m).__name__: m for m in make_estimators()}[name].fit(
        *create_memmap_backed_data([X, y])
    )
    for model in (strided, memmapped):
        np.testing.assert_array_equal(model.predict_proba(query), plain.predict_proba(query))
    np.testing.assert_array_equal(
        plain.predict_proba(np.repeat(query, 2, axis=1)[:, 1::2]), plain.predict_proba(query)
    )


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize(
    "labels",
    [
        np.array([f"frame {i:02d}" for i in range(N_PLACES)]),
        np.arange(N_PLACES) - 1000,
        np.array([f"frame {i:02d}" for i in range(N_PLACES)], dtype=object),
    ],
    ids=["str", "negative", "object"],
)
def test_string_and_negative_labels_round_trip(fitted, data, name, labels):
    # labels sorted like the places: the same model, only the names change
    X, _, query = data
    model = {type(m).__name__: m for m in make_estimators()}[name].fit(X, labels)
    np.testing.assert_array_equal(model.classes_, labels)
    np.testing.assert_array_equal(model.predict(query), labels[fitted[name][1]])
    np.testing.assert_array_equal(model.predict_proba(query), fitted[name][2])


# --- ImagePreprocessor -------------------------------------------------------------


@pytest.mark.parametrize(
    "images, error, match",
    [
        ([np.full((20, 30), np.nan)], ValueError, "Image 0 contains NaN or infinite pixels"),
        ([np.zeros((20, 30)), np.full((20, 30), np.inf)], ValueError, "Image 1 contains NaN"),
        ([np.full((20, 30), 1e300)], ValueError, "Image 0 has pixels too large for float32"),
        ([np.zeros((20, 30), dtype=np.int32)], TypeError, "Image 0 has dtype int32: expected uint8"),
        ([np.zeros((20, 30), dtype=bool)], TypeError, "Image 0 has dtype bool"),
        ([np.zeros((20, 30, 2))], ValueError, r"Image 0 has shape \(20, 30, 2\)"),
        ([np.zeros(30)], ValueError, r"Image 0 has shape \(30,\)"),
        ([np.zeros((0, 30))], ValueError, "Image 0 is empty"),
        ([], ValueError, "X is empty"),
        (np.zeros((20, 30)), ValueError, "A 2-D array is ambiguous"),
        ("frame.png", TypeError, "got a single str; wrap it in a list"),
        ([b"frame.png"], TypeError, "Image 0 is bytes"),
        ([{"pixels": 1}], TypeError, "Image 0 is not an image array or path: dict"),
        (42, TypeError, "X must be a sequence of images"),
        (["/nonexistent/frame.png"], FileNotFoundError, "Image file not found"),
    ],
    ids=[
        "nan", "inf-second", "huge", "int32", "bool", "2-channels", "1d", "empty-image",
        "no-images", "2d-array", "path-str", "bytes", "dict", "int", "missing-file",
    ],
)
def test_preprocessor_rejects_bad_images_clearly(images, error, match):
    with pytest.raises(error, match=match):
        ImagePreprocessor(size=(8, 4)).fit_transform(images)


def test_preprocessor_accepts_any_array_layout(tmp_path):
    rng = np.random.RandomState(0)
    image = rng.randint(0, 256, size=(24, 40, 3), dtype=np.uint8)
    pre = ImagePreprocessor(size=(8, 4), patch_normalization=4).fit()
    expected = pre.transform([image])
    wide = np.repeat(image, 2, axis=1)
    variants = [
        np.asfortranarray(image),
        read_only(image),
        create_memmap_backed_data(image),
        wide[:, ::2],
        np.stack([image]),
    ]
    for variant in variants:
        np.testing.assert_array_equal(pre.transform([variant] if variant.ndim == 3 else variant), expected)
    as_float = pre.transform([image.astype(np.float32) / 255])
    np.testing.assert_allclose(as_float, expected, atol=1e-5)
    half = pre.transform([(image / 255).astype(np.float16)])
    assert half.dtype == np.float32 and np.isfinite(half).all()


image_dtypes = st.sampled_from(
    [np.uint8, np.uint16, np.int8, np.int32, np.int64, np.float16, np.float32,
     np.float64, np.bool_, np.complex64]
)


@st.composite
def image_lists(draw):
    n = draw(st.integers(0, 3))
    images = []
    for _ in range(n):
        shape = draw(st.lists(st.integers(0, 9), min_size=0, max_size=4).map(tuple))
        dtype = draw(image_dtypes)
        images.append(draw(arrays(dtype, shape)))
    return images


@FUZZ
@given(
    images=image_lists(),
    size=st.tuples(st.integers(1, 6), st.integers(1, 6)),
    grayscale=st.booleans(),
    patch=st.sampled_from([None, 2, 3, 64]),
)
def test_fuzz_preprocessor_works_or_says_why(images, size, grayscale, patch):
    pre = ImagePreprocessor(size=size, grayscale=grayscale, patch_normalization=patch)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        try:
            rows = pre.fit_transform(images)
        except (ValueError, TypeError) as exc:
            assert str(exc)
            return
    assert rows.shape == (len(images), pre.n_features_out_)
    assert np.isfinite(rows).all()


# --- metrics -------------------------------------------------------------------------

metric_dtypes = st.sampled_from(
    [np.int8, np.int64, np.uint64, np.float16, np.float64, np.bool_, np.complex128,
     "U3", object]
)


@st.composite
def metric_arrays(draw, n):
    dtype = draw(metric_dtypes)
    shape = draw(st.sampled_from([(n,), (n,), (n, 1), (), (n + 1,)]))
    if dtype is object:
        return draw(st.lists(st.one_of(st.integers(-3, 3), st.text(max_size=2), st.none()), min_size=n, max_size=n))
    return draw(arrays(dtype, shape))


@FUZZ
@given(
    data=st.data(),
    n=st.integers(0, 6),
    tolerance=st.one_of(st.integers(-2, 5), st.booleans(), st.floats(0, 3), st.just(2**70)),
    recall=st.sampled_from(["matches", "queries", "other"]),
)
def test_fuzz_metrics_work_or_say_why(data, n, tolerance, recall):
    y_true, y_pred, y_score = (data.draw(metric_arrays(n)) for _ in range(3))
    calls = [
        lambda: sequential_precision_recall_curve(y_true, y_pred, y_score, tolerance=tolerance, recall=recall),
        lambda: sequential_pr_auc(y_true, y_pred, y_score, tolerance=tolerance, recall=recall),
        lambda: recall_at_1(y_true, y_pred, tolerance=tolerance),
    ]
    for call in calls:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # UndefinedMetricWarning is an answer
            try:
                result = call()
            except (ValueError, TypeError) as exc:
                assert str(exc)
                continue
        # precision and recall of a curve, or a single AUC or recall@1
        values = np.concatenate([np.ravel(r) for r in result[:2]]) if isinstance(result, tuple) else result
        assert np.all((values >= 0) & (values <= 1) | np.isnan(values))


def test_metric_on_far_apart_int64_places_is_exact():
    big = np.iinfo(np.int64).max
    assert recall_at_1([-big, big], [big, big], tolerance=0) == 0.5


def test_scorer_with_a_model_that_cannot_score(data):
    from sklearn.cluster import KMeans

    X, y, _ = data
    scorer = make_sequential_pr_scorer(tolerance=1)
    with pytest.raises(TypeError, match="neither decision_function nor predict_proba"):
        scorer(KMeans(n_clusters=2, n_init=1).fit(X), X, y)


# --- model files ------------------------------------------------------------------


def test_io_rejects_what_it_cannot_store(fitted, tmp_path):
    model, *_ = fitted["DrosoNetClassifier"]
    with pytest.raises(TypeError, match="int.*which the skdroso model format does not store"):
        io.save(42, tmp_path / "m")
    with pytest.raises(FileNotFoundError):
        io.save(model, tmp_path / "missing-folder" / "m")
    with pytest.raises(FileNotFoundError, match="not a file"):
        io.load(tmp_path)
    assert os.listdir(tmp_path) == []


@pytest.fixture(scope="module")
def model_file(fitted, tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "m"
    io.save(fitted["VotingDrosoEnsemble"][0], path)
    return path.read_bytes()


def load_bytes(tmp_path, content):
    path = tmp_path / "fuzzed"
    path.write_bytes(content)
    return io.load(path)


@FUZZ
@given(content=st.binary(max_size=200))
def test_fuzz_load_of_random_bytes(tmp_path_factory, content):
    with pytest.raises(ModelFileError, match="Model file"):
        load_bytes(tmp_path_factory.mktemp("fuzz"), content)


@FUZZ
@given(data=st.data())
def test_fuzz_load_of_damaged_files(model_file, tmp_path_factory, data):
    content = bytearray(model_file)
    # distinct positions: two flips of one byte by the same value would undo each other
    positions = data.draw(
        st.lists(st.integers(0, len(content) - 1), min_size=1, max_size=4, unique=True)
    )
    for position in positions:
        content[position] ^= data.draw(st.integers(1, 255))
    cut = data.draw(st.integers(1, len(content)))
    with pytest.raises(ModelFileError, match="Model file"):
        load_bytes(tmp_path_factory.mktemp("fuzz"), bytes(content[:cut]))


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats() | st.text(max_size=5),
    lambda children: st.lists(children, max_size=3)
    | st.dictionaries(
        st.sampled_from(["__estimator__", "__array__", "__tuple__", "__type__", "params", "fitted", "x_"]),
        children,
        max_size=3,
    ),
    max_leaves=10,
)


@FUZZ
@given(tree=json_values, arrays_table=json_values)
def test_fuzz_load_of_forged_headers(model_file, tmp_path_factory, tree, arrays_table):
    """A header with valid checksums but any content: a model or ModelFileError, nothing else."""
    _, header, payload = split_model_file(model_file)
    header["model"] = tree
    header["arrays"] = arrays_table
    header.pop("payload")
    content = b"".join(io._pack(header, payload))
    try:
        model = load_bytes(tmp_path_factory.mktemp("fuzz"), content)
    except ModelFileError:
        return
    assert hasattr(model, "get_params")


def split_model_file(content):
    length = int.from_bytes(content[12:20], "little")
    return content[:52], json.loads(content[52 : 52 + length]), content[52 + length :]


def test_deeply_nested_header_is_refused(model_file, tmp_path):
    _, header, payload = split_model_file(model_file)
    for depth in (900, 100_000):
        text = json.dumps(dict(header, model="NESTED"), sort_keys=True)
        text = text.replace('"NESTED"', "[" * depth + "]" * depth).encode()
        prefix = struct.pack("<8sIQ32s", io.MAGIC, 1, len(text), hashlib.sha256(text).digest())
        with pytest.raises(ModelFileError, match="nests its entries too deeply|not a skdroso header"):
            load_bytes(tmp_path, prefix + text + payload)
