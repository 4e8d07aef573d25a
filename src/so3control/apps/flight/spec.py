"""The flight file: its keys, their checks, and ``Flight``, the one value a file is read into.

The format is in the package's docstring (``so3control.apps.flight``). Everything after reading takes the
``Flight``: nothing is parsed again.
"""

from __future__ import annotations

import importlib
import importlib.util
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from so3control import _files
from so3control._text import suggest
from so3control.apps import _paramfile
from so3control.apps.flight.parts import dryden_classes, trajectory_class
from so3control.components.controllers import CONTROLLERS
from so3control.components.controllers.base import J_REF
from so3control.exceptions import InputError
from so3control.validate import check_keys, finite_array, positive, shown, spd_matrix, string, table, tables, whole

PACKAGE = "so3control.flights"
LOST_DEG = 90.0  # [deg] an attitude error above this is a lost vehicle, whatever RotorPy's exit status
SE3_LABEL = "se3"
FLIGHT_KEYS = {"name", "description", "vehicle", "trajectory", "wind", "disturbance", "controller", "simulation"}
VEHICLE_KEYS = {"name", "params", "aero"}
VEHICLES = {"crazyflie": "rotorpy.vehicles.crazyflie_params", "hummingbird": "rotorpy.vehicles.hummingbird_params"}
TRAJECTORY_KEYS = {
    "hover": {"position": [0.0, 0.0, 0.0]},
    "step": {"from": [0.0, 0.0, 0.0], "to": [0.5, 0.0, 0.0]},
    "circle": {"center": [0.0, 0.0, 0.0], "radius": [1.0, 1.0, 0.0], "freq_hz": 0.2},
    "lissajous": {"A": 1.0, "B": 1.0, "a": 1.0, "b": 2.0, "delta": 0.0, "x_offset": 0.0, "y_offset": 0.0,
                  "height": 0.0},
}
WIND_KEYS = {
    "none": {},
    "constant": {"velocity": [0.0, 0.0, 0.0]},
    "sinusoid": {"amplitude": [1.0, 1.0, 1.0], "frequency_hz": [1.0, 1.0, 1.0], "phase": [0.0, 0.0, 0.0]},
    "ladder": {"min": [-1.0, -1.0, -1.0], "max": [1.0, 1.0, 1.0], "duration": [1.0, 1.0, 1.0],
               "steps": [5, 5, 5], "random": False},
    "dryden": {"mean": [0.0, 0.0, 0.0], "std": [1.0, 1.0, 1.0], "altitude": 2.0},
    "dryden_lp": {"mean": [0.0, 0.0, 0.0], "std": [1.0, 1.0, 1.0], "altitude": 2.0, "tau": 0.1},
}
CONTROLLER_KEYS = {"label", "type", "preset", "gains", "from", "from_label", "rates", "filter_tau", "lead"}
SIMULATION_DEFAULTS = {"control_rate_hz": 500.0, "duration": 10.0, "startup": 2.0, "seed": 0}
QUAD_PARAM_KEYS = ("mass", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz", "num_rotors", "rotor_pos", "rotor_directions",
                   "rotor_speed_min", "rotor_speed_max", "k_eta", "k_m", "tau_m",
                   "c_Dx", "c_Dy", "c_Dz", "k_d", "k_z", "k_flap")  # the last six: SE3Control reads them
# RotorPy's optional parameters (read with .get) that are numbers ≥ 0 when present
QUAD_PARAM_OPTIONAL = ("k_h", "motor_noise_std", "k_w", "k_v", "kp_att", "kd_att", "ground_friction_beta")
MAX_ROTORS = 64
MAX_MAGNITUDE = 1e100  # no vehicle parameter in SI units comes near; 1e308 overflows the checks themselves
MAX_LADDER_STEPS = 10_000
SEED_MAX = 2**32 - 1  # numpy's global seed (np.random.seed) takes 0 ... 2**32 - 1

@dataclass
class ControllerSpec:
    label: str
    type: str
    preset: str | None = None
    gains: dict = field(default_factory=dict)
    rates: str = "flatness"
    filter_tau: float = 0.005  # [s] the low-pass of rates = "difference"
    lead: bool = True


