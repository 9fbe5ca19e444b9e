"""VotingDrosoEnsemble: many DrosoNets trained in parallel, combined by the range vote."""

import warnings
from contextlib import nullcontext
from numbers import Integral, Real

import joblib
import numpy as np
from joblib import effective_n_jobs
from joblib.parallel import LokyBackend, get_active_backend
from sklearn.base import BaseEstimator, ClassifierMixin, _fit_context, clone
from sklearn.ensemble._base import _set_random_states
from sklearn.utils import check_random_state
from sklearn.utils._available_if import available_if
from sklearn.utils._param_validation import HasMethods, Interval
from sklearn.utils.parallel import Parallel, delayed
from sklearn.utils.validation import (
    _check_sample_weight,
    check_memory,
    get_tags,
    validate_data,
)

from ._base import (
    VersionedStateMixin,
    check_fitted,
    check_first_classes,
    check_place_targets,
    chunk_slices,
    user_stacklevel,
    validate_growth,
    validate_rows,
)
from ._classifier import DrosoNetClassifier, _BaseFlyClassifier
from ._core.blas import one_blas_thread
from ._core.kernels import shared_rows, splitmix64
from ._core.stack import FlyStack
from ._core.vote import (
    candidate_vote,
    candidate_vote_bytes,
    candidate_weights,
    resolve_vote_range,
)
from ._progress import Progress
from ._utils.docstrings import fill_doc

_SEED_MAX = np.iinfo(np.int32).max
# Rows of a chunk of a prediction at most (threads share the chunks, of even
# sizes, as many as a multiple of the threads). 256 on the AMD EPYC (Zen 3,
# 2 cores, the 64 x 1000 benchmark model, n_jobs=2, paired at rest): 1000
# rows 0.219 ms a frame against 0.234 with 128 (the tables of the logits
# and each call's overhead spread over more rows), 300 rows 0.25 against
# 0.29 to 0.31; the earlier 128 was measured on a Xeon before the tables.
_CHUNK_ROWS = 256
# Members of fewer pixels x places than this are fitted in the calling thread:
# 16 members of 111 places x 2048 pixels took 0.35 s there, 3.7 s with two
# worker processes (their start-up) and 0.63 s with two threads; from about
# 300 places threads are as fast as one thread, at 1000 places twice as fast
# on two free cores (benchmarks/bench_workers.py, docs/results.rst).
_SERIAL_BELOW = 500_000


def member_seeds(random_state, n_members):
    """Seeds of the first ``n_members`` members, independent of ``n_members``.

    One integer is drawn from ``random_state``; member ``k`` gets
    ``splitmix64(base + k)`` (wrapping integer arithmetic), so the seeds of an
    ensemble of 16 are the first 16 seeds of an ensemble of 64.

    Parameters
    ----------
    random_state : int, RandomState instance or None
    n_members : int

    Returns
    -------
    seeds : list of int
        Non-negative seeds below ``2**31 - 1``.

    Examples
    --------
    >>> from skdroso._ensemble import member_seeds
    >>> member_seeds(0, 4)[:2] == member_seeds(0, 2)
    True
    """
    base = np.uint64(check_random_state(random_state).randint(_SEED_MAX))
    with np.errstate(over="ignore"):
        mixed = splitmix64(base + np.arange(n_members, dtype=np.uint64))
    return [int(s) for s in mixed % np.uint64(_SEED_MAX)]


def _seeded_member(estimator, seed):
    """A clone of ``estimator`` whose every ``random_state`` comes from ``seed``.

    scikit-learn's own ``_set_random_states`` (what ``BaseEnsemble`` seeds its
    members with): every ``random_state`` parameter, nested ones included,
    gets an int drawn from ``RandomState(seed)`` in sorted order.
    """
    member = clone(estimator)
    _set_random_states(member, seed)
    return member


def _without_classes(member):
    """A shallow copy of a fitted member without its ``classes_``."""
    copy = object.__new__(type(member))
    copy.__dict__.update(
        (key, value) for key, value in vars(member).items() if key != "classes_"
    )
    return copy


