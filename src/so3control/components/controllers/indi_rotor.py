"""Rotor-level INDI on the ``quad_x`` mixer: the increment solved for the rotor speeds.

After Smeur, Chu and de Croon, "Adaptive incremental nonlinear dynamic inversion for attitude
control of micro air vehicles", J. Guidance, Control, and Dynamics 39(3), 2016 (their model
dΩ/dt = F(x) + G1 u + G2 du/dt, with u the actuators' state, G1 the control effectiveness and G2
the yaw torque of the rotors' inertia acting on their change of speed, and the increment taken
against the actuators' state filtered like the gyro), re-derived here in continuous time on the
rotor speeds of ``actuators.QuadXMixer`` (no code taken). The outer loops are those of the torque-
level ``indi`` (``indi.alpha_reference_t``, ``indi.butterworth2_rates``: the same source).

=============  ==================================================================================
symbol         meaning
=============  ==================================================================================
alpha_ref      the angular-acceleration reference of ``indi`` (k_att, k_rate)     [rad/s²]
w_f, a_f       the gyro through the 2nd-order Butterworth filter F and its derivative [rad/s²]
M              the mixer model: [F, τ] = M f, rows 1-3 (the torque) of the body J_ref (below)
ω(u)           √(M⁻¹ [F_c; u] / k_f): the rotor speeds [rad/s] (4) that give torque u at the
               collective thrust F_c (the mixer holds it), held above omega_floor
τ(ω)           rows 1-3 of M times k_f ω²: the torque of rotor speeds ω [N·m]
G1(ω)          ∂τ/∂ω = rows 1-3 of M · diag(2 k_f ω)              [N·m/(rad/s)], from the geometry
G2             e_z I_r sᵀ: the yaw torque I_r Σ s_i dω_i/dt of the rotors' speed change, s_i the
               rotor's yaw sign (the sign of M's yaw row) [N·m/(rad/s²)]
u_act          the first-order motor model, kept as the torque of the model rotors ω_a = ω(u_act):
               dω_a/dt = (ω_cmd − ω_a)/tau_act, ω_cmd the rotors the mixer makes of the command
               (thrusts clipped to [thrust_min, thrust_max]), so du_act/dt = G1(ω_a) dω_a/dt [N·m]
u_in           u_act + k_fb (tau_applied − u_act): the model (k_fb = 0) or the torque of the rotor
               speeds the actuators report (k_fb = 1), whose rotors ω_in = ω(u_in) the filter reads
W_f, dW_f      F(ω_in) and its derivative: the filtered rotor state (synchronisation) [rad/s, rad/s²]
Δ              the increment of the rotor speeds, from the linearisation at W_f:
                 G1(W_f) Δ + G2 ((W_f + Δ − ω_a)/tau_act − dW_f) = J (alpha_ref − a_f)
                 2 k_f W_f · Δ = F_c − k_f |W_f|²                  (the collective held)
               the rotor command W_c = W_f + Δ reaches the rotors through the motor lag, but its
               rotor acceleration (W_c − ω_a)/tau_act, and with it the yaw reaction, acts at once
tau            τ(W_f) + G1(W_f) Δ: the torque the increment predicts [N·m]. The mixer turns it into
               rotor speeds by its exact inverse ω(tau), which is W_c to first order in Δ; returning
               τ(W_c) instead would add the quadratic term k_f Δ² of the linearisation (with the
               mixer's weak yaw, Δ reaches hundreds of rad/s in a large manoeuvre)
d̄              J a_f − τ(W_f) − G2 dW_f + Omega × J Omega ≈ F(d) [N·m] (aux[3:6])
=============  ==================================================================================

R maps body to inertial, Omega is the body rate (the gyro, when sampled), SI units. The 4×4
system is M diag(2 k_f W_f) Δ + e_3 (I_r/tau_act) sᵀ Δ = b, a rank-one change of the mixer, solved
by Sherman and Morrison's formula with M⁻¹ computed once: with I_r = 0 the G2 terms vanish and Δ is
diag(2 k_f W_f)⁻¹ M⁻¹ b exactly. For the linearisation the filtered rotor speeds are held above
omega_floor (a tenth of the hover speed, 1 % of its thrust), so a stopped rotor keeps its
effectiveness finite and its speed a bounded sensitivity to the torque it is rebuilt from (√ at 0).

Why rotor level: G1 follows the rotors' speeds (a rotor at twice the speed gives twice the torque
per rad/s), the motor model and its clip are those of the rotors (a command the rotors cannot give
does not wind the model up), and on yaw the rotors' inertia gives an immediate reaction torque
I_r s·dω/dt besides the drag that follows ω, which G2 anticipates: on yaw, where the drag
coefficient is small, the reaction can be several times the drag's effectiveness over one motor
time constant (tests/test_practitioner_laws.py measures what G2 buys).

The mixer model's parameters (gains ``arm_length``, ``drag_coefficient``, ``rotor_inertia``: the
torque rows) are those of the body J_ref, like every gain: on a vehicle of inertia J the loop
multiplies the law's torque by α = tr J / tr J_ref (``Controller``), so the law's mixer is the
vehicle's with its torque rows divided by α, which ``mixer_gains`` computes from the vehicle's own
values (the RotorPy adapter uses it). Thrusts, speeds and the collective are not scaled.

Rotor-speed feedback: the loop tells a law its torque state's applied torque (``torque_state_index``
= 6, u_act): on ``quad_x`` with motor lag, the torque of the rotors' actual speeds, from which the
law rebuilds them at its collective (exact in the three torque directions; the collective's own
transient is not seen). On a plant with rotor inertia the reported torque also holds the reaction
the rotors would give for u_act; with k_fb > 0 the law reads that as yaw rotor speed (a small error
while model and rotors differ). The default preset does not feed back (k_fb = 0), like the firmware.

State (17): w_f, a_f, u_act, W_f (4), dW_f (4); w_f = Omega(0), W_f = ω(0) (hover), the rest zero.
Sampled, one explicit Euler step per control period, as ``indi``.

Presets: ``crazyflie`` and ``crazyflie_feedback``, the outer loop, filter and motor model of
``indi``'s (the Crazyflie firmware's controller_indi.h defaults), the mixer model
``QuadXMixer``'s defaults (0.17 m arm, k_f = 1e-5 N/(rad/s)², k_m = 1.6e-7 N·m/(rad/s)², rotors
0.2-8 N, hover at 14.7 N, I_r = 0: the mixer of the scenarios' ``[actuators] type = "quad_x"``).
Departures: those of ``indi``; G1 is recomputed from the filtered rotor speeds at every step (the
firmware and Smeur et al. keep a constant G1, or adapt it); the gyroscopic torque of the rotors'
momentum is not modelled (nor is it in the plant).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from so3control._jit import jit
from so3control.components.actuators import QuadXMixer
from so3control.components.controllers import indi
from so3control.components.controllers.base import J_REF, Controller, Gains
from so3control.exceptions import InputError
from so3control.geometry import _la
from so3control.validate import spd_matrix


@jit
def mixed_t(A, f0, f1, f2, f3):
    """Rows 1-3 of the 4×4 row-major A times (f0, f1, f2, f3): the torque of four rotor thrusts."""
    return (A[4] * f0 + A[5] * f1 + A[6] * f2 + A[7] * f3,
            A[8] * f0 + A[9] * f1 + A[10] * f2 + A[11] * f3,
            A[12] * f0 + A[13] * f1 + A[14] * f2 + A[15] * f3)


@jit
def solve_mixer_t(Minv, b0, b):
    """M⁻¹ (b0, b): four thrusts [N] for the collective b0 [N] and the torque b (3) [N·m]."""
    return (Minv[0] * b0 + Minv[1] * b[0] + Minv[2] * b[1] + Minv[3] * b[2],
            Minv[4] * b0 + Minv[5] * b[0] + Minv[6] * b[1] + Minv[7] * b[2],
            Minv[8] * b0 + Minv[9] * b[0] + Minv[10] * b[1] + Minv[11] * b[2],
            Minv[12] * b0 + Minv[13] * b[0] + Minv[14] * b[1] + Minv[15] * b[2])


@jit
def rotor_speeds_t(p, u):
    """ω(u): the rotor speeds [rad/s] (4) that give the torque u at the collective thrust, held above
    omega_floor (where √ would make them infinitely sensitive to the thrust)."""
    f = solve_mixer_t(p.Minv, p.collective_thrust, u)
    k, lo = p.thrust_coefficient, p.omega_floor
    return (max(math.sqrt(max(f[0], 0.0) / k), lo), max(math.sqrt(max(f[1], 0.0) / k), lo),
            max(math.sqrt(max(f[2], 0.0) / k), lo), max(math.sqrt(max(f[3], 0.0) / k), lo))


@jit
def rotor_commands_t(p, u):
    """The rotor speeds [rad/s] (4) the mixer makes of the torque command u: thrusts clipped."""
    f = solve_mixer_t(p.Minv, p.collective_thrust, u)
    k, lo, hi = p.thrust_coefficient, p.thrust_min, p.thrust_max
    return (math.sqrt(min(max(f[0], lo), hi) / k), math.sqrt(min(max(f[1], lo), hi) / k),
            math.sqrt(min(max(f[2], lo), hi) / k), math.sqrt(min(max(f[3], lo), hi) / k))


@jit
def rotor_torque_t(p, w):
    """τ(ω) [N·m]: the torque of the rotor speeds w (4)."""
    k = p.thrust_coefficient
    return mixed_t(p.M, k * w[0] * w[0], k * w[1] * w[1], k * w[2] * w[2], k * w[3] * w[3])


@jit
def effectiveness_t(p, w, dw):
    """G1(w) dw [N·m]: the torque change of a rotor-speed change dw (4) at rotor speeds w (4)."""
    k = 2.0 * p.thrust_coefficient
    return mixed_t(p.M, k * w[0] * dw[0], k * w[1] * dw[1], k * w[2] * dw[2], k * w[3] * dw[3])


@jit
def dot4(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]


@jit
def butterworth2_rates4(u, x, v, w):
    """``indi.butterworth2_rates`` on four channels (the rotors)."""
    ww, c = w * w, math.sqrt(2.0) * w
    return v, (ww * (u[0] - x[0]) - c * v[0], ww * (u[1] - x[1]) - c * v[1], ww * (u[2] - x[2]) - c * v[2],
               ww * (u[3] - x[3]) - c * v[3])


@jit
def rotor_increment_t(p, W_f, dW_f, W_act, b):
    """(Δ (4) [rad/s], G1 Δ (3) [N·m]): the rotor-speed increment for b = J (alpha_ref − a_f) (module
    docstring), by Sherman and Morrison on the mixer's M⁻¹, and the torque change it gives."""
    s, Ir, ta = p.s_yaw, p.rotor_inertia, p.tau_act
    lo = p.omega_floor
    k2 = 2.0 * p.thrust_coefficient
    D = (k2 * max(W_f[0], lo), k2 * max(W_f[1], lo), k2 * max(W_f[2], lo), k2 * max(W_f[3], lo))
    gap = (W_f[0] - W_act[0], W_f[1] - W_act[1], W_f[2] - W_act[2], W_f[3] - W_act[3])
    yaw = b[2] - Ir * (dot4(s, gap) / ta - dot4(s, dW_f))  # the reaction's part already acting
    y0 = solve_mixer_t(p.Minv, p.collective_thrust - p.thrust_coefficient * dot4(W_f, W_f), (b[0], b[1], yaw))
    Mi = p.Minv
    v = (Mi[3], Mi[7], Mi[11], Mi[15])  # M⁻¹ e_3
    g = Ir / ta
    h = (g * s[0] / D[0], g * s[1] / D[1], g * s[2] / D[2], g * s[3] / D[3])
    r = dot4(h, y0) / (1.0 + dot4(h, v))
    y = (y0[0] - r * v[0], y0[1] - r * v[1], y0[2] - r * v[2], y0[3] - r * v[3])  # the thrust change D Δ
    # G1 Δ = rows 1-3 of M y = (b_x, b_y, yaw − r) exactly (M M⁻¹ = I): no round trip through the
    # four thrusts, whose difference loses digits in single precision
    return (y[0] / D[0], y[1] / D[1], y[2] / D[2], y[3] / D[3]), (b[0], b[1], yaw - r)


