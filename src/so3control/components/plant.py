"""The rigid-body attitude dynamics, equation (1) of the paper.

    dR/dt = R hat(Omega)
    J dOmega/dt + Omega × J Omega = tau + d

R [-] maps body to inertial; Omega [rad/s], tau and d [N·m] are body-frame; J [kg·m²] is any
symmetric positive-definite matrix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from so3control._jit import jit
from so3control.geometry import _la
from so3control.validate import spd_matrix


@jit
def dOmega_t(Omega, tau, d, J, Jinv):
    """dOmega/dt = J⁻¹(tau + d − Omega × J Omega) (1)."""
    return _la.matvec(Jinv, _la.sub(_la.add(tau, d), _la.cross(Omega, _la.matvec(J, Omega))))


@dataclass(frozen=True)
class RigidBody:
    """A rigid body with inertia ``J`` [kg·m²], (3, 3) symmetric positive definite."""

    J: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "J", spd_matrix("J", self.J))

    @property
    def Jinv(self) -> np.ndarray:
        return np.linalg.inv(self.J)

    def dOmega(self, Omega, tau, d=(0.0, 0.0, 0.0)) -> np.ndarray:
        """Angular acceleration [rad/s²], shape (3,)."""
        J = _la.mat(self.J)
        return _la.as_array(dOmega_t(tuple(map(float, Omega)), tuple(map(float, tau)),
                                     tuple(map(float, d)), J, _la.mat(self.Jinv)))

    def kinetic_energy(self, Omega) -> float:
        """½ Omegaᵀ J Omega [J]."""
        Omega = np.asarray(Omega, float)
        return 0.5 * float(Omega @ self.J @ Omega)

    def angular_momentum(self, R, Omega) -> np.ndarray:
        """Inertial-frame angular momentum R J Omega [kg·m²/s], conserved when tau + d = 0."""
        return np.asarray(R, float) @ self.J @ np.asarray(Omega, float)
