"""Python's tuple-algebra subset of the laws, translated to C99: one source of every equation.

A law (``controllers.base``) and every compiled helper it calls, transitively, are plain Python
functions on floats and tuples. ``Translator`` reads their source with ``ast``, infers a type for
every expression (a real, an integer, a boolean, a flat tuple of n reals, a tuple of such values,
the law's state / derivative / aux arrays, its ``Params``) by specialising each function on the
types of its arguments, as numba does, and writes each specialisation as a ``static`` C function.

Types in C: a real is ``real_t`` (``float`` or ``double``, fixed when the code is written, so that
literals carry the ``f`` suffix in single precision and nothing is promoted to double); a flat tuple
of n reals is ``so3_aN`` (``struct { real_t v[N]; }``, passed and returned by value); a tuple of
other values is a generated struct ``so3_tK`` with fields ``f0, f1, ...``; the law's ``c`` is
``const real_t *``, ``dc`` and ``aux`` are ``real_t *``, ``p`` is ``const <law>_params *``.

What is translated: assignments (to names, tuple unpacking, ``a[i] = x`` on the output arrays),
``return``, ``if``/``elif``/``else``, ``for k in range(...)``, arithmetic, comparisons, ``and``/``or``
/``not``, conditional expressions, constant and computed indices, tuple displays, calls of compiled
functions, ``abs``, ``min``, ``max``, ``len``, and from ``math`` the functions in ``LIBM``.
Module-level numbers (``math.pi``, a module's constant) become literals with 17 significant digits.
Anything else raises ``TranslationError`` naming the construct, the function and its file and line:
no C is written by hand, so a construct the translator does not know is a loud failure, never a
silent divergence.
"""

from __future__ import annotations

import ast
import inspect
import math
import re
import textwrap
import types
from dataclasses import dataclass

from so3control.apps.export import emit
from so3control.exceptions import InputError

C_RESERVED = frozenset("""auto break case char const continue default do double else enum extern float for goto if
inline int long register restrict return short signed sizeof static struct switch typedef union unsigned void
volatile while _Bool _Complex _Imaginary real_t NAN INFINITY main""".split()) | frozenset(
    name for pair in (("sqrt", "sqrtf"), ("pow", "powf"), ("fabs", "fabsf"), ("copysign", "copysignf"),
                      ("atan2", "atan2f"), ("sin", "sinf"), ("cos", "cosf")) for name in pair)


def c_ident(name: str) -> str:
    """The C name of a Python local: itself, or with '_' appended where it would clash with a C
    keyword, a library name (``emit.reserved``), a libm function or a generated name (so3_...). A
    name beyond ASCII (Python allows ``α``) or one C reserves (``__x``, ``_X``) is ``so3_x`` and
    the hex of its UTF-8: no Python local takes that name (one starting with so3_ gets a '_')."""
    if not name.isascii() or name.startswith("__") or re.match(r"_[A-Z]", name):
        return "so3_x" + name.encode("utf-8").hex()
    if name in C_RESERVED or name.startswith("so3_") or emit.reserved(name) is not None:
        return f"{name}_"
    return name


def _c_part(text: str) -> str:
    """A module's or function's name as part of a generated C name: ASCII letters, digits, '_'."""
    return re.sub(r"[^A-Za-z0-9_]", "_", str(text)) or "f"


class TranslationError(InputError):
    """A construct of a law that the C translator does not handle (named, with where it is)."""


# libm functions a law may use: Python name -> (double, float) C names
LIBM = {"sqrt": ("sqrt", "sqrtf"), "pow": ("pow", "powf"), "fabs": ("fabs", "fabsf"),
        "copysign": ("copysign", "copysignf"), "atan2": ("atan2", "atan2f"), "sin": ("sin", "sinf"),
        "cos": ("cos", "cosf")}
# the ones a flight controller's libm must provide for every law (the others are reported per law)
LIBM_CORE = ("sqrt", "pow", "fabs", "copysign")


