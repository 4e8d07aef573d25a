"""Tiny results directories of every kind (run, reproduce, compare, sweep, tune, fly, fly
--compare), made by the CLI in seconds, for the tests of ``report.html``."""

from __future__ import annotations

import json
import textwrap
import warnings
from pathlib import Path

from so3control.cli import main

SUITE = """
name = "tiny"
description = "Three controllers on the paper's scenario, 11 s at dt = 2e-3 (the onset at 10 s)."
[[controller]]
label = "paper (levant)"
type = "continuous_smc"
preset = "levant"
[[controller]]
type = "geometric_pd"
[[controller]]
type = "super_twisting"
[[scenario]]
name = "paper"
overrides = { "simulation.duration" = 11.0, "simulation.dt" = 2e-3 }
"""

SWEEP = """
name = "tiny_sweep"
description = "The paper's scenario, 2 s, from 24 initial attitudes up to 180 deg."
scenario = "paper"
trials = 24
seed = 3
[scenario_overrides]
"controller.preset" = "levant"
"simulation.dt" = 2e-3
"simulation.duration" = 2.0
"disturbance.0.onset" = 1.0
[[param]]
key = "initial.attitude"
dist = "bounded_angle"
max_deg = 180.0
[success]
max_final_error_deg = 0.2
"""

TUNE = """
name = "tiny_tune"
seed = 1
samples = 2
scenario = "paper"
[scenario_overrides]
"simulation.dt" = 2e-3
"simulation.duration" = 3.0
"disturbance.0.onset" = 1.0
[controller]
type = "geometric_pd"
[[gain]]
name = "k_R"
low = 1.0
high = 40.0
log = true
[[gain]]
name = "k_Omega"
low = 0.5
high = 10.0
log = true
[[param]]
key = "plant.J"
dist = "scale_per_axis"
low = 0.8
high = 1.2
[[objective]]
metric = "rms_error_deg"
statistic = "mean"
[[objective]]
metric = "effort"
statistic = "mean"
[search]
trials = 12
batch = 4
[validation]
samples = 2
"""

FLIGHT_ARGS = ["--duration", "2.0", "--vehicle", "hummingbird"]


def make(root: Path, kinds=("run", "reproduce", "compare", "sweep", "tune", "fly", "fly --compare")) -> dict:
    """kind → its results directory under ``root`` (each made once; an existing one is kept)."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for kind in kinds:
            d = root / kind.replace(" --", "-")
            out[kind] = d
            if (d / "report.html").exists():
                continue
            if kind == "run":
                assert main(["run", "paper", "--out", str(d), "--duration", "11", "--dt", "2e-3"]) == 0
            elif kind == "reproduce":
                _reproduce_like(d)
            elif kind == "compare":
                (root / "tiny.toml").write_text(textwrap.dedent(SUITE))
                assert main(["compare", str(root / "tiny.toml"), "--out", str(d), "--no-progress",
                             "--workers", "1"]) == 0
            elif kind == "sweep":
                (root / "tiny_sweep.toml").write_text(textwrap.dedent(SWEEP))
                assert main(["sweep", str(root / "tiny_sweep.toml"), "--out", str(d), "--workers", "1"]) == 0
            elif kind == "tune":
                (root / "tiny_tune.toml").write_text(textwrap.dedent(TUNE))
                assert main(["tune", str(root / "tiny_tune.toml"), "--out", str(d), "--workers", "1"]) == 0
            elif kind == "fly":
                assert main(["fly", "circle", "--out", str(d), *FLIGHT_ARGS]) == 0
            elif kind == "fly --compare":
                assert main(["fly", "circle", "--compare", "--out", str(d), *FLIGHT_ARGS]) in (0, 1)
    return out


def _reproduce_like(d: Path) -> None:
    """A folder shaped as `so3control reproduce` writes it (paper/ and levant/ runs, claims.json,
    its manifest), from 11-s runs: the whole reproduction takes minutes (test_cli runs it)."""
    from so3control._files import Output
    from so3control.apps import html
    from so3control.loop import scenario as sc

    output = Output(d, "reproduce")
    claims = {}
    for preset in ("paper", "levant"):
        res = sc.load("paper").with_overrides({"controller.preset": preset, "simulation.duration": 11.0,
                                               "simulation.dt": 2e-3}).run()
        res.to_csv(output.path(f"{preset}/timeseries.csv"))
        res.write_metrics(output.path(f"{preset}/metrics.json"))
        claims[preset] = {"claims": {"1": True, "2": preset == "levant", "3": True, "4": preset == "levant"}}
    output.write_text("claims.json", json.dumps(claims))
    output.add([html.build(d)])
    output.done()
