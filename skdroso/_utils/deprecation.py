"""Renamed parameters: the old spelling warns for two releases, then goes."""

import warnings

#: Release that deprecates the spellings renamed in it, and the one that removes them.
DEPRECATED_IN, REMOVED_IN = "0.1", "0.3"

#: Default of a deprecated parameter: tells "not passed" from any value.
DEPRECATED = "deprecated"


def renamed(owner, old, old_value, new, new_value, new_default=None):
    """The value of parameter ``new`` where its old name ``old`` may still be used.

    Parameters
    ----------
    owner : str
        What the parameters belong to, for the messages (``"SequentialPRDisplay"``).

    old, new : str
        The old and the new name.

    old_value : object
        The value passed under the old name; :data:`DEPRECATED` when not passed.

    new_value : object
        The value passed under the new name.

    new_default : object, default=None
        The new parameter's default: a ``new_value`` equal to it counts as
        not passed.

    Returns
    -------
    value : object
        ``old_value`` (with a :class:`FutureWarning`) where only the old name
        was used, else ``new_value``.

    Raises
    ------
    TypeError
        Where both names were used.

    Examples
    --------
    >>> import warnings
    >>> from skdroso._utils.deprecation import DEPRECATED, renamed
    >>> renamed("f", "estimator_name", DEPRECATED, "name", "model")
    'model'
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     renamed("f", "estimator_name", "model", "name", None)
    'model'
    >>> print(caught[0].message)
    f: estimator_name= was renamed name= in 0.1 and will be removed in 0.3; pass name='model'.
    """
    if isinstance(old_value, str) and old_value == DEPRECATED:
        return new_value
    if not _is_default(new_value, new_default):
        raise TypeError(
            f"{owner}: pass {new}= only; {old}= is its deprecated old name"
            f" (renamed in {DEPRECATED_IN}, removed in {REMOVED_IN})."
        )
    shown = f"{old_value!r}" if isinstance(old_value, (str, int, float, type(None))) else "..."
    warnings.warn(
        f"{owner}: {old}= was renamed {new}= in {DEPRECATED_IN} and will be removed"
        f" in {REMOVED_IN}; pass {new}={shown}.",
        FutureWarning,
        stacklevel=3,
    )
    return old_value


def _is_default(value, default):
    return value is default or (isinstance(value, str) and value == default)
