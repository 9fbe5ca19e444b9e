"""Cross-validation over a reference and a query traversal of the same route."""

from numbers import Integral

import numpy as np
from sklearn.base import clone
from sklearn.model_selection import BaseCrossValidator
from sklearn.model_selection._split import GroupsConsumerMixin
from sklearn.utils import _safe_indexing
from sklearn.utils.validation import _num_samples


class TraversalSplit(GroupsConsumerMixin, BaseCrossValidator):
    """Train on the reference traversal, test on the query traversal.

    For data stacked as ``X = [reference; query]``: the rows
    ``[0, n_reference)`` are the reference traversal (one image per place)
    and the rest the query traversal of the same route. Instead of
    ``n_reference``, ``groups`` can give the traversal of each row (exactly
    two distinct values, in any order); the traversal of the first row is the
    reference.

    Parameters
    ----------
    n_reference : int, default=None
        Number of reference rows at the top of ``X``. When None, ``split``
        needs ``groups``. When both are given they must agree.

    both_directions : bool, default=False
        Also yield the reverse split (train on the query, test on the
        reference), for two folds instead of one.

    Notes
    -----
    ``GridSearchCV(..., cv=TraversalSplit(...), refit=True)`` refits the best
    estimator on *all* rows, query images included, and a model scored on the
    query afterwards has seen it. Search with ``refit=False`` and fit the
    final model with :func:`refit_on_reference`.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso.model_selection import TraversalSplit
    >>> X = np.zeros((6, 2))
    >>> cv = TraversalSplit(n_reference=3, both_directions=True)
    >>> cv
    TraversalSplit(both_directions=True, n_reference=3)
    >>> for train, test in cv.split(X):
    ...     print(train, test)
    [0 1 2] [3 4 5]
    [3 4 5] [0 1 2]
    >>> groups = ["day", "night", "day", "night", "day", "night"]
    >>> next(TraversalSplit().split(X, groups=groups))
    (array([0, 2, 4]), array([1, 3, 5]))
    """

    def __init__(self, n_reference=None, *, both_directions=False):
        self.n_reference = n_reference
        self.both_directions = both_directions

    def get_n_splits(self, X=None, y=None, groups=None):
        """Number of splits: 2 with ``both_directions``, else 1.

        Parameters
        ----------
        X, y, groups : object
            Ignored, present for API compatibility.

        Returns
        -------
        n_splits : int
        """
        return 2 if self.both_directions else 1

    def split(self, X, y=None, groups=None):
        """Yield the reference and query row indices.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            The stacked ``[reference; query]`` data.

        y : object
            Ignored, present for API compatibility.

        groups : array-like of shape (n_samples,), default=None
            Traversal of each row; the traversal of the first row is the
            reference.

        Yields
        ------
        train : ndarray
            Reference rows (query rows in the reverse split).

        test : ndarray
            Query rows (reference rows in the reverse split).
        """
        is_query = self._query_mask(_num_samples(X), groups)
        reference, query = np.flatnonzero(~is_query), np.flatnonzero(is_query)
        yield reference, query
        if self.both_directions:
            yield query, reference

    def _query_mask(self, n_samples, groups):
        by_count = None
        if self.n_reference is not None:
            if not isinstance(self.n_reference, Integral) or isinstance(
                self.n_reference, (bool, np.bool_)
            ):
                raise ValueError(
                    f"n_reference must be an int; got {self.n_reference!r}."
                )
            if not 1 <= self.n_reference < n_samples:
                raise ValueError(
                    f"n_reference={self.n_reference} must leave at least one "
                    f"reference and one query row of the {n_samples} rows: pass "
                    f"an int in [1, {n_samples - 1}]."
                )
            by_count = np.arange(n_samples) >= self.n_reference
        if groups is None:
            if by_count is None:
                raise ValueError(
                    "TraversalSplit needs n_reference (the number of reference "
                    "rows at the top of X) or groups (the traversal of each row)."
                )
            return by_count
        groups = np.asarray(groups)
        if groups.shape != (n_samples,):
            raise ValueError(
                f"groups must give one traversal per row of X: got shape "
                f"{groups.shape} for {n_samples} rows."
            )
        traversals = np.unique(groups)
        if traversals.size != 2:
            raise ValueError(
                "groups must hold exactly two traversals (reference and query); "
                f"got {traversals.size}: {traversals[:5].tolist()}."
            )
        by_group = groups != groups[0]
        if by_count is not None and not np.array_equal(by_count, by_group):
            raise ValueError(
                f"n_reference={self.n_reference} disagrees with groups: the first "
                f"{self.n_reference} rows are not exactly the traversal of the "
                "first row. Pass only one of them."
            )
        return by_group


def refit_on_reference(search, X, y, groups=None, *, metric=None):
    """Fit the best setting of a search on the reference rows only.

    Parameters
    ----------
    search : fitted GridSearchCV or RandomizedSearchCV
        Run with ``cv=TraversalSplit(...)``, preferably ``refit=False``.

    X : array-like of shape (n_samples, n_features)
        The stacked ``[reference; query]`` data the search was fitted on.

    y : array-like of shape (n_samples,)
        Place index of each row.

    groups : array-like of shape (n_samples,), default=None
        Traversal of each row, when the splitter uses groups.

    metric : str, default=None
        With multi-metric scoring and ``refit=False``, the scoring key whose
        best rank picks the setting. Otherwise ``search.best_params_`` is used.

    Returns
    -------
    estimator : estimator
        A clone of ``search.estimator`` with the best parameters, fitted on
        the training rows of the first split: the reference traversal.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn.model_selection import GridSearchCV
    >>> from sklearn.neighbors import KNeighborsClassifier
    >>> from skdroso.model_selection import TraversalSplit, refit_on_reference
    >>> X_ref = np.arange(5.0).reshape(-1, 1)
    >>> X, y = np.vstack([X_ref, X_ref + 0.2]), np.r_[np.arange(5), np.arange(5)]
    >>> search = GridSearchCV(KNeighborsClassifier(), {"n_neighbors": [1, 2]},
    ...                       cv=TraversalSplit(n_reference=5), refit=False)
    >>> model = refit_on_reference(search.fit(X, y), X, y)
    >>> model.n_neighbors, model.n_samples_fit_
    (1, 5)
    """
    if not isinstance(search.cv, TraversalSplit):
        raise ValueError(
            "refit_on_reference needs a search run with cv=TraversalSplit(...); "
            f"got cv={search.cv!r}."
        )
    if metric is None:
        if not hasattr(search, "best_params_"):
            raise ValueError(
                "The search has no best_params_ (multi-metric scoring with "
                "refit=False): pass metric=<scoring key>."
            )
        params = search.best_params_
    else:
        key = f"rank_test_{metric}"
        if key not in search.cv_results_:
            known = sorted(k[len("rank_test_") :] for k in search.cv_results_
                           if k.startswith("rank_test_"))
            raise ValueError(
                f"metric={metric!r} is not a scoring key of the search; pass one "
                f"of {known}."
            )
        ranks = search.cv_results_[key]
        params = search.cv_results_["params"][int(np.argmin(ranks))]
    reference, _ = next(search.cv.split(X, y, groups))
    return (
        clone(search.estimator)
        .set_params(**params)
        .fit(_safe_indexing(X, reference), _safe_indexing(y, reference))
    )
