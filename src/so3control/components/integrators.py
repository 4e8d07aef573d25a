"""The integrator slot: fixed-step explicit Runge-Kutta-Munthe-Kaas methods on SO(3) × Rⁿ.

An integrator is its Butcher tableau (A, b, c) applied in the Lie algebra: stage i is evaluated at
R exp(θ̂_i), Omega + h Σ_j a_ij dΩ_j, x + h Σ_j a_ij dx_j with θ_i = h Σ_j a_ij K_j and
K_j = dexpinv(θ_j, Ω_j) (Munthe-Kaas 1998; Iserles, Munthe-Kaas, Nørsett and Zanna, Acta Numerica
2000), and the step ends at R exp(h Σ b_j K_j). So R stays on SO(3) to round-off, and the order of
the method is that of its tableau for orders ≤ 4 with the dexpinv correction truncated as here
(``_loop_parts.dexpinv_t``: the two-term series, exact to the third order in θ, which every stage of
an order-4 method needs).

Built-ins, found by ``type`` (``simulation.integrator`` of a scenario)::

    rk4     the classical RK4 tableau, written out by hand in the loop (``_loop.rkmk4_step``): order 4
    euler   explicit Euler with the exponential map (``_loop.euler_step``): order 1
    heun    Heun's method (the explicit trapezoid), run from its tableau: order 2

A user's integrator is a subclass of ``Integrator`` that states its tableau, named as
``simulation.integrator = "my_rk.py:Kutta3"``; it runs from its tableau (``_loop.tableau_step``,
at most ``MAX_STAGES`` stages) in the compiled loop, its numbers compiled in as constants::

    class Kutta3(Integrator):
        A = ((0, 0, 0), (0.5, 0, 0), (-1, 2, 0))
        b = (1 / 6, 2 / 3, 1 / 6)
        ORDER = 3
"""

from __future__ import annotations

import math

from so3control.exceptions import InputError

MAX_STAGES = 7  # the loop's work arrays (``_loop.MAX_STAGES``)


class Integrator:
    """An explicit RKMK method: ``A`` (s rows of s numbers, zero on and above the diagonal), ``b``
    (s weights summing to 1), ``c`` (the stage times, default the row sums of A, which they must
    equal), ``ORDER`` (the order it is stated to have; the tests measure it)."""

    SLOT = "integrators"  # a plugin's entry-point group: so3control.integrators

    TYPE = ""  # a built-in's `simulation.integrator` name
    A: tuple = ()
    b: tuple = ()
    c: tuple | None = None
    ORDER: int | None = None
    STEP = "tableau_step"  # the loop's step function: the tableau, or a built-in's own code

    def __init__(self):
        self._packed = self.check()

    @classmethod
    def check(cls) -> tuple:
        """The tableau, checked, packed as the loop reads it: (s, A row-major in MAX_STAGES², b, c)."""
        name = f"{cls.__module__}.{cls.__qualname__}"
        try:
            b = [float(v) for v in cls.b]
            A = [[float(v) for v in row] for row in cls.A]
            c = [float(v) for v in cls.c] if cls.c is not None else [math.fsum(row) for row in A]
        except (TypeError, ValueError):
            raise InputError(f"integrator {name}: A, b and c must be numbers (A a tuple of rows)") from None
        s = len(b)
        if not 1 <= s <= MAX_STAGES:
            raise InputError(f"integrator {name}: b has {s} weights; give 1 to {MAX_STAGES} stages")
        if len(A) != s or any(len(row) != s for row in A) or len(c) != s:
            raise InputError(f"integrator {name}: A must be {s} rows of {s} numbers and c {s} numbers, as b")
        if not all(math.isfinite(v) for v in b + c + [v for row in A for v in row]):
            raise InputError(f"integrator {name}: every number of the tableau must be finite")
        if any(A[i][j] != 0.0 for i in range(s) for j in range(i, s)):
            raise InputError(f"integrator {name}: A must be zero on and above its diagonal (an explicit method)")
        if abs(math.fsum(b) - 1.0) > 1e-12:
            raise InputError(f"integrator {name}: the weights b must sum to 1 (they sum to {math.fsum(b):.15g})")
        if any(abs(c[i] - math.fsum(A[i])) > 1e-12 for i in range(s)):
            raise InputError(f"integrator {name}: c must be the row sums of A (the stages' times)")
        flat = [0.0] * (MAX_STAGES * MAX_STAGES)
        for i in range(s):
            for j in range(s):
                flat[MAX_STAGES * i + j] = A[i][j]
        pad = [0.0] * (MAX_STAGES - s)
        return tuple([float(s)] + flat + b + pad + c + pad)

    def packed(self) -> tuple:
        return self._packed


class RKMK4(Integrator):
    """The classical RK4 tableau in the Lie algebra (RKMK4): order 4, four stages."""

    TYPE = "rk4"
    A = ((0.0, 0.0, 0.0, 0.0), (0.5, 0.0, 0.0, 0.0), (0.0, 0.5, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0))
    b = (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0)
    ORDER = 4
    STEP = "rkmk4_step"


class EulerExp(Integrator):
    """Explicit Euler, R by the exponential map: order 1, one stage."""

    TYPE = "euler"
    A = ((0.0,),)
    b = (1.0,)
    ORDER = 1
    STEP = "euler_step"


class Heun(Integrator):
    """Heun's method, the explicit trapezoid: order 2, two stages (run from its tableau)."""

    TYPE = "heun"
    A = ((0.0, 0.0), (1.0, 0.0))
    b = (0.5, 0.5)
    ORDER = 2


def builtin_names() -> tuple[str, ...]:
    from so3control.components._component import builtin_types

    return tuple(builtin_types(Integrator))


def resolve(name, where: str = "simulation.integrator") -> Integrator:
    """The integrator ``name`` names: a built-in ``type`` (``builtin_names()``), a user's
    ``"module:Class"`` / ``"path/to/file.py:Class"`` (a subclass of ``Integrator``), or an instance."""
    from so3control._text import suggest
    from so3control.components._component import builtin_types, is_user_type

    if isinstance(name, Integrator):
        return name
    if isinstance(name, type) and issubclass(name, Integrator) and name is not Integrator:
        return name()
    if not isinstance(name, str):
        raise InputError(f"`{where}` must be an integrator's name or 'module:Class', got {name!r}")
    types = builtin_types(Integrator)
    if name in types:
        return types[name]()
    if is_user_type(name):
        from so3control.components._user import load_class

        return load_class(name, Integrator, where.rsplit(".", 1)[0] + ".integrator"
                          if where.endswith("integrator") else where)()
    raise InputError(f"`{where}` must be one of {', '.join(types)} or your own 'file.py:Class' (a subclass of "
                     f"so3control.components.integrators.Integrator), got {name!r}" + suggest(name, types))
