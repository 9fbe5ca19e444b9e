"""Export fitted models to ONNX, to run them without Python (onnxruntime, C++ robots).

Importing this module registers skdroso's converters with ``skl2onnx``, so
that ``skl2onnx.to_onnx`` (and ``convert_sklearn``) also converts pipelines
that contain skdroso's estimators. It needs the optional ``onnx`` extra::

    pip install 'skdroso[onnx]'      # onnx and skl2onnx; add onnxruntime to run

See the "On the robot" page of the documentation for the graphs, their
parity with skdroso, and what cannot be exported.
"""

import numbers

import numpy as np

try:
    import skl2onnx
    from skl2onnx.common.data_types import guess_data_type
except ImportError:  # pragma: no cover - the message is the point
    raise ImportError(
        "skdroso.onnx needs the 'onnx' extra: pip install 'skdroso[onnx]'"
        " (onnx and skl2onnx; onnxruntime runs the exported models)."
    ) from None
from onnx import helper as onnx_helper
from sklearn.base import is_classifier
from sklearn.pipeline import Pipeline
from sklearn.utils.validation import check_is_fitted

from .._classifier import DrosoNetClassifier, FlyNetClassifier
from .._ensemble import VotingDrosoEnsemble
from .._version import __version__
from ..preprocessing import ImagePreprocessor
from ._convert import check_exportable, register

__all__ = ["DEFAULT_OPSET", "to_onnx"]

#: ONNX opset of the exported graphs (onnxruntime 1.14 and later run it).
DEFAULT_OPSET = 17

register()

_SUPPORTED = (DrosoNetClassifier, FlyNetClassifier, VotingDrosoEnsemble, ImagePreprocessor)


def _steps(model):
    if isinstance(model, Pipeline):
        return [step for _, step in model.steps if step not in (None, "passthrough")]
    return [model]


def _refuse_stateful(step):
    name = type(step).__name__
    if hasattr(step, "stream") or name == "SequenceMatcher":
        raise TypeError(
            f"{name} cannot be exported to ONNX: its prediction for a frame depends on"
            " the frames before it (the scores of the last sequence_length frames),"
            " state that lives between calls and that a graph, which sees one call,"
            " cannot keep. Export its base model (to_onnx(model.estimator_)) and run"
            " the sequence step beside the graph, or use stream() in Python."
        )
    if type(step).__module__.startswith("skdroso") and not isinstance(step, _SUPPORTED):
        raise TypeError(
            f"{name} cannot be exported to ONNX; skdroso exports DrosoNetClassifier,"
            " FlyNetClassifier, VotingDrosoEnsemble and pipelines of them that may"
            " start with ImagePreprocessor."
        )


def _frames_type(X):
    """The input type of a graph that starts from frames, from sample frames."""
    if X is None:
        raise ValueError(
            "A pipeline that starts with ImagePreprocessor needs sample frames: pass"
            " X=[frame] (one frame of the camera is enough) so that the graph knows"
            " their size, channels and dtype."
        )
    frames = list(X) if not isinstance(X, np.ndarray) else X
    if len(frames) == 0:
        raise ValueError("X holds no frame.")
    shapes, dtypes = set(), set()
    for index, frame in enumerate(frames):
        if not isinstance(frame, np.ndarray):
            raise TypeError(
                f"X[{index}] is a {type(frame).__name__}, not an image array: the graph"
                " takes pixels, so pass frames (e.g. read with load_traversal), not paths."
            )
        shapes.add(frame.shape)
        dtypes.add(frame.dtype)
    if len(shapes) != 1 or len(dtypes) != 1:
        raise ValueError(
            "An exported ImagePreprocessor takes frames of one fixed size and dtype"
            f" (the camera's); X holds shapes {sorted(shapes)} and dtypes"
            f" {sorted(map(str, dtypes))}. Resize the frames first, or export one"
            " model per camera."
        )
    shape, dtype = shapes.pop(), dtypes.pop()
    if len(shape) not in (2, 3) or (len(shape) == 3 and shape[2] not in (1, 3, 4)):
        raise ValueError(
            f"Frames of shape {shape}: expected (height, width) grey or (height, width,"
            " 1, 3 or 4 channels)."
        )
    if dtype not in (np.uint8, np.uint16, np.float32, np.float64):
        raise ValueError(f"Frames of dtype {dtype}: expected uint8, uint16 or float.")
    return guess_data_type(np.empty((1, *shape), dtype))[0][1].__class__([None, *shape])


def _rows_type(model, X):
    n_features = model.n_features_in_
    if X is not None:
        width = np.shape(X)[1] if np.ndim(X) == 2 else None
        if width != n_features:
            raise ValueError(
                f"X must be rows of {n_features} features, as the model was fitted on;"
                f" got shape {np.shape(X)}."
            )
    from skl2onnx.common.data_types import FloatTensorType

    return FloatTensorType([None, n_features])


