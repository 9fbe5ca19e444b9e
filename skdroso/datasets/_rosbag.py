"""ROS 1 and ROS 2 bags as traversals, read with the ``rosbags`` library.

``rosbags`` is pure Python and needs no ROS installation; it is the optional
``ros`` extra (``pip install skdroso[ros]``). Messages are read as a stream:
only the kept ones are deserialised and decoded.
"""

from pathlib import Path

import cv2
import numpy as np

from .._utils.images import bgr_to_rgb

BAG_SUFFIXES = (".bag", ".db3", ".mcap")
IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
IMAGE_TYPES = (IMAGE_TYPE, COMPRESSED_TYPE)

# encoding -> (dtype, channels, channel order); sensor_msgs/image_encodings.h
# names, and OpenCV's type names with cv_bridge's reading (3 or 4 channels: BGR)
ENCODINGS = {
    "mono8": (np.uint8, 1, None),
    "8UC1": (np.uint8, 1, None),
    "mono16": (np.uint16, 1, None),
    "16UC1": (np.uint16, 1, None),
    "rgb8": (np.uint8, 3, "rgb"),
    "bgr8": (np.uint8, 3, "bgr"),
    "8UC3": (np.uint8, 3, "bgr"),
    "rgba8": (np.uint8, 4, "rgb"),
    "bgra8": (np.uint8, 4, "bgr"),
    "8UC4": (np.uint8, 4, "bgr"),
    "rgb16": (np.uint16, 3, "rgb"),
    "bgr16": (np.uint16, 3, "bgr"),
    "16UC3": (np.uint16, 3, "bgr"),
    "rgba16": (np.uint16, 4, "rgb"),
    "bgra16": (np.uint16, 4, "bgr"),
    "16UC4": (np.uint16, 4, "bgr"),
}


def is_bag(path):
    """Whether ``path`` is a ROS bag: a ``.bag``, ``.db3`` or ``.mcap`` file, or a ROS 2 bag folder."""
    path = Path(path)
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix.lower() in BAG_SUFFIXES


def _rosbags():
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise ImportError(
            "Reading ROS bags needs the 'rosbags' package: pip install 'skdroso[ros]'"
            " (or pip install rosbags; no ROS installation is needed)."
        ) from None
    return AnyReader, Stores, get_typestore


def decode_image(msg, where):
    """A ``sensor_msgs/Image`` message as an array in RGB(A) order (grey: 2-D).

    Parameters
    ----------
    msg : sensor_msgs/msg/Image
        Deserialised message.
    where : str
        Names the message in errors.

    Returns
    -------
    image : ndarray of shape (height, width) or (height, width, channels)
        uint8 or uint16.
    """
    encoding = msg.encoding
    if encoding not in ENCODINGS:
        raise ValueError(
            f"{where} has the image encoding '{encoding}', which skdroso cannot read;"
            f" supported: {', '.join(ENCODINGS)}. Convert the topic first (e.g. debayer"
            " with image_proc), or publish mono8/rgb8/bgr8."
        )
    dtype, channels, order = ENCODINGS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    row_bytes = width * channels * np.dtype(dtype).itemsize
    data = np.asarray(msg.data, dtype=np.uint8)
    if height == 0 or width == 0 or step < row_bytes or data.size < height * step:
        raise ValueError(
            f"{where} is not a valid {encoding} image: {height}x{width} pixels with"
            f" rows of {step} bytes (at least {row_bytes} needed) and {data.size}"
            " bytes of data."
        )
    rows = data[: height * step].reshape(height, step)[:, :row_bytes]
    if np.dtype(dtype).itemsize > 1:
        wire = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
        rows = np.ascontiguousarray(rows).view(wire).astype(dtype)
    image = np.ascontiguousarray(rows).reshape(height, width, channels)
    if channels == 1:
        return image[:, :, 0]
    return bgr_to_rgb(image) if order == "bgr" else image


def decode_compressed(msg, where):
    """A ``sensor_msgs/CompressedImage`` message (JPEG, PNG, ...) as an RGB(A) or grey array."""
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if image is None:
        raise ValueError(
            f"{where} (format '{msg.format}') cannot be decoded by OpenCV; JPEG, PNG"
            " and the other formats of cv2.imdecode are supported (compressedDepth"
            " images are not)."
        )
    return bgr_to_rgb(image)


def stamp_name(msg, timestamp):
    """The message's header stamp as ``"seconds.nanoseconds"``; the bag's receive time when unset."""
    stamp = getattr(getattr(msg, "header", None), "stamp", None)
    ns = int(stamp.sec) * 10**9 + int(stamp.nanosec) if stamp is not None else 0
    if ns == 0:
        ns = int(timestamp)
    return f"{ns // 10**9}.{ns % 10**9:09d}"


def _image_topics(reader):
    return sorted({c.topic for c in reader.connections if c.msgtype in IMAGE_TYPES})


def _connections(reader, topic, path):
    images = _image_topics(reader)
    listing = ", ".join(f"'{t}'" for t in images) if images else "none"
    if topic is None:
        if len(images) != 1:
            raise ValueError(
                f"The bag '{path}' has {len(images)} image topics ({listing}); pass"
                " topic= to choose one."
            )
        topic = images[0]
    connections = [c for c in reader.connections if c.topic == topic]
    if not connections:
        raise ValueError(
            f"The bag '{path}' has no topic '{topic}'; its image topics are: {listing}."
        )
    types = sorted({c.msgtype for c in connections})
    if not set(types) <= set(IMAGE_TYPES):
        raise ValueError(
            f"Topic '{topic}' of '{path}' carries {', '.join(types)}, not"
            f" sensor_msgs/Image or sensor_msgs/CompressedImage; the bag's image"
            f" topics are: {listing}."
        )
    return topic, connections


def read_bag(path, topic, selection_factory):
    """Images of one topic of a bag kept by a selection, and their time stamps.

    Parameters
    ----------
    path : pathlib.Path
        A ROS 1 ``.bag``, a ROS 2 bag folder, or a ``.db3`` or ``.mcap`` file.
    topic : str or None
        An image topic; None takes the bag's only image topic.
    selection_factory : callable
        ``selection_factory(count)`` returns the frame selection.

    Returns
    -------
    images : list of ndarray
    names : list of str
    """
    AnyReader, Stores, get_typestore = _rosbags()
    path = Path(path)
    ros1 = path.suffix.lower() == ".bag"
    # used only where the bag does not embed its message definitions
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    try:
        reader = AnyReader([path], default_typestore=store)
        reader.open()
    except Exception as exc:  # rosbags raises its own error types per format
        if isinstance(exc, (ImportError, MemoryError)):
            raise
        raise ValueError(f"'{path}' cannot be read as a ROS bag: {exc}") from exc
    try:
        topic, connections = _connections(reader, topic, path)
        n_messages = sum(c.msgcount for c in connections)
        selection = selection_factory(lambda: n_messages)
        images, names = [], []
        for index, (connection, timestamp, raw) in enumerate(
            reader.messages(connections=connections)
        ):
            if selection.done(index):
                break
            if not selection.kept(index):
                continue  # never deserialised
            msg = reader.deserialize(raw, connection.msgtype)
            where = f"Message {index} of topic '{topic}' in '{path}'"
            if connection.msgtype == IMAGE_TYPE:
                images.append(decode_image(msg, where))
            else:
                images.append(decode_compressed(msg, where))
            names.append(stamp_name(msg, timestamp))
    finally:
        reader.close()
    return selection.finish(images, names)