def _in_blas_limit(parallel, calls):
    """Run ``parallel(calls)`` on one BLAS thread, yielding its results."""
    with one_blas_thread():  # counted: the members' own limits nest in it
        yield from parallel(calls)


def _fit_member(member, X, y, sample_weight, data_key):
    # data_key stands for (X, y, sample_weight) in the cache key: hashing
    # the data once per ensemble fit, not once per member
    if sample_weight is None:
        return member.fit(X, y)
    return member.fit(X, y, sample_weight=sample_weight)


def _fit_members(jobs, X, y, sample_weight, *, memory, n_jobs, verbose, name):
    """Fit the unfitted members ``jobs`` on ``(X, y)``; the fitted members, in order.

    The members' fitting loop, as scikit-learn's bagging writes
    ``_parallel_build_estimators`` beside its class: with a joblib
    ``memory``, members already in the cache load first, in this thread (a
    grid over ``vote_range`` refits from the cache alone, no worker starts);
    the others are fitted by :func:`_run_members` and stored in the cache.
    """
    if getattr(memory, "location", True) is None:
        fit_member, data_key = _fit_member, None
    else:
        fit_member = memory.cache(_fit_member, ignore=["X", "y", "sample_weight"])
        data_key = joblib.hash((X, y, sample_weight))
    members = [None] * len(jobs)
    in_cache = getattr(fit_member, "check_call_in_cache", None)  # joblib.Memory's
    if data_key is not None and in_cache is not None:
        for k, member in enumerate(jobs):
            if in_cache(member, X, y, sample_weight, data_key):
                members[k] = fit_member(member, X, y, sample_weight, data_key)
    todo = [k for k, member in enumerate(members) if member is None]
    progress = Progress(len(todo), f"{name}: members fitted", enabled=verbose > 0)
    # every member projects X itself: one transposed copy for all of them
    with progress, shared_rows(X):
        fitted = _run_members(
            fit_member, [(jobs[k], X, y, sample_weight, data_key) for k in todo],
            n_jobs=n_jobs, verbose=verbose, size=X.size,
            fly=isinstance(jobs[0], _BaseFlyClassifier), progress=progress.enabled,
        )
        # fitted first: its end (and the BLAS limit it holds) is reached
        for member, k in zip(fitted, todo):
            members[k] = member
            progress.update()
    return members


def _run_members(function, tasks, *, n_jobs, verbose, size, fly, progress=False):
    """``function(*task)`` for every task, in order, as they come (an iterator).

    Workers are capped by the work (never more than tasks, as scikit-learn's
    ``_partition_estimators`` caps them). Under joblib's default backend the
    kind of worker follows the size of the work: a small map (members of
    under ``_SERIAL_BELOW`` pixels x places, ``size``) runs in this thread,
    where starting worker processes costs seconds against a fraction of a
    second of work; fly members (``fly``) otherwise go to threads, which
    share ``X`` without copies and run as fast as processes (their training
    is BLAS that releases the GIL). Any other backend the caller configured
    (``joblib.parallel_config``: dask, processes, ...) is used as asked.
    ``progress`` asks for results as they come, where the backend can.
    """
    backend, _ = get_active_backend()
    chosen_by_us = isinstance(backend, LokyBackend)  # joblib's default
    n_workers = min(effective_n_jobs(n_jobs), len(tasks))
    if chosen_by_us and (n_workers <= 1 or size < _SERIAL_BELOW):
        return (function(*task) for task in tasks)
    prefer = "threads" if chosen_by_us and fly else None
    return_as = "list"
    if progress and (chosen_by_us or backend.supports_return_generator):
        return_as = "generator"
    parallel = Parallel(
        n_jobs=max(n_workers, 1), prefer=prefer, return_as=return_as,
        verbose=max(0, verbose - 1),
    )
    calls = (delayed(function)(*task) for task in tasks)
    if prefer != "threads":
        return parallel(calls)
    # training limits BLAS to one thread; held here once for all threads
    return _in_blas_limit(parallel, calls)


