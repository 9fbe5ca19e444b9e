"""Precision-recall of single-best-match place recognition with a frame tolerance."""

import warnings
from numbers import Integral

import numpy as np
from sklearn.exceptions import UndefinedMetricWarning
from sklearn.metrics import auc
from sklearn.utils._param_validation import Interval, StrOptions, validate_params

from .._base import chunk_slices
from .._utils.docstrings import fill_doc

_RECALL_CONVENTIONS = ("matches", "queries")
_TOLERANCE = Interval(Integral, 0, None, closed="left")

# Shared by the three public functions; validate_params checks the scalars, the
# helpers below check the content of the arrays.
_CONSTRAINTS = {
    "y_true": ["array-like"],
    "y_pred": ["array-like"],
    "y_score": ["array-like"],
    "tolerance": [_TOLERANCE],
    "recall": [StrOptions(set(_RECALL_CONVENTIONS))],
}

# Parameter entries written once; a docstring line "{name}" is replaced by one
# and "default={default}" by the signature's default (skdroso._utils.docstrings).
_metric_doc = fill_doc.extend(
    y_true="""\
        y_true : array-like of shape (n_queries,)
            True place of each query, as an integer index along the route
            (integer-valued floats are accepted).""",
    y_pred="""\
        y_pred : array-like of shape (n_queries,)
            Predicted place of each query, in the same index units.""",
    y_score="""\
        y_score : array-like of shape (n_queries,)
            Confidence of each prediction: its best score, e.g. the maximum of the
            row of ``decision_function`` (see :func:`predict_with_confidence`).
            Must be finite.""",
    tolerance="""\
        tolerance : int, default={default}
            Largest place-index distance that still counts as correct. The paper's
            "within 3 frames" is ``tolerance=1``, "within 5 frames" is 2. The
            default 0 (exact place) is the strictest figure and never flatters a
            model; the tolerance belongs to the data set, so pass it: the loaders
            store it as ``data.tolerance``.""",
    recall="""\
        recall : {"matches", "queries"}, default={default}
            Recall convention, see :func:`sequential_precision_recall_curve`.""",
)


def _as_1d(name, values):
    try:
        array = np.asarray(values)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{name} must be a 1-D array-like of numbers; it could not be converted "
            f"to an array: {exc}"
        ) from exc
    if array.ndim != 1:
        raise ValueError(
            f"{name} must be 1-D (one entry per query); got an array of shape "
            f"{array.shape}. Pass a flat sequence, e.g. np.ravel({name})."
        )
    if array.size == 0:
        raise ValueError(f"{name} is empty; pass at least one query.")
    return array


def _check_places(name, values):
    """Place indices as int64; integer-valued floats are accepted."""
    array = _as_1d(name, values)
    kind = array.dtype.kind
    if kind == "u" and array.max() > np.iinfo(np.int64).max:
        raise ValueError(f"{name} holds place indices too large for int64.")
    if kind == "f":
        if not np.all(np.isfinite(array)):
            raise ValueError(f"{name} must hold place indices; it contains NaN or inf.")
        if np.any(array != np.round(array)) or np.any(np.abs(array) >= 2.0**63):
            raise ValueError(
                f"{name} must hold integer place indices (frame numbers); it contains "
                "floats with a fractional part or out of the int64 range."
            )
    elif kind not in "iu":
        raise ValueError(
            f"{name} must hold integer place indices (frame numbers); got dtype "
            f"{array.dtype}. Booleans and strings are not places: map them to "
            "their position along the route first."
        )
    return array.astype(np.int64)


def _check_scores(name, values):
    array = _as_1d(name, values)
    if array.dtype.kind not in "biuf":
        raise ValueError(f"{name} must hold real numbers; got dtype {array.dtype}.")
    with np.errstate(over="ignore"):
        array = array.astype(np.float64)
    if not np.all(np.isfinite(array)):
        raise ValueError(
            f"{name} contains NaN or inf; every prediction needs a finite confidence."
        )
    return array


