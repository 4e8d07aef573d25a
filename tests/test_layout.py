"""The package's folders are its layers, and the flat names it had before still import.

Layers: ``geometry`` < ``components`` < ``loop`` < ``apps`` < ``cli``, with the shared modules at the
top (``_jit``, ``exceptions``, ``_files``, ``_text``) below all of them, and ``validate`` (the checks
of input, which check rotations) between ``geometry`` and ``components``. The old flat paths
(``so3control.scenario``, ``so3control.controllers.base``, ...) are aliases (``so3control._OldNames``):
each gives the very module at the new path, by every form of import.
"""

import ast
import importlib
import importlib.util
import json
import os
import pkgutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import so3control
from so3control.loop import scenario as sc

PACKAGE = Path(so3control.__file__).parent
ROOT = Path(__file__).resolve().parents[1]  # the checkout (the package may be installed elsewhere)
OLD = sorted(so3control._MOVED)
# the shared top modules: 0; the validators check rotations (geometry), below every component
LAYER_RANK = {"geometry": 1, "validate": 1.5, "components": 2, "loop": 3, "apps": 4, "cli": 5}
OPTIONAL = {"rotorpy", "optuna", "dask", "distributed", "pandas", "selenium"}  # extras a module may need


def _import(name):
    """The module ``name``, or a skip when it needs an optional dependency that is not installed."""
    try:
        return importlib.import_module(name)
    except ImportError as e:
        if (e.name or "").split(".")[0] in OPTIONAL:
            pytest.skip(f"{name} needs {e.name}")
        raise


def _package_modules():
    """(module name, path) of every module of the package."""
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        yield ".".join(parts[:-1] if parts[-1] == "__init__" else parts), path


def _old_submodules(old):
    """The old names of a moved subpackage's submodules (so3control.sweep.runner, ...)."""
    new = _import(f"so3control.{so3control._MOVED[old]}.{old}")
    if not hasattr(new, "__path__"):
        return []
    return [f"so3control.{old}.{info.name}" for info in pkgutil.iter_modules(new.__path__)]


@pytest.mark.parametrize("old", OLD)
def test_an_old_path_is_the_module_at_its_new_path(old):
    new_name = f"so3control.{so3control._MOVED[old]}.{old}"
    new = _import(new_name)
    assert importlib.import_module(f"so3control.{old}") is new
    assert getattr(so3control, old) is new
    assert new.__name__ == new.__spec__.name == new_name  # the module keeps its own name and spec
    for sub in _old_submodules(old):
        assert importlib.import_module(sub) is _import(sub.replace(f"so3control.{old}", new_name, 1)), sub


def test_every_form_of_import_of_an_old_path():
    import so3control.controllers.geometric_pd
    import so3control.scenario
    import so3control.sweep.runner
    from so3control import la, scenario
    from so3control.components.controllers import base, geometric_pd
    from so3control.controllers import geometric_pd as old_pd
    from so3control.controllers.base import Controller

    assert so3control.scenario is scenario is sc
    assert la is importlib.import_module("so3control.geometry.la")
    assert Controller is base.Controller is so3control.Controller
    assert so3control.controllers.geometric_pd is old_pd is geometric_pd
    assert importlib.import_module("so3control.sweep.spec") is importlib.import_module("so3control.apps.sweep.spec")
    assert so3control.sweep.runner is importlib.import_module("so3control.apps.sweep.runner")
    assert importlib.util.find_spec("so3control.scenario").origin == sc.__file__
    with pytest.raises(ModuleNotFoundError, match="so3control.controllers.nope"):
        importlib.import_module("so3control.controllers.nope")
    with pytest.raises(AttributeError, match="nope"):
        so3control.nope  # noqa: B018