@jit
def init_law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, p, c):
    """The initial state into c (17 entries): the gyro filter at rest on the gyro, the model rotors at
    zero torque, the rotor filter at rest on them (hover)."""
    for i in range(17):
        c[i] = 0.0
    _la.store(c, 0, Omega)
    W0 = rotor_speeds_t(p, (0.0, 0.0, 0.0))
    for i in range(4):
        c[9 + i] = W0[i]


@jit
def law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
    """Torque [N·m] of the rotor-speed increment; d/dt of (w_f, a_f, u_act, W_f, dW_f) into dc[0:17]."""
    J, w = p.J, p.omega_f
    w_f, a_f = _la.vec_at(c, 0), _la.vec_at(c, 3)
    u_act = _la.vec_at(c, 6)
    W_f = (c[9], c[10], c[11], c[12])
    dW_f = (c[13], c[14], c[15], c[16])

    alpha_ref = indi.alpha_reference_t(R, Omega, R_d, Omega_d, dOmega_d, p.k_att, p.k_rate)
    W_act = rotor_speeds_t(p, u_act)
    G1D = rotor_increment_t(p, W_f, dW_f, W_act, _la.matvec(J, _la.sub(alpha_ref, a_f)))[1]
    u_f = rotor_torque_t(p, W_f)
    tau = _la.add(u_f, G1D)  # τ(W_f) + G1 Δ: the mixer's exact inverse makes the rotors of it

    # the first-order motor model toward the rotors the mixer makes of tau, in torque coordinates
    W_cmd = rotor_commands_t(p, tau)
    ta = p.tau_act
    dW_act = ((W_cmd[0] - W_act[0]) / ta, (W_cmd[1] - W_act[1]) / ta, (W_cmd[2] - W_act[2]) / ta,
              (W_cmd[3] - W_act[3]) / ta)
    u_in = _la.axpy(p.k_fb, _la.sub(tau_applied, u_act), u_act)
    dw, da = indi.butterworth2_rates(Omega, w_f, a_f, w)
    dW, ddW = butterworth2_rates4(rotor_speeds_t(p, u_in), W_f, dW_f, w)
    _la.store(dc, 0, dw)
    _la.store(dc, 3, da)
    _la.store(dc, 6, effectiveness_t(p, W_act, dW_act))
    for i in range(4):
        dc[9 + i] = dW[i]
        dc[13 + i] = ddW[i]
    u_sync = (u_f[0], u_f[1], u_f[2] + p.rotor_inertia * dot4(p.s_yaw, dW_f))  # τ(W_f) + G2 dW_f
    _la.store(aux, 3, _la.add(_la.sub(_la.matvec(J, a_f), u_sync), _la.cross(Omega, _la.matvec(J, Omega))))
    return tau


