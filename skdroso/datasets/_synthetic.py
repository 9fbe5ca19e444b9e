"""Synthetic traversals: a camera path over the sample images of scikit-learn."""

from functools import lru_cache
from importlib.resources import files
from numbers import Integral

import cv2
import numpy as np
from sklearn.utils import Bunch, check_random_state
from sklearn.utils._param_validation import Interval, StrOptions, validate_params

from .._utils.images import parallax_share, read_image

_NEUTRAL = {
    "gain": 1.0,
    "flicker": 0.0,
    "gamma": 1.0,
    "contrast": 1.0,
    "tint": 0.0,
    "blur": 0.0,
    "noise": 0.0,
    "shift": 0.0,
    "lateral": 0.0,
    "shade": 0.0,
}
CONDITION_PRESETS = {
    "none": _NEUTRAL,
    "mild": {**_NEUTRAL, "gain": 0.8, "gamma": 1.2, "contrast": 0.8,
             "blur": 0.5, "noise": 0.03, "shift": 1.0, "shade": 0.2},
    "default": {**_NEUTRAL, "gain": 0.7, "flicker": 0.1, "gamma": 1.5,
                "contrast": 0.6, "tint": 0.15, "blur": 1.0, "noise": 0.08,
                "shift": 2.0, "shade": 0.4},
    "hard": {**_NEUTRAL, "gain": 0.5, "flicker": 0.2, "gamma": 2.0,
             "contrast": 0.4, "tint": 0.3, "blur": 1.5, "noise": 0.15,
             "shift": 3.0, "shade": 0.8},
}
_N_LANES = 4


def condition_presets():
    """The named query conditions of :func:`make_traversals` and their settings.

    ``make_traversals(conditions=name)`` applies the settings of ``name``;
    a dict of settings of your own is accepted too (see
    :func:`make_traversals` for what each setting does).

    Returns
    -------
    presets : dict of str to dict
        A new dict at each call: preset name -> ``{setting: value}``, every
        setting given.

    See Also
    --------
    make_traversals : The synthetic traversals these conditions change.

    Examples
    --------
    >>> from skdroso.datasets import condition_presets
    >>> sorted(condition_presets())
    ['default', 'hard', 'mild', 'none']
    >>> condition_presets()["hard"]["noise"]
    0.15
    """
    return {name: dict(settings) for name, settings in CONDITION_PRESETS.items()}


@lru_cache(maxsize=1)
def _panorama():
    """``china.jpg`` and ``flower.jpg`` side by side, float32 RGB in [0, 1]."""
    folder = files("sklearn.datasets") / "images"
    images = [read_image(folder / name) for name in ("china.jpg", "flower.jpg")]
    height = min(image.shape[0] for image in images)
    strip = np.hstack([image[:height] for image in images])
    panorama = cv2.cvtColor(strip, cv2.COLOR_BGR2RGB).astype(np.float32) / 255
    panorama.flags.writeable = False
    return panorama


def _camera_path(n_places, panorama_shape, crop_shape):
    """Top-left corners of ``n_places`` crops evenly spaced along a snake path.

    The path sweeps the panorama in horizontal lanes, left to right then right
    to left, joined by vertical turns, so neighbouring places overlap.
    """
    (height, width), (crop_h, crop_w) = panorama_shape, crop_shape
    lanes_y = np.linspace(0, height - crop_h, _N_LANES)
    corners = [(0.0, lanes_y[0])]
    for lane, y in enumerate(lanes_y):
        x_end = 0.0 if lane % 2 else float(width - crop_w)
        corners += [(corners[-1][0], y), (x_end, y)]
    corners = np.array(corners)
    arc = np.concatenate([[0], np.cumsum(np.hypot(*np.diff(corners, axis=0).T))])
    at = np.linspace(0, arc[-1], n_places)
    return np.stack(
        [np.interp(at, arc, corners[:, 0]), np.interp(at, arc, corners[:, 1])], 1
    )


def _sideways(corners):
    """Unit vectors perpendicular to the camera path at each place, ``(x, y)``."""
    heading = np.gradient(corners, axis=0) if len(corners) > 1 else np.ones_like(corners)
    side = np.stack([-heading[:, 1], heading[:, 0]], axis=1)
    norm = np.hypot(side[:, 0], side[:, 1])[:, None]
    return np.where(norm > 0, side / np.where(norm > 0, norm, 1), [[0.0, 1.0]])


def _top_left(corners, panorama_shape, crop_shape):
    """Integer top-left corners ``(x, y)`` of the crops, inside the panorama."""
    crop_h, crop_w = crop_shape
    top_left = np.rint(corners).astype(int)
    top_left[:, 0] = top_left[:, 0].clip(0, panorama_shape[1] - crop_w)
    top_left[:, 1] = top_left[:, 1].clip(0, panorama_shape[0] - crop_h)
    return top_left


