"""Model files that load without executing code from the file.

:func:`save` writes a fitted :class:`~skdroso.DrosoNetClassifier`,
:class:`~skdroso.FlyNetClassifier`, :class:`~skdroso.VotingDrosoEnsemble` of
fly classifiers, or a :class:`sklearn.pipeline.Pipeline` of
:class:`~skdroso.preprocessing.ImagePreprocessor` and one of them, to a
``.skdroso`` file, also behind a :class:`~skdroso.sequence.SequenceMatcher`
(its base model frozen by :class:`sklearn.frozen.FrozenEstimator` or not);
:func:`load` reads it back. Unlike a pickle, loading never
runs code named by the file: the file holds a JSON description of the objects
and the raw bytes of their arrays, and only the classes of an allow-list are
ever built, by calling their ``__init__`` with the stored parameters.

File layout (format 1, integers little-endian)
----------------------------------------------
====== ======== ===========================================================
offset size     content
====== ======== ===========================================================
0      8        magic ``b"SKDROSO\\x00"``
8      4        format version, ``uint32``
12     8        header length ``H`` in bytes, ``uint64``
20     32       SHA-256 of the header
52     ``H``    header: UTF-8 JSON (sorted keys) with the format name, the
                skdroso version that wrote the file, the object tree and an
                array table; the payload's length and SHA-256
52+H   ...      payload: the arrays, one after another, raw or zlib-compressed
====== ======== ===========================================================

In the object tree an estimator is ``{"__estimator__": "skdroso.DrosoNetClassifier",
"params": {...}, "fitted": {...}}`` (``params`` from ``get_params(deep=False)``,
``fitted`` the attributes whose names end with an underscore); an array is
``{"__array__": i}``, the ``i``-th entry of the array table (dtype, shape,
offset, length and compression in the payload; equal arrays are stored
once); tuples and numpy scalar types have their own tags. Nothing else is accepted: the arrays are numbers, booleans or
strings (never objects), and a class outside the allow-list stops the load.

A file carries only what a prediction needs. Settings that name places or
resources of the training machine (``memory``, a cache folder whose pickles
a refit would load; ``n_jobs``; ``verbose``) are not stored, and :func:`load`
resets them to their defaults if a file sets them. :func:`load` checks the
sizes a file declares before reading what they describe, bounds the memory
of the header's parser, and checks the fitted state it rebuilds (finite
numbers, shapes and counts consistent with the parameters) before returning
the model.

The file is deterministic: the same model gives the same bytes (no time stamp,
sorted keys), so two fits with the same ``random_state`` give identical files.
"""

import hashlib
import json
import math
import operator
import os
import struct
import tempfile
import warnings
import zlib
from pathlib import Path

import numpy as np
from sklearn.exceptions import NotFittedError
from sklearn.frozen import FrozenEstimator
from sklearn.pipeline import Pipeline
from sklearn.utils.validation import check_is_fitted

from ._classifier import DrosoNetClassifier, FlyNetClassifier
from ._ensemble import VotingDrosoEnsemble
from ._fitted_state import StateError, check_fitted_state
from ._region import RegionDrosoEnsemble
from ._utils.files import check_model_destination
from ._version import __version__
from .exceptions import InconsistentVersionWarning, ModelFileError
from .sequence import SequenceMatcher
from .preprocessing import ImagePreprocessor

__all__ = ["FORMAT_VERSION", "load", "save"]

FORMAT_NAME = "skdroso-model"
FORMAT_VERSION = 1
MAGIC = b"SKDROSO\x00"
_PREFIX = struct.Struct("<8sIQ32s")  # magic, format version, header length, header sha256
_MAX_HEADER_BYTES = 16 * 2**20
# JSON values in a header (an upper bound: its brackets, commas and colons):
# about 100 per ensemble member, so 10,000 members; the parser's memory then
# stays below about 100 MB however the header is crafted
_MAX_HEADER_VALUES = 2**20
# parameters that name places or resources of the training machine: not stored,
# reset to their defaults on load (a cache folder would make a refit unpickle)
_MACHINE_LOCAL_PARAMS = frozenset({"memory", "n_jobs", "verbose"})
_ZLIB_LEVEL = 6
# an array is stored compressed only when that saves a quarter of it: inflating
# near-random int8 weights would cost more load time than the bytes it saves
_COMPRESS_BELOW = 0.75

