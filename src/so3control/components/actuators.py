"""Actuators: what turns the controller's commanded torque into the torque the body receives.

- ``IdealActuator``: applied = commanded (``TorqueSaturation``'s law at ±inf: one compiled loop for both).
- ``TorqueSaturation(tau_max)``: per-axis clip to ±tau_max [N·m].
- ``QuadXMixer``: a quadrotor in X configuration. The commanded torque plus a collective thrust F
  [N] are mixed into four rotor thrusts, clipped to [thrust_min, thrust_max] [N] (when the
  demand cannot be met the collective thrust is kept and the torque is what the clipped rotors
  give), and each rotor's speed ω [rad/s] follows its command with a first-order lag
  (motor_time_constant [s]; 0 for none). Thrust f = k_f ω², drag torque q = k_m ω² (thrust and
  drag coefficients). The applied torque is mixed back from the rotors' actual thrusts, plus,
  where the rotors have an inertia I_r about their axes (rotor_inertia [kg·m²], default 0: none),
  the yaw reaction of their speed change, Σ s_i I_r dω_i/dt along z (s_i the rotor's yaw sign
  below: a rotor the motor spins up pushes the body the way its drag does). With the first-order
  lag dω_i/dt = (ω_cmd,i − ω_i)/τ_m, so I_r > 0 needs motor_time_constant > 0. The gyroscopic
  torque of the rotors' angular momentum, Ω × Σ h_i, is not modelled (it is zero in a balanced
  hover, Σ s_i ω_i = 0, and the actuator is not told Ω).

Body axes of the mixer: x forward, y left, z up, thrust along +z. Rotors (PX4's quad-X order):
1 front-right, 2 rear-left spinning counter-clockwise seen from above (reaction torque −z);
3 front-left, 4 rear-right clockwise (reaction +z); each at arm_length [m] from the centre, at
45° to the x axis.

    [F, tau_x, tau_y, tau_z]ᵀ = M f,   M = [[1, 1, 1, 1], [y_i], [−x_i], [s_i k_m/k_f]]

The three share one compiled law pair (``builtin_applied``, ``builtin_rates``; their parameters one
float array whose first entry is the kind), so that runs with any of them share one compiled loop
per controller: a user's actuator brings laws of its own. Each actuator is a component of the
compiled loop: two compiled functions,
``applied_law(tau_cmd, x, i, p)`` (the torque [N·m] the body receives, with the actuator's state
x[i:i+state_size], the rotor speeds) and ``rates_law(tau_cmd, x, dx, i, p)`` (d/dt of that state
into dx[i:...]), and ``params()``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from so3control._jit import jit
from so3control.exceptions import InputError
from so3control.validate import finite_array, positive

# The built-in actuators share one compiled law pair (``builtin_applied``, ``builtin_rates``), so that
# runs with any of them share one compiled loop: their parameters are one float array, p[0] the kind.
# They are a tuple of PARAMS_SIZE floats, not an array: passed by value, the loop reads them as
# loop invariants (an array might alias the ones it writes; measured: 18 % of the paper's loop).
SATURATION, QUAD_X = 0.0, 1.0
# packed parameters of QUAD_X after the kind: M (16), M⁻¹ (16), collective F, thrust_min, thrust_max, k_f, tau_m,
# rotor inertia I_r
_M, _MINV, _F, _TMIN, _TMAX, _KF, _TAU, _IR = 1, 17, 33, 34, 35, 36, 37, 38
PARAMS_SIZE = 39


def _packed(values) -> tuple:
    """A built-in actuator's parameters as the PARAMS_SIZE-tuple of floats its laws read."""
    v = [float(x) for x in np.ravel(values)]
    return tuple(v + [0.0] * (PARAMS_SIZE - len(v)))