def _check_tolerance(tolerance):
    # validate_params takes True for the integer 1; a flag is never a frame count.
    if isinstance(tolerance, (bool, np.bool_)):
        raise ValueError(
            f"tolerance must be a non-negative int (in places); got {tolerance!r}."
        )
    return int(tolerance)


def _correct_predictions(y_true, y_pred, tolerance):
    """Validate the places and return the boolean mask ``|y_pred - y_true| <= tol``."""
    y_true = _check_places("y_true", y_true)
    y_pred = _check_places("y_pred", y_pred)
    tolerance = _check_tolerance(tolerance)
    if y_true.shape != y_pred.shape:
        raise ValueError(
            "y_true and y_pred must have the same length (one entry per query); got "
            f"{y_true.shape[0]} and {y_pred.shape[0]}."
        )
    return _within(y_true, y_pred, tolerance)


def _within(y_true, y_pred, tolerance):
    """``|y_pred - y_true| <= tolerance`` for int64 arrays that broadcast."""
    # Distances through uint64 wrap-around: exact for any pair of int64 places,
    # where int64 subtraction could overflow.
    true_u, pred_u = y_true.astype(np.uint64), y_pred.astype(np.uint64)
    distance = np.where(y_pred >= y_true, pred_u - true_u, true_u - pred_u)
    return distance <= np.uint64(min(tolerance, np.iinfo(np.uint64).max))


def _correct_and_confidence(y_true, y_pred, y_score, tolerance):
    correct = _correct_predictions(y_true, y_pred, tolerance)
    confidence = _check_scores("y_score", y_score)
    if confidence.shape != correct.shape:
        raise ValueError(
            "y_score must have one confidence per query, as y_true and y_pred; got "
            f"{confidence.shape[0]} scores for {correct.shape[0]} queries."
        )
    return correct, confidence


@validate_params(_CONSTRAINTS, prefer_skip_nested_validation=True)
@_metric_doc
def sequential_precision_recall_curve(
    y_true, y_pred, y_score, *, tolerance=0, recall="matches"
):
    """Precision-recall curve of single-best-match place recognition.

    Each query has one predicted place and a confidence. It is *correct* when
    ``abs(y_pred - y_true) <= tolerance``. A threshold sweeps the distinct
    confidences; the queries whose confidence reaches it are *accepted*.
    Equal confidences are accepted together.

    Parameters
    ----------
    {y_true}

    {y_pred}

    {y_score}

    {tolerance}

    recall : {"matches", "queries"}, default={default}
        Denominator of recall.

        - ``"matches"`` (VPR-Bench and the DrosoNet paper): correct accepted
          over all correct predictions. The curve is then exactly
          ``sklearn.metrics.precision_recall_curve(correct, y_score)``, and its
          recall always reaches 1.
        - ``"queries"`` (VPR tutorial): correct accepted over the number of
          queries. Its largest recall is :func:`recall_at_1`.

    Returns
    -------
    precision : ndarray of shape (n_thresholds + 1,)
        ``precision[i]`` is correct accepted over accepted at ``thresholds[i]``.
        The last element is 1, with no query accepted.

    recall : ndarray of shape (n_thresholds + 1,)
        ``recall[i]`` at ``thresholds[i]``, non-increasing. The last element
        is 0.

    thresholds : ndarray of shape (n_thresholds,)
        The distinct values of ``y_score``, increasing. As in
        :func:`sklearn.metrics.precision_recall_curve`, no intermediate point
        is dropped.

    Warns
    -----
    UndefinedMetricWarning
        With ``recall="matches"`` when no prediction is correct: recall is
        0 / 0. It is then set to 0 at every threshold (precision is 0 too),
        so the area under the curve is 0, where scikit-learn would set recall
        to 1 and give an area of 0.5.

    See Also
    --------
    sequential_pr_auc : Area under this curve.
    recall_at_1 : Share of correct queries.
    SequentialPRDisplay : Plot of this curve.

    Examples
    --------
    >>> from skdroso.metrics import sequential_precision_recall_curve
    >>> y_true = [0, 1, 2, 3]
    >>> y_pred = [0, 2, 0, 3]
    >>> y_score = [0.9, 0.8, 0.3, 0.8]
    >>> precision, recall, thresholds = sequential_precision_recall_curve(
    ...     y_true, y_pred, y_score, tolerance=1)
    >>> precision
    array([0.75, 1.  , 1.  , 1.  ])
    >>> recall
    array([1.        , 1.        , 0.33333333, 0.        ])
    >>> thresholds
    array([0.3, 0.8, 0.9])
    >>> sequential_precision_recall_curve(
    ...     y_true, y_pred, y_score, tolerance=1, recall="queries")[1]
    array([0.75, 0.75, 0.25, 0.  ])
    """
    correct, confidence = _correct_and_confidence(y_true, y_pred, y_score, tolerance)
    order = np.argsort(confidence, kind="mergesort")[::-1]
    confidence, correct = confidence[order], correct[order]
    # Last position of each run of equal confidences: ties enter together.
    last = np.r_[np.flatnonzero(np.diff(confidence)), confidence.size - 1]
    correct_accepted = np.cumsum(correct)[last]
    precision = correct_accepted / (last + 1)
    denominator = correct_accepted[-1] if recall == "matches" else confidence.size
    if denominator == 0:
        warnings.warn(
            "No prediction is correct within the tolerance, so recall over correct "
            "matches is undefined; it is set to 0 and the area under the curve is 0.",
            UndefinedMetricWarning,
            stacklevel=2,
        )
        recall_values = np.zeros_like(precision)
    else:
        recall_values = correct_accepted / denominator
    return (
        np.r_[precision[::-1], 1.0],
        np.r_[recall_values[::-1], 0.0],
        confidence[last][::-1],
    )


