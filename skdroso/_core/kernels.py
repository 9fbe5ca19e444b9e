"""The kernels layer: every hot loop of the fly models, one name per operation.

This module is the only place that chooses between the two implementations
of a loop; its callers (the encoding, the stacked inference, the vote) never
ask which one runs. It is a leaf: it imports nothing from skdroso but the
optional C extension ``skdroso._core._ckernels`` and the row softmax of
:mod:`skdroso._core.softmax` (numpy only), the reference of :func:`softmax_vote`.

Each operation, its numpy reference, and the compiled loop of ``_ckernels``:

- :func:`floyd_indices`: ``_floyd_indices_numpy``; ``floyd_indices``;
- :class:`Projection`: a scipy CSR product; ``project_one``, ``project_tiles``
  (batches, ascending indices), ``project_many`` (other batches); the
  projections of one batch share its transposed pixels inside
  :func:`shared_rows`;
- :class:`Int8Layers`: gathers or BLAS, then scale and bias; ``logits``
  (the selected rows' sums, a block of classes at a time) or, on CPUs with
  AVX2, ``logits_stream`` (the same sums, each selected row read whole) and
  from ``_TABLES_MIN_ROWS`` codes ``logits_tables`` (tables of the subset
  sums of each quad of neurons) or, from ``_DOT_MIN_ROWS`` codes on CPUs with
  AVX-512 VNNI, ``logits_dot`` (int8 dot products), and from
  ``_AMX_MIN_ROWS`` codes where the CPU has AMX-INT8, ``logits_amx`` (the
  same dot products in tiles); ``logits_madd`` (the dot products from
  ``vpmaddubsw`` and ``vpmaddwd``, a portable twin beside it), from
  ``_MADD_MIN_ROWS`` codes on CPUs with AVX2 but no VNNI where the tables
  are switched off (``_TABLES``; the tables beat it from 8 codes, so it
  stays as the measured alternative);
- :func:`top_k`: ``_top_k_numpy``; ``top_k``;
- :func:`range_vote`: ``_range_vote_numpy``; ``vote_members``;
- :func:`exp_inplace`: numpy's ``exp``; ``exp_rows``, a copy of numpy's own
  float32 loop (or libm's ``expf``, numpy's fallback), used only where
  :func:`exp_variant` found that it gives ``np.exp``'s bits;
- :func:`softmax_rows`: the softmax of :mod:`skdroso._core.softmax`;
  ``softmax_rows`` (each row's shift, exp and division in one pass), or
  ``shift_rows``, numpy's ``exp``, ``normalise_rows`` where no compiled exp
  matches numpy's;
- :func:`softmax_vote`, :func:`streamed_softmax_vote`: the softmax, then
  :func:`range_vote`; ``normalise_vote_members`` with the compiled exp, or
  ``shift_rows``, numpy's ``exp``, ``normalise_vote_members``;
- :func:`candidate_vote` (each member's ``n`` best places, each with its
  window): :func:`range_vote`, then ``_candidate_votes_numpy``; ``candidate_votes``;
- :func:`binary_product` (the trainer's two products on binary codes, packed
  by :func:`pack_codes`): ``_binary_product_numpy``; ``binary_product``
  (an AVX-512 loop where the processor has it, a portable loop elsewhere);
- :func:`adam_update` (the trainer's optimizer step): ``_adam_update_numpy``;
  ``adam_update``;
- :func:`shift_rows` (the trainer's softmax shift, each row minus its peak):
  ``_shift_rows_numpy``; ``shift_rows_peak``; :func:`shifted_exp` (the shift,
  the exp and the row sums): those numpy operations; ``shift_rows_peak`` with
  the compiled exp.

The extension is optional. Where it did not build (no compiler at install
time), the numpy references run. The two give the same bits, not merely
close values:

- a neuron's activation is the float32 sum of its pixels in the order of its
  indices, starting from 0, in both (scipy's ``csr_matvec`` over weights of
  exactly 1 performs the same additions);
- a code's ones are the same: the k largest activations, the lowest index
  first on ties, the compiled path comparing integer keys of the floats;
- logits are sums of int8 weights, exact in any order (the selected rows'
  sums and the dot products over every neuron alike), then one float32
  multiplication and one addition, each rounded (the extension is compiled
  with ``-ffp-contract=off``, so no FMA fuses them);
- the vote makes numpy's float additions in numpy's order;
- the exp is numpy's, or the extension's copy of it where
  :func:`exp_variant` found its bits to be ``np.exp``'s (numpy's own vector
  loop, operation for operation, or libm's ``expf``; every float32 checked
  by ``benchmarks/bench_exp.py``);
- the fused softmax and vote subtracts the same maxima, runs that exp, and
  sums each row in numpy's pairwise order before dividing; it
  finds the row's best place before the divisions (the first value whose
  quotient is the peak's: a division by a positive sum is monotone, so only
  values within an ulp of the peak can tie with it), then divides and adds
  the window in one pass;
- the pixels are drawn with the same integer arithmetic;
- the training products add the same subset sums in the same order (their
  definition, :func:`binary_product`), whichever loop runs; Adam makes
  numpy's float32 and float64 operations in numpy's order; the trainer's
  shift takes numpy's maxima and makes its subtractions.

``tests/test_kernels.py`` checks this equality on random and tied inputs,
running the references under :func:`backend` ``("numpy")``.

Where to add a kernel: its numpy reference and its dispatching function here
(the reference first: it is the specification), the C loop in
``_ckernels.c``, and a test in ``tests/test_kernels.py`` that compares the
two bit for bit.
"""

import threading
from contextlib import contextmanager

import numpy as np
import scipy.sparse as sp

from .softmax import softmax

try:
    from . import _ckernels
except ImportError:  # installed without a C compiler: numpy and scipy do the work
    _ckernels = None

#: Neurons summed side by side by the frame-by-frame projection kernel.
LANES = 8 if _ckernels is None else _ckernels.LANES
#: Bytes to which :class:`Int8Layers` pads each row of classes for the kernel.
ROW_ALIGN = 64 if _ckernels is None else _ckernels.ROW_ALIGN

_UINT16_PIXELS = np.iinfo(np.uint16).max + 1

# Projection: up to this many rows, frame-by-frame sums beat the kernels
# vectorised over rows (measured for 64 x 192 neurons: 0.93 against 1.6 ms per
# row at 4 rows, equal at 8, 0.83 against 0.45 at 16; against the tiles of
# 32 rows, medians of paired calls at load 6.5: 6 rows 1.31 / 1.62 ms a row,
# 8 rows 1.25 / 1.14, 12 rows 0.82 / 0.67, 16 rows 0.80 / 0.37).
_ONE_MAX_ROWS = 8
# Integer logits: the compiled kernel is the fastest at every batch size (a
# block of classes in registers; 64 members of 1000 places: 0.37-0.40 ms per
# image alone, 0.21 in chunks of 128 against 0.27 for one BLAS product per
# member). Without the kernels, numpy's gathered row sums beat BLAS up to
# _GATHER_MAX_ROWS images.
_GATHER_MAX_ROWS = 4
# Integer logits of this many codes and more: int8 dot products (AVX-512
# VNNI, where the CPU has it) over every neuron, instead of the sums of the
# rows a code selects. They read every row, twice the row sums' bytes, and
# win from 4 codes: 64 members of 192 neurons, 1000 classes, ms a code, row
# sums / dot products: 1 code 0.33 / 0.58, 2 codes 0.25 / 0.33, 4 codes
# 0.19 / 0.17, 8 codes 0.17 / 0.13, 128 codes 0.18 / 0.09 (Int8Layers alone,
# best of repeats, load 2.3 on 2 cores).
_DOT_MIN_ROWS = 4
# The same dot products from AMX tiles (TDPBUSD, 16 codes x 16 classes x 64
# neurons an instruction; CPUs with AMX-INT8 where Linux grants the tiles'
# state) from this many codes: 64 members of 192 neurons, 1000 classes, ms a
# code, dot products / tiles: 2 codes 0.30 / 0.33, 4 codes 0.16 / 0.15,
# 8 codes 0.094 / 0.091, 16 codes 0.074 / 0.049, 128 codes 0.12 / 0.045
# (Int8Layers' kernels alone, best of repeats, load 4 on 2 cores).
_AMX_MIN_ROWS = 4
# Integer logits of this many codes and more on CPUs with AVX2 but no VNNI
# (AMD EPYC, Zen 3, 2 cores): the same dot products from vpmaddubsw and
# vpmaddwd (logits_madd), 4 codes by 16 classes a block. 64 members of 192
# neurons, 1000 classes, 96 ones a code, ms a code, row sums / logits_madd,
# median and best of paired calls at load 7 (other engineers' runs: read the
# ratios): 1 code 7.4 / 17 (best 1.25 / 2.5), 2 codes 7.1 / 9.4 (1.05 /
# 1.33), 4 codes 2.8 / 2.7 (0.72 / 0.61, paired ratio 1.05), 8 codes 1.5 /
# 1.3 (0.52 / 0.31, 1.26), 128 codes 0.96 / 0.78 (0.82 / 0.68, 1.24);
# benchmarks/bench_kernel_paths.py at load 10.6, paired ratios: 1 code 0.47,
# 4 codes 1.21, 8 codes 2.18, 128 codes 1.21.
# Measured again with every call on other codes (as frames come; the rows of
# the last call not in cache), and the rows read whole beside them
# (logits_stream), benchmarks/bench_kernel_paths.py at load 1.3 (AMD EPYC),
# ms a code, row sums / rows read whole / logits_madd: 1 code 0.64 / 0.45 /
# 1.98, 2 codes 0.45 / 0.37 / 1.04, 3 codes 0.42 / 0.35 / 0.74, 4 codes
# 0.36 / 0.31 / 0.58, 8 codes 0.41 / 0.34 / 0.29, 128 codes 0.29 / 0.24 /
# 0.23: the dot products from 8 codes.
_MADD_MIN_ROWS = 8
# Batches of this many codes and more on CPUs with AVX2 but no VNNI: the
# logits from tables of subset sums (logits_tables: for each quad of neurons
# and 16 classes, the 16 sums of its rows' subsets, in L1, then 48 additions
# a code and 16 classes), a member at a time as the fused vote asks for
# them; ms a code, tables / logits_madd, AMD EPYC, load 1.5: 8 codes 0.27 /
# 0.28, 32 codes 0.13 / 0.25, 128 codes 0.096 / 0.25, 500 codes 0.09 / 0.25.
# So logits_madd runs only where _TABLES is switched off (benchmarks and
# tests); where the CPU has VNNI, the dot products keep their place (the
# tables unmeasured there).
_TABLES_MIN_ROWS = 8
# (_ckernels.STREAM: the AVX2 loops of logits_stream and logits_tables run
# on this CPU; the two switches apart for the tests)
_TABLES = bool(_ckernels is not None and _ckernels.STREAM)
# Below the dot products' sizes, on CPUs with AVX2 (logits_stream's AVX2
# loop): each selected row read whole (its whole row prefetched a few rows
# ahead), not a block of classes of every row by turns, which waits on
# memory where the frame's 6.3 MB of rows are not in cache: 1.27 to 1.50
# times faster above; with the projection of a frame between calls, as in
# predict, 0.79 against 1.43 ms a frame (AMD EPYC, load 1.2). Without AVX2
# (its portable loop is slower than the blocks' compiled loop) and with
# more than 255 ones a code (int16 could overflow), the blocks.
_STREAM = bool(_ckernels is not None and _ckernels.STREAM)
# Batches over L1 tiles (project_tiles) where the CPU has 32 vector registers
# for a group's 16 sums (AVX-512): ms a query in chunks of 128 against
# project_many, best of 40 paired calls, 0.115 / 0.190 at load 3.1 and
# 0.131 / 0.255 at load 7 (medians 1.6 and 1.8 times less). With AVX2 too
# (16 registers; AMD EPYC, Zen 3, 2 cores, load 12, median and best of
# paired calls): 128 rows 0.92 / 1.14 (best 0.69 / 0.90, paired ratio
# 1.29), 500 rows 0.70 / 1.18 (0.61 / 1.13, 1.65). Elsewhere (NEON,
# unmeasured) project_many stays. Tests set it.
_TILES = bool(_ckernels is not None and _ckernels.TILES)
# Batches of all the neurons where the CPU has AVX2 but not AVX-512: the
# neurons four at a time, chosen per block of pixels among those with as many
# pixels there (project_quads), instead of the groups' LANES side by side
# with a quarter of padding steps (measured in docs/results.rst). Tests set it.
_QUADS = bool(_ckernels is not None and _ckernels.QUADS)
# Vote: members per block of the window mask; the mask is (block, n_queries,
# n_places), never (n_members, n_queries, n_places). The compiled vote sums
# members in the same blocks, so that its float additions are numpy's.
_MEMBER_BLOCK = 8
# Fused softmax and vote: bytes of logits computed, normalised and voted at a
# time (a part of members), so that they, the block of the vote and the total
# stay in the 2 MB L2 cache of a core. For 64 members x 128 queries x 1000
# places no time difference was measurable (0.41 to 0.45 ms a query for
# parts of 128 KB to all 32 MB: exp and the divisions bound it); the parts
# keep 0.5 MB of logits a chunk instead of 32 MB.
_PART_BYTES = 512 * 1024
# One frame on two threads (FlyStack.vote with n_threads=2, each thread half
# the members): from this many pixel connections in the stack. The hand-off
# to the helper thread and back costs 0.02 to 0.05 ms; at 2**18 connections
# (a tenth of the 64 x 192 neurons of 205 pixels of the benchmark) a frame's
# projection and logits take about 0.1 ms, half of which the split saves.
# The benchmark model at load 1.5: 1.07 ms a frame on two threads, 1.27 on
# one (best of 200; docs/results.rst, "Prediction stages").
_SPLIT_MIN_CONNECTIONS = 2**18
# Floyd's sampling: rows per block, so a block's membership table stays in cache.
_FLOYD_BLOCK_ROWS = 1024