@jit
def _rotor_command(ap, i, tau):
    """Thrust of rotor i for (F, tau) by M⁻¹, clipped to [thrust_min, thrust_max]."""
    j = _MINV + 4 * i
    f = ap[j] * ap[_F] + ap[j + 1] * tau[0] + ap[j + 2] * tau[1] + ap[j + 3] * tau[2]
    return min(max(f, ap[_TMIN]), ap[_TMAX])


@jit
def _rotor_commands(ap, tau):
    return (_rotor_command(ap, 0, tau), _rotor_command(ap, 1, tau), _rotor_command(ap, 2, tau),
            _rotor_command(ap, 3, tau))


@jit
def _mix_torque(ap, f0, f1, f2, f3):
    m = _M + 4  # rows 1-3 of M: the torque
    return (
        ap[m] * f0 + ap[m + 1] * f1 + ap[m + 2] * f2 + ap[m + 3] * f3,
        ap[m + 4] * f0 + ap[m + 5] * f1 + ap[m + 6] * f2 + ap[m + 7] * f3,
        ap[m + 8] * f0 + ap[m + 9] * f1 + ap[m + 10] * f2 + ap[m + 11] * f3,
    )


@jit
def ideal_applied(tau_cmd, x, i, p):
    return tau_cmd


@jit
def no_rates(tau_cmd, x, dx, i, p):
    """An actuator without state."""
    return


@jit
def saturation_applied(tau_cmd, x, i, p):
    """Per-axis clip to ±tau_max, p = (SATURATION, tau_max (3)) [N·m]."""
    return (min(max(tau_cmd[0], -p[1]), p[1]), min(max(tau_cmd[1], -p[2]), p[2]), min(max(tau_cmd[2], -p[3]), p[3]))


@jit
def builtin_applied(tau_cmd, x, i, p):
    """The applied torque of a built-in actuator (p[0]: SATURATION, which is also the ideal one at
    ±inf, or QUAD_X)."""
    if p[0] == QUAD_X:
        return quad_x_applied(tau_cmd, x, i, p)
    return saturation_applied(tau_cmd, x, i, p)


@jit
def builtin_rates(tau_cmd, x, dx, i, p):
    """d/dt of a built-in actuator's state: the rotors' lag of QUAD_X; none for the others."""
    if p[0] == QUAD_X:
        quad_x_rates(tau_cmd, x, dx, i, p)


@jit
def _rotor_reaction(p, tau_cmd, x, i):
    """Yaw reaction [N·m] of the rotors' speed change: Σ s_i I_r dω_i/dt, s_i the sign of M's yaw row."""
    f = _rotor_commands(p, tau_cmd)
    r = 0.0
    for k in range(4):
        s = 1.0 if p[_M + 12 + k] > 0.0 else -1.0
        r += s * (math.sqrt(f[k] / p[_KF]) - x[i + k]) / p[_TAU]
    return p[_IR] * r


@jit
def quad_x_applied(tau_cmd, x, i, p):
    """Torque [N·m] the body receives for the command tau_cmd, with rotor speeds x[i:i+4] [rad/s]."""
    if p[_TAU] > 0.0:  # the rotors' actual speeds, whatever the command
        kf = p[_KF]
        tau = _mix_torque(p, kf * x[i] * x[i], kf * x[i + 1] * x[i + 1], kf * x[i + 2] * x[i + 2],
                          kf * x[i + 3] * x[i + 3])
        if p[_IR] > 0.0:  # the rotors' inertia: the yaw reaction of their speed change
            return (tau[0], tau[1], tau[2] + _rotor_reaction(p, tau_cmd, x, i))
        return tau
    f = _rotor_commands(p, tau_cmd)
    return _mix_torque(p, f[0], f[1], f[2], f[3])


@jit
def quad_x_rates(tau_cmd, x, dx, i, p):
    """dω/dt of the rotors x[i:i+4] (first-order lag to the commanded speeds) into dx[i:i+4]."""
    if p[_TAU] <= 0.0:
        return
    f = _rotor_commands(p, tau_cmd)
    for k in range(4):
        dx[i + k] = (math.sqrt(f[k] / p[_KF]) - x[i + k]) / p[_TAU]