@validate_params(_CONSTRAINTS, prefer_skip_nested_validation=True)
@_metric_doc
def sequential_pr_auc(y_true, y_pred, y_score, *, tolerance=0, recall="matches"):
    """Area under the sequential precision-recall curve.

    Computed as ``sklearn.metrics.auc(recall, precision)`` (trapezoids) over
    :func:`sequential_precision_recall_curve`. With ``recall="matches"`` it
    equals ``auc`` over ``sklearn.metrics.precision_recall_curve(correct,
    y_score)``, the number VPR-Bench and the DrosoNet paper report.

    Parameters
    ----------
    {y_true}

    {y_pred}

    {y_score}

    {tolerance}

    recall : {"matches", "queries"}, default={default}
        Recall convention, see :func:`sequential_precision_recall_curve`.
        With ``"queries"`` the curve ends at recall :func:`recall_at_1`, so
        the area is at most recall@1: it rewards both a high share of correct
        queries and confidences that rank them first.

    Returns
    -------
    pr_auc : float
        Area in [0, 1]; 0 when no prediction is correct.

    Notes
    -----
    The curve ends at (recall 0, precision 1), as scikit-learn's does. With
    ``"matches"`` a model whose confidences are all equal therefore scores
    ``(1 + precision) / 2``, however low its precision: compare it with
    :func:`recall_at_1`, or use ``"queries"``.

    Examples
    --------
    >>> from skdroso.metrics import sequential_pr_auc
    >>> y_true, y_pred, y_score = [0, 1, 2, 3], [0, 2, 0, 3], [0.9, 0.8, 0.3, 0.8]
    >>> round(sequential_pr_auc(y_true, y_pred, y_score), 4)
    0.9167
    >>> round(sequential_pr_auc(y_true, y_pred, y_score, recall="queries"), 4)
    0.4583
    >>> sequential_pr_auc(y_true, y_pred, y_score, tolerance=1)
    1.0
    """
    precision, recall_values, _ = sequential_precision_recall_curve(
        y_true, y_pred, y_score, tolerance=tolerance, recall=recall
    )
    return float(auc(recall_values, precision))


