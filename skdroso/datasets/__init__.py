"""Traversals to learn and test on: folders of images and a synthetic route."""

from ._synthetic import condition_presets, make_traversals
from ._traversal import load_traversal, load_traversal_pair

__all__ = ["condition_presets", "load_traversal", "load_traversal_pair", "make_traversals"]