class Actuator:
    """Base class: subclasses give ``applied_law``, ``rates_law`` (compiled), ``state_size``, ``params()``."""

    SLOT = "actuators"  # a plugin's entry-point group: so3control.actuators

    applied_law = ideal_applied
    rates_law = no_rates
    state_size = 0

    def params(self):
        return 0.0

    def initial_state(self, tau0=(0.0, 0.0, 0.0)) -> np.ndarray:
        return np.zeros(self.state_size)

    def applied(self, tau_cmd, w=None) -> np.ndarray:
        """Applied torque [N·m] (3,) for a commanded torque, at rotor speeds w (default: settled)."""
        w = self.initial_state(tau_cmd) if w is None else np.asarray(w, float)
        law = type(self).applied_law
        return np.array(law(tuple(map(float, tau_cmd)), np.resize(w, 4).astype(float), 0, self.params()))

    def rotors_clipped(self, tau) -> np.ndarray:
        """For commanded torques ``tau`` (n, 3) [N·m]: which ones a rotor of this actuator cannot give
        without clipping (n,) bool; none for an actuator without rotors."""
        return np.zeros(len(np.asarray(tau)), dtype=bool)


class IdealActuator(Actuator):
    """Applied torque = commanded torque: the saturation's law at infinite limits (a clip to ±inf
    returns every finite torque exactly); the built-in actuators share one compiled loop."""

    applied_law = builtin_applied
    rates_law = builtin_rates
    TYPE = "ideal"
    KEYS = frozenset({"type"})

    @classmethod
    def from_table(cls, sec: dict, where: str) -> IdealActuator:
        return cls()

    def params(self) -> tuple:
        return _packed([SATURATION, math.inf, math.inf, math.inf])


@dataclass(frozen=True)
class TorqueSaturation(Actuator):
    """Per-axis clip of the torque to ±tau_max [N·m] (3,)."""

    tau_max: np.ndarray
    applied_law = builtin_applied
    rates_law = builtin_rates
    TYPE = "saturation"
    KEYS = frozenset({"type", "tau_max"})

    @classmethod
    def from_table(cls, sec: dict, where: str) -> TorqueSaturation:
        if "tau_max" not in sec:
            raise InputError(f"`{where}.tau_max` [N·m] is required with type = 'saturation'")
        return cls(sec["tau_max"])

    def __post_init__(self):
        a = finite_array("actuators.tau_max", self.tau_max)
        a = np.full(3, float(a)) if a.shape == () else a
        if a.shape != (3,) or np.any(a <= 0):
            raise InputError("`actuators.tau_max` must be a positive number or 3 positive numbers [N·m], "
                             f"got {self.tau_max!r}")
        object.__setattr__(self, "tau_max", a)

    def params(self) -> tuple:
        return _packed(np.concatenate([[SATURATION], self.tau_max]))


