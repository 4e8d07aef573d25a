"""Scenario files: one TOML file describes one run.

Sections and keys (SI units; angles in degrees only where the key says ``_deg``):

    name, description
    [plant]       J = 3x3 [kg·m²] or its 3 diagonal entries
    [initial]     one of R = 3x3 | quat_wxyz = [w, x, y, z] | euler_zyx_deg = [yaw, pitch, roll];
                  Omega = [rad/s] (body); project = false (true: use the nearest rotation to R)
    [reference]   type = "constant": one of R | quat_wxyz | euler_zyx_deg, project = false
                  type = "euler_zyx": offset_deg, rate_deg_s (yaw, pitch, roll), and
                  [[reference.terms]] axis = "yaw"|"pitch"|"roll", amplitude_deg, frequency_hz, phase_deg
    [[disturbance]] type = "constant": value [N·m] (number or 3), onset [s]
                  type = "sinusoid": amplitude [N·m], frequency_hz, phase_deg (numbers or 3), onset [s]
                  type = "ramp": slope [N·m/s], onset [s], duration [s] (then held)
                  type = "impulse": impulse [N·m·s], onset [s], width [s]
                  type = "gust": std [N·m], cutoff_hz, onset [s], seed (band-limited random)
    [controller]  type = a name in ``CONTROLLERS``, preset, J (the controller's model; default the
                  plant's) or J_scale (number or 3: the controller's J = J_scale · plant J, e.g. 0.7
                  for −30 % mismatch), [controller.gains] any gain of that controller
    [sensors]     gyro_noise_std [rad/s], gyro_bias [rad/s], gyro_bias_walk [rad/s/√s],
                  attitude_noise_std_deg, delay_periods, seed (sampled control only)
    [actuators]   type = "ideal" | "saturation" (tau_max [N·m]) | "quad_x" (arm_length [m],
                  thrust_coefficient, drag_coefficient, thrust_min, thrust_max [N],
                  motor_time_constant [s], collective_thrust [N])
    [simulation]  integrator = "rk4"|"euler", dt [s], duration [s], control = "continuous"|"sampled",
                  control_rate_hz (sampled), log_interval [s]

Unknown keys are errors that name the closest valid key. ``Scenario.with_overrides`` changes
dotted keys (``"controller.gains.k_a"``) and validates again, for sweeps and the CLI.
"""

from __future__ import annotations

import copy
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from so3control import _files
from so3control import disturbances as dist
from so3control.actuators import IdealActuator, QuadXMixer, TorqueSaturation
from so3control.controllers import Controller, controller_class
from so3control.controllers.base import J_REF
from so3control.exceptions import InputError, check_keys, finite_array, positive, rotation_matrix, spd_matrix, suggest
from so3control.references import ConstantAttitude, EulerZYXProfile, SineTerm
from so3control.sensors import Sensors
from so3control.simulator import CONTROL_MODES, METHODS, simulate
from so3control.so3 import R_from_euler_zyx, R_from_quat_wxyz

TOP_KEYS = {"name", "description", "plant", "initial", "reference", "disturbance", "controller", "simulation",
            "sensors", "actuators"}
SECTION_KEYS = {
    "plant": {"J"},
    "initial": {"R", "quat_wxyz", "euler_zyx_deg", "Omega", "project"},
    "simulation": {"integrator", "dt", "duration", "control", "control_rate_hz", "log_interval"},
    "controller": {"type", "preset", "J", "J_scale", "gains"},
    "sensors": {"gyro_noise_std", "gyro_bias", "gyro_bias_walk", "attitude_noise_std_deg", "delay_periods", "seed"},
}
ACTUATOR_KEYS = {
    "ideal": {"type"},
    "saturation": {"type", "tau_max"},
    "quad_x": {"type", "arm_length", "thrust_coefficient", "drag_coefficient", "thrust_min", "thrust_max",
               "motor_time_constant", "collective_thrust"},
}
REFERENCE_KEYS = {
    "constant": {"type", "R", "quat_wxyz", "euler_zyx_deg", "project"},
    "euler_zyx": {"type", "offset_deg", "rate_deg_s", "terms"},
}
TERM_KEYS = {"axis", "amplitude_deg", "frequency_hz", "phase_deg"}
DISTURBANCE_KEYS = {
    "constant": {"type", "value", "onset"},
    "sinusoid": {"type", "amplitude", "frequency_hz", "phase_deg", "onset"},
    "ramp": {"type", "slope", "onset", "duration"},
    "impulse": {"type", "impulse", "onset", "width"},
    "gust": {"type", "std", "cutoff_hz", "onset", "seed"},
}
SIMULATION_DEFAULTS = dict(integrator="rk4", dt=1e-4, duration=20.0, control="continuous",
                           control_rate_hz=None, log_interval=1e-3)


