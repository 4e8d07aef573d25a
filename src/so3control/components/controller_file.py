"""One controller spec, every place: the ``[controller]`` table of a file, as a controller.

The same table builds the controller of a scenario (``simulate``), of a user's own loop
(``update``), of the RotorPy adapter (``SO3AttitudeControl.from_file``) and of a comparison:

    table = controller_table("runs/tune/best.toml")          # {"type": ..., "preset": ..., "gains": {...}}
    ctrl = controller_from_file("runs/tune/best.toml", J=J_my_vehicle)   # so3control.loop.controller_file

A file is a scenario (its ``[controller]``, e.g. a tune's ``best.toml`` of one controller), a
tune's ``best.toml`` of several (``[[controller]]`` tables with labels: pick one by ``label``),
a suite (``[[controller]]`` by label), a tuning output directory (its ``best.toml``), or the name of
a built-in scenario. The gains in every one of them are stated for the paper's body ``J_REF``
and carried to the vehicle's J by the exact normalisation of ``controllers.base`` (unless the
table says otherwise: a scenario's ``J``/``J_scale`` keep its own meaning).
"""

from __future__ import annotations

from pathlib import Path

from so3control.exceptions import InputError

TABLE_KEYS = {"type", "preset", "gains", "label"}


def controller_table(path_or_name, label: str | None = None) -> dict:
    """The controller table (type, preset, gains) of a file, a tuning directory or a built-in scenario."""
    from so3control import _files

    p = Path(path_or_name)
    if p.is_dir():
        p = p / "best.toml"
        if not p.is_file():
            raise InputError(f"{path_or_name} is a folder without best.toml; give a scenario or a tune's best.toml")
    text, source, folder = _files.read(p if p.suffix == ".toml" or p.exists() else path_or_name,
                                       "so3control.scenarios", "scenario")
    raw = _files.parse_toml(text, source, folder)
    ctrl = raw.get("controller")
    if isinstance(ctrl, dict):
        if label is not None and ctrl.get("label", label) != label:
            raise InputError(f"{source} has one controller, labelled {ctrl.get('label')!r}, not {label!r}")
        table = ctrl
    elif isinstance(ctrl, list) and all(isinstance(c, dict) for c in ctrl) and ctrl:
        labels = [c.get("label") for c in ctrl]
        if label is None:
            if len(ctrl) > 1:
                raise InputError(f"{source} holds {len(ctrl)} controllers ({', '.join(map(str, labels))}); "
                                 "give label=... to pick one")
            table = ctrl[0]
        elif label in labels:
            table = ctrl[labels.index(label)]
        else:
            raise InputError(f"{source} has no controller labelled {label!r}; it has {', '.join(map(str, labels))}")
    else:
        raise InputError(f"{source} has no [controller] table (a scenario, a suite or a tune's best.toml has one)")
    if not isinstance(table.get("type", "continuous_smc"), str):
        raise InputError(f"{source}: `controller.type` must be a name or 'module:Class', got {table.get('type')!r}")
    gains = table.get("gains", {})
    if not isinstance(gains, dict):
        raise InputError(f"{source}: `controller.gains` must be a table of numbers, got {gains!r}")
    out = {"type": table.get("type", "continuous_smc"), "preset": table.get("preset"), "gains": dict(gains)}
    if out["preset"] is not None and not isinstance(out["preset"], str):
        raise InputError(f"{source}: `controller.preset` must be a name, got {out['preset']!r}")
    return out
