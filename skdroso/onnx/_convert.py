"""skl2onnx shape calculators and converters of skdroso's estimators, and their registration."""

import numpy as np
from skl2onnx import update_registered_converter
from skl2onnx.common.data_types import (
    DoubleTensorType,
    FloatTensorType,
    Int64TensorType,
    StringTensorType,
)

from .._classifier import DrosoNetClassifier, FlyNetClassifier
from .._ensemble import VotingDrosoEnsemble
from .._region import RegionDrosoEnsemble
from .._utils.images import FULL_SCALES, INTERPOLATIONS
from ..preprocessing import ImagePreprocessor
from ._graph import (
    _BT601,
    GraphBuilder,
    fly_logits,
    patch_normalize,
    resize_matrices,
    single_outputs,
    vote_outputs,
)

CLASSIFIER_OPTIONS = {"zipmap": [True, False, "columns"], "nocl": [False]}


def check_exportable(model):
    """Raise if a fitted skdroso estimator cannot be written as an ONNX graph.

    Parameters
    ----------
    model : estimator
        A DrosoNet, FlyNet, voting ensemble or image preprocessor.

    Raises
    ------
    ValueError
        For settings the graph cannot reproduce (they are named).
    """
    if isinstance(model, RegionDrosoEnsemble):
        raise ValueError(
            "RegionDrosoEnsemble cannot be exported yet: its members see regions of the"
            " image, which the ONNX graph does not slice; export a VotingDrosoEnsemble."
        )
    if isinstance(model, VotingDrosoEnsemble):
        if getattr(model, "n_candidates", 1) != 1:
            raise ValueError(
                f"VotingDrosoEnsemble(n_candidates={model.n_candidates}) cannot be"
                " exported; only the paper's vote (n_candidates=1) has an ONNX graph."
            )
        if model._stack() is None:
            kinds = sorted({type(m).__name__ for m in model.estimators_})
            raise ValueError(
                "Only an ensemble of fly classifiers (DrosoNet or FlyNet) with the same"
                " n_neurons, sampling_ratio, binarize_ratio and quantize can be exported;"
                f" this one has members of type {', '.join(kinds)} or mixed settings."
            )
        _check_classes(model.classes_)
    elif isinstance(model, (DrosoNetClassifier, FlyNetClassifier)):
        _check_classes(model.classes_)
    elif isinstance(model, ImagePreprocessor):
        if not model.grayscale:
            raise ValueError(
                "ImagePreprocessor(grayscale=False) cannot be exported: the graph takes"
                " grey or colour frames and makes grey rows (grayscale=True)."
            )


def _check_classes(classes):
    if classes.dtype.kind not in "iubUSO" or (
        classes.dtype.kind == "O" and not all(isinstance(c, str) for c in classes)
    ):
        raise ValueError(
            f"Place labels of dtype {classes.dtype} cannot be ONNX labels; use integer"
            " labels (frame indices) or strings."
        )


def _classifier_shapes(operator):
    model = operator.raw_operator
    check_exportable(model)
    n = operator.inputs[0].get_first_dimension()
    kind = model.classes_.dtype.kind
    label_type = Int64TensorType if kind in "iub" else StringTensorType
    operator.outputs[0].type = label_type([n])
    operator.outputs[1].type = FloatTensorType([n, len(model.classes_)])


def _float_rows(g, operator):
    X = operator.inputs[0]
    if isinstance(X.type, FloatTensorType):
        return X.full_name
    return g.cast(X.full_name, "FLOAT")


def _convert_fly(scope, operator, container):
    model = operator.raw_operator
    g = GraphBuilder(scope, container, "droso")
    logits = fly_logits(g, _float_rows(g, operator), [model])
    label, proba = (v.full_name for v in operator.outputs)
    single_outputs(g, logits, model.classes_, label, proba)


def _convert_ensemble(scope, operator, container):
    model = operator.raw_operator
    g = GraphBuilder(scope, container, "vote")
    logits = fly_logits(g, _float_rows(g, operator), model.estimators_)
    label, proba = (v.full_name for v in operator.outputs)
    vote_outputs(g, logits, model.classes_, model.vote_range_, label, proba)