@dataclass
class Flight:
    """A validated flight file. ``quad_params`` is the RotorPy vehicle dict."""

    name: str
    description: str
    vehicle: str
    quad_params: dict
    aero: bool
    trajectory: dict
    wind: dict
    disturbances: list
    controllers: list[ControllerSpec]
    control_rate_hz: float
    duration: float
    startup: float
    seed: int
    raw: dict
    source: str

    @property
    def J(self) -> np.ndarray:
        q = self.quad_params
        return np.array([[q["Ixx"], q["Ixy"], q["Ixz"]], [q["Ixy"], q["Iyy"], q["Iyz"]],
                         [q["Ixz"], q["Iyz"], q["Izz"]]])

    def controller(self, label: str | None = None) -> ControllerSpec | None:
        """The listed controller of this label (default the first); None for SE3."""
        if label is None:
            return self.controllers[0]
        if label == SE3_LABEL:
            return None
        for c in self.controllers:
            if c.label == label:
                return c
        labels = [SE3_LABEL] + [c.label for c in self.controllers]
        raise InputError(f"no controller {label!r} in flight {self.name!r}" + suggest(label, labels))

    def with_changes(self, vehicle: str | None = None, duration: float | None = None) -> Flight:
        raw = {k: (dict(v) if isinstance(v, dict) else v) for k, v in self.raw.items()}
        if vehicle is not None:
            raw["vehicle"] = {k: v for k, v in raw.get("vehicle", {}).items() if k == "aero"}
            raw["vehicle"]["params" if vehicle.endswith((".py", ".toml")) else "name"] = vehicle
        if duration is not None:  # a shorter flight keeps at least half of it after the start-up
            sim = raw.setdefault("simulation", {})
            sim["duration"] = positive("--duration", duration)
            sim["startup"] = min(self.startup, 0.5 * sim["duration"])
        return from_dict(raw, self.source)


# -- reading -------------------------------------------------------------------------------------


def _vec3(where: str, v) -> np.ndarray:
    a = finite_array(where, v)
    if a.shape == ():
        a = np.full(3, float(a))
    if a.shape != (3,):
        raise InputError(f"`{where}` must be a number or 3 numbers (x, y, z), got {shown(v)}")
    return a


def _quad_params(sec: dict) -> tuple[str, dict]:
    if "params" in sec and "name" in sec:
        raise InputError("`vehicle`: give `name` (crazyflie, hummingbird) or `params` (a file), not both")
    if "params" in sec:
        path = Path(string("vehicle.params", sec["params"])).expanduser()
        if path.suffix not in (".py", ".toml"):
            raise InputError(f"`vehicle.params` must be a .py or .toml file, got {str(path)!r}")
        if not _files.exists(path):
            raise InputError(f"`vehicle.params`: no file {str(path)!r}; give a .py defining `quad_params` or a .toml")
        if path.suffix == ".py":
            qp = _paramfile.read_quad_params(path)
        else:
            try:
                text = _files.read_file(path, "`vehicle.params`", hint="; give a .py or a .toml parameter file")
            except InputError as e:
                raise InputError(f"`vehicle.params`: {e}") from None
            qp = _files.parse_toml(text, f"`vehicle.params` file {str(path)!r}")
        name = path.stem
    else:
        name = string("vehicle.name", sec.get("name", "crazyflie"))
        if name not in VEHICLES:
            raise InputError(f"`vehicle.name` is {name!r}" + suggest(name, VEHICLES)
                             + "; or give `vehicle.params` = a parameter file")
        qp = importlib.import_module(VEHICLES[name]).quad_params
    return name, check_quad_params(qp)


