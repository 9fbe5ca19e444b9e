"""Destinations of the files skdroso writes."""

import os
from pathlib import Path


def check_model_destination(path):
    """Refuse a destination :func:`skdroso.io.save` cannot write, naming the user's path.

    ``save`` calls it first, and the command line before any work (``train``
    before fitting, ``tune`` before the search), so that a typo in a folder
    costs nothing and the message never names the temporary file of the
    atomic write.

    Parameters
    ----------
    path : str or path-like
        The model file to write.

    Raises
    ------
    ValueError
        Where the path is empty.
    IsADirectoryError
        Where it names a folder.
    FileNotFoundError
        Where its folder does not exist.
    """
    text = os.fspath(path)
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    if not text:
        raise ValueError("The model file path is empty: pass a file name such as 'route.skdroso'.")
    path = Path(text)
    if path.is_dir() or text.endswith(("/", os.sep)):
        raise IsADirectoryError(
            f"'{text}' names a folder, not a model file: pass a file path inside it,"
            f" such as '{path / 'model.skdroso'}'."
        )
    folder = path.parent
    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        raise FileNotFoundError(
            f"Cannot write the model file '{text}': its folder '{folder}' {what}."
            " Create the folder first, or choose another path."
        )
