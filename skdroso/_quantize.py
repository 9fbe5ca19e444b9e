"""Symmetric int8 quantisation of a fully connected layer's weights.

Each output column ``j`` of ``W`` gets its own float32 scale
``scale[j] = max_i |W[i, j]| / 127`` and integer weights
``Wq[i, j] = round(W[i, j] / scale[j])`` in ``[-127, 127]``, so the
dequantised weight ``Wq * scale`` is within ``scale / 2`` of ``W``.

Because the fly codes are binary, ``O @ Wq`` is a sum of small integers, which
float32 arithmetic computes exactly in any order (the sums stay far below
``2**24``). Logits ``(O @ Wq) * scale + b`` are therefore bit-identical whether
computed by BLAS for a batch or by integer sums for a single image.
"""

import numpy as np

INT8_MAX = 127


def quantize_int8(W):
    """Quantise ``W`` column by column to int8 with float32 scales.

    Parameters
    ----------
    W : ndarray of shape (n_inputs, n_outputs)
        Float weights.

    Returns
    -------
    Wq : ndarray of shape (n_inputs, n_outputs), dtype int8
        Integer weights in ``[-127, 127]``.
    scale : ndarray of shape (n_outputs,), dtype float32
        Positive scale of each column (1 for an all-zero column).

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._quantize import quantize_int8
    >>> Wq, scale = quantize_int8(np.array([[1.0, -0.5], [-2.0, 0.25]]))
    >>> Wq
    array([[  64, -127],
           [-127,   64]], dtype=int8)
    >>> scale.tolist() == [np.float32(2 / 127), np.float32(0.5 / 127)]
    True
    """
    W = np.asarray(W, dtype=np.float32)
    peak = np.abs(W).max(axis=0)
    scale = np.where(peak > 0, peak / INT8_MAX, 1.0).astype(np.float32)
    Wq = np.clip(np.rint(W / scale), -INT8_MAX, INT8_MAX).astype(np.int8)
    return Wq, scale


def dequantize_int8(Wq, scale):
    """Float32 weights ``Wq * scale`` of a quantised layer.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._quantize import dequantize_int8
    >>> dequantize_int8(np.array([[127, -64]], dtype=np.int8), np.array([0.5, 1.0]))
    array([[ 63.5, -64. ]], dtype=float32)
    """
    return Wq.astype(np.float32) * np.asarray(scale, dtype=np.float32)
