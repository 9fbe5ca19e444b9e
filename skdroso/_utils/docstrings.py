"""The one docstring template system of skdroso: shared entries, substituted in place.

A docstring names each shared entry where it goes, on a line of its own::

    Parameters
    ----------
    {random_state}

    verbose : int, default={default}
        Written in place; the default comes from the signature.

and the object is decorated with a :class:`DocTemplate` that knows the entry
(:data:`fill_doc` knows the entries shared by the whole package; a module adds
its own with ``fill_doc.extend(name=text)``). Two substitutions, nothing else:

- a line holding only ``{name}`` becomes the entry ``name``, indented like the
  line (an entry is written flush left, its description indented by four
  spaces);
- ``default={default}`` in a parameter line ``name : type, default={default}``
  becomes the default of parameter ``name`` in the signature (of ``__init__``
  for a class), so that no default is written twice.

Any other brace (``{"matches", "queries"}``) is left alone. A placeholder
without an entry, or a ``{default}`` without a default in the signature, is
an error at import time, not a hole in the documentation. Under
``python -OO`` docstrings are ``None`` and objects are returned unchanged.
"""

import inspect
import re
import textwrap

_PLACEHOLDER = re.compile(r"^(?P<indent>[ \t]*)\{(?P<name>\w+)\}[ \t]*$", re.MULTILINE)
_DEFAULT = re.compile(r"^(?P<head>[ \t]*\**(?P<name>\w+) : .*default=)\{default\}", re.MULTILINE)


def format_default(value):
    """The ``default=`` text of a signature default, in numpydoc's spelling.

    Strings take double quotes (``default="matches"``), types their dotted
    name without the module of numpy (``default=np.float32``), anything else
    its ``repr``.

    Parameters
    ----------
    value : object
        A default value from a signature.

    Returns
    -------
    text : str

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._utils.docstrings import format_default
    >>> format_default("matches"), format_default(0.5), format_default(None)
    ('"matches"', '0.5', 'None')
    >>> format_default(np.float32), format_default((64, 32))
    ('np.float32', '(64, 32)')
    """
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, type):
        module = value.__module__
        prefix = "np." if module == "numpy" else ("" if module == "builtins" else module + ".")
        return prefix + value.__qualname__
    return repr(value)


def _signature_defaults(obj):
    function = obj.__init__ if inspect.isclass(obj) else obj
    try:
        parameters = inspect.signature(function).parameters
    except (TypeError, ValueError):  # builtins without a signature
        return {}
    return {
        name: parameter.default
        for name, parameter in parameters.items()
        if parameter.default is not inspect.Parameter.empty
    }


class DocTemplate:
    """A decorator that puts named entries and signature defaults in a docstring.

    Parameters
    ----------
    entries : dict of str to str, default=None
        Entry texts by placeholder name, each written flush left with its
        description indented by four spaces.

    **more : str
        Further entries.

    Examples
    --------
    >>> from skdroso._utils.docstrings import DocTemplate
    >>> template = DocTemplate(size='''size : int, default={default}
    ...     Side of the square.''')
    >>> @template
    ... def area(size=3):
    ...     '''Area of a square.
    ...
    ...     Parameters
    ...     ----------
    ...     {size}
    ...     '''
    ...     return size * size
    >>> print(area.__doc__.strip())  # doctest: +NORMALIZE_WHITESPACE
    Area of a square.
        Parameters
        ----------
        size : int, default=3
            Side of the square.
    """

    def __init__(self, entries=None, /, **more):
        merged = {**(entries or {}), **more}
        self.entries = {name: textwrap.dedent(text).strip("\n") for name, text in merged.items()}

    def extend(self, entries=None, /, **more):
        """A template with these entries added (or replaced).

        Parameters
        ----------
        entries : dict of str to str, default=None
            Entry texts by placeholder name.

        **more : str
            Further entries.

        Returns
        -------
        template : DocTemplate
        """
        return DocTemplate({**self.entries, **(entries or {}), **more})

    def __call__(self, obj):
        """Fill the docstring of ``obj`` in place and return ``obj``."""
        doc = obj.__doc__
        if doc is None:  # python -OO strips docstrings
            return obj
        where = getattr(obj, "__qualname__", repr(obj))
        obj.__doc__ = self.fill(doc, _signature_defaults(obj), where=where)
        return obj

    def fill(self, doc, defaults, *, where="a docstring"):
        """The text ``doc`` with its placeholders and ``{default}`` filled.

        Parameters
        ----------
        doc : str
            A docstring.

        defaults : dict of str to object
            Default of each parameter, as in the signature.

        where : str, default="a docstring"
            What ``doc`` documents, named in the error messages.

        Returns
        -------
        doc : str
        """

        def entry(match):
            name = match.group("name")
            if name not in self.entries:
                raise KeyError(
                    f"the docstring of {where} has a placeholder {{{name}}} with no"
                    f" entry; known entries: {', '.join(sorted(self.entries))}."
                )
            return textwrap.indent(self.entries[name], match.group("indent"))

        def default(match):
            name = match.group("name")
            if name not in defaults:
                raise KeyError(
                    f"the docstring of {where} writes default={{default}} for"
                    f" {name!r}, which has no default in the signature."
                )
            return match.group("head") + format_default(defaults[name])

        return _DEFAULT.sub(default, _PLACEHOLDER.sub(entry, doc))


#: The entries shared by the whole package.
fill_doc = DocTemplate(
    paper_reference="""\
        .. [1] B. Arcanjo, B. Ferrarini, M. Milford, K. D. McDonald-Maier and
           S. Ehsan, "An Efficient and Scalable Collection of Fly-inspired Voting
           Units for Visual Place Recognition in Changing Environments", IEEE
           Robotics and Automation Letters, 2022.""",
    random_state="""\
        random_state : int, RandomState instance or None, default={default}
            Seed of the projection, the initial weights and the order of the
            training samples. Pass an int for reproducible fits: the projection is
            then the same on every machine and numpy version. See the
            ``random_state`` entry of scikit-learn's glossary.""",
    n_jobs="""\
        n_jobs : int, default={default}
            Number of jobs to run in parallel. ``None`` means 1 unless in a
            :obj:`joblib.parallel_config` context. ``-1`` means using all
            processors; 0 is refused. See the ``n_jobs`` entry of scikit-learn's
            glossary. Not stored in model files (:mod:`skdroso.io`): a loaded
            model runs with ``None`` until set again.""",
    classes_="""\
        classes_ : ndarray of shape (n_classes,)
            Place labels, sorted.""",
    n_features_in_="""\
        n_features_in_ : int
            Number of pixels per image seen during fit.""",
    feature_names_in_="""\
        feature_names_in_ : ndarray of shape (`n_features_in_`,)
            Names of features seen during fit, when ``X`` has string column names.""",
)
