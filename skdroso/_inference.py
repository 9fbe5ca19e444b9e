"""Fast inference for one or many fly classifiers at once.

A :class:`FlyStack` holds the projections and output layers of ``n_members``
fly classifiers that share the input width and the classes, laid out so that a
single call encodes every member and computes every member's logits:

- the members' projections are stacked, so one call gives all activations:
  the compiled kernel's lane layout (:mod:`skdroso._kernels`, 2 bytes per
  connection) or, where the kernels did not build, one scipy sparse matrix;
- the int8 weights are stacked into one ``(n_members, n_neurons, n_classes)``
  array. The logits are integer sums of the rows selected by the codes: the
  compiled kernel at any batch size (which also scales and shifts them), or,
  without it, numpy gathers for a few images and one BLAS product per member
  on the integer-valued float32 weights for a batch. All give exactly the
  same integers (see :mod:`skdroso._quantize`) and the same scaled floats, so
  a frame gets the same scores alone or in a batch, with or without the
  compiled kernels.

A single DrosoNet is a stack of one member: there is one inference path.
"""

import numpy as np

from ._encoding import (
    binarize_top,
    fly_projection_indices,
    project,
    stack_projections,
)
from ._kernels import LaneProjection, logits, padded_rows
from ._quantize import INT8_MAX as _INT8_MAX
from ._softmax import softmax

# Integer logits: the compiled kernel is the fastest at every batch size (it
# keeps a block of classes in registers; 64 members of 1000 places: 0.35 ms
# per image alone, 0.16 in chunks of 128 against 0.27 for one BLAS product per
# member). Without the kernels, numpy's gathered row sums beat BLAS up to
# _GATHER_MAX_ROWS images.
_GATHER_MAX_ROWS = 4


