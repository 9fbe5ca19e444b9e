"""DrosoNet and FlyNet: a fly encoding followed by a softmax layer."""

from numbers import Integral, Real

import numpy as np
from scipy.special import expit
from sklearn.base import BaseEstimator, ClassifierMixin, _fit_context
from sklearn.utils import check_random_state
from sklearn.utils._param_validation import Interval
from sklearn.utils.validation import (
    _check_sample_weight,
    validate_data,
)

from ._base import (
    VersionedStateMixin,
    check_fitted,
    check_first_classes,
    check_place_targets,
    chunk_slices,
    validate_growth,
    validate_rows,
)
from ._core.blas import one_blas_thread
from ._core.encoding import (
    binarize_top,
    fly_encode,
    fly_projection_indices,
    n_active,
    n_connections,
)
from ._core.kernels import Projection
from ._core.quantize import dequantize_int8, extend_int8, quantize_int8
from ._core.softmax import softmax
from ._core.stack import FlyStack
from ._core.training import (
    log_normaliser,
    match_logit_scale,
    train_softmax_layer,
    unit_mean_weights,
)
from ._utils.docstrings import fill_doc

_SEED_MAX = np.iinfo(np.int32).max


class _BaseFlyClassifier(VersionedStateMixin, ClassifierMixin, BaseEstimator):
    """Shared machinery of DrosoNet and FlyNet; the subclasses set defaults only."""

    _parameter_constraints = {
        "n_neurons": [Interval(Integral, 1, None, closed="left")],
        "sampling_ratio": [Interval(Real, 0, 1, closed="right")],
        "binarize_ratio": [Interval(Real, 0, 1, closed="neither")],
        "quantize": ["boolean"],
        "learning_rate": [Interval(Real, 0, None, closed="neither")],
        "max_iter": [Interval(Integral, 1, None, closed="left")],
        "batch_size": [Interval(Integral, 1, None, closed="left"), None],
        "softmax_rows": [Interval(Integral, 1, None, closed="left")],
        "alpha": [Interval(Real, 0, None, closed="left")],
        "random_state": ["random_state"],
    }

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        # The code of a row is invariant to shifting and scaling the row, so
        # rows with 2 features (scikit-learn's score check) carry one bit.
        tags.classifier_tags.poor_score = True
        return tags

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y, sample_weight=None):
        """Fit the classifier: draw the projection, encode ``X``, train the layer.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            One flattened image per row (for example 2048 pixels of a 64x32
            image). Must be finite.
        y : array-like of shape (n_samples,)
            Place of each image. Any labels; ``np.unique(y)`` orders ``classes_``.
            One image per place is the normal case.
        sample_weight : array-like of shape (n_samples,), default=None
            Non-negative weight of each image in the cross-entropy. Only the
            ratios matter: the weights are normalised to mean 1, so scaling
            them all changes nothing.

        Returns
        -------
        self : object
            Fitted classifier.
        """
        X, y = validate_data(self, X, y, dtype=np.float32)
        sample_weight = _check_sample_weight(
            sample_weight, X, dtype=np.float32, ensure_non_negative=True
        )
        classes, y_index = check_place_targets(y)
        if np.count_nonzero(np.bincount(y_index, weights=sample_weight)) < 2:
            raise ValueError(
                "Only one class has a positive sample_weight; the classifier needs"
                " at least 2 places with positive weight."
            )
        rng = check_random_state(self.random_state)
        seed = int(rng.randint(_SEED_MAX))
        n_features = X.shape[1]
        k = n_active(self.n_neurons, self.binarize_ratio)
        indices = fly_projection_indices(
            n_features, self.n_neurons, self.sampling_ratio, seed
        )
        codes = fly_encode(X, Projection([indices], n_features), k)
        W, b, loss_curve = self._train_layer(codes, y_index, len(classes), sample_weight, rng)
        self._check_training(W, b, loss_curve)
        self.classes_ = classes
        self.projection_seed_ = seed
        self.n_connections_ = n_connections(n_features, self.sampling_ratio)
        self.n_active_ = k
        if self.quantize:
            self.weights_, self.weight_scale_ = quantize_int8(W)
        else:
            self.weights_, self.weight_scale_ = W, None
        self.intercept_ = b
        self.loss_ = loss_curve[-1]
        self.n_iter_ = len(loss_curve)
        # the projection's indices are at hand: the stack need not draw them again
        self._reset_derived_state(indices=indices)
        return self

    @_fit_context(prefer_skip_nested_validation=True)
    def partial_fit(self, X, y, classes=None, sample_weight=None):
        """Grow the map: add the places of ``y`` that are new, keep the known ones.

        On an unfitted classifier this is :meth:`fit`. On a fitted one, the
        labels of ``y`` not in ``classes_`` are new places, appended after the
        known ones: each gets a new column of the softmax layer, trained with
        the projection and the known columns frozen, against every known
        column's logits (the rows' softmax normaliser includes all places,
        old and new), so that the new scores are comparable with the old.
        The cost is that of training the new columns, about ``n_samples *
        n_new_places * n_neurons`` per epoch, not a refit of the whole map.
        Rows of known places are not learned again: they are negatives that
        teach the new columns not to fire on those places. The new columns'
        logits are then mapped, by one positive factor and one shift, onto
        the known columns' scale and level, so that the softmax and a vote
        read their confidence as the known places'. With int8
        weights, the layer keeps its scale where the new weights fit it, else
        all weights move to the larger scale (see the "Growing a map" page of
        the user guide).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Flattened images, as many pixels as in :meth:`fit`.
        y : array-like of shape (n_samples,)
            Place of each image. New places must sort after every known place
            (place order is route order: continue the frame indices). A call
            without new places leaves the model unchanged, with a warning.
        classes : array-like of shape (n_classes,), default=None
            Not required. On the first call it may list the places of ``y``
            (scikit-learn's convention), nothing more, since a place needs
            images; on later calls, if given, it must be the places of the
            grown model.
        sample_weight : array-like of shape (n_samples,), default=None
            Non-negative weight of each image; every new place needs a
            positive one.

        Returns
        -------
        self : object
            The grown classifier.

        Examples
        --------
        >>> import numpy as np
        >>> from skdroso import DrosoNetClassifier
        >>> rng = np.random.RandomState(0)
        >>> X = rng.rand(30, 256)
        >>> clf = DrosoNetClassifier(random_state=0).fit(X[:20], np.arange(20))
        >>> clf = clf.partial_fit(X[20:], np.arange(20, 30))
        >>> clf.classes_[-3:], clf.weights_.shape
        (array([27, 28, 29]), (192, 30))
        >>> clf.predict(X[18:23] + 0.01 * rng.rand(5, 256))
        array([18, 19, 20, 21, 22])
        """
        if not hasattr(self, "classes_"):
            check_first_classes(classes, y)
            return self.fit(X, y, sample_weight=sample_weight)
        X, grown, y_index, sample_weight = validate_growth(self, X, y, classes, sample_weight)
        if len(grown) == len(self.classes_):
            return self  # no new place: nothing to learn (check_new_places warned)
        state = self._grown_state(X, y_index, len(grown), sample_weight)
        self._set_grown_state(grown, state)
        return self

    def _grown_state(self, X, y_index, n_classes, sample_weight):
        """The fitted attributes after growing to ``n_classes`` places; ``self`` is unchanged.

        ``X`` is validated; ``y_index`` is each row's place in the grown
        ``classes_`` (see :func:`skdroso._base.check_new_places`).
        """
        # small products: one BLAS thread, as in the trainer (see skdroso._core.blas)
        with one_blas_thread():
            return self._grown_state_unlimited(X, y_index, n_classes, sample_weight)

    def _grown_state_unlimited(self, X, y_index, n_classes, sample_weight):
        n_old = len(self.classes_)
        n_new = n_classes - n_old
        known = y_index < n_old
        positive = np.bincount(
            y_index[~known] - n_old, weights=sample_weight[~known], minlength=n_new
        )
        if not positive.all():
            raise ValueError(
                f"{np.count_nonzero(positive == 0)} new place(s) have no image with a"
                " positive sample_weight; every new place needs one to be learned."
            )
        if self.weight_scale_ is None:
            W_old = self.weights_
        else:
            W_old = dequantize_int8(self.weights_, self.weight_scale_)
        # Known places as negatives, without their images: a known place
        # stands in by its prototype code, the top n_active_ neurons of its
        # column (training raises exactly the weights of a place's code: on
        # Nordland the prototypes share 99.6% of their ones with the reference
        # codes). The n_new prototypes most like the new codes are the ones a
        # new column could fire on; the others' softmax mass stays on their
        # own place (on Nordland, 1 to all 500 of them gave the same recall).
        new_codes = self._stack().codes(X)[0]
        prototypes = binarize_top(W_old.T, self.n_active_).astype(np.float32)
        likeness = (new_codes[~known].astype(np.float32) @ prototypes.T).max(axis=0)
        hardest = np.sort(np.argsort(-likeness, kind="stable")[:n_new])
        codes = np.concatenate([new_codes, prototypes[hardest]]).astype(np.float32)
        y_rows = np.where(known, -1, y_index - n_old)
        y_rows = np.concatenate([y_rows, np.full(len(hardest), -1, dtype=y_rows.dtype)])
        # the user's weights at mean 1 first, so that their scale does not
        # shift the balance against the prototypes' weights of 1
        row_weight = np.concatenate(
            [unit_mean_weights(sample_weight), np.ones(len(hardest), dtype=np.float32)]
        )
        # one stream per growth step, set by the projection seed (so by
        # random_state) and the map's size
        rng = np.random.RandomState([self.projection_seed_, n_old])
        # The known places' share of each row's softmax normaliser. On the
        # rows of known places (the prototypes, and images of known places in
        # X) it is their true one (estimated at linear cost, the own place
        # exact): the new columns must not beat a place on its own images.
        # The known columns never learned to reject the new places' images,
        # so on those rows each counts at the logit it has on images of other
        # places, about 0 (0.04 on Nordland winter), as in a fit of the whole
        # map. Their true logits there are too high where a known place looks
        # like a new one; new columns trained to beat them grew larger than
        # the known ones and took the known places' queries (see "Growing a
        # map" in the user guide).
        fixed = np.full(len(codes), np.log(n_old), dtype=np.float32)
        own_rows = np.flatnonzero(y_rows < 0)
        own_places = np.concatenate([y_index[known], hardest])
        fixed[own_rows] = log_normaliser(
            codes[own_rows], own_places, W_old, self.intercept_, rng
        )
        W, b, loss_curve = self._train_layer(codes, y_rows, n_new, row_weight, rng, fixed)
        self._check_training(W, b, loss_curve)
        # one temperature and one zero across the map: trained in another
        # problem than the known columns, the new ones came out at another
        # logit scale and level (on Nordland, one step of 500 places: new
        # intercepts 0.16 higher, own logits 5% larger), which the softmax and
        # the vote read as confidence (see "Growing a map" in the user guide)
        W, b = match_logit_scale(W, b, W_old, self.intercept_, self.n_active_)
        if self.weight_scale_ is None:
            weights, scale = np.concatenate([self.weights_, W], axis=1), None
        else:
            weights, scale = extend_int8(self.weights_, self.weight_scale_, W)
        return {
            "weights_": weights,
            "weight_scale_": scale,
            "intercept_": np.concatenate([self.intercept_, b]),
            "loss_": loss_curve[-1],
            "n_iter_": len(loss_curve),
        }

    def _train_layer(self, codes, y_index, n_classes, sample_weight, rng, fixed_mass=None):
        return train_softmax_layer(
            codes,
            y_index,
            n_classes,
            sample_weight=sample_weight,
            learning_rate=self.learning_rate,
            max_iter=self.max_iter,
            batch_size=self.batch_size,
            softmax_rows=self.softmax_rows,
            alpha=self.alpha,
            rng=rng,
            fixed_mass=fixed_mass,
        )

    def _set_grown_state(self, classes, state):
        self.classes_ = classes
        for name, value in state.items():
            setattr(self, name, value)
        self._reset_derived_state()

    def _check_training(self, W, b, loss_curve):
        """Refuse a diverged fit before any fitted attribute is set (as MLPClassifier)."""
        if not (np.isfinite(W).all() and np.isfinite(b).all() and np.isfinite(loss_curve[-1])):
            raise ValueError(
                "The training diverged: the softmax layer's weights or loss are NaN"
                f" or infinite (learning_rate={self.learning_rate!r},"
                f" alpha={self.alpha!r}). Lower learning_rate (the defaults are"
                " 0.01 for DrosoNet, 0.001 for FlyNet) or alpha; with pixel"
                " values in [0, 1] the defaults do not diverge."
            )

    def _stack(self):
        return self._derived_value("stack", self._build_stack)

    def _build_stack(self):
        # the projection fit drew, while at hand (an ensemble drops it unused:
        # it stacks its members itself); drawn again from the seed otherwise
        indices = self._derived.pop("indices", None)
        return FlyStack.from_classifiers([self], None if indices is None else [indices])

    def _validated(self, X):
        check_fitted(self)
        return validate_rows(self, X)

    def _logits(self, X):
        stack = self._stack()
        n_classes = len(self.classes_)
        logits = np.empty((len(X), n_classes), dtype=np.float32)
        for rows in chunk_slices(len(X), row_bytes=8 * n_classes):
            logits[rows] = stack.logits(X[rows])[0]
        return logits

    def encode(self, X):
        """Binary fly codes of ``X``, the input of the softmax layer.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Flattened images.

        Returns
        -------
        codes : ndarray of shape (n_samples, n_neurons), dtype bool
            Exactly ``n_active_`` ones per row.
        """
        return self._stack().codes(self._validated(X))[0]

    def decision_function(self, X):
        """Logits of the softmax layer (quantised weights when ``quantize=True``).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Flattened images.

        Returns
        -------
        scores : ndarray of shape (n_samples, n_classes) or (n_samples,)
            One column per place, in the order of ``classes_``; with two
            classes, the 1-D difference of the second logit and the first.
        """
        logits = self._logits(self._validated(X))
        if logits.shape[1] == 2:
            return logits[:, 1] - logits[:, 0]
        return logits

    def predict_proba(self, X):
        """Softmax of the logits: the score of each place.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Flattened images.

        Returns
        -------
        proba : ndarray of shape (n_samples, n_classes)
            Rows sum to 1; columns in the order of ``classes_``.
        """
        logits = self._logits(self._validated(X))
        if logits.shape[1] == 2:
            p = expit(logits[:, 1] - logits[:, 0])
            return np.column_stack([1 - p, p])
        return softmax(logits, copy=False)

    def predict(self, X):
        """Place of each image: the class of the highest logit.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Flattened images.

        Returns
        -------
        y_pred : ndarray of shape (n_samples,)
            Predicted places, taken from ``classes_``.
        """
        logits = self._logits(self._validated(X))
        return self.classes_[np.argmax(logits, axis=1)]


