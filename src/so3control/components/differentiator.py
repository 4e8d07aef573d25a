"""Second-order Levant robust exact differentiator, equation (15) of the paper, per axis.

Run on x1 with the known input x2 (dx1/dt = x2 + d), it estimates x1 (x̄1), the disturbance d (d̄)
and dd/dt (e):

    v0 = −k_a L^(1/3) sig(x̄1 − x1, 2/3) + d̄
    v1 = −k_b L^(1/2) sig(d̄ − v0, 1/2) + e
    dx̄1/dt = x2 + v0,   dd̄/dt = v1,   de/dt = −k_c L sign(e − v1)

L must bound |d²d/dt²| and k_c > 1. Levant's standard gains are (k_a, k_b, k_c) = (2, 1.5, 1.1) or
(3, 1.5, 1.1); the paper prints (2.5, 0.01, 0.01), with which d̄ cannot follow its own d.
"""

from __future__ import annotations

import math

from so3control._jit import jit
from so3control.geometry._la import sig, sign


@jit
def levant_axis(x1, x2, xbar1, dbar, e, kaL, kbL, kcL):
    """(dx̄1/dt, dd̄/dt, de/dt) of one axis of (15), with kaL = k_a L^(1/3), kbL = k_b L^(1/2),
    kcL = k_c L; dd̄/dt is v1, which the control law uses too."""
    v0 = -kaL * sig(xbar1 - x1, 2.0 / 3.0) + dbar
    v1 = -kbL * sig(dbar - v0, 0.5) + e
    return x2 + v0, v1, -kcL * sign(e - v1)


def levant_constants(k_a: float, k_b: float, k_c: float, L: float) -> dict[str, float]:
    """The gains of (15) as the law uses them: kaL = k_a L^(1/3), kbL = k_b L^(1/2), kcL = k_c L
    (computed once per controller, not at every evaluation)."""
    return {"kaL": k_a * L ** (1.0 / 3.0), "kbL": k_b * math.sqrt(L), "kcL": k_c * L}


@jit
def levant(x1, x2, xbar1, dbar, e, kaL, kbL, kcL):
    """(15) on 3-vectors: returns the 3-tuples (dx̄1/dt, dd̄/dt = v1, de/dt); kaL, kbL, kcL from
    ``levant_constants``."""
    a = levant_axis(x1[0], x2[0], xbar1[0], dbar[0], e[0], kaL, kbL, kcL)
    b = levant_axis(x1[1], x2[1], xbar1[1], dbar[1], e[1], kaL, kbL, kcL)
    c = levant_axis(x1[2], x2[2], xbar1[2], dbar[2], e[2], kaL, kbL, kcL)
    return (a[0], b[0], c[0]), (a[1], b[1], c[1]), (a[2], b[2], c[2])
