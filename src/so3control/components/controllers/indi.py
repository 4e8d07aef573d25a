"""Incremental nonlinear dynamic inversion (INDI), torque-level, as the Crazyflie firmware flies it.

After Smeur, Chu and de Croon, "Adaptive incremental nonlinear dynamic inversion for attitude
control of micro air vehicles", J. Guidance, Control, and Dynamics 39(3), 2016, in the structure
of the Crazyflie firmware's ``controller_indi`` (bitcraze/crazyflie-firmware,
src/modules/src/controller/controller_indi.c, read at commit 2a18fc29; re-derived here in
continuous time, no code taken): attitude error → rate reference → angular-acceleration reference,
then the increment of torque that closes the gap between the reference and the measured angular
acceleration, added to the (filtered) torque the actuators are believed to give now.

=============  ==================================================================================
symbol         meaning
=============  ==================================================================================
e_q            2 q_e,xyz, q_e = q⁻¹ ⊗ q_d with w ≥ 0: rotation from the body to R_d, body frame
               [rad for small errors]; the firmware takes Euler-angle differences instead
Omega_ref      k_att e_q + R_c Omega_d                          rate reference [rad/s]
alpha_ref      k_rate (Omega_ref − Omega) + R_c dOmega_d − Omega × R_c Omega_d   [rad/s²]
w_f, a_f       F(Omega) and its derivative: the gyro through the 2nd-order Butterworth low-pass
               F(s) = ω_f² / (s² + √2 ω_f s + ω_f²), ω_f = 2π f_cut; a_f is the angular-
               acceleration measurement [rad/s²]
u_act          the actuator model: du_act/dt = (tau − u_act) / tau_act, the torque the
               actuators are believed to deliver [N·m]
u_in           u_act + k_fb (tau_applied − u_act): the filter's input, the model (k_fb = 0, the
               firmware) or the torque the actuators report (k_fb = 1) [N·m]
u_f            F(u_in), the same filter on the actuators' torque (synchronisation) [N·m]
tau            u_f + J (alpha_ref − a_f)                   the increment (effectiveness G = J⁻¹)
d̄              J a_f − u_f + Omega × J Omega ≈ F(d) [N·m], what the increment cancels (aux[3:6])
=============  ==================================================================================

R maps body to inertial, Omega is the body rate (the gyro, when sampled), R_c = Rᵀ R_d, SI units.
Why it rejects disturbances: J a_f = F(J dOmega/dt) = F(tau_applied + d − Omega × J Omega), so
with a perfect actuator model (u_act = tau_applied) tau = J alpha_ref − F(d − Omega × J Omega):
the increment cancels any torque disturbance through the filter and the actuators, with no model of
it. After a step of d, the part left uncancelled at the body is d − A(F(d)) (A the actuators' lag),
whose integral is d (tau_act + √2/ω_f), one actuator time constant plus the filter's delay
(tests/test_practitioner_laws.py checks both facts).

Actuator feedback (``k_fb``, not in the firmware, whose model knows no saturation): the loop tells
the law the torque the actuators deliver for u_act (``torque_state_index`` = 6, as it tells the
paper's law for its torque): on the ``quad_x`` mixer with motor lag, the torque of the rotors'
actual speeds (INDI with rotor-speed feedback, as in Tal and Karaman, IEEE Trans. Control Systems
Technology 2021), behind a saturation the clipped model. With k_fb = 1 the increment is taken from
what the body really receives, so a saturated command does not wind up through u_f; on ideal
actuators k_fb changes nothing.

State (15): w_f, a_f, u_act, u_f, du_f/dt; w_f = Omega(0), the rest zero at the start (the
firmware's reset). Sampled, the loop advances them by one explicit Euler step per control period:
the actuator model's step is then exactly the firmware's u_act += act_dyn (u_in − u_act) with
act_dyn = T / tau_act, and the filters are the Euler discretisation of the Butterworth filter (the
firmware's is the bilinear one, and takes the derivative by finite difference).

Departures from the firmware: the rate and angular-acceleration feed-forward of a moving R_d
(``R_c Omega_d`` and its derivative; the firmware tracks attitude set-points only), the error on
SO(3) (quaternion, not Euler angles), torque-level effectiveness J⁻¹ instead of the firmware's
per-motor-command G1 and its yaw rotor-inertia term G2 (rotor-level effectiveness on the
``quad_x`` mixer is ``indi_rotor``, controllers/indi_rotor.py), no clamp of the command (the
actuator model saturates), the three
axes share one gain each (the firmware's defaults are equal on p, q, r).

Preset ``crazyflie`` (controller_indi.h defaults): k_att = STABILIZATION_INDI_REF_ERR_P/Q/R = 5 1/s,
k_rate = STABILIZATION_INDI_REF_RATE_P/Q/R = 24 1/s, f_cut = STABILIZATION_INDI_FILT_CUTOFF =
8 Hz, tau_act = −T / ln(1 − act_dyn) = 0.0625 s from STABILIZATION_INDI_ACT_DYN_P/Q/R = 0.03149 at
the firmware's ATTITUDE_RATE = 500 Hz. These are angular-acceleration-level gains and do not
depend on J: the J normalisation carries them to any body exactly, the effectiveness coming from
the controller's J.
"""

from __future__ import annotations

import dataclasses
import math

from so3control._jit import jit
from so3control.components.controllers.base import Controller, Gains
from so3control.components.controllers.px4_cascade import qcanonical, qconj, qmul
from so3control.exceptions import InputError
from so3control.geometry import _la
from so3control.geometry.so3 import quat_from_R_t