@dataclass
class Scenario:
    """A validated run description; ``run()`` simulates it."""

    name: str
    description: str
    J: np.ndarray
    R0: np.ndarray
    Omega0: np.ndarray
    reference: object
    disturbance: list
    controller: Controller
    integrator: str
    dt: float
    duration: float
    control: str
    control_rate: float | None
    log_interval: float
    actuator: object = None
    sensors: object = None
    seed: int = 0
    raw: dict = field(repr=False, default_factory=dict)

    @property
    def disturbance_onset(self) -> float | None:
        """Earliest onset of the disturbance terms (None without disturbance)."""
        return min((t.onset for t in self.disturbance), default=None)

    def run(self, **overrides):
        """Simulate; keyword overrides (dt, duration, log_interval, ...) go to ``simulate``."""
        kw = dict(J=self.J, R0=self.R0, Omega0=self.Omega0, dt=self.dt, duration=self.duration,
                  method=self.integrator, control=self.control, control_rate=self.control_rate,
                  log_interval=self.log_interval, actuator=self.actuator, sensors=self.sensors, seed=self.seed)
        kw.update(overrides)
        return simulate(self.controller, self.reference, self.disturbance, **kw)

    def with_overrides(self, changes: dict) -> Scenario:
        """A new scenario with dotted keys replaced, e.g. {"controller.preset": "paper"}."""
        raw = copy.deepcopy(self.raw)
        for key, value in changes.items():
            node = raw
            parts = key.split(".")
            for p in parts[:-1]:
                if isinstance(node, list):
                    node = node[int(p)]
                else:
                    node = node.setdefault(p, {})
            if isinstance(node, list):
                node[int(parts[-1])] = value
            else:
                node[parts[-1]] = value
        return from_dict(raw, source=f"{self.name} (with overrides)")

    def to_toml(self) -> str:
        return dumps(self.raw)


# -- parsing ----------------------------------------------------------------------------------


def _table(raw: dict, key: str) -> dict:
    v = raw.get(key, {})
    if not isinstance(v, dict):
        raise InputError(f"`{key}` must be a table ([{key}]), got {type(v).__name__}")
    return v


def _attitude(where: str, sec: dict, default_identity: bool) -> np.ndarray:
    given = [k for k in ("R", "quat_wxyz", "euler_zyx_deg") if k in sec]
    if len(given) > 1:
        raise InputError(f"`{where}` gives {' and '.join(given)}: give only one attitude")
    if not given:
        if default_identity:
            return np.eye(3)
        raise InputError(f"`{where}` needs an attitude: one of R, quat_wxyz, euler_zyx_deg")
    key = given[0]
    project = sec.get("project", False)
    if not isinstance(project, bool):
        raise InputError(f"`{where}.project` must be true or false, got {project!r}")
    if key == "R":
        return rotation_matrix(f"{where}.R", sec["R"], project=project)
    if key == "quat_wxyz":
        q = finite_array(f"{where}.quat_wxyz", sec[key], (4,))
        if np.linalg.norm(q) == 0:
            raise InputError(f"`{where}.quat_wxyz` is zero; give a unit quaternion (w, x, y, z)")
        return R_from_quat_wxyz(q)
    return R_from_euler_zyx(np.radians(finite_array(f"{where}.euler_zyx_deg", sec[key], (3,))))


