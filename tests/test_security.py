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


def _axis(i: int, n: int = 100) -> str:
    """np.array of n ones along axis i of 5 (1 on the others): five of them broadcast to n**5 entries."""
    inner = "1.0"
    for d in reversed(range(5)):
        inner = "[" + ", ".join([inner] * (n if d == i else 1)) + "]"
    return f"np.array({inner})"


# name -> (the file's body before `quad_params`, the line the refusal names)
PARAM_BOMBS = {
    "a hexadecimal power": ("x = 0x10 ** 0xffffff\n", 1),
    "a tower of powers": ("x = 2 ** 10 ** 10\n", 1),
    "a shift": ("x = 1 << 10 ** 9\n", 1),
    "a long literal's power": (f"x = 0x{'f' * 900_000} ** 64\n", 1),  # 3.6 M bits ** 64: minutes unbounded
    "a product of long literals": (f"a = 0x{'f' * 300_000}\nb = a * a * a * a\n", 1),
    "a string repeated": ("x = 'a' * 10 ** 10\n", 1),
    "np.ones of a repeated shape": ("import numpy as np\nx = np.ones((100,) * 5)\n", 2),
    "np.zeros": ("import numpy as np\nx = np.zeros((10**6, 10**6))\n", 2),
    "a broadcast of five vectors": ("import numpy as np\n" + "".join(f"a{i} = {_axis(i)}\n" for i in range(5))
                                    + "x = a0 * a1 * a2 * a3 * a4\n", 7),  # 75 GiB
    "a doubling list": ("x0 = [1.0]\n" + "".join(f"x{i + 1} = [x{i}, x{i}]\n" for i in range(60)), 20),
    "np.array of a doubling list": ("import numpy as np\nx0 = []\n"
                                    + "".join(f"x{i + 1} = [x{i}, x{i}]\n" for i in range(60))
                                    + "a = np.array(x60)\n", 21),
    "many large arrays": ("import numpy as np\n"
                          f"r = {_axis(0, 1000)}\nc = {_axis(1, 1000)}\nm = r * c\n"
                          + "".join(f"m{i} = m * 1.0\n" for i in range(300)), 13),  # 300 x 8 MB
    "a deep list": ("x0 = 1.0\n" + "".join(f"x{i + 1} = [x{i}]\n" for i in range(2000)), 34),
}

_BOMB_RUNNER = """
import json, resource, sys, time
from pathlib import Path
resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))  # 2 GiB: an allocation beyond fails here, not the machine
from so3control.apps._paramfile import read_quad_params
out = {}
for path in sys.argv[1:]:
    t = time.perf_counter()
    try:
        read_quad_params(Path(path))
        kind, msg = "read", ""
    except Exception as e:
        kind, msg = type(e).__name__, str(e)
    out[path] = (kind, msg, time.perf_counter() - t)
print(json.dumps(out))
"""


def test_the_parameter_reader_bounds_every_number_and_array_before_computing_it(tmp_path):
    import json
    import subprocess
    import sys

    paths = {}
    for i, (name, (body, _)) in enumerate(PARAM_BOMBS.items()):
        paths[name] = tmp_path / f"bomb{i}_params.py"
        paths[name].write_text(body + "quad_params = {}\n")
    p = subprocess.run([sys.executable, "-c", _BOMB_RUNNER, *map(str, paths.values())],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout)
    for name, (_, line) in PARAM_BOMBS.items():
        kind, msg, seconds = got[str(paths[name])]
        assert kind == "InputError", (name, kind, msg)
        assert msg.startswith(f"`vehicle.params`: {paths[name]}") and "\n" not in msg, (name, msg)
        assert f"line {line}:" in msg, (name, msg)
        assert "bound of" in msg or "not read as code" in msg, (name, msg)
        assert seconds < 1.0, (name, seconds)
    assert sum(s for _, _, s in got.values()) < 3.0


def test_the_parameter_reader_names_each_bound(tmp_path):
    from so3control.apps import _paramfile

    p = tmp_path / "q_params.py"
    for body, words in [("x = 2 ** 1024\n", ["line 1", "2**1023", "a float can hold"]),
                        (f"x = {hex(2**1023 + 1)}\n", ["line 1", "1,024 bits", "2**1023"]),
                        ("import numpy as np\na = " + _axis(0, 1000) + "\nb = " + _axis(1, 1001) + "\nc = a * b\n",
                         ["line 4", "(1000, 1001, 1, 1, 1)", "1,000,000 entries in one value"]),
                        ("x = [[" + "[" * 40 + "]" * 40 + "]]\n", ["line 1", "nested", "32 levels"])]:
        p.write_text(body + "quad_params = {}\n")
        with pytest.raises(InputError) as e:
            _paramfile.read_quad_params(p)
        assert all(w in str(e.value) for w in words), (body[:40], str(e.value))
    p.write_text("import numpy as np\nx = 2 ** 1023\n"  # just within the bounds: read
                 "quad_params = {'n': x, 'v': " + _axis(0, 1000) + " * " + _axis(1, 990) + "}\n")
    qp = _paramfile.read_quad_params(p)
    assert qp["n"] == 2**1023 and qp["v"].shape == (1000, 990, 1, 1, 1)


