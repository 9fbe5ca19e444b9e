"""The full-batch trainer: exact gradient up to ``softmax_rows`` places, cycled blocks above."""

import numpy as np
import pytest

from skdroso._core.training import _full_batch_steps, _mini_batch_steps, train_softmax_layer


def _net(step):
    """A schedule's step as ``(gradient of W, gradient of b, loss)``, less its target parts."""
    grad_W, minus_W, grad_b, minus_b, loss = step
    return grad_W - minus_W, grad_b - minus_b, loss


def _codes(n_samples, n_neurons, seed=0):
    rng = np.random.RandomState(seed)
    return (rng.rand(n_samples, n_neurons) > 0.5).astype(np.float32)


def _exact_gradient(O, y, n_classes, w, W, b):
    """Gradient of ``mean_i w_i CE_i`` in float64, written from the formula.

    The softmax is written out here too (not the package's): a softmax whose
    rows do not sum to 1 must not pass for the reference.
    """
    O64 = O.astype(np.float64)
    logits = O64 @ W + b
    E = np.exp(logits - logits.max(axis=1, keepdims=True))
    P = E / E.sum(axis=1, keepdims=True)
    P[np.arange(len(y)), y] -= 1.0
    P *= (w / len(y))[:, None]
    return O64.T @ P, P.sum(axis=0)


def _layer(n_neurons, n_classes, seed=1):
    rng = np.random.RandomState(seed)
    W = rng.uniform(-0.5, 0.5, (n_neurons, n_classes)).astype(np.float32)
    return W, rng.uniform(-0.5, 0.5, n_classes).astype(np.float32)


@pytest.mark.parametrize("n_samples", [10, 1024])
def test_full_batch_gradient_is_exact_up_to_softmax_rows(n_samples):
    O, y = _codes(n_samples, 24), np.arange(n_samples)
    w = np.random.RandomState(2).rand(n_samples).astype(np.float32)
    W, b = _layer(24, n_samples)
    steps = _full_batch_steps(O, y, n_samples, w, 1024, np.random.RandomState(0))
    (grad_W, grad_b, _), = map(_net, steps(W, b))
    exact_W, exact_b = _exact_gradient(O, y, n_samples, w, W, b)
    np.testing.assert_allclose(grad_W, exact_W, rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(grad_b, exact_b, rtol=1e-4, atol=1e-7)


def test_exact_gradient_over_many_rows_is_computed_in_blocks():
    """softmax_rows >= n_samples is exact however many rows (no n x n temporary)."""
    n = 2500
    O, y = _codes(n, 8), np.arange(n)
    w = np.ones(n, dtype=np.float32)
    W, b = _layer(8, n)
    steps = _full_batch_steps(O, y, n, w, n, np.random.RandomState(0))
    (grad_W, grad_b, _), = map(_net, steps(W, b))
    exact_W, exact_b = _exact_gradient(O, y, n, w, W, b)
    np.testing.assert_allclose(grad_W, exact_W, rtol=1e-3, atol=1e-6)
    np.testing.assert_allclose(grad_b, exact_b, rtol=1e-3, atol=1e-6)


def test_cycled_blocks_of_one_pass_average_to_the_exact_gradient():
    """Above softmax_rows, one pass visits every row once: its steps average to exact."""
    n, rows, n_classes = 48, 16, 40  # 3 blocks of 16 rows
    O, y = _codes(n, 12), np.arange(n) % n_classes
    w = np.random.RandomState(3).rand(n).astype(np.float32)
    W, b = _layer(12, n_classes)
    steps = _full_batch_steps(O, y, n_classes, w, rows, np.random.RandomState(0))
    grads = [_net(next(steps(W, b))) for _ in range(3)]
    exact_W, exact_b = _exact_gradient(O, y, n_classes, w, W, b)
    np.testing.assert_allclose(sum(g[0] for g in grads) / 3, exact_W, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(sum(g[1] for g in grads) / 3, exact_b, rtol=1e-4, atol=1e-6)


def test_mini_batch_steps_follow_the_exact_gradient_of_each_batch():
    """Every mini-batch step is the exact gradient of its batch's mean loss."""
    n, batch, n_classes = 20, 8, 6
    O, y = _codes(n, 10), np.arange(n) % n_classes
    w = np.random.RandomState(4).rand(n).astype(np.float32)
    W, b = _layer(10, n_classes)
    steps = list(map(_net, _mini_batch_steps(O, y, w, batch, np.random.RandomState(0))(W, b)))
    order = np.random.RandomState(0).permutation(n)  # the same draw as the steps
    assert len(steps) == 3  # batches of 8, 8 and 4
    for k, (grad_W, grad_b, _) in enumerate(steps):
        rows = order[k * batch : (k + 1) * batch]
        exact_W, exact_b = _exact_gradient(O[rows], y[rows], n_classes, w[rows], W, b)
        np.testing.assert_allclose(grad_W, exact_W, rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(grad_b, exact_b, rtol=1e-4, atol=1e-6)


def _train(O, y, n_classes, **params):
    settings = dict(sample_weight=None, learning_rate=0.05, max_iter=60, batch_size=None,
                    softmax_rows=1024, alpha=0.0, rng=np.random.RandomState(0))
    settings.update(params)
    return train_softmax_layer(O, y, n_classes, **settings)


def test_mini_batch_training_learns_the_places():
    n = 40
    O, y = _codes(n, 32), np.arange(n)
    W, b, _ = _train(O, y, n, batch_size=8)
    assert np.mean(np.argmax(O @ W + b, axis=1) == y) > 0.9


def test_alpha_is_the_l2_penalty_of_the_weights():
    """The penalty's gradient alpha * W is in every step: larger alpha, smaller weights."""
    n = 30
    O, y = _codes(n, 16), np.arange(n)
    norms = [np.linalg.norm(_train(O, y, n, alpha=alpha)[0]) for alpha in (0.0, 0.1, 10.0)]
    assert norms[0] > norms[1] > norms[2]
    assert norms[2] < 0.2 * norms[0]
    # with and without mini-batches
    assert np.linalg.norm(_train(O, y, n, alpha=10.0, batch_size=8)[0]) < 0.2 * norms[0]
