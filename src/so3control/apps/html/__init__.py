"""Interactive HTML reports: ``report.html`` beside a command's ``report.md``, built from the files
the command wrote (``build``), and the same figures in a notebook's output (``_repr_html_`` of a
``SimulationResult``, a ``FlightResult``, a comparison's rows, a sweep's or a tuning's summary).

    page     a self-contained page: tables (sortable, best cell marked), Plotly figures, plotly.js once
    figures  the Plotly figures, from data (no files)
    report   one page per kind of results directory: run, reproduce, compare, sweep, tune, fly

A page opens offline: plotly.js (about 4.8 MB) is inlined once in each page, nothing is fetched.
In a notebook, plotly.js is inlined in the first result shown in the session only and every later
one uses it (``notebook_reset`` makes the next one carry it again). Needs plotly (a dependency of
the package) and, for a tuning's page, optuna.
"""

from pathlib import Path

from so3control.apps.html.page import Page, new_prefix, notebook_reset
from so3control.apps.html.report import KINDS, REPORT, build, kind_of, read_run, render


def result_html(res, title: str = "", plotlyjs: bool | None = None) -> str:
    """The figures of a ``SimulationResult`` as its report page shows them (metrics, time series on
    linked axes, the 3-D attitude), as one HTML fragment for a notebook's output. ``plotlyjs``:
    None (default) inlines plotly.js in the first output of the session only; True always; False never."""
    from so3control.apps.html.report import run_section

    page = Page(title, prefix=new_prefix(), notebook=True)
    run_section(page, res, title or "run")
    return page.fragment(plotlyjs)


def flight_html(res, plotlyjs: bool | None = None) -> str:
    """A ``FlightResult``'s metrics, 3-D path, errors and rotor speeds, as the fly report page shows
    them, as one HTML fragment for a notebook's output (``plotlyjs`` as in ``result_html``)."""
    from so3control.apps.html.report import fly_sections

    page = Page(f"Flight {res.flight} on the {res.vehicle}: {res.controller}", prefix=new_prefix(), notebook=True)
    fly_sections(page, {res.controller: res}, [{"controller": res.controller, **res.metrics, "status": res.status}])
    return page.fragment(plotlyjs)


def directory_html(directory, plotlyjs: bool | None = None) -> str:
    """The report page of a results directory (``build``'s page, without writing it) as one HTML
    fragment for a notebook's output (``plotlyjs`` as in ``result_html``)."""
    from so3control.apps.html.report import BUILDERS

    d = Path(directory)
    return BUILDERS[kind_of(d)](d, prefix=new_prefix(), notebook=True).fragment(plotlyjs)


class Summary(dict):
    """A command's summary (a plain dict, its ``"out"`` the results directory) that shows, in a
    notebook, the figures of that directory's report page: what ``sweep.run`` and ``tune.run``
    return."""

    def _repr_html_(self) -> str:
        return directory_html(self["out"])


__all__ = ["KINDS", "REPORT", "Summary", "build", "directory_html", "flight_html", "kind_of", "notebook_reset",
           "read_run", "render", "result_html"]
