"""The fly encoding: a sparse binary random projection and top-k binarisation.

This module knows nothing about classifiers or ensembles. It turns rows of
pixels into binary codes, following the paper's DrosoNet section::

    F = X @ H          # H: n_features x n_neurons, c ones per column
    O = top_k(F)       # the top ``binarize_ratio`` of each row of F -> 1

Why the projection is stable across machines and numpy versions
---------------------------------------------------------------
``H`` is never stored in a model file. It is rebuilt from an integer seed by
:func:`fly_projection_indices`, which uses no random number generator from
numpy at all: each neuron draws its ``c`` distinct pixels with Floyd's sampling
algorithm, whose random integers are the SplitMix64 mixing function of a
counter (pure wrapping unsigned integer arithmetic, identical on every
platform). Nothing depends on numpy's sampling algorithms, whose output numpy
does not promise to keep across versions.

Why codes are exact and reproducible
------------------------------------
``F`` is a sum of each neuron's pixels in the order of its indices, whatever
the batch size and whichever path of :mod:`skdroso._core.kernels` runs it, so
encoding one image or a batch gives bit-identical codes. Ties in ``F`` are
broken by neuron index: among equal activations, the lower neuron index wins.
"""

import numpy as np

from . import kernels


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
    >>> from skdroso._core.encoding import n_connections
    >>> n_connections(2048, 0.1)
    205
    """
    return int(min(n_features, max(1, round(sampling_ratio * n_features))))


def n_active(n_neurons, binarize_ratio):
    """Number of ones in each code: ``max(1, round(binarize_ratio * n_neurons))``.

    Examples
    --------
    >>> from skdroso._core.encoding import n_active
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
    >>> from skdroso._core.encoding import fly_projection_indices
    >>> fly_projection_indices(10, 3, 0.3, 7).tolist()
    [[1, 8, 9], [2, 4, 8], [5, 7, 9]]
    """
    scalar = np.ndim(seeds) == 0
    seeds = np.atleast_1d(np.asarray(seeds, dtype=np.uint64))
    c = n_connections(n_features, sampling_ratio)
    indices = kernels.floyd_indices(seeds, n_neurons, n_features, c)
    return indices[0] if scalar else indices


def project(X, projection, neurons=None):
    """Activations ``F = X @ H``, checked for overflow.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features), float32
        Pixel rows.
    projection : skdroso._core.kernels.Projection
        The (stacked) projection ``H``.
    neurons : tuple of int, default=None
        ``(lo, hi)``: the activations of neurons ``lo`` to ``hi - 1`` only;
        ``None`` is every neuron.

    Returns
    -------
    F : ndarray of shape (n_samples, n_neurons), float32

    Raises
    ------
    ValueError
        If a sum overflows float32 (pixels near ``3e38 / c``).
    """
    F = projection(X, neurons)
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
    >>> from skdroso._core.encoding import binarize_top
    >>> binarize_top(np.array([[3.0, 1.0, 3.0, 2.0]]), 2).astype(int)
    array([[1, 0, 1, 0]])
    >>> binarize_top(np.array([[1.0, 1.0, 1.0, 1.0]]), 2).astype(int)
    array([[1, 1, 0, 0]])
    """
    return kernels.top_k(F, k)


def fly_encode(X, projection, k):
    """Binary fly codes of ``X``: :func:`project` then :func:`binarize_top`.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features), float32
    projection : skdroso._core.kernels.Projection
    k : int
        Ones per code.

    Returns
    -------
    O : ndarray of shape (n_samples, n_neurons), dtype bool
    """
    return binarize_top(project(X, projection), k)