_MIXER = {f.name: f.default for f in dataclasses.fields(QuadXMixer)
          if f.name in ("arm_length", "thrust_coefficient", "drag_coefficient", "thrust_min", "thrust_max",
                        "collective_thrust", "rotor_inertia")}
_CRAZYFLIE = {**indi._CRAZYFLIE, **_MIXER}


@dataclasses.dataclass(frozen=True)
class INDIRotorGains(Gains):
    k_att: float  # [1/s] attitude error → rate reference (REF_ERR)
    k_rate: float  # [1/s] rate error → angular-acceleration reference (REF_RATE)
    f_cut: float  # [Hz] cutoff of the Butterworth filter on gyro and rotor state (FILT_CUTOFF)
    tau_act: float  # [s] time constant of the first-order motor model (from ACT_DYN)
    k_fb: float = 0.0  # [-] in [0, 1]: weight of the reported rotors in the filter's input
    # the mixer model (QuadXMixer's parameters; the torque rows those of the body J_ref, see the module)
    arm_length: float = _MIXER["arm_length"]  # [m]
    thrust_coefficient: float = _MIXER["thrust_coefficient"]  # k_f [N/(rad/s)²]
    drag_coefficient: float = _MIXER["drag_coefficient"]  # k_m [N·m/(rad/s)²]
    thrust_min: float = _MIXER["thrust_min"]  # [N] per rotor
    thrust_max: float = _MIXER["thrust_max"]  # [N] per rotor
    collective_thrust: float = _MIXER["collective_thrust"]  # [N] the collective the mixer holds
    rotor_inertia: float = _MIXER["rotor_inertia"]  # I_r [kg·m²] each rotor about its axis: G2

    def __post_init__(self):
        self._validate(positive=("k_att", "k_rate", "f_cut", "tau_act", "arm_length", "thrust_coefficient",
                                 "drag_coefficient", "thrust_max", "collective_thrust"),
                       nonnegative=("k_fb", "thrust_min", "rotor_inertia"), defaults=_CRAZYFLIE)
        if self.k_fb > 1.0:
            raise InputError(f"`gains.k_fb` must lie in [0, 1], got {self.k_fb:g}; 0 is the motor model, "
                             "1 the rotors the actuators report")
        if not self.thrust_min < self.thrust_max:
            raise InputError(f"`gains.thrust_min` ({self.thrust_min:g} N) must be below `gains.thrust_max` "
                             f"({self.thrust_max:g} N)")
        if not 4 * self.thrust_min < self.collective_thrust < 4 * self.thrust_max:
            raise InputError(f"`gains.collective_thrust` = {self.collective_thrust:g} N must lie between "
                             f"4·thrust_min and 4·thrust_max ({4 * self.thrust_min:g}, {4 * self.thrust_max:g}) N; "
                             "give the vehicle's hover thrust")


