"""A file from someone else runs no code it merely names (``so3control._trust``).

The rule, as the README states it: a file you are given can run only so3control's own components,
those of installed plugins (entry points ``so3control.<slot>``), and ``.py`` files in its own folder;
a ``.py`` file anywhere else runs only under ``--allow-code PATH``, and a ``module:Class`` that no
plugin declares is refused before anything is imported.

Every case here names a module or file whose top level writes a marker file: the marker must not
appear where the rule refuses, and must appear where it allows (so a test that passed only because
nothing could be imported would fail).
"""

import os
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest
import tomli_w

from so3control import _files
from so3control.cli import main
from so3control.exceptions import InputError
from so3control.loop import scenario as sc

ROOT = Path(__file__).resolve().parents[1]
MY_PD = ROOT / "examples" / "my_pd.py"
SHORT = {"simulation": {"integrator": "rk4", "dt": 1e-3, "duration": 0.05, "control": "continuous"}}


def _one_error(err: str) -> str:
    """The one error line of a command's stderr (warnings aside), with nothing else but warnings."""
    lines = [line for line in err.strip().splitlines() if not line.startswith("so3control: warning:")]
    assert len(lines) == 1 and lines[0].startswith("so3control: error:"), err
    return lines[0]


def _evil(folder: Path, name: str, marker: Path, body: str = "class X:\n    pass\n") -> Path:
    """A module whose import writes ``marker``."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.py"
    path.write_text(f"open({str(marker)!r}, 'w').write('ran')\n{body}")
    return path


def _scenario(path: Path, **sections) -> Path:
    """A short copy of the paper's scenario with ``sections`` replaced, written to ``path``."""
    raw = tomllib.loads(sc.builtin_text("paper"))
    raw.update(SHORT)
    raw.update(sections)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(tomli_w.dumps(raw))
    return path


SLOTS = {
    "controller": lambda t: {"controller": {"type": t}},
    "disturbance": lambda t: {"disturbance": [{"type": t}]},
    "reference": lambda t: {"reference": {"type": t}},
    "actuators": lambda t: {"actuators": {"type": t}},
    "sensors": lambda t: {"sensors": {"type": t}},
    "metric": lambda t: {"metric": [{"type": t}]},
    "integrator": lambda t: {"simulation": dict(SHORT["simulation"], integrator=t)},
}


@pytest.fixture
def importable(tmp_path, monkeypatch):
    """A folder on sys.path holding modules whose import writes a marker: importing one by name
    would run it, so only the rule stops it."""
    folder = tmp_path / "site"
    folder.mkdir()
    monkeypatch.syspath_prepend(str(folder))
    yield folder
    for name in [n for n, m in sys.modules.items() if str(folder) in str(getattr(m, "__file__", "") or "")]:
        del sys.modules[name]


@pytest.mark.parametrize("slot", sorted(SLOTS))
def test_a_module_no_plugin_declares_is_not_imported_in_any_slot(slot, importable, tmp_path, capsys):
    marker = tmp_path / "ran"
    _evil(importable, f"evil_{slot}", marker)
    f = _scenario(tmp_path / "s" / "evil.toml", **SLOTS[slot](f"evil_{slot}:X"))
    assert main(["run", str(f), "--out", str(tmp_path / "o"), "--no-plots"]) == 2
    assert "not imported" in _one_error(capsys.readouterr().err)
    assert not marker.exists() and f"evil_{slot}" not in sys.modules
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("name", ["antigravity:X", "this:X", "pip.__main__:X", "unittest.__main__:X", "__main__:X",
                                  "so3control.__main__:X", "venv.__main__:X", "http.server:X"])
def test_modules_that_act_on_import_are_refused_before_import(name, tmp_path, capsys):
    module = name.split(":")[0]
    was_imported = module in sys.modules
    f = _scenario(tmp_path / "evil.toml", controller={"type": name})
    assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
    out, err = capsys.readouterr()
    assert "Zen of Python" not in out and "not imported" in err
    assert was_imported or module not in sys.modules


def test_a_flight_names_no_module_in_its_trajectory_or_controllers(importable, tmp_path, capsys):
    pytest.importorskip("rotorpy")
    marker = tmp_path / "ran"
    _evil(importable, "evil_flight", marker)
    raw = tomllib.loads(_files.builtin_text("so3control.flights", "step", "flight"))
    for change in ({"trajectory": {"type": "evil_flight:X"}}, {"controller": [{"type": "evil_flight:X"}]},
                   {"trajectory": {"type": "rotorpy.trajectories.evil_flight:X"}}):
        f = tmp_path / "fl" / "evil.toml"
        f.parent.mkdir(exist_ok=True)
        f.write_text(tomli_w.dumps({**raw, **change}))
        assert main(["fly", str(f), "--out", str(tmp_path / "o")]) == 2
        assert "imported" in capsys.readouterr().err  # "not imported" / "nothing was imported"
        assert not marker.exists()


