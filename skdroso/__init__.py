"""Fly-inspired visual place recognition for scikit-learn."""

from ._classifier import DrosoNetClassifier, FlyNetClassifier
from ._ensemble import VotingDrosoEnsemble
from ._version import __version__

__all__ = [
    "DrosoNetClassifier",
    "FlyNetClassifier",
    "VotingDrosoEnsemble",
    "__version__",
]
