"""Fly an so3control attitude law on RotorPy's quadrotor: a controller ``Environment`` accepts.

In short (the documentation's RotorPy page, ``docs/rotorpy.rst``, has a complete flight)::

    from rotorpy.environments import Environment
    from rotorpy.vehicles.multirotor import Multirotor
    from rotorpy.vehicles.crazyflie_params import quad_params
    from so3control.apps.rotorpy import SO3AttitudeControl

    vehicle = Multirotor(quad_params, control_abstraction="cmd_ctbm", aero=True)
    ctrl = SO3AttitudeControl(quad_params, "continuous_smc", "levant", vehicle=vehicle)
    Environment(vehicle, ctrl, trajectory, sim_rate=500).run(t_final=10, terminate=False)

``SO3AttitudeControl`` subclasses RotorPy's ``SE3Control`` (Lee, Leok, McClamroch 2010) and keeps
its position loop and collective thrust: the equations of ``SE3Control.update``, compiled
(``position_loop_t``; equal to RotorPy's own to round-off, tested), with SE3's gains read from the
object; only its moment is replaced by the so3control law's torque tracking SE3's desired attitude
R_d. The adapter's whole step costs less than SE3Control's (``benchmarks/bench_rotorpy_step.py``). What the
adapter adds, each a trap a user meets when writing this glue:

1. **The rates of the moving R_d.** R_d moves (a circle tilts it continuously, the position loop
   moves it after a step), and a tracking law given Ω_d = 0 treats the whole motion as error and
   disturbance (the paper's controller given zero rates diverges at about 5.5 s on the circle and
   on a hover step). Two sources, ``rates=``:

   - ``"flatness"`` (default): differential flatness. SE3's R_d is a function of the desired force
     F = m(−K_p e_x − K_d e_v + ẍ_r + g e₃) and the yaw ψ; its first two time derivatives are
     F' = m(−K_p e_v − K_d e_a + x⃛_r), F'' = m(−K_p e_a − K_d e_j + x⁗_r), with the trajectory's
     jerk x⃛_r and snap x⁗_r (RotorPy trajectories give them), the measured velocity, and the
     vehicle's acceleration and jerk from its rotor model (thrust k_η Σω² along body z, first-order
     motor lag τ_m toward the last command); with ``aero=True`` (the vehicle's aerodynamics on)
     the acceleration adds the aerodynamic force of RotorPy's own ``compute_body_wrench`` at the
     state's airspeed, and the jerk its backward difference. Differentiating
     b₃ = F/‖F‖, b₂ = b₃ × c₁/‖b₃ × c₁‖, b₁ = b₂ × b₃ twice gives dR_d and d²R_d exactly, and
     Ω_d = vee(R_dᵀ dR_d), dΩ_d = vee(R_dᵀ d²R_d − hat(Ω_d)²). d²Ω_d would need the fifth
     derivative of the position: it is the backward difference of dΩ_d. RotorPy 3.0's legacy
     ``yaw_bool=True`` yaw profiles (circular and Lissajous) return a yaw_ddot that is not the
     derivative of their yaw_dot, and ``ForwardYaw`` returns yaw_ddot = 0: flatness takes them as
     given (the difference does not read them).
   - ``"difference"``: a filtered finite difference of successive R_d, Ω_d = vee(log(R_d,k−1ᵀ
     R_d,k))/h, and dΩ_d, d²Ω_d by differencing again, each through a first-order low-pass of time
     constant ``filter_tau`` [s]. No model needed, but it lags by about filter_tau + h/2.
   - ``"zero"``: Ω_d = dΩ_d = d²Ω_d = 0, SE3Control's own choice for the roll and pitch rates
     (kept only to show what it costs).

   Measured (``benchmarks/bench_rotorpy_rates.py``: the built-in circle, radius 1 m at 0.2 Hz,
   500 Hz control, 6 s, t ≥ 2 s; ``circle_wind`` is the same with the aerodynamics on in gusty
   wind): attitude error RMS [deg] of the levant preset against SE3's R_d, and SE3Control's own:

   ======================  ===========  ===========  ===========  ===========
   rates                   circle, CF   circle, HB   wind, CF     wind, HB
   ======================  ===========  ===========  ===========  ===========
   flatness (default)      6.7e-6       2.4e-5       1.05e-3      2.0e-3
   difference, τ = 0       1.06e-3      1.09e-3      1.45e-3      2.0e-3
   difference, τ = 2 ms    3.2e-3       3.3e-3       4.3e-3       5.9e-3
   difference, τ = 5 ms    6.3e-3       6.5e-3       8.6e-3       1.2e-2
   difference, τ = 20 ms   2.2e-2       2.2e-2       2.9e-2       4.0e-2
   zero (peak)             63 (180)     47 (92)      38 (82)      35 (74)
   SE3Control              2.18         1.00         2.70         1.44
   ======================  ===========  ===========  ===========  ===========

   (CF: Crazyflie, HB: hummingbird.) Flatness is the default: 40-160× tighter than any
   difference without aerodynamics, where its model is exact, and as tight as the unfiltered
   difference in wind, where the aerodynamic force's rate comes from a backward difference too.
   The difference lags by its filter; unfiltered it passes every step-to-step jump of R_d.
   Without aerodynamics the position RMS is 0.03-0.5 mm for every choice but ``zero`` (SE3Control
   25-54 mm); in wind it is 44-82 mm for every choice (SE3Control 40-67 mm): the drag force sets
   it, not the rates.

2. **The torque actually applied.** A controller that integrates its own torque (the paper's,
   ``torque_state_index`` ≥ 0) must be told what the rotors deliver, or its differentiator reads
   the motor lag (the Crazyflie's τ_m = 72 ms) as a disturbance (a user's glue that fed back the
   commanded torque diverged at 6.9 s). ``applied_torque`` rebuilds it from
   ``state["rotor_speeds"]`` through the vehicle's allocation matrix ``f_to_TM``:
   τ = f_to_TM[1:4] · (k_η ω²), exactly the moment RotorPy's ``compute_body_wrench`` applies with
   the aerodynamics off (what the aerodynamics add is a disturbance the differentiator estimates).
   The rotor-level INDI (``indi_rotor``) is given the vehicle's mixer (``vehicle_mixer_gains``) and
   rebuilds the rotor speeds from that torque at the hover thrust (exact in the three torque
   directions).
   With ``lead=True`` (default) a law that gives dτ/dt (the paper's) commands τ + τ_m dτ/dt, the
   inverse of the first-order lag to first order, so the applied torque follows the law's τ: on
   the Crazyflie's circle the attitude RMS drops from 2.8° (bounded, applied torque fed back, no
   lead) to 7e-6°.
3. **dt** is inferred from successive calls' t (RotorPy calls ``update`` once per step).
4. **Quaternions.** RotorPy's ``state["q"]`` and ``cmd_q`` are scalar-last ``[x, y, z, w]``;
   so3control's are named by order (``so3.R_from_quat_xyzw``). Every conversion here names its
   order.

``dhat`` is the law's disturbance estimate d̄ [N·m] (3,), body frame, physical units on the
vehicle (NaN for laws without one); ``update`` also returns it under ``"dhat"`` in the control
dict, beside ``"tau_applied"``, ``"Omega_d"`` and ``"cmd_R_d"``, so RotorPy's result logs them.

``PayloadMultirotor`` is RotorPy's ``Multirotor`` with an added body torque d(t) [N·m] (a payload
off the centre of mass, a tether); RotorPy has no external torque input.
"""

