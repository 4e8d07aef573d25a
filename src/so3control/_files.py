"""Reading a TOML file given as a path or as the name of one shipped with the package."""

from __future__ import annotations

import os
import stat
import tomllib
from importlib import resources
from pathlib import Path

from so3control.exceptions import InputError, suggest

# The largest spec file read: every shipped file is a few kB, and a file of many MB is a mistake
# (or a device: ``run /dev/zero``) that would otherwise be read whole into memory.
MAX_BYTES = 1 << 20
MAX_DEPTH = 64  # levels of nested tables and arrays (the shipped files have 4)


def builtin_names(package: str) -> list[str]:
    """Names (without .toml) of the files shipped in ``package``, e.g. "so3control.scenarios"."""
    return sorted(p.name[:-5] for p in resources.files(package).iterdir() if p.name.endswith(".toml"))


def builtin_text(package: str, name: str, what: str) -> str:
    names = builtin_names(package)
    if name not in names:
        raise InputError(f"no {what} file or built-in {what} {name!r}" + suggest(name, names))
    return resources.files(package).joinpath(f"{name}.toml").read_text()


def read(path_or_name, package: str, what: str) -> tuple[str, str, Path | None]:
    """(text, source, folder of the file or None for a built-in): a path that exists or ends in
    .toml is a file, anything else the name of a built-in ``what`` of ``package``."""
    if not isinstance(path_or_name, (str, os.PathLike)):
        raise InputError(f"a {what} must be a file path or the name of a built-in {what}, got {path_or_name!r}")
    p = Path(path_or_name)
    if p.suffix != ".toml" and not exists(p):
        return builtin_text(package, str(path_or_name), what), str(path_or_name), None
    hint = f"; built-in: {', '.join(builtin_names(package))}"
    return read_file(p, what, hint), str(p), p.resolve().parent


def exists(p) -> bool:
    """Whether ``p`` names something, False (not an OSError) for a name the system refuses: too long,
    a NUL byte, a component that is not a directory."""
    try:
        return Path(p).exists()
    except (OSError, ValueError):
        return False


def read_file(p: Path, what: str, hint: str = "; give the path of a .toml file") -> str:
    """The text of the regular file ``p`` (at most ``MAX_BYTES``), or an InputError in one line:
    a FIFO, a device or a directory is refused before it is opened (reading it could hang or never end)."""
    try:
        st = p.stat()
    except FileNotFoundError:
        raise InputError(f"{what} file {str(p)!r} not found{hint}") from None
    except (OSError, ValueError) as e:
        raise InputError(f"cannot read {what} file {str(p)!r}: {e}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a directory" if stat.S_ISDIR(st.st_mode) else "not a regular file (a FIFO, socket or device)"
        raise InputError(f"{what} file {str(p)!r} is {kind}; give the path of a .toml file")
    if st.st_size > MAX_BYTES:
        raise InputError(f"{what} file {str(p)!r} is {st.st_size / 2**20:.3g} MiB, larger than the "
                         f"{MAX_BYTES >> 20} MiB a spec file may be; a spec is a few kB (split it, or check the path)")
    try:
        with open(p, "rb") as f:
            data = f.read(MAX_BYTES + 1)  # the file may have grown since stat
    except OSError as e:
        raise InputError(f"cannot read {what} file {str(p)!r}: {e.strerror or e}") from None
    if len(data) > MAX_BYTES:
        raise InputError(f"{what} file {str(p)!r} is larger than the {MAX_BYTES >> 20} MiB a spec file may be")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(f"{what} file {str(p)!r} is not UTF-8 text ({e.reason} at byte {e.start}); "
                         "give a TOML text file") from None


def parse_toml(text: str, source: str) -> dict:
    """The TOML ``text`` as a dict, or an InputError naming ``source`` and where the syntax breaks
    (or that it is too large, or nests too deeply for the parser)."""
    if not isinstance(text, str):
        raise InputError(f"{source}: TOML text must be a string, got {type(text).__name__}")
    if len(text) > MAX_BYTES:
        raise InputError(f"{source} is {len(text) / 2**20:.3g} M characters, larger than the "
                         f"{MAX_BYTES >> 20} MiB a spec may be")
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{source} is not valid TOML: {e}") from None
    except RecursionError:
        raise InputError(f"{source} nests tables or arrays too deeply for the TOML parser; "
                         f"a spec needs a few levels (at most {MAX_DEPTH}), not thousands") from None
    depth = nesting_depth(raw)
    if depth > MAX_DEPTH:
        raise InputError(f"{source} nests tables or arrays {depth} deep, more than the {MAX_DEPTH} levels a spec "
                         "may have; a spec needs a few levels")
    return raw


def nesting_depth(value) -> int:
    """How deeply tables and arrays nest in ``value`` (a scalar: 0), without recursion."""
    depth, stack = 0, [(value, 0)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, dict):
            v = list(v.values())
        if isinstance(v, (list, tuple)):
            depth = max(depth, d + 1)
            if depth > MAX_DEPTH:
                return depth
            stack.extend((x, d + 1) for x in v)
    return depth


def safe_name(label: str) -> str:
    """``label`` as a file name that stays in its folder: letters, digits, '-', '.' and '_' kept,
    anything else (a '/', '..', a space) becomes '_', no leading '.' or '-'."""
    name = "".join(ch if (ch.isalnum() and ch.isascii()) or ch in "-._" else "_" for ch in str(label))
    name = name.lstrip("._-").rstrip("_")
    return name[:100] or "unnamed"


def distinct_names(labels, what: str) -> dict:
    """label → :func:`safe_name` of each label, refusing two labels that would share a file name."""
    out, seen = {}, {}
    for label in labels:
        name = safe_name(label)
        if name.lower() in seen and seen[name.lower()] != label:
            raise InputError(f"{what} labels {seen[name.lower()]!r} and {label!r} would write the same files "
                             f"({name}_*); give them distinct `label`s")
        seen[name.lower()] = label
        out[label] = name
    return out