def to_onnx(model, X=None, *, target_opset=None):
    """Write a fitted model as an ONNX graph, for onnxruntime and C++ robots.

    Supported: :class:`~skdroso.DrosoNetClassifier`,
    :class:`~skdroso.FlyNetClassifier`, :class:`~skdroso.VotingDrosoEnsemble`
    (the paper's vote, members of one kind), and pipelines of them. A pipeline
    that starts with :class:`~skdroso.preprocessing.ImagePreprocessor`
    (``grayscale=True``) takes camera frames of one fixed size: the grey
    conversion, resize and patch normalisation run inside the graph. Other
    steps are converted by skl2onnx's own converters.

    Parameters
    ----------
    model : fitted estimator or Pipeline
        The model to export.

    X : array-like, default=None
        A sample input. For a model on rows: optional; when given, its rows
        must have ``n_features_in_`` columns. For a pipeline that starts with
        ``ImagePreprocessor``: required, one or more frames (arrays, not
        paths) of the size, channels and dtype (uint8, uint16 or float) the
        camera delivers; the graph takes frames of exactly that layout.

    target_opset : int, default=None
        ONNX opset; None means ``skdroso.onnx.DEFAULT_OPSET`` (17). At least 13.

    Returns
    -------
    onx : onnx.ModelProto
        Input ``X``: float32 rows ``(n, n_features_in_)``, or frames
        ``(n, height, width[, channels])``. Outputs ``label`` (int64 place
        labels, or strings, shape ``(n,)``) and ``probabilities`` (float32,
        ``(n, n_classes)``: ``predict_proba``, columns in the order of
        ``classes_``). Its metadata (``metadata_props``) names the model,
        the input layout and the number of places. Save it with
        ``onx.SerializeToString()``.

    Raises
    ------
    TypeError
        For a model skdroso cannot export, e.g. a sequence matcher (its
        prediction depends on earlier frames, state a graph cannot keep), or
        frames given as paths.
    ValueError
        For settings the graph does not reproduce (named in the message), a
        missing or inconsistent sample ``X``, or an opset below 13.

    See Also
    --------
    skdroso.io.save : Model files for Python.

    Notes
    -----
    Parity: the graph adds each neuron's pixels in skdroso's order, breaks
    ties as skdroso does and sums the int8 weights exactly, so labels are the
    same as skdroso's and probabilities agree to float32 rounding (the
    softmax and the vote's sums are onnxruntime's). From frames, the resize
    and patch normalisation are computed as OpenCV's weights and skdroso's
    formula but not with the same floating-point operations, so the rows
    differ by rounding and a frame whose code is on a knife edge may change
    place; the tests check at least 99% of frames on real traversals.

    The file stays compact: the projection is stored as 2-byte pixel indices
    (gathered, not multiplied by a dense matrix) and the weights as int8 with
    their scales, about the size of the model itself.

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso import DrosoNetClassifier
    >>> from skdroso.onnx import to_onnx
    >>> rng = np.random.RandomState(0)
    >>> X = rng.rand(20, 256).astype(np.float32)
    >>> clf = DrosoNetClassifier(random_state=0).fit(X, np.arange(20))
    >>> onx = to_onnx(clf)
    >>> [o.name for o in onx.graph.output]
    ['label', 'probabilities']
    >>> import onnxruntime as ort  # doctest: +SKIP
    >>> session = ort.InferenceSession(onx.SerializeToString())  # doctest: +SKIP
    >>> label, proba = session.run(None, {"X": X[:3]})  # doctest: +SKIP
    >>> label  # doctest: +SKIP
    array([0, 1, 2])
    """
    if target_opset is None:
        target_opset = DEFAULT_OPSET
    elif not isinstance(target_opset, numbers.Integral) or target_opset < 13:
        raise ValueError(f"target_opset must be an int of at least 13; got {target_opset!r}.")
    steps = _steps(model)
    if not steps:
        raise ValueError("The pipeline has no step to export.")
    for step in steps:
        _refuse_stateful(step)
        if isinstance(step, Pipeline):
            raise TypeError("Nested pipelines cannot be exported; flatten the steps.")
    for step in steps:
        if not isinstance(step, ImagePreprocessor):
            check_is_fitted(step)
        else:
            check_is_fitted(step, "n_features_out_")
        check_exportable(step)
    for step in steps[1:]:
        if isinstance(step, ImagePreprocessor):
            raise ValueError(
                "ImagePreprocessor can only be the first step of an exported pipeline:"
                " it takes frames."
            )
    if isinstance(steps[0], ImagePreprocessor):
        input_type = _frames_type(X)
    else:
        input_type = _rows_type(steps[0], X)
    final = steps[-1]
    options = {id(final): {"zipmap": False}} if is_classifier(final) else None
    onx = skl2onnx.to_onnx(
        model,
        initial_types=[("X", input_type)],
        target_opset={"": int(target_opset), "ai.onnx.ml": 3},
        options=options,
    )
    onx.producer_name = "skdroso"
    onx.producer_version = __version__
    onx.doc_string = f"{type(model).__name__} exported by skdroso {__version__}"
    layout = "frames" if isinstance(steps[0], ImagePreprocessor) else "rows"
    shape = ["n", *input_type.shape[1:]]
    props = {
        "skdroso_model": type(final).__name__,
        "input": f"X: {layout} of shape ({', '.join(map(str, shape))}),"
                 f" {type(input_type).__name__.replace('TensorType', '').lower()}",
    }
    if hasattr(final, "classes_"):
        props["n_places"] = str(len(final.classes_))
    onnx_helper.set_model_props(onx, props)
    return onx
