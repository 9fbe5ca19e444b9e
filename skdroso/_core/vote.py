"""The range-limited vote of the paper (section "Voting Mechanism").

For members ``d = 1..n`` with softmax scores ``s^d`` over the places::

    p^d = argmax(s^d)
    l^d = max(0, p^d - r),  u^d = min(n_places - 1, p^d + r)
    v^d_i = s^d_i if l^d <= i <= u^d else 0
    f = sum_d v^d,          m = argmax(f)

Places are positions in ``classes_``, so the window is a range of neighbouring
places along the route. This module knows nothing of estimators. The paper's
vote itself, :func:`range_vote`, and its multi-candidate generalisation,
:func:`candidate_vote` (with :func:`candidate_weights` and
:func:`top_candidates`), are kernels (:mod:`skdroso._core.kernels`, numpy
reference and compiled loop side by side), named here too; this module adds
the window's resolution, the memory a vote holds and the regions'
standardised sum.
"""

from numbers import Integral

import numpy as np

from .kernels import _MEMBER_BLOCK, candidate_vote, candidate_weights, range_vote, top_candidates

__all__ = ["candidate_vote", "candidate_vote_bytes", "candidate_weights", "range_vote",
           "resolve_vote_range", "standardised_sum", "top_candidates"]


def resolve_vote_range(vote_range, n_places):
    """The window half-width ``r`` in places.

    Parameters
    ----------
    vote_range : int, float or None
        An int is a number of places; a float in (0, 1] is that fraction of
        ``n_places``, rounded down; ``None`` is an unbounded soft vote.
    n_places : int
        Number of places (classes).

    Returns
    -------
    r : int
        Half-width of the window, at most ``n_places``.

    Examples
    --------
    >>> from skdroso._core.vote import resolve_vote_range
    >>> resolve_vote_range(0.5, 1000), resolve_vote_range(3, 1000)
    (500, 3)
    >>> resolve_vote_range(None, 1000), resolve_vote_range(0.001, 100)
    (1000, 0)
    """
    if vote_range is None:
        return int(n_places)
    if isinstance(vote_range, Integral):
        return int(min(vote_range, n_places))
    return int(np.floor(vote_range * n_places))


def candidate_vote_bytes(n_members, n_places, n_candidates=1, itemsize=4):
    """Bytes per query that :func:`candidate_vote` holds, its input scores included.

    The scores (``n_members * n_places`` values), the vote ``f``, and the
    temporaries of one block of members: the range vote's window masks, or
    for several candidates the masked copy of the block's scores, its
    coverage and two boolean masks. Callers size their chunks of queries
    with it (:func:`skdroso._base.chunk_slices`).

    Parameters
    ----------
    n_members, n_places : int
    n_candidates : int, default=1
    itemsize : int, default=4
        Bytes per score (4 for float32).

    Returns
    -------
    n_bytes : int

    Examples
    --------
    >>> from skdroso._core.vote import candidate_vote_bytes
    >>> candidate_vote_bytes(64, 1000), candidate_vote_bytes(64, 1000, 3)
    (300000, 340000)
    """
    block = min(_MEMBER_BLOCK, n_members) * n_places
    temporaries = block * (1 + itemsize)  # the numpy range vote's masks
    if min(n_candidates, n_places) > 1:
        temporaries = max(temporaries, block * (2 * itemsize + 2))
    return itemsize * (n_members + 1) * n_places + temporaries


def standardised_sum(votes, weights=None):
    """Sum of several votes, each standardised over the places, shifted to start at 0.

    Every vote ``f^g`` (a region's, say) becomes ``z^g = (f^g - mean(f^g)) /
    std(f^g)`` over the places of each query (0 where ``f^g`` is flat), so
    that a vote counts by how far its places stand out, not by its scale; the
    sum ``z = sum_g z^g`` is returned less its minimum over the places, so it
    is non-negative with the same argmax. A query whose every vote is flat
    gets ones: no place is preferred. Each query uses its own votes only.
    With ``weights``, the sum is ``z = sum_g w_g z^g`` (in float64, vote by
    vote in order); ``None`` adds the standardised votes as they are.

    Parameters
    ----------
    votes : list of ndarray of shape (n_queries, n_places)

    weights : sequence of float or None, default=None
        One weight per vote, multiplying its standardised vote; the caller
        checks them (see ``RegionDrosoEnsemble(region_weights=...)``).

    Returns
    -------
    f : ndarray of shape (n_queries, n_places), float32

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.vote import standardised_sum
    >>> standardised_sum([np.array([[1.0, 2.0, 3.0]]), np.array([[0.0, 0.0, 10.0]])])
    array([[0.       , 1.2247449, 4.5708103]], dtype=float32)
    """
    total = np.zeros(votes[0].shape, dtype=np.float64)
    for g, f in enumerate(votes):
        f = f.astype(np.float64)
        mean = f.mean(axis=1, keepdims=True)
        std = f.std(axis=1, keepdims=True)
        z = np.divide(f - mean, std, out=np.zeros_like(f), where=std > 0)
        total += z if weights is None else float(weights[g]) * z
    total -= total.min(axis=1, keepdims=True)
    total[~total.any(axis=1)] = 1.0
    return total.astype(np.float32)
