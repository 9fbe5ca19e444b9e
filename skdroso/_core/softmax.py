"""The row-wise softmax of inference and training, in place where asked.

:func:`scipy.special.softmax` computes the same numbers (the same operations in
the same order), but always with two temporaries as large as its input; the
member scores of a chunk of queries are the largest array of a prediction, so
the stacked inference overwrites its logits instead (``copy=False``).
"""

import numpy as np


def softmax(logits, *, copy=True):
    """Row-wise softmax.

    Parameters
    ----------
    logits : ndarray of shape (n_samples, n_classes)

    copy : bool, default=True
        False overwrites ``logits`` with the result (saves a temporary as
        large as the input).

    Returns
    -------
    proba : ndarray of shape (n_samples, n_classes)
        Rows sum to 1.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.softmax import softmax
    >>> softmax(np.array([[0.0, 0.0], [0.0, np.log(3.0)]]))
    array([[0.5 , 0.5 ],
           [0.25, 0.75]])
    """
    peak = logits.max(axis=1, keepdims=True)
    shifted = logits - peak if copy else np.subtract(logits, peak, out=logits)
    np.exp(shifted, out=shifted)
    shifted /= shifted.sum(axis=1, keepdims=True)
    return shifted
