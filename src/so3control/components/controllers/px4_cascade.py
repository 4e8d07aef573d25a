"""PX4-style cascade: quaternion attitude P (mc_att_control) feeding a rate PID (mc_rate_control).

Structure of PX4's ``AttitudeControl::update`` and ``RateControl::update`` (PX4-Autopilot,
src/modules/mc_att_control/AttitudeControl, src/lib/rate_control), re-derived in continuous time.
R maps body to inertial, Omega is the body rate, quaternions are ``quat_wxyz``, SI units.

Attitude loop, q = quat(R), q_d = quat(R_d):

1. tilt first: q_tilt is the shortest rotation taking the body z axis R e3 to R_d e3 (inertial
   frame), and q_red = q_tilt ⊗ q the reduced desired attitude. Within 0.5° of a 180° tilt the
   full q_d is used instead (PX4 does the same), so the antiparallel case gives no NaN;
2. yaw blended: q_yaw = q_red⁻¹ ⊗ q_d is a rotation about body z by φ; q_mix = q_red ⊗ (rotation
   about z by yaw_weight·φ), with φ taken in (−π, π] (the shorter yaw);
3. error: q_e = q⁻¹ ⊗ q_mix with w ≥ 0 (the shorter rotation, so q and −q act alike), e_q = 2 q_e,xyz;
4. rate setpoint Omega_sp = P ⊙ e_q + R_c Omega_d, clipped per axis to ±rate_max. P = (roll_p,
   pitch_p, yaw_p / yaw_weight): PX4 divides the yaw gain by the weight so that yaw_p remains the
   small-error yaw gain. R_c Omega_d = Rᵀ R_d Omega_d is the reference rate as feed-forward
   (PX4 feeds only the yaw-rate setpoint; the full rate is the tracking analogue).

Rate loop, in PX4's normalised torque u (integral state I, filtered rate state w_f):

    e = Omega_sp − Omega,  alpha_hat = 2π f_D (Omega − w_f),  dw_f/dt = 2π f_D (Omega − w_f)
    u = rate_p ⊙ e + clip(I, ±int_lim) − rate_d ⊙ alpha_hat + rate_ff ⊙ Omega_sp
    dI/dt = f_i ⊙ rate_i ⊙ e, held at ±int_lim (anti-windup), f_i = max(0, 1 − (e / 400°/s)²)
    tau = J (accel_scale u) + Omega × J Omega

The D term acts on the measured angular acceleration (not on the rate error), as in PX4, estimated
by a first-order filtered derivative of Omega with cutoff f_D (PX4 low-passes the differentiated
gyro with IMU_DGYRO_CUTOFF; it uses a 2nd-order filter, one pole is enough here). f_i is PX4's
reduction of the integral gain at large rate errors. State: (I (3) [-], w_f (3) [rad/s]),
I = 0 and w_f = Omega at the start.

Scaling: PX4's rate PID outputs normalised torque (±1 = full authority), not angular acceleration.
Here one unit of u is ``accel_scale`` = 150 rad/s² on every axis (rate-loop bandwidth 150 · 0.15 =
22.5 rad/s), typical of the quadrotors PX4's defaults are tuned for. Settling on the paper scenario
against accel_scale: 80 → 1.10 s, 100 → 0.98 s, ≥ 120 → 0.62–0.66 s (below ≈ 110 the rate
integral's bounce-back at ≈ 0.9 s leaves the 2 % band). Peak torque at 150: 8.6 N·m (PD: 5 N·m).

Default gains (preset ``px4``): PX4 parameter defaults MC_ROLL_P = MC_PITCH_P = 6.5, MC_YAW_P = 2.8,
MC_YAW_WEIGHT = 0.4, MC_ROLLRATE_MAX = MC_PITCHRATE_MAX = 220°/s, MC_YAWRATE_MAX = 200°/s,
MC_ROLLRATE_P/I/D = MC_PITCHRATE_P/I/D = 0.15/0.2/0.003, MC_YAWRATE_P/I/D = 0.2/0.1/0, feed-forward
MC_*RATE_FF = 0, MC_RR/PR/YR_INT_LIM = 0.3, IMU_DGYRO_CUTOFF = 20 Hz (MC_*RATE_K = 1 is folded into
P, I, D). Settles in 0.62 s on the paper scenario (paper's controller: 0.73 s); the yaw weight
makes yaw the slow axis by design. Without an angular-acceleration feed-forward (PX4 has none) it
lags a fast tracking reference by a few degrees where the geometric controllers track exactly.
"""

from __future__ import annotations

import dataclasses
import math

from so3control._jit import jit
from so3control.components.controllers.base import Controller, Gains
from so3control.components.controllers.geometric_pid import clamp3, windup_rate3
from so3control.exceptions import InputError
from so3control.geometry import _la
from so3control.geometry.so3 import quat_from_R_t