# -- types -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class T:
    """A value type: kind 'r' real, 'i' integer, 'b' boolean, 'a' n reals, 't' a tuple of types,
    'ptr' the law's arrays (const or not), 'params' the law's Params."""

    kind: str
    n: int = 0
    items: tuple = ()
    const: bool = False

    def __repr__(self):
        if self.kind == "a":
            return f"a{self.n}"
        if self.kind == "t":
            return "(" + ", ".join(map(repr, self.items)) + ")"
        if self.kind == "ptr":
            return "cptr" if self.const else "ptr"
        return self.kind


REAL, INT, BOOL, PARAMS, VOID = T("r"), T("i"), T("b"), T("params"), T("void")
CPTR, PTR = T("ptr", const=True), T("ptr")


def arr(n: int) -> T:
    return T("a", n)


def tup(items) -> T:
    items = tuple(items)
    if all(t in (REAL, INT) for t in items):
        return arr(len(items))
    return T("t", len(items), items)


def _unify(a: T, b: T, where: str) -> T:
    if a == b:
        return a
    if {a, b} <= {REAL, INT}:
        return REAL
    if a.kind == "t" and b.kind == "t" and a.n == b.n:
        return tup(_unify(x, y, where) for x, y in zip(a.items, b.items))
    raise TranslationError(f"{where}: a value is a {a!r} on one path and a {b!r} on another; "
                           "give it one type on every path")


@dataclass
class _Val:
    """A translated expression: its C text and its type."""

    c: str
    t: T


class _Fn:
    """A specialisation of a Python function: its C name, argument types and (once inferred) return type."""

    def __init__(self, name, pyfunc, argtypes, shared):
        self.name, self.pyfunc, self.argtypes, self.shared = name, pyfunc, argtypes, shared
        self.ret: T | None = None
        self.text = ""


