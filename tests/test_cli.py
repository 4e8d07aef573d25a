"""The command line as a user meets it: scenarios, show, run, reproduce."""

import csv
import json
import os
import subprocess
import sys
import time
import tomllib

import numpy as np
import pytest

from so3control.cli import main
from so3control.loop import scenario as sc
from so3control.loop import simulator

COLUMNS = list(simulator.COLUMNS)
DTAU = [COLUMNS.index(f"dtau_{a}") for a in "xyz"]
DHAT = [COLUMNS.index(f"dhat_{a}") for a in "xyz"]


def test_scenarios_lists_and_show_prints_loadable_toml(capsys):
    assert main(["scenarios"]) == 0
    listed = capsys.readouterr().out
    for name in sc.builtin_names():
        assert name in listed
        assert main(["show", name]) == 0
        text = capsys.readouterr().out
        tomllib.loads(text)
        assert sc.loads(text).name == name
    assert "paper" in sc.builtin_names()


def test_show_prints_every_kind_of_built_in_file_as_its_loader_reads_it(capsys):
    """`show` printed only scenarios and flights; a tune spec, a sweep or a suite was 'not found'."""
    from pathlib import Path

    from so3control import _files
    from so3control.apps import compare, flight, sweep, tune
    from so3control.cli import BUILTIN_KINDS

    loaders = {"flight": flight.loads, "sweep spec": sweep.loads, "tuning spec": tune.loads,
               "comparison suite": lambda text, source: compare.suite_from_dict(
                   _files.parse_toml(text, source), Path("."), source)}
    for package, what in BUILTIN_KINDS[1:]:
        names = _files.builtin_names(package)
        assert names, package
        for name in names:
            assert main(["show", name]) == 0
            text = capsys.readouterr().out
            assert tomllib.loads(text)["name"] == name
            loaders[what](text, source=name)


def test_show_unknown_name_suggests(capsys):
    assert main(["show", "papr"]) == 2
    assert "did you mean 'paper'" in capsys.readouterr().err


def test_run_writes_timeseries_metrics_and_figures(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "paper", "--out", str(out), "--duration", "11", "--dt", "2e-4"]) == 0
    with open(out / "timeseries.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0] == COLUMNS
    data = np.array(rows[1:], dtype=float)
    assert data[-1, 0] == 11.0 and len(data) == 11001
    assert np.all(np.isfinite(data[:, DTAU + DHAT]))  # this controller has dtau and dhat
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "ok" and m["disturbance_onset"] == 10.0
    for fig in ("fig1_e_R.png", "fig2_tau.png", "fig3_dtau.png", "fig4_dhat.png"):
        assert (out / fig).stat().st_size > 10_000


def test_controller_without_dtau_writes_nan(tmp_path):
    p = tmp_path / "pd.toml"
    p.write_text(sc.builtin_text("paper").replace('type = "continuous_smc"', 'type = "geometric_pd"')
                 .replace('preset = "paper"', 'preset = "lee2010"'))
    assert main(["run", str(p), "--out", str(tmp_path / "o"), "--duration", "1", "--no-plots"]) == 0
    data = np.genfromtxt(tmp_path / "o" / "timeseries.csv", delimiter=",", skip_header=1)
    assert np.all(np.isnan(data[:, DTAU])) and np.all(np.isnan(data[:, DHAT]))


def test_reproduce_writes_both_presets_and_a_report(tmp_path):
    out = tmp_path / "rep"
    # the console script, as a user runs it (a coarser step keeps the test short)
    p = subprocess.run([sys.executable, "-m", "so3control.cli", "reproduce", "--out", str(out), "--dt", "2e-4"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    for preset in ("paper", "levant"):
        assert (out / preset / "timeseries.csv").exists()
        for fig in ("fig1_e_R.png", "fig2_tau.png", "fig3_dtau.png", "fig4_dhat.png"):
            assert (out / preset / fig).exists()
    report = (out / "report.md").read_text()
    assert "## Errata" in report and "| 4 |" in report
    claims = json.loads((out / "claims.json").read_text())
    assert claims["levant"]["claims"] == {"1": True, "2": True, "3": True, "4": True}
    assert claims["paper"]["claims"] == {"1": True, "2": False, "3": True, "4": False}


OUT_COMMANDS = {
    "run": ["run", "paper", "--no-plots"],
    "reproduce": ["reproduce", "--dt", "2e-4"],
    "compare": ["compare", "standard", "--no-progress"],
    "sweep": ["sweep", "paper_large_angles", "--no-plots"],
}


def _refused(capsys, argv):
    code = main(argv)
    captured = capsys.readouterr()
    errors = [line for line in captured.err.splitlines() if "error:" in line]
    return code, errors, captured.out


@pytest.mark.parametrize("command", list(OUT_COMMANDS))
def test_out_that_is_a_file_is_refused_before_any_work(tmp_path, capsys, command):
    f = tmp_path / "taken"
    f.write_text("not a directory")
    for out, words in ((f, ["--out", "existing file"]), (f / "sub", ["--out", "is a file"])):
        t0 = time.perf_counter()
        code, errors, stdout = _refused(capsys, [*OUT_COMMANDS[command], "--out", str(out)])
        assert code == 2 and len(errors) == 1, errors
        for w in words:
            assert w in errors[0], errors[0]
        assert "running" not in stdout and time.perf_counter() - t0 < 5.0  # nothing was simulated
    assert f.read_text() == "not a directory"


@pytest.mark.parametrize("command", list(OUT_COMMANDS))
def test_out_at_the_filesystem_root_is_refused(capsys, command):
    code, errors, stdout = _refused(capsys, [*OUT_COMMANDS[command], "--out", "/"])
    assert code == 2 and len(errors) == 1 and "filesystem root" in errors[0], errors
    assert not os.path.exists("/timeseries.csv") and not os.path.exists("/report.md")


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write into a read-only directory")
def test_out_in_a_read_only_directory_is_refused(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        code, errors, _ = _refused(capsys, ["run", "paper", "--no-plots", "--out", str(ro / "out")])
    finally:
        ro.chmod(0o755)
    assert code == 2 and "cannot be written" in errors[0]


def test_writable_out_probes_without_creating(tmp_path):
    from so3control.cli import writable_out

    out = tmp_path / "a" / "b"
    assert writable_out(out) == out and not (tmp_path / "a").exists()
    assert list(tmp_path.iterdir()) == []  # the probe file is gone
