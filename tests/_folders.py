"""Results folders built by hand in the shape the commands write them (no simulation runs): a run
(CSV or Parquet log), a sweep, a comparison, a tuning's spec (its study.db is left to the test) and
a flight; for the tests of ``so3control report``'s folder readers (test_report_folders, test_fuzz)."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from so3control.loop.simulator import COLUMNS


def run_log(n: int = 5) -> pa.Table:
    """A run's log in the shape of ``simulator.COLUMNS``: at rest at the identity, n rows."""
    cols = {c: np.zeros(n) for c in COLUMNS}
    cols["t"] = np.linspace(0.0, 1.0, n)
    cols["q_w"] = cols["qd_w"] = np.ones(n)
    return pa.table(cols)


def write_csv(path, table: pa.Table) -> None:
    import pyarrow.csv as pacsv

    pacsv.write_csv(table, path)


def make_run(d, log: str = "csv"):
    d.mkdir(parents=True)
    (d / "manifest.json").write_text(json.dumps({"command": "run", "complete": True}))
    (d / "metrics.json").write_text(json.dumps({"status": "ok", "message": "completed", "settling_time": 0.5,
                                                "disturbance_onset": None}))
    if log == "csv":
        write_csv(d / "timeseries.csv", run_log())
    else:
        pq.write_table(run_log(), d / "timeseries.parquet")
    return d


def make_sweep(d, n: int = 4):
    d.mkdir(parents=True)
    (d / "sweep.json").write_text(json.dumps({"name": "s", "spec_arg": "s.toml"}))
    k = np.arange(n)
    pq.write_table(pa.table({"trial": k, "status": pa.array(["ok"] * n, pa.string()), "success": k % 2 == 0,
                             "seed": k, "initial_error_deg": 10.0 * k, "final_error_deg": 0.1 * k,
                             "settling_time": 0.5 + k, "message": pa.array([""] * n, pa.string())}),
                   d / "trials.parquet")
    return d


def make_compare(d):
    from so3control.apps.compare import METRICS

    d.mkdir(parents=True)
    (d / "manifest.json").write_text(json.dumps({"command": "compare", "complete": True}))
    cols = ["controller", "scenario", "status"] + [m[0] for m in METRICS]
    rows = [",".join(cols), ",".join(["pd", "paper", "ok"] + ["1.0"] * len(METRICS))]
    (d / "results.csv").write_text("\n".join(rows) + "\n")
    return d


def make_tune(d, tmp_path):
    from so3control.apps.tune import spec as tune_spec
    from tests import _tiny_results

    d.mkdir(parents=True)
    (tmp_path / "t.toml").write_text(textwrap.dedent(_tiny_results.TUNE))
    spec = tune_spec.load(tmp_path / "t.toml").normalized()
    (d / "manifest.json").write_text(json.dumps({"command": "tune", "complete": True}))
    (d / "tune.json").write_text(json.dumps({"spec": spec}))
    return d


def make_fly(d):
    d.mkdir(parents=True)
    (d / "manifest.json").write_text(json.dumps({"command": "fly", "complete": True}))
    (d / "metrics.json").write_text(json.dumps({"flight": "circle", "vehicle": "hummingbird", "controller": "levant",
                                                "status": "ok", "position_rms_mm": 1.0}))
    n = 4
    cols = {c: np.zeros(n) for c in ("t", "x_x", "x_y", "x_z", "x_ref_x", "x_ref_y", "x_ref_z",
                                     "position_error_m", "attitude_error_deg", "rotor_speed_1")}
    cols["t"] = np.linspace(0, 1, n)
    pq.write_table(pa.table(cols), d / "timeseries.parquet")
    return d


def outside_log(tmp_path):
    """A valid log outside the folder (what a link would point to)."""
    p = tmp_path / "elsewhere" / "timeseries.csv"
    p.parent.mkdir(exist_ok=True)
    write_csv(p, run_log())
    return p


def make_reproduce(d):
    d.mkdir(parents=True)
    (d / "manifest.json").write_text(json.dumps({"command": "reproduce", "complete": True}))
    (d / "claims.json").write_text(json.dumps({p: {"claims": {"1": True, "2": p == "levant", "3": True, "4": True}}
                                               for p in ("paper", "levant")}))
    for p in ("paper", "levant"):
        make_run(d / p)
        (d / p / "manifest.json").unlink()
    return d
