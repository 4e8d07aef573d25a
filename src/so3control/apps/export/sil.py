"""Software in the loop: the exported C law, compiled on the host, as the controller of the simulator.

``c_controller(controller, precision, control_period)`` returns a controller of the same class,
gains and state as ``controller`` whose ``law`` calls the compiled C (``so3_<law>_eval``, the law as
translated by ``translate``) instead of the Python. The simulator's sampled mode then runs the C
law at the control rate, exactly where a flight controller would run it:

- the numbers the C sees are ``real_t``: the inputs (R, Omega, the reference, the applied torque),
  the parameters and the state are rounded to float in a float build, and the law computes in float;
- the state advances as ``so3_<law>_step`` advances it, ``x ← x + T·dx/dt`` in ``real_t``: the
  law returns dx/dt = (x_next − x)/T with x_next computed in ``real_t``, so the loop's Euler update
  x + T·dx/dt lands on x_next (to within a double rounding, far below float's) and the state the
  loop carries is the float state of the C;
- the J normalisation stays outside the law, in the loop (``_loop.control``), as for the Python law.

How numba calls the C: each library is compiled once into ``<cache dir>/sil/<digest>/`` and a
module ``so3control_sil_<digest>`` is written beside the loop kernels (``_kernel.kernels_dir()``)
and run from its text into ``sys.modules`` (``_trust.run_text``). It loads the shared object (``llvmlite.binding.load_library_permanently``) and
declares its entry point ``so3sil_<digest>`` as a ``numba.types.ExternalFunction``, called by name
from a jitted ``law``; the loop kernel imports that ``law`` by name, so both stay in numba's disk
cache (a symbol, not an address, is compiled in). The digest covers the generated C, the precision
and the control period, so a changed law or gain set is a new library and a new module.

The cache is not trusted (``sil_module``): a library's folder records the digest of the sources it
was built from and of the .so it built (``built.json``), and the .so is loaded only when both
match (this process's sources, the file as it is now); a truncated or replaced one is built again.
The module is run from the text this process generated, never from its file's byte code.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from so3control import _trust
from so3control.apps.export import build
from so3control.apps.export import c as ec
from so3control.components.controllers.base import AUX_SIZE, Controller
from so3control.exceptions import InputError, warn

_CLASSES: dict[tuple, type] = {}
_MODULES: dict[str, object] = {}


def sil_dir() -> Path:
    from so3control._jit import cache_dir

    return cache_dir() / "sil"


def _entry_c(lib: ec.Library, digest: str) -> str:
    P = f"so3_{lib.name}"
    n, nx = lib.state_size, max(lib.state_size, 1)
    if lib.precision == "float":
        update = f"""    for (i = 0; i < {n}; ++i) {{  /* the state as step advances it, in real_t */
        real_t next = cs[i] + (real_t)dt * dcs[i];
        dc[i] = ((double)next - c[i]) / dt;
    }}"""
    else:
        update = (f"    (void)dt;  /* the loop's Euler step in double is step's own */\n"
                  f"    for (i = 0; i < {n}; ++i) dc[i] = dcs[i];")
    return f"""/* Software-in-the-loop entry point: doubles in, the law in real_t, doubles out. */
#include "{lib.name}.h"

__attribute__((visibility("default")))
void so3sil_{digest}(const double *params, const double *in, const double *c, double dt, double *dc, double *aux,
                   double *tau);

