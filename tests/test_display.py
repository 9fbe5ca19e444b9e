"""Tests of SequentialPRDisplay."""

import sys

import numpy as np
import pytest
from sklearn.linear_model import LogisticRegression

from skdroso.metrics import (
    SequentialPRDisplay,
    predict_with_confidence,
    sequential_pr_auc,
    sequential_precision_recall_curve,
)

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


@pytest.fixture
def fitted():
    rng = np.random.default_rng(0)
    reference = rng.normal(size=(10, 5))
    query = reference + 0.9 * rng.normal(size=reference.shape)
    places = np.arange(10)
    yield LogisticRegression().fit(reference, places), query, places
    plt.close("all")


@pytest.mark.parametrize("recall", ["matches", "queries"])
def test_from_estimator_and_from_predictions_agree(fitted, recall):
    model, X, y = fitted
    by_model = SequentialPRDisplay.from_estimator(
        model, X, y, tolerance=1, recall=recall
    )
    y_pred, confidence = predict_with_confidence(model, X)
    by_values = SequentialPRDisplay.from_predictions(
        y, y_pred, confidence, tolerance=1, recall=recall, name="LogisticRegression"
    )
    precision, recall_values, _ = sequential_precision_recall_curve(
        y, y_pred, confidence, tolerance=1, recall=recall
    )
    for display in (by_model, by_values):
        np.testing.assert_allclose(display.precision, precision)
        np.testing.assert_allclose(display.recall_values, recall_values)
        assert display.recall == recall
        assert display.pr_auc == pytest.approx(
            sequential_pr_auc(y, y_pred, confidence, tolerance=1, recall=recall)
        )
        np.testing.assert_allclose(display.line_.get_xdata(), recall_values)
        np.testing.assert_allclose(display.line_.get_ydata(), precision)
    assert by_model.line_.get_label() == by_values.line_.get_label()


def test_legend_and_labels(fitted):
    model, X, y = fitted
    display = SequentialPRDisplay.from_estimator(
        model, X, y, tolerance=2, recall="queries", name="DrosoNet"
    )
    legend = [text.get_text() for text in display.ax_.get_legend().get_texts()]
    assert legend == [f"DrosoNet (AUC = {display.pr_auc:0.2f}, tolerance = 2)"]
    assert display.ax_.get_xlabel() == "Recall (correct accepted / all queries)"
    assert display.ax_.get_ylabel() == "Precision"
    assert display.figure_ is display.ax_.figure
    default = SequentialPRDisplay.from_estimator(model, X, y)
    assert default.line_.get_label().startswith("LogisticRegression (AUC = ")
    assert "correct matches" in default.ax_.get_xlabel()


def test_plot_on_given_axes_with_kwargs():
    _, ax = plt.subplots()
    display = SequentialPRDisplay(
        np.array([0.5, 1.0, 1.0]), np.array([1.0, 0.5, 0.0]), pr_auc=0.875
    )
    assert display.recall == "matches" and display.tolerance is None
    display.plot(ax=ax, name="model", color="red", linestyle="--")
    assert display.ax_ is ax
    assert display.line_.get_label() == "model (AUC = 0.88)"
    assert display.line_.get_color() == "red"
    assert display.line_.get_linestyle() == "--"
    plt.close("all")


def test_missing_matplotlib_gives_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    with pytest.raises(ImportError, match=r'pip install "skdroso\[plot\]"'):
        SequentialPRDisplay.from_predictions([0, 1], [0, 1], [0.5, 0.7])
    display = SequentialPRDisplay(np.array([1.0]), np.array([0.0]))
    with pytest.raises(ImportError, match="SequentialPRDisplay.plot requires"):
        display.plot()


