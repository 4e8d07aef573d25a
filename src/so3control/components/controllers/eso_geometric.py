"""Lee's geometric PD with a linear extended-state observer of the rate dynamics (ADRC).

The rate dynamics J dOmega/dt = tau + d − Omega × J Omega, written with the total disturbance
f = J⁻¹ d [rad/s²] as an extended state, dOmega/dt = J⁻¹ (tau − Omega × J Omega) + f, df/dt ≈ 0,
are observed per axis by the linear ESO of Gao ("Scaling and bandwidth-parameterization based
controller tuning", American Control Conference 2003), with both observer poles at −omega_o:

=============  ==================================================================================
symbol         meaning
=============  ==================================================================================
z1             estimate of Omega [rad/s]
z2             estimate of f = J⁻¹ d [rad/s²]
dz1/dt         z2 + J⁻¹ (u_in − Omega × J Omega) + 2 omega_o (Omega − z1)       (β1 = 2 ω_o)
dz2/dt         omega_o² (Omega − z1)                                           (β2 = ω_o²)
d̄              J z2 [N·m], the estimate of d (aux[3:6])
tau            −k_R e_R − k_Omega e_Omega + Omega × J Omega
               − J (hat(Omega) R_c Omega_d − R_c dOmega_d) − J z2    (Lee et al. 2010, eq. (11), − d̄)
=============  ==================================================================================

R maps body to inertial, Omega is the body rate (the gyro, when sampled), e_R, e_Omega of (2),
R_c = Rᵀ R_d, SI units. With the model exact, the estimation errors (Omega − z1, f − z2) obey
s² + 2ω_o s + ω_o² = (s + ω_o)², whatever the control law: after a step Δd of a constant d the
error of d̄ is Δd (1 + ω_o t) e^(−ω_o t) (tests/test_practitioner_laws.py checks it). Where J is
wrong, f absorbs the mismatch (that is the "total" disturbance). State: (z1, z2, u_obs),
z1 = Omega(0), z2 = 0, u_obs = 0 at the start.

The observer's torque (``k_fb``): with k_fb = 0 (preset ``lee2010_gao``, the default) it is fed the
commanded torque tau. Behind actuators that lag or saturate the body does not receive tau, and
the observer reads the shortfall as disturbance: z2 then grows with the saturation's deficit and the
cancellation −J z2 demands still more (the ESO winds up), and a motor lag comparable to 1/ω_o
destabilises the observer loop. With k_fb = 1 (preset ``lee2010_gao_applied``) it is fed, as
ADRC's usual anti-windup feeds the ESO the saturated control, the torque the actuators report for
u_obs, the command through a first-order model of time constant tau_act (the loop reports the
applied torque of a law's torque state, ``torque_state_index`` = 6, as it does for INDI's and the
paper's law): behind a saturation the clipped command, on the ``quad_x`` mixer with motor lag the
torque of the rotors' actual speeds, on RotorPy the torque of the rotor speeds it reports. The
observer then estimates only what the actuators do not explain, and nothing in the law integrates
the saturation's deficit. tau_act = 2 ms is one control period at 500 Hz: sampled, the Euler step
makes u_obs exactly the command held over the last period (stable for control periods below
2 tau_act); in continuous time a 2 ms lag. With k_fb = 0 u_obs is not advanced and changes nothing.

=============  ==================================================================================
u_obs          du_obs/dt = (tau − u_obs)/tau_act where k_fb > 0, else 0 [N·m]
u_in           tau + k_fb (tau_applied − tau): the torque the observer is told      [N·m]
=============  ==================================================================================

Default gains (preset ``lee2010_gao``): k_R = 8.81 N·m/rad, k_Omega = 2.54 N·m·s/rad of
``geometric_pd`` (Lee, Leok and McClamroch, CDC 2010), so that this entry minus the PD is the
observer's contribution; omega_o = 50 rad/s, chosen here by Gao's rule of thumb (observer 3-10
times faster than the loop): the PD loop's natural frequency on the paper's body is
√(k_R/J) ≈ 9.4 rad/s, and 50 rad/s keeps ω_o T = 0.1 at 500 Hz sampling, well inside the
stability of the explicit Euler step (ω_o T < 2) with room for gyro noise, which d̄ passes with a
gain growing like ω_o².
"""

