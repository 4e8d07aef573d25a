"""What used to give a silent wrong answer, a traceback or a hang is now refused in one line naming
the field, or answered right: extreme numbers, runs shorter than a step, pulses narrower than a
step, a reference that is no rotation, a user-loop step that makes the state non-finite, wrong
argument types."""

import math
import warnings

import numpy as np
import pytest

from so3control import simulate
from so3control.components.controllers import Controller, Gains, make_controller
from so3control.components.disturbances import Gust
from so3control.components.references import ConstantAttitude
from so3control.exceptions import InputError
from so3control.geometry import so3
from so3control.loop import scenario as sc
from so3control.loop.settings import Settings
from so3control.validate import spd_matrix

J = np.diag([0.1, 0.1, 0.15])


def paper(**over):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sc.load("paper").with_overrides(over)


def test_a_huge_or_tiny_quaternion_is_the_rotation_it_names():
    """(1e200, 1e200, 0, 0) is 90° about x; its norm overflows, which once made it the identity."""
    R90x = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    for scale in (1e200, 1.0, 1e-320):
        R = so3.R_from_quat_wxyz([scale, scale, 0.0, 0.0])
        np.testing.assert_allclose(R, R90x, atol=1e-15)
    s = paper(**{"initial.R": None, "initial.quat_wxyz": [1e200, 1e200, 0, 0]})
    np.testing.assert_allclose(s.R0, R90x, atol=1e-15)


@pytest.mark.parametrize("kw, field", [
    (dict(dt=1.0, duration=0.05), "duration"),  # ran 1 s
    (dict(dt=1e-3, duration=5e-4), "duration"),  # ran one step
    (dict(dt=5e-324, duration=1.0), "dt"),  # OverflowError
    (dict(dt=1e-4, duration=1e300), "duration"),  # OverflowError
    (dict(dt=1e-4, duration=1.0, control="sampled", control_rate=1e-310), "control_rate"),  # OverflowError
    (dict(dt=1e-4, duration=1.0, log_interval=2.0), "log_interval"),  # logged only t = 0
])
def test_settings_that_make_no_sense_are_refused(kw, field):
    with pytest.raises(InputError, match=field):
        Settings.check(**kw)


def test_the_default_log_interval_fits_a_short_run_and_an_uneven_duration_warns():
    assert Settings.check(dt=1e-4, duration=5e-4).log_interval == pytest.approx(5e-4)
    assert Settings.check(dt=1e-4, duration=1.0).log_interval == pytest.approx(1e-3)
    with pytest.warns(UserWarning, match="not a whole number of steps.*lasts 3333 steps"):
        Settings.check(dt=3e-4, duration=1.0)


def test_scenario_files_refuse_the_same_in_their_own_words():
    with pytest.raises(InputError, match="simulation.duration.*shorter than one step"):
        paper(**{"simulation.dt": 1.0, "simulation.duration": 0.05})
    with pytest.raises(InputError, match="simulation.log_interval.*longer than the run"):
        paper(**{"simulation.duration": 0.5, "simulation.log_interval": 1.0})


def test_an_impulse_narrower_than_a_step_is_refused_and_one_of_ten_steps_keeps_its_area():
    with pytest.raises(InputError, match=r"disturbance\[0\]\.width.*narrower than dt"):
        paper(disturbance=[{"type": "impulse", "impulse": 0.1, "onset": 1.0, "width": 1e-5}])
    s = paper(disturbance=[{"type": "impulse", "impulse": [0.1, 0.0, 0.0], "onset": 0.5, "width": 1e-3}],
              **{"simulation.duration": 1.0, "simulation.dt": 1e-4, "controller.type": "open_loop",
                 "controller.preset": None, "simulation.log_interval": 1e-4})
    r = s.run()
    d = r.column("d_x")
    assert np.sum(d) * 1e-4 == pytest.approx(0.1, rel=0.11)


@pytest.mark.parametrize("cutoff, dt, ok", [(1e307, 1e-4, False), (1e4, 1e-4, False), (500.0, 1e-4, True),
                                           (501.0, 1e-4, False)])
def test_a_gust_finer_than_the_step_is_refused(cutoff, dt, ok):
    over = {"disturbance": [{"type": "gust", "std": 0.01, "cutoff_hz": cutoff}], "simulation.dt": dt,
            "simulation.duration": 0.01}
    if ok:
        paper(**over)
    else:
        with pytest.raises(InputError, match="cutoff"):
            paper(**over)


def test_gust_samples_are_the_first_order_recursion():
    """x[0] = 0, x[k] = a x[k−1] + w[k]: the closed form of the sum for a few samples, and the
    stationary variance std² of the filtered white noise over a long record."""
    g = Gust([0.02, 0.01, 0.005], cutoff=3.0, seed=4)
    x = g.samples(100.0)
    a = math.exp(-2 * math.pi * g.cutoff * g.spacing)
    w = np.random.default_rng(4).normal(size=x.shape) * g.std * math.sqrt(1 - a * a)
    for k in (1, 2, 7):
        np.testing.assert_allclose(x[k], sum(a ** (k - j) * w[j] for j in range(1, k + 1)), rtol=1e-12)
    np.testing.assert_allclose(x[2000:].std(axis=0), g.std, rtol=0.1)