def _crops(panorama, corners, crop_shape, image_size):
    crop_h, crop_w = crop_shape
    return np.stack([
        cv2.resize(panorama[y:y + crop_h, x:x + crop_w], image_size,
                   interpolation=cv2.INTER_AREA)
        for x, y in _top_left(corners, panorama.shape, crop_shape)
    ])


#: Row of the horizon, as a fraction of the image height from the top: the
#: parallax of a lateral shift is 0 there and above (far away) and grows
#: linearly to its full value at the bottom row (the ground next to the camera).
_HORIZON = 1 / 3


def _lateral_crops(panorama, corners, crop_shape, image_size, shifts):
    """The crops of :func:`_crops`, each seen from ``shifts`` output pixels to the side.

    ``shifts`` is ``(n, 2)``, ``(x, y)`` in output pixels. Every row of a crop
    moves by ``parallax_share(crop_h, _HORIZON)[row]`` times its shift: the top of the view (far
    away) stays, the bottom (near) moves by the whole shift, as the ground
    does when a camera is driven to the side. The rows are moved in the
    panorama's pixels (linear interpolation, the panorama mirrored at its
    edges), then the crop is resized as the reference's, so rows that do not
    move are the reference's exactly.
    """
    crop_h, crop_w = crop_shape
    width, height = image_size
    shifts = np.asarray(shifts) * [crop_w / width, crop_h / height]  # panorama pixels
    pad = int(np.ceil(np.abs(shifts).max())) + 1
    padded = cv2.copyMakeBorder(
        np.ascontiguousarray(panorama), pad, pad, pad, pad, cv2.BORDER_REFLECT
    )
    share = parallax_share(crop_h, _HORIZON)[:, None]
    cols, rows = np.meshgrid(np.arange(crop_w) + pad, np.arange(crop_h) + pad)
    crops = []
    for (x, y), (dx, dy) in zip(_top_left(corners, panorama.shape, crop_shape), shifts):
        moved = cv2.remap(
            padded,
            (cols + x + share * dx).astype(np.float32),
            (rows + y + share * dy).astype(np.float32),
            cv2.INTER_LINEAR,
        )
        crops.append(cv2.resize(moved, image_size, interpolation=cv2.INTER_AREA))
    return np.stack(crops)


def _change_conditions(images, cond, rng):
    """Apply the query's appearance changes to a float batch (n, h, w, 3)."""
    n = len(images)
    if cond["blur"] > 0:
        images = np.stack([
            cv2.GaussianBlur(image, (0, 0), cond["blur"]) for image in images
        ])
    mean = images.mean(axis=(1, 2, 3), keepdims=True)
    images = mean + cond["contrast"] * (images - mean)
    images = np.clip(images, 0, 1) ** cond["gamma"]
    gain = cond["gain"] * (1 + cond["flicker"] * rng.standard_normal(n))
    tint = np.array([1 - cond["tint"], 1.0, 1 + cond["tint"]])
    images = images * gain.clip(0, None)[:, None, None, None] * tint
    if cond["shade"] > 0:
        images = images * _shade(images.shape[1:3], cond["shade"], n, rng)
    if cond["noise"] > 0:
        images = images + cond["noise"] * rng.standard_normal(images.shape)
    return images


def _shade(shape, strength, n, rng):
    """Per-place illumination ramps ``1 + strength * (a x + b y)``, clipped at 0.

    ``(a, b)`` is a random unit direction; ``x, y`` run over [-1, 1].
    """
    angle = rng.uniform(0, 2 * np.pi, n)[:, None, None]
    y, x = np.meshgrid(*(np.linspace(-1, 1, s) for s in shape), indexing="ij")
    ramp = np.cos(angle) * x + np.sin(angle) * y
    return (1 + strength * ramp).clip(0, None)[..., None]


def _conditions(conditions):
    if isinstance(conditions, str):
        return dict(CONDITION_PRESETS[conditions])
    unknown = set(conditions) - set(_NEUTRAL)
    if unknown:
        raise ValueError(
            f"Unknown condition(s) {sorted(unknown)}; valid keys are "
            f"{sorted(_NEUTRAL)}."
        )
    cond = {**_NEUTRAL, **conditions}
    negative = [key for key, value in cond.items() if not value >= 0]
    if negative or cond["gamma"] <= 0:
        raise ValueError(
            f"Conditions must be >= 0 (gamma > 0); got {conditions!r}."
        )
    return cond


def _to_uint8(images):
    return np.rint(np.clip(images, 0, 1) * 255).astype(np.uint8)


