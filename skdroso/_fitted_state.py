"""Consistency of a fitted estimator's state, for models rebuilt from a file.

:func:`skdroso.io.load` builds estimators from the numbers a file holds; a
file with valid checksums can still hold numbers no fit produces (NaN scales,
more active neurons than neurons, weights for another number of neurons). The
checks here compare every fitted attribute a prediction reads with the
parameters and with each other, before the first prediction allocates
anything from them, and name the first that is wrong.
"""

from numbers import Integral, Real

import numpy as np
from sklearn.pipeline import Pipeline

from ._classifier import _SEED_MAX, _BaseFlyClassifier
from ._core.encoding import n_active, n_connections
from ._ensemble import VotingDrosoEnsemble
from ._region import RegionDrosoEnsemble, region_pixels
from ._core.vote import resolve_vote_range
from .preprocessing import ImagePreprocessor
from .sequence import SequenceMatcher

# Nothing in a file grows with the image width or the connections, so they
# are bounded outright: 2**24 pixels per row (a 4096 x 4096 grey image), and
# 2**28 pixel indices in a model's projections (1 GiB of int32, built by the
# first prediction; a 64-member ensemble on 160 x 120 colour images needs
# about 2**26). A file beyond them could make one prediction allocate any amount.
_MAX_FEATURES = 2**24
_MAX_CONNECTIONS = 2**28


class StateError(ValueError):
    """One inconsistency of a fitted state; its message names the attribute."""


def _require(condition, message):
    if not condition:
        raise StateError(message)


def _int(obj, name, low, high=None):
    value = getattr(obj, name)
    _require(
        isinstance(value, Integral) and not isinstance(value, (bool, np.bool_)),
        f"{name} is {value!r:.60}, not an integer",
    )
    _require(
        low <= value and (high is None or value <= high),
        f"{name}={value} is outside [{low}, {high if high is not None else 'inf'}]",
    )
    return int(value)


def _array(obj, name, shape, dtype, *, finite=True):
    value = getattr(obj, name)
    _require(isinstance(value, np.ndarray), f"{name} is not an array")
    _require(
        value.shape == shape,
        f"{name} has shape {value.shape}, but the parameters and the other"
        f" attributes give {shape}",
    )
    _require(value.dtype == dtype, f"{name} has dtype {value.dtype}, not {np.dtype(dtype)}")
    if finite:
        _require(bool(np.isfinite(value).all()), f"{name} holds NaN or infinite values")
    return value


def _check_classes(obj):
    classes = obj.classes_
    _require(
        isinstance(classes, np.ndarray) and classes.ndim == 1,
        "classes_ is not a 1-D array",
    )
    _require(len(classes) >= 2, f"classes_ has {len(classes)} place(s); a fit needs 2")
    _require(
        np.array_equal(np.unique(classes), classes),
        "classes_ is not sorted and unique, as fit makes it",
    )
    return len(classes)


def _check_features(obj):
    n_features = _int(obj, "n_features_in_", 1, _MAX_FEATURES)
    names = getattr(obj, "feature_names_in_", None)
    if names is not None:
        _require(
            isinstance(names, np.ndarray) and names.shape == (n_features,),
            "feature_names_in_ does not hold one name per feature",
        )
    return n_features


def _projection_size(clf):
    """Pixel indices of ``clf``'s projection: ``n_neurons * n_connections_``."""
    return clf.n_neurons * clf.n_connections_


def _check_projection_size(n_indices, what):
    _require(
        n_indices <= _MAX_CONNECTIONS,
        f"{what} would hold {n_indices} pixel indices, more than the"
        f" {_MAX_CONNECTIONS} (1 GiB) skdroso loads",
    )


def _check_fly(clf):
    n_classes = _check_classes(clf)
    n_features = _check_features(clf)
    _int(clf, "projection_seed_", 0, _SEED_MAX - 1)
    expected = n_connections(n_features, clf.sampling_ratio)
    _require(
        _int(clf, "n_connections_", 1) == expected,
        f"n_connections_={clf.n_connections_!r:.30} but sampling_ratio and"
        f" n_features_in_ give {expected}",
    )
    expected = n_active(clf.n_neurons, clf.binarize_ratio)
    _require(
        _int(clf, "n_active_", 1) == expected,
        f"n_active_={clf.n_active_!r:.30} but n_neurons and binarize_ratio give {expected}",
    )
    _check_projection_size(_projection_size(clf), "its projection")
    dtype = np.int8 if clf.quantize else np.float32
    _array(clf, "weights_", (clf.n_neurons, n_classes), dtype)
    if clf.quantize:
        scale = _array(clf, "weight_scale_", (), np.float32)
        _require(float(scale) > 0, f"weight_scale_={float(scale)} is not positive")
    else:
        _require(clf.weight_scale_ is None, "weight_scale_ is set without quantize")
    _array(clf, "intercept_", (n_classes,), np.float32)
    loss = clf.loss_
    _require(
        isinstance(loss, Real) and np.isfinite(loss), f"loss_={loss!r:.30} is not a finite number"
    )
    _int(clf, "n_iter_", 0)


