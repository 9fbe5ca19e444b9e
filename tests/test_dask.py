"""Training the ensemble on a Dask cluster through joblib (docs: "Scaling").

``VotingDrosoEnsemble.fit`` runs its members through joblib, so any joblib
backend distributes it. Here a small ``dask.distributed.LocalCluster`` started
by the test trains the members, and the fitted ensemble must predict exactly
as one trained locally: member ``k`` depends only on ``random_state`` and
``k``, never on the backend.
"""

from concurrent.futures import ThreadPoolExecutor

import joblib
import numpy as np
import pytest

from skdroso import VotingDrosoEnsemble

distributed = pytest.importorskip(
    "distributed",
    reason="dask[distributed] is not installed (it is in the 'test' and 'dask'"
    " extras: pip install 'skdroso[dask]')",
)

# a hung cluster fails the test instead of blocking the run
_TIMEOUT_S = 120


@pytest.fixture
def dask_client():
    """A two-worker, one-thread-per-worker in-process cluster, closed at the end."""
    cluster = distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=False,
        dashboard_address=None,
    )
    client = distributed.Client(cluster, timeout="30s")
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def _small_traversal():
    rng = np.random.RandomState(0)
    X = rng.rand(30, 64).astype(np.float32)
    y = np.arange(30)
    X_query = X + 0.05 * rng.rand(*X.shape).astype(np.float32)
    return X, y, X_query


def _fit_on_dask(X, y):
    # joblib's configuration is per thread: enter it where the fit runs
    with joblib.parallel_config(backend="dask", wait_for_workers_timeout=30):
        return VotingDrosoEnsemble(n_estimators=4, random_state=0).fit(X, y)


def test_fit_on_dask_cluster_matches_local(dask_client):
    X, y, X_query = _small_traversal()
    with distributed.get_task_stream(dask_client) as tasks:
        with ThreadPoolExecutor(max_workers=1) as pool:
            on_dask = pool.submit(_fit_on_dask, X, y).result(timeout=_TIMEOUT_S)
    local = VotingDrosoEnsemble(n_estimators=4, random_state=0).fit(X, y)

    # the members really ran on the cluster, not in a local fallback
    assert len(tasks.data) >= 1
    assert on_dask.seeds_ == local.seeds_
    np.testing.assert_array_equal(on_dask.predict(X_query), local.predict(X_query))
    np.testing.assert_array_equal(
        on_dask.decision_function(X_query), local.decision_function(X_query)
    )
    for remote_member, local_member in zip(on_dask.estimators_, local.estimators_):
        np.testing.assert_array_equal(remote_member.weights_, local_member.weights_)
