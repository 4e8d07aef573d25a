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
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in files.items():
        path = out / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        written.append(path)
    return written
