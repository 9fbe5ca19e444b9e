"""The fly encoding: a sparse binary random projection and top-k binarisation.

This module knows nothing about classifiers or ensembles. It turns rows of
pixels into binary codes, following the paper's DrosoNet section::

    F = X @ H          # H: n_features x n_neurons, c ones per column
    O = top_k(F)       # the top ``binarize_ratio`` of each row of F -> 1

Why the projection is stable across machines and numpy versions
---------------------------------------------------------------
``H`` is never stored in a model file. It is rebuilt from an integer seed by
:func:`fly_projection`, which uses no random number generator from numpy at
all: each neuron draws its ``c`` distinct pixels with Floyd's sampling
algorithm, whose random integers are the SplitMix64 mixing function of a
counter (pure wrapping unsigned integer arithmetic, identical on every
platform). Nothing depends on numpy's sampling algorithms, whose output numpy
does not promise to keep across versions.

Why codes are exact and reproducible
------------------------------------
``F`` is computed as a sparse product whose summation order per neuron is the
order of the stored column indices, whatever the batch size, so encoding one
image or a batch gives bit-identical codes. The compiled kernels of
:mod:`skdroso._kernels`, where installed, make the same additions in the same
order (and draw the same pixels), so they give the same codes too. Ties in ``F`` are broken by neuron
index: among equal activations, the lower neuron index wins.
"""

import numpy as np
import scipy.sparse as sp

from . import _kernels

_GOLDEN, _MUL1, _MUL2, _SHIFT1, _SHIFT2, _SHIFT3 = (np.uint64(k) for k in _kernels.SPLITMIX64)
_FLOYD_BLOCK_ROWS = 1024


def _splitmix64(z):
    """SplitMix64 finaliser, applied elementwise to a uint64 array.

    A bijection of 64-bit integers (Steele, Lea and Flood, 2014), computed with
    wrapping unsigned arithmetic, so its output is the same on every machine.
    """
    z = np.asarray(z, dtype=np.uint64)
    with np.errstate(over="ignore"):
        z = (z ^ (z >> _SHIFT1)) * _MUL1
        z = (z ^ (z >> _SHIFT2)) * _MUL2
        z = z ^ (z >> _SHIFT3)
    return z


def n_connections(n_features, sampling_ratio):
    """Number of pixels each neuron sums: ``max(1, round(sampling_ratio * n_features))``.

    Parameters
    ----------
    n_features : int
        Number of input pixels.
    sampling_ratio : float
        Fraction of the pixels each neuron connects to, in (0, 1].

    Returns
    -------
    c : int
        Connections per neuron, at most ``n_features``.

    Examples
    --------
    >>> from skdroso._encoding import n_connections
    >>> n_connections(2048, 0.1)
    205
    """
    return int(min(n_features, max(1, round(sampling_ratio * n_features))))


def n_active(n_neurons, binarize_ratio):
    """Number of ones in each code: ``max(1, round(binarize_ratio * n_neurons))``.

    Examples
    --------
    >>> from skdroso._encoding import n_active
    >>> n_active(192, 0.5)
    96
    """
    return int(min(n_neurons, max(1, round(binarize_ratio * n_neurons))))


def fly_projection_indices(n_features, n_neurons, sampling_ratio, seeds):
    """Pixel indices of the neurons of one or several fly projections.

    Each neuron draws ``c`` distinct pixels with Floyd's algorithm (Bentley and
    Floyd, 1987), vectorised over neurons and seeds. Its random integers come
    from the SplitMix64 mixing function of a counter (pure wrapping ``uint64``
    arithmetic), so the result is the same on every machine and numpy version.

    Parameters
    ----------
    n_features : int
        Number of input pixels.
    n_neurons : int
        Number of neurons (columns of ``H``) per projection.
    sampling_ratio : float
        Fraction of the pixels each neuron connects to.
    seeds : int or sequence of int
        Non-negative integers below ``2**63``, one per projection.

    Returns
    -------
    indices : ndarray of shape (n_neurons, c) or (n_seeds, n_neurons, c), int32
        Sorted pixel indices of each neuron, ``c = n_connections(...)``; 2-D
        for a scalar seed.

    Examples
    --------
    >>> from skdroso._encoding import fly_projection_indices
    >>> fly_projection_indices(10, 3, 0.3, 7).tolist()
    [[1, 8, 9], [2, 4, 8], [5, 7, 9]]
    """
    scalar = np.ndim(seeds) == 0
    seeds = np.atleast_1d(np.asarray(seeds, dtype=np.uint64))
    c = n_connections(n_features, sampling_ratio)
    if _kernels.available():
        indices = _kernels.floyd_indices(seeds, n_neurons, n_features, c)
    else:
        indices = _floyd_indices(seeds, n_neurons, n_features, c)
    return indices[0] if scalar else indices