def test_an_old_name_that_cannot_be_imported(monkeypatch):
    """As a module whose optional dependency is missing: an AttributeError as an attribute (getattr
    with a default gives the default), the ImportError as an import."""
    monkeypatch.setitem(so3control._MOVED, "gone", "apps")
    assert getattr(so3control, "gone", None) is None
    with pytest.raises(ImportError, match="gone"):
        from so3control import gone  # noqa: F401


FRESH = """
import importlib, json, sys, warnings
warnings.simplefilter("error")  # the old names raise no warning
import so3control
lazy = sorted(m for m in sys.modules if m.startswith("so3control.") and m.split(".")[1] in ("apps", "geometry", "loop")
              and m not in ("so3control.geometry", "so3control.loop"))
# old names first, before anything imported their new ones
import so3control.sweep.runner
from so3control.controllers.base import Controller
from so3control import scenario
same = [so3control.sweep.runner is importlib.import_module("so3control.apps.sweep.runner"),
        scenario is importlib.import_module("so3control.loop.scenario"),
        Controller is importlib.import_module("so3control.components.controllers.base").Controller,
        scenario.__spec__.name == "so3control.loop.scenario"]
files = {}
for name, m in list(sys.modules.items()):
    if name.startswith("so3control") and getattr(m, "__file__", None):
        files.setdefault(m.__file__, set()).add(id(m))
print(json.dumps({"lazy": lazy, "same": same, "copies": [f for f, ids in files.items() if len(ids) > 1]}))
"""


def test_old_paths_in_a_fresh_process_load_each_module_once():
    """Importing so3control loads no more than the API needs (the loop's scenario, the apps: only
    when imported); an old path imported first gives the new module, loaded once (no copy under the
    old name), with no warning."""
    p = subprocess.run([sys.executable, "-c", FRESH], capture_output=True, text=True, timeout=300,
                       env=dict(os.environ, PYTHONPATH=str(PACKAGE.parent)))
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert all(out["same"]) and out["copies"] == []
    api = {"so3control.geometry._la", "so3control.geometry.attitude_error", "so3control.geometry.so3",
           "so3control.loop._kernel", "so3control.loop._loop", "so3control.loop._loop_parts",
           "so3control.loop.controller_file", "so3control.loop.metrics", "so3control.loop.results",
           "so3control.loop.simulator"}
    assert set(out["lazy"]) == api  # as before the move: no scenario, settings or apps


USER_FILE_OLD_NAMES = {
    "from so3control import jit\n": "import so3control.la\nfrom so3control import jit\n",
    "from so3control.components.controllers import Controller, Gains\n":
        "from so3control.controllers.base import Controller\nfrom so3control.controllers import Gains\n",
    "from so3control.geometry import la\n": "from so3control import la\n",
}


def test_a_users_file_and_a_toml_type_that_name_the_old_paths_still_run(tmp_path, quiet):
    """examples/my_pd.py as a user wrote it against the flat package (the old paths), and a scenario
    whose ``type`` is an old qualified name, as a results folder records it: both run, and give the
    numbers of the new paths."""
    text = (ROOT / "examples" / "my_pd.py").read_text()
    for new, old in USER_FILE_OLD_NAMES.items():
        assert text.count(new) == 1, new
        text = text.replace(new, old)
    old_file = tmp_path / "my_old_pd.py"
    old_file.write_text(text)
    base = sc.load("paper").with_overrides({"controller.preset": None, "disturbance": []})

    def run(kind):
        return base.with_overrides({"controller.type": kind}).run(dt=1e-3, duration=0.3, log_interval=1e-2)

    mine, example = run(f"{old_file}:MyPD"), run(f"{ROOT / 'examples' / 'my_pd.py'}:MyPD")
    assert mine.success and np.array_equal(mine.data, example.data, equal_nan=True)
    qualified, by_name = run("so3control.controllers.geometric_pd:GeometricPD"), run("geometric_pd")
    assert np.array_equal(qualified.data, by_name.data, equal_nan=True)