def test_so3controls_own_components_and_their_old_paths_still_load(tmp_path):
    for kind in ("so3control.components.controllers.geometric_pd:GeometricPD",
                 "so3control.controllers.geometric_pd:GeometricPD"):  # the old, flat path
        s = sc.load(_scenario(tmp_path / "own.toml", controller={"type": kind}))
        assert type(s.controller).__name__ == "GeometricPD"


# -- plugins: entry points ------------------------------------------------------------------------


def _plugin(site: Path, marker: Path, group: str = "so3control.controllers") -> None:
    """An installed distribution 'acme' (metadata on sys.path) whose entry point in ``group`` names
    acme_pd:AcmePD (Lee's PD of examples/my_pd.py), and a module of the same folder it does not name."""
    text = MY_PD.read_text().replace("class MyPD(", "class AcmePD(").replace('name = "my_pd"', 'name = "acme_pd"')
    (site / "acme_pd.py").write_text(f"open({str(marker)!r}, 'w').write('ran')\n{text}")
    dist = site / "acme-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: acme\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(f"[{group}]\nacme_pd = acme_pd:AcmePD\n")


def test_an_installed_plugins_controller_loads_by_its_entry_point(importable, tmp_path, quiet):
    marker = tmp_path / "ran"
    _plugin(importable, marker)
    s = sc.load(_scenario(tmp_path / "s" / "plugin.toml", controller={"type": "acme_pd:AcmePD", "preset": "default"}))
    assert marker.exists() and type(s.controller).__name__ == "AcmePD"
    assert s.run().success


def test_an_entry_point_of_another_slot_does_not_open_this_one(importable, tmp_path, capsys):
    marker = tmp_path / "ran"
    _plugin(importable, marker, group="so3control.disturbances")
    f = _scenario(tmp_path / "s" / "plugin.toml", controller={"type": "acme_pd:AcmePD"})
    assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "so3control.controllers" in capsys.readouterr().err and not marker.exists()


# -- a user's .py file: in the file's own folder, or allowed --------------------------------------


