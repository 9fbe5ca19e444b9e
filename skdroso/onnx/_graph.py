"""ONNX graphs of the fly models and the image preprocessing, as skl2onnx converters.

Each converter writes plain ONNX operators (opset 13 or later, default domain)
that reproduce skdroso's arithmetic:

Projection
    The pixels of every neuron (of every member) are gathered with one
    ``GatherElements`` of stored pixel indices (uint16 where the image has at
    most 65536 pixels, 2 bytes a connection), never a dense ``H``. The ``c``
    pixels of a neuron are then added one after the other (``CumSum`` along
    the connections), in the order of their indices, as skdroso adds them, so
    the activations are the same float32 numbers bit for bit, and so are the
    codes. A ``Scan`` runs this once per frame of the batch.

Binarisation
    ``TopK`` (largest, sorted) selects the ``n_active_`` highest activations;
    among equal values ONNX specifies that the lower index comes first, the
    tie rule of :func:`skdroso._core.encoding.binarize_top`. ``ScatterElements``
    writes the ones of the codes.

Output layer
    int8 weights are stored as int8 with their float scales; ``MatMulInteger``
    multiplies the uint8 codes with them into int32, exact integers, which are
    then scaled and shifted as skdroso does, so logits are equal bit for bit. Float
    layers (FlyNet) are multiplied in float64, as skdroso does.

Vote
    Softmax of every member, each member's window around its best place
    (``ArgMax``, first index on ties), and the sum over members. Softmax and
    the order of the sum are onnxruntime's, so probabilities agree to float32
    rounding (about 1e-7), not bit for bit.

Image preprocessing
    Grey conversion (ITU-R BT.601 weights), the resize (OpenCV's weights of the
    chosen interpolation, measured once at export on unit images and stored as
    two small matrices, applied by ``MatMul``) and the patch normalisation (in
    float64, patch means as products with block-averaging matrices).
"""

import numpy as np
from onnx import numpy_helper

_FLAT_RTOL = 1e-5  # as skdroso.preprocessing._image
_BT601 = np.array([0.299, 0.587, 0.114])


class GraphBuilder:
    """Adds nodes and initializers to a skl2onnx container with unique names.

    Parameters
    ----------
    scope : skl2onnx Scope
    container : skl2onnx ModelComponentContainer
    prefix : str
        Start of every name this builder makes.
    """

    def __init__(self, scope, container, prefix):
        self.scope = scope
        self.container = container
        self.prefix = prefix
        self.opset = container.target_opset
        if self.opset < 13:
            raise ValueError(
                f"skdroso's ONNX graphs need opset 13 or later; target_opset={self.opset}."
            )

    def name(self, what):
        return self.scope.get_unique_variable_name(f"{self.prefix}_{what}")

    def const(self, value, what="const"):
        """An initializer holding ``value`` (a numpy array, its dtype kept)."""
        from onnx import TensorProto

        name = self.name(what)
        value = np.asarray(value)
        if value.dtype == object:  # string labels: skl2onnx copies raw data only
            self.container.add_initializer(
                name, TensorProto.STRING, list(value.shape), [str(v).encode() for v in value]
            )
        else:
            self.container.add_initializer(name, None, None, numpy_helper.from_array(value, name))
        return name

    def op(self, op_type, *inputs, outputs=None, n_outputs=1, **attrs):
        """Add a node; return its output name (or names for ``n_outputs > 1``)."""
        if outputs is None:
            outputs = [self.name(op_type.lower()) for _ in range(n_outputs)]
        node = self.scope.get_unique_operator_name(f"{self.prefix}_{op_type}")
        self.container.add_node(op_type, list(inputs), list(outputs), name=node, **attrs)
        return outputs[0] if len(outputs) == 1 else list(outputs)

    def cast(self, x, to):
        from onnx import TensorProto

        return self.op("Cast", x, to=getattr(TensorProto, to))

    def reduce_sum(self, x, axis, keepdims):
        return self.op("ReduceSum", x, self.const(np.array([axis], np.int64), "axes"),
                       keepdims=int(keepdims))


