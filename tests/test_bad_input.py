"""Every kind of bad input gets one clear line naming the field and the fix, and exit code 2."""

import json
import textwrap
import warnings

import numpy as np
import pytest

from so3control import ConstantAttitude, ContinuousSMC, InputError, InputWarning, simulate
from so3control.cli import main

GOOD = """
[plant]
J = [0.1, 0.1, 0.15]
[reference]
type = "constant"
euler_zyx_deg = [10.0, 20.0, 30.0]
[controller]
type = "continuous_smc"
preset = "levant"
[simulation]
dt = 1e-3
duration = 0.5
"""


def run_text(tmp_path, capsys, text, *extra):
    p = tmp_path / "s.toml"
    p.write_text(textwrap.dedent(text))
    code = main(["run", str(p), "--out", str(tmp_path / "out"), "--no-plots", *extra])
    err = capsys.readouterr().err.strip().splitlines()
    return code, err


SINE = """
[[disturbance]]
type = "sinusoid"
amplitude = 0.1
frequency_hz = 0.5
onset = 0.1
"""
GUST = """
[[disturbance]]
type = "gust"
std = 0.01
cutoff_hz = 2.0
"""


def replace(old, new):
    assert old in GOOD
    return GOOD.replace(old, new)


CASES = [
    ("not a rotation", replace('euler_zyx_deg = [10.0, 20.0, 30.0]',
                               "R = [[1.0, 0.0, 0.5], [0.0, 0.707, 0.5], [0.0, -0.5, 0.707]]"),
     ["reference.R", "not a rotation", "project = true"]),
    ("J not symmetric", replace("J = [0.1, 0.1, 0.15]", "J = [[0.1, 0.02, 0], [0, 0.1, 0], [0, 0, 0.15]]"),
     ["plant.J", "symmetric"]),
    ("J not positive definite", replace("J = [0.1, 0.1, 0.15]", "J = [0.1, -0.1, 0.15]"),
     ["plant.J", "positive definite"]),
    ("a even", GOOD + "[controller.gains]\na = 10\n", ["gains.a", "odd"]),
    ("a/b out of range", GOOD + "[controller.gains]\na = 15\nb = 7\n", ["gains.a", "(1, 2)"]),
    ("xi out of range", GOOD + "[controller.gains]\nxi = 1.5\n", ["gains.xi", "(0, 1)"]),
    ("negative k", GOOD + "[controller.gains]\nk_o = -1\n", ["gains.k_o", "positive"]),
    ("unknown gain", GOOD + "[controller.gains]\nk_0 = 1\n", ["controller.gains.k_0", "k_o"]),
    ("dt zero", replace("dt = 1e-3", "dt = 0"), ["simulation.dt", "positive"]),
    ("negative duration", replace("duration = 0.5", "duration = -1"), ["simulation.duration", "positive"]),
    ("control period", GOOD + 'control = "sampled"\ncontrol_rate_hz = 300\n', ["control period", "whole number"]),
    ("unknown key", replace("[simulation]", "[simulation]\ndurration = 3"), ["simulation.durration", "duration"]),
    ("unknown section", GOOD + "[controler]\n", ["controler", "controller"]),
    ("NaN", replace("J = [0.1, 0.1, 0.15]", "J = [0.1, nan, 0.15]"), ["plant.J", "NaN"]),
    ("Inf", replace("dt = 1e-3", "dt = inf"), ["simulation.dt", "NaN or Inf"]),
    ("not TOML", "this is [not toml", ["not valid TOML"]),
    ("unknown controller", replace('type = "continuous_smc"', 'type = "continuous_sm"'), ["continuous_smc"]),
    ("unknown preset", replace('preset = "levant"', 'preset = "levent"'), ["preset", "levant"]),
    ("log interval", replace("duration = 0.5", "duration = 0.5\nlog_interval = 1.5e-3"), ["log_interval", "multiple"]),
    # strings and booleans where numbers are due
    ("dt true", replace("dt = 1e-3", "dt = true"), ["simulation.dt", "must be a number", "true"]),
    ("dt a string", replace("dt = 1e-3", 'dt = "1e-4"'), ["simulation.dt", "must be a number", "without quotes"]),
    ("J holds a string", replace("J = [0.1, 0.1, 0.15]", 'J = [0.1, "0.1", 0.15]'), ["plant.J", "without quotes"]),
    ("gain a string", GOOD + '[controller.gains]\nk_o = "8"\n', ["controller.gains.k_o", "without quotes"]),
    ("gain a boolean", GOOD + "[controller.gains]\nk_o = false\n", ["controller.gains.k_o", "not numbers"]),
    ("preset a table", replace('preset = "levant"', "preset = {a = 1}"), ["controller.preset", "must be a string"]),
    ("type a number", replace('type = "continuous_smc"', "type = 3"), ["controller.type", "must be a string"]),
    ("project a string", replace("euler_zyx_deg = [10.0, 20.0, 30.0]", 'R = [[1.0, 0, 0], [0, 1, 0], [0, 0, 1]]\n'
                                 'project = "yes"'), ["reference.project", "true or false"]),
    # frequencies must be positive
    ("negative sinusoid frequency", GOOD + SINE.replace("frequency_hz = 0.5", "frequency_hz = -0.5"),
     ["disturbance[0].frequency_hz", "positive"]),
    ("zero frequency on one axis", GOOD + SINE.replace("frequency_hz = 0.5", "frequency_hz = [0.5, 0.0, 0.5]"),
     ["disturbance[0].frequency_hz", "positive"]),
    ("zero reference frequency", replace('type = "constant"\neuler_zyx_deg = [10.0, 20.0, 30.0]',
                                         'type = "euler_zyx"\n[[reference.terms]]\naxis = "roll"\n'
                                         "amplitude_deg = 10.0\nfrequency_hz = 0.0"),
     ["reference.terms[0].frequency_hz", "positive"]),
    ("negative control rate", GOOD + "control_rate_hz = -500\n", ["simulation.control_rate_hz", "positive"]),
    ("zero gust cutoff", GOOD + GUST.replace("cutoff_hz = 2.0", "cutoff_hz = 0.0"),
     ["disturbance[0].cutoff_hz", "positive"]),
    ("negative gust cutoff", GOOD + GUST.replace("cutoff_hz = 2.0", "cutoff_hz = -2.0"),
     ["disturbance[0].cutoff_hz", "positive"]),
    # a disturbance term without its size is not silently zero
    ("sinusoid without amplitude", GOOD + SINE.replace("amplitude = 0.1\n", ""),
     ["disturbance[0].amplitude", "required"]),
    ("sinusoid without frequency", GOOD + SINE.replace("frequency_hz = 0.5\n", ""),
     ["disturbance[0].frequency_hz", "required"]),
    ("constant without value", GOOD + "[[disturbance]]\ntype = \"constant\"\nonset = 0.1\n",
     ["disturbance[0].value", "required"]),
    # runs too large for the budget are refused before any work (they ran for hours or were OOM-killed)
    ("duration 1e9", replace("duration = 0.5", "duration = 1e9"), ["integration steps", "SO3CONTROL_MAX_STEPS"]),
    ("dt 1e-12", replace("dt = 1e-3", "dt = 1e-12\nlog_interval = 1e-3"),
     ["integration steps", "SO3CONTROL_MAX_STEPS"]),
    ("delay 1e9 periods", GOOD + 'control = "sampled"\ncontrol_rate_hz = 500\n[sensors]\ndelay_periods = 1000000000\n',
     ["sensors.delay_periods", "SO3CONTROL_MAX_MEMORY_GB"]),
    ("gust cutoff 1e9", GOOD + GUST.replace("cutoff_hz = 2.0", "cutoff_hz = 1e9"),
     ["cutoff_hz", "finer than dt", "1/(20 dt)"]),  # the loop would alias a gust on a grid finer than dt
    ("gust over budget", GOOD.replace("dt = 1e-3", "dt = 1e-5").replace("duration = 0.5", "duration = 600.0")
     + GUST.replace("cutoff_hz = 2.0", "cutoff_hz = 5e3"), ["cutoff_hz", "SO3CONTROL_MAX_MEMORY_GB"]),
]


