"""Scenario files: one TOML file describes one run.

Sections and keys (SI units; angles in degrees only where the key says ``_deg``)::

    name, description
    [plant]       J = 3x3 [kg·m²] or its 3 diagonal entries
    [initial]     one of R = 3x3 | quat_wxyz = [w, x, y, z] | euler_zyx_deg = [yaw, pitch, roll];
                  Omega = [rad/s] (body); project = false (true: use the nearest rotation to R)
    [reference]   type = "constant": one of R | quat_wxyz | euler_zyx_deg, project = false
                  type = "euler_zyx": offset_deg, rate_deg_s (yaw, pitch, roll), and
                  [[reference.terms]] axis = "yaw"|"pitch"|"roll", amplitude_deg, frequency_hz, phase_deg
    [[disturbance]] type = "constant": value [N·m] (number or 3), onset [s]
                  (in [[disturbance]], [reference] and [actuators], type = "module:Class" or
                  "file.py:Class" names a user's component: a subclass of the slot's base class,
                  the table's other keys its constructor's arguments; ``_component``)
                  type = "sinusoid": amplitude [N·m], frequency_hz > 0, phase_deg (numbers or 3), onset [s]
                  type = "ramp": slope [N·m/s], onset [s], duration [s] (then held)
                  type = "impulse": impulse [N·m·s], onset [s], width [s]
                  type = "gust": std [N·m], cutoff_hz > 0, onset [s], seed (band-limited random)
                  (the magnitude of each type, value | amplitude and frequency_hz | slope | impulse |
                  std, is required)
    [controller]  type = a name in ``CONTROLLERS``, preset, J (the controller's model; default the
                  plant's) or J_scale (number or 3: the controller's J = J_scale · plant J, e.g. 0.7
                  for −30 % mismatch), [controller.gains] any gain of that controller;
                  implementation = "python" (default) | "c": the law exported to C (``export``),
                  compiled and run in the loop at the control rate (needs control = "sampled"),
                  precision = "double" (default) | "float" (the C law's real type)
    [sensors]     gyro_noise_std [rad/s], gyro_bias [rad/s], gyro_bias_walk [rad/s/√s],
                  attitude_noise_std_deg, delay_periods, seed (sampled control only); or
                  type = "file.py:Class", a sensor model of your own (``sensors.Sensors``)
    [actuators]   type = "ideal" | "saturation" (tau_max [N·m]) | "quad_x" (arm_length [m],
                  thrust_coefficient, drag_coefficient, thrust_min, thrust_max [N],
                  motor_time_constant [s], collective_thrust [N], rotor_inertia [kg·m²]: the
                  yaw reaction of the rotors' speed change, default 0)
    [proof]       tol_d [N·m], tol_s, tol_x1 [N·m·s], psi_floor: tolerances of the monitor of Theorem 1
                  (``monitor.Tolerances``; each by default a multiple of L·dt², ``monitor.default_tolerances``)
    [[metric]]    in-loop metrics, every step: type = "time_above" (threshold_deg), or your own
                  "file.py:Class" (``metrics.LoopMetric``); their results join the run's metrics
    [simulation]  integrator = "rk4"|"euler"|"heun" or your own "file.py:Class" (``integrators``),
                  dt [s], duration [s], control = "continuous"|"sampled",
                  control_rate_hz > 0 (sampled), log_interval [s] (default: the shortest whole
                  number of dt ≥ 1 ms); checked by ``settings.Settings.check``

Numbers are numbers: a string ("1e-4") or a boolean where a number is due is an error, as are
unknown keys (the message names the closest valid key). A run larger than the budget of
``settings.check_budget`` (steps, memory) is refused when the file is read.

A ``Scenario`` is one immutable value whose source of truth is its spec, the normalized
TOML-shaped dict (``to_dict()``; ``raw`` is the same, kept for older callers): numpy arrays become
lists, a single ``[disturbance]`` table becomes a list, ``name`` is filled in from the file name,
and ``None`` means "key absent". The objects a run needs (``controller``, ``reference``,
``disturbance``, ``actuator``, ``sensors``, ``settings``, ``J``, ``R0``, ``Omega0``) are derived from the
spec once, when the scenario is built. ``with_overrides({"controller.gains.k_a": 3.0})`` is a new
scenario with dotted keys changed (list items by index, ``"disturbance.0.onset"``), validated again;
``to_toml()`` writes the spec, and ``loads(s.to_toml()) == s``. Built in Python::

    s = Scenario.from_dict({"plant": {"J": [0.1, 0.1, 0.15]},
                            "reference": {"euler_zyx_deg": [30.0, 0.0, 0.0]},
                            "controller": {"type": "geometric_pd"},
                            "simulation": {"dt": 1e-3, "duration": 5.0}}, source="mine")
    s.with_overrides({"simulation.duration": 2.0}).to_toml()
"""

