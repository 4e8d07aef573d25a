"""Nothing a file can say runs code or writes outside `--out`.

A flight's trajectory may name only a RotorPy trajectory class or a subclass of
`so3control.apps.flight.Trajectory`; a vehicle parameter file is read as data, never run; labels become
file names inside the output folder; `/` and "" are refused as `--out` by every command.
"""

import os
from pathlib import Path

import numpy as np
import pytest

from so3control import _files
from so3control.cli import main, writable_out
from so3control.exceptions import InputError

LEVANT = [{"type": "continuous_smc", "preset": "levant", "label": "levant"}]


@pytest.fixture
def flight():
    pytest.importorskip("rotorpy")
    from so3control.apps import flight as F

    return F


@pytest.mark.parametrize("callable_name", ["os:system", "subprocess:call", "builtins:exec", "os.path:join",
                                           "rotorpy.trajectories.hover_traj:np", "shutil:rmtree"])
def test_a_flight_trajectory_cannot_name_an_arbitrary_callable(flight, tmp_path, callable_name):
    marker = tmp_path / "ran"
    raw = {"trajectory": {"type": callable_name, "params": {"command": f"touch {marker}", "path": str(marker),
                                                               "source": f"open({str(marker)!r}, 'w')"}},
           "controller": LEVANT}
    with pytest.raises(InputError, match="trajectory.type"):
        flight.from_dict(raw)
    assert not marker.exists()


