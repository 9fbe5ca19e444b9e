"""The import rules of docs/architecture.rst, checked on the source with ast.

Every module of skdroso belongs to a layer and imports only from the layers
its row of the table allows; the numeric core imports nothing outside it; no
private name crosses a package; public subpackages are imported through their
package.
"""

import ast
import pathlib

import pytest

import skdroso

ROOT = pathlib.Path(skdroso.__path__[0])

# The table of docs/architecture.rst: layer -> its units (a subpackage, or a
# top-level module), and the layers each may import from.
LAYERS = {
    "core": {"_core"},
    "utils": {"_utils"},
    "foundation": {"_base", "_version", "exceptions"},
    "beside": {"datasets", "preprocessing", "metrics", "model_selection"},
    "estimators": {"_classifier", "_ensemble", "_region", "_fitted_state", "_progress",
                   "sequence", "skdroso"},
    "applications": {"io", "onnx", "_bench", "_cli", "__main__"},
}
MAY_IMPORT = {
    "core": {"core"},
    "utils": {"utils"},
    "foundation": {"foundation", "utils", "core"},
    "beside": {"utils", "core", "foundation"},  # and their own unit, nothing beside
    "estimators": {"estimators", "beside", "utils", "core", "foundation"},
    "applications": set(LAYERS),
}
# Private packages whose modules are their interface.
PRIVATE_PACKAGES = {"_core", "_utils", "_cli"}
LAYER_OF = {unit: layer for layer, units in LAYERS.items() for unit in units}


def _module_name(root, path):
    parts = path.relative_to(root.parent).with_suffix("").parts
    return ".".join(parts[:-1]) if parts[-1] == "__init__" else ".".join(parts)


def _unit(module):
    """The subpackage or top-level module a dotted name belongs to."""
    parts = module.split(".")
    return parts[0] if len(parts) == 1 else parts[1]


def _package_of(root, module):
    """The subpackage of a module; the top-level modules are one package."""
    parts = module.split(".")
    if len(parts) > 1 and (root / parts[1] / "__init__.py").is_file():
        return parts[1]
    return parts[0]


def _is_module(root, dotted):
    path = root.parent.joinpath(*dotted.split("."))
    return (
        path.with_suffix(".py").is_file()
        or (path / "__init__.py").is_file()
        or path.with_suffix(".c").is_file()  # the C extension
    )


def _imports(root, path):
    """``(line, imported module, imported name or None)`` of every package import.

    A private attribute of an imported module (``model_io._check(...)``)
    counts as an import of that name.
    """
    module = _module_name(root, path)
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    tree = ast.parse(path.read_text(), filename=str(path))
    modules = {}  # local name -> the skdroso module it is bound to
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == root.name:
                    modules[alias.asname or alias.name] = alias.name
                    yield node.lineno, alias.name, None
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: package.count(".") + 2 - node.level]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != root.name:
                continue
            for alias in node.names:
                submodule = f"{target}.{alias.name}"
                if _is_module(root, submodule):  # from . import io: the module itself
                    modules[alias.asname or alias.name] = submodule
                    yield node.lineno, submodule, None
                else:
                    yield node.lineno, target, alias.name
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in modules
        ):
            yield node.lineno, modules[node.value.id], node.attr


def violations(root):
    """Every breach of the rules in the package at ``root``, by rule."""
    found = {rule: [] for rule in ("layer", "unknown", "core", "private", "deep")}
    for path in sorted(root.rglob("*.py")):
        source = _module_name(root, path)
        if _unit(source) not in LAYER_OF:
            found["unknown"].append(f"{source} belongs to no layer")
            continue
        layer = LAYER_OF[_unit(source)]
        for line, target, name in _imports(root, path):
            where = f"{path.relative_to(root.parent)}:{line}: {target}"
            imported = _unit(target)
            if imported != _unit(source) and imported in LAYER_OF:
                if LAYER_OF[imported] not in MAY_IMPORT[layer]:
                    found["layer"].append(f"{where} ({layer} imports {LAYER_OF[imported]})")
            if layer == "core" and _unit(target) != "_core":
                found["core"].append(where)
            other_package = _package_of(root, source) != _package_of(root, target)
            if other_package and name and name.startswith("_") and not name.startswith("__"):
                found["private"].append(f"{where}.{name}")
            if (
                other_package
                and _package_of(root, target) not in (root.name, *PRIVATE_PACKAGES)
                and target.count(".") > 1
            ):
                found["deep"].append(where)
    return found


