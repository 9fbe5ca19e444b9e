"""Plot of the sequential precision-recall curve."""

import warnings

from sklearn.metrics import auc

from .._utils.deprecation import DEPRECATED, DEPRECATED_IN, REMOVED_IN, renamed
from ._scorer import predict_with_confidence
from ._sequential import _metric_doc, sequential_precision_recall_curve

_RECALL_LABELS = {
    "matches": "Recall (correct accepted / all correct matches)",
    "queries": "Recall (correct accepted / all queries)",
}
_RECALL_NOTES = {"matches": "recall over matches", "queries": "recall over queries"}
_MIXED_LABEL = "Recall (convention in each curve's label)"
_GID = "skdroso-recall-"  # marks the curves of this display and their convention


def _label_conventions(ax):
    """Name the x axis; where curves of both conventions share ``ax``, label each."""
    curves = [
        (line, line.get_gid()[len(_GID):])
        for line in ax.get_lines()
        if (line.get_gid() or "").startswith(_GID)
    ]
    if len({convention for _, convention in curves}) == 1:
        ax.set_xlabel(_RECALL_LABELS[curves[0][1]])
        return
    for line, convention in curves:
        label, note = line.get_label(), _RECALL_NOTES[convention]
        if note in label or label.startswith("_"):
            continue
        if label.endswith(")"):
            line.set_label(f"{label[:-1]}, {note})")
        else:
            line.set_label(f"{label} ({note})")
    ax.set_xlabel(_MIXED_LABEL)

_plot_doc = _metric_doc.extend(
    ax="""\
        ax : matplotlib Axes, default={default}
            Axes to draw on; a new figure when None.""",
    kwargs="""\
        **kwargs : dict
            Passed to ``ax.plot``; they override the defaults, ``label`` too.""",
)


def _warn_attribute(old, new):
    warnings.warn(
        f"SequentialPRDisplay.{old} is deprecated since {DEPRECATED_IN} and will be"
        f" removed in {REMOVED_IN}; read SequentialPRDisplay.{new}.",
        FutureWarning,
        stacklevel=3,
    )


def _import_pyplot(caller_name):
    try:
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise ImportError(
            f"{caller_name} requires matplotlib. Install it with "
            'pip install "skdroso[plot]"'
        ) from exc
    return plt


