"""Loading a user's own component class from ``"package.module:Class"`` or ``"path/to/file.py:Class"``.

A file given by path is imported by its module name with its folder put on ``sys.path``, so that
the compiled kernel that uses it can import it by name too (numba's disk cache finds a cached
function again only through an importable module).
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

from so3control.exceptions import InputError


def load_class(spec: str, base: type, what: str) -> type:
    """The class named by ``spec`` ('module:Class' or 'file.py:Class'), checked to subclass ``base``."""
    where, _, cls_name = spec.rpartition(":")
    if not where or not cls_name:
        raise InputError(f"`{what}.type` {spec!r} must be 'package.module:Class' or 'path/to/file.py:Class'")
    if where.endswith(".py"):
        path = Path(where).expanduser().resolve()
        if not path.is_file():
            raise InputError(f"`{what}.type`: no file {where!r}; give an existing path to a .py file")
        folder = str(path.parent)
        if folder not in sys.path:
            sys.path.insert(0, folder)
        module_name = path.stem
        loaded = sys.modules.get(module_name)
        if loaded is not None and Path(getattr(loaded, "__file__", "") or "").resolve() != path:
            raise InputError(f"`{what}.type`: a module named {module_name!r} is already imported from "
                             f"{loaded.__file__}; rename {path.name}")
    else:
        module_name = where
        if not all(part.isidentifier() for part in module_name.split(".")):
            raise InputError(f"`{what}.type` {spec!r}: {module_name!r} is neither a module name (dotted identifiers) "
                             "nor a path ending in .py")
    if not cls_name.isidentifier():
        raise InputError(f"`{what}.type` {spec!r}: {cls_name!r} is not a class name")
    try:
        module = importlib.import_module(module_name)
    except ImportError as e:
        raise InputError(f"`{what}.type`: cannot import {module_name!r} ({e}); check the name and sys.path") from None
    except Exception as e:  # the user's module itself fails: a SyntaxError, an error at import time
        raise InputError(f"`{what}.type`: importing {module_name!r} fails: {type(e).__name__}: {e}") from None
    cls = getattr(module, cls_name, None)
    if cls is None:
        raise InputError(f"`{what}.type`: module {module_name!r} has no {cls_name!r}")
    if not (isinstance(cls, type) and issubclass(cls, base)):
        raise InputError(f"`{what}.type`: {spec!r} is not a subclass of {base.__module__}.{base.__qualname__}")
    if cls is base:  # the base class itself defines no law (an AttributeError or NotImplementedError later)
        raise InputError(f"`{what}.type`: {spec!r} is the base class itself; name your subclass of it")
    return cls