def _check_members(members, classes):
    """Refuse members that did not learn every place of ``y``."""
    for member in members:
        if not np.array_equal(member.classes_, classes):
            raise ValueError(
                f"A member of type {type(member).__name__} learned the classes"
                f" {member.classes_!r} instead of the {len(classes)} places in y;"
                " every member must see every place."
            )


def _grown_member_state(member, X, y_index, n_classes, sample_weight):
    return member._grown_state(X, y_index, n_classes, sample_weight)


def _fly_members(ensemble):
    """available_if check of partial_fit: members must be fly classifiers."""
    members = getattr(ensemble, "estimators_", None) or [ensemble._base_estimator()]
    generic = sorted(
        {type(m).__name__ for m in members if not isinstance(m, _BaseFlyClassifier)}
    )
    if generic:
        raise AttributeError(
            f"partial_fit grows ensembles of fly classifiers (DrosoNet, FlyNet) only;"
            f" this ensemble's members are {', '.join(generic)}, which cannot add"
            " places to a fitted model. Fit it again on all places instead."
        )
    return True


# Why not sklearn.ensemble.BaseEnsemble: it seeds members from one RandomState
# stream in fit order (_make_estimator) and forwards estimator_params, while
# here member k's seed is a pure function of (random_state, k) (member_seeds):
# an ensemble of 16 is the first 16 members of one of 64, a cached member is
# found by its seed alone, a grown ensemble stays prefix-stable, and a region
# ensemble assigns members to regions by k. What BaseEnsemble would share
# (seeding a member's random_state parameters) is reused: _set_random_states.
@fill_doc
class VotingDrosoEnsemble(VersionedStateMixin, ClassifierMixin, BaseEstimator):
    """Ensemble of DrosoNets combined by the range-limited vote (Arcanjo et al., 2022).

    ``n_estimators`` copies of ``estimator``, each with its own seed (so its
    own projection, initial weights and sample order), are trained on the same
    reference traversal. To predict, each member's best place ``p`` opens a
    window of ``vote_range`` places either side; the member's softmax scores
    inside the window are summed over members, and the place with the highest
    sum wins.

    Parameters
    ----------
    estimator : classifier with ``predict_proba``, default=None
        Base member, cloned for every member; ``None`` means
        ``DrosoNetClassifier()``. Fly classifiers (DrosoNet and FlyNet) use a
        fast path that encodes all members in one call; any other classifier
        with ``predict_proba`` works through its own methods.

    n_estimators : int, default=64
        Number of members.

    vote_range : int, float or None, default=0.5
        Half-width ``r`` of each member's window: an int is a number of places;
        a float in (0, 1] is that fraction of the number of places, rounded down
        (the paper's 0.5 gives ``r = 500`` for 1000 places); ``None`` sums the
        full score vectors (an unbounded soft vote).

    n_candidates : int, default=1
        Places each member votes for: its ``n_candidates`` best places, the
        ``j``-th with its own window of half-width ``r`` around it and weight
        ``1 / j`` (see Notes). 1 is the paper's vote, bit for bit.

    {n_jobs}
        ``fit`` starts at most one worker per member to fit, and picks the
        kind of worker by the size of the work: a small map is fitted in the
        calling thread (worker processes would cost more to start than the
        work), a larger one in threads, unless a joblib backend is
        configured (``joblib.parallel_config``), which is then used.

    {random_state}

    verbose : int, default=0
        Progress of ``fit`` on stderr: 0 is silent; 1 or more shows the
        members fitted out of ``n_estimators`` (a tqdm bar where the
        ``progress`` extra is installed and stderr is a terminal, else a line
        per tenth of the members, so that logs stay clean); above 1 joblib's
        own messages too, at verbosity ``verbose - 1``.

    memory : str, joblib.Memory or None, default=None
        Cache of member fits, keyed by the member's parameters (its seed
        included) and the data. With a cache, refitting with another
        ``vote_range``, or with fewer or more members, reuses the members
        already trained: a grid search over ``vote_range`` and
        ``n_estimators`` costs about one fit of the largest ensemble. The
        seeds must repeat for that: with ``random_state=None`` nothing is
        ever reused, and fit warns. Not stored in model files
        (:mod:`skdroso.io`): a cache folder is local to its machine.

    Attributes
    ----------
    estimators_ : list of classifiers
        The fitted members.

    classes_ : ndarray of shape (n_classes,)
        Place labels, sorted; adjacency in the vote is adjacency in this array.

    {n_features_in_}

    {feature_names_in_}

    seeds_ : list of int
        Seed of each member: member ``k`` depends only on ``random_state`` and
        ``k``, never on ``n_estimators``, ``n_jobs`` or the joblib backend.

    vote_range_ : int
        The resolved window half-width in places.

    See Also
    --------
    DrosoNetClassifier : The default member.
    skdroso.metrics.make_sequential_pr_scorer : Score it for a grid search.

    Notes
    -----
    With ``n_candidates = n``, member ``d``'s ``j``-th best place ``p^d_j``
    opens the window ``[p^d_j - r, p^d_j + r]`` with weight ``w_j = 1 / j``,
    and ``f_i = sum_d s^d_i sum_j w_j [|i - p^d_j| <= r]``: the weighted sum of
    ``n`` range votes (:func:`skdroso._core.vote.candidate_vote`). A member whose
    best place is wrong but whose second or third is right still votes for
    the right neighbourhood; ``n = 1`` is the paper's vote.

    ``decision_function`` returns ``f / (n_estimators * W)``, ``W = w_1 + ...
    + w_n`` (``W = 1`` for the paper's vote; with two classes, the
    1-D difference of the second and first column); ``predict_proba`` is ``f``
    normalised to sum to 1; ``predict`` is ``classes_[argmax(f)]``, the lowest
    index winning ties. Place labels should be frame indices, so that sorted
    labels are neighbouring places: ``fit`` warns about string labels, which
    sort alphabetically (``"place10"`` before ``"place2"``), unless
    ``vote_range=None``, whose vote has no neighbours.

    ``n_jobs`` also shares a prediction among threads: queries go in
    chunks of at most 256 (of even sizes, as many as a multiple of the
    threads), each chunk's results bit-identical to predicting its queries
    one by one; with ``n_jobs`` of 2 or more, a call of up to 256 queries is
    split in two halves of its rows, and a single frame of a large ensemble
    in two halves of its members, on two threads (the same bits).

    References
    ----------
    {paper_reference}

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso import VotingDrosoEnsemble
    >>> rng = np.random.RandomState(0)
    >>> X = rng.rand(30, 256)
    >>> y = np.arange(30)
    >>> ensemble = VotingDrosoEnsemble(n_estimators=8, random_state=0).fit(X, y)
    >>> ensemble.predict(X[:5] + 0.05 * rng.rand(5, 256))
    array([0, 1, 2, 3, 4])
    >>> ensemble.vote_range_
    15
    """

    _parameter_constraints = {
        "estimator": [HasMethods(["fit", "predict_proba"]), None],
        "n_estimators": [Interval(Integral, 1, None, closed="left")],
        "vote_range": [
            Interval(Integral, 0, None, closed="left"),
            Interval(Real, 0, 1, closed="right"),
            None,
        ],
        "n_candidates": [Interval(Integral, 1, None, closed="left")],
        "n_jobs": [
            Interval(Integral, None, -1, closed="right"),
            Interval(Integral, 1, None, closed="left"),
            None,
        ],
        "random_state": ["random_state"],
        "verbose": ["verbose"],
        "memory": [None, str, HasMethods(["cache"])],
    }

    def __init__(
        self,
        estimator=None,
        n_estimators=64,
        vote_range=0.5,
        n_candidates=1,
        n_jobs=None,
        random_state=None,
        verbose=0,
        memory=None,
    ):
        self.estimator = estimator
        self.n_estimators = n_estimators
        self.vote_range = vote_range
        self.n_candidates = n_candidates
        self.n_jobs = n_jobs
        self.random_state = random_state
        self.verbose = verbose
        self.memory = memory

    def __getstate__(self):
        state = super().__getstate__()
        if "estimators_" in state:
            # the members share the ensemble's classes_: store them once
            state["estimators_"] = [_without_classes(m) for m in state["estimators_"]]
        return state

    def __setstate__(self, state):
        super().__setstate__(state)
        for member in getattr(self, "estimators_", ()):
            if not hasattr(member, "classes_"):
                member.classes_ = self.classes_

    def _base_estimator(self):
        return DrosoNetClassifier() if self.estimator is None else self.estimator

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        base = get_tags(self._base_estimator())
        tags.classifier_tags.poor_score = base.classifier_tags.poor_score
        tags.input_tags.allow_nan = base.input_tags.allow_nan
        return tags

    @_fit_context(prefer_skip_nested_validation=False)
    def fit(self, X, y, sample_weight=None):
        """Train the members in parallel on the reference traversal.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            One flattened image per row.
        y : array-like of shape (n_samples,)
            Place of each image (frame indices, so that sorted labels are
            neighbouring places).
        sample_weight : array-like of shape (n_samples,), default=None
            Passed to every member's ``fit``.

        Returns
        -------
        self : object
            Fitted ensemble.
        """
        return self._fit(X, y, sample_weight)

    def _fit(self, X, y, sample_weight, layout=None):
        """The work of :meth:`fit`, its parameters validated by the caller's ``_fit_context``.

        ``layout`` is whatever a subclass resolved from ``X`` before calling
        (the regions of :class:`RegionDrosoEnsemble`), handed to the member
        hooks :meth:`_n_members` and :meth:`_member_jobs`.
        """
        X, y, sample_weight, classes = self._validate_fit_input(X, y, sample_weight)
        seeds = member_seeds(self.random_state, self._n_members(layout))
        members = _fit_members(
            self._member_jobs(self._base_estimator(), seeds, layout), X, y, sample_weight,
            memory=self._checked_memory(), n_jobs=self.n_jobs, verbose=self.verbose,
            name=type(self).__name__,
        )
        _check_members(members, classes)
        members = self._fitted_members(members)
        for member in members:
            # the ensemble stacks all members; their own caches would be copies
            if isinstance(member, _BaseFlyClassifier):
                member._reset_derived_state()
        self.estimators_ = members
        self.classes_ = classes
        self.seeds_ = seeds
        self.vote_range_ = resolve_vote_range(self.vote_range, len(classes))
        self._reset_derived_state()
        return self

    def _validate_fit_input(self, X, y, sample_weight):
        """``X, y, sample_weight`` validated, and the places of ``y``."""
        # C order, as the members' projections read it: one copy here, not one
        # per member, and the members share one transposed copy of it
        X, y = validate_data(self, X, y, dtype=np.float32, order="C")
        if sample_weight is not None:
            sample_weight = _check_sample_weight(
                sample_weight, X, dtype=np.float32, ensure_non_negative=True
            )
        classes, _ = check_place_targets(y)
        if classes.dtype.kind not in "iuf" and self.vote_range is not None:
            kind = "boolean" if classes.dtype.kind == "b" else "non-numeric"
            warnings.warn(
                f"y holds {kind} labels (e.g. {classes[0]!r}): the vote takes "
                "places next to each other in sorted order as neighbours, and "
                "strings sort "
                "alphabetically ('place10' before 'place2'). Label the places by "
                "their frame index along the route, or set vote_range=None (a vote "
                "without neighbours).",
                UserWarning,
                stacklevel=user_stacklevel(),
            )
        return X, y, sample_weight, classes

    def _checked_memory(self):
        """``memory`` as a joblib.Memory, with a warning when it cannot help."""
        memory = check_memory(self.memory)
        if self.random_state is None and getattr(memory, "location", True) is not None:
            warnings.warn(
                "memory is set but random_state=None: every fit draws new member"
                " seeds, so no cached member can ever be reused and the cache only"
                " fills the disk. Set random_state to an int (or drop memory).",
                UserWarning,
                stacklevel=user_stacklevel(),
            )
        return memory

    @available_if(_fly_members)
    @_fit_context(prefer_skip_nested_validation=False)
    def partial_fit(self, X, y, classes=None, sample_weight=None):
        """Grow the map: add the places of ``y`` that are new to every member.

        On an unfitted ensemble this is :meth:`fit`. On a fitted one, every
        member grows as :meth:`DrosoNetClassifier.partial_fit` does (new
        columns trained against the frozen known ones, their logits mapped
        onto the known columns' scale and level), in parallel with
        ``n_jobs``; member ``k`` still depends only on ``random_state`` and
        ``k``, so a grown ensemble of 16 members is the first 16 members of
        the same growth of 64. The new places are appended after the known
        ones, and the vote's windows run across the join as along the rest
        of the route; a fractional ``vote_range`` is resolved again for the
        grown number of places. ``memory`` is not used: only fits are cached.
        Available when the members are fly classifiers.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Flattened images, as many pixels as in :meth:`fit`.
        y : array-like of shape (n_samples,)
            Place of each image; new places must sort after every known one.
            A call without new places leaves the ensemble unchanged, with a
            warning.
        classes : array-like of shape (n_classes,), default=None
            Not required. On the first call it may list the places of ``y``,
            nothing more; on later calls, if given, it must be the places of
            the grown model.
        sample_weight : array-like of shape (n_samples,), default=None
            Passed to every member.

        Returns
        -------
        self : object
            The grown ensemble.

        Examples
        --------
        >>> import numpy as np
        >>> from skdroso import VotingDrosoEnsemble
        >>> rng = np.random.RandomState(0)
        >>> X = rng.rand(40, 256)
        >>> ensemble = VotingDrosoEnsemble(n_estimators=8, random_state=0)
        >>> ensemble = ensemble.fit(X[:30], np.arange(30))
        >>> ensemble = ensemble.partial_fit(X[30:], np.arange(30, 40))
        >>> ensemble.predict(X[28:33] + 0.05 * rng.rand(5, 256))
        array([28, 29, 30, 31, 32])
        >>> ensemble.vote_range_
        20
        """
        if not hasattr(self, "classes_"):
            check_first_classes(classes, y)
            return self.fit(X, y, sample_weight=sample_weight)
        X, grown, y_index, sample_weight = validate_growth(self, X, y, classes, sample_weight)
        if len(grown) == len(self.classes_):
            return self  # no new place: nothing to learn (check_new_places warned)
        # every member's new state first: a failure leaves the ensemble as it was
        tasks = [(member, X, y_index, len(grown), sample_weight) for member in self.estimators_]
        with shared_rows(X):
            states = list(
                _run_members(
                    _grown_member_state, tasks, n_jobs=self.n_jobs, verbose=self.verbose,
                    size=X.size, fly=True,
                )
            )
        for member, state in zip(self.estimators_, states):
            member._set_grown_state(grown, state)
        self.classes_ = grown
        self.vote_range_ = resolve_vote_range(self.vote_range, len(grown))
        self._reset_derived_state()
        return self

    def _n_members(self, layout=None):
        """Number of members to fit (a hook for subclasses; ``layout`` as in :meth:`_fit`)."""
        return self.n_estimators

    def _member_jobs(self, base, seeds, layout=None):
        """The unfitted members, one per seed (a hook for subclasses)."""
        return [_seeded_member(base, seed) for seed in seeds]

    def _fitted_members(self, members):
        """The members to keep from the fitted jobs (a hook for subclasses)."""
        return members

    def _stack(self):
        """The members' fast stacked inference, or None when they cannot be stacked."""
        return self._derived_value("stack", self._build_stack)

    def _build_stack(self):
        members = self.estimators_
        return FlyStack.from_classifiers(members) if FlyStack.stackable(members) else None

    def _member_scores(self, X):
        stack = self._stack()
        if stack is not None:
            return stack.proba(X)
        return np.stack([m.predict_proba(X) for m in self.estimators_]).astype(
            np.float32, copy=False
        )

    def _vote(self, X):
        check_fitted(self)
        X = validate_rows(self, X)
        # the vote of a chunk (member scores and temporaries) fits in working_memory;
        # chunks of a few hundred queries also keep it near the cache and give
        # threads work to share
        n_jobs = effective_n_jobs(self.n_jobs)
        # one frame is one chunk (chunk_slices would take 3.5 us to say so)
        chunks = [] if len(X) == 1 else chunk_slices(
            len(X), self._vote_row_bytes(), max_rows=_CHUNK_ROWS, even=True, multiple_of=n_jobs
        )
        if len(chunks) <= 1:
            # one chunk, even one frame, can still share two cores (n_jobs allowing)
            return self._vote_rows(X, n_threads=n_jobs)
        stack = self._stack()  # built once here, not by every thread
        # the work releases the GIL: threads share the chunks, each BLAS call
        # on one thread so that threads and BLAS do not oversubscribe the cores
        # (one_blas_thread, not threadpool_limits: predicts may overlap in
        # threads). A stack of compiled int8 members calls no BLAS: no limit,
        # whose setting and restoring cost 4 to 6 ms a call (threadpoolctl).
        with nullcontext() if stack is not None and stack.blas_free else one_blas_thread():
            n_workers = min(n_jobs, len(chunks))
            parts = Parallel(n_jobs=n_workers, prefer="threads")(
                delayed(self._vote_rows)(X[rows]) for rows in chunks
            )
        return np.concatenate(parts)

    def _vote_row_bytes(self):
        """Bytes the vote of one query holds (a hook for subclasses)."""
        return candidate_vote_bytes(len(self.estimators_), len(self.classes_), self.n_candidates)

    def _vote_rows(self, X, n_threads=1):
        """The vote of one chunk of rows, on up to ``n_threads`` threads (a hook for subclasses)."""
        stack = self._stack()
        # one stack of every member (not a subclass's stacks of regions): the
        # paper's vote with the softmax fused into it, the same bits
        if isinstance(stack, FlyStack) and self.n_candidates == 1:
            return stack.vote(X, self.vote_range_, n_threads=n_threads)
        return candidate_vote(self._member_scores(X), self.vote_range_, self.n_candidates)

    def _vote_scale(self):
        # f / scale is in [0, 1]: each member adds at most sum_j w_j per place
        n = min(self.n_candidates, len(self.classes_))
        return len(self.estimators_) * float(candidate_weights(n).sum())

    def decision_function(self, X):
        """Vote score ``f / (n_estimators * W)`` of every place (see Notes).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Flattened query images.

        Returns
        -------
        scores : ndarray of shape (n_samples, n_classes) or (n_samples,)
            Columns in the order of ``classes_``; with two classes, the 1-D
            difference of the second and first column.
        """
        f = self._vote(X) / self._vote_scale()
        if f.shape[1] == 2:
            return f[:, 1] - f[:, 0]
        return f

    def predict_proba(self, X):
        """Vote score ``f`` normalised to sum to 1 over the places.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Flattened query images.

        Returns
        -------
        proba : ndarray of shape (n_samples, n_classes)
        """
        f = self._vote(X)
        return f / f.sum(axis=1, keepdims=True)

    def predict(self, X):
        """Place of each query: ``classes_[argmax(f)]``, the lowest index on ties.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Flattened query images.

        Returns
        -------
        y_pred : ndarray of shape (n_samples,)
        """
        best = np.argmax(self._vote(X), axis=1)
        return self.classes_[best]