SQRT2 = math.sqrt(2.0)


@jit
def attitude_error_q_t(R, R_d):
    """e_q = 2 q_e,xyz with q_e = q⁻¹ ⊗ q_d, w ≥ 0 (the shorter rotation), body frame."""
    q_e = qcanonical(qmul(qconj(quat_from_R_t(R)), quat_from_R_t(R_d)))
    return (2.0 * q_e[1], 2.0 * q_e[2], 2.0 * q_e[3])


@jit
def butterworth2_rates(u, x, v, w):
    """d/dt of the Butterworth filter's (x, v = dx/dt) for input u, ω_f = w: (v, ω²(u − x) − √2 ω v)."""
    return v, _la.sub(_la.scale(w * w, _la.sub(u, x)), _la.scale(SQRT2 * w, v))


@jit
def alpha_reference_t(R, Omega, R_d, Omega_d, dOmega_d, k_att, k_rate):
    """alpha_ref [rad/s²]: attitude error → rate reference → angular-acceleration reference (table above)."""
    R_c = _la.matTmul(R, R_d)
    W_c = _la.matvec(R_c, Omega_d)
    Omega_ref = _la.axpy(k_att, attitude_error_q_t(R, R_d), W_c)
    ff = _la.sub(_la.matvec(R_c, dOmega_d), _la.cross(Omega, W_c))  # d/dt (R_c Omega_d)
    return _la.axpy(k_rate, _la.sub(Omega_ref, Omega), ff)


@jit
def init_law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, p, c):
    """The initial state into c (15 entries): the gyro filter at rest on the gyro (w_f = Omega), the
    rest zero (the firmware's reset)."""
    for i in range(15):
        c[i] = 0.0
    _la.store(c, 0, Omega)


@jit
def law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
    """Torque [N·m] by the increment; d/dt of (w_f, a_f, u_act, u_f, du_f) into dc[0:15]."""
    J, w = p.J, p.omega_f
    w_f, a_f = _la.vec_at(c, 0), _la.vec_at(c, 3)
    u_act = _la.vec_at(c, 6)
    u_f, du_f = _la.vec_at(c, 9), _la.vec_at(c, 12)

    alpha_ref = alpha_reference_t(R, Omega, R_d, Omega_d, dOmega_d, p.k_att, p.k_rate)
    tau = _la.add(u_f, _la.matvec(J, _la.sub(alpha_ref, a_f)))  # the increment

    dw, da = butterworth2_rates(Omega, w_f, a_f, w)
    u_in = _la.axpy(p.k_fb, _la.sub(tau_applied, u_act), u_act)
    du, ddu = butterworth2_rates(u_in, u_f, du_f, w)
    _la.store(dc, 0, dw)
    _la.store(dc, 3, da)
    _la.store(dc, 6, _la.scale(1.0 / p.tau_act, _la.sub(tau, u_act)))
    _la.store(dc, 9, du)
    _la.store(dc, 12, ddu)
    _la.store(aux, 3, _la.add(_la.sub(_la.matvec(J, a_f), u_f), _la.cross(Omega, _la.matvec(J, Omega))))
    return tau


@dataclasses.dataclass(frozen=True)
class INDIGains(Gains):
    k_att: float  # [1/s] attitude error → rate reference (REF_ERR)
    k_rate: float  # [1/s] rate error → angular-acceleration reference (REF_RATE)
    f_cut: float  # [Hz] cutoff of the Butterworth filter on gyro and actuator model (FILT_CUTOFF)
    tau_act: float  # [s] time constant of the first-order actuator model (from ACT_DYN)
    k_fb: float = 0.0  # [-] in [0, 1]: weight of the reported actuator torque in the filter's input

    def __post_init__(self):
        self._validate(positive=("k_att", "k_rate", "f_cut", "tau_act"), nonnegative=("k_fb",), defaults=_CRAZYFLIE)
        if self.k_fb > 1.0:
            raise InputError(f"`gains.k_fb` must lie in [0, 1], got {self.k_fb:g}; 0 is the firmware's model, "
                             "1 the actuators' reported torque")


ATTITUDE_RATE = 500.0  # [Hz] the firmware's attitude loop rate, at which ACT_DYN is stated
ACT_DYN = 0.03149  # the firmware's discrete actuator-model coefficient per sample
_CRAZYFLIE = dict(k_att=5.0, k_rate=24.0, f_cut=8.0, tau_act=-1.0 / (ATTITUDE_RATE * math.log(1.0 - ACT_DYN)), k_fb=0.0)


class INDI(Controller):
    """Torque-level INDI (Smeur et al. 2016) in the structure of the Crazyflie's controller_indi."""

    name = "indi"
    law = law
    init_law = init_law  # the initial state, compiled (and exported to C with the law)
    state_size = 15
    torque_state_index = 6  # u_act: the loop reports the torque the actuators deliver for it (k_fb)
    GainsType = INDIGains
    DERIVED = ("omega_f",)
    PRESETS = {"crazyflie": _CRAZYFLIE, "crazyflie_feedback": {**_CRAZYFLIE, "k_fb": 1.0}}
    DEFAULT_PRESET = "crazyflie"
    GAINS_SOURCE = ("the Crazyflie firmware's controller_indi.h defaults (REF_ERR 5, REF_RATE 24, FILT_CUTOFF 8 Hz, "
                    "ACT_DYN 0.03149 at 500 Hz → τ_act = 62.5 ms)")

    def derived_params(self) -> dict[str, float]:
        return {"omega_f": 2.0 * math.pi * self.gains.f_cut}