def _flat(A) -> tuple:
    return tuple(float(x) for x in np.asarray(A, dtype=float).ravel())


class INDIRotor(Controller):
    """Rotor-level INDI (Smeur et al. 2016): G1 from the quad_x mixer, G2 from the rotors' inertia."""

    name = "indi_rotor"
    law = law
    init_law = init_law  # the initial state, compiled (and exported to C with the law)
    state_size = 17
    torque_state_index = 6  # u_act: the loop reports the torque of the actuators' rotors (k_fb)
    GainsType = INDIRotorGains
    DERIVED = ("omega_f", "M", "Minv", "s_yaw", "omega_floor")
    PRESETS = {"crazyflie": _CRAZYFLIE, "crazyflie_feedback": {**_CRAZYFLIE, "k_fb": 1.0}}
    DEFAULT_PRESET = "crazyflie"
    GAINS_SOURCE = ("the outer loop, filter and motor model of `indi` (Crazyflie controller_indi.h defaults); the "
                    "mixer model the scenarios' quad_x defaults (G1 from its geometry, k_f, k_m; G2 from I_r = 0)")

    def mixer(self) -> QuadXMixer:
        """The law's mixer model (of the body J_ref)."""
        g = self.gains
        return QuadXMixer(**{k: getattr(g, k) for k in _MIXER}, motor_time_constant=g.tau_act)

    def derived_params(self) -> dict:
        M = self.mixer().mixer_matrix
        W_hover = math.sqrt(self.gains.collective_thrust / (4.0 * self.gains.thrust_coefficient))
        return {"omega_f": 2.0 * math.pi * self.gains.f_cut, "M": _flat(M), "Minv": _flat(np.linalg.inv(M)),
                "s_yaw": tuple(float(x) for x in np.sign(M[3])), "omega_floor": 0.1 * W_hover}

    @staticmethod
    def mixer_gains(J, *, arm_length, thrust_coefficient, drag_coefficient, collective_thrust, thrust_min,
                    thrust_max, rotor_inertia=0.0, J_ref=None) -> dict[str, float]:
        """The mixer gains of a vehicle of inertia J [kg·m²] from its own (physical) mixer values: the
        torque rows (arm_length, drag_coefficient, rotor_inertia) divided by α = tr J / tr J_ref."""
        J = spd_matrix("J", J)
        J_ref = J_REF if J_ref is None else spd_matrix("J_ref", J_ref)
        a = float(np.trace(J) / np.trace(J_ref))
        return {"arm_length": arm_length / a, "thrust_coefficient": thrust_coefficient,
                "drag_coefficient": drag_coefficient / a, "collective_thrust": collective_thrust,
                "thrust_min": thrust_min, "thrust_max": thrust_max, "rotor_inertia": rotor_inertia / a}