def frame_layout(input_type):
    """(height, width, channels) of the frames an image input type describes."""
    shape = list(input_type.shape)
    if len(shape) not in (3, 4) or any(not isinstance(s, int) for s in shape[1:]):
        raise ValueError(
            "An exported ImagePreprocessor takes fixed-size frames: an input of shape"
            f" (n, height, width) or (n, height, width, channels); got {shape}."
        )
    channels = shape[3] if len(shape) == 4 else 1
    if channels not in (1, 3, 4):
        raise ValueError(f"Frames have {channels} channels; expected 1, 3 (colour) or 4.")
    return shape[1], shape[2], channels


def _preprocessor_shapes(operator):
    model = operator.raw_operator
    check_exportable(model)
    frame_layout(operator.inputs[0].type)
    n = operator.inputs[0].get_first_dimension()
    out = DoubleTensorType if np.dtype(model.dtype) == np.float64 else FloatTensorType
    operator.outputs[0].type = out([n, model.n_features_out_])


def _input_scale(input_type):
    name = type(input_type).__name__
    dtypes = {
        "UInt8TensorType": np.uint8,
        "UInt16TensorType": np.uint16,
        "FloatTensorType": np.float32,
        "DoubleTensorType": np.float64,
    }
    if name not in dtypes:
        raise ValueError(
            f"Frames of type {name} cannot be exported; ImagePreprocessor reads uint8,"
            " uint16 or float frames."
        )
    return FULL_SCALES.get(np.dtype(dtypes[name]))


def _convert_preprocessor(scope, operator, container):
    model = operator.raw_operator
    g = GraphBuilder(scope, container, "prep")
    frames = operator.inputs[0]
    height, width, channels = frame_layout(frames.type)
    out_width, out_height = model._output_size()
    scale = _input_scale(frames.type)
    x = g.cast(frames.full_name, "FLOAT")
    if scale is not None:
        x = g.op("Div", x, g.const(np.array(scale, np.float32), "full_scale"))
    if channels > 1:
        weights = np.zeros((channels, 1), np.float32)
        order = _BT601 if model.channel_order == "rgb" else _BT601[::-1]
        weights[:3, 0] = order
        x = g.op("MatMul", x, g.const(weights, "grey"))  # (n, h, w, 1)
    x = g.op("Reshape", x, g.const(np.array([-1, height, width], np.int64), "frame"))
    if (width, height) != (out_width, out_height):
        Ry, RxT = resize_matrices(
            (width, height), (out_width, out_height), INTERPOLATIONS[model.interpolation]
        )
        x = g.op("MatMul", g.op("MatMul", g.const(Ry, "resize_rows"), x),
                 g.const(RxT, "resize_cols"))
    if model.patch_normalization is not None:
        x = patch_normalize(g, g.cast(x, "DOUBLE"), out_height, out_width,
                            model.patch_normalization)
        x = g.cast(x, "FLOAT")
    flat = np.array([-1, out_width * out_height], np.int64)
    if np.dtype(model.dtype) == np.float64:
        x = g.cast(g.op("Reshape", x, g.const(flat, "rows")), "DOUBLE")
        g.op("Identity", x, outputs=[operator.outputs[0].full_name])
    else:
        g.op("Reshape", x, g.const(flat, "rows"), outputs=[operator.outputs[0].full_name])


def _parse_preprocessor(scope, model, inputs, custom_parsers=None):
    # skl2onnx's default parser types a transformer's output like its input,
    # and knows no uint16: the rows are declared float here
    operator = scope.declare_local_operator("SkdrosoImagePreprocessor", model)
    operator.inputs = inputs
    operator.outputs.append(scope.declare_local_variable("rows", FloatTensorType()))
    return operator.outputs


def register():
    """Register skdroso's converters with skl2onnx (done on ``import skdroso.onnx``)."""
    for cls in (DrosoNetClassifier, FlyNetClassifier):
        update_registered_converter(
            cls, f"Skdroso{cls.__name__}", _classifier_shapes, _convert_fly,
            options=CLASSIFIER_OPTIONS,
        )
    update_registered_converter(
        VotingDrosoEnsemble, "SkdrosoVotingDrosoEnsemble", _classifier_shapes,
        _convert_ensemble, options=CLASSIFIER_OPTIONS,
    )
    update_registered_converter(
        ImagePreprocessor, "SkdrosoImagePreprocessor", _preprocessor_shapes,
        _convert_preprocessor, parser=_parse_preprocessor,
    )
