"""A comparison suite's controllers with the gains a tuning run found (``compare --tuned DIR``).

DIR/best.toml holds either one scenario whose ``[controller]`` table is the tuned one (a tune of
one controller) or ``[[controller]]`` tables with their labels (a tune of several, e.g.
``fair_standard``). A suite controller takes the tuned gains when its label matches, or, for a
tune of one controller, when its type and preset match; the others keep their defaults.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from so3control.exceptions import InputError


def read_tuned(tuned_dir) -> list[dict]:
    """The tuned controller tables of a tuning directory (label may be missing for one controller),
    each checked: `type` a string, `preset` a string (optional), `gains` a table of numbers."""
    from so3control import _files

    path = Path(tuned_dir) / "best.toml"
    if not path.is_file():
        raise InputError(f"--tuned {str(tuned_dir)!r} has no best.toml; give the --out directory of a finished "
                         "`so3control tune` run")
    raw = _files.parse_toml(_files.read_file(path, "--tuned", hint=""), f"--tuned {str(path)!r}", path.parent)
    ctrl = raw.get("controller")
    if isinstance(ctrl, dict):
        tables = [{k: v for k, v in ctrl.items() if k in ("type", "preset", "gains")}]
    elif isinstance(ctrl, list) and ctrl:
        tables = ctrl
    else:
        raise InputError(f"{path} has no [controller] table; give the --out directory of a finished "
                         "`so3control tune` run (its best.toml)")
    for i, t in enumerate(tables):
        where = f"{path} controller" + (f"[{i}]" if isinstance(ctrl, list) else "")
        if not isinstance(t, dict):
            raise InputError(f"{where} must be a table, got {t!r}; rerun `so3control tune` to write best.toml again")
        if not isinstance(t.get("type"), str):
            raise InputError(f"{where} needs `type`, the controller's name (a string), got {t.get('type')!r}; "
                             "rerun `so3control tune` to write best.toml again")
        for key in ("preset", "label"):
            if key in t and not isinstance(t[key], str):
                raise InputError(f"{where}.{key} must be a string, got {t[key]!r}")
        gains = t.get("gains", {})
        if not isinstance(gains, dict) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in gains.values()):
            raise InputError(f"{where}.gains must be a table of numbers, got {gains!r}")
    return tables


def apply_tuned(suite, tuned_dir):
    """(suite with tuned gains, labels of the suite's controllers that were tuned)."""
    tables = read_tuned(tuned_dir)
    by_label = {t["label"]: t for t in tables if "label" in t}
    new, tuned = [], []
    for c in suite.controllers:
        t = by_label.get(c.label)
        if t is None and len(tables) == 1 and "label" not in tables[0]:
            one = tables[0]
            from so3control.components.controllers import controller_class

            default = controller_class(c.type).DEFAULT_PRESET
            if one["type"] == c.type and (one.get("preset") or default) == (c.preset or default):
                t = one
        if t is None:
            new.append(c)
            continue
        if t["type"] != c.type:
            raise InputError(f"--tuned: controller {c.label!r} is {c.type!r} in the suite but {t['type']!r} in "
                             f"{tuned_dir}/best.toml")
        new.append(dataclasses.replace(c, preset=t.get("preset", c.preset), gains={**c.gains, **t.get("gains", {})}))
        tuned.append(c.label)
    if not tuned:
        raise InputError(f"--tuned {tuned_dir}: none of its controllers is in suite {suite.name!r} "
                         f"(labels {[c.label for c in suite.controllers]})")
    return dataclasses.replace(suite, controllers=new), tuned