# The entries DrosoNet and FlyNet share, written once; each class's docstring
# names them in place and its signature gives the defaults (skdroso._utils.docstrings).
_fly_doc = fill_doc.extend(
    n_neurons="""\
        n_neurons : int, default={default}
            Number of fly neurons (columns of the projection ``H``).""",
    sampling_ratio="""\
        sampling_ratio : float, default={default}
            Fraction of the pixels each neuron sums: every neuron connects to
            exactly ``max(1, round(sampling_ratio * n_features))`` distinct pixels.""",
    binarize_ratio="""\
        binarize_ratio : float, default={default}
            Fraction of the neurons set to 1 in each code (the highest
            activations; ties go to the lower neuron index).""",
    quantize="""\
        quantize : bool, default={default}
            Quantise the weights to int8 after training (symmetric, one float32
            scale for the layer); predictions then use the quantised weights.""",
    learning_rate="""\
        learning_rate : float, default={default}
            Step size of the Adam optimiser.""",
    max_iter="""\
        max_iter : int, default={default}
            Number of training epochs.""",
    batch_size="""\
        batch_size : int or None, default={default}
            Images per Adam step; ``None`` takes one full-batch step per epoch.""",
    softmax_rows="""\
        softmax_rows : int, default={default}
            For full-batch steps: with at most this many training images the
            gradient is exact; with more, its softmax part is estimated at each
            step (its target part stays exact): every image's own-place term
            from a sampled normaliser, the other places' terms from one block of
            at most this many images, the blocks cycling so that each image is
            used once per pass. A step costs about ``(softmax_rows + 256) *
            n_places * n_neurons``, so training time grows linearly, not
            quadratically, with the number of places (see the "Scaling" page).
            Set it to at least the number of images for the exact, quadratic
            gradient. Ignored when ``batch_size`` is set.""",
    alpha="""\
        alpha : float, default={default}
            L2 penalty on the weights.""",
    fly_attributes="""\
        projection_seed_ : int
            Seed from which the projection ``H`` is rebuilt (it is not stored).

        n_connections_ : int
            Pixels summed by each neuron.

        n_active_ : int
            Ones in each code.

        weights_ : ndarray of shape (n_neurons, n_classes)
            Weights of the softmax layer: int8 when ``quantize=True``, else float32.

        weight_scale_ : float32 ndarray of shape () or None
            Scale of the int8 weights (``weights_ * weight_scale_`` are the float
            weights); ``None`` without quantisation.

        intercept_ : ndarray of shape (n_classes,)
            Float32 bias of the softmax layer.

        loss_ : float
            Mean cross-entropy of the last training epoch (before quantisation,
            without the L2 penalty), weighted by ``sample_weight`` normalised to
            mean 1: the same for any positive scale of the weights. After
            :meth:`partial_fit`, that of the new places' training.

        n_iter_ : int
            Number of epochs run by the last :meth:`fit` or :meth:`partial_fit`.""",
)


