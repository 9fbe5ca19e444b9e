"""Symmetric int8 quantisation of a fully connected layer's weights.

The layer gets one float32 scale ``scale = max |W| / 127`` (per tensor, as
PyTorch's dynamic quantisation that the paper uses) and integer weights
``Wq = round(W / scale)`` in ``[-127, 127]``, so the dequantised weight
``Wq * scale`` is within ``scale / 2`` of ``W``. One scale per output column
was measured too: on Nordland summer -> winter (places 1000-1999, tolerance 1,
32 members) it gave the same recall@1 (0.19) and PR-AUC (0.576 vs 0.577) as
one per tensor, for 4 KB more per 1000-place member.

Because the fly codes are binary, ``O @ Wq`` is a sum of small integers, which
float32 arithmetic computes exactly in any order (the sums stay far below
``2**24``). Logits ``(O @ Wq) * scale + b`` are therefore bit-identical whether
computed by BLAS for a batch or by integer sums for a single image.
"""

import numpy as np

INT8_MAX = 127


def quantize_int8(W):
    """Quantise ``W`` to int8 with one float32 scale.

    Parameters
    ----------
    W : ndarray of shape (n_inputs, n_outputs)
        Float weights.

    Returns
    -------
    Wq : ndarray of shape (n_inputs, n_outputs), dtype int8
        Integer weights in ``[-127, 127]``.
    scale : float32 ndarray of shape ()
        Positive scale (1 for an all-zero ``W``).

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.quantize import quantize_int8
    >>> Wq, scale = quantize_int8(np.array([[1.0, -0.5], [-2.0, 0.25]]))
    >>> Wq
    array([[ 64, -32],
           [-127, 16]], dtype=int8)
    >>> bool(scale == np.float32(2 / 127))
    True
    """
    W = np.asarray(W, dtype=np.float32)
    peak = np.abs(W).max(initial=0.0)
    scale = np.asarray(peak / INT8_MAX if peak > 0 else 1.0, dtype=np.float32)
    Wq = np.clip(np.rint(W / scale), -INT8_MAX, INT8_MAX).astype(np.int8)
    return Wq, scale


def extend_int8(Wq, scale, W_new):
    """Append float columns to a quantised layer (a grown map's new places).

    Where the new weights fit the layer's range (``|W_new| / scale`` rounds
    to at most 127) they are quantised with the layer's scale, and the old
    columns stay bit for bit as they were. Where they are larger, clipping
    them would flatten the new places' strongest weights, so the whole layer
    gets the larger scale ``max |W_new| / 127``: the old columns are
    requantised from their exact dequantised values, each weight moving by at
    most half a step of the new scale, the precision of a fresh quantisation.

    Parameters
    ----------
    Wq : ndarray of shape (n_inputs, n_old), dtype int8
    scale : float32 ndarray of shape ()
    W_new : ndarray of shape (n_inputs, n_new)
        Float weights of the new columns.

    Returns
    -------
    Wq : ndarray of shape (n_inputs, n_old + n_new), dtype int8
    scale : float32 ndarray of shape ()

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.quantize import extend_int8, quantize_int8
    >>> Wq, scale = quantize_int8(np.array([[1.27, -0.5]]))
    >>> extend_int8(Wq, scale, np.array([[0.3]]))[0]
    array([[127, -50,  30]], dtype=int8)
    >>> Wq2, scale2 = extend_int8(Wq, scale, np.array([[2.54]]))
    >>> Wq2, bool(scale2 == 2 * scale)
    (array([[ 64, -25, 127]], dtype=int8), True)
    """
    W_new = np.asarray(W_new, dtype=np.float32)
    steps = np.rint(W_new / scale)
    if np.abs(steps).max(initial=0.0) <= INT8_MAX:
        return np.concatenate([Wq, steps.astype(np.int8)], axis=1), scale
    return quantize_int8(np.concatenate([dequantize_int8(Wq, scale), W_new], axis=1))


def dequantize_int8(Wq, scale):
    """Float32 weights ``Wq * scale`` of a quantised layer.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.quantize import dequantize_int8
    >>> dequantize_int8(np.array([[127, -64]], dtype=np.int8), np.float32(0.5))
    array([[ 63.5, -32. ]], dtype=float32)
    """
    return Wq.astype(np.float32) * np.asarray(scale, dtype=np.float32)
