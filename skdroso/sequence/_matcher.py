"""SequenceMatcher: place recognition over the last frames of a query traversal.

A robot sees a stream of frames, and consecutive frames are neighbouring
places. The matcher scores every place at every frame by the best straight
line of places through the base model's scores of the last
``sequence_length`` frames (SeqSLAM, Milford and Wyeth 2012), after a causal
normalisation of those scores. One code path serves the batch methods and the
live :class:`SequenceStream`: a batch is the stream fed many frames at once,
so both give the same numbers, bit for bit.

Per frame ``t`` with base scores ``s_t`` (one per place):

1. ``z_t``: ``s_t`` standardised over the places (``"frame"``), or over a
   window of places around each place (``"local"``, SeqSLAM's local contrast
   enhancement);
2. ``"place"`` (the default) also standardises each place by running
   statistics of its own ``z`` over past frames, so that places that score
   high for every query ("hubs") stop winning; the statistics start from the
   per-frame z-score (mean 0, variance 1, worth a tenth of the window in
   frames) and leave out the last ``sequence_length`` frames, whose scores
   belong to the line being scored;
3. the line score of place ``p``: the mean over ``k = 0 .. L-1`` of the
   normalised scores of frame ``t - k`` at place ``p - round(v k)``, best
   velocity ``v`` wins; terms off the map count 0 (the mean of a normalised
   score), and the first frames average the frames they have.
"""

import os
from numbers import Integral

import numpy as np
from sklearn.base import (
    BaseEstimator,
    ClassifierMixin,
    MetaEstimatorMixin,
    _fit_context,
    clone,
)
from sklearn.utils._param_validation import HasMethods, Interval, StrOptions
from sklearn.utils.validation import check_is_fitted, check_memory, get_tags

from .._base import VersionedStateMixin, chunk_slices
from .._core.softmax import softmax

__all__ = ["SequenceMatcher", "SequenceStream"]

#: OpenSeqSLAM's velocities, in places per frame.
DEFAULT_VELOCITIES = (0.8, 0.9, 1.0, 1.1, 1.2)
#: Default normalisation windows: frames for "place", places either side for "local".
_DEFAULT_WINDOWS = {"place": 200, "local": 10}
_MIN_VARIANCE = 1e-6


def _fit_base(estimator, X, y, fit_params):
    # module level, so that joblib.Memory can cache it
    return estimator.fit(X, y, **fit_params)


def _score_base(estimator, method, X):
    # module level, so that joblib.Memory can cache it
    return np.asarray(getattr(estimator, method)(X), dtype=np.float64)


def _standardise(S, axis):
    mean = S.mean(axis=axis, keepdims=True)
    std = S.std(axis=axis, keepdims=True)
    return (S - mean) / np.where(std > 0, std, 1.0)


def _local_contrast(S, radius):
    """SeqSLAM's local contrast enhancement over ``radius`` places either side."""
    n_places = S.shape[1]
    zero = np.zeros((len(S), 1))
    sums = np.concatenate([zero, np.cumsum(S, axis=1)], axis=1)
    squares = np.concatenate([zero, np.cumsum(S * S, axis=1)], axis=1)
    places = np.arange(n_places)
    low = np.maximum(places - radius, 0)
    high = np.minimum(places + radius + 1, n_places)
    count = high - low
    mean = (sums[:, high] - sums[:, low]) / count
    variance = (squares[:, high] - squares[:, low]) / count - mean * mean
    std = np.sqrt(np.maximum(variance, 0.0))
    return (S - mean) / np.where(std > _MIN_VARIANCE, std, 1.0)