def test_two_recall_conventions_on_one_axes_label_each_curve():
    """Issue 15: the second curve's convention must not rename the first's axis."""
    from skdroso.metrics import SequentialPRDisplay

    y_true, y_pred, y_score = [0, 1, 2, 3], [0, 2, 0, 3], [0.9, 0.8, 0.3, 0.8]
    fig, ax = plt.subplots()
    matches = SequentialPRDisplay.from_predictions(
        y_true, y_pred, y_score, recall="matches", name="A", ax=ax
    )
    assert ax.get_xlabel() == "Recall (correct accepted / all correct matches)"
    assert "recall over" not in matches.line_.get_label()
    queries = SequentialPRDisplay.from_predictions(
        y_true, y_pred, y_score, recall="queries", name="B", ax=ax
    )
    assert ax.get_xlabel() == "Recall (convention in each curve's label)"
    assert matches.line_.get_label() == "A (AUC = 0.92, tolerance = 0, recall over matches)"
    assert queries.line_.get_label() == "B (AUC = 0.46, tolerance = 0, recall over queries)"
    legend = [text.get_text() for text in ax.get_legend().get_texts()]
    assert legend == [matches.line_.get_label(), queries.line_.get_label()]
    # a third curve of a known convention is labelled too, and nothing twice
    third = SequentialPRDisplay.from_predictions(
        y_true, y_pred, y_score, recall="matches", name="C", ax=ax
    )
    assert third.line_.get_label().endswith("recall over matches)")
    assert matches.line_.get_label().count("recall over") == 1
    plt.close(fig)


# --- deprecated spellings (renamed in 0.1, removed in 0.3) ------------------------

PRECISION, RECALL_VALUES = np.array([0.5, 1.0, 1.0]), np.array([1.0, 0.5, 0.0])


def test_recall_names_the_convention_and_the_values_come_second():
    display = SequentialPRDisplay(PRECISION, RECALL_VALUES, recall="queries", name="m")
    assert display.recall == "queries" and display.name == "m"
    assert display.recall_values is RECALL_VALUES
    display.plot()
    np.testing.assert_array_equal(display.line_.get_xdata(), RECALL_VALUES)
    assert display.ax_.get_xlabel() == "Recall (correct accepted / all queries)"
    assert display.line_.get_label() == "m"


def test_values_as_recall_keyword_warn_and_still_plot():
    with pytest.warns(FutureWarning, match="recall_values="):
        display = SequentialPRDisplay(precision=PRECISION, recall=RECALL_VALUES)
    assert display.recall == "matches"
    np.testing.assert_array_equal(display.recall_values, RECALL_VALUES)
    with pytest.warns(FutureWarning) as caught:
        old = SequentialPRDisplay(
            precision=PRECISION, recall=RECALL_VALUES, recall_convention="queries"
        )
    messages = " | ".join(str(w.message) for w in caught)
    assert "recall_values=" in messages and "recall_convention= was renamed recall=" in messages
    assert old.recall == "queries"
    np.testing.assert_array_equal(old.plot().line_.get_xdata(), RECALL_VALUES)
    with pytest.raises(TypeError, match="recall_values="):
        SequentialPRDisplay(PRECISION, RECALL_VALUES, recall=RECALL_VALUES)


@pytest.mark.parametrize("old, new, value", [
    ("recall_convention", "recall", "queries"),
    ("estimator_name", "name", "DrosoNet"),
])
def test_old_parameter_names_warn_and_give_the_same_display(old, new, value):
    with pytest.warns(FutureWarning, match=f"{old}= was renamed {new}= in 0.1 .* removed in 0.3"):
        display = SequentialPRDisplay(PRECISION, RECALL_VALUES, **{old: value})
    assert getattr(display, new) == value
    with pytest.warns(FutureWarning, match=f"SequentialPRDisplay.{old} is deprecated"):
        assert getattr(display, old) == value
    current = SequentialPRDisplay(PRECISION, RECALL_VALUES, **{new: value}).plot()
    assert display.plot().line_.get_label() == current.line_.get_label()
    assert display.ax_.get_xlabel() == current.ax_.get_xlabel()
    with pytest.raises(TypeError, match=f"pass {new}= only"):
        SequentialPRDisplay(PRECISION, RECALL_VALUES, **{old: value, new: value})


def test_new_spellings_do_not_warn(recwarn):
    SequentialPRDisplay(PRECISION, RECALL_VALUES, recall="matches", name="m").plot()
    SequentialPRDisplay.from_predictions([0, 1], [0, 1], [0.5, 0.7], name="m")
    assert not [w for w in recwarn if issubclass(w.category, FutureWarning)]


def test_unknown_convention_is_refused_with_the_choices():
    display = SequentialPRDisplay(PRECISION, RECALL_VALUES, recall="all")
    plt.close("all")
    with pytest.raises(ValueError, match='recall=.all. is not a recall convention.*"matches"'):
        display.plot()
    assert plt.get_fignums() == []  # no figure left behind
