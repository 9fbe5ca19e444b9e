"""Folders of images as traversals: route order, sub-ranges and pairing."""

import os
import re
from numbers import Integral
from fnmatch import fnmatchcase
from pathlib import Path

import numpy as np
from sklearn.utils import Bunch
from sklearn.utils._param_validation import Interval, StrOptions, validate_params

from .._utils.images import IMAGE_EXTENSIONS, bgr_to_rgb, read_image
from ._frames import FrameSelection
from ._rosbag import is_bag, read_bag
from ._video import can_open, read_video



def _natural_key(name):
    """Sort key under which ``img2`` comes before ``img10``."""
    parts = re.split(r"(\d+)", name)
    return [int(p) if p.isdigit() else p.casefold() for p in parts], name


def _list_images(folder, pattern):
    """File names of the images in ``folder``, in natural order."""
    folder = Path(folder)
    if not folder.exists():
        raise FileNotFoundError(f"Traversal folder does not exist: '{folder}'.")
    if not folder.is_dir():
        raise NotADirectoryError(f"Traversal path is not a folder: '{folder}'.")
    files = [entry.name for entry in os.scandir(folder) if entry.is_file()]
    if not files:
        raise ValueError(f"Traversal folder is empty: '{folder}'.")
    if pattern is None:
        names = [f for f in files if Path(f).suffix.lower() in IMAGE_EXTENSIONS]
        wanted = "an image extension (" + ", ".join(IMAGE_EXTENSIONS) + ")"
    else:
        names = [f for f in files if fnmatchcase(f, pattern)]
        wanted = f"the pattern '{pattern}'"
    if not names:
        raise ValueError(
            f"No file in '{folder}' matches {wanted}; it holds {len(files)} "
            f"other file(s), e.g. '{sorted(files)[0]}'."
        )
    return sorted(names, key=_natural_key)


def _as_slice(places):
    if isinstance(places, range):
        return slice(places.start, places.stop, places.step)
    return slice(None) if places is None else places


def _read_all(folder, names, return_paths):
    paths = [Path(folder) / name for name in names]
    if return_paths:
        return paths
    return [bgr_to_rgb(read_image(path)) for path in paths]


_FOLDER = [str, os.PathLike]
_PLACES = [slice, range, None]