NO_BODY = "is not a rigid body's inertia.*no principal moment exceeds the sum of the other two"


@pytest.mark.parametrize("J", [[0.1, 0.1, 0.3], [0.3, 0.1, 0.1], [[1.0, 0.9, 0.0], [0.9, 1.0, 0.0], [0.0, 0.0, 0.5]]])
def test_an_inertia_no_rigid_body_has_is_refused(J, tmp_path, capsys):
    """Principal moments (eigenvalues: the third J has diagonal 1, 1, 0.5 and moments 0.1, 0.5, 1.9)
    that break the triangle inequality, as the plant's J, the controller's model and from the CLI."""
    from so3control.loop import scenario as sc

    with pytest.raises(InputError, match="`plant.J` " + NO_BODY):
        sc.Scenario.from_dict({"plant": {"J": J}})
    with pytest.raises(InputError, match="`controller.J` " + NO_BODY):
        sc.Scenario.from_dict({"plant": {"J": [0.1, 0.1, 0.15]}, "controller": {"J": J}})
    f = tmp_path / "s.toml"
    f.write_text(f"[plant]\nJ = {J}\n")
    assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "plant.J" in err and "sum of the other two" in err and err.count("\n") == 1, err
    for body in ([0.1, 0.1, 0.15], [1.0, 1.0, 2.0],  # the paper's body; a flat plate (the equality)
                 [1.43e-5, 1.43e-5, 2.89e-5]):  # RotorPy's Crazyflie: a flat body measured 1.05 % over
        np.testing.assert_array_equal(sc.Scenario.from_dict({"plant": {"J": body}}).J, np.diag(body))


def test_a_vehicle_file_with_an_impossible_inertia_is_refused(flight, tmp_path):
    import tomli_w
    from rotorpy.vehicles.crazyflie_params import quad_params

    qp = {k: ({r: p.tolist() for r, p in v.items()} if isinstance(v, dict) else
              v.tolist() if isinstance(v, np.ndarray) else v) for k, v in quad_params.items()}
    qp["Izz"] = 1.0e-4  # kg·m²: Ixx + Iyy = 2.86e-5
    (tmp_path / "quad.toml").write_text(tomli_w.dumps(qp))
    (tmp_path / "quad.py").write_text(f"quad_params = {qp!r}\n")
    for name in ("quad.toml", "quad.py"):
        with pytest.raises(InputError, match="`vehicle inertia.*` " + NO_BODY):
            flight.from_dict({"vehicle": {"params": str(tmp_path / name)}, "controller": LEVANT})


def test_a_sweep_draws_only_rigid_bodies(monkeypatch):
    """Per-axis scales of the paper's J = diag(0.1, 0.1, 0.15) in [0.5, 1.5] can draw moments with
    1.5 · 0.15 > 0.5 · (0.1 + 0.1): such scales are drawn again, so every trial runs a body; a draw
    still no body after MAX_J_DRAWS tries is an `invalid` trial, with the reason, not a run."""
    from so3control.apps.sweep import runner, sampling
    from so3control.apps.sweep import spec as sweep_spec

    sw = sweep_spec.from_dict({"scenario": "paper", "trials": 40, "seed": 3,
                               "param": [{"key": "plant.J", "dist": "scale_per_axis", "low": 0.5, "high": 1.5}]})

    def bodies():
        out = []
        for k in range(sw.n_trials):
            _, _, kw = sw.prepare(k)
            lam = np.linalg.eigvalsh(kw["J"])
            out.append(lam[2] <= 1.02 * (lam[0] + lam[1]))
        return np.array(out)

    scales = np.array([[sw.draw(k)[0][f"plant.J_scale_{a}"] for a in "xyz"] for k in range(sw.n_trials)])
    assert bodies().all() and np.all((scales >= 0.5) & (scales <= 1.5)) and np.ptp(scales) > 0.5
    monkeypatch.setattr(sampling, "MAX_J_DRAWS", 1)
    impossible = np.flatnonzero(~bodies())
    assert 0 < len(impossible) < sw.n_trials
    row = runner.run_trial(sw, int(impossible[0])).row
    assert row["status"] == "invalid" and not row["success"]
    assert "no principal moment exceeds the sum of the other two" in row["message"]


@pytest.mark.parametrize("grid, field", [
    ('"initial.angle_deg" = ["abc"]', "grid.initial.angle_deg"),  # was a ValueError traceback
    ('"initial.angle_deg" = ["10"]', "grid.initial.angle_deg"),  # was read as 10 degrees
    ('"plant.J" = "abc"', "plant.J"),
    ('"controller.gains.k_o" = "abc"', "grid.controller.gains.k_o"),
    ('"controller.gains.k_o" = ["abc", "def"]', "grid.controller.gains.k_o"),
    ('"simulation.dt" = ["1e-3"]', "grid.simulation.dt"),
])
def test_a_sweep_grid_of_strings_where_numbers_are_wanted_is_one_line(grid, field, tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(f'scenario = "paper"\nrepeats = 1\n[grid]\n{grid}\n')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--no-plots"]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if not line.startswith("so3control: warning:")]
    assert len(err) == 1 and err[0].startswith("so3control: error:") and f"`{field}`" in err[0], err
    assert not (tmp_path / "o").exists()
