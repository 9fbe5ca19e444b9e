"""Training of the softmax fully connected layer on binary fly codes.

The layer computes ``logits = O @ W + b`` and is trained by minimising the
(sample-weighted) softmax cross-entropy with Adam (Kingma and Ba, 2015), in
full-batch steps (DrosoNet's default, measured best) or over shuffled
mini-batches. Everything random (initial weights, the order of samples, the
rows and classes drawn above ``softmax_rows`` samples) comes from the
``RandomState`` passed in, whose stream numpy keeps stable across versions.

The two products of a step, the logits ``O @ W + b`` and the gradient
``O.T @ G``, multiply nothing: the codes are binary, and
:func:`~skdroso._core.kernels.binary_product` adds subset sums of 4 neurons'
(or 4 samples') rows, in one fixed order, so that a fit gives the same bits
on every machine and for any number of threads, compiled or not. Every
schedule reaches them through :class:`_Codes`. The trainer still holds BLAS
to one thread for whatever else of a fit calls it: with several, a busy
machine slowed fits by more than ten times; ensembles get their parallelism
from training members side by side.

Cost: a mini-batch epoch touches every (sample, class, neuron) triple once,
``n_samples * n_classes * n_neurons / 4`` table additions for the forward
pass and as many for the gradient, whatever the batch size: quadratic in the
number of places when each place is one image. A full-batch step is exact
(the same quadratic cost) up to ``softmax_rows`` samples and costs about
``(softmax_rows + 256) * n_classes * n_neurons / 4`` above: linear (see
:func:`train_softmax_layer` and ``docs/scaling.rst``).

The schedules are closures ``steps(W, b)``: the trainer calls one once per
epoch with the layer's arrays, and it yields ``(grad_W, minus_W, grad_b,
minus_b, loss)``, one tuple per Adam step: the gradients are ``grad_W -
minus_W`` and ``grad_b - minus_b`` (the target parts, which Adam's compiled
pass subtracts without a pass of its own). The optimizer updates ``W`` and
``b`` in place between two yields, so a closure reads them afresh at every
step and never keeps a copy; what must outlive an epoch (the blocks still to
visit in a pass) lives in the closure. ``loss`` is the step's share of the epoch's mean loss.
"""

import numpy as np
import scipy.sparse as sp
from scipy.special import logsumexp

from .blas import one_blas_thread
from .kernels import adam_update, binary_product, pack_codes, shifted_exp

# rows of the softmax probabilities held at once by a full-batch step; the
# blocks' gradients add into one array (kernels.binary_product's partial
# sums), so the block size is part of the arithmetic, fixed here. Blocks of
# 256 rows, whose logits, softmax and gradient stay in L2 at 1000 places,
# measured no faster than one block of 1000 (0.344 against 0.338 s of CPU
# for a member's fit, medians of 5)
_BLOCK_ROWS = 1024
# classes drawn to estimate each row's softmax normaliser above softmax_rows rows
_NORMALISER_CLASSES = 256


class _Codes:
    """Binary codes and the trainer's two products on them.

    ``logits(W, b)`` is ``O @ W + b`` and ``gradient(G)`` is ``O.T @ G``
    with ``G.sum(axis=0)`` (the intercepts' gradient, as a row of ones under
    ``O.T``), both by :func:`~skdroso._core.kernels.binary_product` (sums of subset
    sums, no multiplication: the same bits on every machine and thread count).
    Every schedule takes its rows with ``codes[rows]``, so that all of them
    run the same two products. ``values`` is the float32 0/1 array, for the
    sparse target part and the own logits.
    """

    def __init__(self, values, packed=None):
        self.values = values
        self._packed = packed  # pack_codes(values), packed rows are rows of it
        self._packed_T = None

    def __len__(self):
        return len(self.values)

    def __getitem__(self, rows):
        packed = None if self._packed is None else self._packed[rows]
        return _Codes(self.values[rows], packed)

    def logits(self, W, b):
        if self._packed is None:
            self._packed = pack_codes(self.values)
        return binary_product(self._packed, self.values.shape[1], W, b)

    def gradient(self, G, out=None, row_weight=None):
        """``[O.T @ G'; G'.sum(axis=0)]``, ``G' = G * row_weight[:, None]``, added to ``out``."""
        # a row of ones under the transposed codes: the same product sums G's
        # columns, the intercepts' gradient
        if self._packed_T is None:
            ones = np.ones((1, len(self.values)), dtype=np.float32)
            self._packed_T = pack_codes(np.concatenate([self.values.T, ones]))
        return binary_product(
            self._packed_T, len(self.values), G, out=out, row_scale=row_weight
        )


