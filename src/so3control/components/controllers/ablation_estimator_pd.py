"""Ablation of the paper's law: its Levant differentiator's d̄ fed to Lee's geometric PD.

The law of ``continuous_smc`` is two halves, the Levant differentiator (15) that estimates d and
the terminal sliding mode (16)-(19) that uses it. This entry keeps the first half,
``continuous_smc.estimator_t`` (the same compiled function, on the same x1 and x2), and replaces the
second by the geometric PD of ``geometric_pd`` minus the estimate: "the estimator without the
terminal sliding mode".

=============  =====  ==================================================================
symbol         eq.    meaning
=============  =====  ==================================================================
e_R, e_Omega   (2)    attitude and rate errors
x1             (9)    J e_Omega + k1 e_R (the differentiator's signal; k1 does not enter tau)
x2             (11)   tau + f_s, tau the torque commanded now
x̄1, d̄, e       (15)   the Levant differentiator's states, d̄ the estimate of d [N·m]
tau                   −k_R e_R − k_Omega e_Omega + Omega × J Omega
                      − J (hat(Omega) R_c Omega_d − R_c dOmega_d) − d̄
=============  =====  ==================================================================

R maps body to inertial, Omega is the body rate [rad/s], tau and d̄ [N·m], SI units. Since
dx1/dt = x2 + d (the paper's (11)), the differentiator estimates d whatever law produces tau.
State: (x̄1, d̄, e), 9 entries; x̄1 = x1(0), d̄ = e = 0 at the start. Departure from the paper's law:
its torque is not a state, so the loop does not tell it the applied torque, and x2 uses the
commanded one; behind saturation, a mixer or motor lag the shortfall is read as disturbance (as any
disturbance observer fed its own command reads it). d̄ goes to aux[3:6].

Preset ``lee2010_levant``: k_R = 8.81 N·m/rad, k_Omega = 2.54 N·m·s/rad of ``geometric_pd`` (Lee,
Leok and McClamroch, CDC 2010), and the paper's k1 = 1.2 with Levant's differentiator gains
k_a = 2, k_b = 1.5, k_c = 1.1, L = 1 (``continuous_smc``'s ``levant`` preset). So this entry minus
``geometric_pd`` is the estimator's contribution, and ``continuous_smc`` minus this entry the
sliding mode's.
"""

from __future__ import annotations

import dataclasses

from so3control._jit import jit
from so3control.components.controllers import geometric_pd
from so3control.components.controllers.base import Controller, Gains
from so3control.components.controllers.continuous_smc import _PAPER, check_levant_gains, estimator_t, x1_t
from so3control.components.differentiator import levant_constants
from so3control.geometry import _la


@jit
def init_law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, p, c):
    """The initial state into c (9 entries): x̄1 = x1(0) (9), d̄ = e = 0, as the paper's law starts."""
    for i in range(9):
        c[i] = 0.0
    _la.store(c, 0, x1_t(R, Omega, R_d, Omega_d, p.J, p.k1))


@jit
def law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
    """Torque [N·m]: geometric PD − d̄; d/dt of (x̄1, d̄, e) into dc[0:9]."""
    dbar = _la.vec_at(c, 3)
    tau = _la.sub(geometric_pd.pd_torque_t(R, Omega, R_d, Omega_d, dOmega_d, p.J, p.k_R, p.k_Omega), dbar)
    _, _, dxbar1, v1, de = estimator_t(R, Omega, R_d, Omega_d, dOmega_d, tau, _la.vec_at(c, 0), dbar,
                                       _la.vec_at(c, 6), p)  # x1, x2: the sliding mode's, not used here
    _la.store(dc, 0, dxbar1)
    _la.store(dc, 3, v1)
    _la.store(dc, 6, de)
    _la.store(aux, 3, dbar)
    return tau


@dataclasses.dataclass(frozen=True)
class EstimatorPDGains(Gains):
    k_R: float  # [N·m/rad]
    k_Omega: float  # [N·m·s/rad]
    k1: float  # (9) weight of e_R in x1
    k_a: float  # (15) differentiator gains
    k_b: float
    k_c: float
    L: float  # (15) bound on |d²d/dt²| [N·m/s²]

    def __post_init__(self):
        self._validate(positive=[f.name for f in dataclasses.fields(self)], defaults=_PRESET)
        check_levant_gains(self)


_PRESET = dict(**geometric_pd.GeometricPD.PRESETS["lee2010"], k1=_PAPER["k1"], k_a=2.0, k_b=1.5, k_c=1.1,
               L=_PAPER["L"])


class EstimatorPD(Controller):
    """Lee's geometric PD minus the paper's Levant estimate d̄: the ablation without the sliding mode."""

    name = "ablation_estimator_pd"
    law = law
    init_law = init_law  # the initial state, compiled (and exported to C with the law)
    state_size = 9
    GainsType = EstimatorPDGains
    DERIVED = ("kaL", "kbL", "kcL")
    PRESETS = {"lee2010_levant": _PRESET}
    DEFAULT_PRESET = "lee2010_levant"
    GAINS_SOURCE = "the PD gains of Lee et al. (2010); the paper's k1, L and Levant's (2, 1.5, 1.1)"

    def derived_params(self) -> dict[str, float]:
        g = self.gains
        return levant_constants(g.k_a, g.k_b, g.k_c, g.L)