@dataclass(frozen=True)
class QuadXMixer(Actuator):
    """Quadrotor X mixer with rotor limits and first-order motor lag (see the module docstring).

    Defaults: a 1.5 kg, 0.17 m-arm quadrotor hovering (F = 14.7 N), k_f = 1.0e-5 N/(rad/s)²,
    k_m = 1.6e-7 N·m/(rad/s)² (drag-to-thrust ratio 0.016 m), rotors 0.2-8 N each, 30 ms lag,
    rotor inertia 0 (no yaw reaction of the rotors' speed change: every run before it existed).
    """

    arm_length: float = 0.17
    thrust_coefficient: float = 1.0e-5
    drag_coefficient: float = 1.6e-7
    thrust_min: float = 0.2
    thrust_max: float = 8.0
    motor_time_constant: float = 0.03
    collective_thrust: float = 14.7
    rotor_inertia: float = 0.0  # [kg·m²] each rotor (propeller and motor bell) about its axis
    applied_law = builtin_applied
    rates_law = builtin_rates

    def __post_init__(self):
        for name in ("arm_length", "thrust_coefficient", "drag_coefficient", "thrust_max", "collective_thrust"):
            object.__setattr__(self, name, positive(f"actuators.{name}", getattr(self, name)))
        for name in ("thrust_min", "motor_time_constant", "rotor_inertia"):
            v = float(finite_array(f"actuators.{name}", getattr(self, name), ()))
            if v < 0:
                raise InputError(f"`actuators.{name}` must be ≥ 0, got {v:g}")
            object.__setattr__(self, name, v)
        if not self.thrust_min < self.thrust_max:
            raise InputError(f"`actuators.thrust_min` ({self.thrust_min:g} N) must be below "
                             f"`actuators.thrust_max` ({self.thrust_max:g} N)")
        if not 4 * self.thrust_min < self.collective_thrust < 4 * self.thrust_max:
            raise InputError(f"`actuators.collective_thrust` = {self.collective_thrust:g} N must lie between "
                             f"4·thrust_min and 4·thrust_max ({4 * self.thrust_min:g}, {4 * self.thrust_max:g}) N")
        if self.rotor_inertia > 0 and self.motor_time_constant == 0:
            raise InputError(f"`actuators.rotor_inertia` = {self.rotor_inertia:g} kg·m² needs the rotors' speed "
                             "change: set `actuators.motor_time_constant` > 0 [s], or rotor_inertia = 0")

    @property
    def state_size(self) -> int:
        return 4 if self.motor_time_constant > 0 else 0

    @property
    def mixer_matrix(self) -> np.ndarray:
        """M (4, 4): rotor thrusts [N] to (F [N], tau [N·m])."""
        c = self.arm_length / math.sqrt(2.0)
        x = np.array([c, -c, c, -c])  # front-right, rear-left, front-left, rear-right
        y = np.array([-c, c, c, -c])
        s = np.array([-1.0, -1.0, 1.0, 1.0])  # CCW rotors react −z
        kappa = self.drag_coefficient / self.thrust_coefficient
        return np.vstack([np.ones(4), y, -x, s * kappa])

    def params(self) -> tuple:
        M = self.mixer_matrix
        return _packed(np.concatenate([[QUAD_X], M.ravel(), np.linalg.inv(M).ravel(),
                               [self.collective_thrust, self.thrust_min, self.thrust_max,
                                self.thrust_coefficient, self.motor_time_constant, self.rotor_inertia]]))

    def initial_state(self, tau0=(0.0, 0.0, 0.0)) -> np.ndarray:
        """Rotor speeds [rad/s] settled at the command (F, tau0)."""
        if self.state_size == 0:
            return np.zeros(0)
        f = np.array(_rotor_commands(self.params(), tuple(map(float, tau0))))
        return np.sqrt(f / self.thrust_coefficient)

    def rotors_clipped(self, tau) -> np.ndarray:
        """Which commanded torques (n, 3) need a rotor thrust outside [thrust_min, thrust_max] at the
        collective thrust (n,) bool; a non-finite torque counts as not clipped."""
        tau = np.asarray(tau, float)
        u = np.column_stack([np.full(len(tau), self.collective_thrust), tau])
        with np.errstate(invalid="ignore"):
            f = u @ np.linalg.inv(self.mixer_matrix).T
            return np.any((f < self.thrust_min - 1e-12) | (f > self.thrust_max + 1e-12), axis=1)

    TYPE = "quad_x"

    @classmethod
    def from_table(cls, sec: dict, where: str) -> QuadXMixer:
        """An ``[actuators]`` table of type quad_x: its other keys are the mixer's fields."""
        return cls(**{k: v for k, v in sec.items() if k != "type"})



QuadXMixer.KEYS = frozenset({"type"} | {f.name for f in dataclasses.fields(QuadXMixer)})  # its table: its fields