def _as_codes(O):
    """``O`` as :class:`_Codes` (binary codes checked and packed once)."""
    if isinstance(O, _Codes):
        return O
    # C order whatever the codes' layout (the numpy projection returns them
    # transposed): einsum's sums of the own logits depend on it
    O = np.ascontiguousarray(O, dtype=np.float32)
    # packed once: refuses codes that are not binary before any work, and
    # every block of rows takes its packed rows from it
    return _Codes(O, pack_codes(O))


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

    def step(self, grads, minus=None):
        """One step on the gradients ``grads`` (each less its ``minus``, where not None)."""
        self.t += 1
        correction1 = 1.0 - self.beta1**self.t
        correction2 = 1.0 - self.beta2**self.t
        step = self.learning_rate * np.sqrt(correction2) / correction1
        minus = [None] * len(grads) if minus is None else minus
        for p, g, d, m, v in zip(self.params, grads, minus, self.m, self.v):
            adam_update(
                p, np.ascontiguousarray(g, dtype=np.float32), m, v,
                beta1=self.beta1, beta2=self.beta2, step=step, eps=self.eps, minus=d,
            )


def unit_mean_weights(sample_weight):
    """``sample_weight`` as float32 scaled to mean 1 (all ones stay exactly ones).

    In float64: weights of 1e-9 or 1e22 train as ones (a float32 sum could
    overflow or lose the small ones); ``n / n == 1.0`` leaves ones exact.
    """
    sample_weight = np.asarray(sample_weight, dtype=np.float32)
    total = sample_weight.sum(dtype=np.float64)
    if total > 0:
        sample_weight = (sample_weight * np.float64(len(sample_weight) / total)).astype(
            np.float32
        )
    return sample_weight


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
    fixed_mass=None,
):
    """Fit ``W`` and ``b`` of a softmax layer on binary codes with Adam.

    Two schedules:

    - ``batch_size=None`` (full batch): one Adam step per epoch on the gradient
      of the mean loss over all samples. The gradient with respect to the
      logits is ``w_i (P_i - Y_i) / n``; its target part ``O^T Y`` is always
      exact (one sparse product, linear in the number of samples). Its
      softmax part ``O^T P`` is exact when ``n_samples <= softmax_rows``
      (computed ``_BLOCK_ROWS`` rows at a time, so no ``n x n`` temporary
      even when ``softmax_rows`` is raised to get the exact gradient of many
      places). With more samples it is estimated at linear cost in two parts:

      - own-class terms ``P_{i, y_i} O_i``, the largest, for *every* row at
        every step: the own logit is exact and the rest of the row's softmax
        normaliser is estimated without bias from 256 classes drawn at
        random (exact for the rows of the current block);
      - the other classes' terms from one block of at most ``softmax_rows``
        rows, scaled up to all rows. The blocks are a random partition of
        the rows, drawn afresh for each pass and taken in turn, so every row
        is used once per pass (sampling without replacement); at a fixed
        ``W`` the steps of one pass average to the exact part.

      A step then costs about ``(softmax_rows + 256) * n_classes *
      n_neurons / 4`` table additions: linear, not quadratic, in the number
      of places, and ``softmax_rows * n_classes`` floats of memory.
    - ``batch_size=k``: shuffled mini-batches of ``k`` samples per step.

    Parameters
    ----------
    O : ndarray of shape (n_samples, n_neurons)
        Binary codes (bool, or numbers that are all 0 or 1: others are
        refused with a ValueError).
    y_index : ndarray of shape (n_samples,), dtype int
        Class index of each sample, in ``[0, n_classes)``.
    n_classes : int
        Number of classes (output columns).
    sample_weight : ndarray of shape (n_samples,) or None
        Weight of each sample's cross-entropy term; ``None`` means all ones.
        Normalised to mean 1 (all ones stay exactly ones), so the loss, the
        gradient and the fit do not depend on the scale of the weights.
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
    fixed_mass : ndarray of shape (n_samples,) or None, default=None
        For growing a layer (``partial_fit``): the log of each row's softmax
        mass on frozen classes outside the trained columns, so that row ``i``
        is normalised by ``exp(fixed_mass[i]) + sum_c exp(z_ic)`` and the new
        columns are trained against the frozen ones. A row whose class is a
        frozen one has ``y_index == -1``: its loss is ``-log`` of the frozen
        mass, whose gradient pushes the trained columns down on that row.
        None (no frozen classes) is the plain softmax.

    Returns
    -------
    W : ndarray of shape (n_neurons, n_classes), float32
    b : ndarray of shape (n_classes,), float32
    loss_curve : list of float
        Mean weighted cross-entropy of each epoch (over the rows used; the
        L2 penalty is not included). NaN or infinite when the training
        diverged: the caller refuses such a fit.
    """
    O = _as_codes(O)
    n_samples, n_neurons = O.values.shape
    if sample_weight is None:
        sample_weight = np.ones(n_samples, dtype=np.float32)
    sample_weight = unit_mean_weights(sample_weight)
    W, b = _init_layer(n_neurons, n_classes, rng)
    optimizer = _Adam([W, b], learning_rate)
    if batch_size is None:
        steps = _full_batch_steps(
            O, y_index, n_classes, sample_weight, softmax_rows, rng, fixed_mass
        )
    else:
        steps = _mini_batch_steps(O, y_index, sample_weight, batch_size, rng, fixed_mass)
    loss_curve = []
    # a diverging fit overflows: the caller refuses its NaN weights with a clear
    # message, so numpy's warnings from inside the products are only noise
    with one_blas_thread(), np.errstate(over="ignore", invalid="ignore"):
        for _ in range(max_iter):
            epoch_loss = 0.0
            for grad_W, minus_W, grad_b, minus_b, loss in steps(W, b):
                if alpha:
                    # the penalty's gradient after the target part, as it
                    # always was: a subtraction of its own first
                    grad_W -= minus_W
                    grad_W += alpha * W
                    minus_W = None
                # Adam subtracts the target parts in its own pass
                optimizer.step([grad_W, grad_b], [minus_W, minus_b])
                epoch_loss += loss
            loss_curve.append(epoch_loss)
    return W, b, loss_curve