@validate_params(
    {
        "path": _FOLDER,
        "pattern": [str, None],
        "places": _PLACES,
        "return_paths": ["boolean"],
        "topic": [str, None],
        "step": [Interval(Integral, 1, None, closed="left")],
    },
    prefer_skip_nested_validation=True,
)
def load_traversal(
    path, *, pattern=None, places=None, return_paths=False, topic=None, step=1
):
    """Read a traversal: a folder of images, a ROS bag or a video, in route order.

    A folder's route order is the natural sort of the file names (``img2``
    before ``img10``, case ignored), the usual way frames are numbered. A bag
    or a video is read in recording order, as a stream: only the frames kept
    are decoded, and reading stops after the last one, so memory grows with
    the frames kept, not with the recording.

    Parameters
    ----------
    path : str or path-like
        What to read:

        - a folder of images (sub-folders are not searched);
        - a ROS 1 bag (``.bag``) or a ROS 2 bag (its folder with
          ``metadata.yaml``, or one ``.db3`` or ``.mcap`` file), read with
          the ``rosbags`` library (``pip install 'skdroso[ros]'``; no ROS
          installation needed). ``sensor_msgs/Image`` topics in the encodings
          mono8, mono16, rgb8, bgr8, rgba8, bgra8, rgb16, bgr16, rgba16,
          bgra16, 8UC1, 8UC3, 8UC4, 16UC1, 16UC3, 16UC4 (3 and 4 channel
          OpenCV types read as BGR, as cv_bridge reads them), and
          ``sensor_msgs/CompressedImage`` topics (JPEG, PNG, any format
          ``cv2.imdecode`` reads);
        - any other file is opened as a video by OpenCV (mp4, avi, mkv, ...:
          what the installed OpenCV's backends decode).

    pattern : str, default=None
        Folders only: glob matched (case-sensitively) against the file names,
        e.g. ``"*.png"``. None takes every file with an image extension
        (bmp, jpeg, jpg, pgm, png, ppm, tif, tiff; case ignored).

    places : slice or range, default=None
        Which frames to read, by position among those ``step`` keeps, e.g.
        ``range(1000, 2000)``; the others are not decoded. None reads all.

    return_paths : bool, default=False
        Folders only: return the file paths instead of reading the images.

    topic : str, default=None
        Bags only: the image topic to read, e.g. ``"/camera/image_raw"``.
        None takes the bag's only image topic (an error lists them where
        there are several).

    step : int, default=1
        Keep every ``step``-th frame (image, message or video frame): the
        first, the ``step + 1``-th, and so on.

    Returns
    -------
    images : list of ndarray, or list of pathlib.Path
        The images with their bit depth kept (uint8 or uint16), colour in RGB
        or RGBA channel order, grey as 2-D arrays; or, for folders with
        ``return_paths=True``, their paths. Either is valid input to
        :class:`~skdroso.preprocessing.ImagePreprocessor`. Video frames are
        ``(height, width, 3)`` uint8 RGB (OpenCV decodes videos to colour).

    names : list of str
        In the same order: the file names of a folder; for a bag, each
        message's header time stamp as ``"seconds.nanoseconds"`` (the bag's
        receive time where the stamp is unset); for a video,
        ``"{index:06d}@{time:.3f}s"``, the frame's index in the file and its
        time ``index / fps`` (the index only where the file has no frame
        rate).

    Raises
    ------
    FileNotFoundError
        If the path does not exist.
    NotADirectoryError
        If it is a file that is neither a bag nor a video OpenCV opens.
    ImportError
        If it is a bag and ``rosbags`` is not installed.
    ValueError
        If a folder is empty or no file matches; ``places`` selects nothing;
        an image cannot be decoded (the message names the file or message);
        a bag lacks ``topic`` (the message lists its image topics), the topic
        is not an image topic, or an image's encoding is not supported (the
        message names it); or an option does not apply to this kind of path.

    See Also
    --------
    load_traversal_pair : Two folders paired into reference and query sets.

    Examples
    --------
    >>> import tempfile, cv2, numpy as np
    >>> from skdroso.datasets import load_traversal
    >>> tmp = tempfile.TemporaryDirectory()
    >>> for i in (10, 2, 1):
    ...     _ = cv2.imwrite(f"{tmp.name}/img{i}.png", np.full((4, 6), i, np.uint8))
    >>> images, names = load_traversal(tmp.name)
    >>> names
    ['img1.png', 'img2.png', 'img10.png']
    >>> images[2].shape, int(images[2][0, 0])
    ((4, 6), 10)

    A video, every second frame (a ROS bag reads the same way, with
    ``topic=``; see the "On the robot" page):

    >>> video = cv2.VideoWriter(f"{tmp.name}/drive.mkv", cv2.VideoWriter_fourcc(*"FFV1"),
    ...                         10, (8, 6))
    >>> for i in range(5):
    ...     _ = video.write(np.full((6, 8, 3), 40 * i, np.uint8))
    >>> video.release()
    >>> frames, names = load_traversal(f"{tmp.name}/drive.mkv", step=2)
    >>> names
    ['000000@0.000s', '000002@0.200s', '000004@0.400s']
    >>> frames[1].shape, int(frames[1][0, 0, 0])
    ((6, 8, 3), 80)
    >>> tmp.cleanup()
    """
    path = Path(path)
    if not path.exists():
        kind = "file" if path.suffix else "folder"  # drive.bag or drive.mp4 are files
        raise FileNotFoundError(f"Traversal {kind} does not exist: '{path}'.")
    bag = is_bag(path)
    if bag or not path.is_dir():
        return _load_recording(path, bag, pattern, places, return_paths, topic, step)
    if topic is not None:
        raise ValueError(f"topic={topic!r} is for ROS bags; '{path}' is a folder of images.")
    names = _list_images(path, pattern)[::step][_as_slice(places)]
    if not names:
        raise ValueError(f"places={places!r} selects no image of '{path}'.")
    return _read_all(path, names, return_paths), names


def _load_recording(path, bag, pattern, places, return_paths, topic, step):
    """A bag or a video: the streaming half of :func:`load_traversal`."""
    if not bag and (path.suffix.lower() in IMAGE_EXTENSIONS or not can_open(path)):
        raise NotADirectoryError(
            f"Traversal path is not a folder, a ROS bag (.bag, .db3, .mcap or a"
            f" folder with metadata.yaml) or a video OpenCV can open: '{path}'."
        )
    kind = "ROS bag" if bag else "video"
    if pattern is not None or return_paths:
        option = f"pattern={pattern!r}" if pattern is not None else "return_paths=True"
        raise ValueError(f"{option} is for folders of images; '{path}' is a {kind}.")
    if topic is not None and not bag:
        raise ValueError(f"topic={topic!r} is for ROS bags; '{path}' is a {kind}.")

    def selection(count):
        return FrameSelection(_as_slice(places), step, count)

    if bag:
        images, names = read_bag(path, topic, selection)
    else:
        images, names = read_video(path, selection)
    if not images:
        raise ValueError(f"places={places!r} and step={step} select no frame of '{path}'.")
    return images, names


