"""Fly-inspired visual place recognition for scikit-learn."""

from ._classifier import DrosoNetClassifier, FlyNetClassifier
from ._version import __version__

__all__ = ["DrosoNetClassifier", "FlyNetClassifier", "__version__"]
