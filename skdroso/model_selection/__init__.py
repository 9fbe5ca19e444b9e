"""Model selection over a reference and a query traversal of the same route."""

from ._split import TraversalSplit, refit_on_reference

__all__ = ["TraversalSplit", "refit_on_reference"]
