"""The measuring helpers behind ``python -m skdroso bench`` and benchmarks/."""

import pickle

import numpy as np
import pytest
from sklearn.neighbors import KNeighborsClassifier

from skdroso import DrosoNetClassifier
from skdroso._bench import NearestReferenceClassifier, model_size, peer_models


def test_nearest_reference_scores_are_the_best_cosine_per_place():
    # several references a place: each place's score is its closest reference
    rng = np.random.default_rng(0)
    X = rng.standard_normal((30, 12))
    y = rng.choice(["a", "b", "c", "d"], 30)
    queries = rng.standard_normal((7, 12))
    model = NearestReferenceClassifier().fit(X, y)
    scores = model.decision_function(queries)
    unit = X / np.linalg.norm(X, axis=1, keepdims=True)
    q = queries / np.linalg.norm(queries, axis=1, keepdims=True)
    for i in range(len(queries)):
        for k, place in enumerate(model.classes_):
            best = max(float(q[i] @ unit[j]) for j in np.flatnonzero(y == place))
            assert scores[i, k] == pytest.approx(best - 1, abs=1e-6)
    cosine = KNeighborsClassifier(n_neighbors=1, metric="cosine").fit(X, y)
    np.testing.assert_array_equal(model.predict(queries), cosine.predict(queries))


def test_model_size_of_a_peer_is_its_pickle():
    rng = np.random.default_rng(0)
    X, y = rng.random((20, 16)), np.arange(20)
    peer = NearestReferenceClassifier().fit(X, y)
    n_bytes = len(pickle.dumps(peer, protocol=pickle.HIGHEST_PROTOCOL))
    assert model_size(peer) == (n_bytes, "pickle")
    fly = DrosoNetClassifier(n_neurons=8, max_iter=2).fit(X, y)
    assert model_size(fly)[0] > 8 * 20  # the skdroso.io file: its int8 weights at least


def test_bagging_peer_members_see_every_place():
    # one image a place: a bootstrap would hide places from members
    bagging = peer_models(n_estimators=3, n_components=8, random_state=0)["sklearn bagging (3)"]
    rng = np.random.default_rng(0)
    X, y = rng.random((15, 32)), np.arange(15)
    bagging.fit(X, y)
    assert all(len(member.classes_) == 15 for member in bagging.estimators_)
    assert bagging.decision_function(X).shape == (15, 15)
