"""A report runs no script (issue 25): every string that reaches ``report.html`` goes through
``so3control.apps.html.escape`` (text escaped, JSON embedded safely, links only http(s) or
relative), and ``report.md``'s tables escape ``|`` and line breaks (``_text.md_cell``).

The pages are built from results folders that hold hostile strings where a user's words reach a
page: a sweep run from a spec whose path holds ``</script><script>…``, a column of trials.parquet
named so and a drawn value saying so; a tuning and a comparison whose labels say so; a run and
a flight whose metrics.json says so; file names that are markup or a ``javascript:`` URL. Each
page is opened in headless Chromium (``tests/test_browser.py``'s driver): no payload may set
``document.title``, every figure still draws, and no link is anything but a file beside the page."""

from __future__ import annotations

import json
import re
import shutil
import textwrap
import warnings
from pathlib import Path

import pytest

from so3control._text import md_cell, md_row
from so3control.apps.html import escape


def payload(where: str) -> str:
    """Markup that, if it ever ran, would set the page's title to ``pwned:<where>`` (no quote in
    its script: the rerun command's shell quoting would change a ``'``)."""
    return (f"</script><script>document.title=`pwned:{where}`</script>"
            f"<img src=x onerror=\"document.title=`pwned:{where}`\"><b>{where}</b>")


# -- the helpers ---------------------------------------------------------------------------------

HOSTILE_URLS = ["javascript:alert(1)", "JaVaScRiPt:alert(1)", " javascript:alert(1)", "\x01javascript:alert(1)",
                "java\tscript:alert(1)", "java\nscript:alert(1)", "&#106;avascript:alert(1)",
                "&#x6A;avascript:alert(1)", "javascript&colon;alert(1)", "data:text/html,<script>alert(1)</script>",
                "DATA:text/html;base64,PHNjcmlwdD4=", "vbscript:msgbox(1)", "file:///etc/passwd", "jar:x!/y"]
SAFE_URLS = ["http://example.org/x", "HTTPS://example.org/a?b=c#d", "report.md", "figures/a%20b.png", "#s1",
             "?q=1", "../up.html", "a b:c (no scheme: a space)", "1abc:x"]


@pytest.mark.parametrize("url", HOSTILE_URLS)
def test_a_link_to_anything_but_http_or_a_relative_path_is_plain_text(url):
    assert escape.href(url) is None
    shown = escape.link(url)
    assert "<a" not in shown and "href" not in shown and "<" not in shown.replace("&lt;", "")


@pytest.mark.parametrize("url", SAFE_URLS)
def test_http_and_relative_links_stay_links(url):
    assert escape.href(url) == url
    assert escape.link(url, "x") == f'<a href="{escape.text(url)}">x</a>'


def test_a_file_link_is_always_relative_whatever_the_name():
    for name in ("javascript:alert(1)", "data:text/html,x", "a\"b'c<d>.csv", "#frag", "?q", "metrics.json"):
        shown = escape.file_link(name)
        target = re.fullmatch(r'<a href="([^"<>]*)">(.*)</a>', shown)
        assert target, shown
        assert ":" not in target.group(1) and not target.group(1).startswith(("#", "?"))
        assert target.group(2) == escape.text(name)


def test_json_in_a_script_has_no_markup_and_keeps_its_value():
    obj = {"</script><!--<script>": ["a & b", "\u2028\u2029", "<!-- -->", 1.5, None], "k": "</SCRIPT >"}
    out = escape.json_script(obj)
    assert not set(out) & set("<>&\u2028\u2029")
    assert json.loads(out) == obj
    assert escape.safe_json(json.dumps(obj)) == out


def test_text_escapes_markup_and_both_quotes():
    assert escape.text("<a href='x' title=\"y\">&") == "&lt;a href=&#x27;x&#x27; title=&quot;y&quot;&gt;&amp;"
    assert escape.text(1.5) == "1.5"
    assert escape.plotly_text("<b>x</b> & <br> \"'") == "&lt;b&gt;x&lt;/b&gt; &amp; &lt;br&gt; \"'"


def _cells(row: str) -> list[str]:
    """A GitHub-flavoured markdown table row's cells: a backslash escapes the next character, an
    unescaped "|" ends a cell."""
    assert "\n" not in row and row.startswith("| ") and row.endswith(" |")
    cells, cur, i, body = [], "", 0, row[1:-1]
    while i < len(body):
        if body[i] == "\\" and i + 1 < len(body):
            cur += body[i:i + 2]
            i += 2
            continue
        if body[i] == "|":
            cells.append(cur)
            cur = ""
        else:
            cur += body[i]
        i += 1
    return cells + [cur]


