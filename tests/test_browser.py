"""report.html of every kind, and a page of the documentation, opened in a real browser (Debian's
headless Chromium driven by Selenium through chromium-driver), with the network off.

Checked: nothing in a page is fetched (no http(s) script or style sheet; the browser is offline);
no error in the console; every figure drew its traces with their points; a click on a legend
entry hides its trace; the animation's slider turns the body; the sweep's scatter changes its axes
and hovers each trial's rerun command; a metrics table sorts. Screenshots go to the test's tmp
folder (``pytest --basetemp DIR`` keeps them where you say)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
if CHROMIUM is None or DRIVER is None:
    pytest.skip("no chromium and chromium-driver installed (apt-get install chromium chromium-driver)",
                allow_module_level=True)
webdriver = pytest.importorskip("selenium.webdriver", reason="selenium not installed (pip install selenium)")
from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402

from tests import _tiny_results  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXTERNAL = re.compile(r"""<(?:script|link|img|iframe)\b[^>]*\b(?:src|href)\s*=\s*["']?\s*(?:https?:)?//""", re.I)

# per figure: its id, its traces' types and how many points each drew (plotly's own count)
FIGURES_JS = """
return Array.from(document.querySelectorAll('.plotly-graph-div')).map(function (gd) {
  return {id: gd.id, traces: (gd._fullData || []).map(function (t) {
    var n = t._length;
    if (n === undefined || n === null) { n = (t.x || t.y || t.z || t.values || []).length; }
    return {type: t.type, points: n, visible: t.visible};
  })};
});
"""
RENDERED_JS = ("var g = document.querySelectorAll('.plotly-graph-div'); return g.length > 0 && "
               "Array.from(g).every(function (d) { return d._fullLayout !== undefined; });")


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    return _tiny_results.make(tmp_path_factory.mktemp("results"))


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--no-first-run", "--window-size=1300,1100",
                f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(DRIVER), options=options)
    driver.set_page_load_timeout(120)
    # the network off: the pages must work from file:// alone
    driver.execute_cdp_cmd("Network.enable", {})
    driver.execute_cdp_cmd("Network.emulateNetworkConditions", {"offline": True, "latency": 0,
                                                                 "downloadThroughput": 0, "uploadThroughput": 0})
    yield driver
    driver.quit()


def open_page(driver, path: Path, shot: Path | None = None) -> list:
    """Load ``path`` (file://), wait for every figure to be drawn; return its console errors."""
    driver.get_log("browser")  # drop what an earlier page logged
    driver.get(path.resolve().as_uri())
    deadline = time.time() + 60
    while not driver.execute_script(RENDERED_JS):
        assert time.time() < deadline, f"{path}: the figures were not drawn within 60 s"
        time.sleep(0.2)
    time.sleep(0.5)
    if shot is not None:
        height = driver.execute_script("return document.body.scrollHeight")
        driver.set_window_size(1300, min(max(height, 800), 7000))
        driver.save_screenshot(str(shot))
        driver.set_window_size(1300, 1100)
    return [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]


KINDS = ("run", "reproduce", "compare", "sweep", "tune", "fly", "fly --compare")
EXPECTED_FIGURES = {"run": 2, "reproduce": 4, "compare": 1, "sweep": 2, "tune": 4, "fly": 3, "fly --compare": 3}


@pytest.mark.parametrize("kind", KINDS)
def test_report_opens_offline_and_draws_every_figure(kind, results, browser, tmp_path):
    page = results[kind] / "report.html"
    text = page.read_text()
    assert not EXTERNAL.search(text), f"{kind}: the page fetches {EXTERNAL.search(text).group(0)!r}"
    assert text.count("Plotly.newPlot") == EXPECTED_FIGURES[kind]
    errors = open_page(browser, page, tmp_path / f"{kind.replace(' --', '-')}.png")
    assert errors == [], errors
    figures = browser.execute_script(FIGURES_JS)
    assert len(figures) == EXPECTED_FIGURES[kind]
    for fig in figures:
        assert fig["traces"], f"{kind}: figure {fig['id']} has no trace"
        for tr in fig["traces"]:
            assert tr["points"] and tr["points"] > 0, f"{kind}: figure {fig['id']}: a {tr['type']} trace has no point"


