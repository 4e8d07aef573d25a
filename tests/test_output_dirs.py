"""Results folders of the one-shot commands: marked complete last, a rerun replaces the earlier
run's files and says when it was incomplete, other folders are not written into; a full disk is
one line and exit 3 (not the divergence code 1), with no partial file left."""

import json
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from so3control._files import Output
from so3control.cli import EXIT_IO, main
from so3control.exceptions import InputError

SUITE = """
[[controller]]
type = "geometric_pd"
[[scenario]]
name = "paper"
label = "{label}"
overrides = {{ "simulation.duration" = 0.02, "simulation.dt" = 1e-3 }}
"""


def manifest(out: Path) -> dict:
    return json.loads((out / "manifest.json").read_text())


def test_a_folder_is_complete_only_at_the_end_and_a_rerun_replaces_its_files(tmp_path):
    out = tmp_path / "o"
    o = Output(out, "compare")
    o.write_text("a_error.png", "old figure")
    assert manifest(out) == {**manifest(out), "complete": False, "files": ["a_error.png"]}
    o.close()  # killed here (its lock goes with the process): the rerun says the folder was incomplete
    # and removes what the earlier run wrote
    with pytest.warns(UserWarning, match="incomplete `compare`"):
        o2 = Output(out, "compare")
    assert not (out / "a_error.png").exists()
    o2.write_text("b_error.png", "new")
    o2.done()
    assert manifest(out)["complete"] is True and manifest(out)["files"] == ["b_error.png"]
    Output(out, "compare")  # a complete earlier run: replaced without a warning
    assert not (out / "b_error.png").exists()


def test_other_results_and_foreign_files_are_not_overwritten(tmp_path):
    out = tmp_path / "o"
    Output(out, "run").done()
    with pytest.raises(InputError, match="holds other results than a `compare`"):
        Output(out, "compare")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    with pytest.raises(InputError, match="not empty and holds no results"):
        Output(mine, "run")
    assert (mine / "notes.txt").read_text() == "keep"


def test_compare_rerun_after_a_kill_leaves_no_stale_figures(tmp_path):
    suite = tmp_path / "s.toml"
    suite.write_text(SUITE.format(label="first"))
    out = tmp_path / "cmp"
    assert main(["compare", str(suite), "--out", str(out), "--no-progress"]) == 0
    assert (out / "first_error.png").exists() and manifest(out)["complete"]
    suite.write_text(SUITE.format(label="second"))
    assert main(["compare", str(suite), "--out", str(out), "--no-progress"]) == 0
    assert not (out / "first_error.png").exists() and (out / "second_error.png").exists()


@pytest.fixture
def tiny_disk(tmp_path):
    """A 64 KiB tmpfs (root can mount one here; elsewhere the tests are skipped, saying why)."""
    mnt = tmp_path / f"tiny-{uuid.uuid4().hex[:6]}"
    mnt.mkdir()
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)], capture_output=True, text=True)
    if p.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({p.stderr.strip() or 'not root'})")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_a_full_disk_is_one_line_exit_3_and_no_part_file(tiny_disk, capsys):
    out = tiny_disk / "run"
    code = main(["run", "paper", "--out", str(out), "--duration", "2", "--dt", "1e-3", "--no-plots"])
    err = capsys.readouterr().err
    assert code == EXIT_IO == 3
    assert err.count("error:") == 1 and "No space left on device" in err  # (and the paper's own warnings)
    assert [p.name for p in out.rglob("*") if "part" in p.name] == []
    assert manifest(out)["complete"] is False  # whatever was written is not taken for a result


def test_compare_on_a_full_disk_is_exit_3_too(tiny_disk, tmp_path, capsys):
    suite = tmp_path / "s.toml"
    suite.write_text(SUITE.format(label="x"))
    code = main(["compare", str(suite), "--out", str(tiny_disk / "cmp"), "--no-progress"])
    assert code == EXIT_IO
    err = capsys.readouterr().err
    assert "No space left on device" in err and err.count("error:") == 1


def test_the_cli_in_a_subprocess_prints_one_line(tiny_disk):
    p = subprocess.run([sys.executable, "-m", "so3control.cli", "run", "paper", "--out", str(tiny_disk / "r"),
                        "--duration", "2", "--dt", "1e-3", "--no-plots"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 3, p.stderr
    assert "Traceback" not in p.stderr and "No space left on device" in p.stderr
