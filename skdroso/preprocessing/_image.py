"""Images or image paths to flat rows of pixels: the first step of every pipeline.

The work per image is done by OpenCV (``cv2.imdecode``, ``cv2.cvtColor``,
``cv2.resize``); the patch normalisation is vectorised over the whole batch.
"""

import os
from numbers import Integral

import cv2
import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin, _fit_context
from sklearn.utils._param_validation import (
    Interval,
    InvalidParameterError,
    Options,
    StrOptions,
)

from .._utils.images import FULL_SCALES, INTERPOLATIONS, read_image

# (number of channels, channel order) -> OpenCV code to grey, and to RGB.
_TO_GREY = {
    (3, "rgb"): cv2.COLOR_RGB2GRAY,
    (3, "bgr"): cv2.COLOR_BGR2GRAY,
    (4, "rgb"): cv2.COLOR_RGBA2GRAY,
    (4, "bgr"): cv2.COLOR_BGRA2GRAY,
}
_TO_RGB = {
    (1, "rgb"): cv2.COLOR_GRAY2RGB,
    (1, "bgr"): cv2.COLOR_GRAY2RGB,
    (3, "bgr"): cv2.COLOR_BGR2RGB,
    (4, "rgb"): cv2.COLOR_RGBA2RGB,
    (4, "bgr"): cv2.COLOR_BGRA2RGB,
}

# A patch whose spread is this small relative to its magnitude is flat: what
# is left is float32 rounding from the resize, not image content.
_FLAT_RTOL = 1e-5


def _as_image_list(X):
    """Split ``X`` into a list of images (arrays or paths), rejecting 2-D arrays."""
    if isinstance(X, (str, bytes, os.PathLike)):
        raise TypeError(
            "X must be a sequence of images or image paths, got a single "
            f"{type(X).__name__}; wrap it in a list: [X]."
        )
    if isinstance(X, np.ndarray) and X.ndim not in (1, 3, 4):
        raise ValueError(
            f"X is an array of shape {X.shape}: pass a list of images, a 3-D "
            "stack (n_images, height, width) of grey images or a 4-D stack "
            "(n_images, height, width, channels). A 2-D array is ambiguous "
            "(one image, or rows already flattened) and is not accepted; wrap "
            "one image in a list: [image]."
        )
    if isinstance(X, np.ndarray) and X.ndim == 3 and len(X) and X.shape[2] in (3, 4):
        raise ValueError(
            f"X is an array of shape {X.shape}, which is ambiguous: one colour"
            f" frame of {X.shape[0]}x{X.shape[1]} pixels, or a stack of"
            f" {X.shape[0]} grey images {X.shape[2]} pixels wide. Pass one frame"
            " as [frame] or frame[np.newaxis] (shape (1, height, width,"
            " channels)); pass grey images as a list or with a channel axis,"
            " shape (n_images, height, width, 1)."
        )
    try:
        images = list(X)
    except TypeError:
        raise TypeError(
            "X must be a sequence of images or image paths, got "
            f"{type(X).__name__}."
        ) from None
    if not images:
        raise ValueError("X is empty: ImagePreprocessor needs at least one image.")
    return images


def _to_float(image, index):
    """Check one image array and scale it to float32 (integers to [0, 1])."""
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] in (3, 4))):
        raise ValueError(
            f"Image {index} has shape {image.shape}: expected (height, width) "
            "for grey or (height, width, 3 or 4) for colour."
        )
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise ValueError(f"Image {index} is empty: shape {image.shape}.")
    if image.dtype in FULL_SCALES:
        return image.astype(np.float32) / np.float32(FULL_SCALES[image.dtype])
    if image.dtype.kind != "f":
        raise TypeError(
            f"Image {index} has dtype {image.dtype}: expected uint8, uint16 or "
            "float (other integer types have no known full scale; convert them)."
        )
    if not np.isfinite(image).all():
        raise ValueError(f"Image {index} contains NaN or infinite pixels.")
    with np.errstate(over="raise"):
        try:
            return image.astype(np.float32)
        except FloatingPointError:
            raise ValueError(
                f"Image {index} has pixels too large for float32."
            ) from None


def _load(item, index, channel_order):
    """Return image ``index`` of ``X`` as a float32 array and its channel order."""
    if isinstance(item, (str, os.PathLike)):
        return _to_float(read_image(item), index), "bgr"
    if isinstance(item, (bytes, bytearray)):
        raise TypeError(f"Image {index} is bytes: pass a str or pathlib.Path.")
    image = np.asarray(item)
    if image.dtype == object:
        raise TypeError(
            f"Image {index} is not an image array or path: {type(item).__name__}."
        )
    return _to_float(image, index), channel_order


