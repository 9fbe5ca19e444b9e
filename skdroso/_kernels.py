"""The compiled inner loops of the fly models, with their layouts and checks.

This module is a leaf: it imports nothing from skdroso, so that the encoding
and the vote can dispatch to it.

``skdroso._ckernels``, a small C extension with no build dependency beyond a
C compiler, runs four loops that numpy and scipy can only run with large
temporaries or twice the memory traffic:

- the stacked projection (:class:`LaneProjection`): 2-byte pixel indices,
  where scipy's sparse product streams an int32 index and a float32 weight of
  1 per connection;
- the logits (:func:`logits`): the int8 rows a code selects, added a block of
  classes at a time in registers without gathering them into a temporary
  first, then scaled and shifted in the same pass;
- the range-limited vote (:func:`range_vote`): each member's window added in
  place, without (members x queries x places) masks;
- the projections' pixels (:func:`floyd_indices`), drawn for every member by
  the first prediction after loading a model.

The extension is optional. Where it did not build (no compiler at install
time), skdroso runs the numpy and scipy implementations instead. The two give
the same bits, not merely close values:

- a neuron's activation is the float32 sum of its pixels in the order of its
  indices, starting from 0, in both (scipy's ``csr_matvec`` over weights of
  exactly 1 performs the same additions);
- logits are sums of int8 weights, exact in any order, then one float32
  multiplication and one addition, each rounded (the extension is compiled
  with ``-ffp-contract=off``, so no FMA fuses them);
- the vote makes numpy's float additions in numpy's order;
- the pixels are drawn with the same integer arithmetic.

``tests/test_kernels.py`` checks this equality on random and tied inputs.
"""

import numpy as np

try:
    from . import _ckernels
except ImportError:  # installed without a C compiler: numpy and scipy do the work
    _ckernels = None

#: Neurons summed side by side by the frame-by-frame kernel.
LANES = 8 if _ckernels is None else _ckernels.LANES
#: Bytes to which :func:`padded_rows` pads each row of int8 weights.
ROW_ALIGN = 64 if _ckernels is None else _ckernels.ROW_ALIGN

# up to this many rows, frame-by-frame sums beat the kernel vectorised over rows
# (measured for 64 x 192 neurons: 0.93 against 1.6 ms per row at 4 rows, equal
# at 8, 0.83 against 0.45 at 16)
_ONE_MAX_ROWS = 8
_UINT16_PIXELS = np.iinfo(np.uint16).max + 1

#: SplitMix64 (Steele, Lea and Flood, 2014), the one copy of its constants:
#: the increment applied to a seed, the finaliser's two multipliers and its
#: three shifts. The numpy implementation (``skdroso._encoding._splitmix64``)
#: reads them here and :func:`floyd_indices` passes them to the C kernel,
#: which holds none.
SPLITMIX64 = (0x9E3779B97F4A7C15, 0xBF58476D1CE4E5B9, 0x94D049BB133111EB, 30, 27, 31)


def available():
    """Whether the compiled kernels are installed.

    Returns
    -------
    available : bool

    Examples
    --------
    >>> from skdroso._kernels import available
    >>> isinstance(available(), bool)
    True
    """
    return _ckernels is not None


