"""Fast inference for one or many fly classifiers at once.

A :class:`FlyStack` holds the projections and output layers of ``n_members``
fly classifiers that share the input width and the classes, laid out so that a
single call encodes every member and computes every member's logits:

- the members' projections are stacked, so one call gives all activations:
  the compiled kernel's lane layout (:mod:`skdroso._core.kernels`, 2 bytes per
  connection) or, where the kernels did not build, one scipy sparse matrix;
- the int8 weights are stacked into one ``(n_members, n_neurons, n_classes)``
  array (:class:`~skdroso._core.kernels.Int8Layers`). The logits are integer
  sums of the rows selected by the codes, scaled and shifted: the compiled
  kernel at any batch size or, without it, numpy gathers for a few images
  and one BLAS product per member for a batch. All give exactly the same
  integers (see :mod:`skdroso._core.quantize`) and the same scaled floats,
  so a frame gets the same scores alone or in a batch, with or without the
  compiled kernels.

A single DrosoNet is a stack of one member: there is one inference path.
"""

import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .encoding import binarize_top, fly_projection_indices, project
from .kernels import (
    _SPLIT_MIN_CONNECTIONS,
    Int8Layers,
    Projection,
    frame_vote,
    frame_vote_fits,
    frame_vote_pair,
    frame_vote_pair_available,
    frame_vote_plan,
    frame_vote_rest,
    range_vote,
    softmax_rows,
    softmax_vote,
    streamed_softmax_vote,
    vote_block,
)
from .softmax import softmax

_pool = None
_pool_lock = threading.Lock()


def _worker():
    """The one thread that shares a prediction with its caller (started on first use).

    The kernels release the GIL, so the caller and this thread run on two
    cores. A child process after ``fork`` starts its own (the parent's
    thread does not exist there).
    """
    global _pool
    with _pool_lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="skdroso-stack")
        return _pool


def _shared(function, first, second):
    """``function(*first), function(*second)``, the second on the helper thread.

    Where the helper has not started the second call by the time the first
    is done (the cores busy with other work), the caller takes it back and
    runs it itself: a loaded machine costs one thread's time, not a wait
    for a core.
    """
    other = _worker().submit(function, *second)
    done = function(*first)
    return done, function(*second) if other.cancel() else other.result()


