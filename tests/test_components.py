"""The open compiled core: a user's controller, reference and disturbance, each in the form of the
built-in ones, run in the compiled loop and give the built-in results; gains are read by name; the
inertia normalisation is exact; the slow Python paths remain and cannot corrupt the plant."""

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from so3control import (
    ConstantAttitude,
    Disturbance,
    EulerZYXProfile,
    GeometricPD,
    Reference,
    SineTerm,
    Sinusoid,
    jit,
    make_controller,
    simulate,
)
from so3control.components.controllers import CONTROLLERS, Gains, controller_class
from so3control.exceptions import InputError
from so3control.geometry import la
from so3control.geometry.so3 import R_from_euler_zyx, exp
from so3control.loop import scenario as sc

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
J = np.diag([0.1, 0.1, 0.15])
R0 = exp([0.5, -0.4, 0.3])
STEER = EulerZYXProfile(np.radians([10.0, 5.0, -5.0]), np.radians([20.0, 0.0, 0.0]),
                        (SineTerm("roll", np.radians(20.0), 0.5), SineTerm("pitch", np.radians(15.0), 0.3)))


# -- components a user writes (module level, so the kernel can import them) -----------------------

@jit
def spin_law(t, p):
    """R_d = exp(t·rate·e_z) · R_0: a constant yaw rate about the inertial z axis."""
    rate = p[9]
    c, s = math.cos(rate * t), math.sin(rate * t)
    Rz = (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    R_d = la.matmul(Rz, (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8]))
    W = la.scale(rate, (R_d[6], R_d[7], R_d[8]))  # R_dᵀ e_z · rate, body frame
    z = (0.0, 0.0, 0.0)
    return R_d, W, z, z


class Spin(Reference):
    law = spin_law

    def __init__(self, R_0, rate):
        self.R_0, self.rate = np.asarray(R_0, float), float(rate)

    def params(self):
        return (*self.R_0.reshape(9), self.rate)


@jit
def wobble_law(t, R, Omega, p):
    """A sinusoid from an onset, with the same signal on every axis."""
    if t < p[0]:
        return (0.0, 0.0, 0.0)
    v = p[1] * math.sin(2.0 * math.pi * p[2] * t)
    return (v, v, v)


class Wobble(Disturbance):
    law = wobble_law

    def __init__(self, amplitude, frequency, onset):
        self.amplitude, self.frequency, self.onset = amplitude, frequency, onset

    def params(self):
        return (self.onset, self.amplitude, self.frequency)


@dataclasses.dataclass(frozen=True)
class ReversedPDGains(Gains):
    k_Omega: float  # the fields in the other order than GeometricPDGains'
    k_R: float

    def __post_init__(self):
        self._validate(positive=("k_R", "k_Omega"))


class ReversedPD(GeometricPD):
    GainsType = ReversedPDGains


TARGET = ConstantAttitude(R_from_euler_zyx(np.radians([30, 10, -20])))


def run(controller, reference=TARGET):
    return simulate(controller, reference, Sinusoid(0.1, 0.5, onset=1.0), J=J, R0=R0, Omega0=[0.2, -0.1, 0.3],
                    dt=1e-3, duration=3.0, log_interval=1e-2)


def test_a_users_controller_in_its_own_file_matches_the_builtin_pd(quiet):
    cls = controller_class(f"{EXAMPLES / 'my_pd.py'}:MyPD")
    assert cls.__module__ == "my_pd" and cls is not GeometricPD
    mine, builtin = run(cls(J)), run(GeometricPD(J))
    assert mine.info["kernel"] != builtin.info["kernel"]  # its own compiled loop
    assert np.allclose(mine.data, builtin.data, rtol=1e-9, atol=1e-12, equal_nan=True)
    # the same through a scenario file, by path and by module name
    base = sc.load("paper")
    by_path = base.with_overrides({"controller.type": f"{EXAMPLES / 'my_pd.py'}:MyPD", "controller.preset": None,
                                   "simulation.duration": 1.0})
    by_name = by_path.with_overrides({"controller.type": "my_pd:MyPD"})  # importable now
    ref = base.with_overrides({"controller.type": "geometric_pd", "controller.preset": None,
                               "simulation.duration": 1.0})
    a, b, c = by_path.run(), by_name.run(), ref.run()
    assert np.allclose(a.data, c.data, rtol=1e-9, atol=1e-12, equal_nan=True)
    assert np.array_equal(a.data, b.data, equal_nan=True)


def test_gains_are_read_by_name_not_by_position():
    a, b = run(GeometricPD(J, k_R=5.0, k_Omega=3.0)), run(ReversedPD(J, k_R=5.0, k_Omega=3.0))
    assert ReversedPD.Params._fields[2:4] == ("k_Omega", "k_R")
    assert a.info["kernel"] != b.info["kernel"]  # its Params class is its own: numba caches it apart
    assert np.array_equal(a.data, b.data, equal_nan=True)


