"""The one docstring template system (skdroso._utils.docstrings) and what it fills.

Every public object's documented ``default=`` is its signature's default, and
DrosoNet's and FlyNet's sources name every parameter in place.
"""

import importlib
import inspect
import pathlib
import re

import numpy as np
import pytest
from numpydoc.docscrape import ClassDoc, FunctionDoc

import skdroso
from skdroso import DrosoNetClassifier, FlyNetClassifier
from skdroso._utils.docstrings import DocTemplate, fill_doc, format_default

PUBLIC_MODULES = [
    "skdroso", "skdroso.datasets", "skdroso.metrics", "skdroso.model_selection",
    "skdroso.preprocessing", "skdroso.sequence", "skdroso.io", "skdroso.onnx",
]


def _public_objects():
    for module_name in PUBLIC_MODULES:
        module = importlib.import_module(module_name)
        for name in getattr(module, "__all__", []):
            obj = getattr(module, name)
            if inspect.isclass(obj) or inspect.isfunction(obj):
                yield f"{module_name}.{name}", obj
                if inspect.isclass(obj):
                    for method_name, method in inspect.getmembers(obj):
                        function = getattr(method, "__func__", method)
                        if (
                            inspect.isfunction(function)
                            and function.__module__.startswith("skdroso")
                            and not method_name.startswith("_")
                        ):
                            yield f"{module_name}.{name}.{method_name}", function


PUBLIC = dict(_public_objects())


def test_a_placeholder_line_becomes_the_entry_indented_like_it():
    template = DocTemplate(size="size : int, default={default}\n    Side, in {units}.")

    @template
    def area(size=3, *, units="cm"):
        """Area.

        Parameters
        ----------
        {size}

        units : {"cm", "m"}, default={default}
            Unit of the side.
        """

    assert "\n        size : int, default=3\n            Side, in {units}.\n" in area.__doc__
    assert '\n        units : {"cm", "m"}, default="cm"\n' in area.__doc__


def test_classes_take_the_defaults_of_init_and_other_braces_stay():
    @fill_doc
    class Model:
        """A model.

        Parameters
        ----------
        {random_state}

        kind : {"a", "b"}, default={default}
            A set in braces, left alone: {"a", "b"}.
        """

        def __init__(self, random_state=None, kind="a"):
            pass

    assert "random_state : int, RandomState instance or None, default=None\n" in Model.__doc__
    assert 'A set in braces, left alone: {"a", "b"}.' in Model.__doc__
    assert '{default}' not in Model.__doc__ and "{random_state}" not in Model.__doc__


def test_an_unknown_placeholder_or_default_is_an_error_at_import():
    with pytest.raises(KeyError, match=r"placeholder \{seed\} with no entry"):
        @fill_doc
        def f(seed=0):
            """F.

            {seed}
            """
    with pytest.raises(KeyError, match="'size', which has no default in the signature"):
        @fill_doc
        def g(size):
            """G.

            size : int, default={default}
            """


def test_missing_docstrings_under_python_OO_are_left_alone():
    def f():
        pass

    assert f.__doc__ is None
    assert fill_doc(f) is f and f.__doc__ is None


def test_extend_adds_entries_without_changing_the_original():
    more = fill_doc.extend(extra="extra : int\n    More.")
    assert "extra" in more.entries and "extra" not in fill_doc.entries
    assert set(fill_doc.entries) <= set(more.entries)


@pytest.mark.parametrize("value, text", [
    ("matches", '"matches"'), (0, "0"), (0.5, "0.5"), (None, "None"), (True, "True"),
    ((64, 32), "(64, 32)"), (np.float32, "np.float32"), (int, "int"),
])
def test_format_default(value, text):
    assert format_default(value) == text


def _documented_types(obj):
    if inspect.isclass(obj):
        doc = ClassDoc(obj, config={"show_class_members": False})
    else:
        doc = FunctionDoc(obj)
    return {parameter.name.lstrip("*"): parameter.type for parameter in doc["Parameters"]}


def test_the_defaults_check_sees_the_public_api():
    assert len(PUBLIC) >= 50
    checked = [
        name for name, obj in PUBLIC.items()
        if obj.__doc__ and "default=" in obj.__doc__
    ]
    assert len(checked) > 30


@pytest.mark.parametrize("name", sorted(PUBLIC))
def test_documented_defaults_are_the_signatures(name):
    obj = PUBLIC[name]
    if obj.__doc__ is None or "Parameters\n" not in obj.__doc__:
        pytest.skip("no Parameters section")
    assert not re.search(r"^\s*\{\w+\}\s*$", obj.__doc__, re.M), "a placeholder was not filled"
    function = obj.__init__ if inspect.isclass(obj) else obj
    signature = inspect.signature(function).parameters
    for parameter, type_text in _documented_types(obj).items():
        for documented in [p.strip() for p in parameter.split(",")]:
            match = re.search(r"default=(.+)$", type_text)
            if documented not in signature or not match:
                continue
            default = signature[documented].default
            if isinstance(default, str) and default == "deprecated":
                continue
            assert match.group(1) == format_default(default), (
                f"{name}: {documented} documented with default={match.group(1)},"
                f" signature default {default!r}"
            )


@pytest.mark.parametrize("cls", [DrosoNetClassifier, FlyNetClassifier])
def test_the_source_names_every_parameter_in_place_and_no_default(cls):
    source = inspect.getsource(cls)
    docstring = source.split('"""')[1]
    for parameter in inspect.signature(cls.__init__).parameters:
        if parameter == "self":
            continue
        assert "{" + parameter + "}" in docstring or f"\n    {parameter} :" in docstring
    assert "{params}" not in docstring
    # the defaults are written in the signature alone
    assert not re.search(r"default=[^{\s]", docstring)
    n_neurons = 192 if cls is DrosoNetClassifier else 64
    assert _documented_types(cls)["n_neurons"] == f"int, default={n_neurons}"


def test_the_package_has_one_template_system():
    """No other substitution idiom is left in skdroso's sources."""
    for path in pathlib.Path(skdroso.__path__[0]).rglob("*.py"):
        text = path.read_text()
        assert not re.search(r"^\s*%\(\w+\)s\s*$", text, re.M), path
        assert "{params}" not in text and "{attributes}" not in text, path
