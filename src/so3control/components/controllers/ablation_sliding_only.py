"""Ablation of the paper's law: its terminal sliding mode with the estimate held at zero.

The law of ``continuous_smc`` is two halves, the Levant differentiator (15) that estimates d and
the terminal sliding mode on dtau/dt (16)-(19) that uses the estimate. This entry keeps the second
half, ``continuous_smc.sliding_rate_t`` (the same compiled function), with d̄ = 0 and v1 = dd̄/dt = 0
and no differentiator at all: "the sliding mode without the estimator".

=============  =====  ==================================================================
symbol         eq.    meaning
=============  =====  ==================================================================
x1             (9)    J e_Omega + k1 e_R
x2             (11)   tau_applied + f_s
z, s           (16)   z = x2 (d̄ = 0),  s = sig(z, a/b) + k_o x1
U              (18)   −(k_o b/a) sig(z, 2 − a/b) − k_o sig(s, ξ)  (v1 = 0)
dtau/dt        (17)   U − G − H J⁻¹ (tau − Omega × J Omega)
=============  =====  ==================================================================

R maps body to inertial, Omega is the body rate [rad/s], tau [N·m], SI units. State: tau (3),
zero at the start; like the paper's law it is told the torque the actuators apply (``tau_applied``)
and has the same optional anti-windup ``k_aw``. With d ≠ 0 the closed loop is dx1/dt = x2 + d,
dx2/dt = U + H J⁻¹ d: the disturbance enters unestimated, and only the sliding mode's own
robustness holds e_R. Rejoined with the estimator (``continuous_smc.estimator_t``) it is the paper's
law: at x̄1 = x1, d̄ = e = 0 the paper's law gives exactly this dtau/dt
(tests/test_practitioner_laws.py).

Preset ``paper``: the paper's (36) k1 = 1.2, k_o = 8, a = 11, b = 7, ξ = 0.5 (those of
``continuous_smc``'s ``levant`` preset without the differentiator's gains).
"""

from __future__ import annotations

import dataclasses

from so3control._jit import jit
from so3control.components.controllers.base import Controller, Gains
from so3control.components.controllers.continuous_smc import _PAPER, check_sliding_gains, f_s_t, sliding_rate_t, x1_t
from so3control.geometry import _la


@jit
def law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
    """Torque tau (the state); dtau/dt of (17) with d̄ = v1 = 0 into dc[0:3]."""
    tau = _la.vec_at(c, 0)
    tau_a = tau_applied
    x1 = x1_t(R, Omega, R_d, Omega_d, p.J, p.k1)
    x2 = _la.add(tau_a, f_s_t(R, Omega, R_d, Omega_d, dOmega_d, p.J, p.k1))
    z = (0.0, 0.0, 0.0)  # d̄ and its rate held at zero: the sliding mode without the estimator
    dtau, _ = sliding_rate_t(R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau, tau_a, x1, x2, z, z, p)
    _la.store(dc, 0, dtau)
    _la.store(aux, 0, dtau)
    return tau


@dataclasses.dataclass(frozen=True)
class SlidingOnlyGains(Gains):
    """The sliding-mode gains of ``ContinuousSMCGains``: (9), (16), (18) and the anti-windup."""

    k1: float  # (9) weight of e_R in x1
    k_o: float  # (16), (18)
    a: float  # (16) numerator of the power a/b (odd)
    b: float  # (16) denominator (odd)
    xi: float  # (18) power ξ of s, in (0, 1)
    k_aw: float = 0.0  # anti-windup rate [1/s] (not in the paper)

    def __post_init__(self):
        self._validate(positive=("k1", "k_o"), nonnegative=("k_aw",), defaults=_SLIDING)
        check_sliding_gains(self)


_SLIDING = {k: _PAPER[k] for k in ("k1", "k_o", "a", "b", "xi")}


class SlidingOnly(Controller):
    """The paper's terminal sliding mode (17) with d̄ = 0: the ablation without the estimator."""

    name = "ablation_sliding_only"
    law = law
    state_size = 3
    torque_state_index = 0
    GainsType = SlidingOnlyGains
    DERIVED = ("ab",)
    PRESETS = {"paper": _SLIDING}
    DEFAULT_PRESET = "paper"
    GAINS_SOURCE = "the paper's (36) k1, k_o, a, b, ξ (as continuous_smc), no differentiator"

    def derived_params(self) -> dict[str, float]:
        return {"ab": self.gains.a / self.gains.b}
