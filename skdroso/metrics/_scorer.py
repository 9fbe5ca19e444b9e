"""Scorer for model selection with the sequential PR metrics."""

from numbers import Integral

import numpy as np
from sklearn.utils._param_validation import Interval, StrOptions, validate_params
from sklearn.utils.metadata_routing import (
    MetadataRequest,
    _MetadataRequester,
    _routing_enabled,
    get_routing_for_object,
)

from ._sequential import (
    _RECALL_CONVENTIONS,
    _TOLERANCE,
    _check_tolerance,
    _metric_doc,
    recall_at_1,
    recall_at_100_precision,
    recall_at_k,
    sequential_pr_auc,
)

_METRICS = ("pr_auc", "recall_at_1", "recall_at_k", "recall_at_100_precision")


def _place_scores(estimator, X, **params):
    """Score of every place for every row of ``X``, from one model call.

    ``decision_function`` when the estimator has one (DrosoNet, the voting
    ensemble, linear models), else ``predict_proba``; columns in the order of
    ``estimator.classes_``. A 1-D decision function (two classes, as
    scikit-learn requires) is the margin ``d`` of ``classes_[1]`` over
    ``classes_[0]`` and becomes the columns ``(-d, d)``, which rank the two
    places as a sigmoid's probabilities do. ``params`` (such as the
    ``groups`` of a :class:`~skdroso.sequence.SequenceMatcher`) go to the
    method.

    Returns
    -------
    scores : ndarray of shape (n_samples, n_classes)
    """
    if hasattr(estimator, "decision_function"):
        scores = np.asarray(estimator.decision_function(X, **params))
        if scores.ndim == 1:
            return np.column_stack([-scores, scores])
        return scores
    if hasattr(estimator, "predict_proba"):
        return np.asarray(estimator.predict_proba(X, **params))
    raise TypeError(
        f"{type(estimator).__name__} has neither decision_function nor "
        "predict_proba, so its predictions have no confidence for a "
        "precision-recall curve; use metric='recall_at_1' instead."
    )


def _best_and_confidence(classes, scores):
    """Predicted place (``classes[argmax]``, the lowest index on ties) and its score."""
    best = np.argmax(scores, axis=1)
    return classes[best], scores[np.arange(best.size), best]


def predict_with_confidence(estimator, X, *, return_scores=False, **predict_params):
    """Predicted place and confidence of each query, from one call of the model.

    This defines what a prediction's confidence is in skdroso, so what the
    precision-recall curves threshold (:func:`sequential_precision_recall_curve`,
    :func:`sequential_pr_auc`, :func:`recall_at_100_precision`), what
    :func:`make_sequential_pr_scorer` scores and what
    :class:`SequentialPRDisplay` and the command line draw: the scores of the
    places are ``estimator.decision_function(X)`` where the estimator has one
    (DrosoNet, the voting ensemble, linear models), else
    ``estimator.predict_proba(X)``; the predicted place is ``classes_`` of the
    row's best score (the lowest column on ties, the rule of ``predict`` for
    those models) and the confidence is that best score. With two places and a
    1-D decision function ``d`` (scikit-learn's binary convention), the scores
    are the columns ``(-d, d)``: the place ``classes_[int(d > 0)]`` with
    confidence ``abs(d)``.

    Parameters
    ----------
    estimator : fitted classifier or pipeline
        Has ``classes_`` and ``decision_function`` or ``predict_proba``.

    X : array-like or sequence of images
        The queries, as the estimator takes them.

    return_scores : bool, default=False
        Also return the score of every place, for figures that rank places
        (:func:`recall_at_k`).

    **predict_params : dict
        Passed to the prediction method, such as the ``groups`` (sequences) of
        a :class:`~skdroso.sequence.SequenceMatcher`.

    Returns
    -------
    y_pred : ndarray of shape (n_queries,)
        Predicted place of each query, taken from ``classes_``.

    confidence : ndarray of shape (n_queries,)
        Its score: the maximum of the row.

    scores : ndarray of shape (n_queries, n_classes)
        Only with ``return_scores=True``: the score of every place, columns in
        the order of ``classes_``.

    Raises
    ------
    TypeError
        When the estimator has neither ``decision_function`` nor
        ``predict_proba`` (its predictions have no confidence), or no
        ``classes_`` naming their columns (it is not a classifier).

    See Also
    --------
    make_sequential_pr_scorer : Scores a model from the same call.
    sequential_precision_recall_curve : The curve of these predictions.

    Examples
    --------
    A two-neighbour vote: each query's two nearest places share the score.

    >>> from sklearn.neighbors import KNeighborsClassifier
    >>> from skdroso.metrics import predict_with_confidence
    >>> route = [[0.0], [1.0], [2.0], [3.0]]  # one image (a number) per place
    >>> model = KNeighborsClassifier(n_neighbors=2).fit(route, [0, 1, 2, 3])
    >>> predict_with_confidence(model, [[0.2], [2.5]])
    (array([0, 2]), array([0.5, 0.5]))
    >>> predict_with_confidence(model, [[0.2]], return_scores=True)[2]
    array([[0.5, 0.5, 0. , 0. ]])
    """
    scores = _place_scores(estimator, X, **predict_params)
    classes = getattr(estimator, "classes_", None)
    if classes is None or len(classes) != scores.shape[1]:
        raise TypeError(
            f"{type(estimator).__name__} gives no place for each of its score columns"
            " (classes_ missing or of another length): predict_with_confidence needs a"
            " fitted classifier, whose classes_ name the columns of decision_function"
            " or predict_proba."
        )
    y_pred, confidence = _best_and_confidence(classes, scores)
    if return_scores:
        return y_pred, confidence, scores
    return y_pred, confidence


