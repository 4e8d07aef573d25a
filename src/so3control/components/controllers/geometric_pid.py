"""Geometric PID attitude tracking on SO(3): Lee's geometric PD plus a bounded integral term.

    e_I     = ∫ (e_Omega + c2 e_R) dt,  each component clamped to ±e_I_max (anti-windup)
    tau     = −k_R e_R − k_Omega e_Omega − k_I e_I + Omega × J Omega
              − J (hat(Omega) R_c Omega_d − R_c dOmega_d)

with e_R, e_Omega of (2) and R_c = Rᵀ R_d (R maps body to inertial, Omega body frame, SI units).
The integrand e_Omega + c2 e_R is the one of Goodarzi, Lee and Lee, "Geometric nonlinear PID
control of a quadrotor UAV on SE(3)", ECC 2013. Anti-windup: a component of e_I that sits at its
bound stops integrating while the integrand pushes it outward, and the torque uses the clamped
value (the state may overshoot the bound by one integration step). State: e_I (3) [rad], zero at
the start. Under a constant disturbance d the integral settles at k_I e_I = d, so e_R → 0 where
the PD leaves e_R ≈ d / k_R.

Default gains (preset ``lee2010_pid``): k_R = 8.81 N·m/rad, k_Omega = 2.54 N·m·s/rad, the PD gains
of ``geometric_pd`` (Lee, Leok and McClamroch, CDC 2010), so that PID − PD isolates the integral.
k_I = 4 N·m/(rad·s), c2 = 4 1/s, e_I_max = 0.2 rad are chosen here (Goodarzi et al. give no gains
for this inertia). c2 sits at the slow pole of the PD loop (≈ 4.1 1/s for J = 0.1 kg·m²): during a
step, ∫e_Omega ≈ −e_R(0) and c2 ∫e_R ≈ +e_R(0) cancel, so the integral is hardly excited by the
step and acts on the disturbance (with c2 = 1 the leftover −e_R(0) takes ~10 s to bleed off). The
bound lets the integral hold k_I e_I_max = 0.8 N·m per axis, eight times the paper's disturbance
amplitude. Settles in 0.80 s on the paper scenario (PD: 1.01 s; paper's controller: 0.73 s).
"""

from __future__ import annotations

import dataclasses

from so3control._jit import jit
from so3control.components.controllers import geometric_pd
from so3control.components.controllers.base import Controller, Gains
from so3control.geometry import _la
from so3control.geometry.attitude_error import e_Omega_t, e_R_t


@jit
def clamp(x, bound):
    """x clamped to [−bound, bound]."""
    return min(max(x, -bound), bound)


@jit
def clamp3(v, bound):
    """Each component of v clamped to ±bound[i] (bound a 3-tuple)."""
    return (clamp(v[0], bound[0]), clamp(v[1], bound[1]), clamp(v[2], bound[2]))


@jit
def windup_rate(x, dx, bound):
    """d/dt of an integrator x held in [−bound, bound]: 0 while it sits at a bound and dx pushes out."""
    if (x >= bound and dx > 0.0) or (x <= -bound and dx < 0.0):
        return 0.0
    return dx


@jit
def windup_rate3(x, dx, bound):
    """``windup_rate`` per component, bound a 3-tuple."""
    return (windup_rate(x[0], dx[0], bound[0]), windup_rate(x[1], dx[1], bound[1]),
            windup_rate(x[2], dx[2], bound[2]))


@jit
def law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
    """Torque [N·m]: geometric PD − k_I e_I; de_I/dt into dc."""
    bound = (p.e_I_max, p.e_I_max, p.e_I_max)
    e_I_state = _la.vec_at(c, 0)
    e_I = clamp3(e_I_state, bound)
    tau_pd = geometric_pd.pd_torque_t(R, Omega, R_d, Omega_d, dOmega_d, p.J, p.k_R, p.k_Omega)
    integrand = _la.axpy(p.c2, e_R_t(R, R_d), e_Omega_t(R, R_d, Omega, Omega_d))
    _la.store(dc, 0, windup_rate3(e_I_state, integrand, bound))
    return _la.axpy(-p.k_I, e_I, tau_pd)


@dataclasses.dataclass(frozen=True)
class GeometricPIDGains(Gains):
    """k_R, k_Omega as in ``GeometricPDGains``, and the integral's gains."""

    k_R: float  # [N·m/rad]
    k_Omega: float  # [N·m·s/rad]
    k_I: float  # [N·m/(rad·s)] weight of e_I
    c2: float  # [1/s] weight of e_R in the integrand
    e_I_max: float  # [rad] bound on each component of e_I

    def __post_init__(self):
        self._validate(positive=[f.name for f in dataclasses.fields(self)], defaults=_LEE_PID)


_LEE_PID = dict(k_R=8.81, k_Omega=2.54, k_I=4.0, c2=4.0, e_I_max=0.2)


class GeometricPID(Controller):
    """Geometric PD on SO(3) plus the bounded integral of e_Omega + c2 e_R (Goodarzi et al. 2013)."""

    name = "geometric_pid"
    law = law
    state_size = 3
    GainsType = GeometricPIDGains
    PRESETS = {"lee2010_pid": _LEE_PID}
    DEFAULT_PRESET = "lee2010_pid"
    GAINS_SOURCE = "the PD gains of Lee et al. (2010); integral gain, c2 and bound chosen here (module docstring)"