@_plot_doc
class SequentialPRDisplay:
    """Sequential precision-recall curve, like ``PrecisionRecallDisplay``.

    Build it with :meth:`from_estimator` or :meth:`from_predictions`, which
    compute the curve and plot it; the constructor only stores its arguments.

    Parameters
    ----------
    precision : ndarray
        Precision values, as returned by
        :func:`sequential_precision_recall_curve`.

    recall_values : ndarray
        Recall values of the same points (the second array returned by
        :func:`sequential_precision_recall_curve`).

    pr_auc : float, default={default}
        Area under the curve, shown in the legend when given.

    tolerance : int, default={default}
        Frame tolerance of the curve, shown in the legend when given.

    recall : {"matches", "queries"}, default={default}
        Recall convention of the values, as everywhere in
        :mod:`skdroso.metrics`; it names the x axis. Where curves of both
        conventions are drawn on one axes, the x axis says so and each
        curve's label names its own convention.

    name : str, default={default}
        Name in the legend.

    recall_convention : {"matches", "queries"}
        Deprecated old name of ``recall`` (renamed in 0.1, removed in 0.3).

    estimator_name : str
        Deprecated old name of ``name``, as in scikit-learn 1.8 (renamed in
        0.1, removed in 0.3).

    Attributes
    ----------
    line_ : matplotlib Line2D
        The curve.

    ax_ : matplotlib Axes
        Axes with the curve.

    figure_ : matplotlib Figure
        Figure containing the curve.

    See Also
    --------
    sequential_precision_recall_curve : The curve itself.
    predict_with_confidence : The predictions and confidences it plots.

    Notes
    -----
    Before 0.1 the values were passed as ``recall=`` and the convention as
    ``recall_convention=``; ``recall`` now names the convention, as in the
    metrics. ``SequentialPRDisplay(precision, values)`` is unchanged; an
    array passed as ``recall=`` is still taken as the values, with a
    :class:`FutureWarning`, until 0.3.

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> from skdroso.metrics import SequentialPRDisplay
    >>> display = SequentialPRDisplay.from_predictions(
    ...     [0, 1, 2, 3], [0, 2, 0, 3], [0.9, 0.8, 0.3, 0.8], tolerance=1,
    ...     name="DrosoNet")
    >>> display.line_.get_label()
    'DrosoNet (AUC = 1.00, tolerance = 1)'
    >>> display.ax_.get_xlabel()
    'Recall (correct accepted / all correct matches)'
    >>> display.recall, display.recall_values
    ('matches', array([1.        , 1.        , 0.33333333, 0.        ]))
    """

    def __init__(
        self,
        precision,
        recall_values=None,
        *,
        pr_auc=None,
        tolerance=None,
        recall="matches",
        name=None,
        recall_convention=DEPRECATED,
        estimator_name=DEPRECATED,
    ):
        if not isinstance(recall, str):  # the values, under their name before 0.1
            if recall_values is not None:
                raise TypeError(
                    "SequentialPRDisplay: recall= names the recall convention"
                    ' ("matches" or "queries"); pass the values as recall_values='
                    " (or second, by position)."
                )
            warnings.warn(
                "SequentialPRDisplay: the values as recall= are deprecated since"
                f" {DEPRECATED_IN} and will be refused in {REMOVED_IN}: recall= names"
                ' the convention ("matches" or "queries"), as in skdroso.metrics;'
                " pass the values as recall_values= (or second, by position).",
                FutureWarning,
                stacklevel=2,
            )
            recall_values, recall = recall, "matches"
        if recall_values is None:
            raise TypeError("SequentialPRDisplay needs recall_values, the recall of each point.")
        self.precision = precision
        self.recall_values = recall_values
        self.pr_auc = pr_auc
        self.tolerance = tolerance
        self.recall = renamed(
            "SequentialPRDisplay", "recall_convention", recall_convention, "recall",
            recall, "matches",
        )
        self.name = renamed("SequentialPRDisplay", "estimator_name", estimator_name, "name", name)

    @property
    def recall_convention(self):
        """Deprecated: the recall convention, now :attr:`recall` (removed in 0.3)."""
        _warn_attribute("recall_convention", "recall")
        return self.recall

    @property
    def estimator_name(self):
        """Deprecated: the name in the legend, now :attr:`name` (removed in 0.3)."""
        _warn_attribute("estimator_name", "name")
        return self.name

    @_plot_doc
    def plot(self, ax=None, *, name=None, **kwargs):
        """Plot the curve.

        Parameters
        ----------
        {ax}

        name : str, default={default}
            Name in the legend; the display's ``name`` when None.

        {kwargs}

        Returns
        -------
        display : SequentialPRDisplay
            This object, with ``ax_``, ``figure_`` and ``line_`` set.
        """
        plt = _import_pyplot(f"{type(self).__name__}.plot")
        if self.recall not in _RECALL_LABELS:  # before a figure is made
            raise ValueError(
                f"SequentialPRDisplay: recall={self.recall!r} is not a recall convention;"
                ' pass "matches" or "queries".'
            )
        if ax is None:
            _, ax = plt.subplots()
        name = self.name if name is None else name
        details = []
        if self.pr_auc is not None:
            details.append(f"AUC = {self.pr_auc:0.2f}")
        if self.tolerance is not None:
            details.append(f"tolerance = {self.tolerance}")
        label = ", ".join(details)
        if name is not None:
            label = f"{name} ({label})" if label else name
        # Straight segments, not steps: the drawn area is the trapezoidal AUC.
        line_kwargs = {"label": label or None, **kwargs}
        (self.line_,) = ax.plot(self.recall_values, self.precision, **line_kwargs)
        self.line_.set_gid(_GID + self.recall)
        ax.set(ylabel="Precision", xlim=(-0.01, 1.01), ylim=(-0.01, 1.01))
        _label_conventions(ax)
        if self.line_.get_label() and not self.line_.get_label().startswith("_"):
            ax.legend(loc="lower left")
        self.ax_, self.figure_ = ax, ax.figure
        return self

    @classmethod
    @_plot_doc
    def from_estimator(
        cls, estimator, X, y, *, tolerance=0, recall="matches", name=None, ax=None,
        **kwargs,
    ):
        """Plot the curve of a fitted classifier on query data.

        The predicted place and confidence come from one call of
        ``decision_function`` (or ``predict_proba``), as in
        :func:`make_sequential_pr_scorer`.

        Parameters
        ----------
        estimator : fitted classifier or pipeline
            Its ``classes_`` are place indices.

        X : array-like of shape (n_queries, n_features)
            Query images.

        y : array-like of shape (n_queries,)
            True place of each query.

        {tolerance}

        {recall}

        name : str, default=None
            Name in the legend; the estimator's class name when None.

        {ax}

        {kwargs}

        Returns
        -------
        display : SequentialPRDisplay
        """
        _import_pyplot(f"{cls.__name__}.from_estimator")
        y_pred, confidence = predict_with_confidence(estimator, X)
        name = type(estimator).__name__ if name is None else name
        return cls.from_predictions(
            y, y_pred, confidence, tolerance=tolerance, recall=recall, name=name,
            ax=ax, **kwargs,
        )

    @classmethod
    @_plot_doc
    def from_predictions(
        cls, y_true, y_pred, y_score, *, tolerance=0, recall="matches", name=None,
        ax=None, **kwargs,
    ):
        """Plot the curve of given predictions.

        Parameters
        ----------
        {y_true}

        {y_pred}

        {y_score}

        {tolerance}

        {recall}

        name : str, default=None
            Name in the legend.

        {ax}

        {kwargs}

        Returns
        -------
        display : SequentialPRDisplay
        """
        _import_pyplot(f"{cls.__name__}.from_predictions")
        precision, recall_values, _ = sequential_precision_recall_curve(
            y_true, y_pred, y_score, tolerance=tolerance, recall=recall
        )
        display = cls(
            precision,
            recall_values,
            pr_auc=float(auc(recall_values, precision)),
            tolerance=tolerance,
            recall=recall,
            name=name,
        )
        return display.plot(ax=ax, **kwargs)