def fly_logits(g, X, members):
    """Logits of every member, shape (n_samples, n_members, n_classes), float32.

    Parameters
    ----------
    g : GraphBuilder
    X : str
        Name of the float32 input rows, shape (n_samples, n_features).
    members : list of fitted fly classifiers
        Sharing input width, neurons, connections, code size and quantisation
        (what :class:`skdroso._core.stack.FlyStack` stacks).
    """
    from .._core.encoding import fly_projection_indices

    first = members[0]
    n_features, n_neurons = first.n_features_in_, first.n_neurons
    indices = fly_projection_indices(
        n_features, n_neurons, first.sampling_ratio, [m.projection_seed_ for m in members]
    )  # (n_members, n_neurons, c)
    n_members = len(indices)
    total = g.op("Scan", X, body=_projection_body(indices, n_features), num_scan_inputs=1)
    F = g.op("Reshape", total, g.const(np.array([-1, n_members, n_neurons], np.int64), "shape"))
    _, best = g.op(
        "TopK", F, g.const(np.array([first.n_active_], np.int64), "k"),
        n_outputs=2, axis=-1, largest=1, sorted=1,
    )
    zeros = g.op("ConstantOfShape", g.op("Shape", F),
                 value=numpy_helper.from_array(np.zeros(1, np.float32)))
    ones = g.op("ConstantOfShape", g.op("Shape", best),
                value=numpy_helper.from_array(np.ones(1, np.float32)))
    codes = g.op("ScatterElements", zeros, best, ones, axis=2)  # (n, members, neurons)
    codes = g.op("Unsqueeze", codes, g.const(np.array([2], np.int64), "axes"))  # (n, m, 1, neurons)
    weights = np.stack([m.weights_ for m in members])  # (members, neurons, classes)
    bias = np.stack([m.intercept_ for m in members]).astype(np.float32)[:, None, :]
    n_classes = weights.shape[2]
    if first.weight_scale_ is None:
        # float layer: float64 products, as skdroso's FlyStack
        W = g.cast(g.const(weights.astype(np.float32), "weights"), "DOUBLE")
        acc = g.op("MatMul", g.cast(codes, "DOUBLE"), W)  # (n, members, 1, classes)
        acc = g.cast(acc, "FLOAT")
    else:
        # int8 weights times uint8 codes, summed in int32: exact
        W = g.const(weights.astype(np.int8), "weights")
        acc = g.cast(g.op("MatMulInteger", g.cast(codes, "UINT8"), W), "FLOAT")
        scale = np.stack([m.weight_scale_ for m in members]).astype(np.float32)
        acc = g.op("Mul", acc, g.const(scale.reshape(n_members, 1, 1), "scale"))
    acc = g.op("Reshape", acc, g.const(np.array([-1, n_members, n_classes], np.int64), "shape"))
    return g.op("Add", acc, g.const(bias.reshape(1, n_members, n_classes), "bias"))


def _projection_body(indices, n_features):
    """Scan body: the activations of one frame, each neuron's pixels added in index order.

    ``GatherElements`` takes the ``c`` pixels of every neuron (2-byte indices
    where the image has at most 65536 pixels) and ``CumSum`` adds them one
    after the other along the connections, the additions skdroso makes; the
    last partial sum is the activation. The body runs once per frame: a batch
    costs what its frames cost one by one, without a batch-sized index table.
    """
    from onnx import TensorProto, helper

    n_members, n_neurons, c = indices.shape
    width = n_members * n_neurons
    # pixel j of every neuron side by side: (c, width), flattened
    table = np.ascontiguousarray(indices.reshape(width, c).T).reshape(1, -1)
    compact = np.uint16 if n_features <= 2**16 else np.int32

    def const(name, value):
        return numpy_helper.from_array(np.asarray(value), name)

    nodes = [
        helper.make_node("Cast", ["pixels_stored"], ["pixels"], to=TensorProto.INT32),
        helper.make_node("Unsqueeze", ["frame", "axis0"], ["row"]),
        helper.make_node("GatherElements", ["row", "pixels"], ["gathered"], axis=1),
        helper.make_node("Reshape", ["gathered", "by_connection"], ["terms"]),
        helper.make_node("CumSum", ["terms", "axis0_i32"], ["partial"]),
        helper.make_node("Slice", ["partial", "last", "end"], ["activations"]),
    ]
    initializers = [
        const("pixels_stored", table.astype(compact)),
        const("axis0", np.array([0], np.int64)),
        const("axis0_i32", np.array(0, np.int32)),
        const("by_connection", np.array([c, width], np.int64)),
        const("last", np.array([c - 1], np.int64)),
        const("end", np.array([c], np.int64)),
    ]
    return helper.make_graph(
        nodes,
        "fly_projection",
        [helper.make_tensor_value_info("frame", TensorProto.FLOAT, [n_features])],
        [helper.make_tensor_value_info("activations", TensorProto.FLOAT, [1, width])],
        initializers,
    )