def test_a_markdown_cell_keeps_its_row_whatever_it_says():
    hostile = ["a|b", "a\\|b", "a\\\\|b", "line 1\nline 2\r\nline 3\rline 4", "`code | span`", "|", "\\", "x\\"]
    row = md_row(hostile + [1.5, None])
    assert len(_cells(row)) == len(hostile) + 2
    assert md_cell("plain") == "plain" and md_cell(1234) == "1,234" and md_cell(None) == "—"


# -- report.md: a sweep's worst trials, a comparison's controllers ---------------------------------


def test_the_sweep_report_md_keeps_its_tables_with_pipes_and_newlines_in_a_message(tmp_path):
    import pyarrow as pa

    from so3control.apps.sweep import report as sweep_report
    from so3control.apps.sweep import spec as sweep_spec
    from tests import _tiny_results

    spec_path = tmp_path / "s.toml"
    spec_path.write_text(textwrap.dedent(_tiny_results.SWEEP))
    sweep = sweep_spec.load(spec_path)
    n = 3
    cols = {}
    for name, kind in sweep.schema():
        if name == "trial":
            cols[name] = list(range(n))
        elif name == "status":
            cols[name] = ["ok", "di|verged", "invalid\nhere"]
        elif name == "message":
            cols[name] = ["a | b", "line 1\nline 2", "c\\|d"]
        elif kind == "bool":
            cols[name] = [True, False, False]
        elif kind == "int64":
            cols[name] = [0, 1, 2]
        else:
            cols[name] = [10.0, 20.0, 30.0]
    (tmp_path / "out").mkdir()
    path = sweep_report.write_report(pa.table(cols), sweep, tmp_path / "out", "s|p\nec.toml", plots=False)
    lines = path.read_text().split("\n")
    head = lines.index("## Worst trials")
    table = [ln for ln in lines[head:] if ln.startswith("|")]
    header = _cells(table[0])
    assert len(table) == 2 + n
    for row in table[2:]:
        assert len(_cells(row)) == len(header), row


# -- the pages in a browser ---------------------------------------------------------------------

pytest.importorskip("selenium.webdriver", reason="selenium not installed")
from tests.test_browser import FIGURES_JS, browser, open_page  # noqa: E402, F401 - browser: the fixture

HOSTILE_FILES = ["javascript:document.title=`pwned:link`", "<img src=x onerror=document.title=`pwned:file`>.csv",
                 "data:text,x"]
LINKS_JS = """return Array.from(document.querySelectorAll('a[href]')).map(function (a) {
  return [a.protocol, a.getAttribute('href'), a.textContent]; });"""


def _hostile_files(d: Path) -> None:
    for name in HOSTILE_FILES:
        (d / name).write_text("x\n")