def _reference(sec: dict):
    kind = sec.get("type", "constant")
    if kind not in REFERENCE_KEYS:
        raise InputError(f"unknown `reference.type` {kind!r}" + suggest(kind, REFERENCE_KEYS))
    check_keys("reference.", sec, REFERENCE_KEYS[kind])
    if kind == "constant":
        return ConstantAttitude(_attitude("reference", sec, default_identity=True))
    terms = []
    for i, term in enumerate(sec.get("terms", [])):
        check_keys(f"reference.terms[{i}].", term, TERM_KEYS)
        for req in ("axis", "amplitude_deg", "frequency_hz"):
            if req not in term:
                raise InputError(f"`reference.terms[{i}]` needs `{req}`")
        terms.append(SineTerm(term["axis"],
                              np.radians(float(finite_array(f"reference.terms[{i}].amplitude_deg", term["amplitude_deg"], ()))),
                              float(finite_array(f"reference.terms[{i}].frequency_hz", term["frequency_hz"], ())),
                              np.radians(float(finite_array(f"reference.terms[{i}].phase_deg", term.get("phase_deg", 0.0), ())))))
    return EulerZYXProfile(np.radians(finite_array("reference.offset_deg", sec.get("offset_deg", [0, 0, 0]), (3,))),
                           np.radians(finite_array("reference.rate_deg_s", sec.get("rate_deg_s", [0, 0, 0]), (3,))),
                           tuple(terms))


def _disturbances(items) -> list:
    if isinstance(items, dict):
        items = [items]
    out = []
    for i, sec in enumerate(items):
        where = f"disturbance[{i}]"
        kind = sec.get("type")
        if kind not in DISTURBANCE_KEYS:
            raise InputError(f"`{where}.type` is {kind!r}" + suggest(kind, DISTURBANCE_KEYS))
        check_keys(f"{where}.", sec, DISTURBANCE_KEYS[kind])
        onset = sec.get("onset", 0.0)
        try:
            if kind == "constant":
                out.append(dist.Constant(sec.get("value", 0.0), onset))
            elif kind == "ramp":
                out.append(dist.Ramp(sec.get("slope", 0.0), onset, sec.get("duration", 1e300)))
            elif kind == "impulse":
                out.append(dist.Impulse(sec.get("impulse", 0.0), onset, sec.get("width", 0.01)))
            elif kind == "gust":
                out.append(dist.Gust(sec.get("std", 0.0), sec.get("cutoff_hz", 2.0), onset, sec.get("seed", 0)))
            else:
                out.append(dist.Sinusoid(sec.get("amplitude", 0.0), sec.get("frequency_hz", 0.0),
                                         np.radians(finite_array(f"{where}.phase_deg", sec.get("phase_deg", 0.0))),
                                         onset))
        except InputError as e:
            raise InputError(f"{where}: {e}") from None
    return out


def from_dict(raw: dict, source: str = "<dict>") -> Scenario:
    """Validate a parsed scenario (as from TOML) and build its objects."""
    if not isinstance(raw, dict):
        raise InputError(f"{source}: a scenario must be a table of sections")
    check_keys("", raw, TOP_KEYS)
    for sec, allowed in SECTION_KEYS.items():
        check_keys(f"{sec}.", _table(raw, sec), allowed)
    plant = _table(raw, "plant")
    if "J" not in plant:
        raise InputError("`plant.J` is required: the inertia [kg·m²], 3x3 or its 3 diagonal entries")
    J = spd_matrix("plant.J", plant["J"])
    init = _table(raw, "initial")
    R0 = _attitude("initial", init, default_identity=True)
    Omega0 = finite_array("initial.Omega", init.get("Omega", [0.0, 0.0, 0.0]), (3,))
    reference = _reference(_table(raw, "reference"))
    disturbance = _disturbances(raw.get("disturbance", []))

    csec = _table(raw, "controller")
    ctype = csec.get("type", "continuous_smc")
    gains = _table(csec, "gains")
    cls = controller_class(ctype)
    check_keys("controller.gains.", gains, set(cls.GainsType.__dataclass_fields__))
    if "J" in csec and "J_scale" in csec:
        raise InputError("`controller` gives both J and J_scale: give only one")
    if "J_scale" in csec:
        scale = finite_array("controller.J_scale", csec["J_scale"])
        if scale.shape not in ((), (3,)) or np.any(scale <= 0):
            raise InputError(f"`controller.J_scale` must be a positive number or 3 (per axis), got {csec['J_scale']!r}")
        D = np.diag(np.sqrt(np.broadcast_to(scale, (3,))))
        Jc = spd_matrix("controller.J", D @ J @ D)
        # a wrong model at the gains of the true vehicle: the normalisation α is the plant's
        J_ref = J_REF * (np.trace(Jc) / np.trace(J))
    else:
        Jc = spd_matrix("controller.J", csec["J"]) if "J" in csec else J
        J_ref = None
    controller = cls(Jc, csec.get("preset"), J_ref=J_ref, **gains)

    sim = {**SIMULATION_DEFAULTS, **_table(raw, "simulation")}
    if sim["integrator"] not in METHODS:
        raise InputError(f"`simulation.integrator` must be one of {', '.join(METHODS)}, got {sim['integrator']!r}")
    if sim["control"] not in CONTROL_MODES:
        raise InputError(f"`simulation.control` must be one of {', '.join(CONTROL_MODES)}, got {sim['control']!r}")
    rate = sim["control_rate_hz"]
    if sim["control"] == "sampled":
        if rate is None:
            raise InputError("`simulation.control_rate_hz` is required when `simulation.control` = 'sampled'")
        rate = positive("simulation.control_rate_hz", rate)
    actuator = _actuator(_table(raw, "actuators"))
    sens = _table(raw, "sensors")
    seed = sens.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"`sensors.seed` must be a whole number ≥ 0, got {seed!r}")
    sensors = Sensors(sens.get("gyro_noise_std", 0.0), sens.get("gyro_bias", 0.0), sens.get("gyro_bias_walk", 0.0),
                      np.radians(float(finite_array("sensors.attitude_noise_std_deg",
                                                    sens.get("attitude_noise_std_deg", 0.0), ()))),
                      sens.get("delay_periods", 0))
    if not sensors.ideal and sim["control"] != "sampled":
        raise InputError("`[sensors]` noise, bias and delay need `simulation.control = 'sampled'` "
                         "with `control_rate_hz`")
    return Scenario(
        name=str(raw.get("name", Path(source).stem)), description=str(raw.get("description", "")), J=J,
        R0=R0, Omega0=Omega0, reference=reference, disturbance=disturbance, controller=controller,
        integrator=sim["integrator"], dt=positive("simulation.dt", sim["dt"]),
        duration=positive("simulation.duration", sim["duration"]), control=sim["control"],
        control_rate=rate, log_interval=positive("simulation.log_interval", sim["log_interval"]),
        actuator=actuator, sensors=sensors, seed=seed, raw=raw)


