"""
========
The vote
========

Each DrosoNet of a :class:`~skdroso.VotingDrosoEnsemble` scores every place.
Member ``d`` keeps its softmax scores only inside a window of ``r`` places
either side of its own best place ``p^d`` (``v^d``), the windows of all
members are summed (``f``), and the place with the highest sum wins. One
wrong member cannot carry the vote: its window falls where few others are.
"""

# %%
# An ensemble and one query
# -------------------------
import matplotlib.pyplot as plt
import numpy as np

from skdroso import VotingDrosoEnsemble
from skdroso.datasets import make_traversals
from skdroso.preprocessing import ImagePreprocessor

data = make_traversals(n_places=100, random_state=0)
preprocessor = ImagePreprocessor().fit()
X_reference = preprocessor.transform(data.X_reference)
X_query = preprocessor.transform(data.X_query)

ensemble = VotingDrosoEnsemble(n_estimators=8, vote_range=5, random_state=0)
ensemble.fit(X_reference, data.y_reference)
r = ensemble.vote_range_

# scores s^d of every member, shape (n_members, n_queries, n_places)
scores = np.stack([member.predict_proba(X_query) for member in ensemble.estimators_])
member_best = scores.argmax(axis=2)
votes = ensemble.predict(X_query)

# a query the vote gets right (within one place) that most members get wrong,
# with at least 3 members whose windows reach the true place
off = np.abs(member_best - data.y_query)
members_wrong = (off > 1).sum(axis=0)
covering = (off <= r).sum(axis=0)
vote_right = np.abs(votes - data.y_query) <= 1
query = int(np.argmax(np.where(vote_right & (covering >= 3), members_wrong, -1)))
truth = data.y_query[query]
print(f"query {query}: true place {truth}, vote {votes[query]}, "
      f"{members_wrong[query]} of {len(scores)} members more than 1 place off")

# %%
# Windows and the summed score
# ----------------------------
# Grey: a member's full score vector ``s^d``; colour: the part ``v^d`` inside
# its window ``[p^d - r, p^d + r]``; bottom: ``f``, the sum of the windows.
places = np.arange(scores.shape[2])
fig, axes = plt.subplots(len(scores) + 1, 1, figsize=(8, 8), sharex=True,
                         height_ratios=[1] * len(scores) + [2])
for d, ax in enumerate(axes[:-1]):
    s, p = scores[d, query], member_best[d, query]
    inside = np.abs(places - p) <= r
    ax.fill_between(places, s, step="mid", color="0.8")
    ax.fill_between(places, np.where(inside, s, 0), step="mid", color=f"C{d % 10}")
    ax.axvspan(max(0, p - r) - 0.5, min(places[-1], p + r) + 0.5, color=f"C{d % 10}",
               alpha=0.12)
    ax.axvline(truth, color="k", lw=0.8, ls=":")
    ax.set_yticks([])
    ax.set_ylabel(f"$v^{{{d + 1}}}$", rotation=0, ha="right", va="center")
windows = np.abs(places - member_best[:, query, None]) <= r
f = np.where(windows, scores[:, query], 0).sum(axis=0)
assert np.allclose(f / f.sum(), ensemble.predict_proba(X_query[[query]])[0], atol=1e-5)
axes[-1].fill_between(places, f, step="mid", color="k", alpha=0.7)
axes[-1].axvline(truth, color="k", lw=0.8, ls=":", label=f"true place {truth}")
axes[-1].plot(votes[query], f.max(), "v", color="C3",
             label=f"vote: place {votes[query]}")
axes[-1].set(ylabel="$f$", xlabel="place")
axes[-1].legend(loc="upper right", fontsize=8)
fig.suptitle(f"Range vote of 8 DrosoNets, r = {r} places")
fig.tight_layout()
plt.show()

# %%
# The same vote, by the ensemble
# ------------------------------
# ``decision_function`` is ``f / n_estimators`` and ``predict`` its argmax,
# so the figure is exactly what the ensemble computes.
print(np.allclose(ensemble.decision_function(X_query[[query]])[0], f / len(scores),
                  atol=1e-6))
