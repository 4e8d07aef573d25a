"""One self-contained HTML page: headings, paragraphs, tables (sortable, the best cell of a column
marked) and Plotly figures, with plotly.js inlined once in the page's head, so the page opens
offline from a file:// URL (no script, style sheet or font is fetched from anywhere).

The same parts also make a fragment for a notebook's output (``Page.fragment``): its style scoped
to the fragment, its element ids prefixed so that several outputs live in one notebook, and
plotly.js inlined in the first output of the session only (``plotlyjs_once``)."""

from __future__ import annotations

import base64
import math
import uuid

import numpy as np

from so3control._text import fmt
from so3control.apps.html.escape import code_spans, json_script, safe_json, text

CSS = """
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", sans-serif; margin: 0 auto; max-width: 1200px;
       padding: 0 1.2em 3em; color: #1d232b; }
h1 { font-size: 1.6em; margin: 0.8em 0 0.3em; } h2 { font-size: 1.25em; margin-top: 1.6em; border-bottom: 1px solid #ddd; }
h3 { font-size: 1.05em; margin-top: 1.2em; }
nav { font-size: 0.9em; margin-bottom: 1em; } nav a { margin-right: 1em; }
p.note { color: #555; font-size: 0.9em; }
table.data { border-collapse: collapse; font-size: 0.85em; margin: 0.6em 0; display: block; overflow-x: auto; max-width: 100%; }
table.data th, table.data td { border: 1px solid #d5d9de; padding: 3px 7px; text-align: right; white-space: nowrap; }
table.data th { background: #f2f4f7; cursor: pointer; user-select: none; }
table.data th[data-sort="asc"]::after { content: " ▲"; } table.data th[data-sort="desc"]::after { content: " ▼"; }
table.data td.text, table.data th.text { text-align: left; }
table.data td.best { font-weight: 700; background: #dff3e3; }
table.data td.bad { color: #b3261e; }
.figure { margin: 0.8em 0 1.4em; }
code { font-size: 0.92em; background: #f2f4f7; padding: 0 0.25em; border-radius: 3px; }
pre.cmd { background: #f5f6f8; border: 1px solid #ddd; padding: 0.5em; overflow-x: auto; font-size: 0.85em; }
select { font-size: 0.9em; margin: 0 0.8em 0 0.3em; }
"""

# Click a header to sort by that column (numbers by their value, "—" last); a second click reverses.
# ``root``: the page's document, or a notebook fragment's element (its tables only, once each).
SORT_JS = """
(function (root) {
root.querySelectorAll("table.data.sortable").forEach(function (table) {
  table.querySelectorAll("th").forEach(function (th, col) {
    th.title = "click to sort";
    th.addEventListener("click", function () {
      var dir = th.dataset.sort === "asc" ? "desc" : "asc";
      table.querySelectorAll("th").forEach(function (h) { delete h.dataset.sort; });
      th.dataset.sort = dir;
      var body = table.tBodies[0], rows = Array.from(body.rows);
      function key(r) { var c = r.cells[col]; var v = c.dataset.v; return v === undefined ? c.textContent : parseFloat(v); }
      rows.sort(function (a, b) {
        var x = key(a), y = key(b);
        if (typeof x === "number" && typeof y === "number") {
          if (isNaN(x)) return 1; if (isNaN(y)) return -1; return dir === "asc" ? x - y : y - x;
        }
        return dir === "asc" ? String(x).localeCompare(y) : String(y).localeCompare(x);
      });
      rows.forEach(function (r) { body.appendChild(r); });
    });
  });
});
})(%(root)s);
"""

# A figure's div and the script that draws it; without plotly.js in the page (a notebook whose
# first output, which carried it, was cleared) the div says so instead of failing silently.
FIGURE_HTML = """<div style="height:%(height)s; width:100%%;"><div id="%(id)s" class="plotly-graph-div" \
style="height:100%%; width:100%%;"></div><script>(function () {
  var gd = document.getElementById(%(id_js)s);
  if (!window.Plotly) { gd.textContent = %(missing)s; return; }
  var fig = %(figure)s;
  gd.drawn = Plotly.newPlot(gd, fig.data, fig.layout || {}, %(config)s).then(function () {
    if (fig.frames) { return Plotly.addFrames(gd, fig.frames); }
  });  // a page's own scripts wait for it: gd.drawn.then(...)
})();</script></div>"""
NO_PLOTLY = ("plotly.js is not loaded in this page: it came with the first result shown in this Python session, "
             "and that output is gone. Run so3control.apps.html.notebook_reset() and show the result again.")

# the page's style inside a notebook: every rule scoped to the fragment, the body's to its root
def _scoped(css: str, root: str) -> str:
    out = []
    for rule in css.split("}"):
        if "{" not in rule:
            continue
        selectors, body = rule.split("{", 1)
        scoped = [root if sel.strip() == "body" else f"{root} {sel.strip()}" for sel in selectors.split(",")]
        out.append(", ".join(scoped) + " {" + body + "}")
    return "\n".join(out)


_SESSION = {"plotlyjs_sent": False}


