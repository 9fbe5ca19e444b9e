"""Tests of the traversal loaders and the synthetic traversals."""

import cv2
import numpy as np
import pytest
from sklearn.utils._param_validation import InvalidParameterError

from skdroso.datasets import (
    condition_presets,
    load_traversal,
    load_traversal_pair,
    make_traversals,
)
from skdroso.preprocessing import ImagePreprocessor


def _write(folder, names, shape=(6, 8)):
    folder.mkdir(parents=True, exist_ok=True)
    for value, name in enumerate(names):
        cv2.imwrite(str(folder / name), np.full(shape, value * 10, np.uint8))
    return folder


def test_natural_sort_and_default_extensions(tmp_path):
    names = ["img10.png", "img2.PNG", "img1.jpg", "Img3.tiff", "notes.txt", "img0.bmp"]
    _write(tmp_path, [n for n in names if not n.endswith(".txt")])
    (tmp_path / "notes.txt").write_text("not an image")
    (tmp_path / "sub.png").mkdir()
    images, found = load_traversal(tmp_path)
    assert found == ["img0.bmp", "img1.jpg", "img2.PNG", "Img3.tiff", "img10.png"]
    assert [int(image[0, 0]) for image in images] == [40, 20, 10, 30, 0]


def test_pattern_places_and_paths(tmp_path):
    _write(tmp_path, [f"frame{i}.png" for i in range(12)] + ["frame99.jpg"])
    paths, names = load_traversal(tmp_path, pattern="*.png", places=range(2, 11, 4),
                                  return_paths=True)
    assert names == ["frame2.png", "frame6.png", "frame10.png"]
    assert paths == [tmp_path / name for name in names]
    images, names = load_traversal(tmp_path, pattern="frame9*", places=slice(None, 1))
    assert names == ["frame9.png"]


def test_colour_is_returned_in_rgb(tmp_path):
    bgr = np.zeros((4, 4, 3), np.uint8)
    bgr[..., 0] = 200  # blue in OpenCV's order
    cv2.imwrite(str(tmp_path / "blue.png"), bgr)
    cv2.imwrite(str(tmp_path / "deep.png"), np.full((4, 4), 60000, np.uint16))
    (blue, deep), _ = load_traversal(tmp_path)
    assert blue[0, 0].tolist() == [0, 0, 200]
    assert deep.dtype == np.uint16 and deep[0, 0] == 60000


def test_loader_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_traversal(tmp_path / "nowhere")
    (tmp_path / "file.png").write_bytes(b"x")
    with pytest.raises(NotADirectoryError, match="not a folder"):
        load_traversal(tmp_path / "file.png")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="folder is empty"):
        load_traversal(tmp_path / "empty")
    with pytest.raises(ValueError, match="matches the pattern '\\*.jpg'"):
        load_traversal(tmp_path, pattern="*.jpg")
    (tmp_path / "text").mkdir()
    (tmp_path / "text" / "a.txt").write_text("x")
    with pytest.raises(ValueError, match="matches an image extension"):
        load_traversal(tmp_path / "text")
    with pytest.raises(ValueError, match="cannot be decoded.*file.png"):
        load_traversal(tmp_path)
    with pytest.raises(ValueError, match="selects no image"):
        load_traversal(tmp_path, places=range(5, 9))
    with pytest.raises(InvalidParameterError, match="places"):
        load_traversal(tmp_path, places=[1, 2])


def test_pair_by_name_with_places(tmp_path):
    summer = _write(tmp_path / "summer", [f"images-{i:05d}.png" for i in range(10)])
    winter = _write(tmp_path / "winter", [f"images-{i:05d}.png" for i in range(1, 8)])
    data = load_traversal_pair(summer, winter, places=range(5, 10), tolerance=1)
    np.testing.assert_array_equal(data.y_reference, [5, 6, 7, 8, 9])
    np.testing.assert_array_equal(data.y_query, [5, 6, 7])
    assert data.names_query == ["images-00005.png", "images-00006.png", "images-00007.png"]
    assert data.tolerance == 1 and data.pairing == "name"
    assert int(data.X_reference[0][0, 0]) == 50 and int(data.X_query[0][0, 0]) == 40
    rows = ImagePreprocessor(size=(8, 6)).fit_transform(data.X_query)
    assert rows.shape == (3, 48)


def test_pair_by_index(tmp_path):
    ref = _write(tmp_path / "ref", [f"{i:07d}.jpg" for i in range(6)])
    query = _write(tmp_path / "query", [f"q{i}.png" for i in range(6)])
    data = load_traversal_pair(ref, query, pairing="index", places=slice(1, None, 2),
                               return_paths=True)
    np.testing.assert_array_equal(data.y_query, [1, 3, 5])
    np.testing.assert_array_equal(data.y_query, data.y_reference)
    assert data.X_query == [query / "q1.png", query / "q3.png", query / "q5.png"]


