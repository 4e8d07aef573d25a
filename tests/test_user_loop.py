"""The controller in a user's own loop, user references and user disturbances."""

import numpy as np
import pytest

from so3control import (
    ConstantAttitude,
    ContinuousSMC,
    EulerZYXProfile,
    GeometricPD,
    SineTerm,
    Sinusoid,
    make_controller,
    simulate,
)
from so3control.geometry import so3
from tests.conftest import J_PAPER

REF = EulerZYXProfile([0.2, 0.1, 0.0], [0.3, 0.0, 0.0], (SineTerm("roll", 0.4, 0.5),))


def plant_rk4(R, W, tau, dt, J):
    """An independent plant integrator: RK4 on the 9 entries of R and on Omega, then polar projection."""
    Jinv = np.linalg.inv(J)

    def f(R, W):
        return R @ so3.hat(W), Jinv @ (tau - np.cross(W, J @ W))

    k1 = f(R, W)
    k2 = f(R + dt / 2 * k1[0], W + dt / 2 * k1[1])
    k3 = f(R + dt / 2 * k2[0], W + dt / 2 * k2[1])
    k4 = f(R + dt * k3[0], W + dt * k3[1])
    R = R + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
    W = W + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return so3.nearest_rotation(R), W


@pytest.mark.parametrize("make", [lambda: ContinuousSMC(J_PAPER, "levant"), lambda: GeometricPD(J_PAPER)]
                         + [lambda n=n: make_controller(n, J_PAPER) for n in
                            ("indi", "indi_rotor", "eso_geometric", "ablation_estimator_pd", "ablation_sliding_only")],
                         ids=["continuous_smc", "geometric_pd", "indi", "indi_rotor", "eso_geometric",
                              "ablation_estimator_pd",
                              "ablation_sliding_only"])
def test_user_loop_matches_the_simulators_sampled_mode(make):
    T, dt, n_ctrl = 2e-3, 5e-4, 250  # 500 Hz control, plant at 2 kHz, 0.5 s
    R, W = so3.exp([0.3, -0.2, 0.1]), np.zeros(3)
    ctrl = make()
    ctrl.reset(0.0, R, W, reference=REF)
    for k in range(n_ctrl):
        tau = ctrl.update(k * T, R, W, T, reference=REF)
        for _ in range(4):
            R, W = plant_rk4(R, W, tau, dt, J_PAPER)
    sim = simulate(make(), REF, J=J_PAPER, R0=so3.exp([0.3, -0.2, 0.1]), dt=dt, duration=n_ctrl * T,
                   control="sampled", control_rate=1 / T, log_interval=n_ctrl * T)
    assert so3.rotation_angle(sim.final_R.T @ R) < 1e-7
    assert np.allclose(sim.final_Omega, W, atol=1e-6)


def test_update_takes_reference_keywords_and_exposes_its_state():
    ctrl = ContinuousSMC(J_PAPER, "levant")
    R_d = so3.exp([0.0, 0.0, 0.5])
    ctrl.reset(0.0, np.eye(3), np.zeros(3), R_d=R_d)
    tau = ctrl.update(0.0, np.eye(3), np.zeros(3), 2e-3, R_d=R_d)
    assert tau.shape == (3,) and np.all(tau == 0)  # tau(0) = 0: tau is a state
    assert np.all(np.isfinite(ctrl.dtau)) and np.any(ctrl.dtau != 0)
    dtau1, state1 = ctrl.dtau, ctrl.state.copy()
    assert np.allclose(state1[:3], 2e-3 * dtau1)  # one explicit Euler step of the torque state
    tau2 = ctrl.update(2e-3, np.eye(3), np.zeros(3), 2e-3, R_d=R_d)
    assert np.array_equal(tau2, state1[:3])  # the torque applied is the integrated state
    assert ctrl.state.shape == (12,)


class Wrapped:
    """A user reference object: the built-in profile behind a plain evaluate(t)."""

    def __init__(self, ref):
        self.ref = ref

    def evaluate(self, t):
        return self.ref.evaluate(t)


def test_user_reference_object_gives_the_builtin_result():
    kw = dict(J=J_PAPER, dt=1e-3, duration=2.0, log_interval=1e-2)
    a = simulate(ContinuousSMC(J_PAPER, "levant"), REF, **kw)
    b = simulate(ContinuousSMC(J_PAPER, "levant"), Wrapped(REF), chunk_steps=300, **kw)
    # e_R, e_Omega, tau over the transient (dtau and d̄ carry the sign function's round-off)
    assert np.allclose(a.data[:100, :10], b.data[:100, :10], rtol=1e-8, atol=1e-12)


def test_user_disturbance_callable_is_held_per_step():
    d = Sinusoid([0.05, 0.02, -0.03], 0.5)
    kw = dict(J=J_PAPER, dt=1e-3, duration=2.0, log_interval=1e-2)
    a = simulate(GeometricPD(J_PAPER), ConstantAttitude(np.eye(3)), d, **kw)
    b = simulate(GeometricPD(J_PAPER), ConstantAttitude(np.eye(3)), lambda t, R, W: d(t), **kw)
    c = simulate(GeometricPD(J_PAPER), ConstantAttitude(np.eye(3)), **kw)
    gap = np.max(np.abs(a.e_R - b.e_R))
    assert gap < 1e-2 * np.max(np.abs(a.e_R - c.e_R))  # the zero-order hold costs O(dt)


def test_the_user_loop_example_runs_and_converges():
    import runpy
    from pathlib import Path

    ns = runpy.run_path(str(Path(__file__).parent.parent / "examples" / "user_loop.py"))
    assert ns["angle"] < 0.05
    assert np.allclose(ns["ctrl"].dhat, ns["d"](ns["t"]), atol=5e-3)