class _SequentialPRScorer(_MetadataRequester):
    """Callable ``(estimator, X, y, groups=None) -> float``; greater is better.

    ``groups`` goes to the estimator's prediction method: the sequences of a
    :class:`~skdroso.sequence.SequenceMatcher`. Under metadata routing, a
    search passes it once requested with ``set_score_request(groups=...)``.

    By default the scorer does not request ``groups`` (its request is
    ``False``), so that ``cross_validate(model, X, y, groups=g, ...)`` with
    routing enabled gives the groups to the splitter alone, as scikit-learn
    does without routing, whatever the model. It cannot request them only for
    sequence models: a search reads the scorer's request once, before any
    estimator is fitted or scored, and a grid may hold models of both kinds.
    """

    def __init__(self, tolerance, recall, metric, k):
        self.tolerance = tolerance
        self.recall = recall
        self.metric = metric
        self.k = k

    def set_score_request(self, *, groups=None):
        """Request the ``groups`` metadata under metadata routing.

        Parameters
        ----------
        groups : str, True, False or None, default=None
            ``True`` requests ``groups``; a string requests the metadata of
            that name (an alias, e.g. ``"sequences"`` when ``groups`` already
            names the traversals of a splitter) and passes it as ``groups``.

        Returns
        -------
        self : object
            The scorer.
        """
        if not _routing_enabled():
            raise RuntimeError(
                "set_score_request is only available when metadata routing is"
                " enabled: sklearn.set_config(enable_metadata_routing=True)."
            )
        self._metadata_request = MetadataRequest(owner=self)
        self._metadata_request.score.add_request(param="groups", alias=groups)
        return self

    def _get_metadata_request(self):
        if hasattr(self, "_metadata_request"):
            return get_routing_for_object(self._metadata_request)
        requests = MetadataRequest(owner=self)
        # not requested: groups passed to a search go to its splitter only
        requests.score.add_request(param="groups", alias=False)
        return requests

    def __call__(self, estimator, X, y, groups=None):
        params = {} if groups is None else {"groups": groups}
        if self.metric == "recall_at_1":
            return recall_at_1(
                y, estimator.predict(X, **params), tolerance=self.tolerance
            )
        scores = _place_scores(estimator, X, **params)
        if self.metric == "recall_at_k":
            return recall_at_k(
                y, scores, k=self.k, tolerance=self.tolerance, labels=estimator.classes_
            )
        y_pred, confidence = _best_and_confidence(estimator.classes_, scores)
        function = (
            sequential_pr_auc if self.metric == "pr_auc" else recall_at_100_precision
        )
        return function(
            y, y_pred, confidence, tolerance=self.tolerance, recall=self.recall
        )

    def __repr__(self):
        k = f", k={self.k!r}" if self.metric == "recall_at_k" else ""
        return (
            f"make_sequential_pr_scorer(tolerance={self.tolerance!r}, "
            f"recall={self.recall!r}, metric={self.metric!r}{k})"
        )


