"""What code a file may make so3control run: the rule, in one place.

    A file you are given (scenario, suite, sweep, tune, flight) can run only so3control's own
    components, those of installed plugins (entry points ``so3control.<slot>``), and ``.py`` files in
    its own folder; a ``.py`` file anywhere else runs only under ``--allow-code PATH``, and a
    ``module:Class`` that no plugin declares is refused before anything is imported.

Two checks make it so, both before any import:

- ``locate_code`` (called by ``_files.parse_toml`` on every file it parses): each string of the file
  that names a ``file.py:Class`` is resolved against the *file's* folder (not the current directory),
  symbolic links followed, and must lie in that folder's tree or under a root the user allowed
  (``allow_code``, the CLI's ``--allow-code``); it is rewritten to the absolute path, so whatever the
  spec is handed to next (an override, a worker, a saved spec) names the file that was checked.
- ``module_allowed`` (called by ``components._user.load_class``): a ``module:Class`` is imported only
  when the module is so3control's own, the value of an installed entry point of the slot's group,
  or a user's file already loaded by its path; anything else is refused without importing it.

Names given from Python (``Scenario.from_dict``, ``make_controller("path/to/mine.py:Mine", J)``) are
the caller's own code: a ``.py`` path there is the caller's choice, resolved against the current
directory as Python resolves a script's path; a ``module:Class`` obeys the entry-point rule wherever
it comes from.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
from pathlib import Path

from so3control.exceptions import InputError

ENTRY_POINT_PREFIX = "so3control."  # the entry-point group of a slot: so3control.controllers, ...
CODE_REFERENCE = re.compile(r"^(?P<path>[^\n\r\0]+\.py):(?P<cls>[A-Za-z_][A-Za-z0-9_]*)$")

_ALLOWED: list[Path] = []  # roots under which a file may name .py files anywhere (``--allow-code``)
_USER_MODULES: dict[str, Path] = {}  # module name -> the user's file it was loaded from, by path
_NO_CODE: list[str] = []  # while not empty: the reason no user's .py file may be loaded (``no_code``)


def allow_code(*paths) -> tuple[Path, ...]:
    """Let files name ``.py`` files under each of ``paths`` (folders or files) as well as in their own
    folder: the Python form of ``so3control ... --allow-code PATH``. Returns every root allowed now."""
    for p in paths:
        if not isinstance(p, (str, os.PathLike)) or not str(p).strip():
            raise InputError(f"`--allow-code` needs a path to a folder or a .py file, got {p!r}")
        root = Path(p).expanduser().resolve()
        if not root.exists():
            raise InputError(f"`--allow-code {p}`: no such file or folder; give the folder that holds your .py files")
        if root not in _ALLOWED:
            _ALLOWED.append(root)
    return tuple(_ALLOWED)


def allowed_roots() -> tuple[Path, ...]:
    return tuple(_ALLOWED)


def reset_allowed() -> None:
    """Forget every root ``allow_code`` added (the process's default: only a file's own folder)."""
    _ALLOWED.clear()


@contextlib.contextmanager
def no_code(why: str):
    """While inside: no user's ``.py`` file is loaded unless it lies under an allowed root (a report
    rebuilt from a folder someone shared draws what the folder holds; it runs none of its code)."""
    _NO_CODE.append(why)
    try:
        yield
    finally:
        _NO_CODE.pop()


def check_file_load(path: Path, what: str) -> None:
    """An InputError when ``path``, a user's file, may not be loaded now (inside ``no_code``)."""
    if _NO_CODE and path.name and not any(_inside(path, root) for root in _ALLOWED):
        raise InputError(f"`{what}.type` names {str(path)!r}: {_NO_CODE[-1]} runs no .py file it names; pass "
                         f"--allow-code {path.parent} if you trust it (nothing was imported)")


def _inside(path: Path, root: Path) -> bool:
    return path == root or path.is_relative_to(root)


