"""The one way a string reaches a page: every name, label, value, file name and command a report
shows goes through one of these, so nothing a results folder or a spec says can become markup or
script in the browser.

    text(s)            s as HTML text or as an attribute value (``html.escape``, quotes included)
    plotly_text(s)     s as Plotly shows it literally in a title, a trace name or a hover text
                       (Plotly reads ``<b>``, ``<br>``, ``<a href>`` and entities in those)
    json_script(obj)   obj as JSON to embed in a ``<script>``: ``<``, ``>``, ``&``, U+2028 and
                       U+2029 written as ``\\u`` escapes, so no ``</script>`` nor ``<!--`` can
                       appear (the same JSON value; ``safe_json`` does it to JSON text, e.g. a
                       Plotly figure's ``to_json()``)
    href(url)          url when it is an http(s) or a relative link, else None
    link(url, label)   an ``<a href>`` to an http(s) or relative url, plain text for any other
    code_spans(s)      s as HTML text, its markdown code spans (`x`) as ``<code>`` (the text escaped first)
    file_link(name)    a link to the file ``name`` beside the page or in a folder below it (always relative)

A link's scheme is read as a browser reads it: leading and trailing controls and spaces stripped,
tabs and newlines removed, case ignored, and entities decoded, so ``" JaVa\\tScRiPt:"``,
``"&#106;avascript:"`` or ``"data:text/html,..."`` are refused as ``javascript:`` is.
"""

from __future__ import annotations

import html
import json
import re
from urllib.parse import quote

_JS_ESCAPES = {"<": "\\u003c", ">": "\\u003e", "&": "\\u0026", "\u2028": "\\u2028", "\u2029": "\\u2029"}
_JS_UNSAFE = re.compile("[<>&\u2028\u2029]")
# a URL's scheme as the URL standard reads it: an ASCII letter, then letters, digits, "+", "-", "." and a ":"
_SCHEME = re.compile(r"([A-Za-z][A-Za-z0-9+.\-]*):")
_TAB_NEWLINE = re.compile(r"[\t\n\r]")
_C0_AND_SPACE = "".join(chr(c) for c in range(0x21))
LINK_SCHEMES = ("http", "https")


def text(s) -> str:
    """``s`` (any value, as ``str``) as HTML text or a quoted attribute value."""
    return html.escape(str(s), quote=True)


_CODE_SPAN = re.compile(r"`([^`\n]+)`")


def code_spans(s) -> str:
    """``s`` as HTML text (``text``) with each markdown code span (`x`, on one line) shown as
    ``<code>x</code>``: the escaping comes first, so a span's content is text too."""
    return _CODE_SPAN.sub(r"<code>\1</code>", text(s))


def plotly_text(s) -> str:
    """``s`` as Plotly shows it literally: Plotly's titles, trace names and hover texts read a few
    tags (``<b>``, ``<br>``, ``<a href=...>``) and decode a few entities (``&amp;``, ``&lt;``,
    ``&gt;``, numeric ones, not ``&quot;``), so ``&``, ``<`` and ``>`` are escaped: no tag is left,
    and the name is shown as written."""
    return html.escape(str(s), quote=False)


def safe_json(json_text: str) -> str:
    """JSON text that can stand inside a ``<script>`` element: ``<``, ``>``, ``&``, U+2028 and
    U+2029 (which occur only inside JSON strings) as ``\\u`` escapes, the same value to a parser."""
    return _JS_UNSAFE.sub(lambda m: _JS_ESCAPES[m.group()], json_text)


def json_script(obj, **dumps_options) -> str:
    """``obj`` as JSON (``json.dumps`` with ``dumps_options``) to embed in a ``<script>``."""
    return safe_json(json.dumps(obj, **dumps_options))


def _scheme(url: str) -> str | None:
    s = _TAB_NEWLINE.sub("", url).strip(_C0_AND_SPACE)
    m = _SCHEME.match(s)
    return m.group(1).lower() if m else None


def href(url) -> str | None:
    """``url`` when a browser would follow it as an http(s) link or a relative one (a path, a
    ``#fragment``, a ``?query``), else None: ``javascript:``, ``data:``, ``vbscript:``,
    ``file:`` and every other scheme, however spelt (case, spaces, tabs, entities)."""
    url = str(url)
    for form in (url, html.unescape(url)):  # unescaped too: a caller may have escaped it already
        scheme = _scheme(form)
        if scheme is not None and scheme not in LINK_SCHEMES:
            return None
    return url


def link(url, label=None) -> str:
    """An ``<a href>`` to ``url`` showing ``label`` (default the url), both escaped; plain text
    (the label) when ``url`` is not an http(s) or relative link (``href``)."""
    shown = text(url if label is None else label)
    target = href(url)
    return shown if target is None else f'<a href="{text(target)}">{shown}</a>'


def file_link(name: str) -> str:
    """A link to the file ``name`` beside the page (or below it: ``paper/metrics.json``): each part
    of its path percent-encoded (``:`` too), so the link is always a relative path, whatever the
    name says."""
    return link("/".join(quote(part, safe="") for part in name.split("/")), name)