void so3sil_{digest}(const double *params, const double *in, const double *c, double dt, double *dc, double *aux,
                   double *tau)
{{
    real_t p[{P.upper()}_N_PARAMS], x[{ec.N_INPUT}], cs[{nx}], dcs[{nx}], a[{AUX_SIZE}], t[3];
    {P}_params pp;
    int i;
    for (i = 0; i < {P.upper()}_N_PARAMS; ++i) p[i] = (real_t)params[i];
    for (i = 0; i < {ec.N_INPUT}; ++i) x[i] = (real_t)in[i];
    for (i = 0; i < {nx}; ++i) {{ cs[i] = 0; dcs[i] = 0; }}
    for (i = 0; i < {n}; ++i) cs[i] = (real_t)c[i];
    for (i = 0; i < {AUX_SIZE}; ++i) a[i] = (real_t)aux[i];
    {P}_params_from_array(&pp, p);
    {P}_eval(&pp, x, cs, dcs, a, t);
{update}
    for (i = 0; i < {AUX_SIZE}; ++i) aux[i] = a[i];
    for (i = 0; i < 3; ++i) tau[i] = t[i];
}}
"""


def _module_text(lib: ec.Library, digest: str, so: Path, controller: Controller, T: float) -> str:
    params = controller.params
    lines = []
    k = 0
    for name, v in zip(params._fields, params):
        if isinstance(v, tuple):
            for i in range(len(v)):
                lines.append(f"    pa[{k}] = p.{name}[{i}]")
                k += 1
        else:
            lines.append(f"    pa[{k}] = p.{name}")
            k += 1
    lines.append(f"    pa[{k}] = 1.0  # alpha: the loop applies the normalisation")
    n_params = k + 1
    fill = []
    pos = 1
    for arg, size in (("R", 9), ("Omega", 3), ("R_d", 9), ("Omega_d", 3), ("dOmega_d", 3), ("ddOmega_d", 3),
                      ("tau_applied", 3)):
        for i in range(size):
            fill.append(f"    x[{pos + i}] = {arg}[{i}]")
        pos += size
    doc = f"Generated by so3control.apps.export.sil: the C law `{controller.name}` ({lib.precision}) at T = {T!r} s. Do not edit."
    return f'''{doc!r}  # (names as Python literals: data, never code)
import llvmlite.binding as _llvm
import numpy as np
from numba import types as _t

from so3control._jit import jit

_llvm.load_library_permanently({str(so)!r})
_P = _t.CPointer(_t.float64)
_sil = _t.ExternalFunction("so3sil_{digest}", _t.void(_P, _P, _P, _t.float64, _P, _P, _P))
T_CTRL = {T!r}


@jit
def law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
    pa = np.empty({n_params})
{chr(10).join(lines)}
    x = np.empty({ec.N_INPUT})
    x[0] = t
{chr(10).join(fill)}
    tau = np.empty(3)
    _sil(pa.ctypes, x.ctypes, c.ctypes, T_CTRL, dc.ctypes, aux.ctypes, tau.ctypes)
    return (tau[0], tau[1], tau[2])
'''


RECORD = "built.json"  # in each library's folder: the digest of the sources compiled, and of the .so built


def _sources_digest(lib: ec.Library, extra_c: str, flags) -> str:
    """The sha256 of everything compiled into a SIL library (as this process generated it)."""
    import hashlib

    h = hashlib.sha256(json.dumps({"files": lib.files, "extra_c": extra_c, "flags": list(flags)},
                                  sort_keys=True).encode())
    return h.hexdigest()


def _file_digest(path: Path) -> str | None:
    import hashlib

    try:
        with open(path, "rb") as f:
            return hashlib.file_digest(f, "sha256").hexdigest()
    except OSError:
        return None


def _sound(folder: Path, so: Path, sources: str) -> bool:
    """Whether ``folder`` holds the library built from ``sources``: its record names that digest and
    the digest of the .so as it was built, and the .so still has it (not truncated, not replaced)."""
    try:
        record = json.loads((folder / RECORD).read_text())
    except (OSError, ValueError):
        return False
    return (isinstance(record, dict) and record.get("sources") == sources
            and record.get("so") is not None and record.get("so") == _file_digest(so))


def _build(lib: ec.Library, digest: str, folder: Path, so: Path, extra_c: str, flags, sources: str) -> None:
    """Build the library in a new folder beside ``folder``, record its digests, and rename it into
    place (atomic: another process may build the same library); a damaged ``folder`` is moved
    aside first and removed."""
    sil_dir().mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=sil_dir(), prefix=f".{digest}."))
    aside = None
    try:
        built = build.compile_shared(lib, tmp, extra_c=extra_c, extra_flags=flags)
        record = {"sources": sources, "so": _file_digest(built)}
        (tmp / RECORD).write_text(json.dumps(record, indent=1) + "\n")
        if folder.exists() or folder.is_symlink():
            aside = Path(tempfile.mkdtemp(dir=sil_dir(), prefix=f".{digest}.old."))
            os.rename(folder, aside / "lib")
        try:
            os.rename(tmp, folder)
        except OSError:
            if not _sound(folder, so, sources):  # another process's build, if it is sound
                raise
    finally:
        for p in (tmp, aside):
            if p is not None and (p.exists() or p.is_symlink()):
                shutil.rmtree(p, ignore_errors=True)


def sil_module(controller: Controller, precision: str, control_period: float):
    """The generated module whose ``law`` calls the compiled C law (built and written once).

    Nothing in the cache is trusted: the library is loaded only when its folder's record says it
    was built from the sources this process generated and the .so still has the digest it had when
    built; otherwise (truncated, replaced, a record missing) it is built again, with a warning when
    a record was there. The module's file is written again when it does not hold this process's
    text, and run from that text, never from byte code."""
    import hashlib

    from so3control._jit import private_dir
    from so3control.loop._kernel import _holds, _write, kernels_dir

    lib = ec.generate(controller, precision, rate_hz=1.0 / control_period)
    key = hashlib.sha256(f"{lib.digest}\0{precision}\0{control_period!r}\0{controller.params._fields}".encode())
    digest = key.hexdigest()[:20]
    name = f"so3control_sil_{digest}"
    if name in _MODULES:
        return _MODULES[name]
    folder = sil_dir() / digest
    so = folder / f"lib{lib.name}.so"
    extra_c, flags = _entry_c(lib, digest), ("-fvisibility=hidden",)
    sources = _sources_digest(lib, extra_c, flags)
    if not _sound(folder, so, sources):
        if (folder / RECORD).exists():  # (a folder without one: built before records were kept)
            warn(f"the compiled C law {so} does not match what was built from its sources (damaged, "
                 "truncated or another's); building it again")
        _build(lib, digest, folder, so, extra_c, flags, sources)
    kdir = private_dir(kernels_dir())
    path = kdir / f"{name}.py"
    text = _module_text(lib, digest, so, controller, control_period)
    if not _holds(path, text):
        if path.exists() or path.is_symlink():
            warn(f"the SIL module {path} was damaged or another's; writing it again")
        _write(kdir, path, text)
    try:
        module = _trust.run_text(name, path, text)
    except (OSError, RuntimeError) as e:  # llvmlite cannot load the library (changed since it was checked)
        raise InputError(f"cannot load the compiled C law {so} ({str(e).splitlines()[0] if str(e) else e}); "
                         f"remove {folder} (it is built again)") from None
    _MODULES[name] = module
    return module


def c_controller(controller: Controller, precision: str = "double", control_period: float | None = None) -> Controller:
    """``controller`` with its law replaced by the compiled C law in ``precision``, for a loop sampled
    at ``control_period`` [s] (the simulator's sampled mode, or ``update`` with that dt)."""
    if not isinstance(controller, Controller):
        raise InputError(f"`controller` must be a so3control Controller, got {type(controller).__name__}")
    if precision not in ("double", "float"):
        raise InputError(f"`controller.precision` must be 'double' or 'float', got {precision!r}")
    if control_period is None or not control_period > 0:
        raise InputError("the C law runs at a control rate: give `control_period` [s] > 0 "
                         "(in a scenario: simulation.control = 'sampled' with control_rate_hz)")
    module = sil_module(controller, precision, float(control_period))
    cls = type(controller)
    key = (cls, module.__name__)
    sub = _CLASSES.get(key)
    if sub is None:
        def update(self, t, R, Omega, dt=None, reference=None, tau_applied=None, **ref):
            """``Controller.update`` at the period the C law was built for (``control_period``)."""
            if dt is None or abs(float(dt) - self.control_period) > 1e-9 * self.control_period:
                raise InputError(f"`dt` must be the control period the C law was built for, "
                                 f"{self.control_period:g} s, got {dt!r}; build it for your rate with c_controller")
            return cls.update(self, t, R, Omega, dt=dt, reference=reference, tau_applied=tau_applied, **ref)

        sub = type(f"C{cls.__name__}", (cls,), {
            "law": module.law, "implementation": "c", "precision": precision, "control_period": float(control_period),
            "update": update, "__module__": cls.__module__,
            "__doc__": f"{cls.__name__} with its law compiled from the exported C ({precision}).",
        })
        _CLASSES[key] = sub
    import copy

    out = copy.copy(controller)
    out.__class__ = sub
    out.state = controller.state.copy()
    out.python_controller = controller  # what ``export`` translates
    return out
