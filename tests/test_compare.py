"""Comparison suites: validation, the table they write, and the standard suite's composition."""

import csv

import pytest

from so3control.apps.compare import METRICS, builtin_suites, load_suite
from so3control.cli import main

SMALL = """
name = "small"
[[controller]]
label = "paper"
type = "continuous_smc"
preset = "levant"
[[controller]]
label = "pd"
type = "geometric_pd"
[[controller]]
label = "aw"
type = "continuous_smc"
gains = { k_aw = 50.0 }
only = ["sat"]
[[scenario]]
name = "paper"
overrides = { "simulation.duration" = 11.0, "simulation.dt" = 5e-4 }
[[scenario]]
name = "saturation_mismatch"
label = "sat"
overrides = { "simulation.duration" = 2.0, "simulation.dt" = 5e-4 }
"""


def test_small_suite_writes_a_row_per_run_and_a_report(tmp_path, capsys):
    p = tmp_path / "small.toml"
    p.write_text(SMALL)
    out = tmp_path / "out"
    assert main(["compare", str(p), "--out", str(out)]) == 0
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["controller"], r["scenario"]) for r in rows] == [
        ("paper", "paper"), ("pd", "paper"), ("paper", "sat"), ("pd", "sat"), ("aw", "sat")]
    assert list(rows[0])[:3] == ["controller", "scenario", "status"]
    assert set(m[0] for m in METRICS) <= set(rows[0])
    by = {(r["controller"], r["scenario"]): r for r in rows}
    assert by[("pd", "paper")]["dhat_error_rms"] == "nan"  # PD has no estimate
    assert float(by[("paper", "paper")]["dhat_error_rms"]) < 0.03  # RMS(d) = 0.071; includes the onset transient
    report = (out / "report.md").read_text()
    assert "## paper" in report and "## sat" in report and "How the gains were chosen" in report
    # the paper scenario's description says "gains (36)"; the report says its rows do not run them
    assert "not the scenario file's own controller (`continuous_smc`, preset `paper`)" in report
    assert "- paper: `continuous_smc`, preset `levant`: k1 = 1.2" in report
    for label in ("paper", "sat"):
        assert_bold_is_the_best(report, label, [r for r in rows if r["scenario"] == label])
    assert (out / "paper_error.png").exists() and (out / "sat_torque.png").exists()
    assert "runs" in capsys.readouterr().err  # the progress bar


def assert_bold_is_the_best(report, label, rows):
    """In the report's table of scenario ``label``, a cell is bold exactly when its run completed and
    its value (from results.csv, unrounded) is the smallest of its column among completed runs."""
    section = report.split(f"\n## {label}\n", 1)[1].split("\n## ", 1)[0]
    table = [line for line in section.splitlines() if line.startswith("| ")]
    header = [c.strip() for c in table[0].strip("|").split("|")]
    cells = {c[0]: c for c in ([x.strip() for x in line.strip("|").split("|")] for line in table[1:])}
    assert set(cells) == {r["controller"] for r in rows}
    n_bold = 0
    for m in METRICS:
        col = header.index(m[0])
        ok = [float(r[m[0]]) for r in rows if r["status"] == "ok" and r[m[0]] != "nan"]
        for r in rows:
            value = float(r[m[0]])
            bold = cells[r["controller"]][col].startswith("**")
            assert bold == (r["status"] == "ok" and bool(ok) and value == min(ok)), (label, m[0], r["controller"])
            n_bold += bold
    assert n_bold > 0  # the table has a best somewhere: the check above is not vacuous


@pytest.mark.parametrize("change, words", [
    (("type = \"geometric_pd\"", "type = \"geometric_p\""), ["controller[1].type", "geometric_pd"]),
    (("only = [\"sat\"]", "only = [\"sattt\"]"), ["only", "sattt"]),
    (("label = \"pd\"", "lable = \"pd\""), ["controller[1].lable", "label"]),
    (("\"simulation.dt\" = 5e-4 }\n[[scenario]]", "\"simulation.dt\" = -1 }\n[[scenario]]"), ["simulation.dt"]),
    (("name = \"saturation_mismatch\"", "name = \"saturation_mismatc\""), ["saturation_mismatch"]),
    (("gains = { k_aw = 50.0 }", "gains = { k_aww = 50.0 }"), ["k_aww"]),
])
def test_bad_suite_gives_one_clear_line(tmp_path, capsys, change, words):
    p = tmp_path / "bad.toml"
    assert change[0] in SMALL
    p.write_text(SMALL.replace(*change))
    assert main(["compare", str(p), "--out", str(tmp_path / "o")]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if "error:" in line]
    assert len(err) == 1
    for w in words:
        assert w in err[0], err[0]
    assert not (tmp_path / "o").exists()


def test_standard_suite_covers_the_issue():
    assert "standard" in builtin_suites()
    s = load_suite("standard")
    assert {c.type for c in s.controllers} == {"continuous_smc", "geometric_pd", "geometric_pid", "px4_cascade",
                                               "sliding_mode", "super_twisting", "indi", "indi_rotor", "eso_geometric",
                                               "ablation_estimator_pd", "ablation_sliding_only"}
    names = {x.label for x in s.scenarios}
    assert names == {"paper", "step_torque", "gusts_noise", "tracking", "large_angle", "saturation_mismatch",
                     "paper_flight"}
    scen = {x.label: x.scenario for x in s.scenarios}
    assert scen["gusts_noise"].control == "sampled" and scen["gusts_noise"].control_rate == 500
    assert not scen["gusts_noise"].sensors.ideal
    assert scen["large_angle"].raw["initial"]["quat_wxyz"][0] == pytest.approx(0.0871557)  # cos(85°): 170°
    assert scen["saturation_mismatch"].raw["controller"]["J_scale"] == 0.7
    flight = scen["paper_flight"]
    assert flight.control == "sampled" and flight.control_rate == 500 and not flight.sensors.ideal
    assert flight.actuator.motor_time_constant == 0.03 and flight.raw["controller"]["J_scale"] == 0.7


def test_the_report_names_the_gains_each_row_uses(tmp_path):
    """A `levant` row is not labelled with (36)'s differentiator gains, a `paper` row is; overrides
    are marked; the scenario's own controller, which the rows replace, is named as such."""
    import tomllib

    from so3control.apps.compare import ControllerSpec, _own_controller, gains_used, suite_from_dict
    from so3control.loop import scenario as sc

    suite = suite_from_dict(tomllib.loads(SMALL), tmp_path, "small")
    used = {c.label: gains_used(c) for c in suite.controllers}
    assert "preset `levant`: k1 = 1.2" in used["paper"] and "k_a = 2, k_b = 1.5, k_c = 1.1" in used["paper"]
    assert "Levant's standard" in used["paper"] and "as printed" not in used["paper"]
    assert "k_aw = 50 (set here)" in used["aw"] and "preset `levant`" in used["aw"]  # the default preset
    printed = gains_used(ControllerSpec("p", "continuous_smc", "paper"))
    assert "k_a = 2.5, k_b = 0.01, k_c = 0.01" in printed and "as printed in the paper's (36)" in printed
    assert "Lee, Leok and McClamroch" in used["pd"]
    assert _own_controller(sc.load("paper")) == "`continuous_smc`, preset `paper`"