def _check_ensemble(ensemble):
    n_classes = _check_classes(ensemble)
    n_features = _check_features(ensemble)
    members = ensemble.estimators_
    n_members = ensemble._n_members()
    _require(
        isinstance(members, list) and len(members) == n_members,
        f"estimators_ does not hold n_estimators={n_members} members"
        if not isinstance(ensemble, RegionDrosoEnsemble)
        else f"estimators_ does not hold the {n_members} members of the regions",
    )
    widths = _member_widths(ensemble, n_features, n_members)
    for k, member in enumerate(members):
        _require(
            isinstance(member, _BaseFlyClassifier),
            f"member {k} is a {type(member).__name__}, not a fly classifier",
        )
        _require(
            np.array_equal(member.classes_, ensemble.classes_),
            f"member {k} has other classes_ than the ensemble",
        )
        _require(
            member.n_features_in_ == widths[k],
            f"member {k} takes {member.n_features_in_} features, its region {widths[k]}",
        )
    _check_projection_size(sum(map(_projection_size, members)), "the members' projections")
    seeds = ensemble.seeds_
    _require(
        isinstance(seeds, list)
        and len(seeds) == len(members)
        and all(isinstance(s, Integral) and 0 <= s < _SEED_MAX for s in seeds),
        "seeds_ is not one seed per member",
    )
    expected = resolve_vote_range(ensemble.vote_range, n_classes)
    _require(
        _int(ensemble, "vote_range_", 0) == expected,
        f"vote_range_={ensemble.vote_range_!r:.30} but vote_range and the"
        f" {n_classes} places give {expected}",
    )


def _member_widths(ensemble, n_features, n_members):
    """Features each member takes: the whole row, or its region's pixels."""
    if not isinstance(ensemble, RegionDrosoEnsemble):
        return [n_features] * n_members
    shape, boxes = ensemble._layout(n_features)
    _require(ensemble.image_shape_ == shape, f"image_shape_ is not {shape}")
    _array(ensemble, "regions_", boxes.shape, boxes.dtype)
    _require(np.array_equal(ensemble.regions_, boxes), "regions_ are not the regions' boxes")
    regions = ensemble.member_regions_
    _require(
        isinstance(regions, np.ndarray)
        and np.array_equal(regions, np.arange(n_members) % len(boxes)),
        "member_regions_ is not k % n_regions for every member k",
    )
    sizes = [len(region_pixels(box, shape)) for box in boxes]
    return [sizes[r] for r in regions]


def _preprocessor_width(preprocessor):
    """Pixels of the rows ``preprocessor`` writes, bounded: fitted or not (it learns nothing)."""
    width, height = preprocessor._output_size()
    expected = width * height * (1 if preprocessor.grayscale else 3)
    _require(
        expected <= _MAX_FEATURES,
        f"size={preprocessor.size!r:.40} gives rows of {expected} pixels, more than"
        f" the {_MAX_FEATURES} skdroso loads",
    )
    return expected


def _check_preprocessor(preprocessor):
    expected = _preprocessor_width(preprocessor)
    _require(
        _int(preprocessor, "n_features_out_", 1) == expected,
        f"n_features_out_={preprocessor.n_features_out_!r:.30} but size and"
        f" grayscale give {expected}",
    )


def _check_pipeline(pipeline):
    steps = pipeline.steps
    _require(
        len(steps) >= 1
        and all(isinstance(step, tuple) and len(step) == 2 for step in steps)
        and all(isinstance(name, str) for name, _ in steps),
        "steps is not a list of (name, estimator) pairs",
    )
    names = [name for name, _ in steps]
    _require(len(set(names)) == len(names), f"step names {names} repeat")
    *transforms, (_, final) = steps
    for name, step in transforms:
        _require(
            isinstance(step, ImagePreprocessor),
            f"step {name!r} is a {type(step).__name__}; only ImagePreprocessor"
            " steps come before the classifier",
        )
    _require(
        isinstance(final, (_BaseFlyClassifier, VotingDrosoEnsemble)),
        f"the last step is a {type(final).__name__}, not a skdroso classifier",
    )
    for (_, before), (name, after) in zip(steps, steps[1:]):
        width = _preprocessor_width(before)  # ImagePreprocessor, checked above
        takes = getattr(after, "n_features_in_", None)
        _require(
            width is None or takes is None or width == takes,
            f"step {name!r} takes {takes} features but the step before gives {width}",
        )


def _check_sequence(matcher):
    method = matcher.response_method_
    _require(
        method in ("decision_function", "predict_proba"),
        f"response_method_={method!r:.40} is not 'decision_function' or 'predict_proba'",
    )
    _require(
        hasattr(matcher.estimator_, method),
        f"its base model {type(matcher.estimator_).__name__} has no {method}",
    )
    _require(
        np.array_equal(matcher.classes_, matcher.estimator_.classes_),
        "classes_ are not its base model's classes_",
    )


_FITTED_CHECKS = (
    (_BaseFlyClassifier, _check_fly),
    (VotingDrosoEnsemble, _check_ensemble),
    (ImagePreprocessor, _check_preprocessor),
    (SequenceMatcher, _check_sequence),
)


def check_fitted_state(estimator, fitted):
    """Raise :class:`StateError` where ``estimator``'s state is inconsistent.

    Parameters
    ----------
    estimator : estimator
        One of the classes :mod:`skdroso.io` loads, its parameters validated
        and its members (if any) already checked.
    fitted : bool
        Whether the file gave it fitted attributes; an unfitted estimator
        (the template ``estimator`` of an ensemble) has only parameters.
    """
    if isinstance(estimator, Pipeline):
        checks = [_check_pipeline]
    elif fitted:
        checks = [check for cls, check in _FITTED_CHECKS if isinstance(estimator, cls)]
    elif isinstance(estimator, ImagePreprocessor):
        checks = [_preprocessor_width]  # transforms unfitted: its size is bounded all the same
    else:
        checks = []
    for check in checks:
        try:
            check(estimator)
        except StateError:
            raise
        except AttributeError as exc:
            raise StateError(f"it lacks the fitted attribute {exc.name!r}") from None
        except (TypeError, ValueError, OverflowError) as exc:
            # any other surprise of untrusted numbers is an inconsistency too
            raise StateError(f"{type(exc).__name__}: {exc}") from None
