"""
================
The fly encoding
================

DrosoNet does not learn from pixels: it learns from a binary *code* of each
image. Each of its 192 neurons sums a fixed random 10% of the pixels
(``F = X @ H``), and the half of the neurons with the highest sums fire
(``O = 1``). This example draws the code of an image and shows that the
codes of the same place seen twice agree more than those of different places.
"""

# %%
# One image and its code
# ----------------------
import matplotlib.pyplot as plt
import numpy as np

from skdroso import DrosoNetClassifier
from skdroso.datasets import make_traversals
from skdroso.preprocessing import ImagePreprocessor

data = make_traversals(n_places=60, conditions="mild", random_state=0)
preprocessor = ImagePreprocessor().fit()
X_reference = preprocessor.transform(data.X_reference)
X_query = preprocessor.transform(data.X_query)

# fit draws the projection H from random_state; encode applies it
clf = DrosoNetClassifier(random_state=0).fit(X_reference, data.y_reference)
codes_reference = clf.encode(X_reference)
codes_query = clf.encode(X_query)
print(f"{clf.n_neurons} neurons, {clf.n_connections_} of {X_reference.shape[1]} "
      f"pixels each, {clf.n_active_} ones per code")

place, other = 20, 45
fig, axes = plt.subplots(2, 3, figsize=(8, 3.6), width_ratios=[1, 1, 1.1])
for row, (name, images, rows, codes) in enumerate([
    ("reference", data.X_reference, X_reference, codes_reference),
    ("query", data.X_query, X_query, codes_query),
]):
    axes[row, 0].imshow(images[place])
    axes[row, 0].set_title(f"{name} image, place {place}", fontsize=9)
    axes[row, 1].imshow(rows[place].reshape(32, 64), cmap="gray")
    axes[row, 1].set_title("64 x 32 grey, patch-normalised", fontsize=9)
    axes[row, 2].imshow(codes[place].reshape(12, 16), cmap="Greys", vmin=0, vmax=1)
    axes[row, 2].set_title("code: 192 neurons, 96 ones", fontsize=9)
for ax in axes.flat:
    ax.set_xticks([])
    ax.set_yticks([])
fig.tight_layout()

# %%
# Codes of the same place agree
# -----------------------------
# The share of neurons that fire in both codes (1 for identical codes, 0.5
# expected for unrelated ones) is high on the diagonal: the same place in the
# reference and in the query traversal, under changed conditions.
agreement = codes_reference.astype(float) @ codes_query.T.astype(float) / clf.n_active_
same = np.diag(agreement).mean()
different = agreement[~np.eye(len(agreement), dtype=bool)].mean()
print(f"ones in common: same place {same:.2f}, different places {different:.2f}")
print(f"place {place} vs place {other}: {agreement[place, other]:.2f}")

fig, ax = plt.subplots(figsize=(4.6, 3.8))
image = ax.imshow(agreement, cmap="viridis", vmin=0.3, vmax=1)
ax.set(xlabel="query place", ylabel="reference place",
       title="Share of ones in common")
fig.colorbar(image, ax=ax)
fig.tight_layout()
plt.show()

# %%
# Harder conditions
# -----------------
# Under the stronger changes of the default conditions the codes of a place
# agree less. One DrosoNet is a weak place recogniser: this is why the
# ensemble trains many, each with its own projection, and lets them vote.
hard = make_traversals(n_places=60, random_state=0)
codes_a = clf.encode(preprocessor.transform(hard.X_reference)).astype(float)
codes_b = clf.encode(preprocessor.transform(hard.X_query)).astype(float)
hard_agreement = codes_a @ codes_b.T / clf.n_active_
print(f"default conditions: same place {np.diag(hard_agreement).mean():.2f}, "
      f"different places {hard_agreement[~np.eye(60, dtype=bool)].mean():.2f}")