@pytest.fixture(scope="module")
def pages(tmp_path_factory):
    """kind → (report.html, the page's title as written), from hostile folders."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from so3control.apps import html
    from so3control.cli import main
    from tests import _tiny_results

    root = tmp_path_factory.mktemp("hostile")
    base = _tiny_results.make(root / "base", kinds=("run", "fly"))
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # a run whose folder name and metrics.json's message are markup
        d = root / "<img src=x onerror=document.title=`pwned:dir`>"
        shutil.copytree(base["run"], d)
        m = json.loads((d / "metrics.json").read_text())
        m["message"] = payload("message")
        (d / "metrics.json").write_text(json.dumps(m))
        _hostile_files(d)
        out["run"] = (html.build(d), f"Run: {d.name}")

        # a sweep from a spec whose path is markup (its folders hold the "/"), then a column of
        # trials.parquet named so and a drawn value saying so
        spec_dir = root / "sp</script><script>document.title=`pwned:spec`<"
        spec_dir.mkdir(parents=True)  # "sp<" / "script><script>document.title=`pwned:spec`<"
        spec = spec_dir / "script>.toml"
        spec.write_text(textwrap.dedent(_tiny_results.SWEEP))
        assert "</script><script>document.title=`pwned:spec`</script>" in str(spec)
        d = root / "sweep"
        assert main(["sweep", str(spec), "--out", str(d), "--workers", "1"]) == 0
        manifest = json.loads((d / "sweep.json").read_text())
        shutil.copytree(d, root / "sweep-spec")  # the spec's path alone
        out["sweep-spec"] = (html.build(root / "sweep-spec"), f"Sweep {manifest['name']}")
        table = pq.read_table(d / "trials.parquet")
        at = table.column_names.index("success") + 1  # a drawn column: shown in every hover
        table = table.add_column(at, payload("column"), pa.array([float(i) for i in range(table.num_rows)]))
        table = table.add_column(at, "choice", pa.array([payload("value")] * table.num_rows))
        table = table.set_column(table.column_names.index("message"), "message",
                                 pa.array([payload("cell")] * table.num_rows))
        pq.write_table(table, d / "trials.parquet")
        _hostile_files(d)
        out["sweep"] = (html.build(d), f"Sweep {manifest['name']}")

        # a comparison of controllers labelled with markup
        suite = textwrap.dedent(_tiny_results.SUITE).replace('label = "paper (levant)"',
                                                            f"label = {json.dumps(payload('label'))}")
        suite = suite.replace('"simulation.duration" = 11.0', '"simulation.duration" = 2.0')
        (root / "suite.toml").write_text(suite)
        d = root / "compare"
        assert main(["compare", str(root / "suite.toml"), "--out", str(d), "--no-progress", "--workers", "1"]) == 0
        _hostile_files(d)
        out["compare"] = (html.build(d), "Comparison: tiny")

        # a tuning whose controller's label is markup
        tune = textwrap.dedent(_tiny_results.TUNE).replace(
            'type = "geometric_pd"', f'type = "geometric_pd"\nlabel = {json.dumps(payload("study"))}')
        (root / "tune.toml").write_text(tune)
        d = root / "tune"
        assert main(["tune", str(root / "tune.toml"), "--out", str(d), "--workers", "1"]) == 0
        _hostile_files(d)
        out["tune"] = (html.build(d), None)

        # a flight whose metrics.json names its controller, flight and vehicle in markup
        d = root / "fly"
        shutil.copytree(base["fly"], d)
        m = json.loads((d / "metrics.json").read_text())
        m.update(controller=payload("controller"), flight=payload("flight"), vehicle=payload("vehicle"))
        (d / "metrics.json").write_text(json.dumps(m))
        _hostile_files(d)
        out["fly"] = (html.build(d), f"Flight {m['flight']} on the {m['vehicle']}")
    return out


@pytest.mark.parametrize("kind", ["run", "sweep-spec", "sweep", "compare", "tune", "fly"])
def test_no_string_of_a_folder_runs_in_the_page(kind, pages, browser, tmp_path):  # noqa: F811 - the fixture
    page, title = pages[kind]
    errors = open_page(browser, page, tmp_path / f"{kind}.png")
    shown = browser.execute_script("return document.title")
    assert not re.fullmatch(r"pwned:\w+", shown), f"a payload ran: the title is {shown!r}"
    if title is not None:
        assert shown == " ".join(title.split())
    assert errors == [], errors
    figures = browser.execute_script(FIGURES_JS)
    assert figures and all(f["traces"] for f in figures), figures
    # every link is a file beside the page (or an anchor in it); the javascript: name is a file link
    links = browser.execute_script(LINKS_JS)
    assert {p for p, _, _ in links} == {"file:"}, links
    names = {text: target for _, target, text in links}
    for name in HOSTILE_FILES if kind != "sweep-spec" else ():
        assert name in names and ":" not in names[name], (name, names.get(name))


def test_labels_and_cells_show_as_written(pages, browser):  # noqa: F811 - the fixture
    """Plotly reads <b> and entities in a trace's name: a label is shown literally in the legend,
    and a table cell holds the text, not markup."""
    open_page(browser, pages["compare"][0])
    legend = browser.execute_script(
        "return Array.from(document.querySelectorAll('g.legend text.legendtext')).map(t => t.textContent);")
    assert payload("label") in legend, legend
    cells = browser.execute_script("return Array.from(document.querySelectorAll('td')).map(t => t.textContent);")
    assert payload("label") in cells
    open_page(browser, pages["sweep"][0])
    options = browser.execute_script(
        "return Array.from(document.querySelectorAll('select option')).map(o => o.value);")
    assert payload("column") in options
    hover = browser.execute_script("return document.getElementById('sweep-scatter')._fullData[0].text[0];")
    assert escape.plotly_text(payload("column")) + " = " in hover
    assert browser.execute_script("return window.sweepColumns.choice[0];") == payload("value")
