"""A scenario file as data: its keys and value types, the spec normalised (types checked, units
and defaults kept as written) and dotted-key overrides (``with_overrides``). The sections are
built into the run's objects by ``scenario_build``; ``scenario`` is the file's API.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from so3control.components import disturbances as dist
from so3control.components._component import builtin_types, is_user_type
from so3control.components.actuators import Actuator
from so3control.components.references import EulerZYXProfile, Reference
from so3control.exceptions import InputError
from so3control.validate import check_keys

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


def _users(table, section: str) -> bool:
    """Whether a section's table names a user's class (its keys are then that class's own)."""
    return section in USER_SLOTS and isinstance(table, dict) and is_user_type(table.get("type"))