def _patch_normalize(images, patch_size):
    """Shift each patch of each image to zero mean and unit std (flat -> 0).

    ``images`` has shape (n, height, width, channels); the last patches of a
    row or column are smaller when ``patch_size`` does not divide the size.
    """
    n, height, width, channels = images.shape
    rows = np.arange(0, height, patch_size)
    cols = np.arange(0, width, patch_size)
    row_len = np.diff(np.append(rows, height))
    col_len = np.diff(np.append(cols, width))
    counts = (row_len[:, None] * col_len[None, :])[None, :, :, None]

    def patch_mean(values):
        sums = np.add.reduceat(np.add.reduceat(values, rows, axis=1), cols, axis=2)
        return sums / counts

    def expand(per_patch):
        return np.repeat(np.repeat(per_patch, row_len, axis=1), col_len, axis=2)

    mean = patch_mean(images)
    centred = images - expand(mean)
    std = np.sqrt(patch_mean(centred**2))
    flat = std <= _FLAT_RTOL * (np.abs(mean) + std)
    scale = np.where(flat, 0.0, 1.0 / np.where(flat, 1.0, std))
    return centred * expand(scale)


class ImagePreprocessor(TransformerMixin, BaseEstimator):
    """Turn images or image paths into flat rows of resized, scaled pixels.

    Each image is converted to grey (or kept in RGB), resized to ``size`` by
    OpenCV, scaled to [0, 1], optionally patch-normalised, and flattened
    row by row. This is the input that DrosoNet and FlyNet expect: the paper
    uses grey 64 x 32 images (2048 pixels).

    Parameters
    ----------
    size : tuple of (int, int), default=(64, 32)
        Output ``(width, height)`` in pixels, in OpenCV's order: ``(64, 32)``
        means 64 pixels wide and 32 high, 2048 pixels per grey row.

    grayscale : bool, default=True
        Convert colour images to grey (``cv2.cvtColor``, ITU-R BT.601
        weights). If False, rows hold ``width * height * 3`` values, RGB
        interleaved per pixel; grey images are then replicated to 3 channels.

    patch_normalization : int or None, default=8
        Side ``P`` of the square patches for SeqSLAM-style patch
        normalisation. The resized image is cut into non-overlapping ``P x P``
        patches from the top-left corner; each patch (each channel of it) is
        shifted to zero mean and divided by its standard deviation. Where ``P``
        does not divide the width or height, the last patches of a row or
        column are smaller and are normalised on their own. A flat patch
        becomes zeros. ``P`` at least the image size normalises the whole
        image. None keeps the scaled pixels.

        The default, 8, differs from the design draft's ``None`` because it
        measured better: on Nordland summer -> winter (places 1000-1999,
        tolerance 1) a 64-member ensemble reaches recall@1 0.209 and PR-AUC
        0.600 with 8x8 patches against 0.147 and 0.351 on raw pixels (see the
        user guide, "Image preprocessing").

    interpolation : {"area", "linear", "nearest", "cubic"}, default="area"
        OpenCV interpolation of the resize: ``cv2.INTER_AREA`` (the paper's
        choice, best for shrinking), ``INTER_LINEAR``, ``INTER_NEAREST`` or
        ``INTER_CUBIC``.

    dtype : {np.float32, np.float64}, default=np.float32
        Type of the output rows. The work is done in float32 either way.

    channel_order : {"rgb", "bgr"}, default="rgb"
        Channel order of colour images given as arrays (a 4th channel is
        alpha and is dropped). Images given as paths are read by OpenCV and
        are always handled as BGR, whatever this parameter says; use "bgr"
        for arrays you read with ``cv2.imread`` yourself.

    Attributes
    ----------
    n_features_out_ : int
        Length of each output row: ``width * height`` (times 3 in colour).

    See Also
    --------
    skdroso.datasets.load_traversal : Read a folder of images in route order.

    Notes
    -----
    ``X`` is a sequence (list, tuple, 1-D object array) whose items are image
    arrays or file paths (``str`` or ``pathlib.Path``), of any sizes, mixed
    freely; or a stacked array, 3-D ``(n_images, height, width)`` (grey) or
    4-D ``(n_images, height, width, channels)``. A 3-D array is read as a
    stack of grey images, never as one colour image; one whose last axis is 3
    or 4 long is refused, because one colour frame ``(height, width, 3)``
    has that shape too: pass a single frame in a list, ``[frame]``, or as
    ``frame[np.newaxis]``. A 2-D array is refused: it could be one image or
    rows already flattened, so the choice is left to the user.

    Image arrays are 2-D (grey) or 3-D with 1, 3 or 4 channels. Pixel values
    are scaled by type: ``uint8`` is divided by 255 and ``uint16`` by 65535;
    float images are kept as they are (expected in [0, 1], not checked) but
    must be finite. Other integer types are refused because their full scale
    is unknown. No image is skipped: every problem raises an error that names
    the image (its index, or its file).

    The transformer learns nothing: ``fit`` only validates the parameters.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso.preprocessing import ImagePreprocessor
    >>> rng = np.random.default_rng(0)
    >>> images = [rng.integers(0, 256, (120, 160, 3), dtype=np.uint8),
    ...           rng.integers(0, 256, (48, 96), dtype=np.uint8)]
    >>> rows = ImagePreprocessor().fit_transform(images)
    >>> rows.shape, rows.dtype
    ((2, 2048), dtype('float32'))
    >>> rows = ImagePreprocessor(size=(8, 4), patch_normalization=4).fit_transform(images)
    >>> patch = rows[0].reshape(4, 8)[:, :4]  # the top-left 4 x 4 patch
    >>> bool(np.isclose(patch.mean(), 0, atol=1e-6)), bool(np.isclose(patch.std(), 1))
    (True, True)
    """

    _parameter_constraints: dict = {
        "size": [tuple, list],
        "grayscale": ["boolean"],
        "patch_normalization": [None, Interval(Integral, 2, None, closed="left")],
        "interpolation": [StrOptions(set(INTERPOLATIONS))],
        "dtype": [Options(type, {np.float32, np.float64})],
        "channel_order": [StrOptions({"rgb", "bgr"})],
    }

    def __init__(
        self,
        size=(64, 32),
        grayscale=True,
        patch_normalization=8,
        interpolation="area",
        dtype=np.float32,
        channel_order="rgb",
    ):
        self.size = size
        self.grayscale = grayscale
        self.patch_normalization = patch_normalization
        self.interpolation = interpolation
        self.dtype = dtype
        self.channel_order = channel_order

    def _output_size(self):
        size = tuple(self.size)
        if len(size) != 2 or not all(
            isinstance(s, Integral) and not isinstance(s, bool) and s > 0
            for s in size
        ):
            raise InvalidParameterError(
                "The 'size' parameter of ImagePreprocessor must be a pair "
                f"(width, height) of positive ints. Got {self.size!r} instead."
            )
        return int(size[0]), int(size[1])

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, X=None, y=None):
        """Validate the parameters; no image is read.

        Parameters
        ----------
        X : sequence of images or paths, or None
            Ignored: the transformer learns nothing from the images.

        y : None
            Ignored.

        Returns
        -------
        self : ImagePreprocessor
            The fitted transformer.
        """
        width, height = self._output_size()
        self.n_features_out_ = width * height * (1 if self.grayscale else 3)
        return self

    def transform(self, X):
        """Convert images to rows of pixels.

        Parameters
        ----------
        X : sequence of images or paths, or array of shape (n, H, W[, C])
            The images; see the class Notes for what is accepted.

        Returns
        -------
        rows : ndarray of shape (n_images, `n_features_out_`)
            One row per image, in ``dtype``.

        Notes
        -----
        The transformer learns nothing, so ``fit`` is optional (scikit-learn's
        ``requires_fit=False`` tag): without it, ``transform`` validates the
        parameters itself.
        """
        if "n_features_out_" not in vars(self):
            self._validate_params()  # fit's validation, once per unfitted call
        width, height = self._output_size()
        channels = 1 if self.grayscale else 3
        interpolation = INTERPOLATIONS[self.interpolation]
        images = _as_image_list(X)
        out = np.empty((len(images), height, width, channels), dtype=np.float32)
        for index, item in enumerate(images):
            image, order = _load(item, index, self.channel_order)
            n_in = 1 if image.ndim == 2 else image.shape[2]
            code = (_TO_GREY if self.grayscale else _TO_RGB).get((n_in, order))
            if code is not None:
                image = cv2.cvtColor(np.ascontiguousarray(image), code)
            resized = cv2.resize(image, (width, height), interpolation=interpolation)
            out[index] = resized.reshape(height, width, channels)
        if self.patch_normalization is not None:
            out = _patch_normalize(out.astype(np.float64), self.patch_normalization)
        return out.reshape(len(images), -1).astype(self.dtype, copy=False)

    def get_feature_names_out(self, input_features=None):
        """Names of the output pixels, row-major: ``pixel_r{row}_c{col}[_{r,g,b}]``.

        Parameters
        ----------
        input_features : None
            Must be None: images have no input feature names.

        Returns
        -------
        feature_names_out : ndarray of str objects
            One name per output column.
        """
        if input_features is not None:
            raise ValueError(
                "ImagePreprocessor takes images, which have no input feature "
                "names: input_features must be None."
            )
        width, height = self._output_size()
        rows, cols = np.divmod(np.arange(width * height), width)
        names = [f"pixel_r{r}_c{c}" for r, c in zip(rows, cols)]
        if not self.grayscale:
            names = [f"{name}_{ch}" for name in names for ch in "rgb"]
        return np.asarray(names, dtype=object)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.two_d_array = False
        tags.input_tags.three_d_array = True
        tags.input_tags.string = True
        tags.no_validation = True
        tags.requires_fit = False  # stateless: transform works without fit
        tags.transformer_tags.preserves_dtype = []
        return tags
