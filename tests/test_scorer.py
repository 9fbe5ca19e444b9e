"""Tests of the sequential PR scorer and of the estimator -> confidence helper."""

import pickle

import numpy as np
import pytest
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.linear_model import LogisticRegression
from sklearn.model_selection import GridSearchCV, cross_validate
from sklearn.neighbors import KNeighborsClassifier
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from skdroso.metrics import (
    make_sequential_pr_scorer,
    predict_with_confidence,
    recall_at_1,
    sequential_pr_auc,
)
from skdroso.model_selection import TraversalSplit

N_PLACES = 12


def stacked_traversals(noise=0.1, seed=0):
    """X = [reference; query] of the same N_PLACES places, y = place indices."""
    rng = np.random.default_rng(seed)
    reference = rng.normal(size=(N_PLACES, 6))
    query = reference + noise * rng.normal(size=reference.shape)
    return np.vstack([reference, query]), np.tile(np.arange(N_PLACES), 2)


class CentroidProbaClassifier(ClassifierMixin, BaseEstimator):
    """Nearest centroid with softmax probabilities; no decision_function."""

    def fit(self, X, y):
        self.classes_, inverse = np.unique(y, return_inverse=True)
        self.centroids_ = np.array(
            [X[inverse == k].mean(axis=0) for k in range(self.classes_.size)]
        )
        return self

    def predict_proba(self, X):
        distance = ((X[:, None, :] - self.centroids_[None]) ** 2).sum(axis=-1)
        weights = np.exp(distance.min(axis=1, keepdims=True) - distance)
        return weights / weights.sum(axis=1, keepdims=True)

    def predict(self, X):
        return self.classes_[np.argmax(self.predict_proba(X), axis=1)]


class CountingLogisticRegression(LogisticRegression):
    """Counts the prediction calls the scorer makes."""

    def decision_function(self, X):
        self.calls_.append("decision_function")
        return super().decision_function(X)

    def predict(self, X):
        self.calls_.append("predict")
        return super().predict(X)

    def predict_proba(self, X):
        self.calls_.append("predict_proba")
        return super().predict_proba(X)


@pytest.mark.parametrize(
    "model, scores",
    [
        (LogisticRegression(), "decision_function"),
        (CentroidProbaClassifier(), "predict_proba"),
    ],
)
def test_multiclass_place_and_confidence_are_predict_and_row_max(model, scores):
    X, y = stacked_traversals(noise=0.8)
    model.fit(X[:N_PLACES], y[:N_PLACES])
    y_pred, confidence = predict_with_confidence(model, X[N_PLACES:])
    np.testing.assert_array_equal(y_pred, model.predict(X[N_PLACES:]))
    np.testing.assert_allclose(
        confidence, getattr(model, scores)(X[N_PLACES:]).max(axis=1)
    )
    # Wrong answers exist, so the check is not trivial.
    assert np.any(y_pred != y[N_PLACES:])


def test_binary_decision_function_uses_margin():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(40, 3))
    y = np.where(X[:, 0] + 0.5 * rng.normal(size=40) > 0, 7, 3)
    model = LogisticRegression().fit(X, y)
    y_pred, confidence = predict_with_confidence(model, X)
    np.testing.assert_array_equal(y_pred, model.predict(X))
    np.testing.assert_allclose(confidence, np.abs(model.decision_function(X)))
    # |margin| ranks queries as the larger of the two probabilities does.
    np.testing.assert_array_equal(
        np.argsort(confidence), np.argsort(model.predict_proba(X).max(axis=1))
    )


def test_scorer_calls_decision_function_once_and_nothing_else():
    X, y = stacked_traversals(noise=0.8)
    model = CountingLogisticRegression().fit(X[:N_PLACES], y[:N_PLACES])
    model.calls_ = []
    score = make_sequential_pr_scorer(tolerance=1)(model, X[N_PLACES:], y[N_PLACES:])
    assert model.calls_ == ["decision_function"]
    model.calls_ = []
    expected = sequential_pr_auc(
        y[N_PLACES:],
        model.predict(X[N_PLACES:]),
        model.decision_function(X[N_PLACES:]).max(axis=1),
        tolerance=1,
    )
    assert score == pytest.approx(expected)