#: SplitMix64 (Steele, Lea and Flood, 2014): the golden-ratio increment, then
#: (shift, multiplier) pairs of the finaliser and its last shift.
SPLITMIX64_GOLDEN = 0x9E3779B97F4A7C15
SPLITMIX64_STEPS = ((30, 0xBF58476D1CE4E5B9), (27, 0x94D049BB133111EB))
SPLITMIX64_LAST_SHIFT = 31
# the same constants as the C kernel takes them (it holds none of its own):
# increment, the two multipliers, the three shifts
_SPLITMIX64_C = np.array(
    [SPLITMIX64_GOLDEN, *(m for _, m in SPLITMIX64_STEPS), *(s for s, _ in SPLITMIX64_STEPS),
     SPLITMIX64_LAST_SHIFT],
    dtype=np.uint64,
)

_backend = "auto"
# one thread builds a projection's tiles while the others wait for them
_tiles_lock = threading.Lock()


def available():
    """Whether the compiled kernels are installed.

    Returns
    -------
    available : bool

    Examples
    --------
    >>> from skdroso._core.kernels import available
    >>> isinstance(available(), bool)
    True
    """
    return _ckernels is not None


@contextmanager
def backend(name):
    """Run the kernels of ``name`` inside the block: ``"auto"``, ``"numpy"`` or ``"blas"``.

    ``"numpy"`` forces the references (the tests compare the compiled path
    with them; benchmarks time both). ``"blas"`` is ``"auto"`` except for the
    trainer: :func:`binary_product` runs as a BLAS product of the unpacked
    codes and :func:`adam_update` as numpy, the training arithmetic before
    the subset-sum products (other bits: for benchmarks only). The choice is
    read when a :class:`Projection` is built and at every call of the other
    operations; it is process-wide, a tool for tests and benchmarks, not for
    serving.

    Parameters
    ----------
    name : {"auto", "numpy", "blas"}

    Examples
    --------
    >>> from skdroso._core import kernels
    >>> with kernels.backend("numpy"):
    ...     kernels.compiled()
    False
    """
    global _backend
    if name not in ("auto", "numpy", "blas"):
        raise ValueError(f"backend must be 'auto', 'numpy' or 'blas', got {name!r}.")
    previous, _backend = _backend, name
    try:
        yield
    finally:
        _backend = previous


def compiled():
    """Whether the operations called now run compiled.

    Returns
    -------
    compiled : bool
    """
    return _ckernels is not None and _backend != "numpy"


# ---- numpy's exp, compiled ----

#: The compiled exp's variants (``_ckernels.exp_rows``): numpy's own loop
#: (AVX2 and FMA3 or AVX-512F builds of numpy on CPUs that have them) and
#: libm's ``expf`` (numpy's fallback elsewhere).
_EXP_NUMPY_LOOP, _EXP_LIBM = 1, 2
_exp_found = []


def _exp_probe():
    # float32 values on which numpy's loop and libm's expf differ many
    # times (a dense grid over the range where exp is finite and not 0,
    # the edges of its branches, random bit patterns), and the special values
    grid = np.linspace(-110.0, 95.0, 1 << 15, dtype=np.float32)
    edges = np.array(
        [0x42B17217, 0x42B17218, 0xC2CFF1B4, 0xC2CFF1B5, 0xC2AEAC50, 0xC2AEAC4F, 0xC2B00000],
        dtype=np.uint32,
    ).view(np.float32)
    near = np.concatenate([np.nextafter(edges, np.inf), np.nextafter(edges, -np.inf)])
    bits = np.random.default_rng(0).integers(0, 1 << 32, 1 << 12, dtype=np.uint64)
    special = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, -np.nan, 1e-45, -1e-45],
                       dtype=np.float32)
    return np.concatenate([grid, edges, near, bits.astype(np.uint32).view(np.float32), special])


def exp_variant():
    """Which compiled exp gives the bits of ``np.exp`` on float32 here, if any.

    numpy runs its own vector loop for float32 ``exp`` where it was built
    for AVX2 and FMA3 (or AVX-512F) and the CPU has them, and libm's
    ``expf`` elsewhere; the extension reproduces both (``exp_rows``). The
    first call compares each with ``np.exp`` on probe values (a dense grid
    of the finite range, the edges of the branches, random bit patterns,
    the special values) and keeps the one that matches every bit; a numpy
    whose loop is neither gets 0, and its own ``exp`` runs. The softmax
    kernels then run the exp in the same pass as the shift and the sums.

    Returns
    -------
    variant : int
        1 (numpy's loop), 2 (libm's ``expf``) or 0 (neither, or no
        compiled kernels).
    """
    if not compiled():
        return 0
    if not _exp_found:
        _exp_found.append(_matching_exp(np.exp))
    return _exp_found[0]


def _matching_exp(reference):
    # the compiled exp variant whose bits are those of reference (a float32
    # exp, numpy's) on every probe value, or 0
    probe = _exp_probe()
    with np.errstate(all="ignore"):
        expected = np.asarray(reference(probe), dtype=np.float32).view(np.uint32)
    for variant in (_EXP_NUMPY_LOOP, _EXP_LIBM):
        values = probe.copy()
        _ckernels.exp_rows(values, 1, values.size, variant)
        if np.array_equal(values.view(np.uint32), expected):
            return variant
    return 0


def exp_inplace(a):
    """``np.exp(a, out=a)``, compiled where :func:`exp_variant` found numpy's bits.

    Parameters
    ----------
    a : ndarray
        Overwritten with its exp (the compiled path needs float32
        C-contiguous values; others take ``np.exp``).

    Returns
    -------
    a : ndarray
        ``a`` itself.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.kernels import exp_inplace
    >>> a = np.array([0.0, 1.0, -1.0], dtype=np.float32)
    >>> bool((exp_inplace(a.copy()) == np.exp(a)).all())
    True
    """
    variant = exp_variant() if a.dtype == np.float32 and a.flags.c_contiguous else 0
    if not variant or a.size == 0:
        return np.exp(a, out=a)
    _ckernels.exp_rows(a, 1, a.size, variant)
    return a