# The only classes a model file may name, and so the only code load can run.
_ALLOWED_CLASSES = {
    "skdroso.DrosoNetClassifier": DrosoNetClassifier,
    "skdroso.FlyNetClassifier": FlyNetClassifier,
    "skdroso.VotingDrosoEnsemble": VotingDrosoEnsemble,
    "skdroso.RegionDrosoEnsemble": RegionDrosoEnsemble,
    "skdroso.preprocessing.ImagePreprocessor": ImagePreprocessor,
    "sklearn.pipeline.Pipeline": Pipeline,
    # a SequenceMatcher around any of the above, its base model frozen or not
    "skdroso.sequence.SequenceMatcher": SequenceMatcher,
    "sklearn.frozen.FrozenEstimator": FrozenEstimator,
}
_CLASS_NAMES = {cls: name for name, cls in _ALLOWED_CLASSES.items()}
# numpy scalar types that may appear as parameter values (ImagePreprocessor's dtype)
_ALLOWED_TYPES = {"float32": np.float32, "float64": np.float64}
_ALLOWED_DTYPE_KINDS = "biufU"
# first bytes of files people may pass by mistake, and what to do with them
_PICKLE_HINT = (
    "it is a pickle (or joblib) file. skdroso.io.load never unpickles, because"
    " unpickling can run any code the file names; open it with pickle.load or"
    " joblib.load only if you trust where it comes from, then re-save it with"
    " skdroso.io.save"
)
_ZIP_HINT = (
    "it is a zip archive (a skops file?); open skops files with skops.io.load"
)


class _Writer:
    """Turn an estimator into a JSON-able tree plus a list of array blobs."""

    def __init__(self):
        self.arrays = []
        self.blobs = []
        self.seen = {}
        self.offset = 0

    def estimator(self, obj, where):
        name = _CLASS_NAMES.get(type(obj))
        if name is None:
            allowed = ", ".join(cls.__name__ for cls in _CLASS_NAMES)
            raise TypeError(
                f"{where} is a {type(obj).__module__}.{type(obj).__qualname__},"
                f" which the skdroso model format does not store (it stores only"
                f" {allowed}, with fly classifiers as ensemble members). Save this"
                " model with skops.io.dump (pip install skdroso[skops]) or"
                " joblib.dump instead, and load such files only from sources you"
                " trust."
            )
        params = {
            key: self.value(value, f"{where}.{key}")
            for key, value in obj.get_params(deep=False).items()
            if key not in _MACHINE_LOCAL_PARAMS
        }
        fitted = {
            key: self.value(value, f"{where}.{key}")
            for key, value in sorted(vars(obj).items())
            if key.endswith("_") and not key.startswith("_")
        }
        return {"__estimator__": name, "params": params, "fitted": fitted}

    def value(self, value, where):
        if value is None or isinstance(value, (bool, str)):
            return value
        if isinstance(value, os.PathLike):
            return os.fspath(value)
        if isinstance(value, (int, float, np.integer, np.floating, np.bool_)):
            return value.item() if isinstance(value, np.generic) else value
        if isinstance(value, tuple):
            return {"__tuple__": [self.value(v, f"{where}[{i}]") for i, v in enumerate(value)]}
        if isinstance(value, list):
            return [self.value(v, f"{where}[{i}]") for i, v in enumerate(value)]
        if isinstance(value, np.ndarray):
            return self.array(value, where)
        if isinstance(value, type) and value in _ALLOWED_TYPES.values():
            return {"__type__": np.dtype(value).name}
        if isinstance(value, np.random.RandomState):
            return None  # only the fit used it; the fitted state does not
        if hasattr(value, "get_params"):
            return self.estimator(value, where)
        raise TypeError(
            f"{where} is a {type(value).__name__}, which the skdroso model format"
            " cannot store (it stores numbers, strings, lists, numeric arrays and"
            " skdroso estimators). Save this model with skops.io.dump or joblib.dump."
        )

    def array(self, array, where):
        as_object = array.dtype == object
        if as_object:
            if not all(isinstance(v, str) for v in array.flat):
                raise TypeError(
                    f"{where} is an object array that does not hold only strings;"
                    " the skdroso model format stores numeric, boolean and string"
                    " arrays. Use integer or string labels."
                )
            array = array.astype(str)
        if array.dtype.kind not in _ALLOWED_DTYPE_KINDS:
            raise TypeError(f"{where} has dtype {array.dtype}, which cannot be stored.")
        little = array.astype(array.dtype.newbyteorder("<"), copy=False)
        raw = np.ascontiguousarray(little).tobytes()
        # equal arrays (the classes_ of every member) are stored once
        key = (little.dtype.str, array.shape, as_object, hashlib.sha256(raw).digest())
        if key in self.seen:
            return {"__array__": self.seen[key]}
        self.seen[key] = len(self.arrays)
        blob = zlib.compress(raw, _ZLIB_LEVEL)
        compression = "zlib" if len(blob) < _COMPRESS_BELOW * len(raw) else "none"
        blob = blob if compression == "zlib" else raw
        self.arrays.append(
            {
                "compression": compression,
                "dtype": little.dtype.str,
                "shape": list(array.shape),
                "object": as_object,
                "offset": self.offset,
                "length": len(blob),
            }
        )
        self.blobs.append(blob)
        self.offset += len(blob)
        return {"__array__": len(self.arrays) - 1}