def test_exp_keeps_a_steady_spin_orthogonal_to_round_off():
    """R ← R exp(hat w) with the same w = h·Ω every step (an axisymmetric body spinning about its
    axis, 40 rad/s at dt = 1e-4): |RᵀR − I| grows only by the round-off of each product, about
    4e-17 a step (4.2e-12 after 1e5 steps measured), with either form of B = (1 − cos θ)/θ²."""
    import numba

    from so3control.geometry import _la

    @numba.njit
    def spin(w, n):
        R = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        for _ in range(n):
            R = _la.matmul(R, so3.exp_t(w))
        return R

    for w in ((0.0, 0.0, 4e-3), (2.3e-3, 1e-3, 3e-3)):
        R = np.array(spin(w, 100_000)).reshape(3, 3)
        assert np.abs(R.T @ R - np.eye(3)).max() < 2e-11
        angle = math.fmod(1e5 * float(np.linalg.norm(w)), 2 * math.pi)  # one axis: the angles add up
        assert so3.rotation_angle(R) == pytest.approx(min(angle, 2 * math.pi - angle), abs=1e-9)


def test_a_reference_that_is_not_a_rotation_is_refused_or_said():
    class Twice:
        def evaluate(self, t):
            return 2 * np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3)

    class Zeros(Twice):
        def evaluate(self, t):
            return np.zeros((3, 3)), np.zeros(3), np.zeros(3), np.zeros(3)

    class Typo(Twice):
        def evaluate(self, t):
            return np.eye(3), {"x": 1}, np.zeros(3), np.zeros(3)

    class Mirror(Twice):
        def evaluate(self, t):
            return np.diag([1.0, 1.0, -1.0]), np.zeros(3), np.zeros(3), np.zeros(3)

    c = make_controller("geometric_pd", J)
    for ref, words in ((Zeros(), "not a rotation"), (Mirror(), "not a rotation"), (Typo(), "must return")):
        with pytest.raises(InputError, match=words):
            simulate(c, ref, J=J, duration=0.01, dt=1e-3)
    with pytest.warns(UserWarning, match="R_d at t = 0 s is not a rotation.*runs on it as given"):
        simulate(c, Twice(), J=J, duration=0.01, dt=1e-3)  # like the paper's printed (35): said, then run


def test_update_refuses_a_step_that_makes_the_state_non_finite_and_keeps_the_state():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = make_controller("continuous_smc", J)
    c.reset()
    R = so3.R_from_quat_wxyz([1.0, 1.0, 0.0, 0.0])
    c.update(0.0, R, np.ones(3), dt=1e300)
    kept = c.state.copy()
    with pytest.raises(InputError, match="non-finite.*state is kept"):
        c.update(1e300, R, np.ones(3), dt=1e300)
    np.testing.assert_array_equal(c.state, kept)


@pytest.mark.parametrize("call, field", [
    (lambda c: c.update(0.0, "x", np.zeros(3), dt=0.002), "`R`"),
    (lambda c: c.update(0.0, np.eye(3), {"a": 1}, dt=0.002), "`Omega`"),
    (lambda c: c.update(0.0, np.eye(3), np.zeros(3), dt=0.002, reference=object()), "`reference`"),
    (lambda c: c.update("now", np.eye(3), np.zeros(3)), "`t`"),
    (lambda c: simulate(c, ConstantAttitude(np.eye(3)), J=J, duration=0.01, dt=1e-3, sensors="x"), "`sensors`"),
    (lambda c: simulate(c, ConstantAttitude(np.eye(3)), J=J, duration=0.01, dt=1e-3, seed="3"), "`seed`"),
])
def test_wrong_argument_types_name_the_argument(call, field):
    c = make_controller("geometric_pd", J)
    c.reset()
    with pytest.raises(InputError, match=field):
        call(c)


@pytest.mark.parametrize("value", [[1e308] * 3, [[1e308, 1e308, 0], [1e308, 1e308, 0], [0, 0, 1]],
                                   [1.0, 1.0, 1e-14]])
def test_inertias_beyond_any_body_are_refused(value):
    with pytest.raises(InputError, match="plant.J"):
        spd_matrix("plant.J", value)


def test_a_user_controller_without_law_or_without_jit_is_one_line():
    import dataclasses

    @dataclasses.dataclass(frozen=True)
    class G(Gains):
        k: float = 1.0

    class NoLaw(Controller):
        name = "no_law"
        GainsType = G
        PRESETS = {"default": {}}

    def plain_law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
        return (0.0, 0.0, 0.0)

    class NotJit(NoLaw):
        name = "not_jit"
        law = plain_law

    with pytest.raises(InputError, match="lacks law"):
        NoLaw(J)
    with pytest.raises(InputError, match="not compiled; decorate it with @so3control.jit"):
        NotJit(J)