def locate_code(raw, folder: Path, source: str):
    """``raw`` (a parsed file) with every ``file.py:Class`` string resolved against ``folder``, the
    file's own folder, and checked to lie in its tree or under an allowed root; an InputError in one
    line, naming the key, the file and the fix, for any that does not. Nothing is imported or read."""
    own = Path(folder).resolve()

    def walk(node, where):
        if isinstance(node, dict):
            return {k: walk(v, f"{where}.{k}" if where else str(k)) for k, v in node.items()}
        if isinstance(node, list):
            return [walk(v, f"{where}[{i}]") for i, v in enumerate(node)]
        if isinstance(node, str):
            m = CODE_REFERENCE.match(node)
            if m:
                return f"{_checked_path(m['path'], own, where, source)}:{m['cls']}"
        return node

    return walk(raw, "")


def _checked_path(text: str, own: Path, where: str, source: str) -> Path:
    p = Path(text).expanduser()
    try:
        full = (p if p.is_absolute() else own / p).resolve()
    except (OSError, RuntimeError, ValueError) as e:  # a symlink loop, a name the system refuses
        raise InputError(f"`{where}` in {source}: cannot resolve {text!r} ({e}); give a .py file in {own}") from None
    if _inside(full, own) or any(_inside(full, root) for root in _ALLOWED):
        return full
    raise InputError(f"`{where}` in {source} names {text!r}, outside the file's folder {own}: a file may run only "
                     f"the .py files of its own folder; move it there, or pass --allow-code {full.parent} if you "
                     "trust it (nothing was imported)")


def entry_point_values(slot: str) -> dict[str, str]:
    """The installed plugins of a slot: {'module:Class': entry point name} of the group
    ``so3control.<slot>`` (read from the installed packages' metadata; nothing is imported)."""
    from importlib.metadata import entry_points

    return {" ".join(ep.value.split()): ep.name for ep in entry_points(group=ENTRY_POINT_PREFIX + slot)}


def is_own_module(module: str) -> bool:
    """Whether ``module`` is one of so3control's own modules (not a program's entry, ``__main__``)."""
    parts = module.split(".")
    return parts[0] == "so3control" and "__main__" not in parts


def module_allowed(module: str, spec: str, slot: str) -> bool:
    """Whether the ``module`` of ``spec`` ('module:Class') may be imported for ``slot``: so3control's
    own, an installed plugin of the slot, or a user's file already loaded by its path."""
    return is_own_module(module) or module in _USER_MODULES or spec in entry_point_values(slot)


def refusal(spec: str, module: str, slot: str, what: str) -> InputError:
    return InputError(
        f"`{what}.type` {spec!r}: module {module!r} is neither so3control's nor an installed plugin's, so it was "
        f"not imported; a package offers a component by an entry point in group {ENTRY_POINT_PREFIX + slot!r} "
        "(its pyproject.toml), or name your own file as 'file.py:Class' beside the scenario")


def user_module(name: str, path: Path) -> None:
    """Record that module ``name`` was loaded from the user's file ``path`` (named by path)."""
    _USER_MODULES[name] = path


def run_text(name: str, path: Path, text: str):
    """The module ``name`` run from ``text`` (code this process generated: a loop kernel, a SIL
    module) as the file at ``path``, registered in ``sys.modules``.

    Not by the import system: it would run a ``__pycache__/<name>.*.pyc`` whose recorded mtime and
    size match the file, and nothing checks that the byte code is the text's (a planted one ran).
    The file is still written by the caller (numba's cache of its functions is keyed by its path,
    and tracebacks show its lines); compiling the text takes milliseconds."""
    import importlib.util

    module = importlib.util.module_from_spec(importlib.util.spec_from_loader(name, loader=None, origin=str(path)))
    module.__file__ = str(path)
    code = compile(text, str(path), "exec", dont_inherit=True)
    sys.modules[name] = module  # before running it, as an import does (numba looks its functions up by module)
    try:
        exec(code, module.__dict__)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return module