def test_a_legend_click_hides_the_controller(results, browser):
    open_page(browser, results["compare"] / "report.html")
    gd = browser.find_element(By.CSS_SELECTOR, ".plotly-graph-div")
    before = browser.execute_script("return arguments[0]._fullData.map(t => t.visible)", gd)
    assert all(v is True for v in before)
    toggles = gd.find_elements(By.CSS_SELECTOR, "g.legend .traces .legendtoggle")
    assert len(toggles) == 3  # one entry per controller for both panels
    ActionChains(browser).move_to_element(toggles[1]).click().perform()
    time.sleep(0.6)  # plotly waits for a double click before acting on a single one
    after = browser.execute_script("return arguments[0]._fullData.map(t => t.visible)", gd)
    names = browser.execute_script("return arguments[0]._fullData.map(t => t.name)", gd)
    hidden = {n for n, v in zip(names, after) if v == "legendonly"}
    assert hidden == {names[2]} and after.count("legendonly") == 2  # its error and its torque curves


def test_the_slider_turns_the_body(results, browser, tmp_path):
    open_page(browser, results["run"] / "report.html")
    gd = browser.find_elements(By.CSS_SELECTOR, ".plotly-graph-div")[1]
    tip = "var t = arguments[0]._fullData[0]; return [t.x[1], t.y[1], t.z[1], arguments[0]._fullLayout.title.text];"
    start = browser.execute_script(tip, gd)
    rail = gd.find_element(By.CSS_SELECTOR, ".slider-rail-rect")
    ActionChains(browser).move_to_element_with_offset(rail, int(0.05 * rail.size["width"]), 0).click().perform()
    time.sleep(1.0)
    moved = browser.execute_script(tip, gd)
    browser.save_screenshot(str(tmp_path / "slider.png"))
    assert moved[3] != start[3] and "t = 0 s" not in moved[3]
    assert max(abs(a - b) for a, b in zip(moved[:3], start[:3])) > 1e-3, (start, moved)


def test_the_sweep_scatter_changes_axes_and_hovers_the_rerun_command(results, browser):
    """The hover and the commands are built in the browser from the packed columns: each point's
    hover is its own trial's (its row of trials.parquet) and its command is ``rerun_command``'s."""
    import json

    import pyarrow.parquet as pq

    from so3control.apps.sweep import rerun_command

    d = results["sweep"]
    table = pq.read_table(d / "trials.parquet").to_pydict()
    manifest = json.loads((d / "sweep.json").read_text())
    open_page(browser, d / "report.html")
    gd = browser.find_element(By.ID, "sweep-scatter")
    rows = browser.execute_script("return arguments[0]._fullData.map(t => Array.from(t.customdata))", gd)
    texts = browser.execute_script("return arguments[0]._fullData.map(t => Array.from(t.text))", gd)
    names = browser.execute_script("return arguments[0]._fullData.map(t => t.name)", gd)
    assert names[-1] == "the 10 worst (table below)" and set(names[:-1]) <= {"success", "failure"}
    assert sorted(k for r in rows[:-1] for k in r) == list(range(len(table["trial"])))  # every trial once
    for trace_rows, trace_texts in zip(rows, texts):
        for k, text in list(zip(trace_rows, trace_texts))[:5]:
            trial = table["trial"][k]
            assert text.startswith(f"<b>trial {trial}</b>: {table['status'][k]}")
            assert f"seed = {table['seed'][k]:,}" in text
            assert f"initial_error_deg = {table['initial_error_deg'][k]:.4g}" in text
            assert text.endswith(rerun_command(manifest.get("spec_arg") or manifest["name"], trial, d))
    browser.execute_script("var s = document.getElementById('scatter-x'); s.value = 'effort'; "
                           "s.dispatchEvent(new Event('change'));")
    time.sleep(0.5)
    after = browser.execute_script("return Array.from(arguments[0]._fullData[0].x)", gd)
    title = browser.execute_script("return arguments[0]._fullLayout.xaxis.title.text", gd)
    assert title == "effort"
    assert after == pytest.approx([table["effort"][k] for k in rows[0]], rel=1e-6)  # float32 in the page