def class_labels(g, classes, index, label):
    """``classes[index]`` written to the output ``label`` (int64 or string)."""
    if classes.dtype.kind in "iub":
        table = classes.astype(np.int64)
    else:
        table = np.array([str(c) for c in classes], dtype=object)
    g.op("Gather", g.const(table, "classes"), index, outputs=[label], axis=0)


def single_outputs(g, logits, classes, label, proba):
    """Outputs of one DrosoNet or FlyNet from its (n, 1, n_classes) logits."""
    flat = g.op("Reshape", logits, g.const(np.array([-1, len(classes)], np.int64), "shape"))
    g.op("Softmax", flat, outputs=[proba], axis=-1)
    class_labels(g, classes, g.op("ArgMax", flat, axis=1, keepdims=0), label)


def vote_outputs(g, logits, classes, r, label, proba):
    """Outputs of the range-limited vote of the members' (n, members, classes) logits."""
    n_classes = len(classes)
    scores = g.op("Softmax", logits, axis=-1)
    if r < n_classes - 1:
        best = g.op("ArgMax", scores, axis=-1, keepdims=1)  # (n, members, 1)
        places = g.const(np.arange(n_classes, dtype=np.int64), "places")
        radius = g.const(np.array(r, np.int64), "radius")
        inside = g.op(
            "And",
            g.op("GreaterOrEqual", places, g.op("Sub", best, radius)),
            g.op("LessOrEqual", places, g.op("Add", best, radius)),
        )
        scores = g.op("Where", inside, scores, g.const(np.array(0, np.float32), "zero"))
    f = g.reduce_sum(scores, axis=1, keepdims=False)  # (n, classes)
    g.op("Div", f, g.reduce_sum(f, axis=1, keepdims=True), outputs=[proba])
    class_labels(g, classes, g.op("ArgMax", f, axis=1, keepdims=0), label)


def resize_matrices(in_size, out_size, interpolation):
    """OpenCV's resize as ``R_y @ image @ R_x^T`` for float images.

    The weights are read off ``cv2.resize`` of unit images, one axis at a
    time, so they are OpenCV's own (for every interpolation, resizing a float
    image is linear and separable).

    Parameters
    ----------
    in_size, out_size : tuple of (int, int)
        ``(width, height)`` before and after.
    interpolation : int
        OpenCV interpolation flag.

    Returns
    -------
    Ry : ndarray of shape (out_height, in_height), float32
    RxT : ndarray of shape (in_width, out_width), float32
    """
    import cv2

    (W, H), (w, h) = in_size, out_size
    RxT = cv2.resize(np.eye(W, dtype=np.float32), (w, W), interpolation=interpolation)
    Ry = cv2.resize(np.eye(H, dtype=np.float32), (H, h), interpolation=interpolation)
    return Ry.reshape(h, H), RxT.reshape(W, w)


def _block_average(n, patch):
    """``A`` with ``(A @ v)[i]`` the mean of ``v`` over the patch of ``i``."""
    block = np.arange(n) // patch
    same = block[:, None] == block[None, :]
    return same / same.sum(axis=1, keepdims=True)


def patch_normalize(g, images, height, width, patch):
    """SeqSLAM patch normalisation of float64 images (n, height, width), as skdroso's."""
    Ay = g.const(_block_average(height, patch), "patch_rows")
    Ax = g.const(_block_average(width, patch).T, "patch_cols")

    def patch_mean(x):
        return g.op("MatMul", g.op("MatMul", Ay, x), Ax)

    mean = patch_mean(images)
    centred = g.op("Sub", images, mean)
    std = g.op("Sqrt", patch_mean(g.op("Mul", centred, centred)))
    limit = g.op("Mul", g.const(np.array(_FLAT_RTOL), "rtol"), g.op("Add", g.op("Abs", mean), std))
    flat = g.op("LessOrEqual", std, limit)
    one, zero = g.const(np.array(1.0), "one"), g.const(np.array(0.0), "zero")
    inverse = g.op("Div", one, g.op("Where", flat, one, std))
    return g.op("Mul", centred, g.op("Where", flat, zero, inverse))