def _pack(header, payload):
    """The bytes of a model file: prefix, header, payload (see the module docstring)."""
    header = dict(header, payload={
        "length": len(payload), "sha256": hashlib.sha256(payload).hexdigest()
    })
    text = json.dumps(header, sort_keys=True, separators=(",", ":")).encode("utf-8")
    prefix = _PREFIX.pack(MAGIC, header.get("format_version", FORMAT_VERSION),
                          len(text), hashlib.sha256(text).digest())
    return [prefix, text, payload]


def _write_chunks(file, chunks):
    for chunk in chunks:
        file.write(chunk)


def _atomic_write(path, chunks):
    """Write ``chunks`` to ``path`` through a temporary file and ``os.replace``.

    A crash before the rename leaves any old ``path`` as it was and no
    temporary file behind.
    """
    path = Path(path)
    folder = path.parent
    try:
        mode = path.stat().st_mode & 0o777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:  # name the user's path, not the temporary file's
        raise type(exc)(
            exc.errno, f"Cannot write the model file '{path}': {exc.strerror}"
        ) from None
    try:
        with os.fdopen(fd, "wb") as file:
            _write_chunks(file, chunks)
            file.flush()
            os.fsync(file.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    if hasattr(os, "O_DIRECTORY"):  # make the rename itself durable (POSIX)
        dir_fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


def save(model, path):
    """Save a fitted model to ``path`` in skdroso's safe, deterministic format.

    The file is written to a temporary file in the same folder and renamed
    over ``path`` only once complete, so an interrupted save never leaves a
    half-written model (an existing ``path`` keeps its old content).

    Parameters
    ----------
    model : estimator
        A fitted :class:`~skdroso.DrosoNetClassifier`,
        :class:`~skdroso.FlyNetClassifier`, :class:`~skdroso.VotingDrosoEnsemble`
        whose members are fly classifiers, or a :class:`~sklearn.pipeline.Pipeline`
        of :class:`~skdroso.preprocessing.ImagePreprocessor` and one of these.
    path : str or path-like
        The file to write, exactly: no extension is added (``.skdroso`` is the
        usual one).

    Raises
    ------
    sklearn.exceptions.NotFittedError
        If ``model`` is not fitted.
    FileNotFoundError, IsADirectoryError, ValueError
        If ``path`` cannot be written: its folder does not exist, it is a
        folder, or it is empty. Checked before anything is written.
    TypeError
        If ``model`` contains an object the format does not store, such as an
        ensemble of generic scikit-learn classifiers: use ``skops.io.dump`` or
        ``joblib.dump`` for those.

    See Also
    --------
    load : Read the file back.

    Notes
    -----
    Settings of the training machine are not stored: ``memory`` (a cache
    folder), ``n_jobs`` and ``verbose`` come back with their defaults (set
    them again with ``set_params``). A ``RandomState`` instance is stored as
    ``None``: only the fit used it.

    Examples
    --------
    >>> import tempfile, os
    >>> import numpy as np
    >>> from skdroso import DrosoNetClassifier
    >>> from skdroso.io import save, load
    >>> rng = np.random.RandomState(0)
    >>> X, y = rng.rand(20, 256), np.arange(20)
    >>> clf = DrosoNetClassifier(random_state=0).fit(X, y)
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = os.path.join(folder, "route.skdroso")
    ...     save(clf, path)
    ...     same = load(path)
    ...     os.listdir(folder)
    ['route.skdroso']
    >>> bool((same.predict_proba(X) == clf.predict_proba(X)).all())
    True
    """
    try:
        check_is_fitted(model)
    except NotFittedError:
        raise NotFittedError(
            f"This {type(model).__name__} is not fitted, so there is nothing to save:"
            " call fit before skdroso.io.save."
        ) from None
    except TypeError:
        pass  # not an estimator at all: the writer names what it is
    check_model_destination(path)
    writer = _Writer()
    tree = writer.estimator(model, type(model).__name__)
    header = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "skdroso_version": __version__,
        "model": tree,
        "arrays": writer.arrays,
    }
    _atomic_write(path, _pack(header, b"".join(writer.blobs)))