class Translator:
    """Translates functions of the subset to C for one precision ('double' or 'float').

    ``function(pyfunc, argtypes, c_name=None)`` translates a function (and what it calls) and
    returns its ``_Fn``; ``c_type(t)`` is a type's C spelling; ``functions()`` the translated
    functions in the order C needs them (callees first); ``types_c()`` the struct definitions."""

    def __init__(self, precision: str = "double", params_type: str = "so3_params", shared_modules=("so3control.geometry._la",)):
        if precision not in ("double", "float"):
            raise InputError(f"`precision` must be 'double' or 'float', got {precision!r}")
        self.precision = precision
        self.params_type = params_type
        self.shared_modules = set(shared_modules)
        self._specs: dict[tuple, _Fn] = {}
        self._order: list[_Fn] = []
        self._names: set[str] = set()
        self._tuples: dict[T, str] = {}
        self.arrays: set[int] = {3, 9}
        self.libm_used: set[str] = set()
        self.params_fields: dict[str, T] | None = None
        self.uses_sq = False
        self.uses_minmax = False

    # -- types ------------------------------------------------------------------------------

    def c_type(self, t: T) -> str:
        if t == VOID:
            return "void"
        if t in (REAL,):
            return "real_t"
        if t == INT:
            return "int"
        if t == BOOL:
            return "int"
        if t.kind == "a":
            self.arrays.add(t.n)
            return f"so3_a{t.n}"
        if t.kind == "t":
            for x in t.items:
                self.c_type(x)
            if t not in self._tuples:
                self._tuples[t] = f"so3_t{len(self._tuples) + 1}"
            return self._tuples[t]
        if t.kind == "ptr":
            return "const real_t *" if t.const else "real_t *"
        if t == PARAMS:
            return f"const {self.params_type} *"
        raise AssertionError(t)

    def zero(self, t: T) -> str:
        """A fully braced zero initialiser of a type (no warning under -Wextra)."""
        if t in (REAL, INT, BOOL):
            return "0"
        if t.kind == "a":
            return "{{" + ", ".join("0" for _ in range(t.n)) + "}}"
        if t.kind == "t":
            return "{" + ", ".join(self.zero(x) for x in t.items) + "}"
        raise AssertionError(t)

    def types_c(self) -> str:
        lines = []
        for n in sorted(self.arrays):
            lines.append(f"typedef struct {{ real_t v[{n}]; }} so3_a{n};  /* a flat tuple of {n} reals */")
        for t, name in self._tuples.items():
            fields = " ".join(f"{self.c_type(x)} f{i};" for i, x in enumerate(t.items))
            lines.append(f"typedef struct {{ {fields} }} {name};  /* the tuple {t!r} */")
        return "\n".join(lines)

    def literal(self, x: float) -> str:
        if not math.isfinite(x):
            raise TranslationError(f"the number {x!r} has no C literal; a law's constants must be finite")
        s = repr(float(x))
        if "e" not in s and "." not in s:
            s += ".0"
        return s + ("f" if self.precision == "float" else "")

    def libm(self, name: str) -> str:
        self.libm_used.add(name)
        return LIBM[name][0 if self.precision == "double" else 1]

    # -- functions --------------------------------------------------------------------------

    def function(self, pyfunc, argtypes, c_name: str | None = None) -> _Fn:
        pyfunc = getattr(pyfunc, "py_func", pyfunc)
        key = (pyfunc, tuple(argtypes))
        if key in self._specs:
            fn = self._specs[key]
            if fn.ret is None:
                raise TranslationError(f"{_where(pyfunc)}: `{pyfunc.__name__}` calls itself; "
                                       "recursion is not translated")
            return fn
        module = pyfunc.__module__
        if c_name is None:
            base = f"so3_{_c_part(str(module).rsplit('.', 1)[-1].lstrip('_'))}_{_c_part(pyfunc.__name__)}"
            c_name, k = base, 2
            while c_name in self._names:
                c_name, k = f"{base}_{k}", k + 1
        self._names.add(c_name)
        fn = _Fn(c_name, pyfunc, tuple(argtypes), module in self.shared_modules)
        self._specs[key] = fn
        _Body(self, fn).translate()
        self._order.append(fn)
        return fn

    def reserve(self, names) -> None:
        """Names the translated functions must not take (the API's, written beside them)."""
        self._names.update(names)

    def functions(self, shared: bool | None = None) -> list[_Fn]:
        return [f for f in self._order if shared is None or f.shared == shared]

    def helpers_c(self) -> str:
        """Small helpers the translated code uses (min, max with Python's semantics; x²)."""
        out = []
        if self.uses_minmax:
            out.append("static inline real_t so3_min(real_t a, real_t b) { return b < a ? b : a; }  /* Python's min */")
            out.append("static inline real_t so3_max(real_t a, real_t b) { return b > a ? b : a; }  /* Python's max */")
        if self.uses_sq:
            out.append("static inline real_t so3_sq(real_t a) { return a * a; }  /* x ** 2 */")
        return "\n".join(out)


def _where(pyfunc, node=None) -> str:
    try:
        file = inspect.getsourcefile(pyfunc) or "?"
        _, first = inspect.getsourcelines(pyfunc)
    except (OSError, TypeError):
        file, first = "?", 1
    line = first + (node.lineno - 1 if node is not None and hasattr(node, "lineno") else 0)
    return f"{file}:{line} in `{pyfunc.__name__}`"


_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/"}
_CMPOPS = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}