def _floyd_indices(seeds, n_neurons, n_features, c):
    # numpy implementation of fly_projection_indices, vectorised over neurons
    # (the reference of the compiled kernel, and its fallback)
    n_rows = len(seeds) * n_neurons
    base = np.repeat(_splitmix64(seeds ^ _GOLDEN), n_neurons)
    with np.errstate(over="ignore"):
        base = base + np.tile(np.arange(n_neurons, dtype=np.uint64), len(seeds)) * np.uint64(c)
    upper = np.arange(n_features - c + 1, n_features + 1, dtype=np.uint64)
    with np.errstate(over="ignore"):
        h = _splitmix64(base[:, None] + np.arange(c, dtype=np.uint64)) >> np.uint64(32)
        # a uniform integer in [0, j] from 32 random bits (Lemire's multiply-shift)
        draws = ((h * upper) >> np.uint64(32)).astype(np.intp)
    # blocks of rows keep the membership table of a block in cache
    for lo in range(0, n_rows, _FLOYD_BLOCK_ROWS):
        picks = draws[lo : lo + _FLOYD_BLOCK_ROWS]
        offset = np.arange(len(picks)) * n_features
        taken = np.zeros(len(picks) * n_features, dtype=bool)
        for step, j in enumerate(range(n_features - c, n_features)):
            t = picks[:, step]
            # Floyd: keep t unless already taken, else take j (never taken yet)
            t[taken[t + offset]] = j
            taken[t + offset] = True
    draws.sort(axis=1)
    return draws.astype(np.int32).reshape(len(seeds), n_neurons, c)


def fly_projection(n_features, n_neurons, sampling_ratio, seed):
    """The projection ``H`` as a sparse matrix of shape (n_neurons, n_features).

    The matrix is the transpose of the paper's ``H`` (one row per neuron), in
    CSR format with float32 ones, ready for :func:`project`.

    Parameters
    ----------
    n_features, n_neurons, sampling_ratio, seed
        See :func:`fly_projection_indices`.

    Returns
    -------
    HT : scipy.sparse.csr_matrix of shape (n_neurons, n_features)
        Binary matrix with exactly ``c`` ones per row.

    Examples
    --------
    >>> from skdroso._encoding import fly_projection
    >>> HT = fly_projection(n_features=100, n_neurons=8, sampling_ratio=0.1, seed=0)
    >>> HT.shape, HT.getnnz(axis=1).tolist()
    ((8, 100), [10, 10, 10, 10, 10, 10, 10, 10])
    """
    indices = fly_projection_indices(n_features, n_neurons, sampling_ratio, seed)
    return stack_projections([indices], n_features)


def stack_projections(indices_list, n_features):
    """Stack the neuron indices of several projections into one CSR matrix.

    Parameters
    ----------
    indices_list : list of ndarray of shape (n_neurons_k, c_k)
        Pixel indices per neuron, one array per projection.
    n_features : int
        Number of input pixels.

    Returns
    -------
    HT : scipy.sparse.csr_matrix of shape (sum(n_neurons_k), n_features)
        The projections one above the other, so that one product encodes all.
    """
    lengths = np.concatenate([np.full(len(ix), ix.shape[1]) for ix in indices_list])
    indptr = np.zeros(len(lengths) + 1, dtype=np.int32)
    np.cumsum(lengths, out=indptr[1:])
    col = np.concatenate([ix.ravel() for ix in indices_list]).astype(np.int32)
    data = np.ones(len(col), dtype=np.float32)
    return sp.csr_matrix(
        (data, col, indptr), shape=(len(lengths), n_features), dtype=np.float32
    )