@validate_params(
    {
        "n_places": [Interval(Integral, 2, None, closed="left")],
        "conditions": [StrOptions(set(CONDITION_PRESETS)), dict],
        "image_size": [tuple],
        "tolerance": [Interval(Integral, 0, None, closed="left")],
        "random_state": ["random_state"],
    },
    prefer_skip_nested_validation=True,
)
def make_traversals(
    n_places=200,
    *,
    conditions="default",
    image_size=(64, 32),
    tolerance=1,
    random_state=None,
):
    """Make a reference and a query traversal of a synthetic route.

    A camera sweeps, in four horizontal lanes, a panorama made of the two
    photographs that ship with scikit-learn (``china.jpg`` and
    ``flower.jpg``, read with OpenCV, so Pillow is not needed). Each of the
    ``n_places`` evenly spaced crops along the path is one place; neighbours
    overlap, as frames of a drive do. The reference traversal is the clean
    crops; the query traversal is the same places seen again under changed
    conditions. Under the default conditions, a 1-nearest-neighbour match
    (correlation distance) of 200 places recalls about 0.6 within one place:
    hard enough to tell classifiers apart. Smooth areas (the flower's blurred background) make some
    places look alike, as tunnels and fields do in real routes.

    Parameters
    ----------
    n_places : int, default=200
        Number of places. The path is about 4700 source pixels long; the more
        places, the closer (and the more alike) neighbours are.

    conditions : {"none", "mild", "default", "hard"} or dict, default="default"
        How the query differs from the reference: a preset (their settings:
        :func:`condition_presets`), or a dict of the keys below; keys left out
        of a dict mean no change. In the order they are applied:

        ========== ======================================== ===== ==== ======= ====
        key        meaning (neutral value)                  none  mild default hard
        ========== ======================================== ===== ==== ======= ====
        shift      viewpoint: crop offset, uniform in       0     1    2       3
                   [-shift, shift] output pixels (0)
        lateral    viewpoint: the route driven to the side  0     0    0       0
                   (perpendicular to the direction of
                   travel: up or down on the lanes) by this
                   many output pixels, with the parallax of
                   a ground plane: the top third of the
                   view (far away) stays, below it the
                   shift grows to the full value at the
                   bottom row (near) (0)
        blur       Gaussian blur sigma, output pixels (0)   0     0.5  1       1.5
        contrast   factor on the deviation from the         1     0.8  0.6     0.4
                   image mean (1)
        gamma      ``pixel ** gamma`` (1)                   1     1.2  1.5     2
        gain       illumination factor of every place (1)   1     0.8  0.7     0.5
        flicker    std of a per-place random gain factor    0     0    0.1     0.2
                   ``1 + flicker * N(0, 1)`` (0)
        tint       seasonal cast: red times ``1 - tint``,   0     0    0.15    0.3
                   blue times ``1 + tint`` (0)
        shade      uneven light: a ramp ``1 + shade * r``   0     0.2  0.4     0.8
                   across the image, ``r`` in [-1, 1]
                   along a random direction per place (0)
        noise      std of Gaussian pixel noise, in [0, 1]   0     0.03 0.08    0.15
                   units (0)
        ========== ======================================== ===== ==== ======= ====

    image_size : tuple of (int, int), default=(64, 32)
        ``(width, height)`` of the images, OpenCV's order as in
        :class:`~skdroso.preprocessing.ImagePreprocessor`.

    tolerance : int, default=1
        Frame tolerance to evaluate with, stored in the result.

    random_state : int, RandomState instance or None, default=None
        Seed of the query's random changes (shifts, flicker, noise). The
        reference traversal does not depend on it.

    Returns
    -------
    data : :class:`~sklearn.utils.Bunch`
        ``X_reference``, ``X_query``: uint8 RGB arrays of shape
        ``(n_places, height, width, 3)``, valid input to ImagePreprocessor;
        ``y_reference``, ``y_query``: the place labels ``0..n_places-1``;
        ``conditions``: the dict of conditions used; ``tolerance``.

    Examples
    --------
    >>> from skdroso.datasets import make_traversals
    >>> data = make_traversals(100, random_state=0)
    >>> data.X_reference.shape, data.X_query.dtype, data.y_query[:3]
    ((100, 32, 64, 3), dtype('uint8'), array([0, 1, 2]))
    >>> data.conditions["noise"]
    0.08
    """
    if len(image_size) != 2 or not all(
        isinstance(s, Integral) and s > 0 for s in image_size
    ):
        raise ValueError(
            f"image_size must be (width, height) of positive ints, got {image_size!r}."
        )
    width, height = image_size
    cond = _conditions(conditions)
    rng = check_random_state(random_state)
    panorama = _panorama()
    crop_h = panorama.shape[0] // (_N_LANES + 1)
    crop_shape = (crop_h, max(1, round(crop_h * width / height)))
    scale = crop_h / height
    corners = _camera_path(n_places, panorama.shape[:2], crop_shape)
    reference = _crops(panorama, corners, crop_shape, image_size)
    offsets = rng.uniform(-1, 1, corners.shape) * cond["shift"] * scale
    if cond["lateral"] > 0:
        query = _lateral_crops(
            panorama, corners + offsets, crop_shape, image_size,
            cond["lateral"] * _sideways(corners),
        )
    else:
        query = _crops(panorama, corners + offsets, crop_shape, image_size)
    query = _change_conditions(query, cond, rng)
    labels = np.arange(n_places)
    return Bunch(
        X_reference=_to_uint8(reference),
        y_reference=labels,
        X_query=_to_uint8(query),
        y_query=labels.copy(),
        conditions=cond,
        tolerance=tolerance,
    )