@validate_params(
    {key: _CONSTRAINTS[key] for key in ("y_true", "y_pred", "tolerance")},
    prefer_skip_nested_validation=True,
)
@_metric_doc
def recall_at_1(y_true, y_pred, *, tolerance=0):
    """Share of queries whose best match is within ``tolerance`` places.

    Parameters
    ----------
    {y_true}

    {y_pred}

    {tolerance}

    Returns
    -------
    recall : float
        Correct queries over all queries, in [0, 1].

    Examples
    --------
    >>> from skdroso.metrics import recall_at_1
    >>> recall_at_1([0, 1, 2, 3], [0, 2, 0, 3])
    0.5
    >>> recall_at_1([0, 1, 2, 3], [0, 2, 0, 3], tolerance=1)
    0.75
    """
    return float(np.mean(_correct_predictions(y_true, y_pred, tolerance)))


def _check_score_matrix(y_score, n_queries, labels):
    """Scores of shape (n_queries, n_places) and the place index of each column."""
    try:
        scores = np.asarray(y_score)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"y_score must be a 2-D array-like of numbers; it could not be converted "
            f"to an array: {exc}"
        ) from exc
    if scores.ndim != 2:
        raise ValueError(
            "y_score must be 2-D, one row of place scores per query (e.g. "
            f"decision_function(X_query)); got an array of shape {scores.shape}."
        )
    if scores.shape[0] != n_queries:
        raise ValueError(
            f"y_score has {scores.shape[0]} rows for {n_queries} queries in y_true; "
            "pass one row of place scores per query."
        )
    if scores.shape[1] == 0:
        raise ValueError("y_score has no column: it scores no place.")
    if scores.dtype.kind not in "biuf":
        raise ValueError(f"y_score must hold real numbers; got dtype {scores.dtype}.")
    if not np.all(np.isfinite(scores)):
        raise ValueError("y_score contains NaN or inf; every place needs a finite score.")
    if labels is None:
        places = np.arange(scores.shape[1], dtype=np.int64)
    else:
        places = _check_places("labels", labels)
        if places.shape[0] != scores.shape[1]:
            raise ValueError(
                f"labels must give the place of each column of y_score; got "
                f"{places.shape[0]} labels for {scores.shape[1]} columns."
            )
    return scores, places


def _top_k_mask(scores, k):
    """Boolean mask of each row's ``k`` best columns; ties go to the lowest column.

    The same rule as ``argmax`` (and as the estimators' ``predict``), so the
    mask of ``k=1`` is the column of ``argmax``.
    """
    kth = np.partition(scores, scores.shape[1] - k, axis=1)[:, scores.shape[1] - k]
    greater = scores > kth[:, None]
    equal = scores == kth[:, None]
    room = k - greater.sum(axis=1)
    return greater | (equal & (np.cumsum(equal, axis=1) <= room[:, None]))