def _forget_pool():
    global _pool, _pool_lock
    _pool, _pool_lock = None, threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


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

    Attributes
    ----------
    compiled : bool
        Whether the compiled kernels run the projection (chosen by
        :mod:`skdroso._core.kernels` when the stack is built).
    blas_free : bool
        Whether the stack's scores make no BLAS call: the compiled
        projection and compiled int8 layers (float layers and the numpy
        references multiply through BLAS).
    """

    def __init__(self, indices, n_features, n_active, weights, scale, bias):
        self._projection = Projection(indices, n_features)
        self.compiled = self._projection.compiled
        self.n_members, self.n_neurons, self.n_classes = weights.shape
        self.n_active = n_active
        self._layers = None if scale is None else Int8Layers(weights, scale, bias)
        self.blas_free = self.compiled and self._layers is not None and self._layers.compiled
        self.weights = weights if scale is None else self._layers.weights
        self.scale = scale
        self.bias = bias
        self._frame_plans = {}

    @staticmethod
    def stackable(classifiers):
        """Whether :meth:`from_classifiers` can stack these classifiers.

        They must be fitted fly classifiers (with a ``projection_seed_``) of
        one input width, code size, sampling ratio, kind of weights (int8 or
        float) and number of classes.

        Parameters
        ----------
        classifiers : list of fitted estimators

        Returns
        -------
        stackable : bool
        """
        keys = {
            (
                clf.n_features_in_, clf.n_neurons, clf.sampling_ratio, clf.n_active_,
                clf.weight_scale_ is None, clf.weights_.shape,
            )
            if hasattr(clf, "projection_seed_")
            else None
            for clf in classifiers
        }
        return len(keys) == 1 and None not in keys

    @classmethod
    def from_classifiers(cls, classifiers, indices=None, n_features=None):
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
        n_features : int, default=None
            Input width of the stack when ``indices`` address a wider input
            than the members saw (members fitted on a subset of the pixels,
            their indices mapped to the full image); ``None`` is the members'
            ``n_features_in_``.

        Returns
        -------
        stack : FlyStack
        """
        if not cls.stackable(classifiers):
            raise ValueError("These classifiers do not share one fly code and output layer.")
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
        )

    def _sample_codes(self, X, members=None):
        # (n_samples, hi - lo, n_neurons), C-contiguous: the codes of members lo..hi-1
        lo, hi = (0, self.n_members) if members is None else members
        neurons = None if members is None else (lo * self.n_neurons, hi * self.n_neurons)
        F = project(X, self._projection, neurons)  # (n_samples, (hi - lo) * n_neurons)
        F = F.reshape(len(X) * (hi - lo), self.n_neurons)
        O = binarize_top(F, self.n_active)
        return O.reshape(len(X), hi - lo, self.n_neurons)

    def codes(self, X):
        """Binary codes of every member, shape (n_members, n_samples, n_neurons)."""
        return self._sample_codes(X).transpose(1, 0, 2)

    def logits(self, X):
        """Logits of every member, shape (n_members, n_samples, n_classes), float32."""
        return self.logits_of_codes(self._sample_codes(X))

    def logits_of_codes(self, codes):
        """Logits of codes ``(n_samples, n_members, n_neurons)``, as :meth:`logits`."""
        if self._layers is not None:
            return self._layers(codes)
        O = codes.transpose(1, 0, 2)
        acc = np.matmul(O.astype(np.float64), self.weights).astype(np.float32)
        return acc + self.bias[:, None, :]

    def _member_proba(self, X, members):
        # softmax scores of members lo..hi-1 from the pixels (the work of one thread)
        return softmax_rows(self._layers(self._sample_codes(X, members), members))

    def vote(self, X, r, n_threads=1):
        """The members' range vote of every row, shape (n_samples, n_classes).

        :func:`~skdroso._core.kernels.range_vote` of :meth:`proba`, the same
        bits, with the softmax and the vote fused
        (:func:`~skdroso._core.kernels.streamed_softmax_vote`: the logits of a
        few members at a time, each part normalised and voted while it is in
        cache).

        Parameters
        ----------
        X : ndarray of shape (n_samples, n_features), float32
        r : int
            Window half-width of the vote, in places.
        n_threads : int, default=1
            Threads that may share the work (at most two are used): the rows
            split in two, or one row's members where the stack is large
            (at least ``kernels._SPLIT_MIN_CONNECTIONS`` connections). The
            same bits with any number.

        Notes
        -----
        One frame takes one compiled call a thread where the kernels allow
        (:func:`~skdroso._core.kernels.frame_vote`): its projection, codes,
        logits, softmax and vote without a return to the interpreter between
        them. On two threads the members are shared with the compiled
        module's own thread as they go
        (:func:`~skdroso._core.kernels.frame_vote_pair`), or, without it,
        split at a block of the vote between two Python threads; the
        blocks' sums are then added in order.
        """
        if len(X) == 1 and self._layers is not None and frame_vote_fits(
            self._projection, self._layers, self.n_active
        ):
            two = (n_threads > 1 and self.n_members > 1
                   and self._projection.n_connections >= _SPLIT_MIN_CONNECTIONS)
            if two and frame_vote_pair_available():
                # the members shared with the compiled module's thread
                n_blocks, _, (plan, _, _) = self._frame_parts(r, False)
                x = np.ascontiguousarray(X, dtype=np.float32)
                vote = frame_vote_pair(plan, x, np.empty((n_blocks, self.n_classes), np.float32))
                if vote is None:
                    project(x, self._projection)  # raises: an activation overflowed
                return vote
            parts = self._frame_parts(r, two)
            if parts is not None:
                return self._frame_vote(X, r, parts)
        if n_threads > 1 and self._layers is not None:
            if len(X) > 1:
                # rows are independent: each half gets the bits it gets alone
                half = len(X) // 2
                first, second = _shared(self.vote, (X[:half], r), (X[half:], r))
                return np.concatenate([first, second])
            if self.n_members > 1 and self._projection.n_connections >= _SPLIT_MIN_CONNECTIONS:
                # one frame: each thread projects, encodes, scores and
                # normalises half the members; the vote adds them all in order
                half = self.n_members // 2
                parts = _shared(self._member_proba, (X, (0, half)), (X, (half, self.n_members)))
                return range_vote(np.concatenate(parts), r)
        codes = self._sample_codes(X)
        if self._layers is None:
            return softmax_vote(self.logits_of_codes(codes), r)
        # the logits of a few members at a time, each part voted while in cache
        shape = (self.n_members, len(X), self.n_classes)
        return streamed_softmax_vote(
            lambda lo, hi: self._layers(codes[:, lo:hi], (lo, hi)), shape, r
        )

    def _frame_parts(self, r, two):
        # the plans of one frame's frame_vote calls (cached for each vote range
        # and number of threads): (n_blocks, the helper's part or None, ours),
        # a part (plan, its first block, members whose votes it leaves pending);
        # None where two threads cannot share the frame's blocks (one block)
        key = (r, two)
        if key not in self._frame_plans:
            self._frame_plans[key] = self._plan_frame(r, two)
        return self._frame_plans[key]

    def _plan_frame(self, r, two):
        n, per_block = self.n_members, vote_block(self.n_members, self.n_classes, r)
        n_blocks = -(-n // per_block)

        def plan(lo, hi):
            return frame_vote_plan(self._projection, self._layers, self.n_active, r, (lo, hi))

        if not two:
            return n_blocks, None, (plan(0, n), 0, 0)
        if n_blocks < 2:
            return None
        # the helper: members [0, split), its last block maybe begun only; we
        # score the rest, leave that block's end pending and add it after the
        # helper's part (the same additions in the same order)
        split = min(n - 1, max(1, n // 2 - _FRAME_LEAD))
        helper_blocks = -(-split // per_block)
        pending = min(n, helper_blocks * per_block) - split
        return n_blocks, (plan(0, split), 0, 0), (plan(split, n), helper_blocks, pending)

    def _frame_vote(self, X, r, parts):
        # one frame's vote by compiled frame_vote calls: every member here, or
        # the first members on a Python thread and the others here
        n_blocks, helper, (plan, first, n_pending) = parts
        blocks = np.empty((n_blocks, self.n_classes), np.float32)
        pending = np.empty((n_pending, self.n_classes), np.float32)
        x = np.ascontiguousarray(X, dtype=np.float32)
        if helper is None:
            done = (frame_vote(plan, x, blocks),)
        else:
            done = _shared(frame_vote, (plan, x, blocks[first:], pending),
                           (helper[0], x, blocks[:first]))
        if not all(done):
            project(x, self._projection)  # raises: an activation overflowed
        if n_pending:
            frame_vote_rest(pending, r, blocks[first - 1])
        # the blocks added in order, as _compiled_vote's f += block: numpy adds
        # the rows one after the other when the sum is not along the
        # contiguous axis (its documented precision note of np.sum), and 0 +
        # b is b for the blocks' nonnegative sums; 2.5 us against 11 for the
        # loop of eight
        return np.add.reduce(blocks, axis=0, keepdims=True)

    def proba(self, X):
        """Softmax scores of every member, shape (n_members, n_samples, n_classes)."""
        logits = self.logits(X)
        softmax(logits.reshape(-1, self.n_classes), copy=False)
        return logits


#: One frame on two Python threads (where the compiled module has no helper
#: thread of its own, :func:`~skdroso._core.kernels.frame_vote_pair_available`):
#: members that the caller takes beyond half, the helper the first
#: ``n_members // 2 - _FRAME_LEAD``. The Python helper begins about 20 us after
#: the caller (a sleeping core's wake-up on the 2-core AMD EPYC virtual
#: machine, 1.4 members of the benchmark model), and a caller that ends last
#: finds its result ready instead of sleeping until it comes: 1 was best
#: there (0.546 ms a frame against 0.563 with 0). The compiled helper shares
#: the members as they go and needs no such constant.
_FRAME_LEAD = 1

#: FlyStacks.proba: up to this many rows share their members between two
#: threads rather than split the rows (3 rows would split 1 and 2).
_SPLIT_MEMBERS_MAX_ROWS = 3


class FlyStacks:
    """Several :class:`FlyStack` answering for all members of an ensemble, in order.

    An ensemble whose members do not share one code layout (a region
    ensemble's members of regions of different sizes) keeps one stack per
    layout; together they give every member's scores, as one stack does.

    Parameters
    ----------
    groups : list of (ndarray of int, FlyStack)
        The members of each stack (indices into the ensemble's members, in
        the stack's order) and the stack.
    n_members : int
        Members in all; every one is in exactly one group.

    Attributes
    ----------
    n_connections : int
        Pixel connections of all the stacks' projections together.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso import DrosoNetClassifier
    >>> from skdroso._core.stack import FlyStack, FlyStacks
    >>> rng = np.random.RandomState(0)
    >>> X, y = rng.rand(6, 20).astype(np.float32), np.arange(6)
    >>> a = DrosoNetClassifier(n_neurons=16, random_state=0).fit(X, y)
    >>> b = DrosoNetClassifier(n_neurons=32, random_state=1).fit(X, y)
    >>> stacks = FlyStacks([(np.array([1]), FlyStack.from_classifiers([b])),
    ...                     (np.array([0]), FlyStack.from_classifiers([a]))], 2)
    >>> scores = stacks.proba(X[:2])
    >>> scores.shape, bool(np.allclose(scores[0], a.predict_proba(X[:2])))
    ((2, 2, 6), True)
    """

    def __init__(self, groups, n_members):
        self.groups = groups
        self.n_members = n_members
        self.n_classes = groups[0][1].n_classes
        self.n_connections = sum(stack._projection.n_connections for _, stack in groups)

    @property
    def compiled(self):
        """Whether every group runs the compiled kernels."""
        return all(stack.compiled for _, stack in self.groups)

    @property
    def blas_free(self):
        """Whether no group's scores make a BLAS call (see :class:`FlyStack`)."""
        return all(stack.blas_free for _, stack in self.groups)

    def proba(self, X, n_threads=1):
        """Softmax scores of every member, shape (n_members, n_samples, n_classes), float32.

        The scores of :meth:`FlyStack.proba` of each group, the same bits
        with any ``n_threads``: as :meth:`FlyStack.vote`, at most two
        threads share the work: a few rows' members (half of every group's
        on each thread) where the stacks are large (at least
        ``kernels._SPLIT_MIN_CONNECTIONS`` connections together), else the
        rows split in two. A few rows are up to ``_SPLIT_MEMBERS_MAX_ROWS``
        (3: one frame, or the three shifted views of one frame, whose rows
        would not split evenly).
        """
        scores = np.empty((self.n_members, len(X), self.n_classes), np.float32)
        int8 = all(stack._layers is not None for _, stack in self.groups)
        if (n_threads > 1 and int8 and len(X) <= _SPLIT_MEMBERS_MAX_ROWS and self.n_members > 1
                and self.n_connections >= _SPLIT_MIN_CONNECTIONS):
            _shared(self._fill, (X, scores, 0), (X, scores, 1))
        elif n_threads > 1 and int8 and len(X) > 1:
            half = len(X) // 2
            _shared(self._fill, (X[:half], scores[:, :half]), (X[half:], scores[:, half:]))
        else:
            self._fill(X, scores)
        return scores

    def _fill(self, X, scores, half=None):
        # scores[members] of every group; half 0 or 1: the first or second half
        # of each group's members only (the work of one of two threads)
        for members, stack in self.groups:
            if stack._layers is None:
                scores[members] = stack.proba(X)
                continue
            lo, hi = 0, len(members)
            if half is not None:
                lo, hi = (0, hi // 2) if half == 0 else (hi // 2, hi)
            if lo < hi:
                scores[members[lo:hi]] = stack._member_proba(X, (lo, hi))