def _softmax_part(O_rows, y_rows, w_rows, W, b, scale, fixed=None, out=None):
    """Gradient of ``scale * sum_i w_i * CE_i`` without its target part, and the loss.

    The gradient is ``(n_neurons + 1, n_classes)``, the intercepts' in its last
    row (see :meth:`_Codes.gradient`), added to ``out`` where given. The
    softmax normalisation of each row is folded into its weight, so the
    ``(n_rows, n_classes)`` array is swept as few times as possible; with a
    frozen mass ``fixed`` (see :func:`train_softmax_layer`) it joins each row's
    normaliser, and rows of frozen classes (``y == -1``) take their own
    probability from it.
    """
    expd, total, rest = _shifted_exp(O_rows, W, b, fixed)
    own_column = expd[np.arange(len(y_rows)), y_rows]
    own = own_column if fixed is None else np.where(y_rows >= 0, own_column, rest)
    own = own / total
    loss = scale * float(-(w_rows * np.log(own + 1e-12)).sum())
    row_weight = ((scale * w_rows) / total).astype(np.float32)
    return O_rows.gradient(expd, out, row_weight), loss


def _shifted_exp(O_rows, W, b, fixed=None):
    """``exp(O W + b - peak)`` of each row, its row sums, and ``exp(fixed - peak)``.

    ``peak`` is each row's largest logit (or its frozen log-mass ``fixed``,
    where larger), so nothing overflows; ``total`` includes the frozen mass
    ``rest`` (None without one).
    """
    expd = O_rows.logits(W, b)
    peak, total = shifted_exp(expd, fixed)
    rest = None
    if fixed is not None:
        rest = np.exp(fixed - peak)
        total += rest
    return expd, total, rest