def test_the_marks_labels_cover_no_panel_title(results, browser):
    """The onset and t₁, t₂, t₃ labels stand in a strip above the first panel, its title above them."""
    open_page(browser, results["run"] / "report.html")
    boxes = browser.execute_script("""
        var gd = document.querySelectorAll('.plotly-graph-div')[0];
        return Array.from(gd.querySelectorAll('g.annotation')).map(function (g) {
          var r = g.getBoundingClientRect(); return [g.textContent, r.left, r.top, r.right, r.bottom]; });""")
    marks = [b for b in boxes if b[0] in ("onset", "t₁", "t₂", "t₃", "t₁'", "t₂'", "t₃'")]
    titles = [b for b in boxes if b[0].startswith("attitude error angle")]
    assert any(b[0] == "onset" for b in marks) and len(titles) == 1

    def overlap(a, b):
        return a[1] < b[3] and b[1] < a[3] and a[2] < b[4] and b[2] < a[4]

    assert not [(m[0], t[0]) for m in marks for t in titles if overlap(m, t)]
    assert not [(a[0], b[0]) for i, a in enumerate(marks) for b in marks[i + 1:] if overlap(a, b)]


def test_notebook_outputs_share_one_plotly_js_offline(results, browser, tmp_path):
    """Three results shown in one notebook page: the first output carries plotly.js, the others
    use it; every figure draws, nothing is fetched, the tables sort once per click, and an output
    without plotly.js in the page says so instead of failing."""
    from so3control.apps import html
    from so3control.apps.compare import Comparison

    html.notebook_reset()
    res = html.read_run(results["run"])
    outputs = [res._repr_html_(), Comparison([], results["compare"])._repr_html_(),
               html.Summary({"out": str(results["sweep"])})._repr_html_()]
    page = tmp_path / "notebook.html"
    page.write_text('<!DOCTYPE html><html><head><meta charset="utf-8"></head><body>'
                    + "".join(f'<div class="output">{o}</div>' for o in outputs) + "</body></html>")
    assert not EXTERNAL.search(page.read_text())
    errors = open_page(browser, page, tmp_path / "notebook.png")
    assert errors == [], errors
    figures = browser.execute_script(FIGURES_JS)
    assert len(figures) == 2 + 1 + 2 and all(f["traces"] for f in figures)
    # the comparison's scenario table (its first: who wins where)
    compare_output = browser.find_elements(By.CSS_SELECTOR, "div.output")[1]
    table = compare_output.find_elements(By.CSS_SELECTOR, "table.data.sortable")[1]
    table.find_elements(By.CSS_SELECTOR, "th")[2].click()
    values = [float(td.get_attribute("data-v")) for td in table.find_elements(By.CSS_SELECTOR, "tbody td:nth-child(3)")]
    assert values == sorted(values)  # sorted once: a second listener would have reversed it
    alone = tmp_path / "alone.html"  # a later output whose plotly.js carrier is gone
    alone.write_text('<!DOCTYPE html><html><head><meta charset="utf-8"></head><body>' + outputs[1] + "</body></html>")
    browser.get(alone.as_uri())
    time.sleep(0.5)
    assert "notebook_reset" in browser.find_element(By.CSS_SELECTOR, ".plotly-graph-div").text


def test_a_metrics_table_sorts_and_marks_the_best(results, browser):
    open_page(browser, results["compare"] / "report.html")
    table = browser.find_elements(By.CSS_SELECTOR, "table.data.sortable")[1]  # the scenario's (0: who wins)
    assert table.find_elements(By.CSS_SELECTOR, "td.best")
    col = 2  # settling_time
    header = table.find_elements(By.CSS_SELECTOR, "th")[col]
    header.click()
    values = [float(td.get_attribute("data-v")) for td in
              table.find_elements(By.CSS_SELECTOR, f"tbody tr td:nth-child({col + 1})")]
    assert values == sorted(values)
    header.click()
    values = [float(td.get_attribute("data-v")) for td in
              table.find_elements(By.CSS_SELECTOR, f"tbody tr td:nth-child({col + 1})")]
    assert values == sorted(values, reverse=True)