def _mine(folder: Path, stem: str, marker: Path | None = None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    text = MY_PD.read_text()
    if marker is not None:
        text = f"open({str(marker)!r}, 'w').write('ran')\n" + text
    path = folder / f"{stem}.py"
    path.write_text(text)
    return path


@pytest.fixture
def fresh_modules():
    """Forget the user modules a test loaded (each test names its own stems)."""
    before = set(sys.modules)
    yield
    for name in set(sys.modules) - before:
        if name.startswith("mine_") or name.startswith("outside_"):
            del sys.modules[name]


@pytest.mark.parametrize("how", ["absolute", "dotdot", "symlink", "home"])
def test_a_py_file_outside_the_files_folder_is_refused_before_it_runs(how, tmp_path, capsys, fresh_modules,
                                                                       monkeypatch):
    marker = tmp_path / "ran"
    outside = _mine(tmp_path / "elsewhere", f"outside_{how}", marker)
    folder = tmp_path / "shared"
    folder.mkdir()
    if how == "absolute":
        name = str(outside)
    elif how == "dotdot":
        name = f"../elsewhere/{outside.name}"
    elif how == "symlink":  # a link inside the folder to a file outside it
        (folder / "link.py").symlink_to(outside)
        name = "link.py"
    else:
        monkeypatch.setenv("HOME", str(tmp_path / "elsewhere"))
        name = f"~/{outside.name}"
    f = _scenario(folder / "s.toml", controller={"type": f"{name}:MyPD", "preset": "default"})
    assert main(["run", str(f), "--out", str(tmp_path / "o"), "--no-plots"]) == 2
    err = _one_error(capsys.readouterr().err)
    assert "outside the file's folder" in err and "--allow-code" in err
    assert not marker.exists()
    with pytest.raises(InputError, match="outside the file's folder"):
        sc.load(f)
    assert not marker.exists()


def test_allow_code_lets_a_trusted_folder_run(tmp_path, capsys, fresh_modules, quiet):
    marker = tmp_path / "ran"
    outside = _mine(tmp_path / "elsewhere", "outside_allowed", marker)
    f = _scenario(tmp_path / "shared" / "s.toml", controller={"type": f"{outside}:MyPD", "preset": "default"})
    argv = ["run", str(f), "--out", str(tmp_path / "o"), "--no-plots"]
    assert main(argv + ["--allow-code", str(tmp_path / "elsewhere")]) == 0
    assert marker.exists()
    assert main(["run", str(f), "--out", str(tmp_path / "o2"), "--no-plots"]) == 2  # the flag lasts one command
    assert "outside the file's folder" in capsys.readouterr().err


def test_a_py_file_is_found_beside_the_file_not_in_the_current_folder(tmp_path, monkeypatch, fresh_modules, quiet):
    folder = tmp_path / "project"
    _mine(folder / "laws", "mine_beside")
    f = _scenario(folder / "s.toml", controller={"type": "laws/mine_beside.py:MyPD", "preset": "default"})
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    _mine(elsewhere / "laws", "mine_beside_cwd")  # what the current folder would have given
    monkeypatch.chdir(elsewhere)
    s = sc.load(f)
    assert Path(sys.modules[type(s.controller).__module__].__file__) == folder / "laws" / "mine_beside.py"
    assert s.to_dict()["controller"]["type"] == f"{folder / 'laws' / 'mine_beside.py'}:MyPD"  # checked, absolute
    assert s.run().success


def test_a_sweeps_override_and_a_tunes_scenario_cannot_name_outside_code(tmp_path, fresh_modules):
    marker = tmp_path / "ran"
    outside = _mine(tmp_path / "elsewhere", "outside_sweep", marker)
    spec = tmp_path / "shared" / "sweep.toml"
    spec.parent.mkdir()
    spec.write_text(textwrap.dedent(f"""
        scenario = "paper"
        trials = 2
        [scenario_overrides]
        "controller.type" = "{outside}:MyPD"
    """))
    from so3control.apps import sweep as sw

    with pytest.raises(InputError, match="outside the file's folder"):
        sw.load(spec)
    grid = tmp_path / "shared" / "grid.toml"
    grid.write_text(textwrap.dedent(f"""
        scenario = "paper"
        [grid]
        "controller.type" = ["geometric_pd", "../elsewhere/{outside.name}:MyPD"]
    """))
    with pytest.raises(InputError, match="outside the file's folder"):
        sw.load(grid)
    assert not marker.exists()


def test_a_user_files_folder_is_on_the_import_path_only_while_it_is_imported(tmp_path, fresh_modules, quiet):
    folder = tmp_path / "laws"
    _mine(folder, "mine_path")
    (folder / "mine_helper.py").write_text("GAIN = 8.81\n")  # its own helper, imported at its top level
    path = folder / "mine_path.py"
    path.write_text("from mine_helper import GAIN\n" + path.read_text())
    s = sc.load(_scenario(folder / "s.toml", controller={"type": "mine_path.py:MyPD", "preset": "default"}))
    assert sys.modules["mine_path"].GAIN == 8.81
    assert str(folder) not in sys.path
    assert s.controller is not None


def test_a_user_file_with_an_installed_modules_name_is_refused(tmp_path, capsys):
    folder = tmp_path / "laws"
    marker = tmp_path / "ran"
    folder.mkdir()
    for name in ("json", "tabnanny"):  # imported already, and installed but not imported
        (folder / f"{name}.py").write_text(f"open({str(marker)!r}, 'w').write('ran')\n" + MY_PD.read_text())
        f = _scenario(folder / "s.toml", controller={"type": f"{name}.py:MyPD"})
        assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
        assert "rename" in _one_error(capsys.readouterr().err) and not marker.exists()
    assert "tabnanny" not in sys.modules


def test_a_file_beside_a_users_controller_shadows_no_installed_module(tmp_path):
    """A fresh process (pyarrow not yet imported): the Parquet log is written by the real pyarrow,
    although a `pyarrow.py` whose import writes a marker sits beside the user's controller."""
    folder = tmp_path / "laws"
    marker = tmp_path / "shadowed"
    _mine(folder, "mine_shadow")
    (folder / "pyarrow.py").write_text(f"open({str(marker)!r}, 'w').write('ran')\n")
    f = _scenario(folder / "s.toml", controller={"type": "mine_shadow.py:MyPD", "preset": "default"})
    code = ("import sys; from so3control.cli import main; "
            f"sys.exit(main(['run', {str(f)!r}, '--out', {str(tmp_path / 'o')!r}, '--no-plots', "
            "'--format', 'parquet']))")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(Path(__import__("so3control").__file__).parents[1])
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    assert not marker.exists() and (tmp_path / "o" / "timeseries.parquet").is_file()


def test_report_rebuilds_a_shared_tune_folder_without_running_its_py_files(tmp_path, capsys, fresh_modules, quiet):
    """A tune's folder keeps its spec; `so3control report` draws it again without loading the user's
    controller it names (the spec's .py file is changed to write a marker after the tune ran)."""
    pytest.importorskip("optuna")
    folder = tmp_path / "project"
    law = _mine(folder, "mine_tune")
    spec = folder / "tune.toml"
    spec.write_text(textwrap.dedent("""
        name = "mine"
        seed = 1
        samples = 1
        scenario = "paper"
        [scenario_overrides]
        "simulation.dt" = 2e-3
        "simulation.duration" = 1.0
        [controller]
        type = "mine_tune.py:MyPD"
        preset = "default"
        [[gain]]
        name = "k_R"
        low = 4.0
        high = 16.0
        [[objective]]
        metric = "rms_error_deg"
        statistic = "mean"
        [search]
        trials = 2
        batch = 2
        [validation]
        samples = 1
    """))
    out = tmp_path / "out"
    assert main(["tune", str(spec), "--out", str(out), "--workers", "1", "--no-plots"]) == 0
    marker = tmp_path / "ran"
    law.write_text(f"open({str(marker)!r}, 'w').write('ran')\n" + law.read_text())
    capsys.readouterr()
    assert main(["report", str(out)]) == 2
    assert "runs no .py file" in _one_error(capsys.readouterr().err) and not marker.exists()
    assert main(["report", str(out), "--allow-code", str(folder)]) == 0  # the user's own folder, trusted
