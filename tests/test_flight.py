"""Flight files and `so3control fly`: both vehicles fly, outputs are written, bad files get one line."""

import json

import numpy as np
import pytest

pytest.importorskip("rotorpy")

from so3control.apps import flight as F  # noqa: E402
from so3control.cli import main  # noqa: E402
from so3control.exceptions import InputError  # noqa: E402

LEVANT = [{"type": "continuous_smc", "preset": "levant", "label": "levant"}]


def test_every_builtin_flight_loads_on_both_vehicles():
    names = F.builtin_names()
    assert {"circle", "circle_wind", "circle_drag", "step", "hover_payload", "lissajous"} <= set(names)
    for name in names:
        for vehicle in ("crazyflie", "hummingbird"):
            fl = F.load(name).with_changes(vehicle=vehicle)
            assert fl.vehicle == vehicle and fl.controllers[0].preset == "levant"


@pytest.mark.parametrize("vehicle", ["crazyflie", "hummingbird"])
def test_both_vehicles_fly_the_circle_with_the_levant_preset(vehicle):
    """2.5 s of the circle (1 s start-up): the levant law tracks SE3's R_d far tighter than SE3."""
    fl = F.load("circle").with_changes(vehicle=vehicle, duration=2.5)
    lev = F.fly(fl, "levant")
    se3 = F.fly(fl, "se3")
    assert lev.success and se3.success
    assert lev.metrics["attitude_rms_deg"] < 0.01
    assert lev.metrics["attitude_rms_deg"] < 0.01 * se3.metrics["attitude_rms_deg"]
    assert lev.metrics["position_rms_mm"] < 5.0
    assert lev.metrics["saturation_time_s"] == 0.0


def test_payload_torque_estimated_and_rejected_on_the_hummingbird():
    fl = F.from_dict({
        "vehicle": {"name": "hummingbird"}, "trajectory": {"type": "hover"},
        "disturbance": [{"type": "constant", "value": [0.5, -0.3, 0.2], "onset": 0.3, "scale": "inertia"}],
        "controller": LEVANT, "simulation": {"duration": 3.0, "startup": 2.2}})
    lev, se3 = F.fly(fl), F.fly(fl, "se3")
    assert lev.success and se3.success
    alpha = np.trace(fl.J) / 0.35
    np.testing.assert_allclose(lev.vec("d")[-1], alpha * np.array([0.5, -0.3, 0.2]), rtol=1e-12)
    assert lev.metrics["dhat_error_rms"] < 0.05 * lev.metrics["disturbance_rms"]
    assert lev.metrics["attitude_rms_deg"] < 0.1 * se3.metrics["attitude_rms_deg"]


def test_cli_fly_writes_log_metrics_and_figures(tmp_path):
    out = tmp_path / "fly"
    assert main(["fly", "hover_payload", "--out", str(out), "--duration", "1.0", "--vehicle", "hummingbird"]) == 0
    for f in ("timeseries.parquet", "metrics.json", "path3d.png", "errors.png", "rotor_speeds.png", "dhat.png"):
        assert (out / f).is_file(), f
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "ok" and m["vehicle"] == "hummingbird" and m["controller"] == "levant"
    import pyarrow.parquet as pq

    table = pq.read_table(out / "timeseries.parquet")
    want = {"t", "e_x_x", "attitude_error_deg", "quat_xyzw_w", "rotor_speed_1", "dhat_x", "d_x", "Omega_d_x"}
    assert want <= set(table.column_names)


def test_cli_fly_compare_writes_one_table(tmp_path):
    flight = tmp_path / "f.toml"
    flight.write_text('[vehicle]\nname = "hummingbird"\n[trajectory]\ntype = "circle"\n'
                      '[[controller]]\ntype = "continuous_smc"\npreset = "levant"\n'
                      '[simulation]\nduration = 1.0\nstartup = 0.5\n')
    out = tmp_path / "cmp"
    assert main(["fly", str(flight), "--compare", "--out", str(out), "--no-plots"]) == 0
    rows = (out / "results.csv").read_text().splitlines()
    assert rows[0].startswith("flight,vehicle,controller,status,position_rms_mm")
    assert [r.split(",")[2] for r in rows[1:]] == ["se3", "continuous_smc/levant"]
    report = (out / "report.md").read_text()
    assert "| se3 | ok |" in report and "Where SE3 is better" in report


def test_cli_lists_and_shows_flights(capsys):
    assert main(["flights"]) == 0
    assert "circle_drag" in capsys.readouterr().out
    assert main(["show", "circle"]) == 0
    assert 'type = "circle"' in capsys.readouterr().out
    assert main(["show", "paper"]) == 0  # scenarios still show
    assert "[plant]" in capsys.readouterr().out


