"""Every command's "wrote ..." line lists only files that are there (issue 25: `tune` printed
"wrote best.toml" when no candidate was feasible and it wrote none)."""

import re
import textwrap
from pathlib import Path

import pytest

from so3control.cli import main
from tests import _specs
from tests._specs import FAST

SWEEP, SUITE = _specs.sweep(8), _specs.suite(0.05)
TUNE = _specs.tune(feasible=False)  # no candidate can be feasible: no best.toml


def listed(stdout: str, out: Path) -> list[Path]:
    """The paths a command's "wrote" (and export's "exported ...:") lines name."""
    paths = []
    for line in stdout.splitlines():
        if line.startswith("wrote "):
            text = re.split(r" \(|; ", line[len("wrote "):])[0]  # not "(1.2 s, ...)", "; build with ..."
            base, _, names = text.rpartition(": ") if ": " in text else ("", "", text)
        elif line.startswith("exported "):
            base, names = str(out), line.rpartition(": ")[2]
        else:
            continue
        for name in re.split(r", | and ", names):
            if name not in ("plots", "figures", "report.html and figures"):
                paths.append(Path(base, name) if base else Path(name))
    return paths


COMMANDS = {
    "run": lambda d, out: ["run", "paper", *FAST, "--out", str(out)],
    "run --no-plots": lambda d, out: ["run", "paper", *FAST, "--no-plots", "--out", str(out)],
    "sweep": lambda d, out: ["sweep", str(d / "spec.toml"), "--workers", "1", "--out", str(out)],
    "sweep --trial": lambda d, out: ["sweep", str(d / "spec.toml"), "--trial", "1", "--out", str(out)],
    "tune": lambda d, out: ["tune", str(d / "spec.toml"), "--workers", "1", "--no-plots", "--out", str(out)],
    "compare": lambda d, out: ["compare", str(d / "spec.toml"), "--no-progress", "--workers", "1", "--out", str(out)],
    "report": lambda d, out: ["report", str(out)],
    "export": lambda d, out: ["export", "paper", "--target", "c", "--out", str(out)],
    "fly": lambda d, out: ["fly", "hover_payload", "--duration", "0.5", "--vehicle", "hummingbird", "--no-plots",
                           "--out", str(out)],
}
SPECS = {"sweep": SWEEP, "sweep --trial": SWEEP, "tune": TUNE, "compare": SUITE}


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_file_a_command_says_it_wrote_is_there(tmp_path, command, quiet, capsys):
    if command == "fly":
        pytest.importorskip("rotorpy")
    if command in SPECS:
        (tmp_path / "spec.toml").write_text(textwrap.dedent(SPECS[command]))
    out = tmp_path / "o"
    if command == "report":
        assert main(["run", "paper", *FAST, "--no-plots", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(COMMANDS[command](tmp_path, out)) in (0, 1)
    stdout = capsys.readouterr().out
    paths = listed(stdout, out)
    assert paths, stdout
    missing = [str(p) for p in paths if not p.exists()]
    assert not missing, f"said written, not there: {missing}\n{stdout}"
    if command == "tune":
        assert "no feasible candidate" in stdout and not (out / "best.toml").exists()


def test_sweep_trial_with_no_plots_names_no_earlier_figure(tmp_path, quiet, capsys):
    (tmp_path / "spec.toml").write_text(textwrap.dedent(SWEEP))
    out = tmp_path / "o"
    argv = ["sweep", str(tmp_path / "spec.toml"), "--trial", "1", "--out", str(out)]
    assert main(argv) == 0
    assert any(p.suffix == ".png" for p in listed(capsys.readouterr().out, out))
    assert main([*argv, "--no-plots"]) == 0
    stdout = capsys.readouterr().out
    assert [p.name for p in listed(stdout, out)] == ["trial.parquet", "metrics.json", "timeseries.csv"], stdout
