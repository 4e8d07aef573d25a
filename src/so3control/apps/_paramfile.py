"""Reading a RotorPy-style vehicle parameter file (``quad_params = {...}``) without running it.

A flight file may name a ``.py`` parameter file; running it would let a file run any code. Instead
its syntax tree is read and only plain data is evaluated: numbers, strings, booleans, dicts, lists,
tuples, the arithmetic ``+ - * / **`` on them, names bound earlier in the file by such an assignment,
and ``np.array(...)`` / ``numpy.array(...)`` of such values. ``import numpy [as np]`` is allowed;
anything else (another import, a call, an attribute, a loop, a function) is refused in one line.
RotorPy's own parameter files (crazyflie, hummingbird, px4_sihsim_quadx) are of this form.
"""

from __future__ import annotations

import ast
import operator
from pathlib import Path

import numpy as np

from so3control.exceptions import InputError

_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
           ast.Pow: operator.pow}
_UNARY = {ast.USub: operator.neg, ast.UAdd: operator.pos}
MAX_INT_BITS = 1024  # far above any physical parameter (1e308 has 1024 bits)


class _RefusedError(Exception):
    def __init__(self, node, what):
        super().__init__(f"line {getattr(node, 'lineno', '?')}: {what}")


def _value(node, names: dict, numpy_names: set):
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str, bool)) and node.value is not None:
        return node.value
    if isinstance(node, ast.Name):
        if node.id in names:
            return names[node.id]
        raise _RefusedError(node, f"name {node.id!r} is not bound earlier in the file")
    if isinstance(node, ast.Dict):
        if any(k is None for k in node.keys):
            raise _RefusedError(node, "dict unpacking (**) is not plain data")
        return {_value(k, names, numpy_names): _value(v, names, numpy_names) for k, v in zip(node.keys, node.values)}
    if isinstance(node, (ast.List, ast.Tuple)):
        return [_value(e, names, numpy_names) for e in node.elts]
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        a, b = _value(node.left, names, numpy_names), _value(node.right, names, numpy_names)
        for x in (a, b):
            if not isinstance(x, (int, float, np.ndarray)) or isinstance(x, bool):
                raise _RefusedError(node, "arithmetic on something other than numbers or arrays")
        if isinstance(node.op, ast.Pow) and not isinstance(b, np.ndarray) and abs(b) > 64:
            raise _RefusedError(node, "an exponent above 64")
        with np.errstate(all="ignore"):
            try:
                out = _BINOPS[type(node.op)](np.asarray(a, float) if isinstance(a, list) else a, b)
            except (ArithmeticError, ValueError) as e:
                raise _RefusedError(node, f"arithmetic fails ({e})") from None
        if isinstance(out, int) and out.bit_length() > MAX_INT_BITS:  # x = 10**64, y = x**64, ...: no end
            raise _RefusedError(node, f"a whole number of more than {MAX_INT_BITS} bits")
        return out
    if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
        v = _value(node.operand, names, numpy_names)
        if not isinstance(v, (int, float, np.ndarray)) or isinstance(v, bool):
            raise _RefusedError(node, "a sign on something other than a number")
        return _UNARY[type(node.op)](v)
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "array"
            and isinstance(node.func.value, ast.Name) and node.func.value.id in numpy_names
            and len(node.args) == 1 and not node.keywords):
        v = _value(node.args[0], names, numpy_names)
        try:
            return np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise _RefusedError(node, "np.array of something other than numbers") from None
    raise _RefusedError(node, f"{type(node).__name__} is not plain data (numbers, dicts, lists, np.array, arithmetic)")


def read_quad_params(path: Path, field: str = "vehicle.params") -> dict:
    """``quad_params`` of the parameter file ``path``, evaluated as plain data (nothing is run)."""
    from so3control._files import read_file

    try:
        text = read_file(path, f"`{field}` parameter", hint="; give a .py defining `quad_params` or a .toml")
    except InputError as e:
        raise InputError(f"`{field}`: {e}") from None
    try:
        tree = ast.parse(text, filename=str(path))
    except (SyntaxError, ValueError, MemoryError, RecursionError) as e:
        raise InputError(f"`{field}`: {path} is not a readable Python parameter file ({e})") from None
    names: dict = {}
    numpy_names: set = set()
    try:
        for stmt in tree.body:
            if isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant):
                continue  # the docstring
            if isinstance(stmt, ast.Import) and all(a.name == "numpy" for a in stmt.names):
                numpy_names |= {a.asname or a.name for a in stmt.names}
                continue
            if (isinstance(stmt, ast.Assign) and len(stmt.targets) == 1 and isinstance(stmt.targets[0], ast.Name)):
                names[stmt.targets[0].id] = _value(stmt.value, names, numpy_names)
                continue
            raise _RefusedError(stmt, f"a {type(stmt).__name__} statement; a parameter file holds only "
                                 "`import numpy as np` and assignments of plain data")
    except _RefusedError as e:
        raise InputError(f"`{field}`: {path} is not read as code, only as data, and {e}; "
                         "write the parameters as a .toml file instead") from None
    except RecursionError:
        raise InputError(f"`{field}`: {path} nests too deeply to be a parameter file") from None
    qp = names.get("quad_params")
    if not isinstance(qp, dict):
        raise InputError(f"`{field}`: {path} defines no dict `quad_params` (RotorPy's form)")
    return qp
