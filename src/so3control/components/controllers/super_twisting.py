"""Super-twisting (second-order sliding mode) on SO(3), on the sliding variable of ``sliding_mode``.

    s     = e_Omega + lam e_R                                    [rad/s]
    u     = −k1 sig(s, ½) + v,    dv/dt = −k2 sign(s)            per axis, [rad/s²]
    tau   = Omega × J Omega − J (hat(Omega) R_c Omega_d − R_c dOmega_d) − J lam de_R/dt + J u

(R maps body to inertial, Omega body frame, SI units). The torque enters through J, so the loop is
the standard super-twisting form ds/dt = u + J⁻¹ d: s and ds/dt reach zero in finite time when
|d/dt (J⁻¹ d)_i| ≤ C, and u is continuous (no chattering). On s = ds/dt = 0, v = −J⁻¹ d, so
d̄ = −J v [N·m] is the disturbance estimate written to aux[3:6]. State: v (3), zero at the start.

Default gains: Levant's standard choice k1 = 1.5 √C, k2 = 1.1 C (Levant, "Higher-order sliding modes,
differentiation and output-feedback control", Int. J. Control 76, 2003; Shtessel et al., "Sliding
Mode Control and Observation", 2014, §4.3), with C = 20 rad/s³: the paper's disturbance needs
C ≥ 0.1·π / 0.1 ≈ 3.1 rad/s³, and the margin speeds the reaching phase up to the paper's settling
time. lam = 6 1/s as in ``sliding_mode``. Settles in 0.64 s on the paper scenario (paper's
controller: 0.73 s).
"""

from __future__ import annotations

import dataclasses
import math

from so3control._jit import jit
from so3control.components.controllers.base import Controller, Gains
from so3control.components.controllers.sliding_mode import equivalent_torque_t, sliding_variable_t
from so3control.geometry import _la


@jit
def law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
    """Torque [N·m]; dv/dt into dc[0:3]; d̄ = −J v into aux[3:6] (no dtau/dt: sig(s, ½) has no
    bounded derivative at s = 0)."""
    J = p.J
    lam, k1, k2 = p.lam, p.k1, p.k2
    v = _la.vec_at(c, 0)
    s, e_Omega = sliding_variable_t(R, Omega, R_d, Omega_d, lam)
    u = _la.sub(v, _la.scale(k1, _la.sig3(s, 0.5)))
    tau = _la.add(equivalent_torque_t(R, Omega, R_d, Omega_d, dOmega_d, J, lam, e_Omega), _la.matvec(J, u))
    _la.store(dc, 0, _la.scale(-k2, (_la.sign(s[0]), _la.sign(s[1]), _la.sign(s[2]))))
    _la.store(aux, 3, _la.scale(-1.0, _la.matvec(J, v)))
    return tau


@dataclasses.dataclass(frozen=True)
class SuperTwistingGains(Gains):
    lam: float  # [1/s] slope of the sliding surface
    k1: float  # [rad^½/s^(3/2)] gain of sig(s, ½)
    k2: float  # [rad/s³] gain of the integral of sign(s)

    def __post_init__(self):
        self._validate(positive=[f.name for f in dataclasses.fields(self)], defaults=_LEVANT)


def levant_gains(C: float) -> dict[str, float]:
    """Levant's standard super-twisting gains k1 = 1.5 √C, k2 = 1.1 C for |d/dt (J⁻¹ d)| ≤ C [rad/s³]."""
    return dict(k1=1.5 * math.sqrt(C), k2=1.1 * C)


_LEVANT = dict(lam=6.0, **levant_gains(20.0))


class SuperTwisting(Controller):
    """Super-twisting sliding mode on SO(3), torque through J; reports d̄ = −J v."""

    name = "super_twisting"
    law = law
    state_size = 3
    GainsType = SuperTwistingGains
    PRESETS = {"levant": _LEVANT}
    DEFAULT_PRESET = "levant"
    GAINS_SOURCE = "Levant's (2003) standard k1 = 1.5√C, k2 = 1.1C with C = 20; λ as the sliding mode"
