"""A scenario's sections built into the run's objects (plant, initial state, reference,
disturbances, controller and its implementation, actuator, sensors, settings, proof tolerances,
metrics), each value validated where it is built; ``scenario_spec`` normalised the spec first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from so3control._text import suggest
from so3control.components import disturbances as dist
from so3control.components._component import build as build_component
from so3control.components._component import builtin as builtin_component
from so3control.components._component import builtin_types, is_user_type
from so3control.components.actuators import Actuator
from so3control.components.controllers import Controller, controller_class
from so3control.components.controllers.base import J_REF
from so3control.components.monitor import Tolerances
from so3control.components.references import Reference, attitude_from_table
from so3control.components.sensors import Sensors
from so3control.exceptions import InputError
from so3control.loop.scenario_spec import (
    DISTURBANCE_KEYS,
    SECTION_KEYS,
    SETTING_NAMES,
    SIMULATION_DEFAULTS,
    TOP_KEYS,
    _users,
)
from so3control.loop.settings import Settings
from so3control.loop.simulator import run_budget
from so3control.validate import check_keys, finite_array, spd_matrix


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


