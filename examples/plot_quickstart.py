"""
==========
Quickstart
==========

Train a voting ensemble of DrosoNets on a reference traversal, place the
images of a query traversal, and measure it: recall@1 and the sequential
precision-recall curve, with a tolerance of one place.
"""

# %%
# Data: two traversals of a synthetic route
# -----------------------------------------
# :func:`~skdroso.datasets.make_traversals` moves a camera over the sample
# images of scikit-learn. The reference traversal is the clean crops, the
# query traversal the same 200 places under other light, contrast, noise,
# blur and a small viewpoint shift. Labels are place indices along the route.
import matplotlib.pyplot as plt
from sklearn.pipeline import make_pipeline

from skdroso import VotingDrosoEnsemble
from skdroso.datasets import make_traversals
from skdroso.metrics import SequentialPRDisplay, recall_at_1
from skdroso.preprocessing import ImagePreprocessor

data = make_traversals(n_places=200, random_state=0)

fig, axes = plt.subplots(2, 4, figsize=(8, 2.4))
for column, place in enumerate([0, 60, 120, 180]):
    axes[0, column].imshow(data.X_reference[place])
    axes[1, column].imshow(data.X_query[place])
    axes[0, column].set_title(f"place {place}", fontsize=9)
for ax in axes.flat:
    ax.set_axis_off()
axes[0, 0].text(-8, 16, "reference", rotation=90, va="center", ha="right", fontsize=9)
axes[1, 0].text(-8, 16, "query", rotation=90, va="center", ha="right", fontsize=9)
fig.tight_layout()

# %%
# A pipeline: images to pixel rows to places
# ------------------------------------------
# :class:`~skdroso.preprocessing.ImagePreprocessor` turns each image into 2048
# grey, patch-normalised pixels; the ensemble trains 32 DrosoNets on them,
# one class per place.
model = make_pipeline(
    ImagePreprocessor(), VotingDrosoEnsemble(n_estimators=32, random_state=0)
)
model.fit(data.X_reference, data.y_reference)
y_pred = model.predict(data.X_query)
print(f"recall@1 within 1 place: {recall_at_1(data.y_query, y_pred, tolerance=1):.3f}")

# %%
# Precision and recall
# --------------------
# The confidence of each prediction is its best vote score. Accepting only the
# most confident predictions trades recall for precision; the area under the
# curve is the PR-AUC the paper reports (recall over correct matches).
display = SequentialPRDisplay.from_estimator(
    model, data.X_query, data.y_query, tolerance=1, name="32 DrosoNets"
)
display.ax_.set_title("Synthetic route, 200 places")
plt.show()