def check_quad_params(qp) -> dict:
    """RotorPy's vehicle parameters ``qp`` checked (every key RotorPy reads: its type, shape and
    range), as a new dict with numbers as floats and vectors as arrays."""
    if not isinstance(qp, dict):
        raise InputError(f"`vehicle`: the parameters must be a table (RotorPy's quad_params), got {type(qp).__name__}")
    qp = dict(qp)
    missing = [k for k in QUAD_PARAM_KEYS if k not in qp]
    if missing:
        raise InputError(f"`vehicle`: the parameters lack {', '.join(missing)} (RotorPy's quad_params keys)")
    n = qp["num_rotors"]
    if isinstance(n, float) and n.is_integer():
        n = int(n)
    qp["num_rotors"] = n = whole("vehicle.num_rotors", n, 1, MAX_ROTORS)
    if not isinstance(qp["rotor_pos"], dict) or len(qp["rotor_pos"]) != n:
        raise InputError("`vehicle.rotor_pos` must be a table of num_rotors positions [m], e.g. r1 = [x, y, z]")
    qp["rotor_pos"] = {k: _vec3(f"vehicle.rotor_pos.{k}", v) for k, v in qp["rotor_pos"].items()}
    dirs = finite_array("vehicle.rotor_directions", qp["rotor_directions"], (n,))
    if not np.all(np.abs(dirs) == 1.0):
        raise InputError(f"`vehicle.rotor_directions` must be num_rotors entries of 1 or -1, "
                         f"got {shown(qp['rotor_directions'])}")
    qp["rotor_directions"] = dirs
    for k in ("mass", "Ixx", "Iyy", "Izz", "k_eta", "k_m", "tau_m", "rotor_speed_max"):
        qp[k] = positive(f"vehicle.{k}", qp[k])
    for k in ("Ixy", "Ixz", "Iyz"):
        qp[k] = float(finite_array(f"vehicle.{k}", qp[k], ()))
    for k in ("rotor_speed_min", "c_Dx", "c_Dy", "c_Dz", "k_d", "k_z", "k_flap") + QUAD_PARAM_OPTIONAL:
        if k in qp:
            qp[k] = float(finite_array(f"vehicle.{k}", qp[k], ()))
            if qp[k] < 0.0:
                raise InputError(f"`vehicle.{k}` must be ≥ 0, got {qp[k]:g}")
    if not qp["rotor_speed_min"] < qp["rotor_speed_max"]:
        raise InputError(f"`vehicle.rotor_speed_min` = {qp['rotor_speed_min']:g} must be below `rotor_speed_max` = "
                         f"{qp['rotor_speed_max']:g} [rad/s]")
    if "rI" in qp:
        qp["rI"] = _vec3("vehicle.rI", qp["rI"])
    for k, v in qp.items():
        if k in QUAD_PARAM_KEYS + QUAD_PARAM_OPTIONAL + ("rI",) and np.max(np.abs(
                np.concatenate([np.ravel(x) for x in v.values()]) if isinstance(v, dict) else v)) > MAX_MAGNITUDE:
            raise InputError(f"`vehicle.{k}` = {shown(v)} is beyond {MAX_MAGNITUDE:g} in size, outside any vehicle "
                             "in SI units; check the value and its unit")
    J = np.array([[qp["Ixx"], qp["Ixy"], qp["Ixz"]], [qp["Ixy"], qp["Iyy"], qp["Iyz"]],
                  [qp["Ixz"], qp["Iyz"], qp["Izz"]]])
    spd_matrix("vehicle inertia [[Ixx, Ixy, Ixz], ...]", J)
    return qp

def _trajectory(sec: dict) -> dict:
    kind = sec.get("type", "hover")
    if not isinstance(kind, str):
        raise InputError(f"`trajectory.type` must be a name or 'module:Class', got {kind!r}")
    if ":" in kind:
        check_keys("trajectory.", sec, {"type", "params", "start"})
        obj = trajectory_class(kind)
        cls = obj.__name__
        params = sec.get("params", {})
        if not isinstance(params, dict):
            raise InputError(f"`trajectory.params` must be a table of {cls}'s keyword arguments, got {params!r}")
        return {"type": kind, "class": obj, "params": dict(params)}
    if kind not in TRAJECTORY_KEYS:
        raise InputError(f"`trajectory.type` is {kind!r}" + suggest(kind, TRAJECTORY_KEYS)
                         + " (or 'module:Class' for any RotorPy trajectory)")
    check_keys("trajectory.", sec, {"type", "yaw"} | set(TRAJECTORY_KEYS[kind]))
    out = {"type": kind, "yaw": sec.get("yaw", "zero")}
    if out["yaw"] not in ("zero", "forward"):
        raise InputError(f"`trajectory.yaw` is {out['yaw']!r}; choose 'zero' or 'forward' (RotorPy's ForwardYaw)")
    for k, default in TRAJECTORY_KEYS[kind].items():
        v = sec.get(k, default)
        if isinstance(default, list) or k in ("radius", "freq_hz"):
            out[k] = _vec3(f"trajectory.{k}", v)
        else:
            out[k] = float(finite_array(f"trajectory.{k}", v, ()))
    return out

