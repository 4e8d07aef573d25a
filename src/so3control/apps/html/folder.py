"""Reading a results folder for its page, trusting none of it (issue 25): only regular files inside
the folder are opened, no symbolic link is followed (the file's and every folder's on the way), each
file's size is bounded before it is read, and its shape is checked (a JSON object of bounded
nesting; a table with rows and the columns its page draws). Anything else is an ``InputError``
naming the file (one line, exit 2 in the CLI); an ``OSError`` reading a file that passed is the
machine's (exit 3).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import stat
from pathlib import Path

from so3control._files import nesting_depth
from so3control.exceptions import InputError

MAX_JSON_BYTES = 64 << 20  # a metrics.json is a few kB, a tuning's validation.json a few MB
MAX_TABLE_BYTES = 2 << 30  # a log or a sweep's trials: 2 GiB is far beyond what a command writes
MAX_JSON_DEPTH = 16  # the commands write at most 6 levels (tune.json's spec)


def member(d: Path, name: str, kind: str = "file") -> Path | None:
    """``d/name`` when it is a regular file (``kind="file"``) or a folder (``kind="dir"``) inside
    ``d`` reached through no symbolic link; None when absent; an InputError when it is a link, a
    FIFO, a device or the other kind."""
    d = Path(d)
    p = d
    parts = Path(name).parts
    if any(part in ("..", "") for part in parts) or Path(name).is_absolute():
        raise InputError(f"{d / name} lies outside {d}; a report reads only the files inside its folder")
    for i, part in enumerate(parts):
        p = p / part
        try:
            st = os.lstat(p)
        except FileNotFoundError:
            return None
        except NotADirectoryError:
            raise InputError(f"{p.parent} is not a folder; the page needs {name} inside {d}") from None
        if stat.S_ISLNK(st.st_mode):
            raise InputError(f"{p} is a symbolic link; a report reads only the files inside its folder, not "
                             "what a link points to (copy the file in its place)")
        last = i == len(parts) - 1
        want_dir = not last or kind == "dir"
        if want_dir and not stat.S_ISDIR(st.st_mode):
            raise InputError(f"{p} is not a folder; give the results folder as the command wrote it")
        if not want_dir and not stat.S_ISREG(st.st_mode):
            what = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file (a FIFO, socket or device)"
            raise InputError(f"{p} is {what}; the page reads it as a file (remove it, or rerun the command)")
    return p


def exists(d: Path, name: str, kind: str = "file") -> bool:
    """Whether ``member`` finds ``name`` (an InputError when it is there but not to be read)."""
    return member(d, name, kind) is not None


MAX_LISTED = 10_000  # files a page lists (a command writes a few dozen; a sweep's figures a few hundred)


def listing(d: Path, depth: int = 3) -> list[str]:
    """The regular files of ``d`` and of its folders (``depth`` levels), as relative paths
    (``paper/metrics.json``), sorted: no symbolic link is followed or listed, nor a hidden entry
    (a temporary file), and at most ``MAX_LISTED`` are returned."""
    out: list[str] = []

    def walk(p: Path, at: str, level: int) -> None:
        try:
            entries = sorted(os.scandir(p), key=lambda e: e.name)
        except OSError:  # a folder that cannot be read is not listed
            return
        for e in entries:
            if e.name.startswith(".") or e.is_symlink() or len(out) >= MAX_LISTED:
                continue
            if e.is_file(follow_symlinks=False):
                out.append(at + e.name)
            elif level < depth and e.is_dir(follow_symlinks=False):
                walk(p / e.name, f"{at}{e.name}/", level + 1)

    walk(Path(d), "", 1)
    return out


def _open(d: Path, name: str, limit: int, required: bool):
    """The binary file ``d/name`` opened without following a link, checked regular and at most
    ``limit`` bytes (before a byte is read); None when absent and not ``required``."""
    p = member(d, name)
    if p is None:
        if required:
            raise InputError(f"{d / name} is missing; the page of this folder needs it (rerun the command)")
        return None
    fd = os.open(p, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
    f = os.fdopen(fd, "rb")
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):  # replaced since member() looked
        f.close()
        raise InputError(f"{p} is not a regular file; the page reads only regular files")
    if st.st_size > limit:
        f.close()
        raise InputError(f"{p} is {st.st_size / 2**20:,.0f} MiB, more than the {limit >> 20:,} MiB the page "
                         "reads from such a file; it is not what the command wrote (rerun the command)")
    return f


def checked(d: Path, name: str, limit: int) -> Path:
    """``d/name``, a regular file inside ``d`` of at most ``limit`` bytes that can be opened (for a
    reader that opens it by name: SQLite)."""
    _open(d, name, limit, required=True).close()
    return d / name


def read_bytes(d: Path, name: str, limit: int = MAX_JSON_BYTES, required: bool = True) -> bytes | None:
    f = _open(d, name, limit, required)
    if f is None:
        return None
    with f:
        data = f.read(limit + 1)
    if len(data) > limit:
        raise InputError(f"{d / name} is larger than the {limit >> 20:,} MiB the page reads from such a file")
    return data


def read_json(d: Path, name: str, required: bool = True) -> dict | None:
    """The JSON object in ``d/name``: UTF-8, at most ``MAX_JSON_BYTES``, nesting at most
    ``MAX_JSON_DEPTH`` levels; None when absent and not ``required``."""
    data = read_bytes(d, name, MAX_JSON_BYTES, required)
    if data is None:
        return None
    p = d / name
    try:
        value = json.loads(data.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise InputError(f"{p} is not UTF-8 text ({e.reason} at byte {e.start}); it is not what the command "
                         "wrote (rerun the command)") from None
    except RecursionError:
        raise InputError(f"{p} nests too deeply to be read (more than {MAX_JSON_DEPTH} levels); it is not what "
                         "the command wrote (rerun the command)") from None
    except ValueError as e:
        raise InputError(f"{p} is not valid JSON ({' '.join(str(e).split())}); rerun the command") from None
    if not isinstance(value, dict):
        raise InputError(f"{p} must hold a JSON object, got {type(value).__name__}; rerun the command")
    if nesting_depth(value) > MAX_JSON_DEPTH:
        raise InputError(f"{p} nests more than {MAX_JSON_DEPTH} levels deep; it is not what the command wrote "
                         "(rerun the command)")
    return value


def field(p: Path, table: dict, key: str, kinds, default=None, what: str = ""):
    """``table[key]`` when it is one of ``kinds`` (``str``, ``float``: a number, ``dict``, ``list``,
    ``type(None)``), else ``default`` when it is absent, else an InputError naming ``p`` and the key.
    A number comes back as a float (a JSON integer beyond a float's range is refused)."""
    if key not in table:
        return default
    v = table[key]
    if float in kinds and isinstance(v, (int, float)) and not isinstance(v, bool):
        try:
            return float(v)
        except OverflowError:
            pass
    elif any(k is not float and isinstance(v, k) and not isinstance(v, bool) for k in kinds):
        return v
    names = " or ".join({str: "a string", float: "a number", dict: "an object", list: "a list",
                         type(None): "null"}[k] for k in kinds)
    raise InputError(f'{p}: "{key}"{what} must be {names}, got {_short(v)}; rerun the command')


def _short(v) -> str:
    s = " ".join(repr(v).split())
    return s if len(s) <= 60 else s[:57] + "..."


def numbers(p: Path, table: dict) -> dict[str, float]:
    """The numeric entries of ``table`` (null as NaN) as floats; other entries are left out."""
    out = {}
    for k, v in table.items():
        if v is None:
            out[k] = math.nan
        elif isinstance(v, (int, float)):
            out[k] = field(p, table, k, (float,))
    return out


def read_table(d: Path, name: str, columns=(), numeric=None, text=(), required: bool = True):
    """The ``pyarrow.Table`` in ``d/name`` (Parquet or CSV by its suffix), with at least one row,
    the ``columns``, the ``numeric`` ones (all, when None) of a number or boolean type and the
    ``text`` ones of a string type; None when absent and not ``required``."""
    import pyarrow as pa

    f = _open(d, name, MAX_TABLE_BYTES, required)
    if f is None:
        return None
    p = d / name
    with f:
        try:
            if name.endswith(".parquet"):
                import pyarrow.parquet as pq

                # what the table unpacks to, from the footer (a few kB at the end), before a row is read: 8
                # bytes a cell (a column of zeros encodes and compresses a million-fold), or the row groups'
                # own count where larger (text)
                meta = pq.ParquetFile(f).metadata
                unpacked = max(8 * meta.num_rows * meta.num_columns,
                               sum(meta.row_group(i).total_byte_size for i in range(meta.num_row_groups)))
                if unpacked > MAX_TABLE_BYTES:
                    raise InputError(f"{p} unpacks to {unpacked / 2**20:,.0f} MiB, more than the "
                                     f"{MAX_TABLE_BYTES >> 20:,} MiB the page reads from such a file; it is not "
                                     "what the command wrote (rerun the command)")
                f.seek(0)
                table = pq.read_table(f)
            else:
                import pyarrow.csv as pacsv

                table = pacsv.read_csv(f)
            names = table.column_names  # a header that is not UTF-8 fails here
        except InputError:
            raise
        except (pa.ArrowException, ValueError) as e:  # pyarrow's errors of content (ArrowInvalid is a ValueError)
            kind = "Parquet" if name.endswith(".parquet") else "CSV"
            reason = " ".join(str(e).split())
            raise InputError(f"{p} is not a readable {kind} table ({reason[:120]}); rerun the command") from None
    if len(set(names)) != len(names):
        raise InputError(f"{p} names a column twice; rerun the command")
    missing = [c for c in columns if c not in names]
    if missing:
        raise InputError(f"{p} lacks the column(s) {', '.join(map(repr, missing[:5]))}"
                         f"{' ...' if len(missing) > 5 else ''}; it is not what the command wrote (rerun it)")
    if table.num_rows == 0:
        raise InputError(f"{p} has no rows; nothing to draw (rerun the command)")
    for c in names if numeric is None else numeric:
        if c in names:
            t = table.schema.field(c).type
            if not (pa.types.is_integer(t) or pa.types.is_floating(t) or pa.types.is_boolean(t)
                    or pa.types.is_null(t)):
                raise InputError(f"{p}: column {c!r} must hold numbers, got {t}; rerun the command")
    for c in text:
        if c in names:
            t = table.schema.field(c).type
            if not (pa.types.is_string(t) or pa.types.is_large_string(t)):
                raise InputError(f"{p}: column {c!r} must hold text, got {t}; rerun the command")
    return table


def read_csv_rows(d: Path, name: str, columns, text=(), required: bool = True) -> list[dict] | None:
    """The rows of the CSV file ``d/name`` as dicts, a cell that reads as a number a float (but the
    ``text`` columns kept as written); at least one row, every row with the ``columns``."""
    data = read_bytes(d, name, MAX_TABLE_BYTES, required)
    if data is None:
        return None
    p = d / name
    try:
        rows = list(csv.DictReader(io.StringIO(data.decode("utf-8"), newline="")))
    except UnicodeDecodeError as e:
        raise InputError(f"{p} is not UTF-8 text ({e.reason} at byte {e.start}); rerun the command") from None
    except csv.Error as e:
        raise InputError(f"{p} is not a readable CSV table ({e}); rerun the command") from None
    if not rows:
        raise InputError(f"{p} has no rows; nothing to show (rerun the command)")
    for i, r in enumerate(rows):
        missing = [c for c in columns if not isinstance(r.get(c), str)]
        if missing or None in r:
            why = f"lacks {missing[0]!r}" if missing else "has more cells than its header"
            raise InputError(f"{p}: row {i + 1} {why}; it is not what the command wrote (rerun the command)")
        for k, v in r.items():
            if k in text:
                continue
            try:
                r[k] = float(v)
            except ValueError:
                pass
    return rows