from __future__ import annotations

import math

import numpy as np
from rotorpy.controllers.quadrotor_control import SE3Control
from rotorpy.vehicles.multirotor import Multirotor

from so3control._jit import jit
from so3control._text import suggest
from so3control.components.controllers import make_controller
from so3control.exceptions import InputError
from so3control.geometry import _la, so3
from so3control.validate import positive

RATES = ("flatness", "difference", "zero")
_E3 = np.array([0.0, 0.0, 1.0])  # private: a module-level ndarray would print numpy's whole docstring in help()
G = 9.81  # [m/s²] RotorPy's value (SE3Control.g, Multirotor.g)


def allocation(quad_params) -> np.ndarray:
    """RotorPy's allocation matrix f_to_TM (4, n): rotor thrusts [N] → (collective thrust [N],
    body moment [N·m] (3,)), built by ``SE3Control`` from ``rotor_pos``, ``rotor_directions``,
    ``k_m/k_eta`` (rotors along body z)."""
    return SE3Control(quad_params).f_to_TM


def applied_torque(rotor_speeds, f_to_TM, k_eta) -> np.ndarray:
    """The body torque [N·m] (3,) the rotors deliver at ``rotor_speeds`` [rad/s] (n,): the
    allocation of the rotor thrusts k_η ω² [N], without aerodynamic moments."""
    w = np.asarray(rotor_speeds, dtype=float)
    return f_to_TM[1:4] @ (k_eta * w * w)


