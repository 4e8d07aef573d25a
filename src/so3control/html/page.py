"""One self-contained HTML page: headings, paragraphs, tables (sortable, the best cell of a column
marked) and Plotly figures, with plotly.js inlined once in the page's head, so the page opens
offline from a file:// URL (no script, style sheet or font is fetched from anywhere)."""

from __future__ import annotations

import html
import json
import math

import numpy as np

from so3control._text import fmt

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
pre.cmd { background: #f5f6f8; border: 1px solid #ddd; padding: 0.5em; overflow-x: auto; font-size: 0.85em; }
select { font-size: 0.9em; margin: 0 0.8em 0 0.3em; }
"""

# Click a header to sort by that column (numbers by their value, "—" last); a second click reverses.
SORT_JS = """
document.querySelectorAll("table.data.sortable").forEach(function (table) {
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
"""


def _number(v) -> float | None:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        return None
    return float(v)


class Page:
    """Parts added in order; ``render()`` gives the whole page as a string."""

    def __init__(self, title: str):
        self.title = title
        self.parts: list[str] = []
        self.sections: list[tuple[str, str]] = []
        self.n_figures = 0

    def heading(self, text: str, level: int = 2) -> None:
        if level == 2:
            anchor = f"s{len(self.sections) + 1}"
            self.sections.append((anchor, text))
            self.parts.append(f'<h2 id="{anchor}">{html.escape(text)}</h2>')
        else:
            self.parts.append(f"<h{level}>{html.escape(text)}</h{level}>")

    def text(self, text: str, note: bool = False) -> None:
        cls = ' class="note"' if note else ""
        self.parts.append(f"<p{cls}>{html.escape(text)}</p>")

    def raw(self, markup: str) -> None:
        """Markup the caller built (and escaped) itself."""
        self.parts.append(markup)

    def code(self, lines) -> None:
        self.parts.append('<pre class="cmd">' + html.escape("\n".join(lines)) + "</pre>")

    def table(self, columns: list[str], rows: list[list], best: dict | None = None, bad_rows=(),
              sortable: bool = True, table_id: str | None = None) -> None:
        """A table of ``rows`` (lists of values, formatted by ``fmt``); ``best``: column index → the
        value to mark in that column (every cell equal to it is marked); ``bad_rows``: indices of rows
        drawn in red (diverged runs). Numeric cells carry their value, so sorting is by number."""
        best = best or {}
        cls = "data sortable" if sortable else "data"
        tid = f' id="{html.escape(table_id)}"' if table_id else ""
        out = [f'<table class="{cls}"{tid}><thead><tr>']
        text_cols = {j for j in range(len(columns)) if all(_number(r[j]) is None for r in rows)}
        for j, c in enumerate(columns):
            out.append(f'<th class="{"text" if j in text_cols else ""}">{html.escape(str(c))}</th>')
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
                out.append(f'<td class="{" ".join(classes)}"{data_v}>{html.escape(fmt(v))}</td>')
            out.append("</tr>")
        out.append("</tbody></table>")
        self.parts.append("".join(out))

    def figure(self, fig, height: int = 450, div_id: str | None = None, caption: str = "") -> str:
        """A Plotly figure (its data as typed arrays, plotly.js not repeated); returns its div's id."""
        import plotly.io as pio

        self.n_figures += 1
        div_id = div_id or f"fig{self.n_figures}"
        markup = pio.to_html(fig, full_html=False, include_plotlyjs=False, div_id=div_id,
                             default_height=f"{height}px", default_width="100%",
                             config={"displaylogo": False, "responsive": True})
        cap = f'<p class="note">{html.escape(caption)}</p>' if caption else ""
        self.parts.append(f'<div class="figure">{markup}{cap}</div>')
        return div_id

    def script(self, js: str) -> None:
        self.parts.append(f"<script>{js}</script>")

    def render(self) -> str:
        from plotly.offline import get_plotlyjs

        nav = ""
        if len(self.sections) > 1:
            nav = "<nav>" + "".join(f'<a href="#{a}">{html.escape(t)}</a>' for a, t in self.sections) + "</nav>"
        return "\n".join([
            "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
            '<meta name="viewport" content="width=device-width, initial-scale=1">',
            f"<title>{html.escape(self.title)}</title>", f"<style>{CSS}</style>",
            # plotly.js, once, inlined: the page needs nothing from the network
            f"<script>{get_plotlyjs()}</script>",
            "</head><body>", f"<h1>{html.escape(self.title)}</h1>", nav, *self.parts,
            f"<script>{SORT_JS}</script>", "</body></html>", ""])


def data_blob(name: str, columns) -> str:
    """A ``<script>`` that sets ``window[name]`` to the columns (name → list; or one list), NaN as null."""
    def clean(v):
        v = np.asarray(v)
        if v.dtype.kind in "fiu":
            return [None if not math.isfinite(x) else round(float(x), 9) for x in v.astype(float)]
        return [str(x) for x in v]

    value = {k: clean(v) for k, v in columns.items()} if isinstance(columns, dict) else clean(columns)
    body = json.dumps(value, separators=(",", ":")).replace("</", "<\\/")
    return f"<script>window[{json.dumps(name)}] = {body};</script>"