def plotlyjs_once() -> str:
    """plotly.js as a ``<script>`` the first time it is asked for in this Python session (a
    notebook's kernel), then "": a notebook's outputs share one page, so the first output's copy
    serves every later one (4.8 MB once instead of once per output), and nothing is fetched."""
    if _SESSION["plotlyjs_sent"]:
        return ""
    from plotly.offline import get_plotlyjs

    _SESSION["plotlyjs_sent"] = True
    return f"<script>{get_plotlyjs()}</script>"


def notebook_reset() -> None:
    """The next result shown carries plotly.js again (after its first carrier's output was cleared,
    or to save a notebook whose every output stands alone)."""
    _SESSION["plotlyjs_sent"] = False


def figure_html(fig, div_id: str, height: str) -> str:
    """A Plotly figure as a div and its drawing script (its arrays as typed arrays, no plotly.js);
    the figure's JSON made safe inside the script (``safe_json``)."""
    return FIGURE_HTML % {"height": text(height), "id": text(div_id), "id_js": json_script(div_id),
                          "missing": json_script(NO_PLOTLY), "figure": safe_json(fig.to_json()),
                          "config": json_script({"displaylogo": False, "responsive": True})}


def _number(v) -> float | None:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        return None
    return float(v)


class Page:
    """Parts added in order; ``render()`` gives the whole page as a string, ``fragment()`` the same
    parts for a notebook's output. ``prefix``: prepended to every element id (and to the names of
    the page's data in ``window``), so that several fragments can share one notebook;
    ``notebook``: the builders link no files (a notebook's links do not resolve beside them).

    Every string a part shows is escaped here (``escape.text``; headings, paragraphs and column
    heads by ``escape.code_spans``, so a `name` in them shows as code); ``raw`` takes markup its caller
    built from the ``escape`` helpers, ``script`` the package's own code only."""

    def __init__(self, title: str, prefix: str = "", notebook: bool = False):
        self.title = title
        self.prefix = prefix
        self.notebook = notebook
        self.parts: list[str] = []
        self.sections: list[tuple[str, str]] = []
        self.n_figures = 0

    def heading(self, title: str, level: int = 2) -> None:
        if level == 2:
            anchor = f"{self.prefix}s{len(self.sections) + 1}"
            self.sections.append((anchor, title))
            self.parts.append(f'<h2 id="{text(anchor)}">{code_spans(title)}</h2>')
        else:
            self.parts.append(f"<h{level}>{code_spans(title)}</h{level}>")

    def text(self, words: str, note: bool = False) -> None:
        cls = ' class="note"' if note else ""
        self.parts.append(f"<p{cls}>{code_spans(words)}</p>")

    def raw(self, markup: str) -> None:
        """Markup the caller built (and escaped) itself."""
        self.parts.append(markup)

    def code(self, lines) -> None:
        self.parts.append('<pre class="cmd">' + text("\n".join(lines)) + "</pre>")

    def table(self, columns: list[str], rows: list[list], best: dict | None = None, bad_rows=(),
              sortable: bool = True, table_id: str | None = None) -> None:
        """A table of ``rows`` (lists of values, formatted by ``fmt``); ``best``: column index → the
        value to mark in that column (every cell equal to it is marked); ``bad_rows``: indices of rows
        drawn in red (diverged runs). Numeric cells carry their value, so sorting is by number."""
        best = best or {}
        cls = "data sortable" if sortable else "data"
        tid = f' id="{text(self.prefix + table_id)}"' if table_id else ""
        out = [f'<table class="{cls}"{tid}><thead><tr>']
        text_cols = {j for j in range(len(columns)) if all(_number(r[j]) is None for r in rows)}
        for j, c in enumerate(columns):
            out.append(f'<th class="{"text" if j in text_cols else ""}">{code_spans(c)}</th>')
        out.append("</tr></thead><tbody>")
        for i, r in enumerate(rows):
            out.append(f'<tr class="{"bad" if i in bad_rows else ""}">')
            for j, v in enumerate(r):
                num = _number(v)
                classes = []
                if j in text_cols or num is None:
                    classes.append("text")
                if j in best and best[j] is not None and num is not None and num == best[j]:
                    classes.append("best")
                if i in bad_rows:
                    classes.append("bad")
                data_v = ""
                if num is not None:
                    data_v = f' data-v="{num!r}"' if math.isfinite(num) else ' data-v="NaN"'
                out.append(f'<td class="{" ".join(classes)}"{data_v}>{text(fmt(v))}</td>')
            out.append("</tr>")
        out.append("</tbody></table>")
        self.parts.append("".join(out))

    def figure(self, fig, height: int = 450, div_id: str | None = None, caption: str = "") -> str:
        """A Plotly figure (its data as typed arrays, plotly.js not repeated); returns its div's id
        (``prefix`` + ``div_id``, default ``fig<n>``)."""
        self.n_figures += 1
        div_id = self.prefix + (div_id or f"fig{self.n_figures}")
        markup = figure_html(fig, div_id, f"{height}px")
        cap = f'<p class="note">{text(caption)}</p>' if caption else ""
        self.parts.append(f'<div class="figure">{markup}{cap}</div>')
        return div_id

    def script(self, js: str) -> None:
        self.parts.append(f"<script>{js}</script>")

    def render(self) -> str:
        from plotly.offline import get_plotlyjs

        nav = ""
        if len(self.sections) > 1:
            nav = "<nav>" + "".join(f'<a href="#{text(a)}">{code_spans(t)}</a>' for a, t in self.sections) + "</nav>"
        return "\n".join([
            "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
            '<meta name="viewport" content="width=device-width, initial-scale=1">',
            f"<title>{text(self.title)}</title>", f"<style>{CSS}</style>",
            # plotly.js, once, inlined: the page needs nothing from the network
            f"<script>{get_plotlyjs()}</script>",
            "</head><body>", f"<h1>{code_spans(self.title)}</h1>", nav, *self.parts,
            f"<script>{SORT_JS % {'root': 'document'}}</script>", "</body></html>", ""])

    def fragment(self, plotlyjs: bool | None = None) -> str:
        """The page's parts as one ``<div>`` for a notebook's output: style scoped to it, its
        tables sortable, plotly.js included when ``plotlyjs`` (None: once per session,
        ``plotlyjs_once``). Build the page with a unique ``prefix`` (``new_prefix``)."""
        from plotly.offline import get_plotlyjs

        root = self.prefix.rstrip("-") or new_prefix().rstrip("-")
        js = plotlyjs_once() if plotlyjs is None else (f"<script>{get_plotlyjs()}</script>" if plotlyjs else "")
        title = f"<h3>{text(self.title)}</h3>" if self.title else ""
        return "".join([js, f'<div id="{text(root)}" class="so3control-report">',
                        f"<style>{_scoped(CSS, f'#{root}')}</style>", title, *self.parts,
                        f"<script>{SORT_JS % {'root': f'document.getElementById({json_script(root)})'}}</script>",
                        "</div>"])


