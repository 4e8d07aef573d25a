"""Geometric PD attitude tracking on SO(3) (Lee, Leok and McClamroch, CDC 2010, eq. (11)):

    tau = −k_R e_R − k_Omega e_Omega + Omega × J Omega
          − J (hat(Omega) Rᵀ R_d Omega_d − Rᵀ R_d dOmega_d)

with e_R, e_Omega of (2). Stateless. Default gains: k_R = 8.81 N·m/rad, k_Omega = 2.54 N·m·s/rad,
the values of Lee et al. (2010) for J = diag(0.0820, 0.0845, 0.1377) kg·m², close to the paper's
J = diag(0.1, 0.1, 0.15).
"""

from __future__ import annotations

import dataclasses

from so3control._jit import jit
from so3control.components.controllers.base import Controller, Gains
from so3control.geometry import _la
from so3control.geometry.attitude_error import e_Omega_t, e_R_t, feedforward_t


@jit
def pd_torque_t(R, Omega, R_d, Omega_d, dOmega_d, J, k_R, k_Omega):
    """The PD law above [N·m]."""
    feedback = _la.add(_la.scale(-k_R, e_R_t(R, R_d)), _la.scale(-k_Omega, e_Omega_t(R, R_d, Omega, Omega_d)))
    return _la.add(feedback, feedforward_t(R, Omega, R_d, Omega_d, dOmega_d, J))


@jit
def law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
    return pd_torque_t(R, Omega, R_d, Omega_d, dOmega_d, p.J, p.k_R, p.k_Omega)


@dataclasses.dataclass(frozen=True)
class GeometricPDGains(Gains):
    k_R: float  # [N·m/rad]
    k_Omega: float  # [N·m·s/rad]

    def __post_init__(self):
        self._validate(positive=("k_R", "k_Omega"), defaults=GeometricPD.PRESETS["lee2010"])


class GeometricPD(Controller):
    """Lee's geometric PD tracking controller on SO(3)."""

    name = "geometric_pd"
    law = law
    state_size = 0
    GainsType = GeometricPDGains
    PRESETS = {"lee2010": dict(k_R=8.81, k_Omega=2.54)}
    DEFAULT_PRESET = "lee2010"
    GAINS_SOURCE = "Lee, Leok and McClamroch (2010), for a J close to the paper's"
