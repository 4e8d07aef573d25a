"""Compile an exported library on the host and call it from Python (ctypes): for the parity tests
and software in the loop.

``compile_shared(lib, folder)`` writes the library's files into ``folder`` and builds a shared
object with the export's own warning flags (``docs.cflags``) plus ``-Werror``; ``CLaw`` calls its
``so3_<law>_eval`` (the law exactly as the Python law: normalised body, flat arrays).
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

from so3control.apps.export import docs
from so3control.apps.export.c import N_INPUT, Library
from so3control.components.controllers.base import AUX_SIZE
from so3control.exceptions import InputError


class BuildError(RuntimeError):
    """The C compiler refused a generated library (its output is in the message)."""


def compiler(cc: str = "gcc") -> str:
    path = shutil.which(cc)
    if path is None:
        raise InputError(f"the C compiler `{cc}` is not installed; install it (Debian: apt-get install {cc}) "
                         "or choose another with CC")
    return path


def write(lib: Library, folder) -> Path:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in lib.files.items():
        (folder / name).write_text(text)
    return folder


def compile_shared(lib: Library, folder, cc: str = "gcc", extra_c: str = "", extra_flags=()) -> Path:
    """Build ``lib<law>.so`` in ``folder`` from the library's sources (and ``extra_c``, a further
    source text compiled with them, e.g. a SIL entry point). Returns its path."""
    folder = write(lib, folder)
    sources = [f"{lib.name}.c", f"{lib.name}_params.c"]
    if extra_c:
        (folder / "extra.c").write_text(extra_c)
        sources.append("extra.c")
    out = folder / f"lib{lib.name}.so"
    cmd = [compiler(cc), *docs.cflags(lib.precision).split(), "-fPIC", "-shared", *extra_flags, *sources,
           "-o", out.name, "-lm"]
    r = subprocess.run(cmd, cwd=folder, capture_output=True, text=True)
    if r.returncode != 0 or r.stderr.strip():
        raise BuildError(f"{' '.join(cmd)} in {folder} failed or warned:\n{r.stderr}")
    return out


class CLaw:
    """The compiled ``so3_<law>_eval`` of a shared library, called with numpy arrays."""

    def __init__(self, path, lib: Library, n_params: int):
        self.lib = lib
        self.dll = ctypes.CDLL(os.fspath(path))
        self.real = np.float32 if lib.precision == "float" else np.float64
        ptr = ctypes.POINTER(ctypes.c_float if lib.precision == "float" else ctypes.c_double)
        self._ptr = ptr
        P = f"so3_{lib.name}"
        self._eval = getattr(self.dll, f"{P}_eval")
        self._eval.restype = None
        self._from = getattr(self.dll, f"{P}_params_from_array")
        self._from.restype = None
        self.n_params = n_params
        self._params = ctypes.create_string_buffer(8 * (n_params + 8))  # the struct (reals only)

    def _p(self, a):
        return a.ctypes.data_as(self._ptr)

    def set_params(self, flat) -> None:
        a = np.ascontiguousarray(flat, dtype=self.real)
        if a.shape != (self.n_params,):
            raise InputError(f"`params` must have {self.n_params} entries, got {a.shape}")
        self._from(self._params, self._p(a))

    def eval(self, inp, c):
        """(tau (3,), dc (state size,), aux (12,)) of the law at the flat input (34,) and state c."""
        inp = np.ascontiguousarray(inp, dtype=self.real)
        assert inp.shape == (N_INPUT,)
        n = max(self.lib.state_size, 1)
        c = np.ascontiguousarray(c, dtype=self.real) if self.lib.state_size else np.zeros(1, self.real)
        dc = np.zeros(n, self.real)
        aux = np.full(AUX_SIZE, np.nan, self.real)
        tau = np.zeros(3, self.real)
        self._eval(self._params, self._p(inp), self._p(c), self._p(dc), self._p(aux), self._p(tau))
        return tau, dc[: self.lib.state_size], aux