class LaneProjection:
    """Stacked fly projections in the layout of the compiled kernels.

    Neurons are taken in groups of :data:`LANES`; ``lanes[g, j, l]`` is the
    ``j``-th pixel of neuron ``g * LANES + l`` (uint16). The last group is
    padded with neurons on pixel 0, whose activations are computed and dropped.

    Parameters
    ----------
    indices_list : list of ndarray of shape (n_neurons_k, c)
        Pixel indices per neuron, one array per projection, all with the same
        number of connections ``c``, in summation order.
    n_features : int
        Number of input pixels, at most 65536.
    """

    def __init__(self, indices_list, n_features):
        if not self.supports(indices_list, n_features):
            raise ValueError(
                "The compiled projection needs the compiled kernels, the same number of"
                f" connections per neuron and at most {_UINT16_PIXELS} pixels."
            )
        indices = np.concatenate(indices_list)
        self.n_neurons, self.c = indices.shape
        self.n_features = n_features
        n_groups = -(-self.n_neurons // LANES)
        padded = np.zeros((n_groups * LANES, self.c), dtype=np.uint16)
        padded[: self.n_neurons] = indices
        self.lanes = np.ascontiguousarray(padded.reshape(n_groups, LANES, self.c).transpose(0, 2, 1))
        self.n_groups = n_groups

    @staticmethod
    def supports(indices_list, n_features):
        """Whether these projections can run on the compiled kernels."""
        return (
            available()
            and n_features <= _UINT16_PIXELS
            and len({ix.shape[1] for ix in indices_list}) == 1
        )

    def __call__(self, X):
        """Activations ``F`` of float32 rows ``X``, shape (n_samples, n_neurons)."""
        X = np.ascontiguousarray(X, dtype=np.float32)
        n_samples = len(X)
        width = self.n_groups * LANES
        F = np.empty((n_samples, width), dtype=np.float32)
        if n_samples <= _ONE_MAX_ROWS:
            _ckernels.project_one(
                X, n_samples, self.n_features, self.lanes, self.c, self.n_groups, F
            )
        else:
            _ckernels.project_many(
                np.ascontiguousarray(X.T), n_samples, self.n_features, self.lanes, self.c,
                self.n_groups, F,
            )
        return F[:, : self.n_neurons]

    @property
    def nbytes(self):
        """Bytes of the layout."""
        return self.lanes.nbytes


def range_vote(scores, r, members_per_block):
    """The range-limited vote of float32 scores, as :func:`skdroso._vote.range_vote`.

    Parameters
    ----------
    scores : ndarray of shape (n_members, n_queries, n_places), float32
    r : int
        Window half-width, ``0 <= r``.
    members_per_block : int
        Members summed together before their sum joins the total (the block
        size of the numpy implementation, whose float additions this repeats).

    Returns
    -------
    f : ndarray of shape (n_queries, n_places), float32
    """
    scores = np.ascontiguousarray(scores, dtype=np.float32)
    n_members, n_queries, n_places = scores.shape
    f = np.empty((n_queries, n_places), dtype=np.float32)
    _ckernels.range_vote(scores, n_members, n_queries, n_places, r, members_per_block, f)
    return f


def floyd_indices(seeds, n_neurons, n_features, c):
    """Pixel indices of fly neurons, as :func:`skdroso._encoding.fly_projection_indices`.

    Parameters
    ----------
    seeds : ndarray of shape (n_seeds,), uint64
    n_neurons, n_features, c : int
        Neurons per seed, pixels, connections per neuron (``1 <= c <= n_features``).

    Returns
    -------
    indices : ndarray of shape (n_seeds, n_neurons, c), int32
        The same integers as the numpy implementation, bit for bit.
    """
    seeds = np.ascontiguousarray(seeds, dtype=np.uint64)
    out = np.empty((len(seeds), n_neurons, c), dtype=np.int32)
    constants = np.array(SPLITMIX64, dtype=np.uint64)
    _ckernels.floyd_indices(constants, seeds, len(seeds), n_neurons, n_features, c, out)
    return out


def padded_rows(weights):
    """int8 weights ``(n_members, n_neurons, n_classes)`` in the layout of :func:`logits`.

    Each row of classes padded with zeros to a multiple of the kernel's row
    alignment (64 bytes), so that its blocks of classes are whole vectors;
    the padding is summed and never written out. Returns a view
    ``padded[..., :n_classes]`` with the padded array as its ``base``.
    """
    n_members, n_neurons, n_classes = weights.shape
    stride = -(-n_classes // ROW_ALIGN) * ROW_ALIGN
    padded = np.zeros((n_members, n_neurons, stride), dtype=np.int8)
    padded[..., :n_classes] = weights
    return padded[..., :n_classes]


def logits(weights, codes, scale, bias):
    """``(codes @ weights) * scale + bias`` of every member, float32, in one pass.

    The int8 rows a code selects are summed as integers (exact in any order),
    then ``float32(sum) * scale`` and ``+ bias`` each round to float32, as
    numpy's ``acc *= scale; acc += bias`` do: the same bits.

    Parameters
    ----------
    weights : ndarray of shape (n_members, n_neurons, n_classes), int8
        A view returned by :func:`padded_rows` (rows padded in memory).
    codes : ndarray of shape (n_samples, n_members, n_neurons), bool
        C-contiguous binary codes; any number of ones (sums of up to 258 rows
        run in int16, more in int32).
    scale : ndarray of shape (n_members,), float32
    bias : ndarray of shape (n_members, n_classes), float32

    Returns
    -------
    logits : ndarray of shape (n_members, n_samples, n_classes), float32
    """
    n_members, n_neurons, n_classes = weights.shape
    padded = weights.base
    if (
        weights.dtype != np.int8
        or padded is None
        or padded.shape[:2] != weights.shape[:2]
        or padded.shape[2] % ROW_ALIGN
        or not padded.flags.c_contiguous
        or codes.dtype != bool
        or codes.shape[1:] != (n_members, n_neurons)
    ):
        raise ValueError(
            "logits needs int8 weights from padded_rows and boolean codes of matching shapes."
        )
    n_samples = codes.shape[0]
    out = np.empty((n_members, n_samples, n_classes), dtype=np.float32)
    _ckernels.logits(
        padded,
        n_members,
        n_neurons,
        n_classes,
        padded.shape[2],
        np.ascontiguousarray(codes).view(np.uint8),
        n_samples,
        np.ascontiguousarray(scale, dtype=np.float32),
        np.ascontiguousarray(bias, dtype=np.float32),
        out,
    )
    return out