def test_a_users_compiled_reference_matches_the_builtin_profile():
    R_0 = R_from_euler_zyx(np.radians([0.0, 10.0, -10.0]))
    builtin = EulerZYXProfile(np.radians([0.0, 10.0, -10.0]), np.radians([45.0, 0.0, 0.0]))
    for t in (0.0, 0.7, 2.3):  # the same desired attitude and rate
        for x, y in zip(Spin(R_0, math.radians(45.0)).evaluate(t), builtin.evaluate(t)):
            assert np.allclose(x, y, atol=1e-12)
    mine, ref = run(make_controller("continuous_smc", J), Spin(R_0, math.radians(45.0))), \
        run(make_controller("continuous_smc", J), builtin)
    assert mine.info["kernel"] != ref.info["kernel"]
    early = mine.t < 0.8  # the transient: beyond it the differentiator's sign function is round-off sensitive
    assert np.allclose(mine.data[early], ref.data[early], rtol=1e-7, atol=1e-9, equal_nan=True)
    assert mine.loop_metrics["final_error_deg"] < 0.05 and ref.loop_metrics["final_error_deg"] < 0.05


def test_a_users_compiled_disturbance_matches_the_builtin_sinusoid():
    ctrl = GeometricPD(J)
    a = simulate(ctrl, ConstantAttitude(np.eye(3)), Wobble(0.1, 0.5, 1.0), J=J, R0=R0, dt=1e-3, duration=3.0)
    b = simulate(ctrl, ConstantAttitude(np.eye(3)), Sinusoid(0.1, 0.5, onset=1.0), J=J, R0=R0, dt=1e-3, duration=3.0)
    assert np.allclose(a.data, b.data, rtol=1e-10, atol=1e-13, equal_nan=True)
    assert a.disturbance_onset == 1.0
    # and summed with a built-in term: two components in one loop
    c = simulate(ctrl, ConstantAttitude(np.eye(3)), Wobble(0.1, 0.5, 1.0) + Sinusoid(0.05, 2.0, onset=0.5), J=J,
                 R0=R0, dt=1e-3, duration=3.0)
    d = simulate(ctrl, ConstantAttitude(np.eye(3)), [Sinusoid(0.1, 0.5, onset=1.0), Sinusoid(0.05, 2.0, onset=0.5)],
                 J=J, R0=R0, dt=1e-3, duration=3.0)
    assert np.allclose(c.data, d.data, rtol=1e-10, atol=1e-13, equal_nan=True)


def test_the_slow_python_paths_still_run_and_agree():
    class PyRef:  # no compiled law: tabulated in Python, chunk by chunk
        def evaluate(self, t):
            return STEER.evaluate(t)

    ctrl = GeometricPD(J)
    a, b = run(ctrl, PyRef()), run(ctrl, STEER)
    assert np.allclose(a.data, b.data, rtol=1e-9, atol=1e-12, equal_nan=True)


def test_a_python_disturbance_gets_copies_and_cannot_corrupt_the_plant():
    def vandal(t, R, Omega):
        R *= 5.0  # would make det R = 125 if it were the plant's state
        Omega[:] = 1e3
        return np.zeros(3)

    r = simulate(GeometricPD(J), ConstantAttitude(np.eye(3)), vandal, J=J, R0=R0, dt=1e-3, duration=0.2)
    assert r.success and abs(np.linalg.det(r.final_R) - 1.0) < 1e-12
    assert np.linalg.norm(r.final_Omega) < 10.0


def test_a_law_that_is_not_importable_is_refused_with_one_line():
    @jit
    def local_law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
        return (0.0, 0.0, 0.0)

    class Local(GeometricPD):
        law = local_law

    with pytest.raises(InputError, match="top level of an importable module"):
        run(Local(J))


def test_adding_a_builtin_controller_is_one_file():
    import so3control.components.controllers as pkg

    modules = {Path(sys.modules[c.__module__].__file__).name for c in CONTROLLERS.values()}
    files = {p.name for p in Path(pkg.__file__).parent.glob("*.py")} - {"__init__.py", "base.py"}
    assert modules == files  # every module is a controller, found without a registration line


@pytest.mark.parametrize("name", sorted(set(CONTROLLERS) - {"open_loop"}))
def test_the_inertia_normalisation_is_exact(name, quiet):
    """J dΩ/dt = τ + d − Ω × JΩ is linear in (J, τ, d): on the body c·J with disturbance c·d, a
    preset's closed loop has the trajectory it has on J with d, and c times the torque."""
    c = 1.4e-4  # the paper's body scaled to a Crazyflie
    runs = []
    for s in (1.0, c):
        ctrl = make_controller(name, s * J)
        assert ctrl.alpha == pytest.approx(s, rel=1e-12)
        runs.append(simulate(ctrl, ConstantAttitude(R_from_euler_zyx(np.radians([30, 10, -20]))),
                             Sinusoid(0.1 * s, 0.5, onset=1.0), J=s * J, R0=R0, dt=1e-3, duration=2.0,
                             log_interval=1e-2))
    a, b = runs
    early = a.t < 1.0  # before the onset; afterwards sign-function states are round-off sensitive
    assert np.allclose(a.quat_wxyz[early], b.quat_wxyz[early], atol=1e-8)
    assert np.allclose(a.Omega[early], b.Omega[early], atol=1e-7)
    assert np.allclose(c * a.tau[early], b.tau[early], rtol=1e-6, atol=1e-8 * c)
    assert abs(a.loop_metrics["peak_error_after_onset_deg"] - b.loop_metrics["peak_error_after_onset_deg"]) < 1e-3
    if name in ("continuous_smc", "super_twisting", "indi", "indi_rotor", "eso_geometric", "ablation_estimator_pd"):
        assert np.allclose(c * a.dhat[early], b.dhat[early], atol=1e-6 * c)