def test_a_docs_page_opens_offline(browser, tmp_path):
    """The documentation built from the sources (the gallery not executed here: .ci/run builds it
    whole), warnings as errors; its API page opens with no console error and nothing fetched."""
    out = tmp_path / "html"
    p = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
                        "-D", "plot_gallery=0", str(ROOT / "docs"), str(out)],
                       capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    page = out / "api.html"
    assert not EXTERNAL.search(page.read_text())
    browser.get_log("browser")
    browser.get(page.as_uri())
    time.sleep(0.5)
    assert "SimulationResult" in browser.page_source
    browser.save_screenshot(str(tmp_path / "docs_api.png"))
    assert [e for e in browser.get_log("browser") if e["level"] == "SEVERE"] == []


def test_a_button_zooms_every_panel_to_the_transient_after_the_onset(results, browser, tmp_path):
    """"after the onset" sets the time axis to the onset's window and each panel's values to its
    curves there: the re-convergence fills the panels instead of a sliver at the right edge."""
    open_page(browser, results["run"] / "report.html")
    gd = browser.find_elements(By.CSS_SELECTOR, ".plotly-graph-div")[0]
    button = [b for b in gd.find_elements(By.CSS_SELECTOR, "g.updatemenu-button") if "after the onset" in b.text]
    assert len(button) == 1
    full = browser.execute_script("return arguments[0]._fullLayout.yaxis.range.slice()", gd)
    ActionChains(browser).move_to_element(button[0]).click().perform()
    time.sleep(1.0)
    x = browser.execute_script("return arguments[0]._fullLayout.xaxis5.range.slice()", gd)  # a lower panel follows
    y = browser.execute_script("return arguments[0]._fullLayout.yaxis.range.slice()", gd)
    browser.save_screenshot(str(tmp_path / "after_onset.png"))
    assert x == pytest.approx([9.7, 11.0], abs=1e-6)  # the tiny run: onset at 10 s, 11 s long
    assert y[1] < full[1] - 0.5  # the error angle's axis (log) tops at the transient's peak, not at the 38° start


# every annotation's box of each figure (the marks' labels onset, t₁, t₂, t₃, the panels' titles)
ANNOTATIONS_JS = """
return Array.from(document.querySelectorAll('.plotly-graph-div')).map(function (gd) {
  return Array.from(gd.querySelectorAll('.annotation-text')).map(function (e) {
    var r = e.getBoundingClientRect(); return [e.textContent, r.left, r.top, r.right, r.bottom]; });
});
"""


@pytest.fixture(scope="module")
def reproduce_only(tmp_path_factory):
    return _tiny_results.make(tmp_path_factory.mktemp("reproduce"), kinds=("reproduce",))["reproduce"]


@pytest.mark.parametrize("width", [1300, 640])
def test_the_marks_labels_keep_apart_in_a_wide_and_a_narrow_window(reproduce_only, browser, width, tmp_path):
    """The onset, t₁, t₂, t₃ (and t₁', t₂', t₃') labels above a run's time series overlap neither
    each other nor a panel's title, in a wide window and in a narrow one (issue 25, newcomer)."""
    browser.set_window_size(width, 1100)
    try:
        open_page(browser, reproduce_only / "report.html")
        figures = browser.execute_script(ANNOTATIONS_JS)
        browser.save_screenshot(str(tmp_path / f"marks-{width}.png"))
    finally:
        browser.set_window_size(1300, 1100)
    labels = [a for fig in figures for a in fig if a[0].startswith(("t₁", "t₂", "t₃", "onset"))]
    assert len(labels) >= 8  # two presets' runs, each its onset and t₁, t₂, t₃ at least
    for fig in figures:
        for i, a in enumerate(fig):
            for b in fig[:i]:
                apart = a[3] <= b[1] or b[3] <= a[1] or a[4] <= b[2] or b[4] <= a[2]
                assert apart, f"{a[0]!r} overlaps {b[0]!r} at {width} px"