TILT_FALLBACK_W = 4.4e-3  # w of q_tilt below this (tilt error within 0.5° of 180°): use the full q_d
I_FACTOR_RATE = math.radians(400.0)  # [rad/s] PX4's rate error at which the integral gain reaches 0

# -- quaternions (w, x, y, z) -------------------------------------------------------------------


@jit
def qmul(a, b):
    """Hamilton product a ⊗ b (R(a ⊗ b) = R(a) R(b))."""
    return (
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    )


@jit
def qconj(q):
    """Inverse of a unit quaternion."""
    return (q[0], -q[1], -q[2], -q[3])


@jit
def qcanonical(q):
    """q or −q, whichever has w ≥ 0: the shorter of the two rotations they describe."""
    if q[0] < 0.0:
        return (-q[0], -q[1], -q[2], -q[3])
    return q


@jit
def quat_between_t(u, v):
    """Shortest rotation taking unit vector u to unit vector v; for v = −u, a half turn about an axis ⊥ u."""
    w = 1.0 + _la.dot(u, v)
    if w < 1e-12:
        # antiparallel: any axis ⊥ u; take u × (the basis vector least aligned with u)
        au = (abs(u[0]), abs(u[1]), abs(u[2]))
        if au[0] <= au[1] and au[0] <= au[2]:
            e = (1.0, 0.0, 0.0)
        elif au[1] <= au[2]:
            e = (0.0, 1.0, 0.0)
        else:
            e = (0.0, 0.0, 1.0)
        a = _la.cross(u, e)
        n = _la.norm(a)
        return (0.0, a[0] / n, a[1] / n, a[2] / n)
    a = _la.cross(u, v)
    n = math.sqrt(w * w + _la.dot(a, a))
    return (w / n, a[0] / n, a[1] / n, a[2] / n)


# -- the two loops ------------------------------------------------------------------------------


@jit
def attitude_rate_setpoint_t(R, R_d, P, yaw_weight):
    """PX4's attitude P law: body-rate setpoint [rad/s] = P' ⊙ e_q before feed-forward and limits.

    P = (roll_p, pitch_p, yaw_p) [1/s]; the yaw gain is divided by yaw_weight (when > 1e-4)."""
    q = quat_from_R_t(R)
    q_d = quat_from_R_t(R_d)
    q_tilt = quat_between_t((R[2], R[5], R[8]), (R_d[2], R_d[5], R_d[8]))
    if q_tilt[0] < TILT_FALLBACK_W:
        q_red = q_d
    else:
        q_red = qmul(q_tilt, q)
    q_yaw = qcanonical(qmul(qconj(q_red), q_d))  # (cos φ/2, ~0, ~0, sin φ/2), |φ| ≤ π
    half = yaw_weight * math.atan2(q_yaw[3], q_yaw[0])
    q_mix = qmul(q_red, (math.cos(half), 0.0, 0.0, math.sin(half)))
    q_e = qcanonical(qmul(qconj(q), q_mix))
    yaw_p = P[2] / yaw_weight if yaw_weight > 1e-4 else P[2]
    return (2.0 * P[0] * q_e[1], 2.0 * P[1] * q_e[2], 2.0 * yaw_p * q_e[3])


@jit
def init_law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, p, c):
    """The initial state into c: I = 0, w_f = Omega (the filter at rest: alpha_hat(0) = 0)."""
    _la.store(c, 0, (0.0, 0.0, 0.0))
    _la.store(c, 3, Omega)


@jit
def law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
    """Torque [N·m] of the cascade; d/dt of (I, w_f) into dc[0:6]."""
    J = p.J
    P = (p.roll_p, p.pitch_p, p.yaw_p)
    yaw_weight = p.yaw_weight
    rate_max = (p.rollrate_max, p.pitchrate_max, p.yawrate_max)
    rate_p = (p.rollrate_p, p.pitchrate_p, p.yawrate_p)
    rate_i = (p.rollrate_i, p.pitchrate_i, p.yawrate_i)
    rate_d = (p.rollrate_d, p.pitchrate_d, p.yawrate_d)
    rate_ff = (p.rollrate_ff, p.pitchrate_ff, p.yawrate_ff)
    int_lim = (p.rr_int_lim, p.pr_int_lim, p.yr_int_lim)
    w_D = 2.0 * math.pi * p.d_cutoff
    accel_scale = p.accel_scale
    I_state = _la.vec_at(c, 0)
    w_f = _la.vec_at(c, 3)

    W_c = _la.matvec(_la.matTmul(R, R_d), Omega_d)
    rate_sp = clamp3(_la.add(attitude_rate_setpoint_t(R, R_d, P, yaw_weight), W_c), rate_max)
    e = _la.sub(rate_sp, Omega)
    dw_f = _la.scale(w_D, _la.sub(Omega, w_f))  # = alpha_hat, the filtered angular acceleration
    u = (
        rate_p[0] * e[0] + rate_ff[0] * rate_sp[0] - rate_d[0] * dw_f[0],
        rate_p[1] * e[1] + rate_ff[1] * rate_sp[1] - rate_d[1] * dw_f[1],
        rate_p[2] * e[2] + rate_ff[2] * rate_sp[2] - rate_d[2] * dw_f[2],
    )
    u = _la.add(u, clamp3(I_state, int_lim))
    f0 = max(0.0, 1.0 - (e[0] / I_FACTOR_RATE) ** 2)
    f1 = max(0.0, 1.0 - (e[1] / I_FACTOR_RATE) ** 2)
    f2 = max(0.0, 1.0 - (e[2] / I_FACTOR_RATE) ** 2)
    dI = (f0 * rate_i[0] * e[0], f1 * rate_i[1] * e[1], f2 * rate_i[2] * e[2])

    _la.store(dc, 0, windup_rate3(I_state, dI, int_lim))
    _la.store(dc, 3, dw_f)
    gyro = _la.cross(Omega, _la.matvec(J, Omega))
    return _la.add(_la.matvec(J, _la.scale(accel_scale, u)), gyro)