@validate_params(
    {
        "y_true": ["array-like"],
        "y_score": ["array-like"],
        "k": [Interval(Integral, 1, None, closed="left")],
        "tolerance": [_TOLERANCE],
        "labels": ["array-like", None],
    },
    prefer_skip_nested_validation=True,
)
@_metric_doc
def recall_at_k(y_true, y_score, *, k=1, tolerance=0, labels=None):
    """Share of queries with a correct place among their ``k`` best-scored places.

    The recall@K of retrieval-style VPR papers (NetVLAD and successors; K is
    usually 1, 5, 10 or 20), with their ground-truth radius replaced by the
    frame tolerance: a query counts when any of its ``k`` highest-scored
    places is within ``tolerance`` places of its true place.

    Parameters
    ----------
    {y_true}

    y_score : array-like of shape (n_queries, n_places)
        Score of every place for every query, greater is better, e.g.
        ``decision_function(X_query)`` or ``predict_proba(X_query)``. Equal
        scores are ranked by column, the lowest first, as ``argmax`` and
        ``predict`` rank them. Must be finite.

    k : int, default=1
        Number of best places looked at per query.

    {tolerance}

    labels : array-like of shape (n_places,), default=None
        Place index of each column of ``y_score``, e.g. the model's
        ``classes_``; ``None`` means ``0, 1, ..., n_places - 1``.

    Returns
    -------
    recall : float
        Queries with a correct place in their top ``k``, over all queries,
        in [0, 1]. Non-decreasing in ``k``; with ``k=1`` it is
        :func:`recall_at_1` of ``labels[argmax(y_score, axis=1)]``.

    Warns
    -----
    UndefinedMetricWarning
        When ``k`` is at least the number of places: every place is then
        among the ``k`` best and the figure says nothing about the model.

    See Also
    --------
    recall_at_1 : The same for a single predicted place per query.
    recall_at_100_precision : How much can be accepted with no wrong match.

    Examples
    --------
    >>> from skdroso.metrics import recall_at_k
    >>> y_true = [0, 1, 2]
    >>> y_score = [[0.7, 0.2, 0.1],   # query 0: place 0 first
    ...            [0.1, 0.3, 0.6],   # query 1: place 2, then place 1
    ...            [0.5, 0.4, 0.1]]   # query 2: place 0, then place 1
    >>> recall_at_k(y_true, y_score, k=1)
    0.3333333333333333
    >>> recall_at_k(y_true, y_score, k=2)
    0.6666666666666666
    >>> recall_at_k(y_true, y_score, k=2, tolerance=1)
    1.0
    """
    y_true = _check_places("y_true", y_true)
    scores, places = _check_score_matrix(y_score, y_true.shape[0], labels)
    tolerance = _check_tolerance(tolerance)
    n_places = scores.shape[1]
    if k >= n_places:
        warnings.warn(
            f"k={k} is at least the number of places ({n_places}): every place is "
            "among the k best, so recall@k does not depend on the scores.",
            UndefinedMetricWarning,
            stacklevel=2,
        )
    k = min(int(k), n_places)
    hits = 0
    # blocks of rows keep the temporaries (n_rows x n_places) in working_memory
    for rows in chunk_slices(len(y_true), 8 * n_places):
        # the k best columns of each row, row by row (each row has exactly k)
        best = np.nonzero(_top_k_mask(scores[rows], k))[1].reshape(-1, k)
        hits += int(np.any(_within(y_true[rows, None], places[best], tolerance), axis=1).sum())
    return hits / len(y_true)


@validate_params(_CONSTRAINTS, prefer_skip_nested_validation=True)
@_metric_doc
def recall_at_100_precision(y_true, y_pred, y_score, *, tolerance=0, recall="matches"):
    """Largest recall reached with no wrong match accepted (R@100P).

    VPR-Bench's "recall at 100% precision": accept the queries in decreasing
    order of confidence (equal confidences together, as in
    :func:`sequential_precision_recall_curve`) and stop before the first
    wrong match. It is how much of a route a robot can close loops on with
    no false loop closure. It is the largest recall of the curve's points
    whose precision is 1.

    Parameters
    ----------
    {y_true}

    {y_pred}

    {y_score}

    {tolerance}

    {recall}
        With ``"matches"`` the figure is a share of the correct matches, with
        ``"queries"`` a share of all queries (at most :func:`recall_at_1`).

    Returns
    -------
    recall : float
        In [0, 1]; 0 when the most confident query (or group of equally
        confident queries) holds a wrong match, or when no prediction is
        correct.

    Warns
    -----
    UndefinedMetricWarning
        With ``recall="matches"`` when no prediction is correct (the figure
        is then 0), as :func:`sequential_precision_recall_curve` warns.

    See Also
    --------
    sequential_precision_recall_curve : The curve it reads.
    recall_at_k : Recall among the k best places.

    Examples
    --------
    >>> from skdroso.metrics import recall_at_100_precision
    >>> y_true = [0, 1, 2, 3]
    >>> y_pred = [0, 1, 0, 3]          # query 2 is wrong
    >>> y_score = [0.9, 0.8, 0.5, 0.3]  # and less confident than two correct ones
    >>> recall_at_100_precision(y_true, y_pred, y_score)
    0.6666666666666666
    >>> recall_at_100_precision(y_true, y_pred, y_score, recall="queries")
    0.5
    """
    precision, recall_values, _ = sequential_precision_recall_curve(
        y_true, y_pred, y_score, tolerance=tolerance, recall=recall
    )
    return float(recall_values[precision == 1].max())
