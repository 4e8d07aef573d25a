"""The controller of a file's ``[controller]`` table for a vehicle (``controller_from_file``): the
table is read by ``components.controller_file.controller_table``; without a J the file must be a
whole scenario, so this lives with the scenarios, in the loop layer.
"""

from __future__ import annotations

from pathlib import Path

from so3control.components.controller_file import controller_table
from so3control.components.controllers import make_controller
from so3control.exceptions import InputError


def controller_from_file(path_or_name, J=None, label: str | None = None, J_ref=None):
    """The controller of a file's table (``controller_table``) for a vehicle of model inertia J
    [kg·m²] (default: the file's own scenario's, which must then be a scenario)."""
    table = controller_table(path_or_name, label)
    if J is None:
        from so3control.loop import scenario as sc  # (its own layer; not at import: `import so3control` stays light)

        p = Path(path_or_name)
        try:
            scen = sc.load(p / "best.toml" if p.is_dir() else path_or_name)
        except InputError as e:
            raise InputError(f"{path_or_name} is not a whole scenario ({e}); give the vehicle's J=") from None
        return scen.controller
    return make_controller(table["type"], J, table["preset"], J_ref=J_ref, **table["gains"])
