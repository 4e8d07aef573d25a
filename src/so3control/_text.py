"""How the package writes a number for a reader, a value for JSON, a cell of a markdown table, a
table as TOML and a "did you mean" hint: one function each, used by every report (markdown and
HTML), every ``*.json`` and every TOML file it writes, and every message. (What reaches an HTML
page is escaped by ``so3control.apps.html.escape``.)"""

from __future__ import annotations

import difflib
import math
import re

import numpy as np
import tomli_w

# an array of numbers or booleans as tomli_w writes it, one entry a line
_SCALAR = r"(?:[-+]?(?:[0-9][0-9_.eE+-]*|inf|nan)|true|false)"
_FLAT_ARRAY = re.compile(r"\[\n(?:[ ]+" + _SCALAR + r",\n)+[ ]*\]")


def fmt(v, digits: int = 3) -> str:
    """A number as a table shows it: ``digits`` significant digits (scientific outside 1e-3 ... 1e5),
    whole numbers with thousands separators, "—" for a missing or non-finite one, "yes"/"no" for a
    bool; anything else as ``str``."""
    if v is None:
        return "—"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return f"{int(v):,}"
    if isinstance(v, (float, np.floating)):
        if not math.isfinite(v):
            return "—"
        if v == 0:
            return "0"
        return f"{v:.{digits}g}" if 1e-3 <= abs(v) < 1e5 else f"{v:.{max(digits - 1, 0)}e}"
    return str(v)


def jsonable(x):
    """``x`` with what JSON cannot hold made plain: NaN and ±inf become null (JSON has no NaN),
    numpy scalars Python numbers, tuples lists, and keys strings."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.bool_, np.floating, np.integer)):
        return jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def toml(obj: dict) -> str:
    """``obj`` as TOML by tomli_w, with every array of numbers on one line, so a matrix reads as its
    rows (``J = [\n    [0.1, 0.0, 0.0],\n    ...``); only the whitespace between tokens changes."""
    def one_line(m) -> str:
        items = [x.strip().rstrip(",") for x in m.group(0)[1:-1].strip().splitlines()]
        return "[" + ", ".join(items) + "]"

    return _FLAT_ARRAY.sub(one_line, tomli_w.dumps(obj))


_PIPE = re.compile(r"(\\*)\|")
_LINE_BREAK = re.compile(r"\r\n|\r|\n")


def md_cell(v) -> str:
    """``v`` (a string, or a value shown by ``fmt``) as one cell of a markdown table: each ``|``
    escaped (``\\|``, the backslashes before it doubled so none escapes the escape) and each line
    break a space, so no name, label or message splits its row or ends the table."""
    s = v if isinstance(v, str) else fmt(v)
    return _PIPE.sub(lambda m: m.group(1) * 2 + "\\|", _LINE_BREAK.sub(" ", s))


def md_row(cells) -> str:
    """One row of a markdown table, every cell through ``md_cell``."""
    return "| " + " | ".join(md_cell(c) for c in cells) + " |"


def suggest(word, options) -> str:
    """'; did you mean X?' for the closest option, else '; choose one of A, B, ...'."""
    options = sorted(map(str, options))
    close = difflib.get_close_matches(str(word), options, n=1, cutoff=0.5)
    return f"; did you mean {close[0]!r}?" if close else f"; choose one of {', '.join(options)}"
