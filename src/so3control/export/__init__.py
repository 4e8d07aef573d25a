"""Export a controller's law from its Python source: a C99 library (``c``), compiled on the host
for tests and software in the loop (``build``, ``sil``).

``export(scenario, out, target="c", precision="double")`` writes the C library of the scenario's
controller, with its gains for that vehicle (the J normalisation applied) and the scenario's control
rate (500 Hz when it runs in continuous time), and returns the paths it wrote. The library returns;
the CLI (``so3control export``) prints.
"""

from __future__ import annotations

from pathlib import Path

from so3control.exceptions import InputError

TARGETS = ("c",)
PRECISIONS = ("double", "float")
DEFAULT_RATE_HZ = 500.0  # the Crazyflie's ATTITUDE_RATE; used when a scenario runs in continuous time


def export(scenario, out, target: str = "c", precision: str = "double") -> list[Path]:
    """Write the exported library of ``scenario``'s controller into ``out``; return the files written."""
    from so3control.export import c

    if target not in TARGETS:
        raise InputError(f"unknown `--target` {target!r}; choose one of {', '.join(TARGETS)}")
    if precision not in PRECISIONS:
        raise InputError(f"unknown `--precision` {precision!r}; choose float or double")
    rate = scenario.control_rate if scenario.control == "sampled" and scenario.control_rate else DEFAULT_RATE_HZ
    lib = c.generate(scenario.controller, precision, rate_hz=float(rate), scenario=scenario.name)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in lib.files.items():
        path = out / name
        path.write_text(text)
        written.append(path)
    return written