class _SequenceState:
    """The running state of one sequence; ``push`` scores new frames.

    Memory: two rings of ``sequence_length`` rows and two vectors of
    statistics, whatever the length of the drive.
    """

    def __init__(self, n_places, sequence_length, velocities, normalization, window):
        self.n_places = n_places
        self.length = sequence_length
        self.normalization = normalization
        self.window = window
        shifts = np.rint(np.outer(velocities, np.arange(sequence_length))).astype(np.intp)
        # velocities that round to the same places draw the same line: once is enough
        self.shifts = np.unique(shifts, axis=0)
        self.pad = int(np.abs(shifts).max())
        self.reset()

    def reset(self):
        width = self.n_places + 2 * self.pad
        self.n_seen = 0
        # normalised scores of the last L-1 frames, padded with the zeros off the map
        self.history = np.zeros((self.length - 1, width))
        if self.normalization == "place":
            self.recent = np.zeros((self.length, self.n_places))  # z of the last L frames
            self.mean = np.zeros(self.n_places)
            self.second = np.ones(self.n_places)  # running mean of z**2
            self.weight = max(1, self.window // 10)

    def _frame_scores(self, S):
        if self.normalization is None:
            return S
        if self.normalization == "local":
            return _local_contrast(S, self.window)
        return _standardise(S, axis=1)

    def _place_scores(self, Z):
        """Standardise each place by its statistics of frames before ``t - L``."""
        recent = np.concatenate([self.recent, Z])
        out = np.empty_like(Z)
        for i in range(len(Z)):
            if self.n_seen + i >= self.length:
                # recent[i] is frame t - L: it leaves the line's frames now
                self.weight = min(self.weight + 1, self.window)
                rate = 1.0 / self.weight
                old = recent[i]
                self.mean += rate * (old - self.mean)
                self.second += rate * (old * old - self.second)
            variance = np.maximum(self.second - self.mean * self.mean, _MIN_VARIANCE)
            out[i] = (Z[i] - self.mean) / np.sqrt(variance)
        self.recent = recent[-self.length :]
        return out

    def push(self, S):
        """Line scores of the new frames ``S`` (n_frames, n_places), in order."""
        D = self._frame_scores(np.asarray(S, dtype=np.float64))
        if self.normalization == "place":
            D = self._place_scores(D)
        n_new, before = len(D), self.length - 1
        padded = np.zeros((before + n_new, self.history.shape[1]))
        padded[:before] = self.history
        padded[before:, self.pad : self.pad + self.n_places] = D
        best = np.empty((n_new, self.n_places))
        for rows in chunk_slices(n_new, 16 * self.n_places):
            best[rows] = self._best_lines(padded, rows)
        count = np.minimum(self.n_seen + np.arange(1, n_new + 1), self.length)
        self.history = padded[len(padded) - before :]
        self.n_seen += n_new
        return best / count[:, None]

    def _best_lines(self, padded, rows):
        """Best sum over the velocities of the lines ending at frames ``rows``."""
        last, start, stop = self.length - 1, rows.start, rows.stop
        columns = slice(self.pad, self.pad + self.n_places)
        best = None
        for shifts in self.shifts:
            # frame t - k at place p - shift: a block of the padded scores
            total = padded[last + start : last + stop, columns].copy()
            for k in range(1, self.length):
                left = self.pad - shifts[k]
                total += padded[last - k + start : last - k + stop, left : left + self.n_places]
            best = total if best is None else np.maximum(best, total, out=best)
        return best


def _segments(n_rows, groups):
    """Slices of the consecutive runs of equal ``groups`` (one slice without groups)."""
    if groups is None:
        return [slice(0, n_rows)]
    groups = np.asarray(groups)
    if groups.shape != (n_rows,):
        raise ValueError(
            f"groups must give the sequence of each row of X: got shape "
            f"{groups.shape} for {n_rows} rows."
        )
    starts = np.flatnonzero(np.r_[True, groups[1:] != groups[:-1]])
    if len(np.unique(groups)) != len(starts):
        raise ValueError(
            "The rows of each sequence in groups must be contiguous and in time"
            " order: a sequence id comes back after another one started. Sort the"
            " rows by sequence (keeping the time order inside each), or give the"
            " pieces distinct ids."
        )
    stops = np.r_[starts[1:], n_rows]
    return [slice(int(a), int(b)) for a, b in zip(starts, stops)]


class SequenceMatcher(VersionedStateMixin, MetaEstimatorMixin, ClassifierMixin, BaseEstimator):
    """Place recognition over the last ``sequence_length`` frames of a traversal.

    The rows given to ``predict``, ``decision_function`` and
    ``predict_proba`` are consecutive query frames in time order. The score
    of place ``p`` at frame ``t`` is the best straight line of places ending
    at ``p`` through the base model's scores of frames ``t - L + 1 .. t``,
    over a range of velocities, after a causal score normalisation
    (SeqSLAM, [1]_). Only past frames are used, so a robot can run it live
    with :meth:`stream`, which gives the same results frame by frame.

    Parameters
    ----------
    estimator : classifier with ``decision_function`` or ``predict_proba``, default=None
        Base model, cloned and fitted by ``fit``; ``None`` means
        ``VotingDrosoEnsemble()``. Pipelines work, e.g.
        ``make_pipeline(ImagePreprocessor(), VotingDrosoEnsemble())`` to take
        images. Its ``decision_function`` is used, else ``predict_proba``.
        Wrap a fitted model in :class:`sklearn.frozen.FrozenEstimator` to use
        it without refitting.

    sequence_length : int, default=10
        Number of frames ``L`` of each line (SeqSLAM's ``ds``). ``1`` is
        exactly the base model: its predictions, scores and probabilities.

    velocities : array-like of float, default=(0.8, 0.9, 1.0, 1.1, 1.2)
        Slopes of the lines, in places per frame (OpenSeqSLAM's range). A
        robot that stops needs ``0`` and low speeds in the range; one that may
        drive the route backwards needs negative velocities too. The cost per
        frame grows with the number of velocities.

    normalization : {"place", "frame", "local"} or None, default="place"
        How base scores are normalised before the lines sum them:

        - ``"place"``: each frame standardised over the places, then each
          place standardised by running statistics of its scores over past
          frames (causal; removes places that score high for every query).
        - ``"frame"``: each frame standardised over the places.
        - ``"local"``: SeqSLAM's local contrast enhancement: each score
          standardised over ``normalization_window`` places either side.
        - ``None``: the raw base scores.

    normalization_window : int, default=None
        For ``"place"``, the number of past frames the running statistics
        remember (default 200); their prior, the per-frame z-score, weighs a
        tenth of it. For ``"local"``, the places either side (default 10,
        SeqSLAM's). Unused otherwise.

    memory : str, joblib.Memory or None, default=None
        Cache of the base model's fit, keyed by its parameters and the data,
        and of its scores of the query frames given to the batch methods as
        an array (keyed by the fitted model and the frames; the stream never
        uses it). The matcher's own parameters act after the base model, so a
        grid search over them then fits the base model once and scores each
        test fold once.

    Attributes
    ----------
    estimator_ : classifier
        The fitted base model.

    classes_ : ndarray of shape (n_classes,)
        Place labels of the base model; lines run along this order.

    response_method_ : {"decision_function", "predict_proba"}
        The base method that gives the scores.

    n_features_in_ : int
        Number of features seen by the base model during fit (only when the
        base model has it).

    See Also
    --------
    SequenceStream : The live form, from :meth:`stream`.
    skdroso.VotingDrosoEnsemble : The default base model.

    Notes
    -----
    ``decision_function`` is the best line's mean normalised score (with two
    classes, the 1-D difference of the second and first column);
    ``predict`` the place of its row maximum (the lowest index on ties);
    ``predict_proba`` its softmax over the places. Several traversals go in
    one call with ``groups`` (the sequence of each row; a new sequence starts
    where the value changes): nothing carries over from one to the next. In a
    grid search, route them to the scorer with metadata routing (see the
    user guide).

    A batch needs at least ``sequence_length`` frames per sequence: fewer
    is usually a mistake (images of unrelated places); place frames one at a
    time with :meth:`stream`.

    References
    ----------
    .. [1] M. J. Milford and G. F. Wyeth, "SeqSLAM: Visual route-based
       navigation for sunny summer days and stormy winter nights", ICRA 2012.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso import DrosoNetClassifier
    >>> from skdroso.sequence import SequenceMatcher
    >>> rng = np.random.RandomState(0)
    >>> X = rng.rand(40, 256)
    >>> y = np.arange(40)
    >>> query = X[10:30] + 0.6 * rng.rand(20, 256)
    >>> matcher = SequenceMatcher(DrosoNetClassifier(random_state=0), sequence_length=5)
    >>> matcher.fit(X, y).predict(query)[-5:]
    array([25, 26, 27, 28, 29])
    >>> stream = matcher.stream()
    >>> [int(stream.update(frame)[0]) for frame in query][-5:]
    [25, 26, 27, 28, 29]
    """

    _parameter_constraints = {
        "estimator": [HasMethods(["fit"]), None],
        "sequence_length": [Interval(Integral, 1, None, closed="left")],
        "velocities": ["array-like"],
        "normalization": [StrOptions({"place", "frame", "local"}), None],
        "normalization_window": [Interval(Integral, 1, None, closed="left"), None],
        "memory": [None, str, HasMethods(["cache"])],
    }

    def __init__(
        self,
        estimator=None,
        sequence_length=10,
        velocities=DEFAULT_VELOCITIES,
        normalization="place",
        normalization_window=None,
        memory=None,
    ):
        self.estimator = estimator
        self.sequence_length = sequence_length
        self.velocities = velocities
        self.normalization = normalization
        self.normalization_window = normalization_window
        self.memory = memory

    def _base_estimator(self):
        if self.estimator is None:
            from .._ensemble import VotingDrosoEnsemble

            return VotingDrosoEnsemble()
        return self.estimator

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        base = get_tags(self._base_estimator())
        tags.input_tags = base.input_tags
        tags.classifier_tags.poor_score = base.classifier_tags.poor_score
        return tags

    @property
    def n_features_in_(self):
        """Number of features seen by the base model during fit."""
        return self.estimator_.n_features_in_

    @property
    def feature_names_in_(self):
        """Names of the features seen by the base model during fit."""
        return self.estimator_.feature_names_in_

    def _velocities(self):
        velocities = np.asarray(self.velocities, dtype=np.float64)
        if velocities.ndim != 1 or velocities.size == 0 or not np.isfinite(velocities).all():
            raise ValueError(
                "velocities must be a non-empty 1-D list of finite numbers (places"
                f" per frame, e.g. (0.8, 0.9, 1.0, 1.1, 1.2)); got {self.velocities!r}."
            )
        return velocities

    @_fit_context(prefer_skip_nested_validation=False)
    def fit(self, X, y, **fit_params):
        """Fit a clone of the base model on the reference traversal.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features), or images
            What the base model's ``fit`` takes: one reference frame per row.
        y : array-like of shape (n_samples,)
            Place of each frame (frame indices, so that sorted labels are
            neighbouring places).
        **fit_params : dict
            Passed to the base model's ``fit`` (e.g. ``sample_weight``).

        Returns
        -------
        self : object
            Fitted matcher.
        """
        self._velocities()
        base = self._base_estimator()
        if not (hasattr(base, "decision_function") or hasattr(base, "predict_proba")):
            raise TypeError(
                f"The base estimator {type(base).__name__} has neither"
                " decision_function nor predict_proba: SequenceMatcher sums scores"
                " of places along lines, so it needs a classifier that scores every"
                " place (e.g. VotingDrosoEnsemble, DrosoNetClassifier)."
            )
        fit = check_memory(self.memory).cache(_fit_base)
        fitted = fit(clone(base), X, y, fit_params)
        if not hasattr(fitted, "classes_"):
            raise TypeError(
                f"The base estimator {type(base).__name__} has no classes_ after"
                " fit: SequenceMatcher needs a classifier of places."
            )
        self.estimator_ = fitted
        self.classes_ = fitted.classes_
        self.response_method_ = (
            "decision_function" if hasattr(fitted, "decision_function") else "predict_proba"
        )
        return self

    def _new_state(self):
        window = self.normalization_window
        if window is None:
            window = _DEFAULT_WINDOWS.get(self.normalization, 1)
        return _SequenceState(
            len(self.classes_), self.sequence_length, self._velocities(),
            self.normalization, window,
        )

    def _base_scores(self, X, cached=False):
        """The base model's scores as (n_frames, n_classes) floats, higher is better.

        ``cached``: through ``memory`` when it is set and ``X`` is an array
        (paths are not: a file may change under its name).
        """
        score = _score_base
        if cached and self.memory is not None and isinstance(X, np.ndarray):
            score = check_memory(self.memory).cache(_score_base)
        S = score(self.estimator_, self.response_method_, X)
        if S.ndim == 1:  # a binary decision function: the margin of classes_[1]
            S = np.column_stack([-S, S]) / 2
        return S

    def _sequence_scores(self, X, groups):
        check_is_fitted(self)
        S = self._base_scores(X, cached=True)
        out = np.empty_like(S)
        state = self._new_state()
        for rows in _segments(len(S), groups):
            if rows.stop - rows.start < self.sequence_length:
                raise ValueError(
                    f"A sequence of {rows.stop - rows.start} frame(s) is shorter than"
                    f" sequence_length={self.sequence_length}: SequenceMatcher treats"
                    " the rows as consecutive frames of one traversal. Pass at least"
                    f" {self.sequence_length} frames per sequence, lower"
                    " sequence_length, or place frames one at a time with stream()."
                )
            state.reset()
            out[rows] = state.push(S[rows])
        return out

    def decision_function(self, X, groups=None):
        """Best-line score of every place at every frame.

        Parameters
        ----------
        X : array-like of shape (n_frames, n_features), or images
            Consecutive query frames in time order.
        groups : array-like of shape (n_frames,), default=None
            Sequence of each row, for several traversals in one call: a new
            sequence starts where the value changes.

        Returns
        -------
        scores : ndarray of shape (n_frames, n_classes) or (n_frames,)
            Columns in the order of ``classes_``; with two classes, the 1-D
            difference of the second and first column. With
            ``sequence_length=1``, the base model's scores.
        """
        check_is_fitted(self)
        if self.sequence_length == 1:
            self._check_groups(X, groups)
            return getattr(self.estimator_, self.response_method_)(X)
        scores = self._sequence_scores(X, groups)
        if scores.shape[1] == 2:
            return scores[:, 1] - scores[:, 0]
        return scores

    def predict_proba(self, X, groups=None):
        """Softmax of the best-line scores over the places.

        Parameters
        ----------
        X : array-like of shape (n_frames, n_features), or images
            Consecutive query frames in time order.
        groups : array-like of shape (n_frames,), default=None
            Sequence of each row, see :meth:`decision_function`.

        Returns
        -------
        proba : ndarray of shape (n_frames, n_classes)
            With ``sequence_length=1``, the base model's ``predict_proba``
            (or the softmax of its decision function when it has none).
        """
        check_is_fitted(self)
        if self.sequence_length == 1 and hasattr(self.estimator_, "predict_proba"):
            self._check_groups(X, groups)
            return self.estimator_.predict_proba(X)
        if self.sequence_length == 1:
            self._check_groups(X, groups)
            scores = self._base_scores(X)
        else:
            scores = self._sequence_scores(X, groups)
        return softmax(scores, copy=False)

    def predict(self, X, groups=None):
        """Place of every frame: ``classes_`` of the best line's end.

        Parameters
        ----------
        X : array-like of shape (n_frames, n_features), or images
            Consecutive query frames in time order.
        groups : array-like of shape (n_frames,), default=None
            Sequence of each row, see :meth:`decision_function`.

        Returns
        -------
        y_pred : ndarray of shape (n_frames,)
            With ``sequence_length=1``, the base model's ``predict``.
        """
        check_is_fitted(self)
        if self.sequence_length == 1:
            self._check_groups(X, groups)
            return self.estimator_.predict(X)
        return self.classes_[np.argmax(self._sequence_scores(X, groups), axis=1)]

    @staticmethod
    def _check_groups(X, groups):
        if groups is not None:
            _segments(len(X), groups)

    def stream(self):
        """A live stream over this matcher: ``update(frame) -> (place, confidence)``.

        Returns
        -------
        stream : SequenceStream
            A new sequence; each ``update`` gives what ``predict`` and the row
            maximum of ``decision_function`` give for that frame of the same
            sequence, bit for bit.

        Raises
        ------
        sklearn.exceptions.NotFittedError
            When the matcher is not fitted.
        """
        check_is_fitted(
            self,
            msg="This SequenceMatcher is not fitted yet: call fit on the reference"
            " traversal before stream(); a stream places frames against a fitted"
            " base model.",
        )
        return SequenceStream(self)


class SequenceStream:
    """The live form of a :class:`SequenceMatcher`: one frame in, one place out.

    Made by :meth:`SequenceMatcher.stream`. Memory is bounded by the
    sequence (two rings of ``sequence_length`` rows of scores and two
    vectors of statistics), not by the length of the drive.

    Parameters
    ----------
    matcher : fitted SequenceMatcher

    Attributes
    ----------
    n_frames_ : int
        Frames seen since the stream started or was reset.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso import DrosoNetClassifier
    >>> from skdroso.sequence import SequenceMatcher
    >>> rng = np.random.RandomState(0)
    >>> X, y = rng.rand(30, 64), np.arange(30)
    >>> stream = SequenceMatcher(DrosoNetClassifier(random_state=0),
    ...                          sequence_length=3).fit(X, y).stream()
    >>> place, confidence = stream.update(X[0])
    >>> stream.n_frames_
    1
    >>> stream.reset().n_frames_
    0
    """

    def __init__(self, matcher):
        self.matcher = matcher
        self._state = matcher._new_state() if matcher.sequence_length > 1 else None
        self.n_frames_ = 0

    def reset(self):
        """Start a new sequence (the robot was moved, or a new traversal starts).

        Returns
        -------
        self : SequenceStream
        """
        if self._state is not None:
            self._state.reset()
        self.n_frames_ = 0
        return self

    def _as_batch(self, frame):
        """``frame`` as a batch of one item of ``X``."""
        if isinstance(frame, np.ndarray) and frame.ndim == 1:
            expected = getattr(self.matcher.estimator_, "n_features_in_", None)
            if expected is not None and frame.shape[0] != expected:
                raise ValueError(
                    f"The frame has {frame.shape[0]} values, but the model was"
                    f" fitted on rows of {expected}: pass one row of X as fit saw"
                    " it (the same preprocessing and image size)."
                )
            return frame[None, :]
        if np.ndim(frame) == 0 and not isinstance(frame, (str, bytes, os.PathLike)):
            raise ValueError(
                "update takes one frame (a row of pixels, an image or a path),"
                " got a scalar."
            )
        return [frame]

    def update(self, frame):
        """Place one new frame of the sequence.

        Parameters
        ----------
        frame : ndarray of shape (n_features,), image or path
            One item of what ``fit`` took as ``X``: a row of pixels, or an
            image or image path for a pipeline that reads images.

        Returns
        -------
        place : object
            The predicted place, an element of ``classes_``.
        confidence : float
            The best score of the frame: the row maximum of
            ``decision_function`` (its absolute value with two classes).
        """
        matcher = self.matcher
        X = self._as_batch(frame)
        if self._state is None:
            # the base model's own scores, as decision_function returns them
            # with sequence_length=1; scored once per frame
            D = _score_base(matcher.estimator_, matcher.response_method_, X)[0]
            if D.ndim == 0:  # a binary decision function: the margin of classes_[1]
                place, confidence = matcher.classes_[int(D > 0)], abs(D)
            else:
                best = int(np.argmax(D))
                place, confidence = matcher.classes_[best], D[best]
        else:
            scores = self._state.push(matcher._base_scores(X))[0]
            best = int(np.argmax(scores))
            place = matcher.classes_[best]
            if scores.shape[0] == 2:
                confidence = abs(scores[1] - scores[0])
            else:
                confidence = scores[best]
        self.n_frames_ += 1
        return place, float(confidence)
