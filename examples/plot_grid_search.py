"""
================================================
Tuning the vote range and the number of members
================================================

:class:`~sklearn.model_selection.GridSearchCV` tunes a voting ensemble like
any classifier, with three pieces from skdroso:

- :class:`~skdroso.model_selection.TraversalSplit`: train on the reference
  traversal, score on the query traversal (an ordinary K-fold would train and
  test on the same traversal and never see the change of conditions);
- :func:`~skdroso.metrics.make_sequential_pr_scorer`: score by the PR-AUC
  with a frame tolerance;
- ``VotingDrosoEnsemble(memory=...)``: a cache of member fits. Member ``k``
  depends only on ``random_state`` and ``k``, so every setting of
  ``vote_range`` and ``n_estimators`` reuses the members already trained and
  the whole grid costs about one fit of the largest ensemble.

Then :func:`~skdroso.model_selection.refit_on_reference` fits the best setting
on the reference rows only, avoiding the *refit trap*.
"""

# %%
# Stacked data: reference rows, then query rows
# ---------------------------------------------
import tempfile

import matplotlib.pyplot as plt
import numpy as np
from joblib import Memory
from sklearn.base import clone
from sklearn.model_selection import GridSearchCV
from sklearn.pipeline import make_pipeline

from skdroso import VotingDrosoEnsemble
from skdroso.datasets import make_traversals
from skdroso.metrics import SequentialPRDisplay, make_sequential_pr_scorer
from skdroso.model_selection import TraversalSplit, refit_on_reference
from skdroso.preprocessing import ImagePreprocessor

data = make_traversals(n_places=120, random_state=0)
X = np.concatenate([data.X_reference, data.X_query])
y = np.concatenate([data.y_reference, data.y_query])
cv = TraversalSplit(n_reference=len(data.y_reference))

# %%
# The search
# ----------
# ``refit=False``: with ``refit=True``, GridSearchCV would refit the best
# setting on *all* rows of ``X``, query images included, and any score on the
# query afterwards would be on training data.
cache = tempfile.TemporaryDirectory()
model = make_pipeline(
    ImagePreprocessor(),
    VotingDrosoEnsemble(random_state=0, memory=Memory(cache.name, verbose=0)),
)
grid = {
    "votingdrosoensemble__n_estimators": [1, 4, 16, 32],
    "votingdrosoensemble__vote_range": [0, 2, 10, 0.5, None],
}
search = GridSearchCV(
    model, grid, cv=cv, scoring=make_sequential_pr_scorer(tolerance=1), refit=False
)
search.fit(X, y)

scores = search.cv_results_["mean_test_score"]
print("PR-AUC (tolerance 1), rows n_estimators, columns vote_range")
ranges = grid["votingdrosoensemble__vote_range"]
print(" " * 12 + "".join(f"{str(r):>8}" for r in ranges))
for n, row in zip(grid["votingdrosoensemble__n_estimators"], scores.reshape(4, 5)):
    print(f"{n:>11} " + "".join(f"{s:8.3f}" for s in row))
print("best:", search.best_params_)

# %%
# Refit on the reference traversal only
# -------------------------------------
# The cache makes these refits free as well. The worst setting, for
# comparison, is fitted the same way: on the reference rows.
best = refit_on_reference(search, X, y)
worst_params = search.cv_results_["params"][np.argmin(scores)]
worst = clone(model).set_params(**worst_params).fit(data.X_reference, data.y_reference)

fig, ax = plt.subplots()
for estimator, params, name in [(best, search.best_params_, "best"),
                                (worst, worst_params, "worst")]:
    n = params["votingdrosoensemble__n_estimators"]
    r = params["votingdrosoensemble__vote_range"]
    SequentialPRDisplay.from_estimator(
        estimator, data.X_query, data.y_query, tolerance=1, ax=ax,
        name=f"{name}: {n} member{'s' * (n > 1)}, vote_range={r}",
    )
ax.set_title("Query traversal, 120 places")
plt.show()
cache.cleanup()