def splitmix64(z):
    """SplitMix64 finaliser, applied elementwise to a uint64 array.

    A bijection of 64-bit integers computed with wrapping unsigned arithmetic,
    so its output is the same on every machine. The constants above are the
    only copy: :func:`floyd_indices` passes them to the C kernel, which holds
    none.

    Parameters
    ----------
    z : array-like of uint64

    Returns
    -------
    mixed : ndarray of uint64

    Examples
    --------
    >>> from skdroso._core.kernels import splitmix64
    >>> int(splitmix64(1))  # pinned: every saved model's projection depends on it
    6238072747940578789
    """
    z = np.asarray(z, dtype=np.uint64)
    with np.errstate(over="ignore"):
        for shift, multiplier in SPLITMIX64_STEPS:
            z = (z ^ (z >> np.uint64(shift))) * np.uint64(multiplier)
        z = z ^ (z >> np.uint64(SPLITMIX64_LAST_SHIFT))
    return z


def floyd_indices(seeds, n_neurons, n_features, c):
    """Sorted pixel indices of fly neurons, ``c`` distinct pixels each.

    Each neuron draws ``c`` distinct pixels with Floyd's algorithm (Bentley and
    Floyd, 1987). Its random integers come from :func:`splitmix64` of a counter
    started at ``splitmix64(seed ^ golden) + neuron * c``, reduced to ``[0, j]``
    by Lemire's multiply-shift of their upper 32 bits.

    Parameters
    ----------
    seeds : ndarray of shape (n_seeds,), uint64
    n_neurons, n_features, c : int
        Neurons per seed, pixels, connections per neuron (``1 <= c <= n_features``).

    Returns
    -------
    indices : ndarray of shape (n_seeds, n_neurons, c), int32
    """
    seeds = np.ascontiguousarray(seeds, dtype=np.uint64)
    if not compiled():
        return _floyd_indices_numpy(seeds, n_neurons, n_features, c)
    out = np.empty((len(seeds), n_neurons, c), dtype=np.int32)
    _ckernels.floyd_indices(_SPLITMIX64_C, seeds, len(seeds), n_neurons, n_features, c, out)
    return out


def _floyd_indices_numpy(seeds, n_neurons, n_features, c):
    # the reference of floyd_indices, vectorised over neurons
    n_rows = len(seeds) * n_neurons
    base = np.repeat(splitmix64(seeds ^ np.uint64(SPLITMIX64_GOLDEN)), n_neurons)
    with np.errstate(over="ignore"):
        base = base + np.tile(np.arange(n_neurons, dtype=np.uint64), len(seeds)) * np.uint64(c)
    upper = np.arange(n_features - c + 1, n_features + 1, dtype=np.uint64)
    with np.errstate(over="ignore"):
        h = splitmix64(base[:, None] + np.arange(c, dtype=np.uint64)) >> np.uint64(32)
        # a uniform integer in [0, j] from 32 random bits (Lemire's multiply-shift)
        draws = ((h * upper) >> np.uint64(32)).astype(np.intp)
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