def test_absolute_gains_on_request():
    ctrl = make_controller("geometric_pd", 1e-4 * J, J_ref=1e-4 * J)
    assert ctrl.alpha == 1.0 and np.allclose(ctrl.J_law, 1e-4 * J)


def test_update_infers_the_step_and_does_not_step_twice():
    R_d = exp([0.4, -0.3, 0.2])
    a, b = make_controller("continuous_smc", J), make_controller("continuous_smc", J)
    R, W = np.eye(3), np.zeros(3)
    a.reset(0.0, R, W, R_d=R_d)
    b.reset(0.0, R, W, R_d=R_d)
    T = 2e-3
    for k in range(200):
        t = k * T
        ta = a.update(t, R, W, T, R_d=R_d)
        tb = b.update(t, R, W, R_d=R_d)  # no dt: the time since the previous call
        assert np.allclose(ta, tb, rtol=1e-9, atol=1e-12)  # t_k − t_(k−1) is T to round-off
        again = b.update(t, R, W, R_d=R_d)  # the same t again: the same torque, no step
        assert np.array_equal(again, tb)
        W = W + T * np.linalg.solve(J, ta - np.cross(W, J @ W))
        R = R @ exp(T * W)
    with pytest.raises(InputError, match="before the previous call"):
        b.update(0.0, R, W, R_d=R_d)


@pytest.mark.parametrize("bad, match", [
    (dict(R=np.full((3, 3), np.nan)), "`R` must be a finite"),
    (dict(R=2.0 * np.eye(3)), "`R` is not a rotation"),
    (dict(Omega=[0.0, np.nan, 0.0]), "`Omega`"),
    (dict(dt=-1e-3), "`dt` must be positive"),
    (dict(dt=float("nan")), "`dt` must be a finite"),
    (dict(R_d=np.diag([1.0, 1.0, -1.0])), "`R_d` is not a rotation"),
])
def test_update_validates_its_inputs(bad, match):
    ctrl = make_controller("continuous_smc", J)
    ctrl.reset()
    kw = dict(R=np.eye(3), Omega=np.zeros(3), dt=1e-3, R_d=np.eye(3))
    kw.update(bad)
    with pytest.raises(InputError, match=match):
        ctrl.update(0.0, kw.pop("R"), kw.pop("Omega"), kw.pop("dt"), **kw)


def test_unknown_gain_keywords_list_the_valid_gains():
    with pytest.raises(InputError, match="unknown gain.*k_RR.*did you mean 'k_R'.*valid gains: k_R, k_Omega"):
        make_controller("geometric_pd", J, k_RR=1.0)
    with pytest.raises(InputError, match="unknown preset"):
        make_controller("geometric_pd", J, {"a": 1})


def test_a_users_controller_runs_in_a_sweep_and_a_comparison(tmp_path, quiet, allow_code):
    from so3control.apps import sweep as sw
    from so3control.apps.compare import load_suite, run_suite

    allow_code(EXAMPLES)  # the suite file below names a .py file outside its own folder

    path = f"{EXAMPLES / 'my_pd.py'}:MyPD"
    spec = sw.loads(f"""
        scenario = "paper"
        trials = 6
        [scenario_overrides]
        "controller.type" = "{path}"
        "controller.preset" = "default"
        "simulation.dt" = 1e-3
        "simulation.duration" = 2.0
        [[param]]
        key = "initial.attitude"
        dist = "bounded_angle"
        max_deg = 90
        [success]
        max_final_error_deg = 5.0
    """, source="mine")
    summary = sw.run(spec, tmp_path / "sweep", workers=2, report=False, stream=open(__import__("os").devnull, "w"))
    assert summary["success_rate"] == 1.0
    suite = tmp_path / "suite.toml"
    suite.write_text(f"""
        name = "mine"
        [[controller]]
        label = "mine"
        type = "{path}"
        [[controller]]
        label = "builtin"
        type = "geometric_pd"
        [[scenario]]
        name = "paper"
        overrides = {{ "simulation.duration" = 2.0, "simulation.dt" = 1e-3 }}
    """)
    rows = run_suite(load_suite(suite), tmp_path / "cmp", progress=False)
    mine, builtin = (next(r for r in rows if r["controller"] == label) for label in ("mine", "builtin"))
    assert mine["status"] == builtin["status"] == "ok"
    assert mine["settling_time"] == pytest.approx(builtin["settling_time"], rel=1e-9)
