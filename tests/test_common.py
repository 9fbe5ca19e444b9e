"""scikit-learn's estimator checks on every skdroso estimator.

Every expected failure is named here with its reason: it is a debt written
down, never a hidden skip. The expected failures are strict (``xfail_strict``
in pyproject.toml): a check that starts passing fails the run, so that its
entry is removed.
"""

import warnings

import pytest
from sklearn.utils import estimator_checks
from sklearn.utils.estimator_checks import check_estimator, parametrize_with_checks

from skdroso import (
    DrosoNetClassifier,
    FlyNetClassifier,
    RegionDrosoEnsemble,
    VotingDrosoEnsemble,
)
from skdroso.preprocessing import ImagePreprocessor
from skdroso.sequence import SequenceMatcher

_STOCHASTIC_WEIGHTS = (
    "the softmax layer is trained by Adam over shuffled mini-batches, so a weight"
    " of 2 and a repeated sample take different optimisation paths (scikit-learn"
    " lists the same expected failure for SGDClassifier)"
)

# Small settings keep the checks fast; they change no behaviour under test.
ESTIMATORS = [
    DrosoNetClassifier(n_neurons=32, max_iter=10),
    FlyNetClassifier(max_iter=50),
    VotingDrosoEnsemble(n_estimators=3),
    VotingDrosoEnsemble(n_estimators=3, n_candidates=3),
    # the checks' data have 1 to 20 columns, not 32 x 64 images: image_shape=None
    # takes each row as a one-pixel-high image, cut here into a whole and halves
    RegionDrosoEnsemble(
        regions=((1, 1), (1, 2)), image_shape=None, n_estimators_per_region=2, n_candidates=2
    ),
    # the checks seed only a top-level random_state: the base model carries its own
    SequenceMatcher(DrosoNetClassifier(n_neurons=32, max_iter=10, random_state=0),
                    sequence_length=3),
]

_ROW_ORDER = (
    "the rows are consecutive frames of one traversal, and a place's score sums"
    " the scores of the frames before it: reordering the rows, or predicting a"
    " subset of them, changes the sequence and so the result (by design; a batch"
    " shorter than sequence_length is refused, stream() places single frames)"
)

_IMAGES_NOT_ROWS = (
    "it takes images (lists of arrays or paths, 3-D or 4-D stacks) and refuses 2-D"
    " arrays as ambiguous (one image, or rows already flattened), so its input tags"
    " say two_d_array=False and check_estimator, whose data are 2-D rows, runs none"
    " of the checks that need data (SkipTestWarning). The checks that need none run"
    " on it in test_image_preprocessor_checks_without_data; tests/test_preprocessing.py"
    " tests fit, transform and the feature names on images"
)
# The key of an entry that is not one check: every check that feeds data.
_CHECKS_WITH_DATA = "every check that needs data"

PER_ESTIMATOR_XFAIL_CHECKS = {
    "ImagePreprocessor": {_CHECKS_WITH_DATA: _IMAGES_NOT_ROWS},
    "DrosoNetClassifier": {
        "check_sample_weight_equivalence_on_dense_data": _STOCHASTIC_WEIGHTS,
    },
    "FlyNetClassifier": {
        "check_sample_weight_equivalence_on_dense_data": _STOCHASTIC_WEIGHTS,
    },
    "VotingDrosoEnsemble": {
        "check_sample_weight_equivalence_on_dense_data": (
            "the members are stochastic DrosoNets: " + _STOCHASTIC_WEIGHTS
        ),
    },
    "RegionDrosoEnsemble": {
        "check_sample_weight_equivalence_on_dense_data": (
            "the members are stochastic DrosoNets: " + _STOCHASTIC_WEIGHTS
        ),
    },
    "SequenceMatcher": {
        "check_methods_sample_order_invariance": _ROW_ORDER,
        "check_methods_subset_invariance": _ROW_ORDER,
    },
}


def _expected_failed_checks(estimator):
    return PER_ESTIMATOR_XFAIL_CHECKS.get(type(estimator).__name__, {})


# scikit-learn's API checks that take no data: they hold for any estimator.
_CHECKS_WITHOUT_DATA = [
    "check_estimator_cloneable",
    "check_estimator_repr",
    "check_no_attributes_set_in_init",
    "check_parameters_default_constructible",
    "check_get_params_invariance",
    "check_set_params",
    "check_estimator_tags_renamed",
    "check_valid_tag_types",
    "check_mixin_order",
    "check_do_not_raise_errors_in_init_or_set_params",
]


def test_check_estimator_feeds_image_preprocessor_nothing_but_the_clone_check():
    """The entry of the table holds: scikit-learn runs no check with data on it."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        results = check_estimator(ImagePreprocessor(), on_fail=None)
    assert [r["check_name"] for r in results] == ["check_estimator_cloneable"]
    assert any("Can't test estimator ImagePreprocessor" in str(w.message) for w in caught)
    assert _CHECKS_WITH_DATA in _expected_failed_checks(ImagePreprocessor())


@pytest.mark.parametrize("check_name", _CHECKS_WITHOUT_DATA)
@pytest.mark.parametrize("estimator", [
    ImagePreprocessor(),
    ImagePreprocessor(size=(32, 16), grayscale=False, patch_normalization=None),
], ids=["default", "colour"])
def test_image_preprocessor_checks_without_data(estimator, check_name):
    getattr(estimator_checks, check_name)(type(estimator).__name__, estimator)


@parametrize_with_checks(ESTIMATORS, expected_failed_checks=_expected_failed_checks)
def test_sklearn_compatible_estimator(estimator, check):
    check(estimator)


def test_default_estimators_pass_check_estimator():
    """The defaults themselves, not only the small settings, pass the checks."""
    from sklearn.utils.estimator_checks import check_estimator

    for estimator in (
        DrosoNetClassifier(),
        FlyNetClassifier(),
        VotingDrosoEnsemble(n_estimators=3),
        # its default image_shape (32, 64) fits only 2048-pixel rows; the other
        # defaults (regions, candidates) are checked on one-row images
        RegionDrosoEnsemble(image_shape=None, n_estimators_per_region=2),
        SequenceMatcher(VotingDrosoEnsemble(n_estimators=3, random_state=0)),
    ):
        check_estimator(
            estimator, expected_failed_checks=_expected_failed_checks(estimator)
        )
