"""A comparison suite's controllers with the gains a tuning run found (``compare --tuned DIR``).

DIR/best.toml holds either one scenario whose ``[controller]`` table is the tuned one (a tune of
one controller) or ``[[controller]]`` tables with their labels (a tune of several, e.g.
``fair_standard``). A suite controller takes the tuned gains when its label matches, or, for a
tune of one controller, when its type and preset match; the others keep their defaults.
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

from so3control.exceptions import InputError


def read_tuned(tuned_dir) -> list[dict]:
    """The tuned controller tables of a tuning directory (label may be missing for one controller)."""
    path = Path(tuned_dir) / "best.toml"
    if not path.is_file():
        raise InputError(f"--tuned {str(tuned_dir)!r} has no best.toml; give the --out directory of a finished "
                         "`so3control tune` run")
    try:
        raw = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise InputError(f"cannot read {path}: {e}") from None
    ctrl = raw.get("controller")
    if isinstance(ctrl, dict):
        return [{k: v for k, v in ctrl.items() if k in ("type", "preset", "gains")}]
    if isinstance(ctrl, list):
        return ctrl
    raise InputError(f"{path} has no [controller] table")


def apply_tuned(suite, tuned_dir):
    """(suite with tuned gains, labels of the suite's controllers that were tuned)."""
    tables = read_tuned(tuned_dir)
    by_label = {t["label"]: t for t in tables if "label" in t}
    new, tuned = [], []
    for c in suite.controllers:
        t = by_label.get(c.label)
        if t is None and len(tables) == 1 and "label" not in tables[0]:
            one = tables[0]
            from so3control.controllers import CONTROLLERS

            default = CONTROLLERS[c.type].DEFAULT_PRESET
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