def _full_batch_steps(O, y_index, n_classes, sample_weight, softmax_rows, rng, fixed=None):
    O = _as_codes(O)
    n_samples = len(O)
    target_W, target_b = _target_part(O.values, y_index, sample_weight / n_samples, n_classes)
    n_blocks = -(-n_samples // softmax_rows)
    pending = []  # blocks of the current pass over the samples, one per step

    # the blocks of rows of an exact step, their codes packed once for every step
    blocks = [O] if n_samples <= _BLOCK_ROWS else [
        O[lo : lo + _BLOCK_ROWS] for lo in range(0, n_samples, _BLOCK_ROWS)
    ]

    def exact_steps(W, b):
        grad_W, grad_b, loss = _blocked_softmax_part(
            blocks, y_index, sample_weight, W, b, 1.0 / n_samples, fixed
        )
        yield grad_W, target_W, grad_b, target_b, loss

    def estimated_steps(W, b):
        if not pending:
            order = rng.permutation(n_samples)
            pending.extend(reversed(np.array_split(order, n_blocks)))
        rows = np.sort(pending.pop())
        own = _own_class_proba(O, y_index, W, b, rng, fixed)
        cross_W, cross_b, own_rows, loss = _cross_part(
            O[rows], y_index[rows], sample_weight[rows], W, b,
            None if fixed is None else fixed[rows],
        )
        own[rows] = own_rows  # exact where the block knows it
        own_W, own_b = _target_part(
            O.values, y_index, own * sample_weight / n_samples, n_classes
        )
        cross_W += own_W
        yield cross_W, target_W, cross_b + own_b, target_b, loss

    return exact_steps if n_blocks == 1 else estimated_steps


def _cross_part(O_rows, y_rows, w_rows, W, b, fixed=None):
    """Softmax part of a block's mean gradient without the own-class terms.

    Returns the gradient (weighted by ``w / n_rows``), each row's exact
    probability of its own class and the block's mean loss. The row
    normalisation of the softmax is folded into the row weights, so the
    ``(n_rows, n_classes)`` array is swept as few times as possible. With a
    frozen mass ``fixed`` (see :func:`train_softmax_layer`) it joins each
    row's normaliser, and rows of frozen classes (``y == -1``) have no own
    column to leave out.
    """
    expd, total, rest = _shifted_exp(O_rows, W, b, fixed)
    r = np.arange(len(y_rows))
    if fixed is None:
        own = expd[r, y_rows] / total
        expd[r, y_rows] = 0.0
    else:
        own = np.where(y_rows >= 0, expd[r, y_rows], rest) / total
        known = y_rows >= 0
        expd[r[known], y_rows[known]] = 0.0
    loss = float(-(w_rows * np.log(own + 1e-12)).sum()) / len(y_rows)
    row_weight = (w_rows / (len(y_rows) * total)).astype(np.float32)
    grad = O_rows.gradient(expd, row_weight=row_weight)
    return grad[:-1], grad[-1], own.astype(np.float32), loss


def _own_class_proba(O, y_index, W, b, rng, fixed=None):
    """Every row's softmax probability of its own class, its normaliser estimated.

    The own logit is exact; the other classes' share of the normaliser is
    estimated without bias from ``_NORMALISER_CLASSES`` classes drawn at random
    (all classes when there are no more), so the cost is linear in the number
    of rows. A frozen mass ``fixed`` (see :func:`train_softmax_layer`) is
    exact: it is the own logit of rows of frozen classes (``y == -1``) and
    joins the other rows' normaliser.
    """
    own_logit, others = _own_and_other_logits(O, y_index, W, b, rng, fixed)
    return np.exp(own_logit - np.logaddexp(own_logit, others)).astype(np.float32)


def log_normaliser(O, y_index, W, b, rng):
    """Estimated ``log sum_c exp(O_i @ W[:, c] + b[c])`` of every row, at linear cost.

    The row's own class ``y_index[i]`` is exact, the others are estimated
    from ``_NORMALISER_CLASSES`` classes drawn at random (exact when there
    are no more), as in the linear-cost full-batch steps. A grown layer uses
    it for the frozen places' share of the normaliser of their own rows.

    Parameters
    ----------
    O : ndarray of shape (n_samples, n_neurons)
    y_index : ndarray of shape (n_samples,), dtype int
    W : ndarray of shape (n_neurons, n_classes)
    b : ndarray of shape (n_classes,)
    rng : numpy.random.RandomState
        Source of the drawn classes.

    Returns
    -------
    log_z : ndarray of shape (n_samples,)

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.training import log_normaliser
    >>> O, W, b = np.eye(2), np.zeros((2, 3)), np.log([1.0, 2.0, 3.0])
    >>> np.exp(log_normaliser(O, np.array([0, 1]), W, b, np.random.RandomState(0)))
    array([6., 6.])
    """
    own_logit, others = _own_and_other_logits(_as_codes(O), y_index, W, b, rng)
    return np.logaddexp(own_logit, others)


def match_logit_scale(W_new, b_new, W_known, b_known, n_active):
    """Map new columns' logits onto the known columns' scale and level.

    A grown layer compares places trained in different problems: the known
    columns in a fit of the known places, the new ones beside them, frozen,
    against another normaliser, other negatives and an unbalanced flow of
    softmax mass (see the "Growing a map" page of the user guide). Their
    logits come out at another temperature and zero, which the softmax and
    the vote read as confidence. Each column ``c`` of a layer on codes of
    ``n_active`` ones has two logits of its own that need no images: its
    *prototype logit* ``A_c``, the bias plus its ``n_active`` largest
    weights (its logit on its place's code), and its *level* ``L_c``, the
    bias plus ``n_active`` times its mean weight (its mean logit on a code
    drawn at random). The new logits are mapped by ``z' = s (z - mean L_new)
    + mean L_known`` with ``s = mean(A - L)_known / mean(A - L)_new``, so
    that both groups have the same mean level and the same mean spread
    between a place's own logit and its level. Differences between new
    columns, and every known column, are unchanged.

    Parameters
    ----------
    W_new : ndarray of shape (n_inputs, n_new)
    b_new : ndarray of shape (n_new,)
        Trained weights and intercepts of the new columns.
    W_known : ndarray of shape (n_inputs, n_known)
    b_known : ndarray of shape (n_known,)
        Float weights and intercepts of the known columns.
    n_active : int
        Ones in each code.

    Returns
    -------
    W : ndarray of shape (n_inputs, n_new), float32
    b : ndarray of shape (n_new,), float32
        The new columns, rescaled and shifted. Unchanged where a group's
        spread is not positive (its columns flat: all weights equal), so
        that no scale exists.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.training import match_logit_scale
    >>> W_known, b_known = np.array([[2.0], [0.0]]), np.array([0.0])
    >>> W, b = match_logit_scale(np.array([[6.0], [2.0]]), np.array([0.0]),
    ...                          W_known, b_known, n_active=1)
    >>> W.ravel(), b
    (array([3., 1.], dtype=float32), array([-1.], dtype=float32))
    """
    top_new, level_new = _prototype_logit_and_level(W_new, b_new, n_active)
    top_known, level_known = _prototype_logit_and_level(W_known, b_known, n_active)
    spread_new = (top_new - level_new).mean()
    spread_known = (top_known - level_known).mean()
    if not (spread_new > 0 and spread_known > 0):
        return np.asarray(W_new, dtype=np.float32), np.asarray(b_new, dtype=np.float32)
    scale = spread_known / spread_new
    W = np.asarray(W_new, dtype=np.float64) * scale
    b = scale * (np.asarray(b_new, dtype=np.float64) - level_new.mean()) + level_known.mean()
    return W.astype(np.float32), b.astype(np.float32)


def _prototype_logit_and_level(W, b, n_active):
    """Each column's logit on its top ``n_active`` inputs, and its mean logit, in float64."""
    W = np.asarray(W, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    n_inputs = W.shape[0]
    top = -np.partition(-W, n_active - 1, axis=0)[:n_active].sum(axis=0)
    return b + top, b + n_active * W.sum(axis=0) / n_inputs


def _own_and_other_logits(O, y_index, W, b, rng, fixed=None):
    """Each row's own logit and the estimated log-sum-exp of its other logits."""
    n_classes = W.shape[1]
    drawn = np.sort(rng.permutation(n_classes)[:_NORMALISER_CLASSES])
    known = y_index >= 0
    y_known = y_index if fixed is None else np.where(known, y_index, 0)
    own_logit = np.einsum("ij,ji->i", O.values, W[:, y_known]) + b[y_known]
    logits = O.logits(W[:, drawn], b[drawn])
    is_own = y_index[:, None] == drawn
    logits[is_own] = -np.inf
    n_others = len(drawn) - is_own.sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        # no other class (a grown layer of one class): -inf, set below
        others = logsumexp(logits, axis=1) + np.log((n_classes - known) / n_others)
    others = np.where(n_others > 0, others, -np.inf)
    if fixed is not None:
        own_logit = np.where(known, own_logit, fixed)
        others = np.where(known, np.logaddexp(others, fixed), others)
    return own_logit, others


def _blocked_softmax_part(blocks, y_index, sample_weight, W, b, scale, fixed=None):
    """:func:`_softmax_part` of all rows, taken in ``blocks`` of consecutive rows.

    The probabilities of a block are ``(block, n_classes)``, never
    ``(n_samples, n_classes)``, so an exact gradient over many places needs no
    quadratic temporary; the blocks' gradients add into one array.
    """
    grad, loss, lo = None, 0.0, 0
    for block in blocks:
        rows = slice(lo, lo + len(block))
        lo += len(block)
        grad, part = _softmax_part(
            block, y_index[rows], sample_weight[rows], W, b, scale,
            None if fixed is None else fixed[rows], out=grad,
        )
        loss += part
    return grad[:-1], grad[-1], loss


def _mini_batch_steps(O, y_index, sample_weight, batch_size, rng, fixed=None):
    O = _as_codes(O)
    n_samples = len(O)
    batch = min(batch_size, n_samples)

    def steps(W, b):
        order = rng.permutation(n_samples)
        for start in range(0, n_samples, batch):
            idx = order[start : start + batch]
            yb, wb = y_index[idx], sample_weight[idx]
            scale = 1.0 / len(idx)
            grad, loss = _softmax_part(
                O[idx], yb, wb, W, b, scale, None if fixed is None else fixed[idx]
            )
            grad_W, grad_b = grad[:-1], grad[-1]
            target_W, target_b = _target_part(O.values[idx], yb, scale * wb, W.shape[1])
            yield grad_W, target_W, grad_b, target_b, loss * len(idx) / n_samples

    return steps


def _target_part(O_rows, y_rows, weights, n_classes):
    """``sum_i weights_i * outer(O_i, onehot(y_i))`` and ``sum_i weights_i * onehot(y_i)``.

    One sparse product, linear in the number of rows. Rows of frozen classes
    (``y == -1``, see :func:`train_softmax_layer`) have no target here.
    """
    if (y_rows < 0).any():
        known = y_rows >= 0
        O_rows, y_rows, weights = O_rows[known], y_rows[known], weights[known]
    onehot = sp.csr_matrix(
        (weights, (y_rows, np.arange(len(y_rows)))), shape=(n_classes, len(y_rows))
    )
    # C order: Adam subtracts it from the gradient in its compiled pass
    target_W = np.ascontiguousarray((onehot @ O_rows).T, dtype=np.float32)
    target_b = np.bincount(y_rows, weights=weights, minlength=n_classes)
    return target_W, target_b.astype(np.float32)
