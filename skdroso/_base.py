"""Pieces shared by skdroso's estimators: version stamps, targets, row blocks, growth."""

import os
import sys
import warnings

import numpy as np
import sklearn
from sklearn import get_config
from sklearn.utils.multiclass import type_of_target
from sklearn.utils.validation import _check_sample_weight, check_is_fitted, validate_data

from ._version import __version__
from .exceptions import InconsistentVersionWarning


class VersionedStateMixin:
    """Version stamps in pickles, and the one owner of an estimator's derived state.

    Pickles record the skdroso version and warn when loaded under another.

    Derived state is what can be recomputed from the fitted attributes (the
    stacked inference of the members, a region ensemble's pixel columns): it
    lives in one dict, built on first use by :meth:`_derived_value`, left out
    of pickles and model files, and emptied by :meth:`_reset_derived_state`
    whenever the fitted attributes change (fit, partial_fit, load). Nothing
    else in skdroso touches it.
    """

    def __getstate__(self):
        state = dict(super().__getstate__())  # may be self.__dict__ itself
        state.pop("_derived", None)
        state["_skdroso_version"] = __version__
        return state

    def __setstate__(self, state):
        state = dict(state)
        version = state.pop("_skdroso_version", "pre-0.1")
        if version != __version__:
            warnings.warn(
                InconsistentVersionWarning(type(self).__name__, __version__, version),
                stacklevel=2,
            )
        super().__setstate__(state)
        self._reset_derived_state()

    def _derived_value(self, key, build):
        """The derived value ``key``, built by ``build()`` on first use."""
        derived = self.__dict__.setdefault("_derived", {})
        if key not in derived:
            derived[key] = build()
        return derived[key]

    def _reset_derived_state(self, **known):
        """Forget every derived value, keeping the ``known`` ones just computed."""
        self._derived = dict(known)


_INTERNAL_DIRS = tuple(
    os.path.dirname(module.__file__) + os.sep for module in (sys.modules[__package__], sklearn)
)


def user_stacklevel():
    """The ``stacklevel`` of a warning raised here that points at the user's line.

    Counts the frames from the caller of this function up to the first one
    outside skdroso and scikit-learn (whose ``_fit_context`` wraps every
    fit), however deep the estimators' calls nest (a subclass's ``fit`` calling
    ``super().fit``, a method's helpers).

    Returns
    -------
    stacklevel : int
    """
    level, frame = 1, sys._getframe(1)
    while frame.f_back is not None and frame.f_code.co_filename.startswith(_INTERNAL_DIRS):
        level, frame = level + 1, frame.f_back
    return level


def check_place_targets(y):
    """Validate classification targets without the many-classes warning.

    scikit-learn warns when more than half the samples have a class of their
    own; in place recognition every place is a class with usually one image,
    so that is the normal case, not a mistake.

    Parameters
    ----------
    y : ndarray of shape (n_samples,)

    Returns
    -------
    classes : ndarray of shape (n_classes,)
        Sorted unique labels.
    y_index : ndarray of shape (n_samples,)
        Index of each label in ``classes``.
    """
    y_type = type_of_target(y, input_name="y")
    if y_type not in ("binary", "multiclass"):
        raise ValueError(
            f"Unknown label type: {y_type!r}. y must hold one place label per image"
            " (integers such as frame indices, or strings); continuous or"
            " multi-output targets are not place labels."
        )
    classes, y_index = np.unique(y, return_inverse=True)
    if len(classes) < 2:
        raise ValueError(
            f"y has only one class (place {classes[0]!r}); place recognition needs"
            " at least 2 places to choose from."
        )
    return classes, y_index