def vehicle_mixer_gains(controller, quad_params, J, J_ref=None) -> dict[str, float]:
    """A law with a mixer model (``mixer_gains``: the rotor-level INDI) gets the vehicle's: arm length
    (the rotors' mean distance from the centre; RotorPy's quadrotors are X-shaped), k_η, k_m, the hover
    thrust m g as the collective, the rotor-speed limits as thrust limits, no rotor inertia (RotorPy's
    rotors have none). Other laws: none."""
    from so3control.components.controllers import controller_class

    make = getattr(controller_class(controller), "mixer_gains", None)
    if make is None:
        return {}
    if int(quad_params.get("num_rotors", 4)) != 4:
        raise InputError(f"controller {controller!r} models a quadrotor X mixer; the vehicle has "
                         f"{quad_params['num_rotors']} rotors")
    arm = float(np.mean([np.hypot(r[0], r[1]) for r in quad_params["rotor_pos"].values()]))
    k = float(quad_params["k_eta"])
    return make(J, arm_length=arm, thrust_coefficient=k, drag_coefficient=float(quad_params["k_m"]),
                collective_thrust=float(quad_params["mass"]) * G, thrust_min=k * quad_params["rotor_speed_min"] ** 2,
                thrust_max=k * quad_params["rotor_speed_max"] ** 2, J_ref=J_ref)


@jit
def _unit_derivatives_t(v, dv, ddv):
    """u = v/|v| and its first two time derivatives, from those of v (3-tuples)."""
    n = _la.norm(v)
    u = _la.scale(1.0 / n, v)
    n1 = _la.dot(u, dv)
    du = _la.scale(1.0 / n, _la.axpy(-n1, u, dv))
    n2 = _la.dot(du, dv) + _la.dot(u, ddv)
    ddu = _la.scale(1.0 / n, _la.axpy(-2.0 * n1, du, _la.axpy(-n2, u, ddv)))
    return u, du, ddu


@jit
def _columns(a, b, c):
    """The 3x3 matrix (row-major 9-tuple) with columns a, b, c."""
    return (a[0], b[0], c[0], a[1], b[1], c[1], a[2], b[2], c[2])


@jit
def attitude_from_force_t(F, dF, ddF, yaw, dyaw, ddyaw):
    """``attitude_from_force`` on tuples (compiled: this runs at the control rate)."""
    b3, db3, ddb3 = _unit_derivatives_t(F, dF, ddF)
    c, s = math.cos(yaw), math.sin(yaw)
    c1 = (c, s, 0.0)
    dc1 = (-dyaw * s, dyaw * c, 0.0)
    ddc1 = (-ddyaw * s - dyaw * dyaw * c, ddyaw * c - dyaw * dyaw * s, 0.0)
    v = _la.cross(b3, c1)
    dv = _la.add(_la.cross(db3, c1), _la.cross(b3, dc1))
    ddv = _la.add(_la.add(_la.cross(ddb3, c1), _la.scale(2.0, _la.cross(db3, dc1))), _la.cross(b3, ddc1))
    b2, db2, ddb2 = _unit_derivatives_t(v, dv, ddv)
    b1 = _la.cross(b2, b3)
    db1 = _la.add(_la.cross(db2, b3), _la.cross(b2, db3))
    ddb1 = _la.add(_la.add(_la.cross(ddb2, b3), _la.scale(2.0, _la.cross(db2, db3))), _la.cross(b2, ddb3))
    return _columns(b1, b2, b3), _columns(db1, db2, db3), _columns(ddb1, ddb2, ddb3)