from __future__ import annotations

import copy
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from so3control import _files
from so3control._text import toml
from so3control.components import disturbances as dist
from so3control.components._component import build as build_component
from so3control.components._component import builtin as builtin_component
from so3control.components._component import builtin_types, is_user_type
from so3control.components.actuators import Actuator
from so3control.components.controllers import Controller, controller_class
from so3control.components.controllers.base import J_REF
from so3control.components.monitor import Tolerances
from so3control.components.references import EulerZYXProfile, Reference, attitude_from_table
from so3control.components.sensors import Sensors
from so3control.exceptions import InputError
from so3control.loop.settings import Settings
from so3control.loop.simulator import run_budget, simulate
from so3control.validate import check_keys, finite_array, spd_matrix, suggest

TOP_KEYS = {"name", "description", "plant", "initial", "reference", "disturbance", "controller", "simulation",
            "sensors", "actuators", "proof", "metric"}
SECTION_KEYS = {
    "plant": {"J"},
    "initial": {"R", "quat_wxyz", "euler_zyx_deg", "Omega", "project"},
    "simulation": {"integrator", "dt", "duration", "control", "control_rate_hz", "log_interval"},
    "controller": {"type", "preset", "J", "J_scale", "gains", "implementation", "precision"},
    "proof": {"tol_d", "tol_s", "tol_x1", "psi_floor"},
    "sensors": {"type", "gyro_noise_std", "gyro_bias", "gyro_bias_walk", "attitude_noise_std_deg", "delay_periods",
                "seed"},
}
# each built-in component owns its table (``TYPE``, ``KEYS``, ``from_table``; ``_component.builtin_types``):
# these are views of theirs, by type
ACTUATOR_KEYS = {k: set(c.KEYS) for k, c in builtin_types(Actuator).items()}
REFERENCE_KEYS = {k: set(c.KEYS) for k, c in builtin_types(Reference).items()}
TERM_KEYS = set(EulerZYXProfile.TERM_KEYS)
DISTURBANCE_KEYS = {k: set(c.KEYS) for k, c in builtin_types(dist.Disturbance).items()}
SIMULATION_DEFAULTS = dict(integrator="rk4", dt=1e-4, duration=20.0, control="continuous",
                           control_rate_hz=None, log_interval=1e-3)
# how the settings' arguments are spelled in a scenario file, for the messages
SETTING_NAMES = {"dt": "simulation.dt", "duration": "simulation.duration", "method": "simulation.integrator",
                 "control": "simulation.control", "control_rate": "simulation.control_rate_hz",
                 "log_interval": "simulation.log_interval"}

# value types by key (anything else is a number or an array of numbers)
STRING_KEYS = {"name", "description", "type", "preset", "axis", "integrator", "control", "implementation", "precision"}
BOOL_KEYS = {"project"}
WHOLE_KEYS = {"seed", "delay_periods"}
TABLE_KEYS = {"plant", "initial", "reference", "controller", "simulation", "sensors", "actuators", "gains", "proof"}
TABLE_ARRAY_KEYS = {"disturbance", "terms", "metric"}
# tables whose type may be a user's 'module:Class'
USER_SLOTS = {"disturbance", "reference", "actuators", "sensors", "metric"}


@dataclass(frozen=True)
class _Parts:
    """What a scenario's spec builds: the run's objects, validated."""

    J: np.ndarray
    R0: np.ndarray
    Omega0: np.ndarray
    reference: object
    disturbance: tuple
    controller: Controller
    settings: Settings
    actuator: object
    sensors: Sensors
    seed: int
    proof: Tolerances
    metrics: tuple = ()