def _wind(sec: dict, aero: bool) -> dict:
    kind = string("wind.type", sec.get("type", "none"))
    if kind not in WIND_KEYS:
        raise InputError(f"`wind.type` is {kind!r}" + suggest(kind, WIND_KEYS))
    check_keys("wind.", sec, {"type"} | set(WIND_KEYS[kind]))
    out = {"type": kind}
    for k, default in WIND_KEYS[kind].items():
        v = sec.get(k, default)
        if isinstance(default, bool):
            if not isinstance(v, bool):
                raise InputError(f"`wind.{k}` must be true or false, got {v!r}")
            out[k] = v
        elif isinstance(default, list):
            out[k] = _vec3(f"wind.{k}", v)
        else:
            out[k] = positive(f"wind.{k}", v)
    if kind == "ladder":
        steps = out["steps"]
        if not (np.all(steps == np.round(steps)) and np.all(steps >= 1) and np.all(steps <= MAX_LADDER_STEPS)):
            raise InputError(f"`wind.steps` must be whole numbers in [1, {MAX_LADDER_STEPS}] (per axis), "
                             f"got {sec['steps']!r}")
        if not np.all(out["duration"] > 0):
            raise InputError(f"`wind.duration` must be positive [s] (per axis), got {sec.get('duration')!r}")
        if not np.all(out["min"] <= out["max"]):
            raise InputError("`wind.min` must be ≤ `wind.max` on every axis")
    for k in ("std",):
        if k in out and not np.all(out[k] >= 0):
            raise InputError(f"`wind.{k}` must be ≥ 0 on every axis, got {sec.get(k)!r}")
    if kind.startswith("dryden"):
        dryden_classes()  # fail at load time, not mid-flight
    if kind != "none" and not aero:
        raise InputError("`wind` acts on RotorPy's vehicle only through the aerodynamics; set `vehicle.aero = true` "
                         "or `wind.type = \"none\"`")
    return out

def _disturbances(items, J) -> list:
    from so3control.loop import scenario as sc

    items = tables("disturbance", items, '[[disturbance]] type = "constant", value = [0.5, 0, 0]')
    alpha = float(np.trace(J) / np.trace(J_REF))
    out = []
    for i, sec in enumerate(items):
        sec = dict(sec)
        string(f"disturbance[{i}].type", sec.get("type"))  # as the scenario files' type check does
        if "seed" in sec:
            whole(f"disturbance[{i}].seed", sec["seed"], 0)
        scale = sec.pop("scale", None)
        if scale not in (None, "inertia"):
            raise InputError(f"`disturbance[{i}].scale` is {scale!r}; the only choice is \"inertia\" "
                             "(values for the paper's body, times tr J / tr J_REF)")
        try:
            (term,) = sc.parse_disturbances([sec])  # the scenario files' disturbance terms, one parser
        except InputError as e:
            raise InputError(str(e).replace("disturbance[0]", f"disturbance[{i}]")) from None
        out.append((term, alpha if scale else 1.0))
    return out


def _controller_source(i: int, c: dict) -> dict:
    """The law of ``controller[i]``: its own ``type``/``preset``/``gains``, or ``from`` a file's
    ``[controller]`` (a scenario, a tune's ``best.toml`` or its folder, a suite; ``from_label`` picks
    one of several), whose gains this table's ``gains`` may override."""
    if "from" not in c:
        if "type" not in c:
            raise InputError(f"`controller[{i}]` needs `type` (a built-in name, 'module:Class' or 'file.py:Class') "
                             "or `from` (a scenario or a tune's best.toml)" + suggest("", CONTROLLERS))
        if "from_label" in c:
            raise InputError(f"`controller[{i}].from_label` picks a controller of a `from` file; give `from` too")
        return {"type": c["type"], "preset": c.get("preset"), "gains": c.get("gains", {})}
    for k in ("type", "preset"):
        if k in c:
            raise InputError(f"`controller[{i}]`: give `{k}` or `from` (the file's own type and preset), not both")
    from so3control.components.controller_file import controller_table

    where = string(f"controller[{i}].from", c["from"])
    label = string(f"controller[{i}].from_label", c.get("from_label"), optional=True)
    try:
        t = controller_table(where, label)
    except InputError as e:
        raise InputError(f"`controller[{i}].from`: {e}") from None
    gains = table(f"controller[{i}].gains", c.get("gains", {}), "gains = { k_o = 8.0 }")
    return {"type": t["type"], "preset": t["preset"], "gains": {**t["gains"], **gains}}