def test_a_flight_file_naming_os_system_runs_nothing_from_the_cli(flight, tmp_path, capsys):
    marker = tmp_path / "ran"
    f = tmp_path / "evil.toml"
    f.write_text(f'[trajectory]\ntype = "os:system"\n[trajectory.params]\ncommand = "touch {marker}"\n'
                 '[[controller]]\ntype = "continuous_smc"\n')
    assert main(["fly", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "trajectory.type" in capsys.readouterr().err
    assert not marker.exists()


def test_a_user_trajectory_subclass_is_allowed(flight, tmp_path):
    (tmp_path / "my_traj.py").write_text(
        "import numpy as np\nfrom so3control.apps.flight import Trajectory\n"
        "class Still(Trajectory):\n"
        "    def __init__(self, z=0.0):\n        self.z = z\n"
        "    def update(self, t):\n"
        "        z3 = np.zeros(3)\n"
        "        return dict(x=np.array([0.0, 0.0, self.z]), x_dot=z3, x_ddot=z3, x_dddot=z3, x_ddddot=z3,\n"
        "                    yaw=0.0, yaw_dot=0.0, yaw_ddot=0.0)\n"
        "class NotOne:\n    def update(self, t):\n        return {}\n")
    fl = flight.from_dict({"trajectory": {"type": f"{tmp_path / 'my_traj.py'}:Still", "params": {"z": 0.1}},
                           "controller": LEVANT, "simulation": {"duration": 0.1, "startup": 0.05}})
    res = flight.fly(fl)
    assert res.success
    np.testing.assert_allclose(res.vec("x_ref")[-1], [0.0, 0.0, 0.1])
    with pytest.raises(InputError, match="not a subclass of so3control.apps.flight.Trajectory"):
        flight.from_dict({"trajectory": {"type": f"{tmp_path / 'my_traj.py'}:NotOne"}, "controller": LEVANT})


def test_a_python_parameter_file_is_read_as_data_not_run(flight, tmp_path):
    from rotorpy.vehicles import crazyflie_params, hummingbird_params

    from so3control.apps._paramfile import read_quad_params

    for mod in (crazyflie_params, hummingbird_params):  # RotorPy's own files read, equal to importing them
        qp = read_quad_params(Path(mod.__file__))
        assert qp.keys() == mod.quad_params.keys()
        for k, v in mod.quad_params.items():
            if isinstance(v, dict):
                for r, pos in v.items():
                    np.testing.assert_array_equal(qp[k][r], pos)
            else:
                np.testing.assert_array_equal(qp[k], v)
    marker = tmp_path / "ran"
    for body in (f"import os\nos.system('touch {marker}')\nquad_params = {{}}\n",
                 f"quad_params = {{'mass': __import__('os').system('touch {marker}')}}\n",
                 f"import numpy as np\nquad_params = {{'mass': np.save('{marker}', 1)}}\n",
                 f"def f():\n    open('{marker}', 'w')\nquad_params = {{}}\n",
                 f"quad_params = [open('{marker}', 'w') for _ in 'a']\n"):
        path = tmp_path / "evil_params.py"
        path.write_text(body)
        with pytest.raises(InputError, match="vehicle.params.*not read as code"):
            flight.from_dict({"vehicle": {"params": str(path)}, "controller": LEVANT})
        assert not marker.exists() and not (tmp_path / "ran.npy").exists()


@pytest.mark.parametrize("label", ["../../escaped", "/abs/x", "..", "a/../../b", ".hidden", "x y"])
def test_safe_names_stay_in_their_folder(tmp_path, label):
    name = _files.safe_name(label)
    assert "/" not in name and not name.startswith(".") and name
    assert (tmp_path / f"{name}_error.png").resolve().parent == tmp_path.resolve()


def test_labels_that_would_share_a_file_are_refused():
    with pytest.raises(InputError, match="would write the same files"):
        _files.distinct_names(["a/b", "a_b"], "scenario")
    assert _files.distinct_names(["paper", "sat"], "scenario") == {"paper": "paper", "sat": "sat"}


def test_a_suite_label_cannot_write_outside_out(tmp_path):
    suite = tmp_path / "s.toml"
    suite.write_text('[[controller]]\ntype = "geometric_pd"\n[[scenario]]\nname = "paper"\nlabel = "../../escaped"\n'
                     'overrides = { "simulation.duration" = 0.02, "simulation.dt" = 1e-3 }\n')
    out = tmp_path / "a" / "b" / "out"
    assert main(["compare", str(suite), "--out", str(out), "--no-progress"]) == 0
    outside = [p for p in tmp_path.rglob("*") if p.is_file() and out not in p.parents and p != suite]
    assert outside == []
    assert (out / "escaped_error.png").is_file()


def test_two_suite_scenarios_with_one_file_name_are_refused(tmp_path, capsys):
    suite = tmp_path / "s.toml"
    suite.write_text('[[controller]]\ntype = "geometric_pd"\n'
                     '[[scenario]]\nname = "paper"\nlabel = "a/b"\n[[scenario]]\nname = "paper"\nlabel = "a_b"\n')
    assert main(["compare", str(suite), "--out", str(tmp_path / "o")]) == 2
    assert "would write the same files" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("out", ["", "   ", "/"])
def test_root_and_empty_out_are_refused(out):
    with pytest.raises(InputError, match="--out"):
        writable_out(out)


@pytest.mark.parametrize("argv", [["run", "paper"], ["compare", "standard"], ["sweep", "paper_large_angles"],
                                  ["tune", "paper_differentiator"], ["reproduce"], ["fly", "hover_payload"]])
@pytest.mark.parametrize("out", ["", "/"])
def test_every_command_refuses_root_and_empty_out_before_work(argv, out, capsys, tmp_path, monkeypatch):
    if argv[0] == "fly":
        pytest.importorskip("rotorpy")
    if argv[0] == "tune":
        pytest.importorskip("optuna")
    monkeypatch.chdir(tmp_path)
    before = set(os.listdir("/"))
    assert main([*argv, "--out", out]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and err.count("\n") == 1, err  # checked before the file is read
    assert set(os.listdir("/")) == before and os.listdir(tmp_path) == []


def test_fly_out_is_checked_before_flying(flight, tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["fly", "hover_payload", "--out", str(f)]) == 2
    assert "is an existing file" in capsys.readouterr().err