class Scenario:
    """A validated run description, immutable; ``run()`` simulates it.

    Build it with ``Scenario.from_dict(spec)``, ``Scenario.loads(text)`` or ``Scenario.load(path or
    name)`` (or ``Scenario(spec)``); change it with ``with_overrides``. Two scenarios are equal when
    their specs are."""

    def __init__(self, spec: Mapping, source: str = "<dict>"):
        spec = _normalize(spec, source)
        object.__setattr__(self, "_spec", spec)
        object.__setattr__(self, "_parts", _build(spec))

    @classmethod
    def _checked(cls, spec: dict, parts: _Parts) -> Scenario:
        """A scenario of an already normalized ``spec`` and the parts built from it (no check again)."""
        self = object.__new__(cls)
        object.__setattr__(self, "_spec", spec)
        object.__setattr__(self, "_parts", parts)
        return self

    def __setattr__(self, name, value):
        raise AttributeError(f"a Scenario is immutable: use with_overrides({{{name!r}: ...}}) for a changed copy")

    def __delattr__(self, name):
        raise AttributeError("a Scenario is immutable")

    # -- construction -----------------------------------------------------------------------

    @classmethod
    def from_dict(cls, spec: Mapping, source: str = "<dict>") -> Scenario:
        """Validate a scenario spec (as parsed from TOML, numpy arrays allowed) and build its objects."""
        return cls(spec, source)

    @classmethod
    def loads(cls, text: str, source: str = "<string>") -> Scenario:
        return loads(text, source)

    @classmethod
    def load(cls, path_or_name) -> Scenario:
        return load(path_or_name)

    # -- the spec ---------------------------------------------------------------------------

    def to_dict(self) -> dict:
        """The spec: the normalized TOML-shaped dict (a copy; changing it changes nothing here)."""
        return copy.deepcopy(self._spec)

    @property
    def raw(self) -> dict:
        """The spec, as ``to_dict()`` (read-only: a copy)."""
        return self.to_dict()

    def to_toml(self) -> str:
        """The spec as TOML; ``loads(s.to_toml()) == s``."""
        return toml(self._spec)

    def with_overrides(self, changes: Mapping) -> Scenario:
        """A new scenario with dotted keys replaced, e.g. {"controller.preset": "paper"}; list items by
        index ("disturbance.0.onset"); a value of None removes the key."""
        spec = dict(self._spec)  # the sections no key touches are shared, never changed in place
        changed = set()
        for key in changes:
            section = str(key).split(".", 1)[0]
            if section not in changed and section in spec:
                spec[section] = copy.deepcopy(spec[section])
            changed.add(section)
        for key, value in changes.items():
            _set_dotted(spec, str(key), value)
        spec = _normalize(spec, f"{self.name} (with overrides)", only=changed)
        return Scenario._checked(spec, _build(spec, self._parts, changed))

    def __eq__(self, other):
        if not isinstance(other, Scenario):
            return NotImplemented
        return self._spec == other._spec

    def __hash__(self):
        return hash(json.dumps(self._spec, sort_keys=True, default=str))

    def __repr__(self):
        c = self.controller
        return (f"<Scenario {self.name!r}: {c.name} ({c.preset}), {self.duration:g} s at dt = {self.dt:g} s, "
                f"{self.integrator}, {self.control}>")

    # -- derived ----------------------------------------------------------------------------

    @property
    def name(self) -> str:
        return self._spec["name"]

    @property
    def description(self) -> str:
        return self._spec.get("description", "")

    @property
    def J(self) -> np.ndarray:
        """Plant inertia (3, 3) [kg·m²] (a copy)."""
        return self._parts.J.copy()

    @property
    def R0(self) -> np.ndarray:
        """Initial attitude (3, 3), body to inertial (a copy)."""
        return self._parts.R0.copy()

    @property
    def Omega0(self) -> np.ndarray:
        """Initial body rate (3,) [rad/s] (a copy)."""
        return self._parts.Omega0.copy()

    @property
    def reference(self):
        return self._parts.reference

    @property
    def disturbance(self) -> tuple:
        """The disturbance terms (a tuple of ``disturbances.Term``)."""
        return self._parts.disturbance

    @property
    def controller(self) -> Controller:
        return self._parts.controller

    @property
    def actuator(self):
        return self._parts.actuator

    @property
    def sensors(self) -> Sensors:
        return self._parts.sensors

    @property
    def seed(self) -> int:
        """Seed of the sensor noise."""
        return self._parts.seed

    @property
    def proof(self) -> Tolerances:
        """The tolerances of the monitor of Theorem 1 (``[proof]``; None entries: the defaults)."""
        return self._parts.proof

    @property
    def settings(self) -> Settings:
        return self._parts.settings

    @property
    def integrator(self) -> str:
        return self.settings.method

    @property
    def dt(self) -> float:
        return self.settings.dt

    @property
    def duration(self) -> float:
        return self.settings.duration

    @property
    def control(self) -> str:
        return self.settings.control

    @property
    def control_rate(self) -> float | None:
        return self.settings.control_rate

    @property
    def log_interval(self) -> float:
        return self.settings.log_interval

    @property
    def metrics(self) -> tuple:
        """The run's own in-loop metrics (``[[metric]]``: ``metrics.LoopMetric``)."""
        return self._parts.metrics

    @property
    def metric_names(self) -> tuple[str, ...]:
        """The keys its own in-loop metrics add to ``loop_metrics``."""
        return tuple(n for m in self._parts.metrics for n in m.names())

    @property
    def disturbance_onset(self) -> float | None:
        """Earliest onset of the disturbance terms (None without disturbance)."""
        return min((t.onset for t in self.disturbance), default=None)

    # -- running ----------------------------------------------------------------------------

    def run(self, **overrides):
        """Simulate; keyword overrides (dt, duration, log_interval, R0, J, ...) go to ``simulate``.

        Overridden settings are checked (``Settings.check``) and the run's budget
        (``check_budget``) before anything runs."""
        settings = self.settings
        changed = {k: overrides[k] for k in settings.as_dict() if k in overrides}
        if changed:
            settings = Settings.check(**{**settings.as_dict(), **changed})
            run_budget(settings, self.sensors, self.disturbance, self.actuator)
        kw = dict(J=self._parts.J, R0=self._parts.R0, Omega0=self._parts.Omega0, settings=settings,
                  actuator=self.actuator, sensors=self.sensors, seed=self.seed, proof=self.proof,
                  metrics=self._parts.metrics)
        kw.update({k: v for k, v in overrides.items() if k not in changed})  # changed settings: in ``settings``
        return simulate(self.controller, self.reference, list(self.disturbance), **kw)