def _imports(path, module_level):
    """(line, imported module name) of the package imports in the file at ``path``."""
    tree = ast.parse(path.read_text())
    for node in tree.body if module_level else ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("so3control"):
            if node.module == "so3control" or node.module.split(".")[1:] in ([layer] for layer in LAYER_RANK):
                yield from ((node.lineno, f"{node.module}.{a.name}") for a in node.names)  # a module, maybe
            else:
                yield node.lineno, node.module
        elif isinstance(node, ast.Import):
            yield from ((node.lineno, a.name) for a in node.names if a.name.startswith("so3control"))


def _rank(module):
    parts = module.split(".")
    return LAYER_RANK.get(parts[1], 0) if len(parts) > 1 else 0


# An import from a layer below of one above, inside the function that hands off to it (python-control's
# TimeResponseData.plot): a sampled C law's SIL build. (A result's plot and notebook page are
# registered by the package's __init__, loop.results.PRESENTATION.)
HANDOFFS = {
    ("so3control.loop.scenario_build", "so3control.apps.export.sil"),
}


def test_imports_point_down_the_layers_and_never_through_an_old_path():
    """Every module imports from its own layer or the ones below at import time; an import upward
    is one of the hand-offs above, inside a function; and the package's own code imports every
    module by its new path (the old ones are for users)."""
    upward, old, handoffs, n = [], [], set(), 0
    for module, path in _package_modules():
        if module == "so3control":
            continue
        at_import = set(_imports(path, module_level=True))
        for line, name in _imports(path, module_level=False):
            n += 1
            if so3control._new_name(name) is not None:
                old.append(f"{module}:{line} {name}")
            if _rank(name) > _rank(module):
                if (line, name) in at_import or (module, name) not in HANDOFFS:
                    upward.append(f"{module}:{line} imports {name}")
                handoffs.add((module, name))
    assert n > 300 and old == [] and upward == []
    assert handoffs == HANDOFFS  # each listed hand-off still exists


def _import_graph():
    """module -> the package modules it imports, at any depth of its code: ``from a.b import c``
    imports a.b.c when that is a module (else a.b), over src/so3control."""
    modules = dict(_package_modules())
    graph = {}
    for module, path in modules.items():
        graph[module] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("so3control"):
                names = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in modules else node.module
                         for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names if a.name.startswith("so3control")]
            else:
                continue
            graph[module] |= {n for n in names if n in modules and n != module}
    return graph


def _cycles(graph):
    """The strongly connected components of more than one module (Tarjan's), each a sorted tuple."""
    index, low, stack, on, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(tuple(sorted(comp)))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


# Issue 27: the import graph of src/ is to have no cycle. What is left, all in apps/, to be taken
# apart (the report pages import the apps they draw, which import them back; a flight's spec and its
# parts). Nothing may join it: a cycle with any other module fails.
KNOWN_CYCLE = {"so3control.apps." + m for m in (
    "compare", "flight", "flight.parts", "flight.report", "flight.run", "flight.spec", "html", "html.report",
    "reproduce", "sweep.report", "tune.evaluate", "tune.outputs", "tune.report", "tune.spec", "tune.study")}


def test_the_import_graph_has_no_cycle_but_the_one_being_taken_apart():
    """No two modules import each other, directly or around a circle (imports inside functions too),
    except among the apps issue 27 is taking apart. The ground floor (_jit,
    exceptions, validate, _files, _text, _trust, geometry) is free of cycles; a planted
    `from so3control.loop import scenario` in exceptions.py would make it fail."""
    graph = _import_graph()
    assert sum(map(len, graph.values())) > 300
    cycles = _cycles(graph)
    assert all(set(c) <= KNOWN_CYCLE for c in cycles), [c for c in cycles if not set(c) <= KNOWN_CYCLE]
    planted = {**graph, "so3control.exceptions": graph["so3control.exceptions"] | {"so3control.loop.scenario"}}
    assert any("so3control.exceptions" in c for c in _cycles(planted))  # the check sees a planted one