def project(X, HT):
    """Activations ``F = X @ H`` for a stacked projection.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features), float32
        Pixel rows.
    HT : scipy.sparse.csr_matrix of shape (n_neurons, n_features) or \
            skdroso._kernels.LaneProjection
        Transposed projection, as returned by :func:`fly_projection` or
        :func:`stack_projections`, or the same projection in the layout of
        the compiled kernel (same bits, see :mod:`skdroso._kernels`).

    Returns
    -------
    F : ndarray of shape (n_samples, n_neurons), float32

    Raises
    ------
    ValueError
        If a sum overflows float32 (pixels near ``3e38 / c``).
    """
    # HT @ X.T sums each neuron's pixels in index order for every sample alike,
    # so single images and batches give bit-identical activations.
    if isinstance(HT, _kernels.LaneProjection):
        F = HT(X)
    else:
        F = np.asarray(HT @ np.ascontiguousarray(X.T)).T
    check_activations(F, X)
    return F


def check_activations(F, X):
    """Raise if an activation overflowed float32.

    Parameters
    ----------
    F : ndarray of shape (n_samples, n_neurons)
        Activations of the rows ``X``.
    X : ndarray of shape (n_samples, n_features)
        Finite pixel rows.

    Raises
    ------
    ValueError
        If a sum overflowed to infinity.
    """
    if not np.isfinite(F).all():
        # an overflowed sum ties with others at inf: the code, and the place, would be wrong
        raise ValueError(
            "Pixel values are too large: a neuron's sum of pixels overflows float32"
            f" (largest |pixel| is {np.abs(X).max():.3g}). Scale the images, for"
            " example to [0, 1] as ImagePreprocessor does."
        )


def binarize_top(F, k):
    """Set the ``k`` largest activations of each row to 1, the rest to 0.

    Ties at the threshold go to the lowest neuron index, so every row has
    exactly ``k`` ones and the result is reproducible.

    Parameters
    ----------
    F : ndarray of shape (n_samples, n_neurons)
        Activations.
    k : int
        Number of ones per row, ``1 <= k <= n_neurons``.

    Returns
    -------
    O : ndarray of shape (n_samples, n_neurons), dtype bool

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._encoding import binarize_top
    >>> binarize_top(np.array([[3.0, 1.0, 3.0, 2.0]]), 2).astype(int)
    array([[1, 0, 1, 0]])
    >>> binarize_top(np.array([[1.0, 1.0, 1.0, 1.0]]), 2).astype(int)
    array([[1, 1, 0, 0]])
    """
    n_neurons = F.shape[1]
    if k >= n_neurons:
        return np.ones(F.shape, dtype=bool)
    # the k-th largest value is the (n - k)-th smallest
    threshold = np.partition(F, n_neurons - k, axis=1)[:, n_neurons - k, None]
    above = F > threshold
    at = F == threshold
    missing = k - above.sum(axis=1, keepdims=True)
    tied = (at.sum(axis=1, keepdims=True) > missing).ravel()
    if tied.any():
        # more values equal the threshold than places left: lowest indices first
        rank = np.cumsum(at[tied], axis=1, dtype=np.int32)
        at[tied] &= rank <= missing[tied]
    return above | at


def fly_encode(X, HT, k):
    """Binary fly codes of ``X``: :func:`project` then :func:`binarize_top`.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features), float32
    HT : scipy.sparse.csr_matrix of shape (n_neurons, n_features)
    k : int
        Ones per code.

    Returns
    -------
    O : ndarray of shape (n_samples, n_neurons), dtype bool
    """
    return binarize_top(project(X, HT), k)
