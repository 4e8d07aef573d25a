"""report.html without a browser: which directory is which, the page's contents, ``so3control
report``, the notebook view, and the error angle the figures draw (tests/test_browser.py opens the
pages in Chromium)."""

import json
import math
import os
import re
import warnings

import numpy as np
import pytest

pytest.importorskip("plotly")

from so3control.apps import html  # noqa: E402
from so3control.cli import main  # noqa: E402
from so3control.exceptions import InputError  # noqa: E402
from so3control.loop.results import SimulationResult  # noqa: E402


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


def _plotlyjs_copies(text: str) -> int:
    from plotly.offline import get_plotlyjs

    return text.count(get_plotlyjs()[:2000])


def test_the_notebook_view_carries_plotly_js_once_per_session(run_dir):
    res = html.read_run(run_dir)
    html.notebook_reset()  # as a fresh kernel
    first, second = res._repr_html_(), res._repr_html_()
    assert _plotlyjs_copies(first) == 1 and _plotlyjs_copies(second) == 0
    assert len(second) < 2_000_000 < len(first)
    for out in (first, second):
        assert out.count("Plotly.newPlot") == 2  # the time series and the 3-D attitude, as on its page
        assert "<html" not in out and "<body" not in out
    ids = [i for o in (first, second) for i in re.findall(r'<div id="([^"]+)" class="plotly-graph-div"', o)]
    assert len(ids) == len(set(ids)) == 4  # two outputs in one notebook page: no id twice
    html.notebook_reset()
    assert _plotlyjs_copies(res._repr_html_()) == 1  # carried again after a reset


def test_the_notebook_view_scopes_its_style_to_itself(run_dir):
    html.notebook_reset()
    out = html.read_run(run_dir)._repr_html_()
    root = re.search(r'<div id="(so3c-[0-9a-f]+)" class="so3control-report">', out).group(1)
    css = re.search(r"<style>(.*?)</style>", out, re.S).group(1)
    selectors = [sel.strip() for rule in css.split("}") if "{" in rule for sel in rule.split("{")[0].split(",")]
    assert selectors and all(sel.startswith(f"#{root}") for sel in selectors)  # the notebook's own page untouched


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    from tests import _tiny_results

    return _tiny_results.make(tmp_path_factory.mktemp("tiny"), kinds=("compare", "sweep", "fly"))


def test_compare_sweep_and_flight_results_show_their_report_pages_figures(tiny, tmp_path):
    from so3control.apps import compare, sweep
    from so3control.apps.flight import FlightResult

    html.notebook_reset()
    shown = []
    rows = compare.Comparison([{"controller": "x"}], tiny["compare"])
    summary = html.Summary({"out": str(tiny["sweep"])})
    assert rows == [{"controller": "x"}] and summary["out"] == str(tiny["sweep"])  # still a list, a dict
    for obj, d in ((rows, tiny["compare"]), (summary, tiny["sweep"])):
        out = obj._repr_html_()
        shown.append(out)
        page = (d / "report.html").read_text()
        assert out.count("Plotly.newPlot") == page.count("Plotly.newPlot") > 0
    m = json.loads((tiny["fly"] / "metrics.json").read_text())
    flight = html.report._read_flight(tiny["fly"], "timeseries.parquet", m["controller"], m)
    assert isinstance(flight, FlightResult)
    out = flight._repr_html_()
    shown.append(out)
    assert out.count("Plotly.newPlot") == (tiny["fly"] / "report.html").read_text().count("Plotly.newPlot") == 3
    assert [_plotlyjs_copies(o) for o in shown] == [1, 0, 0]
    # what the package's functions return (tune.run returns the same Summary)
    spec = sweep.load(tiny["sweep"].parent / "tiny_sweep.toml")
    again = sweep.run(spec, tiny["sweep"], workers=1, report=False, stream=open(os.devnull, "w"))
    assert isinstance(again, html.Summary) and "Plotly.newPlot" in again._repr_html_()


def test_a_comparison_returns_rows_that_show_themselves(tmp_path):
    from so3control.apps import compare

    suite = compare.suite_from_dict({
        "name": "two", "controller": [{"type": "geometric_pd"}],
        "scenario": [{"name": "paper", "overrides": {"simulation.duration": 1.0, "simulation.dt": 5e-3}}]},
        tmp_path, "two")
    rows = compare.run_suite(suite, tmp_path / "cmp", progress=False, workers=1)
    assert isinstance(rows, compare.Comparison) and rows.out == tmp_path / "cmp" and len(rows) == 1
    assert rows[0]["controller"] == "geometric_pd" and "Plotly.newPlot" in rows._repr_html_()