def attitude_from_force(F, dF, ddF, yaw, dyaw, ddyaw):
    """SE3's desired attitude R_d (3, 3), body → world, from the desired force F [N] (3,) (world)
    and yaw ψ [rad], with dR_d and d²R_d from the derivatives of F and ψ: b₃ = F/‖F‖,
    b₂ = b₃ × c₁/‖b₃ × c₁‖ with c₁ = (cos ψ, sin ψ, 0), b₁ = b₂ × b₃, R_d = [b₁ b₂ b₃]."""
    t = tuple(map(float, F)), tuple(map(float, dF)), tuple(map(float, ddF))
    R, dR, ddR = attitude_from_force_t(*t, float(yaw), float(dyaw), float(ddyaw))
    return _la.as_array(R), _la.as_array(dR), _la.as_array(ddR)


@jit
def rates_from_derivatives_t(R, dR, ddR):
    """``rates_from_derivatives`` on 9-tuples (compiled)."""
    A = _la.matTmul(R, dR)
    W = _la.vee(_la.mscale(0.5, _la.msub(A, _la.transpose(A))))
    hW = _la.hat(W)
    H = _la.msub(_la.matTmul(R, ddR), _la.matmul(hW, hW))
    return W, _la.vee(_la.mscale(0.5, _la.msub(H, _la.transpose(H))))


def rates_from_derivatives(R, dR, ddR):
    """Ω = vee(Rᵀ dR) and dΩ = vee(Rᵀ d²R − hat(Ω)²) [rad/s, rad/s²] (body frame), from
    R = R hat(Ω)' … i.e. dR = R hat(Ω), d²R = R (hat(Ω)² + hat(dΩ))."""
    W, dW = rates_from_derivatives_t(_la.mat(R), _la.mat(dR), _la.mat(ddR))
    return np.array(W), np.array(dW)


def _t3(v) -> tuple:
    """A 3-vector (array, list, number for all three) as the 3-tuple of floats the compiled code takes."""
    if isinstance(v, np.ndarray) and v.shape == (3,):
        return tuple(v.astype(float, copy=False).tolist())
    a = np.broadcast_to(np.asarray(v, dtype=float), (3,))
    return (float(a[0]), float(a[1]), float(a[2]))


def _R_xyzw(q) -> np.ndarray:
    """R (3, 3) of RotorPy's scalar-last quaternion [x, y, z, w] (its state["q"], SE3's cmd_q, unit
    up to round-off): ``so3.R_from_quat_xyzw`` without its argument checks, at the control rate."""
    x, y, z, w = np.asarray(q, dtype=float).tolist()
    return np.array(so3.R_from_quat_t((w, x, y, z))).reshape(3, 3)


@jit
def position_loop_t(x, v, x_ref, v_ref, a_ref, yaw, yaw_dot, R, w, mass, g, kp_pos, kd_pos, kp_att, kd_att, kp_vel):
    """SE3Control's position loop and commands (RotorPy's ``SE3Control.update``, the same equations:
    Lee, Leok and McClamroch's geometric tracking control), compiled: F_des = m(−k_p e_x − k_d e_v +
    ẍ_ref + g e₃), the thrust u₁ = F_des·b₃, R_des from b₃ = F_des/‖F_des‖ and the yaw, and the
    commands of RotorPy's other control abstractions (body rates, velocity, acceleration). Returns
    (u₁ [N], R_des (row-major 9-tuple, body to world), cmd_w [rad/s], cmd_v [m/s], cmd_acc [m/s²])."""
    e_x, e_v = _la.sub(x, x_ref), _la.sub(v, v_ref)
    F = _la.scale(mass, _la.add(_la.sub(_la.sub(a_ref, _diag_times(kp_pos, e_x)), _diag_times(kd_pos, e_v)),
                                (0.0, 0.0, g)))
    u1 = _la.dot(F, (R[2], R[5], R[8]))
    b3 = _la.scale(1.0 / _la.norm(F), F)
    b2 = _la.cross(b3, (math.cos(yaw), math.sin(yaw), 0.0))
    b2 = _la.scale(1.0 / _la.norm(b2), b2)
    b1 = _la.cross(b2, b3)
    R_des = (b1[0], b2[0], b3[0], b1[1], b2[1], b3[1], b1[2], b2[2], b3[2])
    S = _la.mscale(0.5, _la.msub(_la.matTmul(R_des, R), _la.matTmul(R, R_des)))
    att_err = (-S[5], S[2], -S[1])
    w_err = (w[0], w[1], w[2] - yaw_dot)
    cmd_w = _la.sub(_la.scale(-kp_att, att_err), _la.scale(kd_att, w_err))
    cmd_v = _la.add(_la.scale(-1.0, _diag_times(kp_vel, e_x)), v_ref)
    return u1, R_des, cmd_w, cmd_v, _la.scale(1.0 / mass, F)