# -- the spec ---------------------------------------------------------------------------------


def _plain(value, where: str):
    """``value`` as plain TOML-shaped Python: dicts, lists, str, bool, int, float (no numpy, no
    tuples); None entries of a table are dropped (key absent)."""
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise InputError(f"`{where}` has a key {k!r} that is not a string")
            if v is not None:
                out[k] = _plain(v, f"{where}.{k}" if where else k)
        return out
    if isinstance(value, np.ndarray):
        return _plain(value.tolist(), where)
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    if value is None or isinstance(value, (str, bool, int, float)):
        return value
    raise InputError(f"`{where}` = {value!r} ({type(value).__name__}) cannot be written in a scenario file; "
                     "give numbers, strings, booleans, lists or tables")


def _describe(v) -> str:
    if isinstance(v, dict):
        return f"a table {v!r}"
    if isinstance(v, list):
        return f"a list {v!r}"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, str):
        return f"the string {v!r}"
    return repr(v)


def _check_types(node, where: str, key: str | None) -> None:
    """Every value of the spec has the type its key calls for (see STRING_KEYS etc.)."""
    if key in STRING_KEYS:
        if not isinstance(node, str):
            raise InputError(f"`{where}` must be a string, got {_describe(node)}; write it in quotes, "
                             f'e.g. {key} = "..."')
        return
    if key in BOOL_KEYS:
        if not isinstance(node, bool):
            raise InputError(f"`{where}` must be true or false, got {_describe(node)}")
        return
    if key in WHOLE_KEYS:
        if isinstance(node, bool) or not isinstance(node, int):
            raise InputError(f"`{where}` must be a whole number ≥ 0, got {_describe(node)}")
        return
    if key is None or key in TABLE_KEYS:
        if not isinstance(node, dict):
            raise InputError(f"`{where}` must be a table ([{where}]), got {_describe(node)}")
        if key in USER_SLOTS and is_user_type(node.get("type")):
            return  # a user's component owns its keys (``_component``)
        for k, v in node.items():
            _check_types(v, f"{where}.{k}" if where else k, k)
        return
    if key in TABLE_ARRAY_KEYS:
        if not isinstance(node, list) or not all(isinstance(x, dict) for x in node):
            raise InputError(f"`{where}` must be tables ([[{where}]]), got {_describe(node)}")
        for i, item in enumerate(node):
            if key in USER_SLOTS and is_user_type(item.get("type")):
                continue
            for k, v in item.items():
                _check_types(v, f"{where}[{i}].{k}", k)
        return
    _check_number(node, where)