def test_the_sweep_page_carries_each_number_once_not_a_hover_text_per_trial(tiny):
    from so3control.apps.sweep import rerun_command
    from so3control.apps.sweep.report import N_WORST

    text = (tiny["sweep"] / "report.html").read_text()
    manifest = json.loads((tiny["sweep"] / "sweep.json").read_text())
    spec_arg = manifest.get("spec_arg") or manifest["name"]
    # the commands of the scatter come from one template; the worst trials' table writes its own
    parts = html.report.command_template(spec_arg, tiny["sweep"])
    for k in (0, 7, 23, 10_000):
        assert str(k).join(parts) == rerun_command(spec_arg, k, tiny["sweep"])
    assert text.count("--trial") <= N_WORST + 1
    assert "initial_error_deg = " not in text  # the hover is built in the browser (test_browser checks it)


def test_packed_columns_round_trip():
    from so3control.apps.html.page import packed_column

    def unpack(p, n):
        import base64

        if "const" in p:
            return np.full(p["n"], np.nan if p["const"] is None else p["const"])
        for key, dtype in (("f32", "<f4"), ("i32", "<i4"), ("i64", "<i8"), ("u8", "<u1")):
            if key in p:
                return np.frombuffer(base64.b64decode(p[key]), dtype)
        return np.asarray(p["cat"])[np.frombuffer(base64.b64decode(p["codes"]), "<i4")]

    cols = {"f": np.array([0.1, np.nan, -3e-9, 1e30]), "seed": np.array([7049807287812353940, 1, -5]),
            "k": np.array([0, 1, 2**31 - 1]), "b": np.array([True, False, True]),
            "s": np.array(["ok", "diverged", "ok"], dtype=object), "c": np.full(3, 1.5), "n": np.full(3, np.nan)}
    for name, v in cols.items():
        got = unpack(packed_column(v), len(v))
        if v.dtype.kind == "f":
            np.testing.assert_allclose(got, v, rtol=1e-7)
        else:
            assert list(got) == list(v), name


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


def test_a_scenarios_own_metrics_and_what_ran_appear_in_the_summary_line_and_the_run_page(tmp_path, capsys):
    """`[[metric]]` results (in metrics.json) in `run`'s summary line and the run page's table, and
    metrics.json's "components" as a table of what ran in each slot (issue 25, newcomer: reports)."""
    from so3control.cli import main as cli_main
    from so3control.loop import scenario as sc

    spec = tmp_path / "own.toml"
    spec.write_text(sc.load("paper").to_toml() + '\n[[metric]]\ntype = "time_above"\nthreshold_deg = 5.0\n')
    out = tmp_path / "o"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert cli_main(["run", str(spec), "--out", str(out), "--duration", "2", "--dt", "2e-3"]) == 0
    summary = [line for line in capsys.readouterr().out.splitlines() if "final error" in line][0]
    value = json.loads((out / "metrics.json").read_text())["time_above_5_deg"]
    assert f"time_above_5_deg {value:.3g} s" in summary
    page = (out / "report.html").read_text()
    assert "<th class=\"\">time_above_5_deg [s]</th>" in page
    assert f'data-v="{float(value)!r}"' in page
    assert "<th class=\"text\">what ran</th>" in page
    assert "<td class=\"text\">sensors</td><td class=\"text\">Sensors (ideal)</td>" in page
    assert "continuous_smc (preset paper)" in page


@pytest.fixture(scope="module")
def reproduce_dir(tmp_path_factory):
    from tests import _tiny_results

    return _tiny_results.make(tmp_path_factory.mktemp("reproduce"), kinds=("reproduce",))["reproduce"]


def test_the_reproduce_page_renders_code_spans_and_lists_every_file(reproduce_dir):
    """The page's markdown code spans (`paper`) are code, not backticks; its files list holds the
    files of paper/ and levant/ too, each linked by its relative path (issue 25, newcomer: reports)."""
    page = (reproduce_dir / "report.html").read_text()
    assert '<h2 id="s2">Preset <code>paper</code></h2>' in page
    assert "<th class=\"text\"><code>levant</code> gains</th>" in page
    body = page.split("<body>", 1)[1]
    shown = re.sub(r"<script>.*?</script>", "", body, flags=re.S)
    assert "`" not in shown  # no backtick left in the page's text
    files = shown.split(">Files</h2>", 1)[1]
    for name in ("claims.json", "manifest.json", "paper/metrics.json", "paper/timeseries.csv",
                 "levant/metrics.json", "levant/timeseries.csv"):
        assert f'<a href="{name}">{name}</a>' in files, name
    assert "report.html" not in files