def new_prefix() -> str:
    """A prefix of element ids no other output of the notebook has."""
    return f"so3c-{uuid.uuid4().hex[:10]}-"


def packed_column(v) -> dict:
    """One column of a table, compact for a page: booleans and small integers as uint8/int32,
    other integers as int64, floats as float32 (7 digits: what a scatter and a hover need), all
    base64, a column of one value as that value, strings as categories and int32 codes. Decoded
    by ``UNPACK_JS``."""
    v = np.asarray(v)

    def b64(a, dtype):
        return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")

    if v.dtype.kind == "b":
        return {"u8": b64(v, "<u1")}
    if v.dtype.kind in "iu":
        if len(v) and v.min() >= -(2**31) and v.max() < 2**31:
            return {"i32": b64(v, "<i4")}
        return {"i64": b64(v, "<i8")}
    if v.dtype.kind == "f":
        finite = np.isfinite(v)
        if len(v) and (np.all(v == v[0]) or not finite.any()):
            return {"const": float(v[0]) if finite.any() else None, "n": len(v)}
        return {"f32": b64(v, "<f4")}
    cats, codes = np.unique(v.astype(str), return_inverse=True)
    return {"cat": [str(c) for c in cats], "codes": b64(codes, "<i4")}


# window.<name> = {column: array}, from packed_column's encodings (typed arrays; int64 as BigInt64Array)
UNPACK_JS = """
function so3cUnpack(packed) {
  function buf(s) { var b = atob(s), a = new Uint8Array(b.length); for (var i = 0; i < b.length; i++) { a[i] = b.charCodeAt(i); } return a.buffer; }
  var out = {};
  Object.keys(packed).forEach(function (k) {
    var p = packed[k];
    if ("const" in p) { out[k] = new Float64Array(p.n).fill(p["const"] === null ? NaN : p["const"]); }
    else if (p.f32) { out[k] = new Float32Array(buf(p.f32)); }
    else if (p.i32) { out[k] = new Int32Array(buf(p.i32)); }
    else if (p.i64) { out[k] = new BigInt64Array(buf(p.i64)); }
    else if (p.u8) { out[k] = new Uint8Array(buf(p.u8)); }
    else { var c = new Int32Array(buf(p.codes)); out[k] = Array.from(c, function (j) { return p.cat[j]; }); }
  });
  return out;
}
"""


def packed_blob(name: str, columns: dict) -> str:
    """A ``<script>`` that sets ``window[name]`` to the columns (name → array), packed
    (``packed_column``) and unpacked in the browser."""
    body = json_script({k: packed_column(v) for k, v in columns.items()}, separators=(",", ":"))
    return f"<script>{UNPACK_JS}window[{json_script(name)}] = so3cUnpack({body});</script>"


def data_blob(name: str, columns) -> str:
    """A ``<script>`` that sets ``window[name]`` to the columns (name → list; or one list), NaN as null."""
    def clean(v):
        v = np.asarray(v)
        if v.dtype.kind in "fiu":
            return [None if not math.isfinite(x) else round(float(x), 9) for x in v.astype(float)]
        return [str(x) for x in v]

    value = {k: clean(v) for k, v in columns.items()} if isinstance(columns, dict) else clean(columns)
    body = json_script(value, separators=(",", ":"))
    return f"<script>window[{json_script(name)}] = {body};</script>"
