"""Interactive HTML reports: ``report.html`` beside a command's ``report.md``, built from the files
the command wrote (``build``), and the same figures inline in a notebook (``result_html``, behind
``SimulationResult._repr_html_``).

    page     a self-contained page: tables (sortable, best cell marked), Plotly figures, plotly.js once
    figures  the Plotly figures, from data (no files)
    report   one page per kind of results directory: run, reproduce, compare, sweep, tune, fly

A page opens offline: plotly.js (about 4.8 MB) is inlined once in each page, nothing is fetched.
Needs plotly (a dependency of the package) and, for a tuning's page, optuna.
"""

from so3control.html.report import KINDS, REPORT, build, kind_of, read_run, render


def result_html(res, title: str = "") -> str:
    """The figures of a ``SimulationResult`` (time series on linked axes, the 3-D attitude) as one
    HTML fragment that carries plotly.js itself: it shows in Jupyter, JupyterLab, VS Code and a
    saved notebook alike, at the cost of plotly.js (~4.8 MB) in each output that shows it."""
    import plotly.io as pio
    from plotly.offline import get_plotlyjs

    from so3control.html import figures as F

    parts = [f"<script>{get_plotlyjs()}</script>"]
    for fig, height in ((F.run_timeseries(res, title=title), 1000), (F.attitude_animation(res, title=title), 560)):
        parts.append(pio.to_html(fig, full_html=False, include_plotlyjs=False, default_height=f"{height}px",
                                 config={"displaylogo": False}))
    return f"<div>{res.message}: {len(res.t)} rows, {res.t[-1]:g} s</div>" + "".join(parts)


__all__ = ["KINDS", "REPORT", "build", "kind_of", "read_run", "render", "result_html"]