@jit
def _diag_times(k, v):
    """diag(k) v for a gain k (3,) of SE3Control (kp_pos, kd_pos: per axis)."""
    return (k[0] * v[0], k[1] * v[1], k[2] * v[2])


@jit
def flatness_rates_t(R, w, x, v, thrust, dthrust, mass, kp, kd, acc_aero, jerk_aero, x_ref, v_ref, a_ref, j_ref,
                     s_ref, yaw, dyaw, ddyaw, R_d):
    """The flatness rates of ``SO3AttitudeControl.flatness_rates``, compiled: the vehicle's
    acceleration and jerk from its thrust along b₃ (plus the aerodynamic force and its rate, given),
    SE3's position loop F = m(−k_p e_x − k_d e_v + ẍ_ref + g e₃) and its two derivatives, then
    R_d's rates in R_d's frame."""
    b3 = (R[2], R[5], R[8])
    acc = _la.add(_la.scale(thrust / mass, b3), (acc_aero[0], acc_aero[1], acc_aero[2] - G))
    wxe3 = (w[1], -w[0], 0.0)  # w × e₃
    jerk = _la.add(_la.add(_la.scale(dthrust / mass, b3), _la.scale(thrust / mass, _la.matvec(R, wxe3))), jerk_aero)
    e_x, e_v = _la.sub(x, x_ref), _la.sub(v, v_ref)
    e_a, e_j = _la.sub(acc, a_ref), _la.sub(jerk, j_ref)
    F = _la.scale(mass, _la.add(_la.sub(_la.scale(-1.0, _diag_times(kp, e_x)), _diag_times(kd, e_v)),
                                (a_ref[0], a_ref[1], a_ref[2] + G)))
    dF = _la.scale(mass, _la.add(_la.sub(_la.scale(-1.0, _diag_times(kp, e_v)), _diag_times(kd, e_a)), j_ref))
    ddF = _la.scale(mass, _la.add(_la.sub(_la.scale(-1.0, _diag_times(kp, e_a)), _diag_times(kd, e_j)), s_ref))
    _, dR, ddR = attitude_from_force_t(F, dF, ddF, yaw, dyaw, ddyaw)
    # the force's attitude equals SE3's R_d up to round-off; the rates are expressed in R_d's frame
    return rates_from_derivatives_t(R_d, dR, ddR)


