"""The C99 export (``so3control.apps.export``): every law translated from its Python, compiled warning-free
by gcc and clang, and equal to the Python law.

Parity: for every exported law, the double build and the Python law agree on the torque, the state
derivative and the aux outputs (dτ/dt, d̄, s, x1) over 10⁴ random states, references and gains to
1e-12 relative (‖C − Py‖∞ / ‖Py‖∞ per output vector; measured: 0, the same operations in the same
order). The float build, fed the float-rounded inputs, agrees with the Python law in double on those
same inputs to FLOAT_BOUND = 5e-4 relative at worst and FLOAT_MEDIAN = 1e-6 at the median (measured:
worst 7.1e-5 (geometric_pid, dstate: cancellation in e_Omega + c2 e_R), ≤ 1e-5 for the others; median ≤ 1e-7,
about one float ulp).
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from so3control.apps.export import build
from so3control.apps.export import c as ec
from so3control.apps.export.translate import TranslationError
from so3control.components.controllers import CONTROLLERS
from so3control.components.controllers.base import AUX_SIZE, J_REF

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))
import my_pd  # noqa: E402

LAWS = {**CONTROLLERS, "my_pd": my_pd.MyPD}
N_SAMPLES = int(__import__("os").environ.get("SO3_EXPORT_SAMPLES", 10_000))
DOUBLE_BOUND = 1e-12
FLOAT_BOUND = 5e-4
FLOAT_MEDIAN = 1e-6
LIBM_ALLOWED = {"sqrt", "pow", "fabs", "copysign"}
LIBM_EXTRA = {"px4_cascade": {"atan2", "sin", "cos", "sincos"}}  # PX4's yaw blend: atan2, then cos and sin
HAVE_CLANG = shutil.which("clang") is not None


def _rotation(rng) -> np.ndarray:
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _random_controller(cls, rng, k: int):
    """A controller with random gains around preset number k (cycling through the presets, so the
    paper's law runs both ``paper`` and ``levant``) and a random SPD model J (α ≠ 1)."""
    preset = sorted(cls.PRESETS)[k % len(cls.PRESETS)]
    gains = {}
    for f in dataclasses.fields(cls.GainsType):
        v = cls.PRESETS[preset].get(f.name, f.default)
        if f.name in ("a", "b"):
            continue  # odd integers with 1 < a/b < 2: the preset's
        if f.name == "xi":
            gains[f.name] = rng.uniform(0.3, 0.7)
        elif f.name == "yaw_weight":
            gains[f.name] = rng.uniform(0.2, 1.0)
        elif f.name == "k_fb":  # INDI's actuator feedback, a blend in [0, 1]
            gains[f.name] = rng.uniform(0.0, 1.0)
        elif f.name in ("thrust_min", "thrust_max", "collective_thrust"):  # a hover the rotors can hold
            gains[f.name] = v * math.exp(rng.uniform(-0.1, 0.1))
        elif f.name == "rotor_inertia":  # [kg·m²]: a rotor's, up to 10⁻⁴ (a 0.5 kg·m² one is 10⁴ times any)
            gains[f.name] = 0.0 if rng.random() < 0.5 else rng.uniform(0.0, 1e-4)
        elif v == 0:  # k_aw, phi, rate feed-forward, ...: off half the time
            gains[f.name] = 0.0 if rng.random() < 0.5 else rng.uniform(0.0, 0.5)
        else:
            gains[f.name] = v * math.exp(rng.uniform(-0.5, 0.5))
    # a rigid body's inertia, full (not diagonal): J_x = S_y + S_z, ... from second moments S ≥ 0 (so
    # the triangle inequality holds), in principal axes turned by a random rotation Q
    S = rng.uniform(0.02, 0.1, 3)
    Q = _rotation(rng)
    J = Q @ np.diag([S[1] + S[2], S[0] + S[2], S[0] + S[1]]) @ Q.T
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the paper's k_c ≤ 1
        return cls(J, preset, **gains)


def _rounded(params, real):
    """Params with every number rounded to ``real`` (the float build's view of them)."""
    r = lambda x: float(real(x))  # noqa: E731
    return type(params)(*[tuple(map(r, v)) if isinstance(v, tuple) else r(v) for v in params])


def _rel(a, b) -> float:
    """‖a − b‖∞ / ‖b‖∞ over the entries b has (NaN: the law does not write it; both must agree)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert np.array_equal(np.isnan(a), np.isnan(b)), (a, b)
    m = ~np.isnan(b)
    if not m.any():
        return 0.0
    scale = np.max(np.abs(b[m]))
    return float(np.max(np.abs(a[m] - b[m])) / scale) if scale > 0 else float(np.max(np.abs(a[m])))


def _T(a) -> tuple:
    return tuple(float(x) for x in a)


def parity(cls, claw: build.CLaw, n: int, seed: int = 0) -> np.ndarray:
    """(n, 3) relative errors of (torque, state derivative, aux) of the C law against the Python law."""
    rng = np.random.default_rng(seed)
    real = claw.real
    ns = cls.state_size
    out = np.zeros((n, 3))
    for k in range(n):
        ctrl = _random_controller(cls, rng, k)
        inp = np.concatenate([[rng.uniform(0.0, 20.0)], _rotation(rng).ravel(), rng.normal(0, 2, 3),
                              _rotation(rng).ravel(), rng.normal(0, 1, 3), rng.normal(0, 2, 3), rng.normal(0, 5, 3),
                              rng.normal(0, 1, 3)])
        c = rng.normal(0, 0.5, ns)
        if cls.torque_state_index >= 0 and k % 2:
            i = cls.torque_state_index
            inp[31:34] = c[i:i + 3]  # the applied torque = the commanded one
        inp, c = inp.astype(real).astype(float), c.astype(real).astype(float)
        flat = ec.params_array(ctrl).astype(real).astype(float)
        claw.set_params(flat)
        tau_c, dc_c, aux_c = claw.eval(inp, c)
        params = _rounded(ctrl.params, real)
        aux = np.full(AUX_SIZE, np.nan)
        dc = np.zeros(max(ns, 1))
        tau = cls.law(inp[0], _T(inp[1:10]), _T(inp[10:13]), _T(inp[13:22]), _T(inp[22:25]), _T(inp[25:28]),
                      _T(inp[28:31]), _T(inp[31:34]), c, params, dc, aux)
        out[k] = (_rel(tau_c, tau), _rel(dc_c, dc[:ns]) if ns else 0.0, _rel(aux_c, aux))
    return out


def _base(cls):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return cls(J_REF)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """(law name, precision) -> (Library, CLaw), built once with gcc."""
    cache = {}

    def get(name, precision):
        if (name, precision) not in cache:
            ctrl = _base(LAWS[name])
            lib = ec.generate(ctrl, precision)
            so = build.compile_shared(lib, tmp_path_factory.mktemp(f"{name}_{precision}"))
            cache[name, precision] = (lib, build.CLaw(so, lib, len(ec.params_array(ctrl))))
        return cache[name, precision]

    return get


# -- parity ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(LAWS))
def test_double_build_equals_the_python_law(name, built):
    _, claw = built(name, "double")
    err = parity(LAWS[name], claw, N_SAMPLES, seed=1)
    worst = err.max(axis=0)
    print(f"{name} double: worst relative error tau {worst[0]:.2e}, dstate {worst[1]:.2e}, aux {worst[2]:.2e}")
    assert worst.max() <= DOUBLE_BOUND, worst


@pytest.mark.parametrize("name", sorted(LAWS))
def test_float_build_is_within_its_bound(name, built):
    _, claw = built(name, "float")
    err = parity(LAWS[name], claw, N_SAMPLES, seed=2)
    worst, median = err.max(axis=0), np.median(err, axis=0)
    print(f"{name} float: worst {worst}, median {median}")
    assert worst.max() <= FLOAT_BOUND, worst
    assert median.max() <= FLOAT_MEDIAN, median
    if name != "open_loop":  # (a copy of its gains: exact in any precision)
        assert worst.max() > 0.0  # really single precision (a double build is exact)


def test_parity_catches_a_changed_coefficient(built, tmp_path):
    """The parity check can fail: the generated law with one coefficient changed by 1e-9 relative
    (0.5 → 0.5000000005 in the differentiator's sig(·, ½)) is caught by the double check."""
    lib, _ = built("continuous_smc", "double")
    src = lib.files["continuous_smc.c"]
    assert "so3_la_sig(dbar - v0, 0.5)" in src
    lib.files["continuous_smc.c"] = src.replace("so3_la_sig(dbar - v0, 0.5)", "so3_la_sig(dbar - v0, 0.5000000005)")
    try:
        so = build.compile_shared(lib, tmp_path)
        claw = build.CLaw(so, lib, len(ec.params_array(_base(LAWS["continuous_smc"]))))
        err = parity(LAWS["continuous_smc"], claw, 200, seed=3)
    finally:
        lib.files["continuous_smc.c"] = src
    assert err.max() > 1e-11


# -- the API: init and step against Controller.reset / update -------------------------------------


@pytest.mark.parametrize("name", ["continuous_smc", "px4_cascade", "geometric_pid", "super_twisting"])
def test_step_equals_controller_update(name, tmp_path):
    """init + step on a vehicle with α ≠ 1 give the torque, dτ/dt and d̄ of Controller.update (the
    J normalisation, the Euler step, the applied torque), over 300 steps of a tracking run."""
    import ctypes

    cls = LAWS[name]
    J = np.diag([0.03, 0.035, 0.05])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctrl = cls(J)
    lib = ec.generate(ctrl, "double")
    harness = f"""#include "{lib.name}.h"
void harness(const double *in, int n_steps, double dt, double *tau, double *dtau, double *dhat)
{{
    so3_{lib.name}_state s; so3_{lib.name}_params p; so3_{lib.name}_input x; so3_{lib.name}_output o;
    int k, i;
    for (k = 0; k < n_steps; ++k) {{
        const double *a = in + 34 * k;
        x.t = a[0];
        for (i = 0; i < 9; ++i) {{ x.R[i] = a[1 + i]; x.R_d[i] = a[13 + i]; }}
        for (i = 0; i < 3; ++i) {{ x.Omega[i] = a[10 + i]; x.Omega_d[i] = a[22 + i]; x.dOmega_d[i] = a[25 + i];
                                  x.ddOmega_d[i] = a[28 + i]; x.tau_applied[i] = a[31 + i]; }}
        x.tau_applied_known = 1;
        if (k == 0) so3_{lib.name}_init(&s, &p, &x);
        so3_{lib.name}_step(&s, &p, &x, dt, &o);
        for (i = 0; i < 3; ++i) {{
            tau[3 * k + i] = o.tau[i]; dtau[3 * k + i] = o.dtau[i]; dhat[3 * k + i] = o.dhat[i];
        }}
    }}
}}
"""
    so = build.compile_shared(lib, tmp_path, extra_c=harness)
    rng = np.random.default_rng(4)
    n, dt = 300, 2e-3
    R_d = _rotation(rng)
    rows = []
    R = np.eye(3)
    for k in range(n):
        R = _rotation(rng) if k % 50 == 0 else R
        rows.append(np.concatenate([[k * dt], R.ravel(), rng.normal(0, 0.5, 3), R_d.ravel(), rng.normal(0, 0.3, 9),
                                    rng.normal(0, 0.05, 3)]))
    first = rows[0]
    ctrl.reset(0.0, first[1:10].reshape(3, 3), first[10:13], R_d=R_d, Omega_d=first[22:25], dOmega_d=first[25:28],
               ddOmega_d=first[28:31])
    py_tau, py_dtau, py_dhat = [], [], []
    for a in rows:
        py_tau.append(ctrl.update(a[0], a[1:10].reshape(3, 3), a[10:13], dt=dt, R_d=R_d, Omega_d=a[22:25],
                                  dOmega_d=a[25:28], ddOmega_d=a[28:31],
                                  tau_applied=a[31:34] if ctrl.torque_state_index >= 0 else None))
        py_dtau.append(ctrl.dtau)
        py_dhat.append(ctrl.dhat)
    dll = ctypes.CDLL(str(so))
    P = ctypes.POINTER(ctypes.c_double)
    inp = np.ascontiguousarray(np.array(rows))
    tau, dtau, dhat = (np.zeros((n, 3)) for _ in range(3))
    dll.harness(inp.ctypes.data_as(P), n, ctypes.c_double(dt), tau.ctypes.data_as(P), dtau.ctypes.data_as(P),
                dhat.ctypes.data_as(P))
    assert ctrl.alpha != 1.0
    for c_out, py in ((tau, py_tau), (dtau, py_dtau), (dhat, py_dhat)):
        py = np.array(py)
        assert np.array_equal(np.isnan(c_out), np.isnan(py))
        m = ~np.isnan(py)
        if m.any():
            assert np.max(np.abs(c_out[m] - py[m])) <= 1e-12 * max(np.max(np.abs(py[m])), 1e-300)


# -- builds: warning-free, only libm, no globals -----------------------------------------------------


def _objects(lib, folder, cc):
    build.write(lib, folder)
    objs = []
    for src in (f"{lib.name}.c", f"{lib.name}_params.c"):
        obj = folder / (src[:-2] + f".{cc}.o")
        cmd = [build.compiler(cc), *build.docs.cflags(lib.precision).split(), "-c", src, "-o", obj.name]
        r = subprocess.run(cmd, cwd=folder, capture_output=True, text=True)
        assert r.returncode == 0 and not r.stderr.strip(), r.stderr
        objs.append(obj)
    return objs


COMPILERS = ["gcc", pytest.param("clang", marks=pytest.mark.skipif(not HAVE_CLANG, reason="clang not installed"))]


@pytest.mark.parametrize("cc", COMPILERS)
@pytest.mark.parametrize("precision", ["double", "float"])
@pytest.mark.parametrize("name", sorted(LAWS))
def test_builds_warning_free_with_libm_only(name, precision, cc, tmp_path):
    lib = ec.generate(_base(LAWS[name]), precision)
    undefined, data = set(), []
    for obj in _objects(lib, tmp_path, cc):
        nm = subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True).stdout.split("\n")
        for line in nm:
            parts = line.split()
            if len(parts) == 2 and parts[0] == "U":
                undefined.add(parts[1])
            elif len(parts) == 3 and parts[1] in "BDCbdGgSs":
                data.append(parts[2])
    suffix = "f" if precision == "float" else ""
    allowed = {f + suffix for f in LIBM_ALLOWED | LIBM_EXTRA.get(name, set())}
    undefined -= {f"so3_{lib.name}_params_exported"}  # defined in the other object
    assert undefined <= allowed, undefined - allowed
    assert not data, f"writable data (globals): {data}"
    assert set(lib.libm) <= LIBM_ALLOWED | LIBM_EXTRA.get(name, set())


@pytest.mark.parametrize("cc", COMPILERS)
@pytest.mark.parametrize("precision", ["double", "float"])
def test_exported_paper_scenario_builds_and_runs(precision, cc, tmp_path):
    """`so3control export paper` writes a folder whose Makefile builds warning-free and whose example
    holds the 10° roll step (the last torque is small, the attitude back at the identity)."""
    from so3control.cli import main

    out = tmp_path / "paper_c"
    assert main(["export", "paper", "--target", "c", "--out", str(out), "--precision", precision]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"README.md", "Makefile", "so3_la.h", "continuous_smc.h", "continuous_smc.c", "continuous_smc_params.c",
            "example.c"} <= names
    r = subprocess.run(["make", "-s", f"CC={cc}", "example"], cwd=out, capture_output=True, text=True)
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr
    run = subprocess.run(["./example"], cwd=out, capture_output=True, text=True, check=True).stdout.splitlines()
    last = run[-1]
    assert "q_w = +1.0000" in last or "q_w = +0.9999" in last, last
    readme = (out / "README.md").read_text()
    for needed in ("body to inertial", "quat_wxyz", "quat_xyzw", "500 Hz", "N·m", "rad/s"):
        assert needed in readme


def test_export_refuses_a_bad_out_and_target(tmp_path, capsys):
    from so3control.cli import main

    f = tmp_path / "file"
    f.write_text("x")
    assert main(["export", "paper", "--out", str(f)]) == 2
    assert "--out" in capsys.readouterr().err


# -- the translator fails loudly ----------------------------------------------------------------


def test_untranslatable_construct_is_named(tmp_path):
    """A law with a construct outside the subset (a while loop) is refused, naming the construct,
    the function and its file and line, rather than exported wrongly."""
    src = tmp_path / "bad_law.py"
    src.write_text('''
import dataclasses
from so3control import jit
from so3control.components.controllers import Controller, Gains


@jit
def bad_law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
    x = 0.0
    while x < p.k:
        x = x + 1.0
    return (x, 0.0, 0.0)


@dataclasses.dataclass(frozen=True)
class BadGains(Gains):
    k: float = 1.0


class Bad(Controller):
    name = "bad"
    law = bad_law
    GainsType = BadGains
    PRESETS = {"default": {}}
''')
    from so3control.components.controllers import controller_class

    cls = controller_class(f"{src}:Bad")
    message = r"bad_law\.py:10 in `bad_law`: the statement `while x < p\.k:` is not translatable"
    with pytest.raises(TranslationError, match=message):
        ec.generate(cls(J_REF), "double")


def test_unknown_params_field_is_named():
    import collections

    from so3control.components.controllers.geometric_pd import GeometricPD

    ctrl = GeometricPD(J_REF)
    P = collections.namedtuple("Params", ["J", "Jinv", "k_Omega"])  # no k_R: the law's p.k_R cannot resolve
    ctrl.params = P(ctrl.params.J, ctrl.params.Jinv, 1.0)
    with pytest.raises(TranslationError, match=r"`p\.k_R` is not a field"):
        ec.generate(ctrl, "double")


# -- software in the loop ---------------------------------------------------------------------------


def _sampled(controller="continuous_smc", preset=None, duration=12.0, **ctrl):
    from so3control.loop import scenario as sc

    over = {"controller.type": controller, "controller.preset": preset, "simulation.duration": duration}
    over.update({f"controller.{k}": v for k, v in ctrl.items()})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sc.load("sampled").with_overrides(over)


@pytest.mark.parametrize("name", ["continuous_smc", "px4_cascade", "super_twisting", "geometric_pid"])
def test_sil_double_runs_the_python_loop(name):
    """The double C law in the loop (sampled at 500 Hz, through the disturbance onset) gives the
    torque, d̄ and attitude of the Python law to 1e-12."""
    py = _sampled(name).run()
    cc = _sampled(name, implementation="c", precision="double")
    assert type(cc.controller).implementation == "c"
    c = cc.run()
    assert c.success and py.success
    for a, b in ((c.tau, py.tau), (c.e_R, py.e_R), (c.dhat, py.dhat)):
        assert np.array_equal(np.isnan(a), np.isnan(b))
        m = ~np.isnan(b)
        if m.any():
            assert np.max(np.abs(a[m] - b[m])) <= 1e-12 * max(np.max(np.abs(b[m])), 1e-9)


def test_sil_float_is_single_precision_and_holds_the_attitude():
    """The float C law differs from the double one (it really computes in float: the state it carries
    is float-representable) and still settles and rejects the disturbance."""
    py = _sampled(preset="levant", duration=14.0).run()
    scen = _sampled(preset="levant", duration=14.0, implementation="c", precision="float")
    c = scen.run()
    assert c.success
    diff = np.max(np.abs(c.tau - py.tau))
    assert 0.0 < diff <= 1e-2 * np.max(np.abs(py.tau))  # measured 1.8e-3: the sign function amplifies round-off
    assert c.loop_metrics["final_error_deg"] < 1e-3
    assert abs(c.loop_metrics["settling_time"] - py.loop_metrics["settling_time"]) < 0.01
    ctrl = scen.controller  # in a user's loop too: every state entry is a float after an update
    ctrl.reset(0.0, np.eye(3), np.zeros(3), R_d=scen.reference.evaluate(0.0)[0])
    for k in range(5):
        ctrl.update(k * 2e-3, np.eye(3), np.zeros(3), dt=2e-3, reference=scen.reference)
    assert np.any(ctrl.state != 0.0)
    assert np.array_equal(ctrl.state, ctrl.state.astype(np.float32).astype(float))


def test_sil_bad_input_names_the_field():
    from so3control.apps.export.sil import c_controller
    from so3control.exceptions import InputError
    from so3control.loop.simulator import simulate

    with pytest.raises(InputError, match=r"`controller.implementation = 'c'`.*simulation.control = 'sampled'"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _sampled(implementation="c").with_overrides({"simulation.control": "continuous"})
    with pytest.raises(InputError, match=r"`controller.precision` is the real type of the C law"):
        _sampled(precision="float")
    with pytest.raises(InputError, match=r"unknown `controller.implementation` 'fortran'"):
        _sampled(implementation="fortran")
    scen = _sampled(duration=0.1)
    ctrl = c_controller(scen.controller, "float", 2e-3)
    with pytest.raises(InputError, match=r"built for a control period of 0.002 s, and this run samples at 0.001 s"):
        simulate(ctrl, scen.reference, J=scen.J, dt=1e-4, duration=0.1, control="sampled", control_rate=1000.0)
    ctrl.reset(0.0)
    with pytest.raises(InputError, match=r"`dt` must be the control period the C law was built for, 0.002 s"):
        ctrl.update(0.0, np.eye(3), np.zeros(3), dt=1e-3)


def test_reproduce_single_precision_section():
    """`so3control reproduce`'s "In single precision at 500 Hz": the C law in double gives the Python
    law's claims digit for digit; in float claims 2-4 hold for `levant` as in double, claim 1 holds
    with its fit stopped at float's round-off floor, and d̄'s floor at 0.5 ms is float's, above double's."""
    from so3control.apps import reproduce as rp
    from so3control.loop import scenario as sc

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sp = rp.single_precision(sc.load("paper"), progress=lambda m: None)
    py, cd, cf = (label for label, _ in rp.SP_IMPLEMENTATIONS)
    for preset in rp.PRESETS:
        assert [c.value for c in sp["claims"][preset, cd]] == [c.value for c in sp["claims"][preset, py]]
    levant_float = {c.number: c.holds for c in sp["claims"]["levant", cf]}
    assert levant_float[2] and levant_float[3] and levant_float[4]
    assert sp["claim1_float_floor"]["levant", cf].holds
    floor = sp["floor"]
    assert floor[cd] == pytest.approx(floor[py], rel=1e-9)
    assert floor[cf][0] > 2.0 * floor[py][0]  # at T = 0.5 ms float's own floor dominates
    text = "\n".join(rp._single_precision_section(sp))
    assert "## In single precision at 500 Hz" in text and "float / double" in text
    # the headline says what the sampled law loses: claim 1 with the printed gains, in every build
    continuous = {p: {"claims": {1: True, 2: p == "levant", 3: True, 4: p == "levant"}} for p in rp.PRESETS}
    lost = {c.number for c in sp["claims"]["paper", py] if not c.holds}
    assert 1 in lost
    line = rp.headline(continuous, sp)
    assert "hold in continuous time. Sampled at 500 Hz" in line
    assert f"with the printed gains claims {rp._list(sorted(lost))} fail in every build" in line


# -- the Crazyflie app ----------------------------------------------------------------------------

J_CF = np.diag([1.43e-5, 1.43e-5, 2.89e-5])  # [kg·m²] RotorPy's Crazyflie 2.0 (crazyflie_params)
HAVE_ARM = shutil.which("arm-none-eabi-gcc") is not None


def _cf_scenario():
    from so3control.loop import scenario as sc

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sc.load("sampled").with_overrides({"plant.J": J_CF.tolist(), "name": "crazyflie"})


@pytest.fixture(scope="module")
def cf_app(tmp_path_factory):
    from so3control.apps.export import export

    out = tmp_path_factory.mktemp("cf_app")
    export(_cf_scenario(), out, target="crazyflie", precision="float")
    r = subprocess.run(["make", "-s", "-f", "Makefile.host", "host_test"], cwd=out, capture_output=True, text=True)
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr
    return out


def _cf(app, case, ticks):
    line = subprocess.run(["./host_test", case, str(ticks)], cwd=app, capture_output=True, text=True,
                          check=True).stdout.split()
    assert line[:2] == [case, str(ticks)]
    return float(line[2]), np.array([float(x) for x in line[3:6]]), int(line[6])


def _py_torque(R, Omega, R_d, steps):
    """The Python law's torque after ``steps`` updates at 500 Hz, the body held at (R, Omega)."""
    from so3control.components.controllers import ContinuousSMC

    ctrl = ContinuousSMC(J_CF, "levant")
    ctrl.reset(0.0, R, Omega, R_d=R_d)
    tau = None
    for k in range(steps):
        tau = ctrl.update(k * 2e-3, R, Omega, dt=2e-3, R_d=R_d)
    return tau


def _Rx(deg):
    a = math.radians(deg)
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def _Ry(deg):
    a = math.radians(deg)
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


def test_crazyflie_app_files(cf_app):
    for f in ("Makefile", "Kbuild", "src/Kbuild", "app-config", "README.md", "src/so3_cf_controller.c",
              "src/continuous_smc.c", "src/so3_cf_host.h"):
        assert (cf_app / f).exists(), f
    assert "CONFIG_CONTROLLER_OOT=y" in (cf_app / "app-config").read_text()
    assert "tools/make/oot.mk" in (cf_app / "Makefile").read_text()
    glue = (cf_app / "src/so3_cf_controller.c").read_text()
    for name in ("controllerOutOfTreeInit", "controllerOutOfTreeTest", "controllerOutOfTree(control_t *control",
                 "RATE_DO_EXECUTE(ATTITUDE_RATE, tick)", "controlModeForceTorque"):
        assert name in glue


def test_crazyflie_hover_and_idle(cf_app):
    thrust, tau, mode = _cf(cf_app, "hover", 200)
    assert mode == 1  # controlModeForceTorque
    assert thrust == pytest.approx(30000 / 65535 * 0.6, rel=1e-6)  # setpoint thrust × max thrust (test: 0.6 N)
    assert np.all(tau == 0.0)
    thrust, tau, mode = _cf(cf_app, "idle", 200)  # setpoint thrust below 1000: on the ground
    assert thrust == 0.0 and np.all(tau == 0.0)


def test_crazyflie_roll_error_gives_the_laws_torque(cf_app):
    """Body rolled +10° (quaternion stored x, y, z, w): after 100 law steps (200 ticks of 1 kHz) the
    torque is the Python law's, about x, restoring (negative)."""
    _, tau, _ = _cf(cf_app, "roll10", 200)
    ref = _py_torque(_Rx(10.0), np.zeros(3), np.eye(3), 100)
    assert tau[0] < 0.0 and ref[0] < 0.0
    assert tau[0] == pytest.approx(ref[0], rel=1e-3)
    assert np.all(np.abs(tau[1:]) <= 1e-6 * abs(tau[0]))


def test_crazyflie_pitch_conventions(cf_app):
    """A body pitched +10° (state pitch −10° in the legacy convention) gets a negative torque about y;
    a setpoint pitch of −10° (legacy) asks +10° about y and gets the law's positive torque."""
    _, tau, _ = _cf(cf_app, "pitch10", 200)
    ref = _py_torque(_Ry(10.0), np.zeros(3), np.eye(3), 100)
    assert tau[1] < 0.0 and tau[1] == pytest.approx(ref[1], rel=1e-3)
    _, tau, _ = _cf(cf_app, "sp_pitch10", 200)
    ref = _py_torque(np.eye(3), np.zeros(3), _Ry(10.0), 100)
    assert tau[1] > 0.0 and tau[1] == pytest.approx(ref[1], rel=1e-3)
    assert abs(tau[0]) <= 1e-6 * tau[1] and abs(tau[2]) <= 1e-6 * tau[1]


def test_crazyflie_gyro_in_degrees_per_second(cf_app):
    """gyro.x = 57.3 deg/s is 1 rad/s: the law's damping torque for Ω = (1, 0, 0) rad/s."""
    _, tau, _ = _cf(cf_app, "gyro", 200)
    ref = _py_torque(np.eye(3), np.array([1.0, 0.0, 0.0]), np.eye(3), 100)
    assert tau[0] < 0.0 and tau[0] == pytest.approx(ref[0], rel=1e-3)


def test_crazyflie_law_runs_at_500_hz_in_the_1khz_tick(cf_app):
    """The law steps on even ticks only: after 199 and 200 ticks (last ticks 198 and 199) the output
    is the same; tick 200 steps again."""
    assert np.array_equal(_cf(cf_app, "roll10", 199)[1], _cf(cf_app, "roll10", 200)[1])
    assert not np.array_equal(_cf(cf_app, "roll10", 200)[1], _cf(cf_app, "roll10", 201)[1])


@pytest.mark.skipif(not HAVE_ARM, reason="arm-none-eabi-gcc not installed")
def test_crazyflie_builds_for_cortex_m4f_without_double(cf_app):
    from so3control.apps.export.crazyflie import arm_report

    r = subprocess.run(["make", "-s", "-f", "Makefile.host", "arm"], cwd=cf_app, capture_output=True, text=True)
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr
    rep = arm_report(cf_app)
    print(f"Cortex-M4F (-O2): sizes (text, data, bss) {rep['sizes']}; deepest stack {rep['stack_bytes']} B "
          f"along {' -> '.join(rep['stack_path'])} (+ {', '.join(rep['not_counted'])})")
    assert rep["aeabi_d"] == []  # no software double precision
    assert set(rep["not_counted"]) <= {"sqrtf", "powf", "sinf", "cosf", "memset", "powerDistributionGetMaxThrust"}
    assert rep["stack_bytes"] < 1200  # measured 832; the firmware's stabilizer task stack is 3 × 150 words = 1.8 kB


HAVE_QEMU = shutil.which("qemu-system-arm") is not None


@pytest.mark.skipif(not (HAVE_ARM and HAVE_QEMU), reason="arm-none-eabi-gcc or qemu-system-arm not installed")
def test_crazyflie_law_on_an_emulated_cortex_m4(cf_app):
    """The float law on a bare-metal Cortex-M4F (qemu mps2-an386, semihosting) gives the host's torque
    bit for bit on a 1000-step case; instructions per step from SysTick under -icount shift=0
    (calibrated against a loop of known length), as a share of the 2 ms period at 168 MHz."""
    from so3control.apps.export.crazyflie import N_BENCH_STEPS, QEMU_MACHINE

    for target in ("bench-host", "bench-qemu"):
        r = subprocess.run(["make", "-s", "-f", "Makefile.host", target], cwd=cf_app, capture_output=True, text=True)
        assert r.returncode == 0 and not r.stderr.strip(), r.stderr
    host = subprocess.run(["bench/host_bench", str(N_BENCH_STEPS)], cwd=cf_app, capture_output=True, text=True,
                          check=True).stdout.split()
    q = subprocess.run(["qemu-system-arm", "-M", QEMU_MACHINE, "-display", "none", "-monitor", "none",
                        "-serial", "none", "-semihosting-config", "enable=on,target=native,chardev=sh0",
                        "-chardev", "stdio,id=sh0", "-icount", "shift=0", "-kernel", "bench/bench.elf"],
                       cwd=cf_app, capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert q.returncode == 0, q.stderr
    words = q.stdout.split()
    assert words[:3] == host  # the torque's float bits
    full, half, calib = (int(w, 16) for w in words[3:6])
    per_tick = 200_000 / calib  # instructions per SysTick tick (40: 1 GHz of icount over the 25 MHz clock)
    per_step = (full - half) / (N_BENCH_STEPS - N_BENCH_STEPS // 2) * per_tick
    share = per_step / (2e-3 * 168e6)
    print(f"Cortex-M4F (qemu {QEMU_MACHINE}): torque bits {host} = host; {per_step:.0f} instructions per step "
          f"({per_tick:.1f} per tick), {100 * share:.2f} % of the 2 ms attitude period at 168 MHz at 1 cycle each")
    assert 100 < per_step < 50_000


@pytest.mark.skipif(not (HAVE_ARM and __import__("os").environ.get("CRAZYFLIE_BASE")),
                    reason="set CRAZYFLIE_BASE to a Crazyflie firmware checkout to compile against its headers")
def test_crazyflie_glue_compiles_against_the_firmware_headers(cf_app):
    """The glue, without the host types, against the firmware's own stabilizer_types.h, controller.h
    and power_distribution.h (the interface it is written for)."""
    import os

    src = Path(os.environ["CRAZYFLIE_BASE"]) / "src"
    dirs = sorted({str(p) for p in src.rglob("*") if p.is_dir() and p.name in ("interface", "lighthouse", "config",
                                                                            "controller")})
    from so3control.apps.export.crazyflie import ARM_FLAGS

    cmd = ["arm-none-eabi-gcc", *ARM_FLAGS.split(), "-std=gnu11", "-Wall", "-Wextra", "-Werror", "-Wdouble-promotion",
           "-Isrc", *(f"-I{d}" for d in dirs), "-c", "src/so3_cf_controller.c", "-o", "glue_fw.o"]
    r = subprocess.run(cmd, cwd=cf_app, capture_output=True, text=True)
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr


def test_c_names_and_numbers_of_a_users_law(tmp_path):
    """Locals named like C keywords or libm functions are renamed, and a name bound to an integer
    that later takes a real stays real (no truncation): the double build equals the Python."""
    src = tmp_path / "names_law.py"
    src.write_text('''
import dataclasses
import math
from so3control import jit
from so3control.components.controllers import Controller, Gains
from so3control.geometry import la


@jit
def names_law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
    default = 0
    default = default + 0.5 * p.k
    pow = Omega[0] ** 2 + abs(Omega[1]) ** 1.5
    so3_x = math.sqrt(pow + 1.0)
    a, b = (default, so3_x)
    return la.scale(-p.k, (a * Omega[0], b * Omega[1], pow))


@dataclasses.dataclass(frozen=True)
class NamesGains(Gains):
    k: float = 1.3


class Names(Controller):
    name = "names"
    law = names_law
    GainsType = NamesGains
    PRESETS = {"default": {}}
''')
    from so3control.components.controllers import controller_class

    cls = controller_class(f"{src}:Names")
    ctrl = cls(J_REF)
    lib = ec.generate(ctrl, "double")
    assert "real_t default_ = 0;" in lib.files["names.c"] and "real_t pow_ =" in lib.files["names.c"]
    claw = build.CLaw(build.compile_shared(lib, tmp_path / "build"), lib, len(ec.params_array(ctrl)))
    claw.set_params(ec.params_array(ctrl))
    inp = np.concatenate([[0.0], np.eye(3).ravel(), [0.3, -0.7, 0.2], np.eye(3).ravel(), np.zeros(12)])
    tau_c, _, _ = claw.eval(inp, np.zeros(0))
    tau = cls.law(0.0, _T(inp[1:10]), _T(inp[10:13]), _T(inp[13:22]), (0.0,) * 3, (0.0,) * 3, (0.0,) * 3,
                  (0.0,) * 3, np.zeros(0), ctrl.params, np.zeros(1), np.full(AUX_SIZE, np.nan))
    assert np.array_equal(tau_c, np.array(tau)) and tau[0] != 0.0
