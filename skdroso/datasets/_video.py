"""Video files as traversals, read frame by frame through OpenCV."""

from contextlib import contextmanager

import cv2

from .._utils.images import bgr_to_rgb


@contextmanager
def _capture(path):
    capture = cv2.VideoCapture(str(path))
    try:
        yield capture
    finally:
        capture.release()


def can_open(path):
    """Whether OpenCV opens ``path`` as a video with at least one frame."""
    with _capture(path) as capture:
        return capture.isOpened() and capture.grab()


def _count(path):
    # the container's frame count is an estimate for many formats: count
    with _capture(path) as capture:
        n = 0
        while capture.grab():
            n += 1
    return n


def frame_name(index, fps):
    """Name of frame ``index``: its index and, where the video has a frame rate, its time."""
    if fps > 0:
        return f"{index:06d}@{index / fps:.3f}s"
    return f"{index:06d}"


def read_video(path, selection_factory):
    """Frames of a video kept by a selection, in RGB order, and their names.

    Parameters
    ----------
    path : pathlib.Path
        A video file OpenCV opens.
    selection_factory : callable
        ``selection_factory(count)`` returns the
        :class:`~skdroso.datasets._frames.FrameSelection`; ``count()`` gives
        the number of frames.

    Returns
    -------
    frames : list of ndarray
        ``(height, width, 3)`` uint8 RGB arrays (OpenCV decodes videos to
        colour; grey videos come back with three equal channels).
    names : list of str
        ``"{index:06d}@{time:.3f}s"``, index in the video and time
        ``index / fps``; only the index where the file has no frame rate.
    """
    selection = selection_factory(lambda: _count(path))
    frames, names = [], []
    with _capture(path) as capture:
        fps = capture.get(cv2.CAP_PROP_FPS)
        index = 0
        while not selection.done(index):
            if not selection.kept(index):
                # grab without decoding: skipped frames cost no pixels
                if not capture.grab():
                    break
            else:
                ok, frame = capture.read()
                if not ok:
                    break
                frames.append(bgr_to_rgb(frame))
                names.append(frame_name(index, fps))
            index += 1
    return selection.finish(frames, names)