def test_pairing_errors(tmp_path):
    ref = _write(tmp_path / "ref", ["a1.png", "a2.png", "a3.png"])
    other = _write(tmp_path / "other", ["b1.png", "b2.png"])
    part = _write(tmp_path / "part", ["a3.png"])
    with pytest.raises(ValueError, match="2 query image name.*no reference.*'b1.png'"):
        load_traversal_pair(ref, other)
    with pytest.raises(ValueError, match="as many query as reference.*holds 2.*holds 3"):
        load_traversal_pair(ref, other, pairing="index")
    with pytest.raises(ValueError, match="No query image.*shares a name"):
        load_traversal_pair(ref, part, places=range(2))
    with pytest.raises(ValueError, match="selects no image"):
        load_traversal_pair(ref, part, places=range(3, 5))
    with pytest.raises(InvalidParameterError, match="pairing"):
        load_traversal_pair(ref, part, pairing="time")
    with pytest.raises(InvalidParameterError, match="tolerance"):
        load_traversal_pair(ref, part, tolerance=-1)


def test_nordland_subset(shared_data):
    data = load_traversal_pair(
        shared_data / "nordland" / "summer", shared_data / "nordland" / "winter",
        places=range(1000, 1010), tolerance=1,
    )
    np.testing.assert_array_equal(data.y_query, np.arange(1000, 1010))
    assert data.names_reference == data.names_query
    assert data.names_reference[0] == "images-10010.png"
    assert data.X_query[0].shape == (32, 64)
    assert ImagePreprocessor().fit_transform(data.X_reference).shape == (10, 2048)


def test_corridor_subset(shared_data):
    data = load_traversal_pair(
        shared_data / "corridor" / "ref", shared_data / "corridor" / "query",
        pairing="index", places=range(3), tolerance=2,
    )
    assert data.names_query == ["0000000.jpg", "0000001.jpg", "0000002.jpg"]
    assert data.X_reference[0].shape == (120, 160, 3)
    rows = ImagePreprocessor(patch_normalization=None).fit_transform(data.X_query)
    assert rows.shape == (3, 2048) and 0 <= rows.min() <= rows.max() <= 1
    normalised = ImagePreprocessor().fit_transform(data.X_query)
    # default 8x8 patches: each patch has zero mean
    patches = normalised.reshape(3, 4, 8, 8, 8).mean(axis=(2, 4))
    np.testing.assert_allclose(patches, 0, atol=1e-5)


def test_make_traversals_shapes_and_determinism():
    data = make_traversals(50, random_state=0)
    assert data.X_reference.shape == data.X_query.shape == (50, 32, 64, 3)
    assert data.X_query.dtype == np.uint8
    np.testing.assert_array_equal(data.y_reference, np.arange(50))
    np.testing.assert_array_equal(data.y_query, np.arange(50))
    again = make_traversals(50, random_state=0)
    np.testing.assert_array_equal(data.X_query, again.X_query)
    other = make_traversals(50, random_state=1)
    np.testing.assert_array_equal(data.X_reference, other.X_reference)
    assert not np.array_equal(data.X_query, other.X_query)
    assert make_traversals(3, image_size=(20, 10)).X_query.shape == (3, 10, 20, 3)


def test_make_traversals_conditions():
    clean = make_traversals(20, conditions="none", random_state=0)
    np.testing.assert_array_equal(clean.X_reference, clean.X_query)
    assert clean.conditions["noise"] == 0 and clean.tolerance == 1
    noisy = make_traversals(20, conditions={"noise": 0.1}, random_state=0)
    assert noisy.conditions["shift"] == 0 and noisy.conditions["noise"] == 0.1
    assert not np.array_equal(noisy.X_reference, noisy.X_query)
    dark = make_traversals(20, conditions={"gain": 0.5}, random_state=0)
    assert dark.X_query.mean() < 0.6 * dark.X_reference.mean()


def test_neighbouring_places_look_alike_and_default_is_hard():
    data = make_traversals(100, random_state=0)
    pre = ImagePreprocessor().fit()
    ref, query = pre.transform(data.X_reference), pre.transform(data.X_query)
    ref = (ref - ref.mean(1, keepdims=True)) / ref.std(1, keepdims=True)
    query = (query - query.mean(1, keepdims=True)) / query.std(1, keepdims=True)
    similarity = query @ ref.T
    assert np.mean(np.diag(ref @ ref.T, 1)) > np.mean(ref @ ref.T)
    recall = np.mean(np.abs(similarity.argmax(1) - data.y_query) <= 1)
    assert 0.3 < recall < 0.9


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"conditions": {"fog": 1}}, ValueError, "Unknown condition.*'fog'"),
        ({"conditions": {"noise": -1}}, ValueError, "must be >= 0"),
        ({"conditions": {"gamma": 0}}, ValueError, "gamma > 0"),
        ({"conditions": "winter"}, InvalidParameterError, "conditions"),
        ({"image_size": (0, 3)}, ValueError, "image_size"),
        ({"n_places": 1}, InvalidParameterError, "n_places"),
    ],
)
def test_make_traversals_errors(kwargs, error, match):
    with pytest.raises(error, match=match):
        make_traversals(**{"n_places": 5, **kwargs})


def test_condition_presets_are_what_make_traversals_applies():
    presets = condition_presets()
    assert sorted(presets) == ["default", "hard", "mild", "none"]
    for name, settings in presets.items():
        assert make_traversals(4, conditions=name, random_state=0).conditions == settings
    presets["hard"]["noise"] = 99.0  # a copy: the presets themselves stay
    assert condition_presets()["hard"]["noise"] == 0.15
