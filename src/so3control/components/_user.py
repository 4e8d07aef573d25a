"""Loading a user's own component class from ``"package.module:Class"`` or ``"path/to/file.py:Class"``.

What may be loaded is the rule of ``so3control._trust``, checked here before anything is imported: a
``module:Class`` only from so3control itself or an installed plugin (an entry point of the slot's
group, ``so3control.<slot>``, whose value is that ``module:Class``); a ``file.py:Class`` is the user's
own code (a file given to the CLI has had its paths checked against its folder when it was parsed,
``_trust.locate_code``).

A file given by path is run from its text (no byte code beside it is read) as the module named by its
file name, registered in ``sys.modules`` so that the compiled kernel that uses it can import it by
name (numba's disk cache finds a cached function again only through an importable module). Its folder
is on ``sys.path`` only while its top level runs, at the end, so that it can import its own helpers
but no file beside it ever shadows an installed module.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

from so3control import _trust
from so3control.exceptions import InputError


def slot_of(base: type) -> str:
    """The entry-point group's last part of ``base``'s slot (``Controller.SLOT == "controllers"``)."""
    return base.SLOT


def load_class(spec: str, base: type, what: str) -> type:
    """The class named by ``spec`` ('module:Class' or 'file.py:Class'), checked to subclass ``base``."""
    where, _, cls_name = spec.rpartition(":")
    if not where or not cls_name:
        raise InputError(f"`{what}.type` {spec!r} must be 'package.module:Class' or 'path/to/file.py:Class'")
    if not cls_name.isidentifier():
        raise InputError(f"`{what}.type` {spec!r}: {cls_name!r} is not a class name")
    if where.endswith(".py"):
        module = _load_file(Path(where).expanduser().resolve(), where, what)
    else:
        if not all(part.isidentifier() for part in where.split(".")):
            raise InputError(f"`{what}.type` {spec!r}: {where!r} is neither a module name (dotted identifiers) "
                             "nor a path ending in .py")
        slot = slot_of(base)
        if not _trust.module_allowed(where, f"{where}:{cls_name}", slot):
            raise _trust.refusal(spec, where, slot, what)
        try:
            module = importlib.import_module(where)
        except ImportError as e:
            raise InputError(f"`{what}.type`: cannot import {where!r} ({e}); check the name") from None
        except Exception as e:  # a plugin's module itself fails at import time
            raise InputError(f"`{what}.type`: importing {where!r} fails: {type(e).__name__}: {e}") from None
    cls = getattr(module, cls_name, None)
    if cls is None:
        raise InputError(f"`{what}.type`: module {module.__name__!r} has no {cls_name!r}")
    if not (isinstance(cls, type) and issubclass(cls, base)):
        raise InputError(f"`{what}.type`: {spec!r} is not a subclass of {base.__module__}.{base.__qualname__}")
    if cls is base:  # the base class itself defines no law (an AttributeError or NotImplementedError later)
        raise InputError(f"`{what}.type`: {spec!r} is the base class itself; name your subclass of it")
    return cls


def _load_file(path: Path, given: str, what: str):
    """The module of the user's file ``path``, run once from its text (as ``sys.modules[stem]``)."""
    _trust.check_file_load(path, what)
    if not path.is_file():
        raise InputError(f"`{what}.type`: no file {given!r}; give an existing path to a .py file")
    name = path.stem
    loaded = sys.modules.get(name)
    if loaded is not None:
        if Path(getattr(loaded, "__file__", "") or "").resolve() == path:
            _trust.user_module(name, path)
            return loaded
        raise InputError(f"`{what}.type`: a module named {name!r} is already imported from "
                         f"{getattr(loaded, '__file__', None) or 'so3control or Python'}; rename {path.name}")
    if "." in name or not name:
        raise InputError(f"`{what}.type`: {path.name} cannot be a module's file name (a dot in its stem); rename it, "
                         "e.g. my_controller.py")
    try:  # the name of an installed module: registering the user's file under it would replace that one
        other = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        other = None
    if other is not None and other.origin and Path(other.origin).resolve() != path:
        raise InputError(f"`{what}.type`: {path.name} has the name of the installed module {name!r} "
                         f"({other.origin}); rename your file")
    try:
        source = path.read_bytes()
    except OSError as e:
        raise InputError(f"`{what}.type`: cannot read {given!r} ({e.strerror})") from None
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    folder = str(path.parent)
    added = folder not in sys.path
    if added:
        sys.path.append(folder)  # last, and only while its top level runs: its own helpers, never a shadow
    try:
        exec(compile(source, str(path), "exec"), module.__dict__)
    except Exception as e:  # the user's module itself fails: a SyntaxError, an error at import time
        sys.modules.pop(name, None)
        raise InputError(f"`{what}.type`: importing {given!r} fails: {type(e).__name__}: {e}") from None
    finally:
        if added and folder in sys.path:
            sys.path.remove(folder)
    _trust.user_module(name, path)
    return module
