"""A user's component of any slot, named in a file: ``type = "package.module:Class"`` or
``type = "path/to/file.py:Class"`` in a ``[[disturbance]]``, ``[reference]`` or ``[actuators]``
table (a controller's ``[controller] type`` goes through ``controllers.controller_class``).

The class must subclass the slot's base (``disturbances.Disturbance``, ``references.Reference``,
``actuators.Actuator``), checked before anything is called; it owns its keys: the other keys of
its table are the keyword arguments of its constructor, or of its own ``from_table(table,
where)`` classmethod where it has one. Built with these, it brings its compiled law to the loop
like the built-in ones, so a user's disturbance reaches runs, comparisons, sweeps and tunes from
a file.
"""

from __future__ import annotations

import inspect

from so3control._text import suggest
from so3control.exceptions import InputError


def builtin_types(base: type) -> dict[str, type]:
    """The package's own classes of a slot, found by discovery: every subclass of ``base`` defined in
    so3control that names its ``TYPE`` (the table's ``type``), by that name. Each owns its table:
    ``KEYS`` (every key it reads) and ``from_table(table, where)``."""
    out, todo = {}, list(base.__subclasses__())
    while todo:
        cls = todo.pop()
        todo.extend(cls.__subclasses__())
        kind = cls.__dict__.get("TYPE")
        if kind and cls.__module__.startswith("so3control."):
            out[kind] = cls
    return dict(sorted(out.items()))


def builtin(kind, table: dict, base: type, where: str, default: str):
    """The built-in component of ``base``'s slot that ``table`` names (its ``type``, default
    ``default``), built by its own ``from_table`` after its own ``KEYS`` are checked."""
    from so3control.validate import check_keys

    types = builtin_types(base)
    kind = table.get("type", default) if kind is None else kind
    if kind not in types:
        raise InputError(f"`{where}.type` is {kind!r}" + suggest(kind, types)
                         + " (or a class of your own, 'module:Class' / 'file.py:Class')")
    cls = types[kind]
    check_keys(f"{where}.", table, cls.KEYS)
    return cls.from_table(table, where)


def is_user_type(kind) -> bool:
    """Whether a table's ``type`` names a user's class ('module:Class' or 'file.py:Class')."""
    return isinstance(kind, str) and ":" in kind


def build(kind: str, table: dict, base: type, where: str):
    """The user's component of ``base``'s slot for ``type = kind`` and the other keys of ``table``."""
    from so3control.components._user import load_class

    cls = load_class(kind, base, where)
    args = {k: v for k, v in table.items() if k != "type"}
    own = getattr(cls, "from_table", None)
    if own is not None and callable(own):
        try:
            return own(args, where)
        except InputError:
            raise
        except (TypeError, ValueError) as e:
            raise InputError(f"`{where}`: {cls.__name__}.from_table refused {args}: {e}") from None
    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):
        sig = None
    if sig is not None:
        params = sig.parameters
        takes_any = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
        names = [n for n, p in params.items() if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
        if not takes_any:
            for k in args:
                if k not in names:
                    raise InputError(f"`{where}.{k}` is not an argument of {cls.__name__}" + suggest(k, names)
                                     + f" (it takes {', '.join(names) or 'none'})")
        missing = [n for n in names if params[n].default is inspect.Parameter.empty and n not in args]
        if missing:
            raise InputError(f"`{where}` needs {', '.join(f'`{m}`' for m in missing)} for {cls.__name__}")
    try:
        return cls(**args)
    except InputError as e:
        raise InputError(f"`{where}`: {e}") from None
    except (TypeError, ValueError) as e:
        raise InputError(f"`{where}`: {cls.__name__}({', '.join(args)}) failed: {e}") from None