@pytest.mark.parametrize("name, text, words", CASES, ids=[c[0] for c in CASES])
def test_bad_scenario_gives_one_clear_line_and_exit_2(tmp_path, capsys, name, text, words):
    code, err = run_text(tmp_path, capsys, text)
    assert code == 2
    errors = [line for line in err if "error:" in line]
    assert len(errors) == 1 and len(errors[0]) < 300, err
    for w in words:
        assert w in errors[0], (w, errors[0])
    assert not (tmp_path / "out").exists()  # nothing half-written


def test_projection_asked_for_is_done_without_a_warning(tmp_path, capsys):
    """`project = true` asks for the nearest rotation: it is used (the paper's (35) becomes a 38.2°
    rotation) and nothing warns about what was asked for; without it the matrix is refused."""
    from so3control.geometry.so3 import nearest_rotation, rotation_angle
    from so3control.loop import scenario as sc

    R35 = "[[1.0, 0.0, 0.5], [0.0, 0.707, 0.5], [0.0, -0.5, 0.707]]"
    text = replace('euler_zyx_deg = [10.0, 20.0, 30.0]', f"R = {R35}\nproject = true")
    code, err = run_text(tmp_path, capsys, text)
    assert code == 0
    assert not any("warning" in line for line in err), err
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        R_d = sc.loads(text).reference.evaluate(0.0)[0]
    np.testing.assert_allclose(R_d, nearest_rotation(np.array(eval(R35))), atol=1e-12)
    assert np.degrees(rotation_angle(R_d)) == pytest.approx(38.2, abs=0.05)


def test_k_c_at_most_one_is_allowed_with_a_warning():
    with pytest.warns(InputWarning, match="k_c"):
        ContinuousSMC(np.diag([0.1, 0.1, 0.15]), "paper")


def test_missing_file(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "not found" in capsys.readouterr().err


def test_bad_cli_numbers(tmp_path, capsys):
    code, err = run_text(tmp_path, capsys, GOOD, "--dt", "-1")
    assert code == 2 and "--dt" in err[-1]


def test_library_rejects_nonfinite_initial_state():
    with pytest.raises(InputError, match="Omega0"):
        simulate(ContinuousSMC(np.eye(3) * 0.1), ConstantAttitude(np.eye(3)), J=np.eye(3) * 0.1,
                 Omega0=[0, np.nan, 0], duration=0.1)


def test_divergence_is_a_status_keeps_the_log_and_exits_1(tmp_path, capsys):
    text = """
    [plant]
    J = [0.1, 0.1, 0.15]
    [initial]
    euler_zyx_deg = [0.0, 0.0, 40.0]
    [controller]
    type = "geometric_pd"
    [controller.gains]
    k_R = 1e4
    k_Omega = 1e3
    [simulation]
    integrator = "euler"
    dt = 1e-2
    duration = 5.0
    log_interval = 1e-2
    """
    code, err = run_text(tmp_path, capsys, text)
    assert code == 1
    assert any("diverged at t =" in line for line in err)
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["status"] == "diverged" and m["message"].startswith("diverged at t = ")
    rows = (tmp_path / "out" / "timeseries.csv").read_text().splitlines()
    assert len(rows) > 2  # what was computed before the blow-up is kept
