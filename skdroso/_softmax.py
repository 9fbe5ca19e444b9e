"""Training of the softmax fully connected layer on binary fly codes.

The layer computes ``logits = O @ W + b`` and is trained by minimising the
(sample-weighted) softmax cross-entropy with Adam (Kingma and Ba, 2015) over
shuffled mini-batches, as the paper's stochastic FC training. Everything random
(initial weights, the order of samples) comes from the ``RandomState`` passed
in, whose stream numpy keeps stable across versions.

Cost: each epoch touches every (sample, class, neuron) triple once, that is
``n_samples * n_classes * n_neurons`` multiply-adds for the forward pass and as
many for the gradient, whatever the batch size.
"""

import numpy as np
import scipy.sparse as sp


def softmax(logits):
    """Row-wise softmax, computed in place-safe float arithmetic.

    Parameters
    ----------
    logits : ndarray of shape (n_samples, n_classes)

    Returns
    -------
    proba : ndarray of shape (n_samples, n_classes)
        Rows sum to 1.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._softmax import softmax
    >>> softmax(np.array([[0.0, 0.0], [0.0, np.log(3.0)]]))
    array([[0.5 , 0.5 ],
           [0.25, 0.75]])
    """
    shifted = logits - logits.max(axis=1, keepdims=True)
    np.exp(shifted, out=shifted)
    shifted /= shifted.sum(axis=1, keepdims=True)
    return shifted


def _init_layer(n_neurons, n_classes, rng):
    # the default of a torch.nn.Linear layer, as the paper's FC layer
    bound = 1.0 / np.sqrt(n_neurons)
    W = rng.uniform(-bound, bound, size=(n_neurons, n_classes)).astype(np.float32)
    b = rng.uniform(-bound, bound, size=n_classes).astype(np.float32)
    return W, b


class _Adam:
    """Adam update of a list of float32 parameter arrays, in place."""

    def __init__(self, params, learning_rate, beta1=0.9, beta2=0.999, eps=1e-8):
        self.params = params
        self.learning_rate = learning_rate
        self.beta1, self.beta2, self.eps = beta1, beta2, eps
        self.m = [np.zeros_like(p) for p in params]
        self.v = [np.zeros_like(p) for p in params]
        self.t = 0

    def step(self, grads):
        self.t += 1
        correction1 = 1.0 - self.beta1**self.t
        correction2 = 1.0 - self.beta2**self.t
        step = self.learning_rate * np.sqrt(correction2) / correction1
        for p, g, m, v in zip(self.params, grads, self.m, self.v):
            m *= self.beta1
            m += (1.0 - self.beta1) * g
            v *= self.beta2
            v += (1.0 - self.beta2) * (g * g)
            p -= step * m / (np.sqrt(v) + self.eps)


