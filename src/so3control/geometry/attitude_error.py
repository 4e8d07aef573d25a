"""Attitude tracking errors on SO(3), equations (2), (4) and (8) of the paper, corrected.

    R_c     = Rᵀ R_d
    e_R     = ½ vee(R_dᵀ R − Rᵀ R_d)          (2)
    e_Omega = Omega − R_c Omega_d             (2)
    Psi     = ½ tr(I − R_dᵀ R)                (4, with the trace the paper omits)
    de_R/dt = ½ Ξ e_Omega,  Ξ = tr(R_c) I − R_c
    dPsi/dt = e_R · e_Omega                   (8, a dot product)

Matrices are 9-tuples, vectors 3-tuples (see ``_la``); ``errors`` is the numpy front.
"""

from __future__ import annotations

import math

import numpy as np

from so3control._jit import jit
from so3control.geometry import _la


@jit
def e_R_t(R, R_d):
    """e_R = ½ vee(R_dᵀR − RᵀR_d) (2)."""
    R_c = _la.matTmul(R, R_d)
    return _la.scale(0.5, _la.vee(_la.msub(_la.transpose(R_c), R_c)))


@jit
def e_Omega_t(R, R_d, Omega, Omega_d):
    """e_Omega = Omega − Rᵀ R_d Omega_d (2)."""
    return _la.sub(Omega, _la.matvec(_la.matTmul(R, R_d), Omega_d))


@jit
def Psi_t(R, R_d):
    """Psi = ½ tr(I − R_dᵀ R) (4): 1 − cos(angle of R_dᵀR), in [0, 2]."""
    return 0.5 * (3.0 - _la.trace(_la.matTmul(R_d, R)))


@jit
def error_angle_t(R, R_d):
    """The angle θ [rad] of R_dᵀR, in [0, π], as atan2(sin θ, cos θ) with sin θ = ½|vee(R_c − R_cᵀ)|
    and cos θ = ½(tr R_c − 1), R_c = R_dᵀR: accurate near 0 as near π (Ψ = 1 − cos θ alone loses
    θ below about 1e-7 rad to round-off), and cheaper than through the quaternion."""
    R_c = _la.matTmul(R_d, R)
    s = 0.5 * math.sqrt((R_c[7] - R_c[5]) ** 2 + (R_c[2] - R_c[6]) ** 2 + (R_c[3] - R_c[1]) ** 2)
    return math.atan2(s, 0.5 * (_la.trace(R_c) - 1.0))


@jit
def de_R_t(R, R_d, e_Omega):
    """de_R/dt = ½ Ξ e_Omega with Ξ = tr(R_c) I − R_c, R_c = RᵀR_d."""
    return _la.scale(0.5, _la.matvec(_la.trace_minus(_la.matTmul(R, R_d)), e_Omega))


@jit
def feedforward_t(R, Omega, R_d, Omega_d, dOmega_d, J):
    """Omega × J Omega − J (hat(Omega) R_c Omega_d − R_c dOmega_d) [N·m], R_c = Rᵀ R_d: the torque
    that makes J de_Omega/dt = tau_extra + d (the feed-forward of Lee's geometric PD)."""
    R_c = _la.matTmul(R, R_d)
    W_c = _la.matvec(R_c, Omega_d)
    gyro = _la.cross(Omega, _la.matvec(J, Omega))
    return _la.sub(gyro, _la.matvec(J, _la.sub(_la.cross(Omega, W_c), _la.matvec(R_c, dOmega_d))))


def errors(R, R_d, Omega, Omega_d) -> dict[str, np.ndarray | float]:
    """The tracking errors of (2) and (4) as numpy values: ``e_R``, ``e_Omega`` (3,), ``Psi``."""
    Rt, Rdt = _la.mat(R), _la.mat(R_d)
    Om, Omd = tuple(np.asarray(Omega, float)), tuple(np.asarray(Omega_d, float))
    return {
        "e_R": _la.as_array(e_R_t(Rt, Rdt)),
        "e_Omega": _la.as_array(e_Omega_t(Rt, Rdt, Om, Omd)),
        "Psi": float(Psi_t(Rt, Rdt)),
    }
