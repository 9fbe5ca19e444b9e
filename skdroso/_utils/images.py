"""Image files and pixels with OpenCV, for the preprocessing, the loaders and the export."""

from pathlib import Path

import cv2
import numpy as np

#: File endings read as images (lower case), in folders and as single files.
IMAGE_EXTENSIONS = (".bmp", ".jpeg", ".jpg", ".pgm", ".png", ".ppm", ".tif", ".tiff")

#: The ``interpolation`` names of the resize and their OpenCV codes.
INTERPOLATIONS = {
    "area": cv2.INTER_AREA,
    "linear": cv2.INTER_LINEAR,
    "nearest": cv2.INTER_NEAREST,
    "cubic": cv2.INTER_CUBIC,
}

#: Pixel value of full brightness of each integer dtype: integers scale to [0, 1].
FULL_SCALES = {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}


def read_image(path):
    """Read an image file as OpenCV stores it (BGR or BGRA, any bit depth).

    ``np.fromfile`` + ``cv2.imdecode`` instead of ``cv2.imread`` tells a
    missing file from an undecodable one and reads non-ASCII paths everywhere.

    Parameters
    ----------
    path : str or path-like
        The image file.

    Returns
    -------
    image : ndarray of shape (height, width) or (height, width, channels)
        The pixels as decoded, channels in OpenCV's BGR(A) order.

    Raises
    ------
    FileNotFoundError
        Where ``path`` is not a file.
    OSError
        Where the file cannot be read.
    ValueError
        Where OpenCV cannot decode it.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"Image file not found or not a file: '{path}'.")
    try:
        buffer = np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise OSError(f"Image file cannot be read: '{path}' ({exc}).") from exc
    image = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED) if buffer.size else None
    if image is None:
        raise ValueError(f"Image file cannot be decoded by OpenCV: '{path}'.")
    return image


def bgr_to_rgb(image):
    """An image read by OpenCV (BGR or BGRA) in RGB(A) channel order; grey stays grey.

    Parameters
    ----------
    image : ndarray of shape (height, width) or (height, width, 3 or 4)

    Returns
    -------
    image : ndarray of the same shape
    """
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    if image.ndim == 3 and image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2RGBA)
    return image


def parallax_share(height, horizon):
    """Share of a sideways camera shift each image row sees: 0 to 1, shape (height,).

    The parallax of a ground plane: rows at and above the horizon (row
    ``horizon * (height - 1)``, ``horizon`` a fraction of the height from the
    top) are far away and do not move; below it the share grows linearly to
    1 at the bottom row, the ground beside the camera. ``horizon=None`` is a
    uniform shift: 1 for every row.

    Examples
    --------
    >>> from skdroso._utils.images import parallax_share
    >>> parallax_share(4, 1 / 3).round(2).tolist()
    [0.0, 0.0, 0.5, 1.0]
    """
    if horizon is None:
        return np.ones(height)
    top = horizon * (height - 1)
    rows = np.arange(height, dtype=np.float64)
    return np.clip((rows - top) / max(height - 1 - top, 1e-9), 0, 1)
