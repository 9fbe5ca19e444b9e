"""RegionDrosoEnsemble: members specialised on regions of the image, one vote.

The regions are boxes of pixels of the flattened images. A row of ``X`` is an
image of shape ``image_shape = (height, width)`` in row-major order, as
:class:`~skdroso.preprocessing.ImagePreprocessor` writes it (its default
``size=(64, 32)`` is ``(width, height)``, so ``image_shape=(32, 64)``): pixel
``(row, col)`` is column ``row * width + col`` of ``X``.

Each member is a fly classifier fitted on the columns of its region only. For
prediction, its projection's region-local pixel indices are mapped to columns
of the whole image, so one :class:`~skdroso._core.stack.FlyStack` encodes the
members of every region from the full rows, with the same kernels and bits as
each member on its own columns.
"""

from numbers import Integral, Real

import numpy as np
from sklearn.base import BaseEstimator, _fit_context, clone
from sklearn.utils._available_if import available_if
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.validation import _num_features

from ._classifier import _BaseFlyClassifier
from ._core.encoding import fly_projection_indices
from ._ensemble import VotingDrosoEnsemble, _seeded_member
from ._core.stack import FlyStack, FlyStacks
from ._core.vote import candidate_vote, candidate_vote_bytes, standardised_sum
from ._utils.docstrings import fill_doc
from ._utils.images import parallax_share