def _actuator(sec: dict):
    kind = sec.get("type", "ideal")
    if kind not in ACTUATOR_KEYS:
        raise InputError(f"unknown `actuators.type` {kind!r}" + suggest(kind, ACTUATOR_KEYS))
    check_keys("actuators.", sec, ACTUATOR_KEYS[kind])
    if kind == "ideal":
        return IdealActuator()
    if kind == "saturation":
        if "tau_max" not in sec:
            raise InputError("`actuators.tau_max` [N·m] is required with type = 'saturation'")
        return TorqueSaturation(sec["tau_max"])
    return QuadXMixer(**{k: v for k, v in sec.items() if k != "type"})


def loads(text: str, source: str = "<string>") -> Scenario:
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{source} is not valid TOML: {e}") from None
    return from_dict(raw, source)


def builtin_names() -> list[str]:
    """Names of the scenarios shipped with the package."""
    return _files.builtin_names("so3control.scenarios")


def builtin_text(name: str) -> str:
    return _files.builtin_text("so3control.scenarios", name, "scenario")


def load(path_or_name) -> Scenario:
    """A scenario from a TOML file, or a built-in scenario by name."""
    text, source, _ = _files.read(path_or_name, "so3control.scenarios", "scenario")
    return loads(text, source=source)


def dumps(raw: dict) -> str:
    """Minimal TOML writer for scenario dicts (tables, arrays of tables, numbers, strings, bools)."""
    lines: list[str] = []

    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, (list, tuple, np.ndarray)):
            return "[" + ", ".join(val(x) for x in v) + "]"
        if isinstance(v, (int, np.integer)):
            return str(int(v))
        return repr(float(v))

    def emit(prefix, table):
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict) and not _is_aot(v)}
        if prefix:
            lines.append(f"\n[{prefix}]")
        for k, v in scalars.items():
            lines.append(f"{k} = {val(v)}")
        for k, v in table.items():
            name = f"{prefix}.{k}" if prefix else k
            if isinstance(v, dict):
                emit(name, v)
            elif _is_aot(v):
                for item in v:
                    lines.append(f"\n[[{name}]]")
                    for kk, vv in item.items():
                        lines.append(f"{kk} = {val(vv)}")

    emit("", raw)
    return "\n".join(lines).lstrip() + "\n"


def _is_aot(v) -> bool:
    return isinstance(v, list) and len(v) > 0 and all(isinstance(x, dict) for x in v)
