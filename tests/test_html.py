"""report.html without a browser: which directory is which, the page's contents, ``so3control
report``, the notebook view, and the error angle the figures draw (tests/test_browser.py opens the
pages in Chromium)."""

import json
import math
import warnings

import numpy as np
import pytest

pytest.importorskip("plotly")

from so3control import html  # noqa: E402
from so3control.cli import main  # noqa: E402
from so3control.exceptions import InputError  # noqa: E402
from so3control.results import SimulationResult  # noqa: E402


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("html") / "run"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the paper's printed gains and (35), as `run paper` warns
        assert main(["run", "paper", "--out", str(out), "--duration", "10.5", "--dt", "2e-3"]) == 0
    return out


def test_run_writes_report_html_listed_in_its_manifest(run_dir):
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert "report.html" in manifest["files"] and manifest["complete"]
    text = (run_dir / "report.html").read_text()
    from plotly.offline import get_plotlyjs

    assert text.count(get_plotlyjs()[:2000]) == 1  # plotly.js inlined once
    assert text.count("Plotly.newPlot") == 2  # the time series and the 3-D attitude
    assert "onset" in text and "t₃" in text  # the disturbance onset and Theorem 1's steps marked


def test_report_command_builds_the_page_again(run_dir, capsys):
    (run_dir / "report.html").unlink()
    assert main(["report", str(run_dir)]) == 0
    assert (run_dir / "report.html").stat().st_size > 1_000_000
    assert "report.html (run," in capsys.readouterr().out


def test_a_folder_of_something_else_is_refused_in_one_line(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="no manifest.json, sweep.json or tune.json"):
        html.kind_of(tmp_path)
    assert main(["report", str(tmp_path)]) == 2
    assert "error:" in capsys.readouterr().err


def test_the_notebook_view_carries_its_figures_and_plotly(run_dir):
    res = html.read_run(run_dir)
    out = res._repr_html_()
    assert out.count("Plotly.newPlot") == 2 and "plotly.js" in out[:3000].lower()


def _angle_result(theta):
    """Rows of t, e_R = (sin θ, 0, 0) and Ψ = 1 − cos θ (computed as 2 sin²(θ/2), exactly)."""
    theta = np.asarray(theta, float)
    data = np.column_stack([np.arange(len(theta)), np.sin(theta), 0 * theta, 0 * theta, 2 * np.sin(theta / 2) ** 2])
    return SimulationResult(("t", "eR_x", "eR_y", "eR_z", "psi"), data)


def test_the_error_angle_is_exact_from_1e_12_to_180_degrees():
    theta = np.radians([1e-12, 1e-9, 1e-6, 38.2, 90.0, 179.0, 180.0])
    got = _angle_result(theta).error_angle_deg
    assert np.allclose(got, np.degrees(theta), rtol=1e-9, atol=1e-12)
    # arccos(1 − Ψ), the former formula, loses everything below about 1e-6°
    assert math.degrees(math.acos(1 - 2 * math.sin(1e-10 / 2) ** 2)) == 0.0