@pytest.mark.parametrize("recall", ["matches", "queries"])
def test_scorer_values_on_pipeline_and_proba_model(recall):
    X, y = stacked_traversals(noise=0.8)
    X_ref, y_ref = X[:N_PLACES], y[:N_PLACES]
    X_query, y_query = X[N_PLACES:], y[N_PLACES:]
    for model in (
        make_pipeline(StandardScaler(), LogisticRegression()),
        CentroidProbaClassifier(),
    ):
        model.fit(X_ref, y_ref)
        y_pred, confidence = predict_with_confidence(model, X_query)
        scorer = make_sequential_pr_scorer(recall=recall)
        assert scorer(model, X_query, y_query) == pytest.approx(
            sequential_pr_auc(y_query, y_pred, confidence, recall=recall)
        )
        r1 = make_sequential_pr_scorer(metric="recall_at_1", tolerance=2)
        assert r1(model, X_query, y_query) == pytest.approx(
            recall_at_1(y_query, model.predict(X_query), tolerance=2)
        )


def test_model_without_confidence():
    class PredictOnly(KNeighborsClassifier):
        predict_proba = property()  # hides the method from hasattr

    X, y = stacked_traversals()
    model = PredictOnly(n_neighbors=1).fit(X[:N_PLACES], y[:N_PLACES])
    with pytest.raises(TypeError, match="neither decision_function nor"):
        make_sequential_pr_scorer()(model, X[N_PLACES:], y[N_PLACES:])
    r1 = make_sequential_pr_scorer(metric="recall_at_1")
    assert r1(model, X[N_PLACES:], y[N_PLACES:]) == 1.0


def test_grid_search_with_traversal_split_picks_the_good_setting():
    X, y = stacked_traversals()
    search = GridSearchCV(
        KNeighborsClassifier(),
        # n_neighbors=N_PLACES votes over every place: it always predicts place 0.
        {"n_neighbors": [N_PLACES, 1]},
        scoring=make_sequential_pr_scorer(tolerance=1),
        cv=TraversalSplit(n_reference=N_PLACES),
        refit=False,
    ).fit(X, y)
    assert search.best_params_ == {"n_neighbors": 1}
    broken, good = search.cv_results_["mean_test_score"]
    assert good == pytest.approx(1.0)
    assert broken < 0.7


def test_cross_validate_with_multi_metric_dict():
    X, y = stacked_traversals(noise=0.8)
    scoring = {
        "pr_auc": make_sequential_pr_scorer(tolerance=1),
        "pr_auc_queries": make_sequential_pr_scorer(recall="queries"),
        "recall_at_1": make_sequential_pr_scorer(metric="recall_at_1"),
    }
    results = cross_validate(
        LogisticRegression(),
        X,
        y,
        cv=TraversalSplit(n_reference=N_PLACES, both_directions=True),
        scoring=scoring,
    )
    for key in scoring:
        assert results[f"test_{key}"].shape == (2,)
    assert np.all(results["test_pr_auc_queries"] <= results["test_recall_at_1"] + 1e-12)
    model = LogisticRegression().fit(X[:N_PLACES], y[:N_PLACES])
    assert results["test_recall_at_1"][0] == pytest.approx(
        recall_at_1(y[N_PLACES:], model.predict(X[N_PLACES:]))
    )


def test_scorer_repr_and_pickle():
    scorer = make_sequential_pr_scorer(tolerance=2, recall="queries", metric="pr_auc")
    assert repr(scorer) == (
        "make_sequential_pr_scorer(tolerance=2, recall='queries', metric='pr_auc')"
    )
    clone = pickle.loads(pickle.dumps(scorer))
    assert repr(clone) == repr(scorer)
    X, y = stacked_traversals(noise=0.8)
    model = LogisticRegression().fit(X[:N_PLACES], y[:N_PLACES])
    assert clone(model, X[N_PLACES:], y[N_PLACES:]) == scorer(
        model, X[N_PLACES:], y[N_PLACES:]
    )


