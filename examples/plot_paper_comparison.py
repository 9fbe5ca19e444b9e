"""
=============================
FlyNet, DrosoNet and the vote
=============================

The comparison of the paper's figures: precision-recall curves of FlyNet,
one DrosoNet and a voting ensemble of 64 DrosoNets, trained on a reference
traversal and tested on a query traversal of the same route, with a
tolerance of one place either side ("within 3 frames").

The example runs on the Nordland railway (summer reference, winter query)
when the traversals of ``../shared/data`` are there, otherwise on the
synthetic route of :func:`~skdroso.datasets.make_traversals`; the title of
the figure says which. To keep the gallery quick it uses 300 places (Nordland
places 1000-1299); the benchmarks of :doc:`/results` use places 1000-1999.
"""

# %%
# The data
# --------
import time
from pathlib import Path

import matplotlib.pyplot as plt
from sklearn.pipeline import make_pipeline

from skdroso import DrosoNetClassifier, FlyNetClassifier, VotingDrosoEnsemble
from skdroso.datasets import load_traversal_pair, make_traversals
from skdroso.metrics import (
    SequentialPRDisplay,
    make_sequential_pr_scorer,
    recall_at_1,
)
from skdroso.preprocessing import ImagePreprocessor


def find_nordland():
    """The ``shared/data/nordland`` folder next to the project, or None."""
    for folder in [Path.cwd(), *Path.cwd().parents]:
        nordland = folder / "shared" / "data" / "nordland"
        if (nordland / "summer").is_dir() and (nordland / "winter").is_dir():
            return nordland
    return None


nordland = find_nordland()
if nordland is not None:
    data = load_traversal_pair(
        nordland / "summer", nordland / "winter", places=range(1000, 1300), tolerance=1
    )
    title = "Nordland summer -> winter, places 1000-1299"
else:
    data = make_traversals(n_places=300, random_state=0)
    title = "Synthetic route (make_traversals), 300 places; Nordland not found"
print(title)

# %%
# Three models, one preprocessing
# -------------------------------
models = {
    "FlyNet": FlyNetClassifier(random_state=0),
    "DrosoNet": DrosoNetClassifier(random_state=0),
    "Voting, 64 DrosoNets": VotingDrosoEnsemble(n_estimators=64, random_state=0),
}
pr_auc = make_sequential_pr_scorer(tolerance=1)
queries_auc = make_sequential_pr_scorer(tolerance=1, recall="queries")

fig, ax = plt.subplots(figsize=(6, 5))
print(f"{'model':<22}{'recall@1':>9}{'PR-AUC':>8}{'(queries)':>10}{'fit s':>7}")
for name, classifier in models.items():
    model = make_pipeline(ImagePreprocessor(), classifier)
    start = time.perf_counter()
    model.fit(data.X_reference, data.y_reference)
    fit_time = time.perf_counter() - start
    recall = recall_at_1(data.y_query, model.predict(data.X_query), tolerance=1)
    print(f"{name:<22}{recall:9.3f}{pr_auc(model, data.X_query, data.y_query):8.3f}"
          f"{queries_auc(model, data.X_query, data.y_query):10.3f}{fit_time:7.1f}")
    SequentialPRDisplay.from_estimator(
        model, data.X_query, data.y_query, tolerance=1, name=name, ax=ax
    )
ax.set_title(title, fontsize=10)
ax.legend(loc="upper right", fontsize=9)
plt.show()

# %%
# The PR-AUC printed and drawn is the paper's (recall over correct matches,
# see :doc:`/user_guide/evaluation`); "(queries)" is the area under the VPR
# tutorial's curve, whose recall is over all queries and ends at recall@1.