class Projection:
    """Stacked fly projections ``F = X @ H``, in the layout of the path that runs them.

    Compiled: neurons in groups of :data:`LANES`; ``lanes[g, j, l]`` is the
    ``j``-th pixel of neuron ``g * LANES + l`` (uint16, 2 bytes a connection;
    the last group padded with neurons on pixel 0, computed and dropped).
    Batches of more than ``_ONE_MAX_ROWS`` rows, where every neuron's indices
    ascend (Floyd's draws do) and the CPU has AVX-512 or AVX2 (``_TILES``), run over
    tiles that stay in L1: the pixels in
    blocks of ``PIXEL_BLOCK``, each group's neurons adding their pixels of a
    block side by side, the neurons with fewer pixels there adding a row of
    zeros (``x + 0.0`` is ``x``), the same sums in the same order; their
    layout (about 2.5 bytes a connection) is built from ``lanes`` on the
    first batch.
    Reference: one scipy CSR matrix of the transposed projections (an int32
    index and a float32 weight of 1 a connection). The compiled layout needs
    the same number of connections for every neuron and at most 65536 pixels;
    other projections take the reference.

    Parameters
    ----------
    indices_list : list of ndarray of shape (n_neurons_k, c_k)
        Pixel indices per neuron, one array per projection, in summation order.
    n_features : int
        Number of input pixels.

    Attributes
    ----------
    compiled : bool
        Whether the compiled kernels run this projection.
    n_neurons : int
        Neurons of all projections together.
    n_connections : int
        Pixel connections of all neurons together.
    nbytes : int
        Bytes of the layout.
    """

    def __init__(self, indices_list, n_features):
        self.n_features = int(n_features)
        self.compiled = (
            compiled()
            and self.n_features <= _UINT16_PIXELS
            and len({ix.shape[1] for ix in indices_list}) == 1
        )
        if self.compiled:
            indices = np.concatenate(indices_list)
            self.n_neurons, self.c = indices.shape
            self.n_groups = -(-self.n_neurons // LANES)
            padded = np.zeros((self.n_groups * LANES, self.c), dtype=np.uint16)
            padded[: self.n_neurons] = indices
            lanes = padded.reshape(self.n_groups, LANES, self.c).transpose(0, 2, 1)
            self._layout = np.ascontiguousarray(lanes)
            # the tiles need each neuron's pixels in ascending order (their
            # order of addition) and a pixel number left for the zero row
            self._ascending = self.n_features < _UINT16_PIXELS and bool(
                (indices[:, 1:] > indices[:, :-1]).all()
            )
        else:
            self._layout = _csr_projection(indices_list, self.n_features)
            self.n_neurons = self._layout.shape[0]
        self._tiles = self._quads = None
        self.n_connections = sum(ix.size for ix in indices_list)

    def __call__(self, X, neurons=None):
        """Activations of float32 rows ``X``, shape (n_samples, n_neurons), float32.

        ``neurons=(lo, hi)`` computes the neurons ``lo`` to ``hi - 1`` only
        (the same bits as those columns of all the activations): the part of
        a thread that shares one frame's members with another.
        """
        lo, hi = (0, self.n_neurons) if neurons is None else neurons
        if not 0 <= lo < hi <= self.n_neurons:
            raise ValueError(f"neurons must be (lo, hi) with 0 <= lo < hi <= {self.n_neurons},"
                             f" got {neurons!r}.")
        if not self.compiled:
            # HT @ X.T sums each neuron's pixels in index order for every sample
            # alike, so single images and batches give bit-identical activations
            HT = self._layout if neurons is None else self._layout[lo:hi]
            return np.asarray(HT @ np.ascontiguousarray(X.T, dtype=np.float32)).T
        X = np.ascontiguousarray(X, dtype=np.float32)
        n_samples = len(X)
        # the groups of LANES neurons that hold [lo, hi)
        g0, g1 = lo // LANES, -(-hi // LANES)
        F = np.empty((n_samples, (g1 - g0) * LANES), dtype=np.float32)
        shape = (n_samples, self.n_features, self._layout[g0:g1], self.c, g1 - g0, F)
        if n_samples <= _ONE_MAX_ROWS:
            _ckernels.project_one(X, *shape)
        elif self._ascending and _QUADS and (g0, g1) == (0, self.n_groups):
            steps, offsets, neurons = self._quad_layout()
            tiles = _shared_operand(X, _sample_tiles)
            _ckernels.project_quads(tiles, n_samples, self.n_features, steps, offsets, neurons,
                                    self.n_groups, F)
        elif self._ascending and _TILES:
            steps, offsets = self._tile_layout()
            tiles = _shared_operand(X, _sample_tiles)
            _ckernels.project_tiles(tiles, n_samples, self.n_features, steps, offsets,
                                    self.n_groups, g0, g1, F)
        else:
            _ckernels.project_many(_shared_operand(X, _padded_transpose), *shape)
        return F[:, lo - g0 * LANES : hi - g0 * LANES]

    def _tile_layout(self):
        # the layout of project_tiles, built by one thread on the first batch
        with _tiles_lock:
            if self._tiles is None:
                self._tiles = self._build_tiles()
        return self._tiles

    def _quad_layout(self):
        # the layout of project_quads, built by one thread on the first batch
        with _tiles_lock:
            if self._quads is None:
                self._quads = self._build_quads()
        return self._quads

    def _build_quads(self):
        # for each block of QUAD_BLOCK pixels, quads of neurons of similar
        # pixel counts there: their neurons, where their steps start, and the
        # steps (4 pixels each, the zero row n_features as padding); the
        # offsets and neurons first, then the steps (quad_layout)
        n_blocks = -(-self.n_features // _ckernels.QUAD_BLOCK)
        n_quads = self.n_groups * LANES // 4
        offsets = np.empty(n_blocks * n_quads + 1, dtype=np.int64)
        neurons = np.empty(n_blocks * n_quads * 4, dtype=np.int32)
        shape = (self._layout, self.c, self.n_groups, self.n_neurons, self.n_features, offsets,
                 neurons)
        _ckernels.quad_layout(*shape, np.empty(0, dtype=np.uint16))
        steps = np.empty(int(offsets[-1]) * 4, dtype=np.uint16)
        _ckernels.quad_layout(*shape, steps)
        return steps, offsets, neurons

    def _build_tiles(self):
        # for each block of pixels, then each group, `depth` steps of LANES
        # pixels (the t-th pixel of each neuron of the group in the block, or
        # the zero row n_features), and where each (block, group) starts, in
        # steps: the offsets first, then the steps (tile_layout, 10 ms for the
        # benchmark model against 110 to 180 ms in numpy)
        n_blocks = -(-self.n_features // _ckernels.PIXEL_BLOCK)
        offsets = np.empty(n_blocks * self.n_groups + 1, dtype=np.int64)
        shape = (self._layout, self.c, self.n_groups, self.n_neurons, self.n_features, offsets)
        _ckernels.tile_layout(*shape, np.empty(0, dtype=np.uint16))
        steps = np.empty(int(offsets[-1]) * LANES, dtype=np.uint16)
        _ckernels.tile_layout(*shape, steps)
        return steps, offsets

    @property
    def nbytes(self):
        """Bytes of the layout (and of the tiles' layout, once built)."""
        if self.compiled:
            tiles = sum(a.nbytes for layout in (self._tiles, self._quads) if layout is not None
                        for a in layout)
            return self._layout.nbytes + tiles
        return sum(a.nbytes for a in (self._layout.data, self._layout.indices, self._layout.indptr))


def _sample_tiles(X):
    # the pixels of project_tiles: (n_tiles, n_features + 1, TILE_SAMPLES),
    # tiles of TILE_SAMPLES rows transposed, the last pixel row zeros
    n_samples, n_features = X.shape
    size = _ckernels.TILE_SAMPLES
    n_full, rest = divmod(n_samples, size)
    tiles = np.zeros((n_full + (rest > 0), n_features + 1, size), dtype=np.float32)
    full = X[: n_full * size].reshape(n_full, size, n_features)
    tiles[:n_full, :n_features] = full.transpose(0, 2, 1)
    if rest:
        tiles[n_full, :n_features, :rest] = X[n_full * size :].T
    return tiles


def _padded_transpose(X):
    # the batch projection kernel's operand: X.T, its rows (one per pixel)
    # padded with zeros to whole blocks of SAMPLE_BLOCK samples
    n_samples, n_features = X.shape
    stride = -(-n_samples // _ckernels.SAMPLE_BLOCK) * _ckernels.SAMPLE_BLOCK
    XT = np.zeros((n_features, stride), dtype=np.float32)
    XT[:, :n_samples] = X.T
    return XT


class _SharedRows:
    """Rows whose transposed pixels several projections share (see :func:`shared_rows`)."""

    def __init__(self, X):
        self.X = X
        self.holders = 0
        self.lock = threading.Lock()
        self.operands = {}  # builder -> its operand of X

    def operand(self, build):
        with self.lock:  # the first projection builds it, the others wait for it
            if build not in self.operands:
                self.operands[build] = build(self.X)
            return self.operands[build]


_shared = {}  # id(X) -> _SharedRows, while a shared_rows(X) block runs
_shared_lock = threading.Lock()


@contextmanager
def shared_rows(X):
    """Inside the block, the projections of ``X`` itself share one transposed copy of it.

    The compiled batch projection reads the pixels transposed (one row of
    samples per pixel); building that copy of 1000 rows of 2048 pixels
    costs about as much as the projection itself. An ensemble fits every
    member on the same rows, each through its own :class:`Projection`:
    inside this block the first of them transposes ``X`` and the others
    reuse it. Only the very array ``X`` (the same object, float32 and
    C-contiguous, as the members' validation returns it) is shared, so a
    member that converts or slices its input projects as usual; the rows
    must not change inside the block (the caller's guarantee: a fit reads
    them). Blocks of the same ``X`` nest, and threads may project at once.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features)

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.kernels import Projection, shared_rows
    >>> X = np.random.default_rng(0).random((20, 8), dtype=np.float32)
    >>> projection = Projection([np.array([[0, 1], [2, 7]])], 8)
    >>> with shared_rows(X):
    ...     F = projection(X)
    >>> bool((F == projection(X)).all())
    True
    """
    with _shared_lock:
        entry = _shared.get(id(X))
        if entry is None:
            entry = _shared[id(X)] = _SharedRows(X)
        entry.holders += 1
    try:
        yield
    finally:
        with _shared_lock:
            entry.holders -= 1
            if entry.holders == 0:
                del _shared[id(X)]


def _shared_operand(X, build):
    # build(X) (a transposed copy of X), shared inside a shared_rows(X) block
    entry = _shared.get(id(X))
    if entry is not None and entry.X is X:
        return entry.operand(build)
    return build(X)


def _csr_projection(indices_list, n_features):
    # the reference layout: the transposed projections one above the other
    lengths = np.concatenate([np.full(len(ix), ix.shape[1]) for ix in indices_list])
    indptr = np.zeros(len(lengths) + 1, dtype=np.int32)
    np.cumsum(lengths, out=indptr[1:])
    col = np.concatenate([ix.ravel() for ix in indices_list]).astype(np.int32)
    data = np.ones(len(col), dtype=np.float32)
    return sp.csr_matrix((data, col, indptr), shape=(len(lengths), n_features), dtype=np.float32)


class Int8Layers:
    """Stacked int8 output layers ``logits = (O @ Wq) * scale + b``, in the layout of their path.

    Compiled: each row of classes padded with zeros to a multiple of
    ``ROW_ALIGN`` (64) bytes, so that the kernel's blocks of classes are
    whole vectors; one pass adds the int8 rows a code selects (a block of
    classes at a time, in registers), then scales and shifts the sums; for
    batches, int8 dot products over every neuron instead (AVX-512 VNNI, AMX
    or AVX2, in quads of neurons, built on first use), the same integers.
    Reference: numpy gathers of the selected rows for a few codes, one BLAS
    product per member on the integer-valued float32 weights for more, then
    ``acc *= scale; acc += bias``. The sums are exact integers on both paths
    and the scaling rounds twice on both (the extension is compiled with
    ``-ffp-contract=off``, so no FMA fuses it): the same bits.

    Parameters
    ----------
    weights : ndarray of shape (n_members, n_neurons, n_classes), int8
    scale : ndarray of shape (n_members,), float32
    bias : ndarray of shape (n_members, n_classes), float32

    Attributes
    ----------
    compiled : bool
        Whether the compiled kernel computes these logits.
    weights : ndarray of shape (n_members, n_neurons, n_classes), int8
        The weights (a view of the padded layout when compiled).
    """

    def __init__(self, weights, scale, bias):
        if weights.dtype != np.int8 or weights.ndim != 3:
            raise ValueError("Int8Layers needs int8 weights of shape (members, neurons, classes).")
        n_members, n_neurons, n_classes = weights.shape
        self.compiled = compiled()
        if self.compiled:
            stride = -(-n_classes // ROW_ALIGN) * ROW_ALIGN
            self._padded = np.zeros((n_members, n_neurons, stride), dtype=np.int8)
            self._padded[..., :n_classes] = weights
            weights = self._padded[..., :n_classes]
        self._packed = None
        self.weights = weights
        self.scale = np.ascontiguousarray(scale, dtype=np.float32).reshape(n_members)
        self.bias = np.ascontiguousarray(bias, dtype=np.float32).reshape(n_members, n_classes)

    def __call__(self, codes, members=None):
        """Logits of binary codes, shape (n_members, n_samples, n_classes), float32.

        Parameters
        ----------
        codes : ndarray of shape (n_samples, n_members, n_neurons), bool
            Any number of ones per code (up to 255 the sums run in int16,
            ``255 * -128 >= -2**15``, above in int32); with ``members``, the
            codes of those members, shape (n_samples, hi - lo, n_neurons).
        members : tuple of int, default=None
            ``(lo, hi)``: the logits of members ``lo`` to ``hi - 1`` only, of
            shape (hi - lo, n_samples, n_classes), the same bits as those rows
            of all the members' logits; ``None`` is every member.
        """
        n_members, n_neurons, n_classes = self.weights.shape
        lo, hi = (0, n_members) if members is None else members
        if not 0 <= lo < hi <= n_members:
            raise ValueError(f"members must be (lo, hi) with 0 <= lo < hi <= {n_members},"
                             f" got {members!r}.")
        if codes.dtype != bool or codes.ndim != 3 or codes.shape[1:] != (hi - lo, n_neurons):
            raise ValueError(
                f"Int8Layers needs boolean codes of shape (n_samples, {hi - lo}, {n_neurons}),"
                f" got {codes.dtype} {codes.shape}."
            )
        part = slice(lo, hi)
        scale, bias = self.scale[part], self.bias[part]
        n_samples = codes.shape[0]
        if not self.compiled:
            acc = _code_sums_numpy(self.weights[part], codes)
            acc *= scale[:, None, None]
            acc += bias[:, None, :]
            return acc
        out = np.empty((hi - lo, n_samples, n_classes), dtype=np.float32)
        stride = self._padded.shape[2]
        codes = np.ascontiguousarray(codes).view(np.uint8)
        if _ckernels.DOT and n_samples >= _DOT_MIN_ROWS:
            tiles = n_samples >= _AMX_MIN_ROWS and _ckernels.amx()
            dot = _ckernels.logits_amx if tiles else _ckernels.logits_dot
            dot(self._quads()[part], hi - lo, n_neurons, n_classes, stride, codes, n_samples,
                scale, bias, out)
        elif _TABLES and n_samples >= _TABLES_MIN_ROWS:
            _ckernels.logits_tables(self._padded[part], hi - lo, n_neurons, n_classes, stride,
                                    codes, n_samples, scale, bias, out)
        elif _ckernels.MADD and n_samples >= _MADD_MIN_ROWS:
            _ckernels.logits_madd(self._quads()[part], hi - lo, n_neurons, n_classes, stride,
                                  codes, n_samples, scale, bias, out)
        else:
            rows = _ckernels.logits_stream if _STREAM else _ckernels.logits
            rows(self._padded[part], hi - lo, n_neurons, n_classes, stride, codes, n_samples,
                 scale, bias, out)
        return out

    def _quads(self):
        # the layout of the dot-product kernel, built on its first use:
        # (n_members, ceil(n_neurons / 4), stride, 4), the neurons padded with zeros
        if self._packed is None:
            n_members, n_neurons, stride = self._padded.shape
            n4 = -(-n_neurons // 4)
            rows = np.zeros((n_members, 4 * n4, stride), dtype=np.int8)
            rows[:, :n_neurons] = self._padded
            self._packed = np.ascontiguousarray(
                rows.reshape(n_members, n4, 4, stride).transpose(0, 1, 3, 2)
            )
        return self._packed

    @property
    def nbytes(self):
        """Bytes of the layouts (weights, scale and bias)."""
        weights = self._padded if self.compiled else self.weights
        packed = 0 if self._packed is None else self._packed.nbytes
        return weights.nbytes + packed + self.scale.nbytes + self.bias.nbytes


def _code_sums_numpy(weights, codes):
    # the reference of the compiled row sums: exact integer sums as float32,
    # numpy gathers of each code's rows for a few codes, BLAS for more
    O = codes.transpose(1, 0, 2)
    n_members, n_samples = O.shape[:2]
    acc = np.empty((n_members, n_samples, weights.shape[2]), np.float32)
    if n_samples > _GATHER_MAX_ROWS:
        for m in range(n_members):
            # integer-valued float32 weights: BLAS sums them exactly
            np.matmul(O[m].astype(np.float32), weights[m].astype(np.float32), out=acc[m])
        return acc
    counts = O.sum(axis=2)
    # int16 sums are twice as fast as int32 and exact while they cannot overflow
    exact16 = counts.max(initial=0) * -int(np.iinfo(np.int8).min) <= np.iinfo(np.int16).max
    sum_dtype = np.int16 if exact16 else np.int32
    member = np.arange(n_members)[:, None]
    for i in range(n_samples):
        if (counts[:, i] == counts[0, i]).all():
            # the same number of ones in every member's code (a FlyStack's): one gather
            active = np.nonzero(O[:, i])[1].reshape(n_members, counts[0, i])
            acc[:, i] = weights[member, active].sum(axis=1, dtype=sum_dtype)
        else:
            for m in range(n_members):
                acc[m, i] = weights[m][O[m, i]].sum(axis=0, dtype=sum_dtype)
    return acc


def top_k(F, k):
    """The ``k`` largest values of each row of ``F`` as ones, the lowest index first on ties.

    The binarisation of :func:`skdroso._core.encoding.binarize_top` (see
    there); compiled for C-contiguous float32 activations, by quickselect on
    integer keys of the floats (``-0`` and ``+0`` one key, as numpy compares
    them), numpy's partition otherwise.

    Parameters
    ----------
    F : ndarray of shape (n_samples, n_neurons)
        Finite activations.
    k : int
        Ones per row, ``1 <= k <= n_neurons``.

    Returns
    -------
    O : ndarray of shape (n_samples, n_neurons), bool
    """
    n_rows, n = F.shape
    if k >= n:
        return np.ones(F.shape, dtype=bool)
    if not (compiled() and F.dtype == np.float32 and F.flags.c_contiguous):
        return _top_k_numpy(F, k)
    O = np.empty(F.shape, dtype=bool)
    _ckernels.top_k(F, n_rows, n, k, O.view(np.uint8))
    return O


def _top_k_numpy(F, k):
    # the reference of top_k
    n_neurons = F.shape[1]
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


def range_vote(scores, r):
    """Sum of the members' scores inside a window around each member's best place.

    For members ``d`` with scores ``s^d`` (the paper's "Voting Mechanism")::

        p^d = argmax(s^d)
        v^d_i = s^d_i if max(0, p^d - r) <= i <= min(n_places - 1, p^d + r) else 0
        f = sum_d v^d

    Parameters
    ----------
    scores : ndarray of shape (n_members, n_queries, n_places)
        Softmax scores ``s^d`` of each member for each query.
    r : int
        Window half-width in places (see
        :func:`skdroso._core.vote.resolve_vote_range`); at least 0.

    Returns
    -------
    f : ndarray of shape (n_queries, n_places)
        The vote score of each query, in the dtype of ``scores``; ``argmax``
        (first index on ties) is the matched place.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.kernels import range_vote
    >>> scores = np.array([[[0.1, 0.6, 0.2, 0.1]],
    ...                    [[0.0, 0.1, 0.1, 0.8]]])
    >>> range_vote(scores, r=1)
    array([[0.1, 0.6, 0.3, 0.9]])
    """
    n_members, n_queries, n_places = scores.shape
    r = min(r, n_places)  # a wider window changes nothing; best + r cannot overflow
    unbounded = r >= n_places - 1
    if not (compiled() and scores.dtype == np.float32 and n_places > 0):
        return _range_vote_numpy(scores, r, unbounded)
    scores = np.ascontiguousarray(scores)
    return _compiled_vote(lambda lo, hi: scores[lo:hi], scores.shape, r, normalise=False)


def softmax_vote(logits, r):
    """Every member's softmax scores, in place, and their range vote.

    The same numbers as ``softmax`` of every row, then :func:`range_vote`,
    bit for bit; compiled, the normalisation of each row and its vote run
    while the row is in cache (one pass over the scores instead of four).

    Parameters
    ----------
    logits : ndarray of shape (n_members, n_queries, n_places)
        Overwritten with the softmax scores where C-contiguous (the compiled
        path needs float32 C-contiguous logits; others take the reference).
    r : int
        Window half-width in places, at least 0.

    Returns
    -------
    f : ndarray of shape (n_queries, n_places)
        The vote score of each query, in the dtype of ``logits``.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.kernels import softmax_vote
    >>> logits = np.log(np.array([[[1, 6, 2, 1]], [[1, 1, 1, 7]]], dtype=np.float32))
    >>> softmax_vote(logits, r=1).round(2)
    array([[0.1, 0.6, 0.3, 0.7]], dtype=float32)
    """
    n_members, n_queries, n_places = logits.shape
    if not (
        compiled() and logits.dtype == np.float32 and logits.flags.c_contiguous and n_places > 0
    ):
        scores = softmax(logits.reshape(-1, n_places), copy=False)
        return range_vote(scores.reshape(logits.shape), r)
    return _compiled_vote(lambda lo, hi: logits[lo:hi], logits.shape, r, normalise=True)


def softmax_rows(logits):
    """The softmax of every row of ``logits``, in place: :func:`~skdroso._core.softmax.softmax`.

    The same bits as ``softmax(logits, copy=False)``: the same maxima
    subtracted, numpy's ``exp``, each row divided by its sum in numpy's
    pairwise order.

    Parameters
    ----------
    logits : ndarray of shape (..., n_classes)
        Overwritten with the scores (the compiled path needs float32
        C-contiguous logits; others take the reference).

    Returns
    -------
    scores : ndarray of the shape of ``logits``
        ``logits`` itself where it was overwritten.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.kernels import softmax_rows
    >>> softmax_rows(np.log(np.array([[1, 3]], dtype=np.float32)))
    array([[0.25, 0.75]], dtype=float32)
    """
    n = logits.shape[-1]
    if not (compiled() and logits.dtype == np.float32 and logits.flags.c_contiguous and n > 0):
        return softmax(logits.reshape(-1, n), copy=False).reshape(logits.shape)
    n_rows = logits.size // n
    variant = exp_variant()
    if variant:
        _ckernels.softmax_rows(logits, n_rows, n, variant)
        return logits
    _ckernels.shift_rows(logits, n_rows, n)
    np.exp(logits, out=logits)
    _ckernels.normalise_rows(logits, n_rows, n)
    return logits


def streamed_softmax_vote(member_logits, shape, r):
    """:func:`softmax_vote` of logits computed a few members at a time.

    ``member_logits(lo, hi)`` gives the logits of members ``lo`` to ``hi - 1``;
    compiled, each part is normalised and voted while it is in cache (about
    ``_PART_BYTES`` a part), so that the logits of a large batch are
    never all in memory at once. The same bits as :func:`softmax_vote` of all
    the logits.

    Parameters
    ----------
    member_logits : callable
        ``member_logits(lo, hi)``: float32 logits of shape
        ``(hi - lo, n_queries, n_places)``, C-contiguous, which the call may
        overwrite.
    shape : tuple of int
        ``(n_members, n_queries, n_places)``.
    r : int
        Window half-width in places, at least 0.

    Returns
    -------
    f : ndarray of shape (n_queries, n_places), float32
        The vote score of each query, as :func:`softmax_vote` returns it.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.kernels import softmax_vote, streamed_softmax_vote
    >>> logits = np.random.default_rng(0).random((3, 2, 5), dtype=np.float32)
    >>> f = streamed_softmax_vote(lambda lo, hi: logits[lo:hi].copy(), logits.shape, 1)
    >>> bool((f == softmax_vote(logits.copy(), 1)).all())
    True
    """
    n_members, n_queries, n_places = shape
    if not (compiled() and n_places > 0):
        return softmax_vote(member_logits(0, n_members), r)
    return _compiled_vote(member_logits, shape, r, normalise=True, keep=False)


def _compiled_vote(member_scores, shape, r, normalise, keep=True):
    # range_vote (of softmax scores, with normalise: member_scores gives
    # logits) of the members' scores, fetched a part of members at a time:
    # each block of members summed into `block`, then added to f, as the
    # reference does; a part may hold several blocks (one frame: all members);
    # without keep, the parts are scratch: only the windows' scores are divided
    n_members, n_queries, n_places = shape
    r = min(r, n_places)
    members_per_block = vote_block(n_members, n_places, r)
    part = max(1, _PART_BYTES // max(1, 4 * n_queries * n_places))
    f = np.zeros((n_queries, n_places), dtype=np.float32)
    block = np.empty_like(f)
    # the exp in the vote's pass over each row, where it has numpy's bits
    variant = exp_variant() if normalise else 0
    extra = (variant, False, keep) if normalise else ()
    for a in range(0, n_members, part):
        b = min(a + part, n_members)
        scores = member_scores(a, b)
        if normalise and not variant:
            _ckernels.shift_rows(scores, (b - a) * n_queries, n_places)
            np.exp(scores, out=scores)
        vote = _ckernels.normalise_vote_members if normalise else _ckernels.vote_members
        lo = a
        while lo < b:
            # the members of this part in lo's block
            hi = min(b, (lo // members_per_block + 1) * members_per_block)
            if lo % members_per_block == 0:
                block.fill(0)
            vote(scores[lo - a : hi - a], hi - lo, n_queries, n_places, r, block, *extra)
            if hi % members_per_block == 0 or hi == n_members:
                f += block
            lo = hi
    return f


def vote_block(n_members, n_places, r):
    """Members per block of the compiled vote: each block is summed apart, then added to the total.

    The blocks of the reference's window mask (``_MEMBER_BLOCK`` members), or
    one block of every member where the window is the whole route (the
    unbounded soft vote). The float additions of any vote path follow them.

    Parameters
    ----------
    n_members, n_places : int
    r : int
        Window half-width in places, at least 0.

    Returns
    -------
    per_block : int
    """
    return max(1, n_members) if min(r, n_places) >= n_places - 1 else _MEMBER_BLOCK


#: The most ones a code may have for int16 sums of int8 rows: ``255 * -128 >= -2**15``.
_INT16_MAX_ONES = np.iinfo(np.int16).max // -int(np.iinfo(np.int8).min)


def frame_vote_fits(projection, layers, k):
    """Whether :func:`frame_vote` can vote one frame of these layers in one compiled call.

    It needs the compiled projection and int8 layers, codes of ``1 <= k <
    n_neurons`` ones whose sums fit int16 (``k <= 255``), members whose
    neurons fill whole groups of ``LANES`` (``n_neurons`` a multiple of it),
    and a compiled exp with numpy's bits (:func:`exp_variant`). Elsewhere
    the frame takes the calls :func:`frame_vote` stands for, one by one.
    """
    n_neurons = layers.weights.shape[1]
    return (
        compiled()
        and projection.compiled
        and layers.compiled
        and 1 <= k < n_neurons
        and k <= _INT16_MAX_ONES
        and n_neurons % LANES == 0
        and exp_variant() != 0
    )


def frame_vote_plan(projection, layers, k, r, members):
    """What :func:`frame_vote` passes the compiled kernel for members ``lo`` to ``hi - 1``.

    The members' slices of the layouts and their sizes, made once per
    stack and part (a frame's call then only adds the frame).

    Parameters
    ----------
    projection : Projection
        The stack's projection.
    layers : Int8Layers
        The stack's output layers.
    k : int
        Ones per code.
    r : int
        Window half-width of the vote, in places.
    members : tuple of int
        ``(lo, hi)``.

    Returns
    -------
    plan : tuple
    """
    n_members, n_neurons, n_classes = layers.weights.shape
    lo, hi = members
    r = min(r, n_classes)
    g0, g1 = lo * n_neurons // LANES, hi * n_neurons // LANES
    part = slice(lo, hi)
    return (
        projection.n_features, projection._layout[g0:g1], projection.c, g1 - g0, 0, hi - lo,
        n_neurons, k, layers._padded[part], n_classes, layers._padded.shape[2],
        layers.scale[part], layers.bias[part], r, vote_block(n_members, n_classes, r),
    )


def frame_vote(plan, x, blocks, pending=None):
    """One frame's vote by the members of a :func:`frame_vote_plan`, in one compiled call.

    The calls a frame's vote makes one by one (:class:`Projection`,
    :func:`top_k`, :class:`Int8Layers`, then :func:`streamed_softmax_vote`'s
    softmax and window sums, block by block of :func:`vote_block` members),
    made in C with the GIL released once: the same functions in the same
    order, so the same bits. Two threads that share a frame's members each
    make one such call instead of waiting on each other for the interpreter
    between the steps. Check :func:`frame_vote_fits` first.

    Parameters
    ----------
    plan : tuple
        :func:`frame_vote_plan` of the members ``lo`` to ``hi - 1``.
    x : ndarray of shape (1, n_features), float32, C-contiguous
        The frame.
    blocks : ndarray of shape (n_blocks, n_classes), float32
        Overwritten with the sum of each block's votes, in order (the
        ``block`` that :func:`streamed_softmax_vote` adds to its total);
        the first block starts at the first member voted (``lo``, or
        after ``pending``'s), and the last may be part of one (a block
        that another call goes on with, :func:`frame_vote_rest`).
    pending : ndarray of shape (n_pending, n_classes), float32, default=None
        Overwritten with the logits of the first ``n_pending`` members,
        which this call scores but does not vote: the end of a block that
        another call started (:func:`frame_vote_rest` adds them).

    Returns
    -------
    finite : bool
        False where an activation overflowed float32; nothing is voted then
        (:func:`skdroso._core.encoding.project` of the frame raises the error).
    """
    return _ckernels.frame_vote(*_frame_args(plan, x, blocks, pending))


_NO_PENDING = np.empty((0, 0), np.float32)


def _frame_args(plan, x, blocks, pending=None):
    # the compiled frame_vote's arguments: the frame, the plan, the exp and
    # row kernel of this machine, the pending members and the blocks
    if pending is None:
        pending = _NO_PENDING
    return (x, *plan, exp_variant(), _STREAM, len(pending), pending, blocks)


def frame_vote_rest(pending, r, block):
    """Add the votes of :func:`frame_vote`'s pending members to the block another call began.

    The rest of that block's members, in order, after the ones the other
    call added: the same additions as the block voted by one call.

    Parameters
    ----------
    pending : ndarray of shape (n_pending, n_classes), float32
        The logits :func:`frame_vote` left there (overwritten: scratch).
    r : int
        Window half-width of the vote, in places.
    block : ndarray of shape (n_classes,), float32
        The partial block, added to in place.
    """
    n, n_classes = pending.shape
    _ckernels.normalise_vote_members(pending, n, 1, n_classes, r, block, exp_variant(), False,
                                     False)


def frame_vote_pair_available():
    """Whether :func:`frame_vote_pair` can run: the compiled module with its helper thread.

    The helper is a POSIX thread of the compiled module (not there on
    Windows, nor where ``backend("numpy")`` is forced); elsewhere two
    threads share a frame through :func:`frame_vote` calls on Python
    threads, a fixed half each, then :func:`frame_vote_rest` and a sum of
    the blocks.

    Returns
    -------
    available : bool
    """
    return compiled() and hasattr(_ckernels, "frame_vote_pair")


def frame_vote_pair(plan, x, blocks):
    """One frame's vote by :func:`frame_vote`, its members shared with the module's own thread.

    The same as ``frame_vote(plan, x, blocks)`` then ``np.add.reduce(blocks,
    axis=0)`` (the blocks added one after the other, in order): the same
    bits, on two threads, with no return to the interpreter between them.
    The second thread is a POSIX thread of the compiled module, posted to
    without the GIL (about 5 us, against 16 for ``concurrent.futures``). It
    takes members two at a time from the first one up while the caller takes
    them from the last one down, until the two meet, so that a thread that
    runs slower (begun late, its core lent to other work for a while, a
    slower core) scores fewer members and the two end within two members of
    each other; each then votes its own members' blocks, the caller adding
    its first members to the block that the helper's last ones began, after
    them. Where the helper is busy with another frame, or has not begun by
    the time the caller is done, the caller has scored every member itself.
    Check :func:`frame_vote_pair_available` first.

    Parameters
    ----------
    plan : tuple
        :func:`frame_vote_plan` of every member (``(0, n_members)``).
    x : ndarray of shape (1, n_features), float32, C-contiguous
    blocks : ndarray of shape (n_blocks, n_classes), float32
        Scratch for the blocks' sums.

    Returns
    -------
    vote : ndarray of shape (1, n_classes), float32, or None
        None where an activation overflowed float32 (see :func:`frame_vote`).
    """
    out = np.empty((1, blocks.shape[1]), np.float32)
    finite = _ckernels.frame_vote_pair(_frame_args(plan, x, blocks), out)
    return out if finite else None


def _range_vote_numpy(scores, r, unbounded):
    # the reference of range_vote
    n_members, n_queries, n_places = scores.shape
    r = min(r, n_places)  # as the compiled loop: best + r cannot overflow
    best = np.argmax(scores, axis=2)  # (n_members, n_queries)
    places = np.arange(n_places, dtype=np.intp)
    f = np.zeros((n_queries, n_places), dtype=scores.dtype)
    if unbounded:
        # every window covers the whole route: the unbounded soft vote
        return np.add.reduce(scores, axis=0, out=f)
    inside = np.empty((min(_MEMBER_BLOCK, n_members), n_queries, n_places), dtype=bool)
    kept = np.empty(inside.shape, dtype=scores.dtype)
    for lo in range(0, n_members, _MEMBER_BLOCK):
        block = slice(lo, lo + _MEMBER_BLOCK)
        m = len(scores[block])
        np.less_equal(places, (best[block] + r)[:, :, None], out=inside[:m])
        inside[:m] &= places >= (best[block] - r)[:, :, None]
        np.multiply(scores[block], inside[:m], out=kept[:m])
        f += kept[:m].sum(axis=0)
    return f


# ---- the multi-candidate vote (each member's n best places, each with its window) ----


def candidate_weights(n_candidates):
    """Weights ``w_j = 1 / j`` of a member's ``j``-th best place, ``j = 1..n``.

    Parameters
    ----------
    n_candidates : int
        Number of places each member votes for.

    Returns
    -------
    w : ndarray of shape (n_candidates,), float64

    Examples
    --------
    >>> from skdroso._core.kernels import candidate_weights
    >>> candidate_weights(3).tolist()
    [1.0, 0.5, 0.3333333333333333]
    """
    return 1.0 / np.arange(1, n_candidates + 1)


def top_candidates(scores, n_candidates):
    """Each member's ``n_candidates`` best places, best first, lowest index on ties.

    Parameters
    ----------
    scores : ndarray of shape (n_members, n_queries, n_places)
    n_candidates : int
        At most ``n_places``.

    Returns
    -------
    places : ndarray of shape (n_members, n_queries, n_candidates), intp
        ``places[..., 0]`` is ``argmax`` of the scores.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.kernels import top_candidates
    >>> top_candidates(np.array([[[0.2, 0.5, 0.2, 0.1]]]), 3).tolist()
    [[[1, 0, 2]]]
    """
    best = np.argmax(scores, axis=2)[..., None]
    if n_candidates == 1:
        return best
    # n passes of argmax, each best place masked out for the next: argmax takes
    # the first of tied places, so ties go to the lower place (no full sort)
    places = np.empty(scores.shape[:2] + (n_candidates,), dtype=np.intp)
    places[..., :1] = best
    rest = scores.copy()  # scores are probabilities: -inf lies below every one
    for j in range(1, n_candidates):
        np.put_along_axis(rest, places[..., j - 1 : j], -np.inf, axis=2)
        places[..., j : j + 1] = np.argmax(rest, axis=2)[..., None]
    return places


def candidate_vote(scores, r, n_candidates=1):
    """The range vote generalised to each member's ``n_candidates`` best places.

    Member ``d``'s ``j``-th best place ``p^d_j`` (``j = 1..n``, lowest index
    on ties) opens its own window ``W^d_j = [p^d_j - r, p^d_j + r]`` (clipped
    to the route) with weight ``w_j = 1 / j``::

        c^d_i = sum_j w_j [i in W^d_j]      (coverage of place i)
        v^d_i = c^d_i s^d_i,                f = sum_d v^d

    that is, ``f`` is the weighted sum of ``n`` range votes, the ``j``-th
    centred on every member's ``j``-th best place. With ``n = 1`` it is the
    paper's vote, computed by :func:`range_vote` (the same bits). Properties:
    ``f`` is at least the paper's vote and at most ``(w_1 + ... + w_n)`` times
    the unbounded soft vote, place by place; a place near several of a
    member's candidates collects that member's score once per window, so
    agreement between a member's candidates counts.

    The arithmetic, in this order (its definition: the numpy reference and
    the compiled loop ``candidate_votes`` make these float operations):
    ``f`` starts as :func:`range_vote` (the first candidates, ``w_1 = 1``);
    then, a block of ``_MEMBER_BLOCK`` members at a time, each member's
    coverage by its other candidates adds ``w_2, w_3, ...`` in that order
    from 0, is multiplied by its scores, the block's products are summed
    member after member from the first, and the block's sum is added to
    ``f``. A query's ``f`` never depends on the rest of the batch.

    Parameters
    ----------
    scores : ndarray of shape (n_members, n_queries, n_places)
        Softmax scores ``s^d``.
    r : int
        Window half-width in places, at least 0.
    n_candidates : int, default=1
        Places each member votes for; more than ``n_places`` means all.

    Returns
    -------
    f : ndarray of shape (n_queries, n_places), in the dtype of ``scores``

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.kernels import candidate_vote
    >>> scores = np.array([[[0.1, 0.6, 0.2, 0.1]],
    ...                    [[0.0, 0.1, 0.1, 0.8]]])
    >>> candidate_vote(scores, r=0, n_candidates=1)
    array([[0. , 0.6, 0. , 0.8]])
    >>> candidate_vote(scores, r=0, n_candidates=2)
    array([[0.  , 0.65, 0.1 , 0.8 ]])
    """
    n_members, n_queries, n_places = scores.shape
    n_candidates = min(int(n_candidates), n_places)
    f = range_vote(scores, r)
    if n_candidates <= 1 or n_places == 0 or n_members == 0:
        return f
    r = min(r, n_places)  # a wider window changes nothing; place + r cannot overflow
    weights = candidate_weights(n_candidates)[1:].astype(scores.dtype)
    if not (compiled() and scores.dtype == np.float32):
        return _candidate_votes_numpy(scores, r, weights, f)
    _ckernels.candidate_votes(np.ascontiguousarray(scores), n_members, n_queries, n_places, r,
                              n_candidates, weights, _MEMBER_BLOCK, f)
    return f


def _candidate_votes_numpy(scores, r, weights, f):
    # the reference of the compiled candidate_votes: f += the other candidates'
    # weighted windows, a block of members at a time. The temporaries (the
    # scores masked for the next argmax, the coverage and its masks) are
    # (block, n_queries, n_places), never copies of all the scores
    # (skdroso._core.vote.candidate_vote_bytes counts them)
    n_places = scores.shape[2]
    for lo in range(0, len(scores), _MEMBER_BLOCK):
        block = scores[lo : lo + _MEMBER_BLOCK]
        places = top_candidates(block, len(weights) + 1)[..., 1:]
        lower = np.maximum(places - r, 0)
        upper = np.minimum(places + r, n_places - 1) + 1
        coverage = _coverage(lower, upper, weights, n_places)
        coverage *= block
        f += np.add.reduce(coverage, axis=0)
        del places, lower, upper, coverage  # freed before the next block's
    return f


def _coverage(lower, upper, weights, n_places):
    """``c_i = sum_j w_j [lower_j <= i < upper_j]``, the weights added in order ``j``."""
    place = np.arange(n_places)
    shape = lower.shape[:2] + (n_places,)
    coverage = np.zeros(shape, dtype=weights.dtype)
    inside = np.empty(shape, dtype=bool)
    above = np.empty(shape, dtype=bool)
    for j in range(lower.shape[2]):
        np.less(place, upper[..., j, None], out=inside)
        np.greater_equal(place, lower[..., j, None], out=above)
        inside &= above
        np.add(coverage, weights[j], out=coverage, where=inside)
    return coverage


# ---- end of the multi-candidate vote ----


# ---- training products on binary codes (the method of the Four Russians) ----

#: Columns of a binary matrix read together by :func:`binary_product`: each
#: group's 16 subset sums are one table.
GROUP_BITS = 4
_GROUP_VALUES = 1 << GROUP_BITS
# columns per tile of the numpy reference (memory only: the sums are
# elementwise in the columns, so the tiling changes no bit)
_REFERENCE_TILE = 1024


def pack_codes(O):
    """Binary codes packed 8 a byte, the operand of :func:`binary_product`.

    Bit ``t`` of byte ``q`` is column ``8 q + t`` (numpy's ``packbits`` with
    ``bitorder="little"``); a last byte of fewer columns is padded with zeros.

    Parameters
    ----------
    O : array-like of shape (n_rows, n_bits)
        Binary codes: bool, or numbers that are all 0 or 1.

    Returns
    -------
    packed : ndarray of shape (n_rows, ceil(n_bits / 8)), uint8

    Raises
    ------
    ValueError
        If ``O`` is not two-dimensional, has no column, or holds a value other
        than 0 and 1.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.kernels import pack_codes
    >>> pack_codes(np.array([[1, 0, 1, 0, 0, 0, 0, 0, 1]]))
    array([[5, 1]], dtype=uint8)
    """
    O = np.asarray(O)
    if O.ndim != 2 or O.shape[1] == 0:
        raise ValueError(f"Codes must have shape (n_rows, n_bits >= 1), got {O.shape}.")
    if O.dtype != bool:
        binary = (O == 0) | (O == 1)
        if not binary.all():
            raise ValueError(
                "The training products need binary codes (every value 0 or 1); got"
                f" {O[~binary].flat[0]!r}. Binarise the codes first."
            )
        O = O != 0
    return np.packbits(O, axis=1, bitorder="little")


def binary_product(packed, n_bits, D, bias=None, out=None, row_scale=None):
    """``B @ D (+ bias)`` for a binary ``B`` packed by :func:`pack_codes`, without multiplications.

    The columns of ``B`` are read in groups of :data:`GROUP_BITS` (4). For
    each group ``g``, the 16 sums of the subsets of the rows ``D[4g:4g + 4]``
    are built by the highest bit (``T[0] = 0``, ``T[v] = T[v - 2^t] +
    D[4g + t]`` for ``2^t <= v < 2^(t+1)``), and row ``i`` of the result adds
    one table row per group, the groups in order, starting from 0 (from
    ``0 + out`` when ``out`` is given), then ``bias``: 48 row additions instead
    of 192 multiply-adds for 192 columns.
    Compiled (AVX-512 where the processor has it, else AVX2 with BMI2, a
    portable loop elsewhere) and numpy make these float32 additions in this
    order: the same bits on every machine and for any number of threads.

    The trainer's two products: the logits ``O @ W + b`` are
    ``binary_product(pack_codes(O), n_neurons, W, b)``, the gradient
    ``O.T @ G`` is ``binary_product(pack_codes(O.T), n_samples, G)``.

    Parameters
    ----------
    packed : ndarray of shape (n_rows, ceil(n_bits / 8)), uint8
        ``B``, packed by :func:`pack_codes`.
    n_bits : int
        Columns of ``B``.
    D : ndarray of shape (n_bits, n_out)
        Dense rows, float32.
    bias : ndarray of shape (n_out,) or None, default=None
        Added to each row of the result.
    out : ndarray of shape (n_rows, n_out), float32, C-contiguous, or None, default=None
        Partial sums to continue, updated in place (the trainer adds the
        gradients of its blocks of rows into one array).
    row_scale : ndarray of shape (n_bits,) or None, default=None
        Each row of ``D`` multiplied by its factor first (``D *
        row_scale[:, None]`` in float32), while the tables are built: the
        trainer's row weights, without a pass over ``D``.

    Returns
    -------
    out : ndarray of shape (n_rows, n_out), float32

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.kernels import binary_product, pack_codes
    >>> B = np.array([[1, 0, 1], [0, 1, 1]])
    >>> D = np.arange(6, dtype=np.float32).reshape(3, 2)
    >>> binary_product(pack_codes(B), 3, D, bias=np.array([0.5, 0.0]))
    array([[4.5, 6. ],
           [6.5, 8. ]], dtype=float32)
    """
    D = np.ascontiguousarray(D, dtype=np.float32)
    n_bits = int(n_bits)
    n_bytes = -(-n_bits // 8)
    if packed.dtype != np.uint8 or packed.ndim != 2 or packed.shape[1] != n_bytes:
        raise ValueError(
            f"Codes packed by pack_codes for {n_bits} bits must be uint8 of shape"
            f" (n_rows, {n_bytes}), got {packed.dtype} {packed.shape}."
        )
    if D.ndim != 2 or D.shape[0] != n_bits:
        raise ValueError(f"D must have shape ({n_bits}, n_out), got {D.shape}.")
    if bias is not None:
        bias = np.ascontiguousarray(bias, dtype=np.float32).reshape(D.shape[1])
    if row_scale is not None:
        row_scale = np.ascontiguousarray(row_scale, dtype=np.float32).reshape(n_bits)
    if out is not None and not (
        out.dtype == np.float32 and out.flags.c_contiguous
        and out.shape == (len(packed), D.shape[1])
    ):
        raise ValueError(
            f"out must be C-contiguous float32 of shape {(len(packed), D.shape[1])},"
            f" got {out.dtype} {out.shape}."
        )
    if _backend == "blas":
        if row_scale is not None:
            D = D * row_scale[:, None]
        product = _unpacked(packed, n_bits) @ D
        product = product if bias is None else product + bias
        if out is None:
            return product
        out += product
        return out
    if not compiled():
        if row_scale is not None:
            D = D * row_scale[:, None]
        return _binary_product_numpy(packed, n_bits, D, bias, out)
    return _binary_product_compiled(packed, n_bits, D, bias, out, row_scale)


# the compiled loops of binary_product that _binary_product_compiled can be
# asked for (the tests compare them): the best the machine runs (AVX-512, else
# AVX2, else portable), the portable one, the AVX2 one (where the CPU has AVX2
# and BMI2)
_PRODUCT_LOOPS = {"best": 0, "portable": 1, "avx2": 2}


def _binary_product_compiled(packed, n_bits, D, bias, out, row_scale, loop="best"):
    accumulate = out is not None
    if out is None:
        out = np.empty((len(packed), D.shape[1]), dtype=np.float32)
    none = np.empty(0, dtype=np.float32)
    _ckernels.binary_product(
        np.ascontiguousarray(packed), len(packed), n_bits, D,
        none if row_scale is None else row_scale, row_scale is not None, D.shape[1],
        none if bias is None else bias, bias is not None, accumulate, _PRODUCT_LOOPS[loop], out,
    )
    return out


def _binary_product_numpy(packed, n_bits, D, bias, partial=None):
    # the reference of binary_product: scipy's CSR product of the one-hot
    # nibbles (one 1 per group, the groups in order) with the stacked tables
    # adds a row's table rows group by group, starting from 0; a partial sum
    # to continue is a first column of its own per row (an identity block
    # before the tables), so that it is added first
    n_rows, n_out = len(packed), D.shape[1]
    n_groups = -(-n_bits // GROUP_BITS)
    lead = 0 if partial is None else 1
    nibbles = np.stack([packed & 15, packed >> 4], axis=2).reshape(n_rows, -1)[:, :n_groups]
    columns = nibbles + np.arange(n_groups) * _GROUP_VALUES + lead * n_rows
    if partial is not None:
        columns = np.concatenate([np.arange(n_rows)[:, None], columns], axis=1)
    columns = columns.ravel()
    width = n_groups + lead
    onehot = sp.csr_matrix(
        (np.ones(len(columns), dtype=np.float32), columns,
         np.arange(0, len(columns) + 1, width)),
        shape=(n_rows, lead * n_rows + n_groups * _GROUP_VALUES),
    )
    rows = np.zeros((n_groups * GROUP_BITS, n_out), dtype=np.float32)
    rows[:n_bits] = D
    rows = rows.reshape(n_groups, GROUP_BITS, n_out)
    out = np.empty((n_rows, n_out), dtype=np.float32) if partial is None else partial
    # classes a tile, so that the tables are n_groups * 16 * _REFERENCE_TILE floats
    for lo in range(0, n_out, _REFERENCE_TILE):
        tile = slice(lo, lo + _REFERENCE_TILE)
        tables = np.empty((n_groups, _GROUP_VALUES, len(range(n_out)[tile])), dtype=np.float32)
        tables[:, 0] = 0.0
        for t in range(GROUP_BITS):
            h = 1 << t
            np.add(tables[:, :h], rows[:, t, None, tile], out=tables[:, h : 2 * h])
        stacked = tables.reshape(n_groups * _GROUP_VALUES, -1)
        if partial is not None:
            stacked = np.concatenate([partial[:, tile], stacked])
        out[:, tile] = onehot @ stacked
    if bias is not None:
        out += bias
    return out


def _unpacked(packed, n_bits):
    # the binary matrix as float32 0/1 again, for the BLAS products of backend("blas")
    bits = np.unpackbits(packed, axis=1, count=n_bits, bitorder="little")
    return bits.astype(np.float32)


def adam_update(param, grad, m, v, *, beta1, beta2, step, eps, minus=None):
    """One Adam step of float32 ``param`` in place, with its moments ``m`` and ``v``.

    ``m = beta1 m + (1 - beta1) g``, ``v = beta2 v + (1 - beta2) g^2``,
    ``param -= step * m / (sqrt(v) + eps)``: numpy's operations in numpy's
    order and types (the moments and ``sqrt(v) + eps`` in float32, the update
    in float64 since ``step`` is one), so compiled and numpy give the same
    bits; compiled, one pass over the arrays instead of ten. The gradient
    ``g`` is ``grad``, or ``grad - minus`` (one float32 subtraction, in the
    same pass: the trainer's target part).

    Parameters
    ----------
    param, grad, m, v : ndarray, float32, C-contiguous, of one shape
        ``param``, ``m`` and ``v`` are updated in place; ``grad`` is not.
    beta1, beta2 : float
        Decay of the moments.
    step : float
        The step size, bias corrections included.
    eps : float
        Added to ``sqrt(v)``.
    minus : ndarray of the same kind, or None, default=None
        Subtracted from ``grad`` first.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.kernels import adam_update
    >>> p, m, v = np.ones(2, np.float32), np.zeros(2, np.float32), np.zeros(2, np.float32)
    >>> adam_update(p, np.array([1.0, -1.0], np.float32), m, v,
    ...             beta1=0.9, beta2=0.999, step=0.1, eps=1e-8)
    >>> p.round(3)
    array([0.684, 1.316], dtype=float32)
    """
    arrays = (param, grad, m, v) + (() if minus is None else (minus,))
    if not all(
        a.dtype == np.float32 and a.flags.c_contiguous and a.shape == param.shape for a in arrays
    ):
        raise ValueError("adam_update needs C-contiguous float32 arrays of one shape.")
    if not compiled() or _backend == "blas":
        _adam_update_numpy(param, grad if minus is None else grad - minus, m, v, beta1, beta2,
                           step, eps)
        return
    _ckernels.adam_update(
        param, grad, np.empty(0, np.float32) if minus is None else minus, minus is not None,
        m, v, param.size, beta1, 1.0 - beta1, beta2, 1.0 - beta2, step, eps,
    )


def _adam_update_numpy(param, grad, m, v, beta1, beta2, step, eps):
    # the reference of adam_update: Python floats meet float32 arrays as
    # float32; the float64 step makes the update float64, cast back into param
    step = np.float64(step)
    m *= beta1
    m += (1.0 - beta1) * grad
    v *= beta2
    v += (1.0 - beta2) * (grad * grad)
    param -= step * m / (np.sqrt(v) + eps)


def shift_rows(A, floor=None):
    """Each row of ``A`` minus its largest value (or ``floor``, where larger), in place.

    The shift of the trainer's softmax before ``exp``: ``peak = A.max(axis=1)``,
    ``np.maximum(peak, floor)`` with a floor, ``peak + 0`` (a zero peak is
    ``+0``: which zero numpy's maximum returns among ``-0`` and ``+0``
    depends on its order of comparisons, and ``exp`` of the shifted values
    does not see the difference), ``A -= peak[:, None]``, numpy's operations
    (its NaN rules included); compiled, the maximum and the subtraction of a
    row run while the row is in cache (one call instead of three passes over
    ``A``), the same bits.

    Parameters
    ----------
    A : ndarray of shape (n_rows, n)
        Overwritten with the shifted values (the compiled path needs float32
        C-contiguous rows of at least one value and a float32 ``floor``;
        others take the reference).
    floor : ndarray of shape (n_rows,) or None, default=None
        A lower bound of each row's peak (the trainer's frozen log-mass).

    Returns
    -------
    peak : ndarray of shape (n_rows,)
        What was subtracted from each row.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.kernels import shift_rows
    >>> A = np.array([[1.0, 3.0], [2.0, 0.0]], dtype=np.float32)
    >>> shift_rows(A, floor=np.array([0.0, 5.0], dtype=np.float32))
    array([3., 5.], dtype=float32)
    >>> A
    array([[-2.,  0.],
           [-3., -5.]], dtype=float32)
    """
    if not _shift_compiles(A, floor):
        return _shift_rows_numpy(A, floor)
    peak, _ = _run_shift(A, floor, 0)
    return peak


def shifted_exp(A, floor=None):
    """``exp`` of :func:`shift_rows`, and each row's sum, in place.

    The trainer's softmax terms: ``peak = shift_rows(A, floor)``,
    ``np.exp(A, out=A)``, ``total = A.sum(axis=1)``, numpy's operations;
    compiled, with numpy's exp (:func:`exp_variant`) and its pairwise sums,
    each row in one pass while it is in cache, the same bits.

    Parameters
    ----------
    A : ndarray of shape (n_rows, n)
        Overwritten with ``exp(A - peak)`` (the compiled path needs what
        :func:`shift_rows`'s does, and a compiled exp with numpy's bits).
    floor : ndarray of shape (n_rows,) or None, default=None
        A lower bound of each row's peak.

    Returns
    -------
    peak : ndarray of shape (n_rows,)
        What was subtracted from each row.
    total : ndarray of shape (n_rows,)
        The sum of each row of the new ``A``.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._core.kernels import shifted_exp
    >>> A = np.log(np.array([[1.0, 4.0], [2.0, 2.0]], dtype=np.float32))
    >>> peak, total = shifted_exp(A)
    >>> A.round(3), total.round(3)
    (array([[0.25, 1.  ],
           [1.  , 1.  ]], dtype=float32), array([1.25, 2.  ], dtype=float32))
    """
    variant = exp_variant()
    if not (variant and _shift_compiles(A, floor)):
        peak = shift_rows(A, floor)
        np.exp(A, out=A)
        return peak, A.sum(axis=1)
    return _run_shift(A, floor, variant)


def _shift_compiles(A, floor):
    # whether shift_rows_peak takes A and floor
    n_rows, n = A.shape
    return (
        compiled() and A.dtype == np.float32 and A.flags.c_contiguous and n > 0
        and (floor is None or (floor.dtype == np.float32 and floor.shape == (n_rows,)))
    )


def _run_shift(A, floor, variant):
    # shift_rows_peak: the peaks, and with an exp variant the rows' sums
    n_rows, n = A.shape
    peak = np.empty(n_rows, dtype=np.float32)
    total = np.empty(n_rows if variant else 0, dtype=np.float32)
    none = np.empty(0, dtype=np.float32)
    _ckernels.shift_rows_peak(
        A, n_rows, n, none if floor is None else np.ascontiguousarray(floor), floor is not None,
        peak, total, variant,
    )
    return peak, (total if variant else None)


def _shift_rows_numpy(A, floor):
    # the reference of shift_rows
    peak = A.max(axis=1)
    if floor is not None:
        peak = np.maximum(peak, floor)
    peak += 0  # -0 becomes +0
    A -= peak[:, None]
    return peak