def _is_compressed(data):
    """Whether ``data`` starts like zlib, gzip, bz2, xz or lzma data (joblib's compressors)."""
    zlib_header = len(data) > 1 and data[0] == 0x78 and (data[0] * 256 + data[1]) % 31 == 0
    return zlib_header or data.startswith((b"\x1f\x8b", b"BZh", b"\xfd7zXZ", b"]\x00\x00"))


def _prefix_error(head, size, where):
    """The error for a file whose first bytes are not a skdroso prefix, or None."""
    if size == 0:
        return ModelFileError(
            f"{where} is empty (0 bytes): it is not a model. Was the save"
            " interrupted or the copy incomplete? Copy or save it again."
        )
    if not head.startswith(MAGIC):
        if MAGIC.startswith(head):
            return ModelFileError(f"{where} is truncated: only {size} bytes.")
        if head[:1] == b"\x80":
            hint = _PICKLE_HINT
        elif _is_compressed(head):
            hint = "it is a compressed file, as joblib.dump(compress=...) writes; if " + (
                _PICKLE_HINT.replace("it is a pickle (or joblib) file. ", "it holds a pickle, ")
            )
        elif head[:2] == b"PK":
            hint = _ZIP_HINT
        else:
            hint = f"it starts with {head[:8]!r}, not with {MAGIC!r}"
        return ModelFileError(f"{where} is not a skdroso model file: {hint}.")
    if size < _PREFIX.size:
        return ModelFileError(
            f"{where} is truncated: {size} bytes, shorter than the"
            f" {_PREFIX.size}-byte prefix of every model file."
        )
    return None


def _count_values(text):
    """An upper bound on the JSON values of ``text``: each follows ``[``, ``{``, ``,`` or ``:``."""
    return 1 + sum(text.count(token) for token in (b"[", b"{", b",", b":"))


def _read_header(file, size, where):
    """Check the prefix and header of an open model file of ``size`` bytes.

    Every declared length is checked against ``size`` before the bytes it
    describes are read, and the header is parsed only when its checksum
    matches and it holds at most ``_MAX_HEADER_VALUES`` JSON values. Returns
    the header and the declared length and SHA-256 of the payload, which
    starts at the file's current position.
    """
    head = file.read(_PREFIX.size)
    error = _prefix_error(head, size, where)
    if error is not None:
        raise error
    _, version, header_length, header_sha = _PREFIX.unpack(head)
    end = _PREFIX.size + header_length
    # the prefix is the same in every format: a newer format has a header that
    # fits in the file and matches its checksum; anything else is damage
    fits = header_length <= min(_MAX_HEADER_BYTES, size - _PREFIX.size)
    text = file.read(header_length) if fits else b""
    intact = fits and hashlib.sha256(text).digest() == header_sha
    if version > FORMAT_VERSION and intact:
        raise ModelFileError(
            f"{where} was written by a newer skdroso (format {version}); upgrade"
            f" skdroso (skdroso {__version__} reads formats up to {FORMAT_VERSION})."
        )
    if version < 1 or version > FORMAT_VERSION:
        raise ModelFileError(
            f"{where} is corrupted: its magic is followed by bytes that are not a"
            f" skdroso prefix (format version {version} does not exist). Copy or"
            " save it again."
        )
    if header_length > _MAX_HEADER_BYTES:
        raise ModelFileError(
            f"{where} is corrupted: it declares a header of {header_length} bytes"
            f" (at most {_MAX_HEADER_BYTES} are read)."
        )
    if not fits:
        raise ModelFileError(
            f"{where} is truncated: {size} bytes, but its header ends at byte"
            f" {end}. Copy or save it again."
        )
    if not intact:
        raise ModelFileError(
            f"{where} is corrupted: the checksum of its header does not match"
            " (bytes changed after saving). Copy or save it again."
        )
    if _count_values(text) > _MAX_HEADER_VALUES:
        raise ModelFileError(
            f"{where} has a header of more than {_MAX_HEADER_VALUES} entries, more"
            " than any model skdroso writes (about 100 per ensemble member)."
        )
    try:
        header = json.loads(text)
        declared = header["payload"]
        length, sha = int(declared["length"]), str(declared["sha256"])
    except (ValueError, KeyError, TypeError, RecursionError):
        raise ModelFileError(f"{where} has a header that is not a skdroso header.") from None
    if header.get("format") != FORMAT_NAME:
        raise ModelFileError(
            f"{where} is not a skdroso model file: its format is {header.get('format')!r}."
        )
    available = size - end
    if available < length:
        raise ModelFileError(
            f"{where} is truncated: its model data has {available} of"
            f" {length} bytes. Copy or save it again."
        )
    if available > length:
        raise ModelFileError(
            f"{where} is corrupted: {available - length} unexpected bytes follow"
            " the model data."
        )
    return header, length, sha