def _controllers(items) -> list[ControllerSpec]:
    items = tables("controller", items, '[[controller]] type = "continuous_smc", preset = "levant"')
    if not items:
        raise InputError("a flight needs at least one [[controller]] (type = \"continuous_smc\", preset = \"levant\")")
    from so3control.apps.rotorpy import RATES
    from so3control.components.controllers import controller_class

    specs = []
    for i, c in enumerate(items):
        check_keys(f"controller[{i}].", c, CONTROLLER_KEYS)
        law = _controller_source(i, c)
        kind = string(f"controller[{i}].type", law["type"])
        try:
            cls = controller_class(kind)  # a built-in name, or a user's 'module:Class' / 'file.py:Class'
        except InputError as e:
            msg, here = str(e), f"`controller[{i}].type`"
            raise InputError(msg.replace("`controller.type`", here, 1) if "`controller.type`" in msg
                             else f"{here}: {msg}") from None
        rates = string(f"controller[{i}].rates", c.get("rates", "flatness"))
        if rates not in RATES:
            raise InputError(f"`controller[{i}].rates` is {rates!r}" + suggest(rates, RATES))
        preset = string(f"controller[{i}].preset", law["preset"], optional=True)
        gains = table(f"controller[{i}].gains", law["gains"], "gains = { k_o = 8.0 }")
        label = string(f"controller[{i}].label", c.get("label"), optional=True) or "/".join(
            x for x in (kind.rpartition(":")[2], preset) if x)
        tau = float(finite_array(f"controller[{i}].filter_tau", c.get("filter_tau", 0.005), ()))
        if tau < 0:
            raise InputError(f"`controller[{i}].filter_tau` must be ≥ 0 [s], got {tau:g}")
        lead = c.get("lead", True)
        if not isinstance(lead, bool):
            raise InputError(f"`controller[{i}].lead` must be true or false, got {lead!r}")
        spec = ControllerSpec(label, kind, preset, dict(gains), rates, tau, lead)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                cls(J_REF, spec.preset, **spec.gains)  # validate preset and gains now
            except InputError as e:
                raise InputError(f"`controller[{i}]` ({label}): {e}") from None
        specs.append(spec)
    labels = [s.label for s in specs] + [SE3_LABEL]
    if len(set(labels)) != len(labels):
        raise InputError(f"controller labels must be unique and not {SE3_LABEL!r}, got {labels[:-1]}; set `label`")
    return specs


def from_dict(raw: dict, source: str = "<dict>") -> Flight:
    """Validate a parsed flight file and build its parts."""
    if importlib.util.find_spec("rotorpy") is None:
        raise InputError("flights need RotorPy: pip install 'so3control[rotorpy]' (or pip install rotorpy)")
    check_keys("", raw, FLIGHT_KEYS)
    veh = table("vehicle", raw.get("vehicle", {}), 'vehicle = { name = "crazyflie" }')
    check_keys("vehicle.", veh, VEHICLE_KEYS)
    aero = veh.get("aero", False)
    if not isinstance(aero, bool):
        raise InputError(f"`vehicle.aero` must be true or false, got {aero!r}")
    vname, qp = _quad_params(veh)
    sim = table("simulation", raw.get("simulation", {}))
    check_keys("simulation.", sim, set(SIMULATION_DEFAULTS))
    s = {**SIMULATION_DEFAULTS, **sim}
    rate = positive("simulation.control_rate_hz", s["control_rate_hz"])
    duration = positive("simulation.duration", s["duration"])
    startup = float(finite_array("simulation.startup", s["startup"], ()))
    if not 0.0 <= startup < duration:
        raise InputError(f"`simulation.startup` must lie in [0, duration = {duration:g}) s, got {startup:g}")
    seed = whole("simulation.seed", s["seed"], 0, SEED_MAX)  # numpy's global seed; more fails mid-flight
    name = string("name", raw.get("name", Path(source).stem))
    description = string("description", raw.get("description", ""))
    traj = table("trajectory", raw.get("trajectory", {}), 'trajectory = { type = "circle", radius = 1.0 }')
    wind = table("wind", raw.get("wind", {}), 'wind = { type = "none" }')
    flight = Flight(
        name=name, description=description, vehicle=vname,
        quad_params=qp, aero=aero, trajectory=_trajectory(traj),
        wind=_wind(wind, aero), disturbances=[], controllers=_controllers(raw.get("controller", [])),
        control_rate_hz=rate, duration=duration, startup=startup, seed=seed, raw=raw, source=source)
    flight.disturbances = _disturbances(raw.get("disturbance", []), flight.J)
    return flight


def builtin_names() -> list[str]:
    return _files.builtin_names(PACKAGE)


def builtin_text(name: str) -> str:
    return _files.builtin_text(PACKAGE, name, "flight")


def loads(text: str, source: str = "<string>", folder: Path | None = None) -> Flight:
    """A flight from TOML text; ``folder``, the folder of the file it was read from (its ``.py`` files
    are resolved against it and must lie in its tree, ``_files.parse_toml``)."""
    raw = _files.parse_toml(text, source, folder)
    return from_dict(raw, source)


def load(path_or_name) -> Flight:
    """A flight from a TOML file, or a built-in flight by name (``builtin_names()``)."""
    text, source, folder = _files.read(path_or_name, PACKAGE, "flight")
    return loads(text, source, folder)