@_fly_doc
class DrosoNetClassifier(_BaseFlyClassifier):
    """DrosoNet: fly encoding and an int8 softmax layer (Arcanjo et al., 2022).

    Each image row is projected by a sparse binary matrix (every neuron sums a
    fixed number of random pixels), the top half of the activations become a
    binary code, and a fully connected softmax layer trained by Adam maps the
    code to a place. After training, the weights are quantised to int8.

    Parameters
    ----------
    {n_neurons}

    {sampling_ratio}

    {binarize_ratio}

    {quantize}

    {learning_rate}

    {max_iter}

    {batch_size}

    {softmax_rows}

    {alpha}

    {random_state}

    Attributes
    ----------
    {classes_}

    {n_features_in_}

    {feature_names_in_}

    {fly_attributes}

    See Also
    --------
    FlyNetClassifier : The FlyNet baseline, the same machinery with 64 neurons.
    VotingDrosoEnsemble : Many DrosoNets combined by the range vote.

    Notes
    -----
    The projection is rebuilt from ``projection_seed_`` with integer-only
    arithmetic, so it is the same on every machine and numpy version, and it
    takes no room in a model file: a 1000-place model is about 200 KB, nearly
    all of it the int8 weights. Codes are invariant to adding a constant to
    every pixel of an image, or to multiplying them by a positive constant.

    References
    ----------
    {paper_reference}

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso import DrosoNetClassifier
    >>> rng = np.random.RandomState(0)
    >>> X = rng.rand(20, 256)
    >>> y = np.arange(20)
    >>> clf = DrosoNetClassifier(random_state=0).fit(X, y)
    >>> clf.predict(X[:5] + 0.01 * rng.rand(5, 256))
    array([0, 1, 2, 3, 4])
    >>> clf.weights_.dtype, clf.weights_.shape
    (dtype('int8'), (192, 20))
    """

    def __init__(
        self,
        n_neurons=192,
        sampling_ratio=0.1,
        binarize_ratio=0.5,
        quantize=True,
        learning_rate=0.01,
        max_iter=30,
        batch_size=None,
        softmax_rows=1024,
        alpha=0.0,
        random_state=None,
    ):
        self.n_neurons = n_neurons
        self.sampling_ratio = sampling_ratio
        self.binarize_ratio = binarize_ratio
        self.quantize = quantize
        self.learning_rate = learning_rate
        self.max_iter = max_iter
        self.batch_size = batch_size
        self.softmax_rows = softmax_rows
        self.alpha = alpha
        self.random_state = random_state