from __future__ import annotations

import dataclasses

from so3control._jit import jit
from so3control.components.controllers import geometric_pd
from so3control.components.controllers.base import Controller, Gains
from so3control.exceptions import InputError
from so3control.geometry import _la


@jit
def init_law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, p, c):
    """The initial state into c (9 entries): the observer's rate estimate on the measured rate, its
    disturbance estimate and its torque zero."""
    for i in range(9):
        c[i] = 0.0
    _la.store(c, 0, Omega)


@jit
def law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
    """Torque [N·m]: geometric PD − J z2; d/dt of (z1, z2, u_obs) into dc[0:9]."""
    J, w = p.J, p.omega_o
    z1 = _la.vec_at(c, 0)
    z2 = _la.vec_at(c, 3)
    dbar = _la.matvec(J, z2)
    tau = _la.sub(geometric_pd.pd_torque_t(R, Omega, R_d, Omega_d, dOmega_d, J, p.k_R, p.k_Omega), dbar)
    e1 = _la.sub(Omega, z1)
    u_in = tau
    du_obs = (0.0, 0.0, 0.0)
    if p.k_fb > 0.0:  # the torque the actuators report for u_obs (module docstring)
        u_in = _la.axpy(p.k_fb, _la.sub(tau_applied, tau), tau)
        du_obs = _la.scale(1.0 / p.tau_act, _la.sub(tau, _la.vec_at(c, 6)))
    model = _la.matvec(p.Jinv, _la.sub(u_in, _la.cross(Omega, _la.matvec(J, Omega))))
    _la.store(dc, 0, _la.axpy(2.0 * w, e1, _la.add(z2, model)))
    _la.store(dc, 3, _la.scale(w * w, e1))
    _la.store(dc, 6, du_obs)
    _la.store(aux, 3, dbar)
    return tau


@dataclasses.dataclass(frozen=True)
class ESOGeometricGains(Gains):
    k_R: float  # [N·m/rad]
    k_Omega: float  # [N·m·s/rad]
    omega_o: float  # [rad/s] observer bandwidth: both poles at −omega_o
    k_fb: float = 0.0  # [-] in [0, 1]: weight of the reported (applied) torque in the observer's input
    tau_act: float = 0.002  # [s] the first-order model of u_obs, the torque state the loop reports on

    def __post_init__(self):
        self._validate(positive=("k_R", "k_Omega", "omega_o", "tau_act"), nonnegative=("k_fb",), defaults=_PRESET)
        if self.k_fb > 1.0:
            raise InputError(f"`gains.k_fb` must lie in [0, 1], got {self.k_fb:g}; 0 feeds the observer the "
                             "command, 1 the applied torque")


_PRESET = dict(**geometric_pd.GeometricPD.PRESETS["lee2010"], omega_o=50.0, k_fb=0.0, tau_act=0.002)


class ESOGeometric(Controller):
    """Geometric PD on SO(3) plus a bandwidth-tuned linear ESO cancelling the total disturbance."""

    name = "eso_geometric"
    law = law
    init_law = init_law  # the initial state, compiled (and exported to C with the law)
    state_size = 9
    torque_state_index = 6  # u_obs: the loop reports the torque the actuators deliver for it (k_fb)
    GainsType = ESOGeometricGains
    PRESETS = {"lee2010_gao": _PRESET, "lee2010_gao_applied": {**_PRESET, "k_fb": 1.0}}
    DEFAULT_PRESET = "lee2010_gao"
    GAINS_SOURCE = "the PD gains of Lee et al. (2010); ω_o = 50 rad/s by Gao's (2003) bandwidth rule (chosen here)"
