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
