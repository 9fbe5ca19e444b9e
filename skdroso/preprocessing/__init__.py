"""Images and image paths to rows of pixels for the fly classifiers."""

from ._image import ImagePreprocessor

__all__ = ["ImagePreprocessor"]