def _pair_by_name(reference, ref_names, query, query_names, selected):
    unknown = sorted(set(query_names) - set(ref_names), key=_natural_key)
    if unknown:
        raise ValueError(
            f"{len(unknown)} query image name(s) of '{query}' have no reference "
            f"image of the same name in '{reference}', e.g. {unknown[:3]}; use "
            "pairing='index' for traversals aligned by position."
        )
    position = {name: i for i, name in enumerate(ref_names)}
    chosen = set(selected)
    paired = [name for name in query_names if position[name] in chosen]
    if not paired:
        raise ValueError(
            f"No query image of '{query}' shares a name with the selected "
            "reference places."
        )
    return paired, np.array([position[name] for name in paired])


@validate_params(
    {
        "reference": _FOLDER,
        "query": _FOLDER,
        "pattern": [str, None],
        "pairing": [StrOptions({"name", "index"})],
        "places": _PLACES,
        "tolerance": [Interval(Integral, 0, None, closed="left")],
        "return_paths": ["boolean"],
    },
    prefer_skip_nested_validation=True,
)
def load_traversal_pair(
    reference,
    query,
    *,
    pattern=None,
    pairing="name",
    places=None,
    tolerance=0,
    return_paths=False,
):
    """Read a reference and a query traversal with their place labels.

    Each reference image is one place; its label is its position in the
    route order of the whole reference folder (0, 1, ...). Each query image
    gets the label of the reference place it was taken at.

    Parameters
    ----------
    reference, query : str or path-like
        The two folders (see :func:`load_traversal`).

    pattern : str, default=None
        Glob for the file names of both folders; None takes image extensions.

    pairing : {"name", "index"}, default="name"
        How query images are matched to places. ``"name"``: by file name,
        e.g. Nordland, where ``images-00010.png`` is the same place in summer
        and winter; every query name must exist in the reference folder
        (reference places without a query image are allowed). ``"index"``: by
        position in route order, e.g. Corridor; both folders must hold the
        same number of images.

    places : slice or range, default=None
        Reference places to take, by position, e.g. ``range(1000, 2000)``;
        only the paired query images are taken, and only these files are read.
        Labels keep their position in the whole traversal (1000, ..., 1999).

    tolerance : int, default=0
        Frame tolerance of the data set (``|predicted - true|`` places that still
        count as correct), stored for the evaluation; nothing here uses it.

    return_paths : bool, default=False
        Return file paths instead of images.

    Returns
    -------
    data : :class:`~sklearn.utils.Bunch`
        With ``X_reference``, ``y_reference``, ``X_query``, ``y_query``
        (images or paths, and int label arrays), ``names_reference``,
        ``names_query`` (file names), ``tolerance`` and ``pairing``.

    Raises
    ------
    ValueError
        If the traversals cannot be paired: unknown query names, different
        counts under index pairing, or no query image for the chosen places;
        and for every error of :func:`load_traversal`.

    Examples
    --------
    >>> import tempfile, cv2, numpy as np
    >>> from pathlib import Path
    >>> from skdroso.datasets import load_traversal_pair
    >>> tmp = tempfile.TemporaryDirectory()
    >>> root = Path(tmp.name)
    >>> for season in ("summer", "winter"):
    ...     (root / season).mkdir()
    ...     for i in range(5):
    ...         name = str(root / season / f"images-{i:05d}.png")
    ...         _ = cv2.imwrite(name, np.full((4, 6), i, np.uint8))
    >>> data = load_traversal_pair(root / "summer", root / "winter",
    ...                            places=range(1, 4), tolerance=1)
    >>> data.y_reference, data.y_query, data.names_query[0]
    (array([1, 2, 3]), array([1, 2, 3]), 'images-00001.png')
    >>> tmp.cleanup()
    """
    ref_names = _list_images(reference, pattern)
    query_names = _list_images(query, pattern)
    selected = range(len(ref_names))[_as_slice(places)]
    if not selected:
        raise ValueError(f"places={places!r} selects no image of '{reference}'.")
    if pairing == "index":
        if len(query_names) != len(ref_names):
            raise ValueError(
                f"pairing='index' needs as many query as reference images: "
                f"'{query}' holds {len(query_names)}, '{reference}' holds "
                f"{len(ref_names)}."
            )
        query_names = [query_names[i] for i in selected]
        y_query = np.array(selected)
    else:
        query_names, y_query = _pair_by_name(
            reference, ref_names, query, query_names, selected
        )
    ref_names = [ref_names[i] for i in selected]
    return Bunch(
        X_reference=_read_all(reference, ref_names, return_paths),
        y_reference=np.array(selected),
        X_query=_read_all(query, query_names, return_paths),
        y_query=y_query,
        names_reference=ref_names,
        names_query=query_names,
        tolerance=tolerance,
        pairing=pairing,
    )