def chunk_slices(n_rows, row_bytes, max_rows=None, even=False, multiple_of=1):
    """Slices of at most ``working_memory`` MiB worth of rows (at least one row each).

    The bound is scikit-learn's ``working_memory`` setting (see
    :func:`sklearn.config_context`), so users can cap the temporary memory of a
    prediction with ``sklearn.config_context(working_memory=64)``; ``max_rows``
    caps the rows of a slice further. With ``even``, as many slices as those
    bounds ask for, of sizes that differ by one at most (129 rows of at most
    128: 65 and 64, not 128 and 1), so that threads sharing them finish
    together; ``multiple_of`` (with ``even``) then rounds the count up to a
    multiple of it where it is smaller than the count, rows permitting (300
    rows of at most 128 for two threads: four slices of 75, not three of
    100; for eight threads, three slices still).
    """
    budget = get_config()["working_memory"] * 2**20
    step = max(1, int(budget // max(1, row_bytes)))
    if max_rows is not None:
        step = min(step, max_rows)
    if even and n_rows > 0:
        n_slices = -(-n_rows // step)
        multiple = min(multiple_of, n_slices)  # more threads than slices: one each
        n_slices = min(n_rows, -(-n_slices // multiple) * multiple)
        bounds = [i * n_rows // n_slices for i in range(n_slices + 1)]
        return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]
    # plain slices: gen_batches validates its parameters, 0.1 ms per call
    return [slice(start, min(start + step, n_rows)) for start in range(0, n_rows, step)]


def check_fitted(estimator):
    """``check_is_fitted(estimator)``, without its per-call overhead once fitted.

    For a class without ``__sklearn_is_fitted__``, ``check_is_fitted``
    passes whenever the instance holds an attribute whose name ends in an
    underscore; every skdroso fit sets ``classes_``, so its presence answers
    at once. ``check_is_fitted`` reads the estimator's tags first: 7 us a
    call, 14 us after one frame of the 64-member ensemble has swept the
    caches (the frame's vote takes 0.46 ms). Everything else goes through
    ``check_is_fitted`` and gets its errors.

    Parameters
    ----------
    estimator : estimator instance

    Raises
    ------
    sklearn.exceptions.NotFittedError
        Where ``check_is_fitted`` raises it.
    """
    if "classes_" in vars(estimator) and not hasattr(type(estimator), "__sklearn_is_fitted__"):
        return
    check_is_fitted(estimator)


def validate_rows(estimator, X):
    """``validate_data(estimator, X, dtype=np.float32, reset=False)``, fast for ndarrays.

    A non-empty, finite, two-dimensional float32 :class:`numpy.ndarray` of the
    fitted width, for an estimator fitted without feature names, is exactly
    what ``validate_data`` would return unchanged; such input (a robot's
    frames) skips its per-call overhead, about 0.1 ms, which is a third of
    DrosoNet's prediction time. Everything else goes through ``validate_data``
    and gets its conversions, checks and messages.
    """
    if (
        type(X) is np.ndarray
        and X.dtype == np.float32
        and X.ndim == 2
        and X.shape[0] > 0
        and X.shape[1] == estimator.n_features_in_
        and not hasattr(estimator, "feature_names_in_")
        and np.isfinite(X).all()
    ):
        return X
    return validate_data(estimator, X, dtype=np.float32, reset=False)


def check_first_classes(classes, y):
    """Check ``classes=`` of a first ``partial_fit`` call: the labels of ``y``, if given.

    scikit-learn's convention lets the first call name every class of all
    calls to come. A place is a column trained on its reference images, so
    here ``classes`` may only repeat the places of ``y``; places without
    images are added by later calls, when their images exist.
    """
    if classes is None:
        return
    listed, labels = np.unique(np.asarray(classes)), np.unique(np.asarray(y))
    if len(listed) != np.size(classes) or not np.array_equal(listed, labels):
        missing = np.setdiff1d(listed, labels)
        raise ValueError(
            f"classes={_preview(np.asarray(classes))} does not list exactly the places of y"
            + (f" (no image in y for {_preview(missing)})" if len(missing) else "")
            + ". A place needs reference images to be learned: leave classes=None"
            " (the places are the labels of y) and add further places with later"
            " partial_fit calls once you have their images."
        )


def validate_growth(estimator, X, y, classes, sample_weight):
    """Validate a ``partial_fit`` call of a fitted model (see :func:`check_new_places`).

    Returns
    -------
    X : ndarray of shape (n_samples, n_features), float32
    grown : ndarray
        The known places followed by the new ones.
    y_index : ndarray of shape (n_samples,)
        Each row's place in ``grown``.
    sample_weight : ndarray of shape (n_samples,), float32
    """
    check_is_fitted(estimator)
    X, y = validate_data(estimator, X, y, dtype=np.float32, reset=False)
    sample_weight = _check_sample_weight(
        sample_weight, X, dtype=np.float32, ensure_non_negative=True
    )
    grown, y_index = check_new_places(estimator.classes_, y, classes)
    return X, grown, y_index, sample_weight


def check_new_places(classes, y, classes_arg=None):
    """Labels of a growth step: which rows are new places, appended after ``classes``.

    Place order is route order (the vote's windows follow ``classes``), so
    new places must sort after every known one; rows of known places are
    allowed. A call without new places warns (the model stays as it is) and
    returns ``grown`` equal to ``classes``.

    Parameters
    ----------
    classes : ndarray of shape (n_classes,)
        The fitted model's sorted places.
    y : ndarray of shape (n_samples,)
        Places of the new rows, validated.
    classes_arg : array-like or None
        The ``classes=`` argument of ``partial_fit``: if given, the places
        of the grown model.

    Returns
    -------
    grown : ndarray of shape (n_classes + n_new,)
        ``classes`` followed by the new places, sorted.
    y_index : ndarray of shape (n_samples,), dtype intp
        Index of each row's place in ``grown``: below ``len(classes)`` for
        known places.
    """
    y_type = type_of_target(y, input_name="y")
    if y_type not in ("binary", "multiclass"):
        raise ValueError(
            f"Unknown label type: {y_type!r}. y must hold one place label per image."
        )
    labels = np.unique(y)
    numeric = labels.dtype.kind in "biuf"
    if numeric != (classes.dtype.kind in "biuf"):
        raise ValueError(
            f"y holds {'numeric' if numeric else 'string'} labels but the model's"
            f" places are {'string' if numeric else 'numeric'} ({_preview(classes)});"
            " label the new places like the known ones."
        )
    new = labels[~np.isin(labels, classes)]
    if numeric:
        as_classes = new.astype(classes.dtype)
        if not np.array_equal(as_classes, new):
            raise ValueError(
                f"the new places {_preview(new)} are not of the model's label type"
                f" {classes.dtype}: label them like the known ones."
            )
        new = as_classes
    if len(new) == 0:
        warnings.warn(
            "every label in y is already a place of the model, so partial_fit left"
            " it unchanged: it adds new places and keeps the known ones as they are"
            " (their images only teach new places not to fire on them). Give"
            f" images of new places (labels after the last place {_label(classes[-1])}),"
            " or call fit on all images to retrain the map.",
            UserWarning,
            stacklevel=user_stacklevel(),
        )
    elif new[0] <= classes[-1]:
        if new[0] > classes[0]:
            where = f"after known place {_label(classes[np.searchsorted(classes, new[0]) - 1])}"
        else:
            where = "before the first known place"
        raise ValueError(
            f"the new place {_label(new[0])} would sort {where}, inside the map"
            f" ({_label(classes[0])} .. {_label(classes[-1])}); places are in route"
            " order and new places are appended after the last one. Label them"
            f" after {_label(classes[-1])} (for example, continue the frame"
            " indices), or fit the whole route again."
        )
    grown = np.concatenate([classes, new])
    if classes_arg is not None and not np.array_equal(np.asarray(classes_arg), grown):
        raise ValueError(
            f"classes={_preview(np.asarray(classes_arg))} differs from the places of"
            f" the grown model, the known places followed by those of y"
            f" ({_preview(grown)}); leave classes=None after the first call."
        )
    return grown, np.searchsorted(grown, y)


def _label(value):
    return repr(value.item() if isinstance(value, np.generic) else value)


def _preview(values, n=6):
    values = list(np.asarray(values).ravel())
    shown = ", ".join(_label(v) for v in values[:n])
    return f"[{shown}{', ...' if len(values) > n else ''}]"
