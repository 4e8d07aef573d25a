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

import numpy as np

from so3control import _files
from so3control._text import toml
from so3control.components.controllers import Controller
from so3control.components.monitor import Tolerances
from so3control.components.sensors import Sensors
from so3control.loop.scenario_build import _build, _Parts, parse_disturbances  # noqa: F401 (re-exported)
from so3control.loop.scenario_spec import (  # noqa: F401 (re-exported: the keys a file may hold)
    ACTUATOR_KEYS,
    DISTURBANCE_KEYS,
    REFERENCE_KEYS,
    SECTION_KEYS,
    SETTING_NAMES,
    SIMULATION_DEFAULTS,
    TERM_KEYS,
    TOP_KEYS,
    USER_SLOTS,
    _normalize,
    _set_dotted,
)
from so3control.loop.settings import Settings
from so3control.loop.simulator import run_budget, simulate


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


def from_dict(raw: Mapping, source: str = "<dict>") -> Scenario:
    """Validate a parsed scenario (as from TOML) and build its objects."""
    return Scenario(raw, source)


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