# -- gains and the controller -------------------------------------------------------------------

_AXES = ("roll", "pitch", "yaw")


@dataclasses.dataclass(frozen=True)
class PX4CascadeGains(Gains):
    """PX4's parameters by name (lower case, without MC_), SI units: rates in rad/s, not deg/s."""

    roll_p: float  # MC_ROLL_P [1/s]
    pitch_p: float  # MC_PITCH_P [1/s]
    yaw_p: float  # MC_YAW_P [1/s]
    yaw_weight: float  # MC_YAW_WEIGHT [-], in [0, 1]
    rollrate_max: float  # MC_ROLLRATE_MAX [rad/s] (PX4: deg/s)
    pitchrate_max: float  # MC_PITCHRATE_MAX [rad/s]
    yawrate_max: float  # MC_YAWRATE_MAX [rad/s]
    rollrate_p: float  # MC_ROLLRATE_P [normalised torque per rad/s]
    pitchrate_p: float
    yawrate_p: float
    rollrate_i: float  # MC_ROLLRATE_I [normalised torque per rad]
    pitchrate_i: float
    yawrate_i: float
    rollrate_d: float  # MC_ROLLRATE_D [normalised torque per rad/s²]
    pitchrate_d: float
    yawrate_d: float
    rollrate_ff: float  # MC_ROLLRATE_FF [normalised torque per rad/s]
    pitchrate_ff: float
    yawrate_ff: float
    rr_int_lim: float  # MC_RR_INT_LIM [normalised torque]
    pr_int_lim: float  # MC_PR_INT_LIM
    yr_int_lim: float  # MC_YR_INT_LIM
    d_cutoff: float  # IMU_DGYRO_CUTOFF [Hz], cutoff of the angular-acceleration estimate
    accel_scale: float  # [rad/s² per unit normalised torque], see the module docstring

    def __post_init__(self):
        self._validate(
            positive=("roll_p", "pitch_p", "yaw_p", "d_cutoff", "accel_scale",
                      *(f"{a}rate_max" for a in _AXES), *(f"{a}rate_p" for a in _AXES)),
            nonnegative=(*(f"{a}rate_{k}" for a in _AXES for k in ("i", "d", "ff")),
                         "rr_int_lim", "pr_int_lim", "yr_int_lim"),
            defaults=_PX4)
        if not 0.0 <= self.yaw_weight <= 1.0:
            raise InputError(f"`gains.yaw_weight` must lie in [0, 1], got {self.yaw_weight:g}; "
                             "PX4's default MC_YAW_WEIGHT is 0.4")


_PX4 = dict(
    roll_p=6.5, pitch_p=6.5, yaw_p=2.8, yaw_weight=0.4,
    rollrate_max=math.radians(220.0), pitchrate_max=math.radians(220.0), yawrate_max=math.radians(200.0),
    rollrate_p=0.15, pitchrate_p=0.15, yawrate_p=0.2,
    rollrate_i=0.2, pitchrate_i=0.2, yawrate_i=0.1,
    rollrate_d=0.003, pitchrate_d=0.003, yawrate_d=0.0,
    rollrate_ff=0.0, pitchrate_ff=0.0, yawrate_ff=0.0,
    rr_int_lim=0.3, pr_int_lim=0.3, yr_int_lim=0.3,
    d_cutoff=20.0, accel_scale=150.0,
)  # fmt: skip


class PX4Cascade(Controller):
    """PX4's multicopter attitude P + rate PID cascade, torque through the model J."""

    name = "px4_cascade"
    law = law
    init_law = init_law  # the initial state, compiled (and exported to C with the law)
    state_size = 6
    GainsType = PX4CascadeGains
    PRESETS = {"px4": _PX4}
    DEFAULT_PRESET = "px4"
    GAINS_SOURCE = ("PX4's default MC_*_P, MC_*RATE_P/I/D, yaw weight, rate and integrator limits; "
                    "normalised output scaled by 150 rad/s² (chosen here)")
