"""Tests of TraversalSplit and refit_on_reference."""

import numpy as np
import pytest
from sklearn import config_context
from sklearn.base import clone
from sklearn.model_selection import GridSearchCV, KFold, cross_val_score
from sklearn.neighbors import KNeighborsClassifier

from skdroso.metrics import make_sequential_pr_scorer
from skdroso.model_selection import TraversalSplit, refit_on_reference

N_PLACES = 10


def stacked(noise, seed=0):
    rng = np.random.default_rng(seed)
    reference = rng.normal(size=(N_PLACES, 4))
    query = reference + noise * rng.normal(size=reference.shape)
    return np.vstack([reference, query]), np.tile(np.arange(N_PLACES), 2)


def splits(cv, X, groups=None):
    return [(list(train), list(test)) for train, test in cv.split(X, groups=groups)]


def test_split_by_count():
    X = np.zeros((5, 2))
    assert splits(TraversalSplit(3), X) == [([0, 1, 2], [3, 4])]
    assert splits(TraversalSplit(3, both_directions=True), X) == [
        ([0, 1, 2], [3, 4]),
        ([3, 4], [0, 1, 2]),
    ]
    assert TraversalSplit(3).get_n_splits() == 1
    assert TraversalSplit(both_directions=True).get_n_splits(X) == 2


def test_split_by_groups_first_row_is_reference():
    X = np.zeros((5, 2))
    groups = ["query", "ref", "query", "ref", "query"]
    assert splits(TraversalSplit(), X, groups) == [([0, 2, 4], [1, 3])]
    # Agreeing n_reference and groups are fine.
    assert splits(TraversalSplit(2), X, [7, 7, 1, 1, 1]) == [([0, 1], [2, 3, 4])]


def test_init_only_stores_and_repr():
    cv = TraversalSplit(n_reference="many", both_directions=True)
    assert cv.n_reference == "many" and cv.both_directions is True
    expected = "TraversalSplit(both_directions=False, n_reference=4)"
    assert repr(TraversalSplit(4)) == expected
    with pytest.raises(ValueError, match="n_reference must be an int"):
        next(cv.split(np.zeros((3, 1))))


@pytest.mark.parametrize(
    "n_reference, groups, match",
    [
        (None, None, "needs n_reference .* or groups"),
        (0, None, r"n_reference=0 must leave .* \[1, 3\]"),
        (4, None, "n_reference=4 must leave"),
        (-1, None, "n_reference=-1"),
        (2.0, None, "must be an int"),
        (True, None, "must be an int"),
        (None, [0, 0, 0, 0], "exactly two traversals"),
        (None, [0, 1, 2, 0], r"exactly two traversals .*; got 3"),
        (None, [0, 1, 1], "one traversal per row"),
        (None, [[0, 1], [1, 0]], "one traversal per row"),
        (1, [0, 0, 1, 1], "disagrees with groups"),
    ],
)
def test_split_errors(n_reference, groups, match):
    with pytest.raises(ValueError, match=match):
        next(TraversalSplit(n_reference).split(np.zeros((4, 1)), groups=groups))


def test_works_as_cv_with_groups_and_metadata_routing():
    X, y = stacked(noise=0.05)
    groups = np.repeat(["day", "night"], N_PLACES)
    scores = cross_val_score(
        KNeighborsClassifier(1), X, y, groups=groups, cv=TraversalSplit()
    )
    np.testing.assert_array_equal(scores, [1.0])
    with config_context(enable_metadata_routing=True):
        search = GridSearchCV(
            KNeighborsClassifier(), {"n_neighbors": [1, 2]}, cv=TraversalSplit(),
            refit=False,
        ).fit(X, y, groups=groups)
    assert search.n_splits_ == 1


def test_refit_true_trains_on_query_rows_and_refit_on_reference_does_not():
    # Noisy queries: a model of the reference alone gets several wrong.
    X, y = stacked(noise=1.5)
    X_ref, X_query, y_query = X[:N_PLACES], X[N_PLACES:], y[N_PLACES:]
    grid = {"n_neighbors": [1, 2]}
    scorer = make_sequential_pr_scorer(metric="recall_at_1")
    cv = TraversalSplit(n_reference=N_PLACES)
    trap = GridSearchCV(KNeighborsClassifier(), grid, scoring=scorer, cv=cv).fit(X, y)
    # The trap: the refitted model has seen every row, query images included,
    # so on the query it looks perfect.
    assert trap.best_estimator_.n_samples_fit_ == 2 * N_PLACES
    assert scorer(trap.best_estimator_, X_query, y_query) == 1.0

    search = GridSearchCV(
        KNeighborsClassifier(), grid, scoring=scorer, cv=cv, refit=False
    ).fit(X, y)
    model = refit_on_reference(search, X, y)
    assert model.n_samples_fit_ == N_PLACES
    np.testing.assert_array_equal(model._fit_X, X_ref)
    assert model.get_params() == clone(search.estimator).set_params(
        **search.best_params_
    ).get_params()
    honest = scorer(model, X_query, y_query)
    assert honest == pytest.approx(search.best_score_)
    assert honest < 1.0


def test_refit_on_reference_with_groups_and_multi_metric():
    X, y = stacked(noise=0.5)
    order = np.random.default_rng(3).permutation(2 * N_PLACES)
    X, y = X[order], y[order]
    groups = np.where(order < N_PLACES, "ref", "query")
    groups = np.where(groups == groups[0], "first", "second")
    scoring = {
        "pr_auc": make_sequential_pr_scorer(),
        "r1": make_sequential_pr_scorer(metric="recall_at_1"),
    }
    search = GridSearchCV(
        KNeighborsClassifier(), {"n_neighbors": [3, 1]}, scoring=scoring,
        cv=TraversalSplit(), refit=False,
    ).fit(X, y, groups=groups)
    assert not hasattr(search, "best_params_")
    with pytest.raises(ValueError, match="pass metric="):
        refit_on_reference(search, X, y, groups)
    with pytest.raises(ValueError, match=r"pass one of \['pr_auc', 'r1'\]"):
        refit_on_reference(search, X, y, groups, metric="accuracy")
    model = refit_on_reference(search, X, y, groups, metric="r1")
    assert model.n_neighbors == 1
    np.testing.assert_array_equal(model._fit_X, X[groups == "first"])


def test_refit_on_reference_needs_traversal_split():
    X, y = stacked(noise=0.1)
    search = GridSearchCV(
        KNeighborsClassifier(), {"n_neighbors": [1]}, cv=KFold(2), refit=False
    ).fit(X, y)
    with pytest.raises(ValueError, match="cv=TraversalSplit"):
        refit_on_reference(search, X, y)
