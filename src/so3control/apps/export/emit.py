"""What a name may become in a generated file: a checked C identifier, an escaped C string literal,
or inert text in a comment (C, make) or a Markdown code span. Every name the export writes (a
scenario's, a controller's, a preset's, a gain's, a function's or module's) goes through one of
these, so no name a user wrote can become code in the C, the Makefile or the README.

- ``c_identifier(name, field, fix)``: ``name`` itself, refused in one line naming ``field`` when it
  is not ``[A-Za-z_][A-Za-z0-9_]*``, is a C keyword (C99 to C23), a reserved identifier (``__x``,
  ``_X``) or an object-like macro of a header the exported code includes (``NAN``, ``EOF``, ``true``);
- ``c_string(text)``: a C99 string literal whose bytes are the UTF-8 of ``text``: ``\\``, ``"`` and
  ``?`` escaped (no trigraph can form), control and non-ASCII bytes as three-digit octal escapes
  (so a following digit is never read into the escape, as it would be after ``\\x``);
- ``c_comment(text)``: ``text`` on one line, safe between ``/*`` and ``*/`` and after a make ``#``:
  no newline (so no ``//``-free escape to a new line, no make recipe), no backslash (no line
  splice), no ``*/`` or ``/*``, no ``??`` (no trigraph: ``??/`` is a backslash), no control or
  format character (no bidirectional override: what a reader sees is what the compiler reads);
- ``md_code(text)``: ``text`` as one Markdown code span (a fence longer than any run of backticks
  in it), on one line.

Long texts are cut to ``LIMIT`` characters (with "...") in comments and literals: a C99 compiler
need not accept a string literal longer than 4095 bytes, and ``-Wpedantic`` warns past it.
"""

from __future__ import annotations

import re
import unicodedata

from so3control.exceptions import InputError

LIMIT = 500  # characters of a name kept in a comment, a literal or a code span

IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")

C_KEYWORDS = frozenset("""auto break case char const continue default do double else enum extern float for goto if
inline int long register restrict return short signed sizeof static struct switch typedef union unsigned void
volatile while _Bool _Complex _Imaginary _Alignas _Alignof _Atomic _Generic _Noreturn _Static_assert _Thread_local
alignas alignof bool constexpr false nullptr static_assert thread_local true typeof typeof_unqual _BitInt
_Decimal32 _Decimal64 _Decimal128""".split())

# object-like macros (and macro-like names) of the headers the exported files include: math.h,
# stdio.h, stdlib.h, string.h, stdint.h, stdbool.h; a struct field of that name would be replaced
C_LIBRARY = frozenset("""NAN INFINITY HUGE_VAL HUGE_VALF HUGE_VALL FP_NAN FP_INFINITE FP_ZERO FP_SUBNORMAL FP_NORMAL
FP_FAST_FMA FP_FAST_FMAF FP_FAST_FMAL FP_ILOGB0 FP_ILOGBNAN MATH_ERRNO MATH_ERREXCEPT math_errhandling M_PI M_E
EOF BUFSIZ FILENAME_MAX FOPEN_MAX L_tmpnam SEEK_CUR SEEK_END SEEK_SET TMP_MAX _IOFBF _IOLBF _IONBF stdin stdout
stderr NULL EXIT_FAILURE EXIT_SUCCESS RAND_MAX MB_CUR_MAX errno bool true false
__bool_true_false_are_defined""".split())


def reserved(name: str) -> str | None:
    """Why ``name`` cannot be a C identifier of the exported code, or None when it can."""
    if not isinstance(name, str) or not IDENTIFIER.match(name):
        return "is not a C identifier (letters, digits and '_' of ASCII, not starting with a digit)"
    if name in C_KEYWORDS:
        return "is a C keyword"
    if name.startswith("__") or re.match(r"_[A-Z]", name):
        return "is an identifier C reserves (two leading underscores, or one and a capital)"
    if name in C_LIBRARY:
        return "is a name of the C library headers the export includes"
    return None


def c_identifier(name: str, field: str, fix: str) -> str:
    """``name``, checked: an InputError "`field` <why>; <fix>" in one line when C cannot use it."""
    why = reserved(name)
    if why is not None:
        raise InputError(f"`{field}` {why}; {fix}")
    return name


def _one_line(text, limit: int = LIMIT) -> str:
    """``text`` (cut to ``limit``) with whitespace as spaces and control/format characters as '_'."""
    text = str(text)
    if len(text) > limit:
        text = text[:limit] + "..."
    out = []
    for ch in text:
        if ch.isspace():
            ch = " "
        elif unicodedata.category(ch)[0] == "C" or unicodedata.category(ch) in ("Zl", "Zp"):
            ch = "_"  # control, format (bidirectional overrides), surrogate, private use, unassigned
        out.append(ch)
    return "".join(out)


def c_comment(text, limit: int = LIMIT) -> str:
    """``text`` as inert one-line comment text (C ``/* */`` and make ``#``): see the module docstring."""
    s = _one_line(text, limit).replace("\\", "/")  # no line splice (and none after a trigraph)
    s = re.sub(r"\*(?=/)", "* ", s)  # no */ ...
    s = re.sub(r"/(?=\*)", "/ ", s)  # ... nor /*
    return re.sub(r"\?(?=\?)", "? ", s)  # no trigraph


_ESCAPES = {ord("\\"): "\\\\", ord('"'): '\\"', ord("?"): "\\?", ord("\n"): "\\n", ord("\t"): "\\t"}


def c_string(text) -> str:
    """``text`` (cut to LIMIT) as a C99 string literal of its UTF-8 bytes: see the module docstring."""
    text = str(text)
    if len(text) > LIMIT:
        text = text[:LIMIT] + "..."
    out = ['"']
    for b in text.encode("utf-8", "replace"):
        if b in _ESCAPES:
            out.append(_ESCAPES[b])
        elif 0x20 <= b < 0x7F:
            out.append(chr(b))
        else:
            out.append(f"\\{b:03o}")  # always three digits: the next character is never part of it
    out.append('"')
    return "".join(out)


def md_code(text) -> str:
    """``text`` as a Markdown code span on one line (the fence outruns its backticks)."""
    s = _one_line(text)
    run = max((len(m) for m in re.findall(r"`+", s)), default=0)
    fence = "`" * (run + 1)
    pad = " " if s.startswith("`") or s.endswith("`") or not s.strip() else ""
    return f"{fence}{pad}{s}{pad}{fence}"


def origin(ctx) -> str:
    """"preset 'levant', scenario 'paper'": where the exported values come from (raw text: pass it
    through ``emit``)."""
    c = ctx["controller"]
    return f"preset {c.preset!r}" + (f", scenario {ctx['scenario']!r}" if ctx["scenario"] else "")