def _check_number(node, where: str) -> None:
    if isinstance(node, list):
        for x in node:
            _check_number(x, where)
    elif isinstance(node, bool):
        raise InputError(f"`{where}` must be a number, got {str(node).lower()}; give a number "
                         "(true/false are not numbers)")
    elif isinstance(node, str):
        raise InputError(f"`{where}` must be a number, got the string {node!r}; write the number without quotes")
    elif not isinstance(node, (int, float)):
        raise InputError(f"`{where}` must be a number or an array of numbers, got {_describe(node)}")


def _normalize(raw, source: str, only=None) -> dict:
    """The spec of ``raw``: plain types checked, a single disturbance table as a list, the name.
    With ``only`` (top-level keys), the other sections are taken as already normalized."""
    if not isinstance(raw, Mapping):
        raise InputError(f"{source}: a scenario must be a table of sections, got {type(raw).__name__}")
    if only is None:
        spec = _plain(raw, "")
    else:
        spec = dict(raw)
        for k in only:
            if k in spec:
                v = _plain({k: spec[k]}, "")
                if k in v:
                    spec[k] = v[k]
                else:
                    del spec[k]  # a value of None removes the key
    if isinstance(spec.get("disturbance"), dict):
        spec["disturbance"] = [spec["disturbance"]]
    spec.setdefault("name", Path(source).stem)
    check_keys("", spec, TOP_KEYS)  # unknown keys first: their message names the closest valid key
    for sec, allowed in SECTION_KEYS.items():
        if isinstance(spec.get(sec), dict) and (only is None or sec in only) and not _users(spec[sec], sec):
            check_keys(f"{sec}.", spec[sec], allowed)
    if only is None:
        _check_types(spec, "", None)
    else:
        for k in only:
            if k in spec:
                _check_types({k: spec[k]}, "", None)
    return spec


def _set_dotted(spec: dict, key: str, value) -> None:
    node = spec
    parts = key.split(".")
    for i, p in enumerate(parts[:-1]):
        if isinstance(node, list):
            node = node[_index(node, p, ".".join(parts[: i + 1]))]
        elif isinstance(node, dict):
            node = node.setdefault(p, {})
        else:
            raise InputError(f"`{key}`: `{'.'.join(parts[:i])}` is a value, not a table")
    last = parts[-1]
    if isinstance(node, list):
        j = _index(node, last, key)
        if value is None:
            del node[j]
        else:
            node[j] = value
    elif isinstance(node, dict):
        if value is None:
            node.pop(last, None)
        else:
            node[last] = value
    else:
        raise InputError(f"`{key}`: `{'.'.join(parts[:-1])}` is a value, not a table")


def _index(items: list, part: str, where: str) -> int:
    if not part.isdigit() or int(part) >= len(items):
        raise InputError(f"`{where}`: there are {len(items)} item(s) here; index them from 0, "
                         f"e.g. `{where.rsplit('.', 1)[0]}.0`")
    return int(part)


# -- building ---------------------------------------------------------------------------------


def _table(raw: dict, key: str) -> dict:
    v = raw.get(key, {})
    if not isinstance(v, dict):
        raise InputError(f"`{key}` must be a table ([{key}]), got {type(v).__name__}")
    return v


_attitude = attitude_from_table  # initial.R / quat_wxyz / euler_zyx_deg, as a reference's


def _reference(sec: dict):
    kind = sec.get("type", "constant")
    if is_user_type(kind):
        return build_component(kind, sec, Reference, "reference")
    return builtin_component(None, sec, Reference, "reference", "constant")


def parse_disturbances(items) -> tuple:
    """The `[[disturbance]]` tables of a spec as built-in terms (also used by flight files)."""
    out = []
    for i, sec in enumerate(items):
        where = f"disturbance[{i}]"
        kind = sec.get("type")
        if is_user_type(kind):
            out.append(build_component(kind, sec, dist.Disturbance, where))
            continue
        if kind is None:
            raise InputError(f"`{where}.type` is required: one of {', '.join(DISTURBANCE_KEYS)} "
                             "(or a class of your own, 'module:Class' / 'file.py:Class')")
        out.append(builtin_component(kind, sec, dist.Disturbance, where, "constant"))
    return tuple(out)


