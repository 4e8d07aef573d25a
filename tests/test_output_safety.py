"""Every command writes only its own files: nothing is written through a symbolic link inside
--out (a link that took a listed file's place, a linked subfolder such as a sweep's `figures`, a
dangling link, a link planted at a temporary file's name), and a folder in use by another
so3control is refused at once."""

import json
import os
import subprocess
import textwrap

import numpy as np
import pytest

from so3control._files import FolderLock, Output, atomic_write_bytes
from so3control.cli import main
from so3control.loop.results import LogWriter
from tests import _specs
from tests._specs import CLI, FAST, wait_for

SWEEP, TUNE, SUITE = _specs.sweep(2), _specs.tune(), _specs.suite(0.02)


@pytest.fixture
def outside(tmp_path):
    """A folder outside every --out, with a file of the user's in it."""
    d = tmp_path / "outside"
    d.mkdir()
    (d / "mine.png").write_bytes(b"the user's own file")
    return d


def test_a_rerun_does_not_write_through_links_that_replaced_listed_files(tmp_path, outside, quiet, capsys):
    out = tmp_path / "o"
    assert main(["run", "paper", "--out", str(out), *FAST]) == 0
    listed = json.loads((out / "manifest.json").read_text())["files"]
    assert "error_angle.png" in listed and "fig1_e_R.png" in listed
    (out / "error_angle.png").unlink()
    (out / "error_angle.png").symlink_to(outside / "mine.png")  # to a file outside
    (out / "fig1_e_R.png").unlink()
    (out / "fig1_e_R.png").symlink_to(outside / "new.png")  # dangling
    assert main(["run", "paper", "--out", str(out), *FAST]) == 0
    assert (outside / "mine.png").read_bytes() == b"the user's own file"
    assert not (outside / "new.png").exists() and not (outside / "new.png").is_symlink()
    for name in ("error_angle.png", "fig1_e_R.png"):  # the links are gone, the figures are files of ours
        assert not (out / name).is_symlink() and (out / name).read_bytes()[:4] == b"\x89PNG"
    assert sorted(os.listdir(outside)) == ["mine.png"]


def test_an_unlisted_link_in_a_run_folder_is_refused_in_one_line(tmp_path, outside, quiet, capsys):
    out = tmp_path / "o"
    assert main(["run", "paper", "--out", str(out), *FAST, "--no-plots"]) == 0
    (out / "theorem1.png").symlink_to(outside / "new.png")  # not listed (written with --no-plots): dangling
    capsys.readouterr()
    assert main(["run", "paper", "--out", str(out), *FAST]) == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "symbolic link, theorem1.png" in err and "Traceback" not in err
    assert sorted(os.listdir(outside)) == ["mine.png"]