def _read_payload(file, length, sha, where):
    """The ``length`` bytes of model data at the file's position, checksum checked."""
    payload = file.read(length)
    if len(payload) != length:
        raise ModelFileError(
            f"{where} is truncated: its model data has {len(payload)} of {length}"
            " bytes (did it change while being read?). Copy or save it again."
        )
    if hashlib.sha256(payload).hexdigest() != sha:
        raise ModelFileError(
            f"{where} is corrupted: the checksum of its model data does not match"
            " (bytes changed after saving). Copy or save it again."
        )
    return memoryview(payload)  # slices of it copy no bytes


class _Reader:
    """Rebuild the object tree of a header, building allow-listed classes only."""

    def __init__(self, header, payload, where):
        self.table = header.get("arrays")
        self.payload = payload
        self.where = where

    def fail(self, message):
        raise ModelFileError(f"{self.where} {message}")

    def value(self, node):
        if node is None or isinstance(node, (bool, int, float, str)):
            return node
        if isinstance(node, list):
            return [self.value(v) for v in node]
        if isinstance(node, dict) and "__estimator__" in node:
            return self.estimator(node)
        if isinstance(node, dict) and len(node) == 1:
            ((tag, content),) = node.items()
            if tag == "__tuple__" and isinstance(content, list):
                return tuple(self.value(v) for v in content)
            if tag == "__array__" and type(content) is int and content >= 0:
                return self.array(content)
            if tag == "__type__" and isinstance(content, str) and content in _ALLOWED_TYPES:
                return _ALLOWED_TYPES[content]
        self.fail(f"holds an entry that skdroso does not know: {node!r:.80}.")

    def estimator(self, node):
        name = node.get("__estimator__")
        cls = _ALLOWED_CLASSES.get(name) if isinstance(name, str) else None
        if cls is None:
            self.fail(
                f"names the type {name!r:.80}, which skdroso.io does not load: the"
                f" only types a model file may name are {', '.join(_ALLOWED_CLASSES)}."
                " The file was not written by skdroso.io.save, or was tampered with."
            )
        params, fitted = node.get("params"), node.get("fitted")
        if not isinstance(params, dict) or not isinstance(fitted, dict):
            self.fail(f"has a malformed {name} entry.")
        valid = cls._get_param_names()
        unknown = sorted(set(params) - set(valid))
        if unknown:
            self.fail(
                f"sets parameters {unknown} that {cls.__name__} does not have in"
                f" skdroso {__version__}; it was written by another skdroso version."
            )
        obj = cls(**{
            key: self.value(value) for key, value in params.items()
            if key not in _MACHINE_LOCAL_PARAMS  # settings of the saving machine
        })
        try:
            obj._validate_params()
        except (TypeError, ValueError) as exc:
            self.fail(f"sets an invalid parameter of {cls.__name__}: {exc}")
        for key, value in fitted.items():
            if not (
                isinstance(key, str) and key.isidentifier() and key.endswith("_")
                and not key.startswith("_") and not hasattr(cls, key)
            ):
                self.fail(f"sets an attribute {key!r:.80} that {cls.__name__} cannot have.")
            setattr(obj, key, self.value(value))
        if hasattr(obj, "_reset_derived_state"):
            obj._reset_derived_state()
        try:
            check_fitted_state(obj, bool(fitted))
        except StateError as exc:
            self.fail(
                f"holds a {cls.__name__} that no fit produces: {exc}. The file was"
                " damaged or tampered with; save the model again."
            )
        return obj

    def array(self, index):
        try:
            entry = self.table[index]
            dtype = np.dtype(str(entry["dtype"]))
            shape = tuple(operator.index(n) for n in entry["shape"])
            start, length = operator.index(entry["offset"]), operator.index(entry["length"])
            as_object = bool(entry.get("object", False))
            compression = entry.get("compression", "zlib")
        except (IndexError, KeyError, TypeError, ValueError, OverflowError, AttributeError):
            self.fail(f"has a malformed array entry {index}.")
        if dtype.kind not in _ALLOWED_DTYPE_KINDS or dtype.fields is not None:
            self.fail(f"holds an array of dtype {dtype}, which skdroso does not load.")
        if compression not in ("zlib", "none"):
            self.fail(f"has an array entry {index} with an unknown compression.")
        n_bytes = math.prod(shape) * dtype.itemsize
        raw, complete = b"", False
        valid = len(shape) <= 32 and min(shape, default=0) >= 0 and dtype.itemsize > 0
        valid = valid and 0 <= start <= len(self.payload) and length >= 0
        if valid and compression == "none":
            raw = self.payload[start : start + length]
            complete = length == n_bytes
        # deflate shrinks data at most 1032-fold: a larger declared size is a lie
        elif valid and n_bytes <= 1032 * length + 64:
            inflate = zlib.decompressobj()
            try:
                # never inflate more than the declared size (a zip bomb stops here)
                raw = inflate.decompress(self.payload[start : start + length], n_bytes + 1)
                complete = inflate.eof
            except zlib.error:
                pass
        if len(raw) != n_bytes or not complete:
            self.fail(f"has an array entry {index} whose data does not match its shape.")
        array = np.frombuffer(raw, dtype=dtype).reshape(shape)
        array = array.astype(dtype.newbyteorder("="))  # a writable native copy
        return array.astype(object) if as_object else array