def from_dict(raw: Mapping, source: str = "<dict>") -> Scenario:
    """Validate a parsed scenario (as from TOML) and build its objects."""
    return Scenario(raw, source)


# which sections of a spec decide each part (``with_overrides`` rebuilds only what a change touches)
_DEPENDS = {
    "J": {"plant"},
    "initial": {"initial"},
    "reference": {"reference"},
    "disturbance": {"disturbance"},
    "settings": {"simulation"},
    "controller": {"controller", "plant", "simulation"},
    "actuator": {"actuators"},
    "sensors": {"sensors", "simulation"},
    "budget": {"simulation", "sensors", "disturbance", "actuators"},
    "proof": {"proof"},
    "metrics": {"metric"},
}


def _build(raw: dict, old: _Parts | None = None, changed=None) -> _Parts:
    """The run's objects from a normalized spec, every value validated. With ``old`` (the parts of
    the same spec before a change of the top-level sections ``changed``), what no change touches is
    taken from ``old``: each value is checked once, where it is built."""
    def todo(part: str) -> bool:
        return old is None or bool(_DEPENDS[part] & changed)

    check_keys("", raw, TOP_KEYS)
    for sec, allowed in SECTION_KEYS.items():
        if (old is None or sec in changed) and not _users(_table(raw, sec), sec):
            check_keys(f"{sec}.", _table(raw, sec), allowed)
    if todo("J"):
        plant = _table(raw, "plant")
        if "J" not in plant:
            raise InputError("`plant.J` is required: the inertia [kg·m²], 3x3 or its 3 diagonal entries")
        J = spd_matrix("plant.J", plant["J"])
    else:
        J = old.J
    if todo("initial"):
        init = _table(raw, "initial")
        R0 = _attitude("initial", init, default_identity=True)
        Omega0 = finite_array("initial.Omega", init.get("Omega", [0.0, 0.0, 0.0]), (3,))
    else:
        R0, Omega0 = old.R0, old.Omega0
    reference = _reference(_table(raw, "reference")) if todo("reference") else old.reference
    disturbance = parse_disturbances(raw.get("disturbance", [])) if todo("disturbance") else old.disturbance
    csec = _table(raw, "controller")
    if todo("settings"):
        sim = {**SIMULATION_DEFAULTS, **_table(raw, "simulation")}
        if "log_interval" not in _table(raw, "simulation"):
            sim["log_interval"] = None  # the default: the shortest whole number of dt ≥ 1 ms, at most the run
        settings = Settings.check(sim["dt"], sim["duration"], sim["integrator"], sim["control"],
                                  sim["control_rate_hz"], sim["log_interval"], names=SETTING_NAMES)
    else:
        settings = old.settings
    controller = _implementation(csec, _controller(csec, J), settings) if todo("controller") else old.controller
    actuator = _actuator(_table(raw, "actuators")) if todo("actuator") else old.actuator
    if todo("sensors"):
        sens = _table(raw, "sensors")
        seed = sens.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise InputError(f"`sensors.seed` must be a whole number ≥ 0, got {seed!r}")
        if _users(sens, "sensors"):  # a user's sensor model: a Sensors subclass owning its keys
            sensors = build_component(sens["type"], {k: v for k, v in sens.items() if k != "seed"}, Sensors,
                                      "sensors")
        else:
            sensors = Sensors(sens.get("gyro_noise_std", 0.0), sens.get("gyro_bias", 0.0),
                              sens.get("gyro_bias_walk", 0.0),
                              np.radians(float(finite_array("sensors.attitude_noise_std_deg",
                                                            sens.get("attitude_noise_std_deg", 0.0), ()))),
                              sens.get("delay_periods", 0))
        if not sensors.ideal and not settings.sampled:
            raise InputError("`[sensors]` noise, bias and delay need `simulation.control = 'sampled'` "
                             "with `control_rate_hz`")
    else:
        sensors, seed = old.sensors, old.seed
    if todo("budget"):
        run_budget(settings, sensors, disturbance, actuator)
    if todo("proof"):
        proof = Tolerances(**{k: float(finite_array(f"proof.{k}", v, ())) for k, v in _table(raw, "proof").items()})
    else:
        proof = old.proof
    metrics = _metrics(raw.get("metric", [])) if todo("metrics") else old.metrics
    return _Parts(J=J, R0=R0, Omega0=Omega0, reference=reference, disturbance=disturbance, controller=controller,
                  settings=settings, actuator=actuator, sensors=sensors, seed=seed, proof=proof, metrics=metrics)