FOUND = violations(ROOT)


def test_the_rules_see_the_whole_package():
    sources = list(ROOT.rglob("*.py"))
    units = {_unit(_module_name(ROOT, path)) for path in sources}
    assert len(sources) > 40 and units >= {"_core", "_utils", "_cli", "metrics"}
    assert sum(1 for path in sources for _ in _imports(ROOT, path)) > 150


@pytest.mark.parametrize("rule, what", [
    ("unknown", "every module is in a layer of docs/architecture.rst (add new ones"
                " to its table and to LAYERS here)"),
    ("layer", "imports point down the layers of docs/architecture.rst"),
    ("core", "skdroso/_core imports nothing of skdroso outside _core"),
    ("private", "no private name is imported from another package: make it public"
                " in its package, or move it"),
    ("deep", "a public subpackage is imported through its package, not its modules"),
])
def test_the_import_rules_hold(rule, what):
    assert not FOUND[rule], what + ":\n" + "\n".join(FOUND[rule])


def test_datasets_metrics_and_preprocessing_import_no_estimator():
    for package in ("datasets", "metrics", "preprocessing", "model_selection"):
        assert not MAY_IMPORT[LAYER_OF[package]] & {"estimators", "applications"}
        assert LAYER_OF[package] not in MAY_IMPORT["core"] | MAY_IMPORT["utils"]


def test_the_checker_finds_each_kind_of_breach(tmp_path):
    """The rules are not vacuous: a package that breaks each is caught."""
    root = tmp_path / "skdroso"
    files = {
        "__init__.py": "from ._classifier import Model\n",
        "_classifier.py": "from ._core.encoding import encode\nclass Model: pass\n"
                          "class _Base: pass\n",
        "_core/__init__.py": "",
        "_core/encoding.py": "from .._base import helper\ndef encode(): pass\n",
        "_base.py": "def helper(): pass\n",
        "metrics/__init__.py": "from ._score import score\n",
        "metrics/_score.py": "from .._classifier import _Base\ndef score(): pass\n",
        "onnx/__init__.py": "from ..metrics._score import score\n",
        "_cli/__init__.py": "from .. import io as model_io\nmodel_io._check('m')\n",
        "io.py": "def _check(path): pass\n",
        "_new_module.py": "",
    }
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    found = violations(root)
    assert found["unknown"] == ["skdroso._new_module belongs to no layer"]
    assert found["core"] == ["skdroso/_core/encoding.py:1: skdroso._base"]
    assert found["private"] == [
        "skdroso/_cli/__init__.py:2: skdroso.io._check",
        "skdroso/metrics/_score.py:1: skdroso._classifier._Base",
    ]
    assert found["deep"] == ["skdroso/onnx/__init__.py:1: skdroso.metrics._score"]
    assert sorted(found["layer"]) == [
        "skdroso/_core/encoding.py:1: skdroso._base (core imports foundation)",
        "skdroso/metrics/_score.py:1: skdroso._classifier (beside imports estimators)",
    ]


def test_every_package_exports_a_sorted_all():
    """Each package's ``__init__`` re-exports its names in a sorted ``__all__``."""
    for init in sorted(ROOT.rglob("__init__.py")):
        tree = ast.parse(init.read_text())
        exported = [
            [element.value for element in node.value.elts]
            for node in tree.body
            if isinstance(node, ast.Assign)
            and any(getattr(target, "id", None) == "__all__" for target in node.targets)
        ]
        where = init.relative_to(ROOT.parent)
        if init.parent.name in ("_core", "_utils"):  # no re-exports: modules are used
            assert not exported, where
            continue
        assert len(exported) == 1, f"{where} has no __all__"
        assert exported[0] == sorted(exported[0]), f"{where}: __all__ is not sorted"