def test_grid_search_in_parallel():
    X, y = stacked_traversals()
    search = GridSearchCV(
        KNeighborsClassifier(),
        {"n_neighbors": [1, N_PLACES]},
        scoring=make_sequential_pr_scorer(),
        cv=TraversalSplit(n_reference=N_PLACES),
        refit=False,
        n_jobs=2,
    ).fit(X, y)
    assert search.best_params_ == {"n_neighbors": 1}


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"tolerance": -1}, "tolerance"),
        ({"tolerance": True}, "tolerance"),
        ({"recall": "all"}, "recall"),
        ({"metric": "accuracy"}, "metric"),
    ],
)
def test_make_scorer_rejects_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_sequential_pr_scorer(**kwargs)


def test_predict_with_confidence_returns_the_scores_it_ranked():
    X, y = stacked_traversals(noise=0.8)
    model = LogisticRegression().fit(X[:N_PLACES], y[:N_PLACES])
    y_pred, confidence, scores = predict_with_confidence(
        model, X[N_PLACES:], return_scores=True
    )
    np.testing.assert_allclose(scores, model.decision_function(X[N_PLACES:]))
    np.testing.assert_array_equal(y_pred, model.classes_[scores.argmax(axis=1)])
    np.testing.assert_array_equal(confidence, scores.max(axis=1))


def test_predict_with_confidence_passes_predict_params():
    class GroupedScores(LogisticRegression):
        def decision_function(self, X, groups=None):
            self.groups_seen_ = groups
            return super().decision_function(X)

    X, y = stacked_traversals()
    model = GroupedScores().fit(X[:N_PLACES], y[:N_PLACES])
    predict_with_confidence(model, X[N_PLACES:], groups=np.ones(N_PLACES))
    np.testing.assert_array_equal(model.groups_seen_, np.ones(N_PLACES))


def test_routing_gives_groups_to_the_splitter_not_to_a_plain_model():
    """Issue 19: with routing on, groups= of cross_validate must not make the scorer raise."""
    import sklearn
    from sklearn.utils.metadata_routing import get_routing_for_object

    X, y = stacked_traversals(noise=0.8)
    groups = np.repeat(["reference", "query"], N_PLACES)
    scoring = {
        "pr_auc": make_sequential_pr_scorer(tolerance=1),
        "r1": make_sequential_pr_scorer(metric="recall_at_1"),
    }
    plain = cross_validate(
        LogisticRegression(), X, y, groups=groups, cv=TraversalSplit(), scoring=scoring
    )
    with sklearn.config_context(enable_metadata_routing=True):
        routed = cross_validate(
            LogisticRegression(), X, y, params={"groups": groups}, cv=TraversalSplit(),
            scoring=scoring,
        )
        request = get_routing_for_object(scoring["pr_auc"]).score.requests
    assert request == {"groups": False}
    for key in ("test_pr_auc", "test_r1"):
        np.testing.assert_allclose(routed[key], plain[key])
    assert 0 < plain["test_r1"][0] < 1  # a real score, not a trivial one


def test_predict_with_confidence_needs_a_fitted_classifier():
    from sklearn.exceptions import NotFittedError
    from sklearn.linear_model import LinearRegression

    X, y = stacked_traversals()
    with pytest.raises(NotFittedError):
        predict_with_confidence(LogisticRegression(), X)

    class ScoresWithoutPlaces(LinearRegression):
        decision_function = LinearRegression.predict

    regressor = ScoresWithoutPlaces().fit(X, np.column_stack([y, y]))
    with pytest.raises(TypeError, match="needs a fitted classifier"):
        predict_with_confidence(regressor, X)