def _metrics(items) -> tuple:
    """The ``[[metric]]`` tables: in-loop metrics (``metrics.LoopMetric``), built-in by ``type`` or a
    user's 'file.py:Class', checked as a run checks them (names new and distinct)."""
    from so3control.loop.metrics import LoopMetric
    from so3control.loop.simulator import _check_metrics

    if isinstance(items, dict):
        items = [items]
    out = []
    for i, sec in enumerate(items):
        where = f"metric[{i}]"
        kind = sec.get("type")
        if is_user_type(kind):
            out.append(build_component(kind, sec, LoopMetric, where))
        elif kind is None:
            raise InputError(f"`{where}.type` is required: one of {', '.join(builtin_types(LoopMetric))} or your "
                             "own 'file.py:Class' (a subclass of so3control.loop.metrics.LoopMetric)")
        else:
            out.append(builtin_component(kind, sec, LoopMetric, where, ""))
    return _check_metrics(out)


def _users(table, section: str) -> bool:
    """Whether a section's table names a user's class (its keys are then that class's own)."""
    return section in USER_SLOTS and isinstance(table, dict) and is_user_type(table.get("type"))


def _controller(csec: dict, J: np.ndarray) -> Controller:
    """The ``[controller]`` table's law for a plant of inertia J: its class, its gains (checked once,
    by the gains' own class), its model inertia (J, or ``J``/``J_scale`` of the table)."""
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
    return cls(Jc, csec.get("preset"), J_ref=J_ref, **gains)


def _implementation(csec: dict, controller: Controller, settings: Settings) -> Controller:
    """The controller as ``controller.implementation`` asks: its Python law, or the law exported to C
    and compiled (``export.sil``), in ``controller.precision``, at the control rate."""
    impl = csec.get("implementation", "python")
    precision = csec.get("precision")
    if impl not in ("python", "c"):
        raise InputError(f"unknown `controller.implementation` {impl!r}" + suggest(impl, ("python", "c"))
                         + "; choose 'python' or 'c'")
    if precision is not None and precision not in ("double", "float"):
        raise InputError(f"unknown `controller.precision` {precision!r}" + suggest(precision, ("double", "float"))
                         + "; choose 'double' or 'float'")
    if impl == "python":
        if precision is not None:
            raise InputError("`controller.precision` is the real type of the C law: it needs "
                             "`controller.implementation = 'c'`; add that, or remove precision")
        return controller
    if not settings.sampled:
        raise InputError("`controller.implementation = 'c'` runs the compiled C law at the control rate: set "
                         "`simulation.control = 'sampled'` and `simulation.control_rate_hz` (e.g. 500)")
    from so3control.apps.export.sil import c_controller

    return c_controller(controller, precision or "double", settings.control_period)


def _actuator(sec: dict):
    kind = sec.get("type", "ideal")
    if is_user_type(kind):
        return build_component(kind, sec, Actuator, "actuators")
    return builtin_component(None, sec, Actuator, "actuators", "ideal")


def loads(text: str, source: str = "<string>") -> Scenario:
    raw = _files.parse_toml(text, source)
    return from_dict(raw, source)


def builtin_names() -> list[str]:
    """Names of the scenarios shipped with the package."""
    return _files.builtin_names("so3control.scenarios")


def builtin_text(name: str) -> str:
    return _files.builtin_text("so3control.scenarios", name, "scenario")


def load(path_or_name) -> Scenario:
    """A scenario from a TOML file, or a built-in scenario by name."""
    return from_dict(*read_raw(path_or_name))


def read_raw(path_or_name) -> tuple[dict, str]:
    """The parsed TOML of a scenario file or built-in name, not yet checked, and its source."""
    text, source, folder = _files.read(path_or_name, "so3control.scenarios", "scenario")
    return _files.parse_toml(text, source, folder), source