def _grid_cells(n_rows, n_cols, height, width):
    """Boxes of an ``n_rows x n_cols`` grid, row by row; every cell has a pixel."""
    def edges(n, size):
        lo = [(j * size) // n for j in range(n)]
        # more cells than pixels: cells share the pixels rather than being empty
        return [(a, max(a + 1, ((j + 1) * size) // n)) for j, a in enumerate(lo)]

    return [
        (top, bottom, left, right)
        for top, bottom in edges(n_rows, height)
        for left, right in edges(n_cols, width)
    ]


def region_boxes(regions, image_shape, overlap=0.0):
    """The boxes ``(top, bottom, left, right)`` (half-open, in pixels) of ``regions``.

    Parameters
    ----------
    regions : tuple of (int, int), or list of such tuples and boxes
        A pair of ints ``(n_rows, n_cols)`` is a grid: ``(1, 1)`` the whole image,
        ``(3, 1)`` three horizontal bands (top, middle, bottom), ``(1, 2)``
        left and right halves, ``(2, 2)`` quadrants. A list holds several
        grids (their cells in order) and explicit boxes (a tuple of them too)
        ``(top, bottom, left, right)``.
    image_shape : tuple of (int, int)
        ``(height, width)`` of the images.
    overlap : float, default=0.0
        Every grid cell grows by ``floor(overlap * size)`` pixels on each
        side (clipped to the image), ``size`` its height and width; explicit
        boxes are kept as given.

    Returns
    -------
    boxes : ndarray of shape (n_regions, 4), int64

    Raises
    ------
    ValueError
        If an entry is neither a grid nor a box inside the image.

    Examples
    --------
    >>> from skdroso._region import region_boxes
    >>> region_boxes((3, 1), (32, 64)).tolist()
    [[0, 10, 0, 64], [10, 21, 0, 64], [21, 32, 0, 64]]
    >>> region_boxes([(1, 1), (1, 2)], (32, 64), overlap=0.25).tolist()
    [[0, 32, 0, 64], [0, 32, 0, 40], [0, 32, 24, 64]]
    """
    height, width = image_shape
    entries = [regions] if _is_pair(regions) else regions
    if not isinstance(entries, (list, tuple)) or len(entries) == 0:
        raise ValueError(
            f"regions must be a grid (n_rows, n_cols) or a non-empty list of grids"
            f" and boxes (top, bottom, left, right); got {regions!r}."
        )
    boxes = []
    for entry in entries:
        if _is_pair(entry):
            for top, bottom, left, right in _grid_cells(*entry, height, width):
                dy = int(np.floor(overlap * (bottom - top)))
                dx = int(np.floor(overlap * (right - left)))
                boxes.append(
                    (max(0, top - dy), min(height, bottom + dy),
                     max(0, left - dx), min(width, right + dx))
                )
        elif _is_box(entry, height, width):
            boxes.append(tuple(int(v) for v in entry))
        else:
            raise ValueError(
                f"Region {entry!r} is neither a grid (n_rows, n_cols) of positive"
                " ints nor a box (top, bottom, left, right) with 0 <= top < bottom"
                f" <= {height} and 0 <= left < right <= {width} inside the"
                f" {height} x {width} image (image_shape is (height, width))."
            )
    return np.array(boxes, dtype=np.int64).reshape(-1, 4)


def _is_pair(entry):
    return (
        isinstance(entry, (tuple, list))
        and len(entry) == 2
        and all(isinstance(v, Integral) and not isinstance(v, bool) and v >= 1 for v in entry)
    )


def _is_box(entry, height, width):
    if not (
        isinstance(entry, (tuple, list))
        and len(entry) == 4
        and all(isinstance(v, Integral) and not isinstance(v, bool) for v in entry)
    ):
        return False
    top, bottom, left, right = entry
    return 0 <= top < bottom <= height and 0 <= left < right <= width


def region_pixels(box, image_shape):
    """Columns of ``X`` (row-major pixels) inside ``box``, ascending.

    Examples
    --------
    >>> from skdroso._region import region_pixels
    >>> region_pixels((1, 3, 0, 2), (4, 5)).tolist()
    [5, 6, 10, 11]
    """
    top, bottom, left, right = (int(v) for v in box)
    width = image_shape[1]
    rows = np.arange(top, bottom)[:, None] * width
    return (rows + np.arange(left, right)).ravel()


def shifted_view_columns(image_shape, shift, horizon=None):
    """Columns of ``X`` that make each row-major image moved ``shift`` pixels left.

    ``X[:, shifted_view_columns(shape, d)]`` is every image of ``X`` moved
    ``d`` pixels to the left (right for ``d < 0``), its edge columns
    repeated. With ``horizon`` (a fraction of the height from the top),
    each row moves by its share of ``d`` (rounded to a pixel): nothing at
    and above the horizon, ``d`` at the bottom row, as the near ground
    moves when the camera is moved sideways and the far scene does not.

    Examples
    --------
    >>> from skdroso._region import shifted_view_columns
    >>> shifted_view_columns((2, 4), 1).reshape(2, 4).tolist()
    [[1, 2, 3, 3], [5, 6, 7, 7]]
    >>> shifted_view_columns((3, 4), -2, horizon=0.0).reshape(3, 4).tolist()
    [[0, 1, 2, 3], [4, 4, 5, 6], [8, 8, 8, 9]]
    """
    height, width = image_shape
    offsets = np.rint(shift * parallax_share(height, horizon)).astype(np.int64)
    cols = np.clip(np.arange(width) + offsets[:, None], 0, width - 1)
    return (np.arange(height)[:, None] * width + cols).ravel()


def _check_shifts(name, shifts, width):
    """Refuse ``shifts`` unless they are distinct int offsets inside the image width."""
    if not (
        len(shifts) > 0
        and all(isinstance(d, Integral) and not isinstance(d, bool) for d in shifts)
        and len(set(shifts)) == len(shifts)
        and all(abs(d) < max(width, 1) for d in shifts)  # width 0: empty X, refused later
    ):
        raise ValueError(
            f"{name} must be distinct ints, horizontal offsets in pixels smaller"
            f" than the image width {width} (e.g. (0,) or (-4, 0, 4)); got"
            f" {shifts!r}."
        )


class _RegionMember(BaseEstimator):
    """A member during fit: ``estimator`` fitted on views ``columns`` of X.

    ``columns`` is ``(n_views, n_region_pixels)``: every view (the region,
    and the region of shifted copies of the image) is one more sample of
    each row's place. Only the ensemble's fit sees it (its parameters key
    the member cache); the fitted ensemble keeps the inner classifiers.
    """

    def __init__(self, estimator=None, columns=None):
        self.estimator = estimator
        self.columns = columns

    def fit(self, X, y, sample_weight=None):
        member = clone(self.estimator)
        views = np.atleast_2d(self.columns)
        X = np.concatenate([X[:, view] for view in views])
        y = np.tile(y, len(views))
        if sample_weight is None:
            member.fit(X, y)
        else:
            member.fit(X, y, sample_weight=np.tile(sample_weight, len(views)))
        self.estimator_ = member
        self.classes_ = member.classes_
        return self


_BASE_CONSTRAINTS = {
    key: value
    for key, value in VotingDrosoEnsemble._parameter_constraints.items()
    if key != "n_estimators"
}


def _cannot_grow(ensemble):
    """available_if check of partial_fit: region members do not grow (yet)."""
    raise AttributeError(
        "RegionDrosoEnsemble cannot add places with partial_fit: its members see only"
        " their regions' pixels, which VotingDrosoEnsemble.partial_fit does not slice;"
        " refit on all places, or grow a VotingDrosoEnsemble."
    )


@fill_doc
class RegionDrosoEnsemble(VotingDrosoEnsemble):
    """Ensemble of DrosoNets specialised on regions of the image, one vote.

    The image is cut into regions (grids of bands or cells, optionally
    overlapping, and explicit boxes); ``n_estimators_per_region`` members are
    trained on each region's pixels only, every member over all the places.
    To predict, all members vote together with the multi-candidate range
    vote of :class:`VotingDrosoEnsemble` (``n_candidates`` best places per
    member, each with its own window and weight). A region seen differently
    (a lateral shift, an occlusion, snow on the ground) misleads only its
    own members, where it misleads every member of a whole-image ensemble.
    The design follows RegionDrosoNet [2]_ and Patch-DrosoNet [3]_.

    Parameters
    ----------
    estimator : classifier with ``predict_proba``, default=None
        Base member, cloned for every member; ``None`` means
        ``DrosoNetClassifier()``. Fly classifiers (DrosoNet and FlyNet) are
        stacked for a fast prediction; any other classifier works through its
        own methods.

    regions : tuple or list, default=(3, 1)
        The regions: a grid ``(n_rows, n_cols)`` (``(1, 1)`` the whole image,
        ``(3, 1)`` three horizontal bands, ``(1, 2)`` left and right halves,
        ``(2, 2)`` quadrants) or a list of grids and boxes
        ``(top, bottom, left, right)`` in pixels, half-open. See
        :func:`skdroso._region.region_boxes`.

    image_shape : tuple of (int, int) or None, default=(32, 64)
        ``(height, width)`` of the images, whose pixels are the columns of
        ``X`` in row-major order; the default is the output of
        ``ImagePreprocessor()`` (``size=(64, 32)``, width first). ``None``
        takes every row as a one-pixel-high image ``(1, n_features)``.

    overlap : float, default=0.7
        Each grid cell grows by this fraction of its height and width on each
        side (clipped to the image): the default bands of 32-pixel-high
        images are rows 0-16, 3-27 and 14-31.

    n_estimators_per_region : int, default=32
        Members trained on each region (the defaults: 96 members in all).

    n_candidates : int, default=3
        Places each member votes for, the ``j``-th with weight ``1 / j``
        (1 is the paper's vote).

    region_norm : {"zscore"} or None, default="zscore"
        How the regions' votes are combined. ``"zscore"``: each region's
        vote (the multi-candidate vote of its members) is standardised over
        the places of the query, ``(f - mean) / std``, and the regions'
        standardised votes are summed (:func:`skdroso._core.vote.standardised_sum`):
        a region counts by how far its best places stand out, not by the
        scale of its scores. ``None``: one vote of all members, as
        :class:`VotingDrosoEnsemble` (with one whole-image region and one
        candidate, its bits). Either way a query's scores depend on that
        query alone.

    region_weights : tuple or list of float, or None, default=None
        Weight of each region's standardised vote in the sum (with
        ``region_norm="zscore"`` only), one positive finite weight per
        region in the order of ``regions_`` (for the default bands: top,
        middle, bottom). ``None`` adds them as they are (the bits of the
        vote without weights). Only the ratios count for ``predict``:
        weights scaled all alike give the same places, and
        ``decision_function`` divides by their sum. Measured on the AMD EPYC
        (AVX2 only), ``(1.5, 1.5, 1)`` (the ground band at two thirds of the
        others' weight) raised recall@1 on Nordland from 0.251 to 0.268
        (five seeds) and on the synthetic lateral traversal from 0.380 to
        0.390, and lowered Corridor's from 0.419 to 0.405 (ten seeds), so it
        is not the default; see :doc:`/results` ("Other votes of the same
        members"). Changing it needs no refit of the members (``memory``
        reuses them).

    query_shifts : tuple of int, default=(0,)
        Horizontal offsets, in pixels, at which every member also reads its
        region of the query (the image moved left by the offset, its edge
        columns repeated; see ``shift_horizon``); each view votes as one more
        member. ``(-4, 0, 4)`` helps where the query is seen from a little
        to the side (the Corridor data) and costs where it is not
        (Nordland), every member evaluated once per view (the views of a
        frame are scored as one batch); see :doc:`/user_guide/regions`.

    train_shifts : tuple of int, default=(0,)
        Horizontal offsets, in pixels, at which every member also trains on
        its region of the reference images (moved as for ``query_shifts``):
        each view is one more sample of its image's place, with its
        ``sample_weight``. ``(0,)`` trains on the images as they are; ``(-2,
        0, 2)`` trains every member on three views of each place, at about
        three times the fit time (the trainer's cost grows with samples x
        places) and no cost per frame or in file size. Measured, it makes
        each member a little more tolerant of a sideways shift but the
        members' errors more alike: the ensemble's recall@1 fell on
        Corridor and was level at best elsewhere; see
        :doc:`/user_guide/regions`.

    shift_horizon : float in [0, 1] or None, default=None
        How the views of ``query_shifts`` and ``train_shifts`` move. ``None``:
        every row by the whole offset. A float: the parallax of a camera
        moved sideways over flat ground, the horizon at that fraction of the
        height from the top: rows at and above it stay (far away), the
        offset grows linearly to its whole value at the bottom row (the
        ground beside the camera), each row's offset rounded to a pixel.
        ``1/3`` is the ``lateral`` condition of
        :func:`~skdroso.datasets.make_traversals`. ``query_shifts=(-8, 0, 8)`` with
        ``shift_horizon=1/3`` raised recall@1 on Nordland and Corridor alike
        and lowered it on the synthetic traversal shifted sideways.

    vote_range : int, float or None, default=0.5
        Half-width ``r`` of each candidate's window, as in
        :class:`VotingDrosoEnsemble`.

    memory : str, joblib.Memory or None, default=None
        Cache of member fits, keyed by the member's parameters (its seed and
        the pixels of its training views included) and the data: refitting
        with other ``vote_range``, ``n_candidates``, ``region_norm``,
        ``region_weights``, ``query_shifts`` (and ``shift_horizon`` where
        ``train_shifts`` is ``(0,)``) or fewer ``n_estimators_per_region``
        reuses the members already trained.

    {n_jobs}
        As for :class:`VotingDrosoEnsemble`, two or more let a large model
        share one frame's members between two threads (the same bits).

    {random_state}

    verbose : int, default=0
        Verbosity of the parallel fit (joblib's progress messages).

    Attributes
    ----------
    estimators_ : list of classifiers
        The fitted members, each fitted on its region's pixels; member ``k``
        belongs to region ``k % n_regions``.

    {classes_}

    {n_features_in_}

    {feature_names_in_}

    image_shape_ : tuple of (int, int)
        The resolved ``(height, width)``.

    regions_ : ndarray of shape (n_regions, 4)
        The boxes ``(top, bottom, left, right)`` of the regions.

    member_regions_ : ndarray of shape (n_members,)
        The region of each member (an index into ``regions_``).

    seeds_ : list of int
        Seed of each member; member ``k`` depends only on ``random_state``
        and ``k``.

    vote_range_ : int
        The resolved window half-width in places.

    See Also
    --------
    VotingDrosoEnsemble : The paper's ensemble of whole-image members.

    Notes
    -----
    With ``region_norm=None`` the vote and the scores are those of
    :class:`VotingDrosoEnsemble` (see its Notes), over all ``n_regions *
    n_estimators_per_region`` members (times the number of
    ``query_shifts``). With ``"zscore"``, region ``g``'s vote ``f^g`` becomes
    ``z^g = (f^g - mean(f^g)) / std(f^g)`` over the places (0 for a flat
    vote), ``f = sum_g z^g - min_i sum_g z^g_i``; ``decision_function`` is
    ``f / n_regions`` (the mean standardised vote above the query's lowest;
    with ``region_weights`` ``w``, ``f = sum_g w_g z^g - min_i sum_g w_g
    z^g_i`` and ``decision_function`` is ``f / sum_g w_g``, the weighted
    mean); ``predict_proba`` is ``f`` normalised to sum to 1 and ``predict`` its
    argmax.

    A region member's neurons each sum ``sampling_ratio`` of its region's
    pixels, so a small region's members are cheaper to encode; the logits
    cost the same per member. Time per frame and file size therefore grow
    with the total number of members, as for the paper's ensemble; each
    query shift adds the time of all members again, not their size.

    References
    ----------
    {paper_reference}
    .. [2] B. Arcanjo, B. Ferrarini, M. Fasli, M. Milford, K. D.
       McDonald-Maier and S. Ehsan, "Aggregating Multiple Bio-Inspired Image
       Region Classifiers for Effective and Lightweight Visual Place
       Recognition", IEEE Robotics and Automation Letters, 2024
       (arXiv:2312.12995).
    .. [3] B. Arcanjo, B. Ferrarini, M. Milford, K. D. McDonald-Maier and
       S. Ehsan, "A Computationally Efficient Visual Place Recognition
       Approach based on Patch-DrosoNet" (arXiv:2305.05256), 2023.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso import RegionDrosoEnsemble
    >>> rng = np.random.RandomState(0)
    >>> X = rng.rand(30, 16 * 16)
    >>> y = np.arange(30)
    >>> ensemble = RegionDrosoEnsemble(
    ...     regions=(2, 1), overlap=0.0, image_shape=(16, 16), n_estimators_per_region=4,
    ...     random_state=0,
    ... ).fit(X, y)
    >>> ensemble.predict(X[:5] + 0.05 * rng.rand(5, 256))
    array([0, 1, 2, 3, 4])
    >>> ensemble.regions_.tolist(), len(ensemble.estimators_)
    ([[0, 8, 0, 16], [8, 16, 0, 16]], 8)
    """

    _parameter_constraints = {
        **_BASE_CONSTRAINTS,
        "regions": [tuple, list],
        "image_shape": [tuple, list, None],
        "overlap": [Interval(Real, 0, 1, closed="both")],
        "n_estimators_per_region": [Interval(Integral, 1, None, closed="left")],
        "region_norm": [StrOptions({"zscore"}), None],
        "region_weights": [tuple, list, None],
        "query_shifts": [tuple, list],
        "train_shifts": [tuple, list],
        "shift_horizon": [Interval(Real, 0, 1, closed="both"), None],
    }

    def __init__(
        self,
        estimator=None,
        regions=(3, 1),
        image_shape=(32, 64),
        overlap=0.7,
        n_estimators_per_region=32,
        n_candidates=3,
        region_norm="zscore",
        region_weights=None,
        query_shifts=(0,),
        train_shifts=(0,),
        shift_horizon=None,
        vote_range=0.5,
        memory=None,
        n_jobs=None,
        random_state=None,
        verbose=0,
    ):
        self.estimator = estimator
        self.regions = regions
        self.image_shape = image_shape
        self.overlap = overlap
        self.n_estimators_per_region = n_estimators_per_region
        self.n_candidates = n_candidates
        self.region_norm = region_norm
        self.region_weights = region_weights
        self.query_shifts = query_shifts
        self.train_shifts = train_shifts
        self.shift_horizon = shift_horizon
        self.vote_range = vote_range
        self.memory = memory
        self.n_jobs = n_jobs
        self.random_state = random_state
        self.verbose = verbose

    def _resolve_shape(self, n_features):
        if self.image_shape is None:
            return (1, int(n_features))
        shape = tuple(self.image_shape)
        if len(shape) != 2 or not all(
            isinstance(s, Integral) and not isinstance(s, bool) and s >= 1 for s in shape
        ):
            raise ValueError(
                "image_shape must be (height, width) of positive ints, or None;"
                f" got {self.image_shape!r}."
            )
        if shape[0] * shape[1] != n_features:
            raise ValueError(
                f"X has {n_features} pixels per row, but image_shape={shape!r}"
                f" holds {shape[0] * shape[1]}. Pass image_shape=(height, width)"
                " of the images (ImagePreprocessor(size=(width, height)) writes"
                " rows of height * width pixels), or None for rows that are not"
                " images."
            )
        return tuple(int(s) for s in shape)

    def _layout(self, n_features):
        shape = self._resolve_shape(n_features)
        boxes = region_boxes(self.regions, shape, self.overlap)
        for name in ("query_shifts", "train_shifts"):
            _check_shifts(name, getattr(self, name), shape[1])
        self._checked_region_weights(len(boxes))
        return shape, boxes

    def _checked_region_weights(self, n_regions):
        """``region_weights`` as a tuple of floats, checked against ``n_regions``, or None."""
        weights = self.region_weights
        if weights is None:
            return None
        if self.region_norm is None:
            raise ValueError(
                "region_weights weights the regions' standardised votes, so it needs"
                " region_norm='zscore'; got region_norm=None (one vote of all members)."
                " Pass region_weights=None or region_norm='zscore'."
            )
        if len(weights) != n_regions or not all(
            isinstance(w, Real) and not isinstance(w, bool) for w in weights
        ):
            raise ValueError(
                f"region_weights must hold one number per region ({n_regions} regions);"
                f" got {weights!r}."
            )
        values = tuple(float(w) for w in weights)
        if not all(np.isfinite(w) and w > 0 for w in values):
            raise ValueError(
                f"region_weights must be positive and finite; got {weights!r}."
            )
        return values

    @_fit_context(prefer_skip_nested_validation=False)
    def fit(self, X, y, sample_weight=None):
        try:
            n_features = _num_features(X)
        except TypeError:
            n_features = None  # not a matrix: validate_data in _fit says so
        # the layout is resolved once, before anything is set: a bad one leaves no state
        layout = None if n_features is None else self._layout(n_features)
        self._fit(X, y, sample_weight, layout)
        self.image_shape_, self.regions_ = layout
        self.member_regions_ = np.arange(len(self.estimators_)) % len(self.regions_)
        return self

    if VotingDrosoEnsemble.fit.__doc__:  # None under python -OO
        fit.__doc__ = VotingDrosoEnsemble.fit.__doc__.replace(
            "Train the members in parallel", "Train the members of every region in parallel"
        ).replace("One flattened image per row.", "One flattened image per row, ``height * width`` pixels.")

    @available_if(_cannot_grow)
    def partial_fit(self, X, y, classes=None, sample_weight=None):
        """Not available: region ensembles cannot grow their map yet.

        :meth:`VotingDrosoEnsemble.partial_fit` grows members that see the
        whole image; region members see only their regions' pixels, so this
        method is hidden (``hasattr(model, "partial_fit")`` is False) and its
        lookup raises ``AttributeError`` saying so. Refit on all places.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Unused.
        y : array-like of shape (n_samples,)
            Unused.
        classes : array-like, default=None
            Unused.
        sample_weight : array-like of shape (n_samples,), default=None
            Unused.

        Returns
        -------
        self : object
            Never returned.
        """
        raise NotImplementedError  # never reached: available_if refuses first

    def _n_members(self, layout=None):
        boxes = (layout or self._layout(self.n_features_in_))[1]
        return len(boxes) * self.n_estimators_per_region

    def _member_jobs(self, base, seeds, layout=None):
        shape, boxes = layout or self._layout(self.n_features_in_)
        views = [shifted_view_columns(shape, d, self.shift_horizon) for d in self.train_shifts]
        columns = [np.stack([view[region_pixels(box, shape)] for view in views]) for box in boxes]
        return [
            _seeded_member(_RegionMember(base, columns[k % len(boxes)]), seed)
            for k, seed in enumerate(seeds)
        ]

    def _fitted_members(self, members):
        return [wrapper.estimator_ for wrapper in members]

    def _member_columns(self):
        return self._derived_value(
            "columns", lambda: [region_pixels(box, self.image_shape_) for box in self.regions_]
        )

    def _stack(self):
        """The members' stacked inference (a :class:`~skdroso._core.stack.FlyStacks`), or None.

        Members with the same code size, connections and region size share
        one :class:`~skdroso._core.stack.FlyStack`, their projections mapped
        to columns of the whole image; together they answer ``proba`` for
        every member, in order, as the base class's single stack does.
        """
        return self._derived_value("stack", self._build_stack)

    def _build_stack(self):
        members = self.estimators_
        if not all(isinstance(m, _BaseFlyClassifier) for m in members):
            return None
        columns = self._member_columns()
        groups = {}
        for k, m in enumerate(members):
            key = (m.n_neurons, m.n_active_, m.quantize, m.n_features_in_, m.sampling_ratio)
            groups.setdefault(key, []).append(k)
        stacks = []
        for (n_neurons, _, _, n_local, ratio), ks in groups.items():
            local = fly_projection_indices(
                n_local, n_neurons, ratio, [members[k].projection_seed_ for k in ks]
            )
            indices = [
                columns[self.member_regions_[k]][ix].astype(np.int32)
                for k, ix in zip(ks, local)
            ]
            stack = FlyStack.from_classifiers(
                [members[k] for k in ks], indices, n_features=self.n_features_in_
            )
            stacks.append((np.array(ks), stack))
        return FlyStacks(stacks, len(members))

    def _region_scores(self, X, n_threads=1):
        """Every member's scores on its region of ``X``, (n_members, n_samples, n_classes)."""
        stacks = self._stack()
        if stacks is not None:
            return stacks.proba(X, n_threads)
        columns = self._member_columns()
        return np.stack(
            [
                m.predict_proba(X[:, columns[region]])
                for m, region in zip(self.estimators_, self.member_regions_)
            ]
        ).astype(np.float32, copy=False)

    def _view_columns(self):
        # (n_shifts, n_features): the columns of X that make each query shift's view
        return self._derived_value("views", lambda: np.stack([
            shifted_view_columns(self.image_shape_, shift, self.shift_horizon)
            for shift in self.query_shifts
        ]))

    def _member_scores(self, X, n_threads=1):
        """Scores of every member at every query shift, shift by shift.

        Shape ``(n_shifts * n_members, n_samples, n_classes)``: row
        ``t * n_members + k`` is member ``k`` reading its region of the query
        moved by ``query_shifts[t]`` pixels. The views of all shifts are
        scored as one batch (a row's scores do not depend on the batch);
        ``n_threads`` as :meth:`~skdroso._core.stack.FlyStacks.proba` (the
        same bits).
        """
        if len(self.query_shifts) == 1 and self.query_shifts[0] == 0:
            return self._region_scores(X, n_threads)
        n_shifts, n_samples = len(self.query_shifts), len(X)
        # shift-major rows: view t of query i is row t * n_samples + i
        views = X[:, self._view_columns()].transpose(1, 0, 2).reshape(n_shifts * n_samples, -1)
        scores = self._region_scores(views, n_threads)
        n_members, n_classes = len(scores), scores.shape[2]
        scores = scores.reshape(n_members, n_shifts, n_samples, n_classes).transpose(1, 0, 2, 3)
        return np.ascontiguousarray(scores).reshape(n_shifts * n_members, n_samples, n_classes)

    def _vote_rows(self, X, n_threads=1):
        # the members' scores on up to two threads (FlyStacks.proba), then the
        # compiled multi-candidate vote of each region
        scores = self._member_scores(X, n_threads)
        r, n = self.vote_range_, self.n_candidates
        if self.region_norm is None:
            return candidate_vote(scores, r, n)
        regions = np.tile(self.member_regions_, len(self.query_shifts))
        return standardised_sum(
            [candidate_vote(scores[regions == g], r, n) for g in range(len(self.regions_))],
            self._checked_region_weights(len(self.regions_)),
        )

    def _vote_row_bytes(self):
        n_voters, n_classes = len(self.query_shifts) * len(self.estimators_), len(self.classes_)
        # one more copy of the scores for putting the views' scores in shift
        # order (a copy only for several shifts), one for taking each
        # region's scores out
        copies = (len(self.query_shifts) > 1) + (self.region_norm is not None)
        return candidate_vote_bytes(n_voters, n_classes, self.n_candidates) + (
            copies * 4 * n_voters * n_classes
        )

    def _vote_scale(self):
        if self.region_norm is None:
            return super()._vote_scale() * len(self.query_shifts)
        weights = self._checked_region_weights(len(self.regions_))
        if weights is None:
            return float(len(self.regions_))  # decision_function: the mean standardised vote
        return float(sum(weights))  # the weighted mean