class _Body:
    """The translation of one specialisation's body."""

    def __init__(self, tr: Translator, fn: _Fn):
        self.tr, self.fn = tr, fn
        self.py = fn.pyfunc
        try:
            src = textwrap.dedent(inspect.getsource(self.py))
        except (OSError, TypeError):
            raise TranslationError(f"the source of `{self.py.__qualname__}` cannot be read; a law and its helpers "
                                   "must be functions in a .py file") from None
        tree = ast.parse(src)
        self.node = tree.body[0]
        if not isinstance(self.node, ast.FunctionDef):
            raise TranslationError(f"{_where(self.py)}: not a plain function definition")
        self.globals = self.py.__globals__
        closure = inspect.getclosurevars(self.py).nonlocals
        if closure:
            raise TranslationError(f"{_where(self.py)}: uses the closure variables {sorted(closure)}; "
                                   "a law's helpers must be module-level functions")
        self.env: dict[str, T] = {}
        self.declared_top: dict[str, T] = {}  # hoisted (first assigned inside a block)
        self.tmp = 0
        self.internal: set[str] = set()  # the translator's own temporaries
        self.returns: list[T] = []

    def fail(self, node, what: str):
        raise TranslationError(f"{_where(self.py, node)}: {what} is not translatable to C; "
                               "write it with the tuple algebra (so3control.geometry.la), numbers and compiled helpers")

    def translate(self):
        a = self.node.args
        if a.vararg or a.kwarg or a.kwonlyargs or a.defaults or a.posonlyargs:
            self.fail(self.node, "a signature with defaults, *args, **kwargs or keyword-only arguments")
        names = [x.arg for x in a.args]
        if len(names) != len(self.fn.argtypes):
            raise TranslationError(f"{_where(self.py)}: called with {len(self.fn.argtypes)} arguments, "
                                   f"takes {len(names)}")
        for n, t in zip(names, self.fn.argtypes):
            self.env[n] = t
        self.args = names
        lines = self.block(self.node.body, 1, top=True)
        if None in self.returns and any(r is not None for r in self.returns):
            self.fail(self.node, "a function that returns a value on some paths and nothing on others")
        ret = self.returns[0] if self.returns else None
        for r in self.returns[1:]:
            ret = ret if r is None else _unify(ret, r, _where(self.py))
        if ret == INT:
            ret = REAL
        self.fn.ret = ret if ret is not None else VOID
        ret = self.fn.ret
        tr = self.tr
        params = ", ".join(f"{tr.c_type(t)}{'' if tr.c_type(t).endswith('*') else ' '}{c_ident(n)}"
                           for n, t in zip(names, self.fn.argtypes))
        decls = [f"    {tr.c_type(t)} {n if n in self.internal else c_ident(n)} = {tr.zero(t)};"
                 for n, t in self.declared_top.items()]
        unused = [f"    (void){c_ident(n)};" for n in names if not self._uses(n)]
        storage = "static inline" if self.fn.shared else "static"
        doc = (ast.get_docstring(self.node) or "").strip().splitlines()
        summary = (": " + doc[0]) if doc else ""
        head = f"/* {emit.c_comment(f'{self.py.__module__}.{self.py.__name__}{summary}', limit=1000)} */"
        body = "\n".join(unused + decls + lines)
        self.fn.text = f"{head}\n{storage} {tr.c_type(ret)} {self.fn.name}({params or 'void'})\n{{\n{body}\n}}\n"

    def _uses(self, name) -> bool:
        return any(isinstance(n, ast.Name) and n.id == name for n in ast.walk(self.node))

    # -- statements -------------------------------------------------------------------------

    def block(self, stmts, depth, top=False):
        out = []
        ind = "    " * depth
        for s in stmts:
            if isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant) and isinstance(s.value.value, str):
                continue  # docstring
            if isinstance(s, ast.Pass):
                continue
            if isinstance(s, ast.Return):
                if s.value is None:
                    self.returns.append(None)
                    out.append(f"{ind}return;")
                    continue
                v = self.expr(s.value)
                self.returns.append(v.t)
                out.append(f"{ind}return {_strip(v.c)};")
            elif isinstance(s, ast.Assign):
                if len(s.targets) != 1:
                    self.fail(s, "a chained assignment `a = b = ...`")
                out += self.assign(s.targets[0], s.value, depth, top, s)
            elif isinstance(s, ast.AugAssign):
                op = _BINOPS.get(type(s.op))
                if op is None or not isinstance(s.target, (ast.Name, ast.Subscript)):
                    self.fail(s, f"the augmented assignment {ast.unparse(s)!r}")
                value = ast.BinOp(left=_load(s.target), op=s.op, right=s.value)
                ast.copy_location(value, s)
                out += self.assign(s.target, value, depth, top, s)
            elif isinstance(s, ast.If):
                cond = self.cond(s.test)
                out.append(f"{ind}if ({cond}) {{")
                out += self.block(s.body, depth + 1)
                orelse = s.orelse
                while len(orelse) == 1 and isinstance(orelse[0], ast.If):
                    e = orelse[0]
                    out.append(f"{ind}}} else if ({self.cond(e.test)}) {{")
                    out += self.block(e.body, depth + 1)
                    orelse = e.orelse
                if orelse:
                    out.append(f"{ind}}} else {{")
                    out += self.block(orelse, depth + 1)
                out.append(f"{ind}}}")
            elif isinstance(s, ast.For):
                out += self.for_range(s, depth)
            elif isinstance(s, ast.Expr) and isinstance(s.value, ast.Call):
                v = self.expr(s.value, statement=True)
                out.append(f"{ind}{v.c};" if v.t == VOID else f"{ind}(void){v.c};")
            else:
                self.fail(s, f"the statement `{ast.unparse(s).splitlines()[0]}`")
        return out

    def for_range(self, s, depth):
        ind = "    " * depth
        it = s.iter
        if (not isinstance(s.target, ast.Name) or s.orelse or not isinstance(it, ast.Call)
                or not isinstance(it.func, ast.Name) or it.func.id != "range" or it.keywords
                or len(it.args) not in (1, 2)):
            self.fail(s, "a `for` loop other than `for k in range(n)` / `range(a, b)`")
        bounds = [self.expr(a) for a in it.args]
        for b in bounds:
            if b.t != INT:
                self.fail(s, "a `range` bound that is not an integer")
        lo, hi = ("0", bounds[0].c) if len(bounds) == 1 else (bounds[0].c, bounds[1].c)
        k = s.target.id
        if k in self.env and self.env[k] != INT:
            self.fail(s, f"the loop variable `{k}` reused with another type")
        fresh = k not in self.env
        self.env[k] = INT
        body = self.block(s.body, depth + 1)
        ck = c_ident(k)
        head = f"{ind}for ({'int ' if fresh else ''}{ck} = {lo}; {ck} < {hi}; ++{ck}) {{"
        if fresh:
            del self.env[k]
        return [head, *body, f"{ind}}}"]

    def assign(self, target, value, depth, top, node):
        ind = "    " * depth
        if isinstance(target, ast.Name):
            v = self.expr(value)
            return [self._bind(target.id, v, ind, top, node)]
        if isinstance(target, ast.Tuple):
            v = self.expr(value)
            if v.t.kind not in ("a", "t") or v.t.n != len(target.elts):
                self.fail(node, f"unpacking {len(target.elts)} names from a {v.t!r}")
            self.tmp += 1
            tmp = f"so3_tmp_{self.tmp}"  # (a Python name so3_... is renamed: no clash)
            self.internal.add(tmp)
            lines = [f"{ind}{self.tr.c_type(v.t)} {tmp} = {v.c};"] if top else []
            if not top:  # a temporary inside a block: declare it at the top
                self.declared_top[tmp] = v.t
                lines = [f"{ind}{tmp} = {v.c};"]
            for i, el in enumerate(target.elts):
                if not isinstance(el, ast.Name):
                    self.fail(node, "unpacking into something other than names")
                if el.id == "_":  # Python's name for a value not used: not bound in C (no unused variable)
                    continue
                item = _Val(f"{tmp}.v[{i}]", REAL) if v.t.kind == "a" else _Val(f"{tmp}.f{i}", v.t.items[i])
                lines.append(self._bind(el.id, item, ind, top, node))
            return lines
        if isinstance(target, ast.Subscript):
            base = self.expr(target.value)
            if base.t.kind != "ptr" or base.t.const:
                self.fail(node, f"assigning into an element of a {base.t!r} "
                                "(only the law's dc and aux arrays are written)")
            idx = self.index(target.slice, node)
            v = self.expr(value)
            if v.t not in (REAL, INT):
                self.fail(node, "storing a non-number into an array element")
            return [f"{ind}{base.c}[{idx}] = {v.c};"]
        self.fail(node, f"assigning to `{ast.unparse(target)}`")

    def _bind(self, name, v: _Val, ind, top, node):
        cn = c_ident(name)
        # a number bound to a name is a real (as numba unifies `n = 0` with a later `n = n + 0.5`);
        # only loop variables are integers
        t = REAL if v.t == INT and not (name in self.env and self.env[name] == INT) else v.t
        if t.kind in ("ptr", "params"):
            if name not in self.env and top:
                self.env[name] = t
                return f"{ind}{self.tr.c_type(t)}{cn} = {v.c};"
            self.fail(node, f"rebinding `{name}` to an array")
        if name in self.env:
            if name in self.args and self.env[name] != t:
                self.fail(node, f"rebinding the argument `{name}` to another type")
            if self.env[name] != t:
                if {self.env[name], t} <= {REAL, INT}:
                    t = self.env[name]
                else:
                    self.fail(node, f"`{name}` is a {self.env[name]!r} and then a {t!r}; use a new name")
            return f"{ind}{cn} = {v.c};"
        self.env[name] = t
        if top:
            return f"{ind}{self.tr.c_type(t)} {cn} = {v.c};"
        self.declared_top[name] = t
        return f"{ind}{cn} = {v.c};"

    # -- expressions ------------------------------------------------------------------------

    def cond(self, node) -> str:
        v = self.expr(node)
        if v.t not in (BOOL, INT, REAL):
            self.fail(node, f"a condition on a {v.t!r}")
        return _strip(v.c)

    def index(self, node, where) -> str:
        v = self.expr(node)
        if v.t != INT:
            self.fail(where, "an index that is not an integer (slices are not translated)")
        return _strip(v.c)

    def _conv(self, v: _Val, t: T) -> str:
        return v.c

    def expr(self, node, statement=False) -> _Val:
        tr = self.tr
        if isinstance(node, ast.Constant):
            x = node.value
            if isinstance(x, bool):
                return _Val("1" if x else "0", BOOL)
            if isinstance(x, int):
                return _Val(str(x) if x >= 0 else f"({x})", INT)
            if isinstance(x, float):
                return _Val(tr.literal(x) if x >= 0 else f"({tr.literal(x)})", REAL)
            self.fail(node, f"the constant {x!r}")
        if isinstance(node, ast.Name):
            if node.id in self.env:
                return _Val(c_ident(node.id), self.env[node.id])
            return self.global_value(node, self.resolve(node))
        if isinstance(node, ast.Attribute):
            base = node.value
            if isinstance(base, ast.Name) and base.id in self.env:
                t = self.env[base.id]
                if t != PARAMS:
                    self.fail(node, f"the attribute `.{node.attr}` of a {t!r}")
                fields = tr.params_fields
                if fields is None or node.attr not in fields:
                    valid = ", ".join(fields or ())
                    raise TranslationError(f"{_where(self.py, node)}: `{ast.unparse(node)}` is not a field of the "
                                           f"law's Params (fields: {valid})")
                return _Val(f"{c_ident(base.id)}->{node.attr}", fields[node.attr])
            return self.global_value(node, self.resolve(node))
        if isinstance(node, ast.BinOp):
            return self.binop(node)
        if isinstance(node, ast.UnaryOp):
            v = self.expr(node.operand)
            if isinstance(node.op, ast.USub) and v.t in (REAL, INT):
                return _Val(f"(-{v.c})", v.t)
            if isinstance(node.op, ast.UAdd) and v.t in (REAL, INT):
                return v
            if isinstance(node.op, ast.Not) and v.t in (REAL, INT, BOOL):
                return _Val(f"(!{v.c})", BOOL)
            self.fail(node, f"the unary `{ast.unparse(node)}` on a {v.t!r}")
        if isinstance(node, ast.BoolOp):
            op = " && " if isinstance(node.op, ast.And) else " || "
            vals = [self.expr(x) for x in node.values]
            for v in vals:
                if v.t not in (BOOL, INT, REAL):
                    self.fail(node, "`and`/`or` on a tuple")
            return _Val("(" + op.join(v.c for v in vals) + ")", BOOL)
        if isinstance(node, ast.Compare):
            parts = []
            left = self.expr(node.left)
            for op, right_node in zip(node.ops, node.comparators):
                right = self.expr(right_node)
                c = _CMPOPS.get(type(op))
                if c is None or left.t not in (REAL, INT) or right.t not in (REAL, INT):
                    self.fail(node, f"the comparison `{ast.unparse(node)}`")
                parts.append(f"{left.c} {c} {right.c}")
                left = right
            return _Val("(" + " && ".join(parts) + ")", BOOL)
        if isinstance(node, ast.IfExp):
            c = self.cond(node.test)
            a, b = self.expr(node.body), self.expr(node.orelse)
            t = _unify(a.t, b.t, _where(self.py, node))
            return _Val(f"({c} ? {a.c} : {b.c})", t)
        if isinstance(node, ast.Tuple):
            vals = [self.expr(x) for x in node.elts]
            t = tup(v.t for v in vals)
            if t.kind == "a":
                return _Val(f"(({tr.c_type(t)}){{{{{', '.join(_strip(v.c) for v in vals)}}}}})", t)
            return _Val(f"(({tr.c_type(t)}){{{', '.join(_strip(v.c) for v in vals)}}})", t)
        if isinstance(node, ast.Subscript):
            base = self.expr(node.value)
            if base.t.kind == "ptr":
                return _Val(f"{base.c}[{self.index(node.slice, node)}]", REAL)
            if base.t.kind == "a":
                return _Val(f"{base.c}.v[{self.index(node.slice, node)}]", REAL)
            if base.t.kind == "t":
                k = node.slice
                if not (isinstance(k, ast.Constant) and isinstance(k.value, int) and 0 <= k.value < base.t.n):
                    self.fail(node, "indexing a tuple of tuples with anything but a constant in range")
                return _Val(f"{base.c}.f{k.value}", base.t.items[k.value])
            self.fail(node, f"indexing a {base.t!r}")
        if isinstance(node, ast.Call):
            return self.call(node, statement)
        self.fail(node, f"the expression `{ast.unparse(node)}`")

    def binop(self, node) -> _Val:
        a, b = self.expr(node.left), self.expr(node.right)
        if a.t not in (REAL, INT) or b.t not in (REAL, INT):
            self.fail(node, f"`{ast.unparse(node)}` on a {a.t!r} and a {b.t!r} (use the tuple algebra)")
        if isinstance(node.op, ast.Pow):
            if isinstance(node.right, ast.Constant) and node.right.value == 2 and isinstance(node.right.value, int):
                self.tr.uses_sq = True
                return _Val(f"so3_sq({_strip(a.c)})", REAL)
            return _Val(f"{self.tr.libm('pow')}({_strip(self._real(a))}, {_strip(self._real(b))})", REAL)
        op = _BINOPS.get(type(node.op))
        if op is None:
            self.fail(node, f"the operator in `{ast.unparse(node)}`")
        if isinstance(node.op, ast.Div):
            return _Val(f"({self._real(a)} / {self._real(b)})", REAL)
        t = INT if a.t == INT and b.t == INT else REAL
        return _Val(f"({a.c} {op} {b.c})", t)

    def _real(self, v: _Val) -> str:
        return f"((real_t){v.c})" if v.t == INT else v.c

    # -- names and calls --------------------------------------------------------------------

    def resolve(self, node):
        """The Python object a global name or dotted attribute denotes."""
        if isinstance(node, ast.Name):
            if node.id in self.globals:
                return self.globals[node.id]
            import builtins

            if hasattr(builtins, node.id):
                return getattr(builtins, node.id)
            self.fail(node, f"the unknown name `{node.id}`")
        if isinstance(node, ast.Attribute):
            base = self.resolve(node.value)
            if not isinstance(base, types.ModuleType) or not hasattr(base, node.attr):
                self.fail(node, f"the attribute `{ast.unparse(node)}`")
            return getattr(base, node.attr)
        self.fail(node, f"`{ast.unparse(node)}`")

    def global_value(self, node, obj) -> _Val:
        if isinstance(obj, bool):
            return _Val("1" if obj else "0", BOOL)
        if isinstance(obj, int):
            return _Val(str(obj), INT)
        if isinstance(obj, float):
            return _Val(self.tr.literal(obj) if obj >= 0 else f"({self.tr.literal(obj)})", REAL)
        self.fail(node, f"the global `{ast.unparse(node)}` ({type(obj).__name__}) used as a value")

    def call(self, node, statement=False) -> _Val:
        if node.keywords:
            self.fail(node, "a call with keyword arguments")
        if any(isinstance(a, ast.Starred) for a in node.args):
            self.fail(node, "a call with *args")
        func = node.func
        if isinstance(func, ast.Name) and func.id in self.env:
            self.fail(node, f"calling the local value `{func.id}`")
        obj = self.resolve(func)
        import builtins

        if obj is builtins.len:
            v = self.expr(node.args[0])
            if v.t.kind not in ("a", "t"):
                self.fail(node, f"`len` of a {v.t!r}")
            return _Val(str(v.t.n), INT)
        args = [self.expr(a) for a in node.args]
        if obj is builtins.abs:
            self._want_real(node, args, 1)
            return _Val(f"{self.tr.libm('fabs')}({_strip(self._real(args[0]))})", REAL)
        if obj in (builtins.min, builtins.max):
            if len(args) < 2:
                self.fail(node, "`min`/`max` of fewer than two numbers")
            self._want_real(node, args, len(args))
            self.tr.uses_minmax = True
            name = "so3_min" if obj is builtins.min else "so3_max"
            c = self._real(args[0])
            for a in args[1:]:
                c = f"{name}({_strip(c)}, {_strip(self._real(a))})"
            return _Val(c, REAL)
        if obj is builtins.float:
            self._want_real(node, args, 1)
            return _Val(self._real(args[0]), REAL)
        if isinstance(obj, types.BuiltinFunctionType) and getattr(obj, "__module__", None) == "math" or \
                (callable(obj) and getattr(math, getattr(obj, "__name__", ""), None) is obj):
            name = obj.__name__
            if name not in LIBM:
                self.fail(node, f"`math.{name}` (the C libm functions a law may use: {', '.join(LIBM)})")
            self._want_real(node, args, len(args))
            return _Val(f"{self.tr.libm(name)}({', '.join(_strip(self._real(a)) for a in args)})", REAL)
        py = getattr(obj, "py_func", None)
        if py is None and getattr(obj, "_so3control_jit", False):
            py = obj
        if py is None:
            self.fail(node, f"the call of `{ast.unparse(func)}` "
                            "(not a compiled function: decorate it with so3control.jit)")
        argtypes = [a.t for a in args]
        fn = self.tr.function(py, argtypes)
        if fn.ret.kind == "void" and not statement:
            self.fail(node, f"the value of `{ast.unparse(func)}`, which returns nothing,")
        return _Val(f"{fn.name}({', '.join(_strip(a.c) for a in args)})", fn.ret)

    def _want_real(self, node, args, n):
        if len(args) != n or any(a.t not in (REAL, INT) for a in args):
            self.fail(node, f"`{ast.unparse(node)}` on something other than {n} number(s)")


def _load(target):
    t = ast.parse(ast.unparse(target), mode="eval").body
    return ast.copy_location(t, target)


def _strip(c: str) -> str:
    """Drop one pair of outer parentheses where they enclose the whole expression (for argument,
    index and initialiser positions, where the expression stands alone)."""
    if c.startswith("(") and c.endswith(")"):
        depth = 0
        for i, ch in enumerate(c):
            depth += ch == "("
            depth -= ch == ")"
            if depth == 0 and i < len(c) - 1:
                return c
        return c[1:-1]
    return c