class FilteredDifference:
    """Ω_d, dΩ_d, d²Ω_d of a sampled R_d(t) by backward differences on SO(3), each through a
    first-order low-pass of time constant ``tau`` [s] (0: the raw differences)."""

    def __init__(self, tau: float = 0.0):
        self.tau = float(tau)
        self.reset()

    def reset(self) -> None:
        self._t = None
        self._R = None
        self._out = [np.zeros(3), np.zeros(3), np.zeros(3)]

    def __call__(self, t: float, R_d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self._t is None or t <= self._t:
            if self._t is None:
                self._t, self._R = t, R_d
            return tuple(x.copy() for x in self._out)
        h = t - self._t
        a = h / (self.tau + h)
        raw = so3.log(self._R.T @ R_d) / h
        W, dW, ddW = self._out
        W_new = W + a * (raw - W)
        dW_new = dW + a * ((W_new - W) / h - dW)
        ddW_new = ddW + a * ((dW_new - dW) / h - ddW)
        self._out = [W_new, dW_new, ddW_new]
        self._t, self._R = t, R_d
        return W_new.copy(), dW_new.copy(), ddW_new.copy()


class SO3AttitudeControl(SE3Control):
    """RotorPy's SE3Control with its moment replaced by an so3control attitude law.

    ``quad_params``: a RotorPy vehicle dict (``rotorpy.vehicles.crazyflie_params.quad_params``).
    ``controller``, ``preset``, ``gains``: the law, as ``so3control.make_controller`` takes them; its
    model inertia is the vehicle's, and the gains are those of ``J_ref`` (default the paper's body)
    carried over by the controllers' exact normalisation. ``rates``: see the module docstring
    (``"flatness"``, ``"difference"``, ``"zero"``). ``filter_tau`` [s]: the low-pass of
    ``"difference"``. ``applied``: feed the torque rebuilt from the rotor speeds to laws that
    integrate their torque (``False`` feeds the commanded torque; kept to show why not). ``lead``:
    command τ + τ_m dτ/dt where the law gives dτ/dt. ``vehicle``: the ``Multirotor`` flown, whose
    aerodynamics switch the flatness rates' acceleration model follows; or ``aero`` (that switch
    itself; default True, as ``Multirotor``'s own default). A mismatch of the two is refused: a model
    without the drag the vehicle has gave 0.39° attitude RMS instead of 0.0014° on the circle.

    ``update(t, state, flat_output)`` returns SE3Control's dict with ``cmd_moment`` [N·m] (3,) the
    law's torque, ``cmd_motor_thrusts`` [N] and ``cmd_motor_speeds`` [rad/s] (n,) from the same
    thrust and moment through the allocation, ``cmd_q`` (SE3's R_d, quat [x, y, z, w]) unchanged,
    and ``cmd_R_d`` (3, 3), ``Omega_d``, ``dOmega_d`` [rad/s, rad/s²], ``tau_applied`` and ``dhat``
    [N·m] (3,). Use any control abstraction that reads the thrust and moment (``cmd_ctbm``) or
    the motor speeds (``cmd_motor_speeds``).
    """

    def __init__(self, quad_params, controller="continuous_smc", preset=None, *, gains=None, J_ref=None,
                 rates: str = "flatness", filter_tau: float = 0.005, applied: bool = True, lead: bool = True,
                 aero: bool | None = None, vehicle=None):
        super().__init__(quad_params)
        if vehicle is not None:
            if not hasattr(vehicle, "aero"):
                raise InputError(f"`vehicle` must be RotorPy's Multirotor (it has `aero`), got "
                                 f"{type(vehicle).__name__}")
            if aero is not None and bool(aero) != bool(vehicle.aero):
                raise InputError(f"`aero` = {aero} but the vehicle's aerodynamics are "
                                 f"{'on' if vehicle.aero else 'off'} (Multirotor(..., aero=...)); leave `aero` out "
                                 "to take it from the vehicle")
            aero = vehicle.aero
        if aero is None:
            aero = True  # RotorPy's Multirotor has its aerodynamics on by default
        if not isinstance(aero, (bool, np.bool_)):
            raise InputError(f"`aero` must be true or false, got {aero!r}")
        self.body = Multirotor(quad_params, aero=bool(aero))  # RotorPy's wrench model, for the flatness rates
        if rates not in RATES:
            raise InputError(f"`rates` is {rates!r}" + suggest(rates, RATES))
        self.rates = rates
        self.applied = bool(applied)
        self.lead = bool(lead)
        gains = {**vehicle_mixer_gains(controller, quad_params, self.inertia, J_ref), **dict(gains or {})}
        self.attitude = make_controller(controller, self.inertia, preset, J_ref=J_ref, **gains)
        self.difference = FilteredDifference(filter_tau if filter_tau == 0 else positive("filter_tau", filter_tau))
        self.reset()

    @classmethod
    def from_file(cls, quad_params, path, label: str | None = None, **kwargs) -> SO3AttitudeControl:
        """The adapter flying the controller of a file's ``[controller]`` table: a scenario, a tune's
        ``best.toml`` or its folder (``label`` picks one of several), a suite; its gains are stated for
        the paper's body and carried to this vehicle's J by the normalisation. ``kwargs``: as ``__init__``."""
        from so3control.components.controllers import controller_table

        t = controller_table(path, label)
        return cls(quad_params, t["type"], t["preset"], gains=t["gains"], **kwargs)

    def reset(self) -> None:
        """Forget the previous flight (RotorPy reuses controller objects between runs)."""
        self._t_last = None
        self._cmd_speeds = None
        self._dW_last = None
        self._ddW = np.zeros(3)
        self._acc_aero = None
        self._t_prev_rates = self._t_now = None
        self.difference.reset()

    @property
    def dhat(self) -> np.ndarray:
        """The law's disturbance estimate d̄ [N·m] (3,), body frame (NaN without one)."""
        return self.attitude.dhat

    def position_loop(self, state, flat_output, R, Omega) -> tuple[dict, np.ndarray]:
        """SE3Control's position loop and its commands (``position_loop_t``, compiled; its gains
        ``kp_pos``, ``kd_pos``, ``kp_att``, ``kd_att``, ``kp_vel`` read from this object each step),
        as the dict ``SE3Control.update`` returns without its moment, and R_des (3, 3). ``cmd_q`` is
        R_des's quaternion in RotorPy's order [x, y, z, w]."""
        f, vec = flat_output, _t3
        u1, R_des, cmd_w, cmd_v, cmd_acc = position_loop_t(
            vec(state["x"]), vec(state["v"]), vec(f["x"]), vec(f["x_dot"]), vec(f["x_ddot"]), float(f["yaw"]),
            float(f.get("yaw_dot", 0.0)), _la.mat(R), vec(Omega), float(self.mass), float(self.g),
            vec(self.kp_pos), vec(self.kd_pos), float(self.kp_att), float(self.kd_att), vec(self.kp_vel))
        R_d = np.array(R_des).reshape(3, 3)
        return {"cmd_thrust": u1, "cmd_q": so3.quat_xyzw_from_R(R_d), "cmd_w": np.array(cmd_w),
                "cmd_v": np.array(cmd_v), "cmd_acc": np.array(cmd_acc)}, R_d

    def applied_torque(self, rotor_speeds) -> np.ndarray:
        """The torque [N·m] (3,) the rotors deliver at ``rotor_speeds`` [rad/s] (see the module)."""
        return applied_torque(rotor_speeds, self.f_to_TM, self.k_eta)

    def flatness_rates(self, state, flat_output, R_d):
        """Ω_d, dΩ_d of SE3's R_d by differential flatness (module docstring, trap 1)."""
        speeds = np.asarray(state["rotor_speeds"], dtype=float)
        R = _R_xyzw(state["q"])
        thrust = self.k_eta * float(np.sum(speeds * speeds))  # [N]
        if self._cmd_speeds is None:
            dthrust = 0.0
        else:
            cmd = np.clip(self._cmd_speeds, self.rotor_speed_min, self.rotor_speed_max)
            dthrust = 2.0 * self.k_eta * float(speeds @ ((cmd - speeds) / self.tau_m))  # motor lag
        acc_aero = jerk_aero = (0.0, 0.0, 0.0)
        if self.body.aero:  # the aerodynamic force from RotorPy's own model; its rate by a backward difference
            b3 = R @ _E3
            airspeed = R.T @ (np.asarray(state["v"], dtype=float) - np.asarray(state["wind"], dtype=float))
            F_body, _ = self.body.compute_body_wrench(np.asarray(state["w"], dtype=float), speeds, airspeed)
            acc = (R @ F_body) / self.mass - G * _E3 - (thrust / self.mass * b3 - G * _E3)
            if self._acc_aero is not None and self._t_prev_rates is not None and self._t_now > self._t_prev_rates:
                jerk_aero = tuple((acc - self._acc_aero) / (self._t_now - self._t_prev_rates))
            self._acc_aero = acc
            acc_aero = tuple(acc)
        f = flat_output
        vec = _t3
        W, dW = flatness_rates_t(_la.mat(R), vec(state["w"]), vec(state["x"]), vec(state["v"]), thrust, dthrust,
                                 float(self.mass), vec(self.kp_pos), vec(self.kd_pos), acc_aero, jerk_aero, vec(f["x"]),
                                 vec(f["x_dot"]), vec(f["x_ddot"]), vec(f["x_dddot"]), vec(f["x_ddddot"]),
                                 float(f["yaw"]), float(f.get("yaw_dot", 0.0)), float(f.get("yaw_ddot", 0.0)),
                                 _la.mat(R_d))
        return np.array(W), np.array(dW)

    def _reference_rates(self, t, state, flat_output, R_d):
        self._t_prev_rates, self._t_now = self._t_last, t
        if self.rates == "zero":
            return np.zeros(3), np.zeros(3), np.zeros(3)
        if self.rates == "difference":
            return self.difference(t, R_d)
        W, dW = self.flatness_rates(state, flat_output, R_d)
        if self._dW_last is not None and t > self._t_last:
            self._ddW = (dW - self._dW_last) / (t - self._t_last)
        self._dW_last = dW
        return W, dW, self._ddW.copy()

    def update(self, t, state, flat_output):
        """One control step at time t [s] of RotorPy's ``state`` and ``flat_output`` dicts: the
        control dict of the class docstring (SE3Control's, its moment the law's torque)."""
        if self._t_last is not None and t < self._t_last:
            self.reset()  # a new flight with the same controller object
        R = _R_xyzw(state["q"])  # RotorPy's q is [x, y, z, w]
        Omega = np.asarray(state["w"], dtype=float)
        se3, R_d = self.position_loop(state, flat_output, R, Omega)  # SE3's position loop, thrust and R_d
        W, dW, ddW = self._reference_rates(t, state, flat_output, R_d)
        ref = dict(R_d=R_d, Omega_d=W, dOmega_d=dW, ddOmega_d=ddW)
        if self._t_last is None:
            self.attitude.reset(t, R, Omega, **ref)
        tau_applied = None
        rebuilt = self.applied_torque(state["rotor_speeds"])
        if self.applied and self.attitude.torque_state_index >= 0:
            tau_applied = rebuilt
        tau = self.attitude.update(t, R, Omega, tau_applied=tau_applied, **ref)  # dt from successive t
        self._t_last = t
        dtau = self.attitude.dtau
        if self.lead and np.isfinite(dtau).all():  # a law that gives its dτ/dt
            # the rotors lag their command by τ_m: command τ + τ_m dτ/dt, so the applied torque
            # follows the law's continuous τ (the paper's law gives dτ/dt explicitly)
            tau = tau + self.tau_m * dtau
        thrusts = self.TM_to_f @ np.concatenate(([se3["cmd_thrust"]], tau))
        speeds = np.sign(thrusts) * np.sqrt(np.abs(thrusts) / self.k_eta)
        self._cmd_speeds = speeds
        return {**se3, "cmd_moment": tau, "cmd_motor_thrusts": thrusts, "cmd_motor_speeds": speeds,
                "cmd_R_d": R_d, "Omega_d": W, "dOmega_d": dW, "tau_applied": rebuilt, "dhat": self.attitude.dhat}


class PayloadMultirotor(Multirotor):
    """RotorPy's ``Multirotor`` with a body-frame torque ``disturbance(t)`` [N·m] (3,) added to the
    moment at every integrator stage, at the absolute time t [s] of the flight.

    RotorPy integrates each step from 0 to t_step; the absolute time is kept by counting steps.
    This relies on ``Multirotor._s_dot_fn(t, s, cmd)`` and ``compute_body_wrench`` (RotorPy 3.0)."""

    def __init__(self, quad_params, *args, disturbance=None, **kwargs):
        super().__init__(quad_params, *args, **kwargs)
        self.disturbance = disturbance
        self.reset_time()

    def reset_time(self, t0: float = 0.0) -> None:
        self._t0 = float(t0)
        self._t = float(t0)

    def step(self, state, control, t_step):
        out = super().step(state, control, t_step)
        self._t0 += t_step
        self._t = self._t0
        return out

    def _s_dot_fn(self, t, s, cmd_rotor_speeds):
        self._t = self._t0 + t
        return super()._s_dot_fn(t, s, cmd_rotor_speeds)

    def compute_body_wrench(self, body_rates, rotor_speeds, body_airspeed_vector):
        F, M = super().compute_body_wrench(body_rates, rotor_speeds, body_airspeed_vector)
        if self.disturbance is not None:
            M = M + np.asarray(self.disturbance(self._t), dtype=float)
        return F, M

    def payload_torque(self, t) -> np.ndarray:
        """The added torque d(t) [N·m] (3,)."""
        return np.zeros(3) if self.disturbance is None else np.asarray(self.disturbance(t), dtype=float)
