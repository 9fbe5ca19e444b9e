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
    alpha,
    rng,
):
    """Fit ``W`` and ``b`` of a softmax layer on binary codes with Adam.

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
        Number of epochs (passes over the shuffled samples).
    batch_size : int or None
        Samples per step; ``None`` uses all samples (full-batch training).
    alpha : float
        L2 penalty on ``W`` (``alpha / 2 * ||W||^2`` added to the mean loss).
    rng : numpy.random.RandomState
        Source of the initial weights and of the sample order.

    Returns
    -------
    W : ndarray of shape (n_neurons, n_classes), float32
    b : ndarray of shape (n_classes,), float32
    loss_curve : list of float
        Mean weighted training loss of each epoch.
    """
    O = np.asarray(O, dtype=np.float32)
    n_samples, n_neurons = O.shape
    if sample_weight is None:
        sample_weight = np.ones(n_samples, dtype=np.float32)
    sample_weight = np.asarray(sample_weight, dtype=np.float32)
    W, b = _init_layer(n_neurons, n_classes, rng)
    optimizer = _Adam([W, b], learning_rate)
    batch = n_samples if batch_size is None else min(batch_size, n_samples)
    rows = np.arange(batch)
    loss_curve = []
    for _ in range(max_iter):
        order = rng.permutation(n_samples)
        epoch_loss = 0.0
        for start in range(0, n_samples, batch):
            idx = order[start : start + batch]
            Ob, yb, wb = O[idx], y_index[idx], sample_weight[idx]
            proba = softmax(Ob @ W + b)
            r = rows[: len(idx)]
            epoch_loss += float(-(wb * np.log(proba[r, yb] + 1e-12)).sum())
            # gradient of mean_i w_i * CE_i with respect to the logits
            proba[r, yb] -= 1.0
            proba *= (wb / len(idx))[:, None]
            grad_W = Ob.T @ proba
            if alpha:
                grad_W += alpha * W
            optimizer.step([grad_W, proba.sum(axis=0)])
        loss_curve.append(epoch_loss / n_samples)
    return W, b, loss_curve
