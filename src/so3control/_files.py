"""Reading a TOML file given as a path or as the name of one shipped with the package."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from so3control.exceptions import InputError, suggest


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
    p = Path(path_or_name)
    if p.suffix != ".toml" and not p.exists():
        return builtin_text(package, str(path_or_name), what), str(path_or_name), None
    try:
        return p.read_text(), str(p), p.resolve().parent
    except FileNotFoundError:
        raise InputError(f"{what} file {str(p)!r} not found; built-in: {', '.join(builtin_names(package))}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read {what} file {str(p)!r}: {e}") from None


def parse_toml(text: str, source: str) -> dict:
    """The TOML ``text`` as a dict, or an InputError naming ``source`` and where the syntax breaks."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{source} is not valid TOML: {e}") from None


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
