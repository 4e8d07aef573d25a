"""Export a controller's law from its Python source: a C99 library (``c``), compiled on the host
for tests and software in the loop (``build``, ``sil``).

``export(scenario, out, target="c", precision="double")`` writes the C library of the scenario's
controller, with its gains for that vehicle (the J normalisation applied) and the scenario's control
rate (500 Hz when it runs in continuous time), and returns the paths it wrote. The library returns;
the CLI (``so3control export``) prints.

``out`` is an export's own folder, as a ``run``'s is (``_files.Output``): a new or empty folder, or
one an earlier export wrote (its ``manifest.json``, whose files it replaces); anything else, a
user's Makefile or README among other files, is refused, as is a symbolic link anywhere in it.
Each file is written to a temporary name and renamed into place.
"""

from __future__ import annotations

from pathlib import Path

from so3control._files import Output
from so3control.exceptions import InputError

TARGETS = ("c", "crazyflie")
PRECISIONS = ("double", "float")
DEFAULT_RATE_HZ = 500.0  # the Crazyflie's ATTITUDE_RATE; used when a scenario runs in continuous time


def export(scenario, out, target: str = "c", precision: str = "double") -> list[Path]:
    """Write the exported library of ``scenario``'s controller into ``out``; return the files written."""
    from so3control.apps.export import c

    if target not in TARGETS:
        raise InputError(f"unknown `--target` {target!r}; choose one of {', '.join(TARGETS)}")
    if precision not in PRECISIONS:
        raise InputError(f"unknown `--precision` {precision!r}; choose float or double")
    rate = scenario.control_rate if scenario.control == "sampled" and scenario.control_rate else DEFAULT_RATE_HZ
    controller = scenario.controller
    if target == "crazyflie":
        if precision != "float":
            raise InputError("`--precision` must be float for `--target crazyflie`: the Crazyflie's Cortex-M4F has a "
                             "single-precision FPU (double would be emulated in software)")
        rate = DEFAULT_RATE_HZ  # the firmware's ATTITUDE_RATE
    lib = c.generate(controller, precision, rate_hz=float(rate), scenario=scenario.name)
    files = lib.files
    if target == "crazyflie":
        from so3control.apps.export import crazyflie

        files = crazyflie.files(lib, {"controller": controller, "scenario": scenario.name})
    output = Output(Path(out), "export")  # an earlier export's folder or a new one, locked; no link in it
    try:
        written = [output.write_text(name, text) for name, text in files.items()]  # each a new file, renamed in
        output.done()
    finally:
        output.close()  # the lock, also when a write fails (a library caller's process goes on)
    return written