def load(path):
    """Load a model saved by :func:`save`, running no code from the file.

    Parameters
    ----------
    path : str or path-like
        A file written by :func:`save`.

    Returns
    -------
    model : estimator
        The fitted estimator; its predictions equal those of the saved one
        bit for bit. Settings of the saving machine (``memory``, ``n_jobs``,
        ``verbose``) have their defaults, whatever the file says.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    skdroso.exceptions.ModelFileError
        If the file is not a skdroso model file (a pickle, say), is empty,
        truncated or corrupted, declares sizes it does not have, was written
        by a newer skdroso format, names a type outside skdroso's allow-list,
        or holds parameters or a fitted state that no fit produces (NaN
        weights, shapes that disagree with the parameters). The message says
        which. Sizes are checked before the bytes they describe are read.

    Warns
    -----
    skdroso.exceptions.InconsistentVersionWarning
        If the file was written by another skdroso version.

    See Also
    --------
    save : Write a model file.

    Examples
    --------
    A pickle is refused before anything in it is run:

    >>> import os, pickle, tempfile
    >>> from skdroso.io import load
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = os.path.join(folder, "model.pkl")
    ...     with open(path, "wb") as file:
    ...         pickle.dump({"weights": [1, 2]}, file)
    ...     try:
    ...         load(path)
    ...     except ValueError as exc:
    ...         print(type(exc).__name__, exc)
    ModelFileError Model file '...model.pkl' is not a skdroso model file: it is a
    pickle (or joblib) file. skdroso.io.load never unpickles, ...
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"Model file not found or not a file: '{path}'.")
    where = f"Model file '{path}'"
    with open(path, "rb") as file:
        size = os.fstat(file.fileno()).st_size
        header, length, sha = _read_header(file, size, where)
        payload = _read_payload(file, length, sha, where)
    try:
        model = _Reader(header, payload, where).value(header.get("model"))
    except RecursionError:
        raise ModelFileError(f"{where} nests its entries too deeply.") from None
    if not hasattr(model, "get_params"):
        raise ModelFileError(f"{where} holds no model.")
    written_by = header.get("skdroso_version")
    if written_by != __version__:
        warnings.warn(
            InconsistentVersionWarning(type(model).__name__, __version__, written_by),
            stacklevel=2,
        )
    return model
