"""Finite-difference checks of every hand-derived derivative, on random time-varying R(t), R_d(t).

R(t) and R_d(t) are random ZYX Euler-angle profiles, whose body rates and their derivatives the
references module gives in closed form; each closed form is checked against central differences.
"""

import numpy as np
import pytest

from so3control.components.controllers.continuous_smc import G_H_t, f_s_t, x1_t
from so3control.components.references import EulerZYXProfile, SineTerm
from so3control.geometry import _la
from so3control.geometry.attitude_error import Psi_t, de_R_t, e_Omega_t, e_R_t

H = 1e-5  # central differences: truncation ~ H² · (third derivative)


def random_profile(rng):
    terms = tuple(SineTerm(axis, rng.uniform(0.2, 0.8), rng.uniform(0.1, 0.8), rng.uniform(0, 2 * np.pi))
                  for axis in ("yaw", "pitch", "roll"))
    return EulerZYXProfile(rng.uniform(-1, 1, 3) * [3, 0.5, 3], rng.uniform(-1, 1, 3), terms)


def central(f, t):
    return (np.asarray(f(t + H)) - np.asarray(f(t - H))) / (2 * H)


def random_spd(rng):
    A = rng.normal(size=(3, 3))
    return A @ A.T + np.diag(rng.uniform(0.05, 0.2, 3))


SEEDS = range(8)


@pytest.mark.parametrize("seed", SEEDS)
def test_reference_rates_are_the_derivatives_of_the_attitude(seed):
    rng = np.random.default_rng(seed)
    ref = random_profile(rng)
    t = rng.uniform(0, 5)
    R_d, W, dW, ddW = ref.evaluate(t)
    dR = central(lambda s: ref.evaluate(s)[0], t)
    assert np.allclose(dR, R_d @ _la.as_array(_la.hat(tuple(W))), atol=1e-8)  # dR_d/dt = R_d hat(Ω_d)
    assert np.allclose(central(lambda s: ref.evaluate(s)[1], t), dW, atol=1e-8)
    assert np.allclose(central(lambda s: ref.evaluate(s)[2], t), ddW, atol=1e-7)


def _state(ref, t):
    R, W, dW, _ = ref.evaluate(t)
    return _la.mat(R), tuple(W), tuple(dW)


@pytest.mark.parametrize("seed", SEEDS)
def test_de_R_and_dPsi(seed):
    rng = np.random.default_rng(100 + seed)
    body, desired = random_profile(rng), random_profile(rng)
    t = rng.uniform(0, 5)

    def e_R(s):
        R, _, _ = _state(body, s)
        Rd, _, _ = _state(desired, s)
        return e_R_t(R, Rd)

    def Psi(s):
        return Psi_t(_state(body, s)[0], _state(desired, s)[0])

    R, W, _ = _state(body, t)
    Rd, Wd, _ = _state(desired, t)
    eW = e_Omega_t(R, Rd, W, Wd)
    assert np.allclose(central(e_R, t), de_R_t(R, Rd, eW), atol=1e-9)  # de_R/dt = ½ Ξ e_Ω
    assert central(Psi, t) == pytest.approx(np.dot(e_R(t), eW), rel=1e-7, abs=1e-9)  # (8), a dot product


@pytest.mark.parametrize("seed", SEEDS)
def test_f_s_G_and_H(seed):
    rng = np.random.default_rng(200 + seed)
    body, desired = random_profile(rng), random_profile(rng)
    J = random_spd(rng)
    Jt = _la.mat(J)
    k1 = rng.uniform(0.5, 3.0)
    t = rng.uniform(0, 5)

    def at(s):
        R, W, dW = _state(body, s)
        Rd, Wd, dWd, ddWd = desired.evaluate(s)
        return R, W, dW, _la.mat(Rd), tuple(Wd), tuple(dWd), tuple(ddWd)

    R, W, dW, Rd, Wd, dWd, ddWd = at(t)
    # (10)-(11): x2 = dx1/dt − d = tau + f_s and J dΩ/dt = tau + d − Ω × JΩ, so
    # f_s = dx1/dt − J dΩ/dt − Ω × JΩ for any trajectory
    dx1 = central(lambda s: x1_t(at(s)[0], at(s)[1], at(s)[3], at(s)[4], Jt, k1), t)
    expected_fs = dx1 - J @ np.array(dW) - np.cross(W, J @ np.array(W))
    assert np.allclose(f_s_t(R, W, Rd, Wd, dWd, Jt, k1), expected_fs, atol=1e-8)
    # (12)-(13): d f_s/dt = G + H dΩ/dt
    dfs = central(lambda s: f_s_t(*[at(s)[i] for i in (0, 1, 3, 4, 5)], Jt, k1), t)
    G, Hm = G_H_t(R, W, Rd, Wd, dWd, ddWd, Jt, k1)
    assert np.allclose(np.array(G) + _la.as_array(Hm) @ np.array(dW), dfs, atol=1e-7)
