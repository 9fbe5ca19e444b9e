"""The range-limited vote of the paper (section "Voting Mechanism").

For members ``d = 1..n`` with softmax scores ``s^d`` over the places::

    p^d = argmax(s^d)
    l^d = max(0, p^d - r),  u^d = min(n_places - 1, p^d + r)
    v^d_i = s^d_i if l^d <= i <= u^d else 0
    f = sum_d v^d,          m = argmax(f)

Places are positions in ``classes_``, so the window is a range of neighbouring
places along the route. This module knows nothing of estimators. The paper's
vote itself, :func:`range_vote`, is a kernel (:mod:`skdroso._core.kernels`,
numpy reference and compiled loop side by side); this module builds the
multi-candidate vote on it.
"""

from numbers import Integral

import numpy as np

from .kernels import range_vote

__all__ = ["candidate_vote", "candidate_weights", "range_vote", "resolve_vote_range",
           "top_candidates"]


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


def candidate_weights(n_candidates):
    """Weights ``w_j = 1 / j`` of a member's ``j``-th best place, ``j = 1..n``.

    Parameters
    ----------
    n_candidates : int
        Number of places each member votes for.

    Returns
    -------
    w : ndarray of shape (n_candidates,), float64

    Examples
    --------
    >>> from skdroso._core.vote import candidate_weights
    >>> candidate_weights(3).tolist()
    [1.0, 0.5, 0.3333333333333333]
    """
    return 1.0 / np.arange(1, n_candidates + 1)


def top_candidates(scores, n_candidates):
    """Each member's ``n_candidates`` best places, best first, lowest index on ties.

    Parameters
    ----------
    scores : ndarray of shape (n_members, n_queries, n_places)
    n_candidates : int
        At most ``n_places``.

    Returns
    -------
    places : ndarray of shape (n_members, n_queries, n_candidates), intp
        ``places[..., 0]`` is ``argmax`` of the scores.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.vote import top_candidates
    >>> top_candidates(np.array([[[0.2, 0.5, 0.2, 0.1]]]), 3).tolist()
    [[[1, 0, 2]]]
    """
    best = np.argmax(scores, axis=2)[..., None]
    if n_candidates == 1:
        return best
    # n passes of argmax, each best place masked out for the next: argmax takes
    # the first of tied places, so ties go to the lower place (no full sort)
    places = np.empty(scores.shape[:2] + (n_candidates,), dtype=np.intp)
    places[..., :1] = best
    rest = scores.copy()  # scores are probabilities: -inf lies below every one
    for j in range(1, n_candidates):
        np.put_along_axis(rest, places[..., j - 1 : j], -np.inf, axis=2)
        places[..., j : j + 1] = np.argmax(rest, axis=2)[..., None]
    return places


def _coverage(lower, upper, weights, n_places):
    """``c_i = sum_j w_j [lower_j <= i < upper_j]``, the weights added in order ``j``."""
    place = np.arange(n_places)
    shape = lower.shape[:2] + (n_places,)
    coverage = np.zeros(shape, dtype=weights.dtype)
    inside = np.empty(shape, dtype=bool)
    above = np.empty(shape, dtype=bool)
    for j in range(lower.shape[2]):
        np.less(place, upper[..., j, None], out=inside)
        np.greater_equal(place, lower[..., j, None], out=above)
        inside &= above
        np.add(coverage, weights[j], out=coverage, where=inside)
    return coverage


def candidate_vote(scores, r, n_candidates=1):
    """The range vote generalised to each member's ``n_candidates`` best places.

    Member ``d``'s ``j``-th best place ``p^d_j`` (``j = 1..n``, lowest index
    on ties) opens its own window ``W^d_j = [p^d_j - r, p^d_j + r]`` (clipped
    to the route) with weight ``w_j = 1 / j``::

        c^d_i = sum_j w_j [i in W^d_j]      (coverage of place i)
        v^d_i = c^d_i s^d_i,                f = sum_d v^d

    that is, ``f`` is the weighted sum of ``n`` range votes, the ``j``-th
    centred on every member's ``j``-th best place. With ``n = 1`` it is the
    paper's vote, computed by :func:`range_vote` (the same bits). Properties:
    ``f`` is at least the paper's vote and at most ``(w_1 + ... + w_n)`` times
    the unbounded soft vote, place by place; a place near several of a
    member's candidates collects that member's score once per window, so
    agreement between a member's candidates counts.

    Parameters
    ----------
    scores : ndarray of shape (n_members, n_queries, n_places)
        Softmax scores ``s^d``.
    r : int
        Window half-width in places.
    n_candidates : int, default=1
        Places each member votes for; more than ``n_places`` means all.

    Returns
    -------
    f : ndarray of shape (n_queries, n_places), in the dtype of ``scores``

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.vote import candidate_vote
    >>> scores = np.array([[[0.1, 0.6, 0.2, 0.1]],
    ...                    [[0.0, 0.1, 0.1, 0.8]]])
    >>> candidate_vote(scores, r=0, n_candidates=1)
    array([[0. , 0.6, 0. , 0.8]])
    >>> candidate_vote(scores, r=0, n_candidates=2)
    array([[0.  , 0.65, 0.1 , 0.8 ]])
    """
    n_members, n_queries, n_places = scores.shape
    n_candidates = min(int(n_candidates), n_places)
    if n_candidates <= 1 or n_places == 0:
        return range_vote(scores, r)
    places = top_candidates(scores, n_candidates)
    weights = candidate_weights(n_candidates).astype(scores.dtype)
    # the first candidates' windows are the paper's vote (w_1 = 1): the compiled
    # range vote adds them; the others' coverage is added place by place, the
    # members in order, so a query's f never depends on the rest of the batch
    lower = np.maximum(places[..., 1:] - r, 0)
    upper = np.minimum(places[..., 1:] + r, n_places - 1) + 1
    coverage = _coverage(lower, upper, weights[1:], n_places)
    coverage *= scores
    f = range_vote(scores, r)
    f += np.add.reduce(coverage, axis=0)
    return f