class FlyStack:
    """Stacked fly encoders and output layers of several members.

    Parameters
    ----------
    indices : list of ndarray of shape (n_neurons, c)
        Pixel indices of each member's neurons.
    n_features : int
        Input width.
    n_active : int
        Ones per code (the same for every member).
    weights : ndarray of shape (n_members, n_neurons, n_classes)
        int8 weights (quantised members) or float32 weights.
    scale : ndarray of shape (n_members,) or None
        Scale of each member's int8 weights; ``None`` for float weights.
    bias : ndarray of shape (n_members, n_classes), float32
    compiled : bool or None, default=None
        Run the compiled kernels of :mod:`skdroso._kernels`; ``None`` uses
        them where they are installed and apply. False runs numpy and scipy
        only (the reference the tests compare the kernels with).
    """

    def __init__(self, indices, n_features, n_active, weights, scale, bias, compiled=None):
        supported = LaneProjection.supports(indices, n_features)
        if compiled and not supported:
            raise ValueError("The compiled kernels are not installed or do not apply here.")
        self.compiled = supported if compiled is None else bool(compiled)
        if self.compiled:
            self._projection = LaneProjection(indices, n_features)
        else:
            self._projection = stack_projections(indices, n_features)
        self.n_members, self.n_neurons, self.n_classes = weights.shape
        self.n_active = n_active
        if self.compiled and scale is not None:
            weights = padded_rows(weights)  # the same values, rows padded in memory
        self.weights = weights
        self.scale = scale
        self.bias = bias

    @classmethod
    def from_classifiers(cls, classifiers, indices=None, compiled=None, n_features=None):
        """Stack fitted fly classifiers that share input width, code and classes.

        Parameters
        ----------
        classifiers : list of fitted DrosoNet or FlyNet classifiers
            All with the same ``n_features_in_``, ``n_neurons``,
            ``sampling_ratio``, ``n_active_``, number of classes and
            ``quantize``.
        indices : list of ndarray, default=None
            The members' projection indices when already at hand; rebuilt from
            the members' seeds (in one vectorised call) otherwise.
        compiled : bool or None, default=None
            See :class:`FlyStack`.
        n_features : int, default=None
            Input width of the stack when ``indices`` address a wider input
            than the members saw (members fitted on a subset of the pixels,
            their indices mapped to the full image); ``None`` is the members'
            ``n_features_in_``.

        Returns
        -------
        stack : FlyStack
        """
        first = classifiers[0]
        if indices is None:
            seeds = [clf.projection_seed_ for clf in classifiers]
            indices = fly_projection_indices(
                first.n_features_in_, first.n_neurons, first.sampling_ratio, seeds
            )
        weights = np.stack([clf.weights_ for clf in classifiers])
        if first.weight_scale_ is None:
            scale = None
            # float layers sum in float64 so batch size cannot change the bits
            weights = weights.astype(np.float64)
        else:
            scale = np.stack([clf.weight_scale_ for clf in classifiers])
        bias = np.stack([clf.intercept_ for clf in classifiers])
        return cls(
            list(indices),
            first.n_features_in_ if n_features is None else n_features,
            first.n_active_,
            weights,
            scale,
            bias,
            compiled=compiled,
        )

    def _sample_codes(self, X):
        # (n_samples, n_members, n_neurons), C-contiguous
        F = project(X, self._projection)  # (n_samples, n_members * n_neurons)
        F = F.reshape(len(X) * self.n_members, self.n_neurons)
        O = binarize_top(F, self.n_active)
        return O.reshape(len(X), self.n_members, self.n_neurons)

    def codes(self, X):
        """Binary codes of every member, shape (n_members, n_samples, n_neurons)."""
        return self._sample_codes(X).transpose(1, 0, 2)

    def logits(self, X):
        """Logits of every member, shape (n_members, n_samples, n_classes), float32."""
        return self._logits(self._sample_codes(X))

    def _logits(self, codes):
        """Logits of codes ``(n_samples, n_members, n_neurons)``, as :meth:`logits`."""
        if self.scale is None:
            O = codes.transpose(1, 0, 2)
            acc = np.matmul(O.astype(np.float64), self.weights).astype(np.float32)
            return acc + self.bias[:, None, :]
        if self.compiled:
            return logits(self.weights, codes, self.scale, self.bias)
        acc = self._code_sums(codes)
        acc *= self.scale[:, None, None]
        acc += self.bias[:, None, :]
        return acc

    def _code_sums(self, codes):
        """Integer sums ``codes @ weights`` of int8 members, float32 (members, samples, classes).

        The numpy path: gathered rows for a few images, BLAS on the
        integer-valued float32 weights above (exact either way).
        """
        O = codes.transpose(1, 0, 2)
        if len(codes) <= _GATHER_MAX_ROWS:
            return self._integer_sums(O)
        acc = np.empty((self.n_members, len(codes), self.n_classes), np.float32)
        for m in range(self.n_members):
            # integer-valued float32 weights: BLAS sums them exactly
            weights = self.weights[m].astype(np.float32)
            np.matmul(O[m].astype(np.float32), weights, out=acc[m])
        return acc

    def _integer_sums(self, O):
        n_samples = O.shape[1]
        acc = np.empty((self.n_members, n_samples, self.n_classes), np.float32)
        member = np.arange(self.n_members)[:, None]
        # int16 sums are twice as fast as int32 and exact while they cannot overflow
        exact16 = self.n_active * _INT8_MAX <= np.iinfo(np.int16).max
        sum_dtype = np.int16 if exact16 else np.int32
        for i in range(n_samples):
            # every code has exactly n_active ones: gather those weight rows
            active = np.nonzero(O[:, i])[1].reshape(self.n_members, self.n_active)
            acc[:, i] = self.weights[member, active].sum(axis=1, dtype=sum_dtype)
        return acc

    def proba(self, X):
        """Softmax scores of every member, shape (n_members, n_samples, n_classes)."""
        logits = self.logits(X)
        softmax(logits.reshape(-1, self.n_classes), copy=False)
        return logits