def train_softmax_layer(
    O,
    y_index,
    n_classes,
    *,
    sample_weight,
    learning_rate,
    max_iter,
    batch_size,
    softmax_rows,
    alpha,
    rng,
):
    """Fit ``W`` and ``b`` of a softmax layer on binary codes with Adam.

    Two schedules:

    - ``batch_size=None`` (full batch): one Adam step per epoch on the gradient
      of the mean loss over all samples. The gradient with respect to the
      logits is ``w_i (P_i - Y_i) / n``; its target part ``O^T Y`` is computed
      exactly (linear in the number of samples), and its softmax part
      ``O^T P`` exactly when ``n_samples <= softmax_rows``, else estimated
      without bias from ``softmax_rows`` rows drawn at each step, so a step
      costs ``softmax_rows * n_classes * n_neurons``: linear, not quadratic,
      in the number of places.
    - ``batch_size=k``: shuffled mini-batches of ``k`` samples per step.

    Parameters
    ----------
    O : ndarray of shape (n_samples, n_neurons)
        Binary codes (bool or float).
    y_index : ndarray of shape (n_samples,), dtype int
        Class index of each sample, in ``[0, n_classes)``.
    n_classes : int
        Number of classes (output columns).
    sample_weight : ndarray of shape (n_samples,) or None
        Weight of each sample's cross-entropy term; ``None`` means all ones.
    learning_rate : float
        Adam step size.
    max_iter : int
        Number of epochs.
    batch_size : int or None
        Samples per step; ``None`` for full-batch steps.
    softmax_rows : int
        Rows of the softmax part of a full-batch gradient (see above).
    alpha : float
        L2 penalty on ``W`` (``alpha / 2 * ||W||^2`` added to the mean loss).
    rng : numpy.random.RandomState
        Source of the initial weights, the sample order and the sampled rows.

    Returns
    -------
    W : ndarray of shape (n_neurons, n_classes), float32
    b : ndarray of shape (n_classes,), float32
    loss_curve : list of float
        Mean weighted training loss of each epoch (over the rows used).
    """
    O = np.asarray(O, dtype=np.float32)
    n_samples, n_neurons = O.shape
    if sample_weight is None:
        sample_weight = np.ones(n_samples, dtype=np.float32)
    sample_weight = np.asarray(sample_weight, dtype=np.float32)
    W, b = _init_layer(n_neurons, n_classes, rng)
    optimizer = _Adam([W, b], learning_rate)
    if batch_size is None:
        steps = _full_batch_steps(O, y_index, n_classes, sample_weight, softmax_rows, rng)
    else:
        steps = _mini_batch_steps(O, y_index, sample_weight, batch_size, rng)
    loss_curve = []
    for _ in range(max_iter):
        epoch_loss = 0.0
        for gradient in steps(W, b):
            grad_W, grad_b, loss = gradient
            if alpha:
                grad_W += alpha * W
            optimizer.step([grad_W, grad_b])
            epoch_loss += loss
        loss_curve.append(epoch_loss)
    return W, b, loss_curve


def _softmax_part(O_rows, y_rows, w_rows, W, b, scale):
    """Gradient of ``scale * sum_i w_i * CE_i`` without its target part, and the loss."""
    proba = softmax(O_rows @ W + b)
    r = np.arange(len(y_rows))
    loss = scale * float(-(w_rows * np.log(proba[r, y_rows] + 1e-12)).sum())
    proba *= (scale * w_rows)[:, None]
    return O_rows.T @ proba, proba.sum(axis=0), loss


def _full_batch_steps(O, y_index, n_classes, sample_weight, softmax_rows, rng):
    n_samples = len(O)
    target_W, target_b = _target_part(O, y_index, sample_weight / n_samples, n_classes)

    def steps(W, b):
        if n_samples <= softmax_rows:
            rows = slice(None)
            scale = 1.0 / n_samples
        else:
            rows = np.sort(rng.permutation(n_samples)[:softmax_rows])
            scale = 1.0 / softmax_rows
        grad_W, grad_b, loss = _softmax_part(
            O[rows], y_index[rows], sample_weight[rows], W, b, scale
        )
        yield grad_W - target_W, grad_b - target_b, loss

    return steps


def _mini_batch_steps(O, y_index, sample_weight, batch_size, rng):
    n_samples = len(O)
    batch = min(batch_size, n_samples)

    def steps(W, b):
        order = rng.permutation(n_samples)
        for start in range(0, n_samples, batch):
            idx = order[start : start + batch]
            yb, wb = y_index[idx], sample_weight[idx]
            scale = 1.0 / len(idx)
            grad_W, grad_b, loss = _softmax_part(O[idx], yb, wb, W, b, scale)
            target_W, target_b = _target_part(O[idx], yb, scale * wb, W.shape[1])
            yield grad_W - target_W, grad_b - target_b, loss * len(idx) / n_samples

    return steps


def _target_part(O_rows, y_rows, weights, n_classes):
    """``sum_i weights_i * outer(O_i, onehot(y_i))`` and ``sum_i weights_i * onehot(y_i)``.

    One sparse product, linear in the number of rows.
    """
    onehot = sp.csr_matrix(
        (weights, (y_rows, np.arange(len(y_rows)))), shape=(n_classes, len(y_rows))
    )
    target_W = np.asarray((onehot @ O_rows).T, dtype=np.float32)
    target_b = np.bincount(y_rows, weights=weights, minlength=n_classes)
    return target_W, target_b.astype(np.float32)