@pytest.mark.parametrize("text, message", [
    ('[vehicle]\naeroo = true\n', "unknown key `vehicle.aeroo`; did you mean `aero`?"),
    ('[trajectory]\ntype = "circel"\n', "did you mean 'circle'?"),
    ('[trajectory]\ntype = "circle"\nradius = 1.0\nfreq = 0.2\n', "did you mean `freq_hz`?"),
    ('[vehicle]\nname = "crazyflie"\n[wind]\ntype = "constant"\nvelocity = [1, 0, 0]\n', "set `vehicle.aero = true`"),
    ('[vehicle]\nname = "crazyfly"\n', "did you mean 'crazyflie'?"),
    ('[[controller]]\ntype = "continuous_smc"\npreset = "levnt"\n', "unknown preset 'levnt'"),
    ('[[controller]]\ntype = "continuous_smc"\ngains = { k_0 = 1.0 }\n', "did you mean 'k_o'?"),
    ('[[controller]]\ntype = "continuous_smc"\nrate = "flatness"\n', "did you mean `rates`?"),
    ('[[disturbance]]\ntype = "constant"\nvalue = [1, 0, 0]\nscale = "mass"\n', "`disturbance[0].scale`"),
    ('[simulation]\nduraton = 3.0\n', "did you mean `duration`?"),
    ('[simulation]\nduration = 2.0\nstartup = 3.0\n', "`simulation.startup` must lie in [0, duration"),
    ('name = "x"\n[trajectory\n', "is not valid TOML"),
])
def test_bad_flight_files_get_one_line(tmp_path, capsys, text, message):
    body = text if "[[controller]]" in text else text + '\n[[controller]]\ntype = "continuous_smc"\n'
    path = tmp_path / "bad.toml"
    path.write_text(body)
    with pytest.raises(InputError, match=None) as e:
        F.load(str(path))
    assert message in str(e.value)
    assert main(["fly", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("so3control: error:") and "\n" not in err and message in err


def test_dryden_wind_without_torch_names_the_fix():
    """RotorPy 3.0's Dryden module imports torch at the top; without it, one line says so."""
    try:
        import torch  # noqa: F401

        pytest.skip("torch is installed: the Dryden wind flies")
    except ImportError:
        pass
    with pytest.raises(InputError, match="pip install torch"):
        F.from_dict({"vehicle": {"aero": True}, "wind": {"type": "dryden"}, "controller": LEVANT})


def test_any_rotorpy_trajectory_by_module_and_class():
    fl = F.from_dict({"trajectory": {"type": "rotorpy.trajectories.hover_traj:HoverTraj",
                                     "params": {"x0": [0.1, 0.0, 0.2]}},
                      "controller": LEVANT, "simulation": {"duration": 0.2, "startup": 0.1}})
    res = F.fly(fl)
    assert res.success
    np.testing.assert_allclose(res.vec("x_ref")[-1], [0.1, 0.0, 0.2])
    with pytest.raises(InputError, match="has no 'Nope'"):
        F.from_dict({"trajectory": {"type": "rotorpy.trajectories.hover_traj:Nope"}, "controller": LEVANT})


def test_vehicle_from_a_parameter_file(tmp_path):
    """A .toml with RotorPy's quad_params keys (here the Crazyflie's, 20 % heavier) flies."""
    from rotorpy.vehicles.crazyflie_params import quad_params

    lines = []
    for k, v in quad_params.items():
        if k == "rotor_pos":
            continue
        lines.append(f"{k} = {list(map(float, v)) if isinstance(v, np.ndarray) else v!r}")
    lines.append("[rotor_pos]")
    lines += [f"{k} = {list(map(float, v))}" for k, v in quad_params["rotor_pos"].items()]
    path = tmp_path / "heavy_cf.toml"
    path.write_text("\n".join(lines).replace(f"mass = {quad_params['mass']!r}", f"mass = {1.2 * quad_params['mass']!r}")
                    + "\n")
    fl = F.from_dict({"vehicle": {"params": str(path)}, "controller": LEVANT,
                      "simulation": {"duration": 0.3, "startup": 0.1}})
    assert fl.vehicle == "heavy_cf" and fl.quad_params["mass"] == pytest.approx(0.036)
    res = F.fly(fl)
    assert res.success and res.metrics["position_peak_mm"] < 1.0
    path.write_text("mass = 0.03\n")
    with pytest.raises(InputError, match="the parameters lack"):
        F.from_dict({"vehicle": {"params": str(path)}, "controller": LEVANT})


def test_unknown_controller_label_and_missing_flight(tmp_path, capsys):
    assert main(["fly", "circle", "--out", str(tmp_path), "--controller", "levnt"]) == 2
    assert "did you mean 'levant'?" in capsys.readouterr().err
    assert main(["fly", "circel", "--out", str(tmp_path)]) == 2
    assert "did you mean 'circle'?" in capsys.readouterr().err


def test_a_flight_flies_a_users_controller_and_a_files_controller(tmp_path):
    """`[[controller]]` takes a user's 'file.py:Class' and `from` a tune's best.toml: both fly the same
    law as the built-in table they name, bit for bit (the same gains reach the same adapter)."""
    import shutil
    from pathlib import Path

    shutil.copy(Path(__file__).parents[1] / "examples" / "my_pd.py", tmp_path / "my_pd_flight.py")
    best = tmp_path / "best.toml"
    best.write_text('[controller]\ntype = "continuous_smc"\npreset = "levant"\ngains = { k_o = 6.0 }\n')
    sim = {"duration": 0.3, "startup": 0.1}
    fl = F.from_dict({"trajectory": {"type": "hover"}, "simulation": sim, "controller": [
        {"type": f"{tmp_path / 'my_pd_flight.py'}:MyPD", "label": "mine"},
        {"type": "geometric_pd", "label": "builtin"},
        {"from": str(best), "label": "tuned"},
        {"type": "continuous_smc", "preset": "levant", "gains": {"k_o": 6.0}, "label": "by hand"}]})
    assert [c.type for c in fl.controllers][2] == "continuous_smc" and fl.controllers[2].gains == {"k_o": 6.0}
    runs = {c.label: F.fly(fl, c.label) for c in fl.controllers}
    assert all(r.success for r in runs.values())
    np.testing.assert_allclose(runs["mine"].vec("tau_cmd"), runs["builtin"].vec("tau_cmd"), rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(runs["tuned"].data[:, 1:], runs["by hand"].data[:, 1:])
    # the file's gains may be overridden; its type and preset may not be given beside `from`
    over = F.from_dict({"simulation": sim, "controller": [{"from": str(best), "gains": {"k_o": 9.0}}]})
    assert over.controllers[0].gains == {"k_o": 9.0}
    with pytest.raises(InputError, match=r"controller\[0\]`: give `preset` or `from`"):
        F.from_dict({"controller": [{"from": str(best), "preset": "paper"}]})
    with pytest.raises(InputError, match=r"controller\[0\].from`: .*no \[controller\] table"):
        (tmp_path / "empty.toml").write_text("name = 'x'\n")
        F.from_dict({"controller": [{"from": str(tmp_path / "empty.toml")}]})
    with pytest.raises(InputError, match=r"`controller\[1\].type`: no file"):
        F.from_dict({"controller": [{"type": "geometric_pd"}, {"type": "nowhere.py:X"}]})


def test_a_flight_result_has_the_shape_of_a_run_result():
    """to_arrow, to_pandas-free plot into given axes, the package's status vocabulary with a message,
    and a user's own open pyplot figure survives a flight."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from so3control.loop.results import STATUSES

    mine = plt.figure()
    fl = F.from_dict({"trajectory": {"type": "hover"}, "controller": LEVANT,
                      "simulation": {"duration": 0.2, "startup": 0.1}})
    res = F.fly(fl)
    assert plt.fignum_exists(mine.number)
    plt.close(mine)
    assert res.status in STATUSES and res.status == "ok" and res.message == "completed"
    table = res.to_arrow()
    assert table.column_names == list(res.columns) and table.num_rows == len(res.t)
    np.testing.assert_array_equal(table.column("attitude_error_deg").to_numpy(), res.column("attitude_error_deg"))
    from matplotlib.figure import Figure

    ax = Figure().add_subplot()
    assert res.plot("tau_cmd", ax=ax) is ax and len(ax.lines) == 3
    assert len(res.plot().lines) == 1
    with pytest.raises(InputError, match="no quantity 'tau' in a flight's log; did you mean"):
        res.plot("tau")


def test_a_lost_flight_is_diverged_with_a_message():
    """No feedback against a torque: status "diverged" (the vocabulary), the reason in `message`."""
    fl = F.from_dict({"trajectory": {"type": "hover"}, "simulation": {"duration": 1.0, "startup": 0.1},
                      "disturbance": [{"type": "constant", "value": [0.5, 0.0, 0.0], "scale": "inertia"}],
                      "controller": [{"type": "open_loop", "label": "no feedback"}]})
    res = F.fly(fl)
    assert res.status == "diverged" and not res.success
    assert "attitude error above 90°" in res.message or "RotorPy stopped" in res.message or "non-finite" in res.message


def test_a_flight_comparison_returns_its_rows_and_shows_its_page(tmp_path):
    """`flight.compare` returns what `compare.run_suite` returns: the rows, the folder, and in a
    notebook the figures of its report page."""
    from so3control.apps.compare import Comparison

    fl = F.from_dict({"trajectory": {"type": "hover"}, "controller": LEVANT,
                      "simulation": {"duration": 0.3, "startup": 0.1}})
    rows = F.compare(fl, tmp_path / "cmp")
    assert isinstance(rows, Comparison) and rows.out == tmp_path / "cmp"
    assert [r["controller"] for r in rows] == ["se3", "levant"]
    page = rows._repr_html_()
    assert "plotly" in page.lower() and "levant" in page