@validate_params(
    {
        "tolerance": [_TOLERANCE],
        "recall": [StrOptions(set(_RECALL_CONVENTIONS))],
        "metric": [StrOptions(set(_METRICS))],
        "k": [Interval(Integral, 1, None, closed="left")],
    },
    prefer_skip_nested_validation=True,
)
@_metric_doc
def make_sequential_pr_scorer(*, tolerance=0, recall="matches", metric="pr_auc", k=1):
    """Make a scorer for GridSearchCV, cross_validate and scoring dicts.

    Parameters
    ----------
    {tolerance}

    recall : {"matches", "queries"}, default={default}
        Recall convention of the curve, see
        :func:`sequential_precision_recall_curve`. Used by ``"pr_auc"`` and
        ``"recall_at_100_precision"``.

    metric : {"pr_auc", "recall_at_1", "recall_at_k", "recall_at_100_precision"}, \
default="pr_auc"
        The figure to score:

        - ``"pr_auc"``: :func:`sequential_pr_auc`. The predicted place and
          its confidence come from one call of ``decision_function``
          (``classes_`` of the row maximum, and that maximum), or of
          ``predict_proba`` when the estimator has no decision function.
          With ``recall="matches"`` it rewards confidences that rank the
          correct matches first, not many correct matches: a search on it
          alone can prefer a model with a lower recall@1 (see the user
          guide's tuning page).
        - ``"recall_at_1"``: :func:`recall_at_1` of ``estimator.predict(X)``,
          the share of queries placed correctly.
        - ``"recall_at_k"``: :func:`recall_at_k` of the same scores, with
          ``k`` best places per query.
        - ``"recall_at_100_precision"``: :func:`recall_at_100_precision`,
          how much can be accepted with no wrong match.

        The default stays ``"pr_auc"``, the paper's and VPR-Bench's figure,
        so that a scorer made without arguments reproduces the published
        numbers; choose the metric you will report, or score several and
        refit on one (user guide, "Tuning").

    k : int, default=1
        Number of best places of ``metric="recall_at_k"``; it must stay 1
        for the other metrics.

    Returns
    -------
    scorer : callable
        ``scorer(estimator, X, y)`` returns a float, greater is better. The
        labels ``y`` are place indices. It pickles, so it works with
        ``n_jobs > 1``. ``scorer(estimator, X, y, groups=g)`` passes ``g``
        to the estimator's prediction method (the sequences of a
        :class:`~skdroso.sequence.SequenceMatcher`); under metadata routing,
        ``scorer.set_score_request(groups=...)`` has a search pass it. Until
        then the scorer does not request ``groups``, so that a search's
        ``groups`` go to its splitter alone, as without routing, for every
        model: a search reads the scorer's request once, before it fits or
        scores any model, so the request cannot depend on the model being a
        sequence model.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn.neighbors import KNeighborsClassifier
    >>> from skdroso.metrics import make_sequential_pr_scorer
    >>> scorer = make_sequential_pr_scorer(tolerance=1)
    >>> scorer
    make_sequential_pr_scorer(tolerance=1, recall='matches', metric='pr_auc')
    >>> X, y = np.arange(10.0).reshape(-1, 1), np.arange(10)
    >>> model = KNeighborsClassifier(n_neighbors=1).fit(X, y)
    >>> scorer(model, X + 0.4, y)
    1.0
    >>> make_sequential_pr_scorer(metric="recall_at_k", k=5)
    make_sequential_pr_scorer(tolerance=0, recall='matches', metric='recall_at_k', k=5)
    """
    if k != 1 and metric != "recall_at_k":
        raise ValueError(
            f"k={k} is used only by metric='recall_at_k', not by metric={metric!r}: "
            "pass metric='recall_at_k' or leave k at 1."
        )
    return _SequentialPRScorer(_check_tolerance(tolerance), recall, metric, int(k))