def test_the_animation_slider_is_numbered_in_round_seconds(run_dir):
    res = html.read_run(run_dir)
    from so3control.apps.html import figures

    fig = figures.attitude_animation(res)
    labels = [float(s.label) for s in fig.layout.sliders[0].steps]
    assert labels[0] == 0.0 and labels[-1] == pytest.approx(res.t[-1], abs=0.1)
    step = labels[1] - labels[0]
    assert step in (0.05, 0.1, 0.2, 0.5, 1.0)  # a round step: 0, 0.1, 0.2, ... seconds
    np.testing.assert_allclose(np.diff(labels), step, atol=1e-9)
    assert fig.layout.sliders[0].currentvalue.suffix == " s"
    t_frames = [float(f.layout.title.text.split("t = ")[1].split(" s")[0]) for f in fig.frames]
    np.testing.assert_allclose(t_frames, labels, atol=0.01)  # each frame shows the time its label says


def test_theorem1_png_keeps_its_t_labels_apart_above_the_curves(run_dir):
    """theorem1.png's t₁, t₂, t₃ (and t₁', t₂', t₃') labels: above the axes (no curve nor line runs
    through one), no two overlapping, none under the title (issue 25, newcomer: reports)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from so3control.apps.plotting import plot_proof

    ax = plot_proof(html.read_run(run_dir), title="run")
    fig = ax.figure
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    labels = [a for a in ax.texts if a.get_text().startswith("$t_")]
    assert len(labels) >= 3  # t₁, t₂, t₃ (a paper-preset run re-converges after the end of this one)
    boxes = [a.get_window_extent(r) for a in labels]
    top = ax.get_window_extent(r).y1
    assert all(b.y0 >= top for b in boxes)  # outside the data area
    for i in range(len(boxes)):
        for j in range(i):
            assert not boxes[i].overlaps(boxes[j]), (labels[i].get_text(), labels[j].get_text())
    title = ax.title.get_window_extent(r)
    assert all(not b.overlaps(title) for b in boxes)
    plt.close(fig)


@pytest.fixture(scope="module")
def tune_dir(tmp_path_factory):
    from tests import _tiny_results

    return _tiny_results.make(tmp_path_factory.mktemp("tune"), kinds=("tune",))["tune"]


def _figures(page: str) -> list[dict]:
    """The Plotly figures of a page, from their JSON in the drawing scripts."""
    return [json.loads(m) for m in re.findall(r"var fig = (\{.*?\});\n", page)]


def test_the_tune_page_is_titled_by_its_spec_and_numbers_every_candidate(tune_dir):
    """The tune page's title is the spec's name (not the folder's); its history figure numbers
    each feasible candidate by its own number, as the text's "(candidate N)" and trials.parquet do
    (issue 25, newcomer: reports)."""
    import optuna

    from so3control.apps.html import report
    from so3control.apps.tune.outputs import candidates
    from so3control.apps.tune.spec import from_normalized

    tune = from_normalized(json.loads((tune_dir / "tune.json").read_text())["spec"])
    st = tune.studies[0]
    study = optuna.load_study(study_name=st.label, storage=report._study_storage(tune_dir))
    cands = candidates(study, st)
    ok = [c for c in cands if c["number"] % 3 == 1]  # as if the others broke a constraint
    feasible = report._feasible_study(tune, st, ok)
    drawn = [t.number for t in feasible.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert drawn == [c["number"] for c in ok] == [1, 4, 7, 10]  # the figures' "Trial N" is candidate N
    fig = optuna.visualization.plot_optimization_history(feasible, target=lambda t: t.values[0], target_name="rms")
    assert sorted(x for tr in fig.data if tr.mode == "markers" for x in tr.x) == [1, 4, 7, 10]
    page = (tune_dir / "report.html").read_text()
    assert "<title>Tuning tiny_tune</title>" in page and "<h1>Tuning tiny_tune</h1>" in page


def test_the_tune_page_draws_validation_on_a_log_axis_when_it_spans_decades(tune_dir, tmp_path):
    import shutil

    d = tmp_path / "tune"
    shutil.copytree(tune_dir, d)
    v = json.loads((d / "validation.json").read_text())
    per = v["geometric_pd"]["validation"]
    linear = [f for f in _figures(html.render(d)) if "validation on" in f["layout"]["title"]["text"]][0]
    assert linear["layout"]["yaxis"].get("type") != "log"
    per["start"]["per_sample"]["rms_error_deg"] = [30.0, 0.01]  # 3.5 decades
    (d / "validation.json").write_text(json.dumps(v))
    fig = [f for f in _figures(html.render(d)) if "validation on" in f["layout"]["title"]["text"]][0]
    assert fig["layout"]["yaxis"]["type"] == "log"
    assert html.report.spans_decades([1.0, 150.0]) and not html.report.spans_decades([1.0, 50.0])
    assert not html.report.spans_decades([0.0, 1e-3, 10.0])  # a zero has no place on a log axis
