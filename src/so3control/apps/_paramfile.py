"""Reading a RotorPy-style vehicle parameter file (``quad_params = {...}``) without running it.

A flight file may name a ``.py`` parameter file; running it would let a file run any code. Instead
its syntax tree is read and only plain data is evaluated: numbers, strings, booleans, dicts, lists,
tuples, the arithmetic ``+ - * / **`` on them, names bound earlier in the file by such an assignment,
and ``np.array(...)`` / ``numpy.array(...)`` of such values. ``import numpy [as np]`` is allowed;
anything else (another import, a call, an attribute, a loop, a function) is refused in one line.
RotorPy's own parameter files (crazyflie, hummingbird, px4_sihsim_quadx) are of this form.

Every value is bounded before it is computed, so a file of at most ``_files.MAX_BYTES`` cannot make
the reader allocate or compute without end (``np.array`` of five 100-vectors broadcast against each
other would be 75 GiB; ``0xff…f ** 64`` of a long literal takes minutes):

- a whole number is at most ``MAX_INT`` (2**1023) in size, written or computed; a power's size is
  predicted from its operands' bit lengths before it is taken (the other operations on two such
  numbers are instant, and their result is checked);
- a value (an array, a list, a dict, with what they hold, a shared list counted at each place it
  appears) holds at most ``MAX_ELEMENTS`` entries; an array operation's result shape is known from
  its operands' shapes (broadcasting) before it is computed; lists and dicts nest at most
  ``MAX_DEPTH`` deep;
- the whole file computes at most ``MAX_TOTAL_ELEMENTS`` array entries.

RotorPy's files hold about 40 numbers, no whole number above 10⁴ and lists nested 2 deep: the
bounds are far beyond any vehicle and far below what would take a second or a GiB.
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
MAX_INT = 2**1023  # the largest whole number: a float holds every one up to it, so the later checks can read it
MAX_ELEMENTS = 10**6  # entries in one value (RotorPy's quad_params: about 40)
MAX_TOTAL_ELEMENTS = 10**7  # array entries computed by the whole file (80 MB of float64, well under a second)
_FLOAT_HINT = "a parameter is a number a float can hold (below 1e308)"
MAX_DEPTH = 32  # lists and dicts inside each other (RotorPy's: 2; a repr or numpy recurses once a level)


class _RefusedError(Exception):
    """Something that is not plain data (``limit`` None) or a bound exceeded (``limit``: the bound)."""

    def __init__(self, node, what, limit: str | None = None, hint: str = ""):
        super().__init__(f"line {getattr(node, 'lineno', '?')}: {what}")
        self.limit, self.hint = limit, hint


def _is_number(x) -> bool:
    return isinstance(x, (int, float, np.ndarray)) and not isinstance(x, bool)


class _Reader:
    """The evaluator of one file: the names bound so far and what has been computed."""

    def __init__(self):
        self.names: dict = {}
        self.numpy_names: set = set()
        self.computed = 0  # array entries computed so far (MAX_TOTAL_ELEMENTS)
        self._sizes: dict = {}  # id(list or dict) -> (the object, kept alive so its id stays its own; entries; depth)

    def size(self, v) -> int:
        """Entries of ``v`` expanded as a tree: 1 for a number or a string, an array's entries (at
        least 1), 1 + the sizes of what a list or a dict holds, keys included (a shared list counts
        each time it appears, as numpy and a message would meet it)."""
        if isinstance(v, (list, dict)):
            return self._sizes[id(v)][1]
        if isinstance(v, np.ndarray):
            return max(1, v.size)
        return 1

    def _depth(self, v) -> int:
        return self._sizes[id(v)][2] if isinstance(v, (list, dict)) else 0

    def _bounded(self, node, v):
        """``v`` (a new list or dict) with its size and depth recorded, or a refusal beyond
        MAX_ELEMENTS or MAX_DEPTH."""
        items = list(v.values()) if isinstance(v, dict) else v
        n = 1 + (len(v) if isinstance(v, dict) else 0) + sum(self.size(x) for x in items)
        if n > MAX_ELEMENTS:
            raise _RefusedError(node, f"a {type(v).__name__} of {n:,} entries (nested ones counted)",
                                f"{MAX_ELEMENTS:,} entries in one value")
        depth = 1 + max((self._depth(x) for x in items), default=0)
        if depth > MAX_DEPTH:
            raise _RefusedError(node, f"lists or dicts nested {depth} deep", f"{MAX_DEPTH} levels")
        self._sizes[id(v)] = (v, n, depth)
        return v

    def _charge(self, node, shape: tuple) -> None:
        """Count an array of ``shape`` about to be computed, or refuse it (MAX_ELEMENTS, MAX_TOTAL_ELEMENTS)."""
        n = 1
        for d in shape:
            n *= int(d)
        if n > MAX_ELEMENTS:
            raise _RefusedError(node, f"an array of shape {tuple(int(d) for d in shape)} ({n:,} entries)",
                                f"{MAX_ELEMENTS:,} entries in one value")
        self.computed += n
        if self.computed > MAX_TOTAL_ELEMENTS:
            raise _RefusedError(node, f"an array that brings the entries the file computes to {self.computed:,}",
                                f"{MAX_TOTAL_ELEMENTS:,} entries in all")

    @staticmethod
    def _whole(node, v):
        """``v``, refused if it is a whole number beyond MAX_INT."""
        if isinstance(v, int) and not isinstance(v, bool) and abs(v) > MAX_INT:
            raise _RefusedError(node, f"a whole number of {abs(v).bit_length():,} bits", "2**1023", _FLOAT_HINT)
        return v

    def value(self, node):
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str)):  # bool is an int
            return self._whole(node, node.value)
        if isinstance(node, ast.Name):
            if node.id in self.names:
                return self.names[node.id]
            raise _RefusedError(node, f"name {node.id!r} is not bound earlier in the file")
        if isinstance(node, ast.Dict):
            if any(k is None for k in node.keys):
                raise _RefusedError(node, "dict unpacking (**) is not plain data")
            out = {}
            for k, v in zip(node.keys, node.values):
                key = self.value(k)
                if not isinstance(key, (str, int, float)):
                    raise _RefusedError(k, f"a dict key of type {type(key).__name__}; keys are strings or numbers")
                out[key] = self.value(v)
            return self._bounded(node, out)
        if isinstance(node, (ast.List, ast.Tuple)):
            return self._bounded(node, [self.value(e) for e in node.elts])
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return self._binop(node, self.value(node.left), self.value(node.right))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
            v = self.value(node.operand)
            if not _is_number(v):
                raise _RefusedError(node, "a sign on something other than a number")
            if isinstance(v, np.ndarray):
                self._charge(node, v.shape)
            return self._whole(node, _UNARY[type(node.op)](v))
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "array"
                and isinstance(node.func.value, ast.Name) and node.func.value.id in self.numpy_names
                and len(node.args) == 1 and not node.keywords):
            v = self.value(node.args[0])
            self._charge(node, (self.size(v),))  # at most its tree's entries: bounded before numpy walks it
            try:
                return np.asarray(v, dtype=float)
            except (TypeError, ValueError, OverflowError):
                raise _RefusedError(node, "np.array of something other than numbers") from None
        raise _RefusedError(node, f"{type(node).__name__} is not plain data (numbers, dicts, lists, np.array, "
                                  "arithmetic)")

    def _binop(self, node, a, b):
        for x in (a, b):
            if not _is_number(x):
                raise _RefusedError(node, "arithmetic on something other than numbers or arrays")
        if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
            try:
                shape = np.broadcast_shapes(np.shape(a), np.shape(b))
            except ValueError:
                raise _RefusedError(node, f"arithmetic on arrays of shapes {np.shape(a)} and {np.shape(b)}, "
                                          "which do not broadcast") from None
            self._charge(node, shape)
        elif isinstance(node.op, ast.Pow) and isinstance(a, int) and isinstance(b, int) and b > 0 and abs(a) > 1:
            bits = (abs(a).bit_length() - 1) * b  # |a|**b ≥ 2**bits: refused before it is computed
            if bits > MAX_INT.bit_length() - 1:
                raise _RefusedError(node, f"a power of more than {bits:,} bits", "2**1023", _FLOAT_HINT)
        with np.errstate(all="ignore"):
            try:
                out = _BINOPS[type(node.op)](a, b)  # operands of ≤ 1024 bits: + - * / are instant
            except (ArithmeticError, ValueError) as e:
                raise _RefusedError(node, f"arithmetic fails ({e})") from None
        if isinstance(out, complex):
            raise _RefusedError(node, f"arithmetic gives the complex number {out}; a parameter is real")
        return self._whole(node, out)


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
    reader = _Reader()
    try:
        for stmt in tree.body:
            if isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant):
                continue  # the docstring
            if isinstance(stmt, ast.Import) and all(a.name == "numpy" for a in stmt.names):
                reader.numpy_names |= {a.asname or a.name for a in stmt.names}
                continue
            if (isinstance(stmt, ast.Assign) and len(stmt.targets) == 1 and isinstance(stmt.targets[0], ast.Name)):
                reader.names[stmt.targets[0].id] = reader.value(stmt.value)
                continue
            raise _RefusedError(stmt, f"a {type(stmt).__name__} statement; a parameter file holds only "
                                 "`import numpy as np` and assignments of plain data")
    except _RefusedError as e:
        if e.limit is not None:
            hint = e.hint or "a vehicle's parameters are a few numbers and 3-vectors"
            raise InputError(f"`{field}`: {path}, {e}, beyond the parameter reader's bound of {e.limit}; "
                             f"{hint}") from None
        raise InputError(f"`{field}`: {path} is not read as code, only as data, and {e}; "
                         "write the parameters as a .toml file instead") from None
    except RecursionError:
        raise InputError(f"`{field}`: {path} nests too deeply to be a parameter file") from None
    qp = reader.names.get("quad_params")
    if not isinstance(qp, dict):
        raise InputError(f"`{field}`: {path} defines no dict `quad_params` (RotorPy's form)")
    return qp