@pytest.mark.parametrize("folder", ["figures", "chunks"])
def test_a_sweeps_linked_subfolder_sends_nothing_outside(tmp_path, outside, folder, quiet, capsys):
    spec = tmp_path / "tiny.toml"
    spec.write_text(textwrap.dedent(SWEEP))
    out = tmp_path / "sw"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--no-plots"]) == 0
    real = out / folder
    if real.exists():
        for p in real.iterdir():
            (outside / p.name).write_bytes(p.read_bytes())  # the link's target holds what the folder held
            p.unlink()
        real.rmdir()
    if folder == "chunks":  # one chunk missing: a resume would compute it and write it through the link
        next(outside.glob("trials-*")).unlink()
    real.symlink_to(outside, target_is_directory=True)
    before = {p.name: p.read_bytes() for p in outside.iterdir()}
    capsys.readouterr()
    code = main(["sweep", str(spec), "--out", str(out), "--workers", "1"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("error:") == 1 and f"symbolic link, {folder}" in err
    assert {p.name: p.read_bytes() for p in outside.iterdir()} == before


@pytest.mark.parametrize("command, victim", [("compare", "results.csv"), ("tune", "best.toml"),
                                             ("sweep", "trials.parquet"), ("sweep --trial", "metrics.json"),
                                             ("sweep --trial", "error_angle.png")])
def test_a_rerun_of_each_command_never_writes_through_a_link_to_one_of_its_files(
        tmp_path, outside, command, victim, quiet, capsys):
    # run's case is above; every other command's folder: a file it wrote replaced by a link outside,
    # then the same command again. Either the link is replaced by a file of ours (Output: compare) or
    # the rerun is refused in one line (sweep, tune, sweep --trial); the user's file is never touched.
    spec = {"compare": SUITE, "tune": TUNE, "sweep": SWEEP, "sweep --trial": SWEEP}[command]
    (tmp_path / "spec.toml").write_text(textwrap.dedent(spec))
    out, spec = tmp_path / "o", str(tmp_path / "spec.toml")
    argv = {"compare": ["compare", spec, "--no-progress", "--workers", "1"],
            "tune": ["tune", spec, "--workers", "1", "--no-plots"],
            "sweep": ["sweep", spec, "--workers", "1", "--no-plots"],
            "sweep --trial": ["sweep", spec, "--trial", "1"]}[command] + ["--out", str(out)]
    assert main(argv) == 0
    (out / victim).unlink()
    (out / victim).symlink_to(outside / "mine.png")
    capsys.readouterr()
    code = main(argv)
    err = capsys.readouterr().err
    assert (outside / "mine.png").read_bytes() == b"the user's own file"
    assert sorted(os.listdir(outside)) == ["mine.png"]
    if code == 0:
        assert not (out / victim).is_symlink() and (out / victim).stat().st_size > 0
    else:
        assert code == 2 and err.count("error:") == 1 and f"symbolic link, {victim}" in err, err


def test_a_linked_subfolder_of_an_output_is_refused(tmp_path, outside):
    out = tmp_path / "o"
    o = Output(out, "fly --compare")
    (out / "logs").symlink_to(outside, target_is_directory=True)
    from so3control.exceptions import InputError

    with pytest.raises(InputError, match="symbolic link, logs"):
        o.write_text("logs/se3.parquet", "not a log")
    assert sorted(os.listdir(outside)) == ["mine.png"]


def test_an_atomic_write_never_opens_its_temporary_file_through_a_link(tmp_path, outside):
    out = tmp_path / "o"
    out.mkdir()
    (out / f".metrics.json.{os.getpid()}.part").symlink_to(outside / "planted")  # dangling
    atomic_write_bytes(out / "metrics.json", b"{}\n")
    assert not (outside / "planted").exists()
    assert not (out / "metrics.json").is_symlink() and (out / "metrics.json").read_bytes() == b"{}\n"
    assert sorted(os.listdir(out)) == ["metrics.json"]


def test_the_log_writer_never_writes_through_a_link_at_its_temporary_name(tmp_path, outside):
    out = tmp_path / "o"
    out.mkdir()
    (out / f".timeseries.csv.{os.getpid()}.tmp").symlink_to(outside / "mine.png")
    sink = LogWriter(out / "timeseries.csv")
    sink(("t", "x"), np.array([[0.0, 1.0], [0.1, 2.0]]))
    sink.close()
    assert (outside / "mine.png").read_bytes() == b"the user's own file"
    assert (out / "timeseries.csv").read_text().splitlines()[0] == '"t","x"'
    assert sorted(os.listdir(out)) == ["timeseries.csv"]


# -- one command at a time in a folder -------------------------------------------------------------


@pytest.mark.parametrize("command", ["run", "compare", "sweep", "sweep --trial", "report"])
def test_a_folder_in_use_is_refused_at_once_in_one_line(tmp_path, command, quiet, capsys):
    out = tmp_path / "o"
    spec = tmp_path / "tiny.toml"
    spec.write_text(textwrap.dedent(SWEEP))
    suite = tmp_path / "suite.toml"
    suite.write_text(SUITE)
    argv = {"run": ["run", "paper", "--out", str(out), *FAST, "--no-plots"],
            "compare": ["compare", str(suite), "--out", str(out), "--no-progress", "--workers", "1"],
            "sweep": ["sweep", str(spec), "--out", str(out), "--workers", "1", "--no-plots"],
            "sweep --trial": ["sweep", str(spec), "--trial", "1", "--out", str(out), "--no-plots"],
            "report": ["report", str(out)]}[command]
    if command == "report":
        assert main(["run", "paper", "--out", str(out), *FAST, "--no-plots"]) == 0
    out.mkdir(exist_ok=True)
    before = sorted(os.listdir(out))
    with FolderLock(out):  # as another so3control holds it
        capsys.readouterr()
        assert main(argv) == 2
        err = capsys.readouterr().err
    assert err.count("error:") == 1 and "Traceback" not in err
    assert f"`--out {out}` is in use by another so3control (pid {os.getpid()}); wait for it" in err
    assert sorted(os.listdir(out)) == sorted(set(before) | {".lock"})  # nothing else written
    assert main(argv) == 0  # once it is free


def test_two_runs_on_one_out_the_second_is_refused_naming_the_first(tmp_path, quiet, capsys):
    out = tmp_path / "o"
    proc = subprocess.Popen(CLI + ["run", "paper", "--out", str(out), "--duration", "60", "--no-plots"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: list(out.glob(".timeseries.csv.*.tmp")), proc)
        capsys.readouterr()
        assert main(["run", "paper", "--out", str(out), *FAST, "--no-plots"]) == 2
        err = capsys.readouterr().err
        assert f"is in use by another so3control (pid {proc.pid})" in err
        assert proc.poll() is None  # the first goes on
    finally:
        proc.kill()
        proc.communicate()
    assert main(["run", "paper", "--out", str(out), *FAST, "--no-plots"]) == 0  # kill -9 released the lock


def test_the_lock_file_does_not_make_a_folder_foreign(tmp_path, quiet):
    spec = tmp_path / "tiny.toml"
    spec.write_text(textwrap.dedent(SWEEP))
    for name in ("run", "sweep"):
        out = tmp_path / name
        out.mkdir()
        (out / ".lock").write_text("12345\n")  # left by a command that stopped before its first file
    assert main(["run", "paper", "--out", str(tmp_path / "run"), *FAST, "--no-plots"]) == 0
    assert main(["sweep", str(spec), "--out", str(tmp_path / "sweep"), "--workers", "1", "--no-plots"]) == 0