@_fly_doc
class FlyNetClassifier(_BaseFlyClassifier):
    """FlyNet baseline (Chancan et al., 2020): 64 fly neurons and a float layer.

    The same machinery as :class:`DrosoNetClassifier` with FlyNet's settings:
    64 neurons, 10% connections, 50% winner-take-all, and a float32 fully
    connected layer trained with Adam at learning rate 1e-3 for 200 full-batch
    epochs, as in the FlyNet reference code.

    Parameters
    ----------
    {n_neurons}

    {sampling_ratio}

    {binarize_ratio}

    {quantize}

    {learning_rate}

    {max_iter}

    {batch_size}

    {softmax_rows}

    {alpha}

    {random_state}

    Attributes
    ----------
    {classes_}

    {n_features_in_}

    {feature_names_in_}

    {fly_attributes}

    See Also
    --------
    DrosoNetClassifier : 192 neurons and an int8 layer.

    References
    ----------
    .. [1] M. Chancan, L. Hernandez-Nunez, A. Narendra, A. B. Barron and
       M. Milford, "A Hybrid Compact Neural Architecture for Visual Place
       Recognition", IEEE Robotics and Automation Letters, 2020.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso import FlyNetClassifier
    >>> rng = np.random.RandomState(0)
    >>> X = rng.rand(20, 256)
    >>> clf = FlyNetClassifier(random_state=0).fit(X, np.arange(20))
    >>> clf.weights_.dtype, clf.weights_.shape
    (dtype('float32'), (64, 20))
    """

    def __init__(
        self,
        n_neurons=64,
        sampling_ratio=0.1,
        binarize_ratio=0.5,
        quantize=False,
        learning_rate=0.001,
        max_iter=200,
        batch_size=None,
        softmax_rows=1024,
        alpha=0.0,
        random_state=None,
    ):
        self.n_neurons = n_neurons
        self.sampling_ratio = sampling_ratio
        self.binarize_ratio = binarize_ratio
        self.quantize = quantize
        self.learning_rate = learning_rate
        self.max_iter = max_iter
        self.batch_size = batch_size
        self.softmax_rows = softmax_rows
        self.alpha = alpha
        self.random_state = random_state
