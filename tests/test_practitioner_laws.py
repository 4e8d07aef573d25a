"""What practitioners fly for disturbance rejection, against facts: INDI's increment, the ESO's
bandwidth, and the ablation of the paper's law into its estimator and its sliding mode."""

import math

import numpy as np
import pytest

from so3control import Constant, ConstantAttitude, make_controller, simulate
from so3control.components.controllers import ablation_estimator_pd, ablation_sliding_only, continuous_smc
from so3control.geometry import so3
from tests.conftest import J_PAPER

# -- INDI ---------------------------------------------------------------------------------------


def indi_step_run(tau_model, tau_true, d0=0.2, t0=0.05, duration=1.0, dt=1e-4):
    """INDI (crazyflie preset, actuator model tau_model) holding the identity on the paper's body
    whose actuators lag the command with time constant tau_true; d = (d0, 0, 0) from t0. One axis,
    about a principal axis, so Omega × J Omega = 0. Returns t, d̄_x, the residual r_x and the gains.

    r = d + tau_applied − A(J alpha_ref): the part of d that reaches the body uncancelled, with
    J alpha_ref = tau + d̄ (the law's tau = u_f + J (alpha_ref − a_f), d̄ = J a_f − u_f) and A the
    true actuators' lag, integrated here beside the plant."""
    ctrl = make_controller("indi", J_PAPER, tau_act=tau_model)
    Jinv = np.linalg.inv(J_PAPER)
    R, W, tau_a, y = np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3)
    ctrl.reset(0.0, R, W, R_d=np.eye(3))
    n = round(duration / dt)
    t, dbar, r = np.zeros(n), np.zeros(n), np.zeros(n)
    for k in range(n):
        tk = k * dt
        d = np.array([d0, 0.0, 0.0]) if tk >= t0 else np.zeros(3)
        tau = ctrl.update(tk, R, W, dt, R_d=np.eye(3))
        t[k], dbar[k], r[k] = tk, ctrl.dhat[0], d[0] + tau_a[0] - y[0]
        y = y + dt / tau_true * (tau + ctrl.dhat - y)  # A(J alpha_ref)
        W_next = W + dt * Jinv @ (tau_a + d - np.cross(W, J_PAPER @ W))
        tau_a = tau_a + dt / tau_true * (tau - tau_a)  # the plant's actuators: Euler, as the model
        R, W = R @ so3.exp(dt * W), W_next
    return t, dbar, r, ctrl.gains, ctrl.params.omega_f


def butterworth_step(t, w):
    """Step response of ω²/(s² + √2 ω s + ω²)."""
    z = 1 / math.sqrt(2)
    wd = w * math.sqrt(1 - z * z)
    return 1 - np.exp(-z * w * t) * (np.cos(wd * t) + z / math.sqrt(1 - z * z) * np.sin(wd * t))


def test_indi_estimate_is_the_butterworth_filtered_disturbance():
    """With the actuator model exact, J a_f − u_f = F(d): the increment sees d through the filter only."""
    g = make_controller("indi", J_PAPER).gains
    t, dbar, _, _, w = indi_step_run(g.tau_act, g.tau_act)
    after = t >= 0.05
    expected = 0.2 * butterworth_step(t[after] - 0.05, w)
    assert np.max(np.abs(dbar[after] - expected)) < 0.01 * 0.2  # one-step lags of the Euler loop
    assert np.max(np.abs(dbar[~after])) < 1e-12


def test_indi_cancels_a_torque_step_within_one_actuator_time_constant_and_the_filter_delay():
    """∫ r dt = d (tau_act + √2/ω_f) (the mean delay of actuator lag × Butterworth), and r → 0."""
    g = make_controller("indi", J_PAPER).gains
    t, _, r, _, w = indi_step_run(g.tau_act, g.tau_act)
    delay = g.tau_act + math.sqrt(2) / w  # 62.5 ms + 28.1 ms
    after = t >= 0.05
    assert np.sum(r[after]) * 1e-4 == pytest.approx(0.2 * delay, rel=0.02)
    assert abs(r[t >= 0.05 + 5 * delay]).max() < 0.02 * 0.2
    assert r[after][0] == pytest.approx(0.2, rel=1e-9)  # nothing cancelled at the instant of the step


def test_indi_with_a_wrong_actuator_model_no_longer_has_that_delay():
    """The check can fail: a model 3x too slow changes the residual's integral."""
    g = make_controller("indi", J_PAPER).gains
    t, _, r, _, w = indi_step_run(3 * g.tau_act, g.tau_act)
    after = t >= 0.05
    delay = g.tau_act + math.sqrt(2) / w
    assert abs(np.sum(r[after]) * 1e-4 / (0.2 * delay) - 1.0) > 0.1


def test_indi_fed_the_applied_torque_does_not_wind_up_behind_a_saturation():
    """The firmware's model knows no saturation: behind ±0.1 N·m its u_f winds up and the body tumbles;
    fed the torque the actuators deliver (k_fb = 1) the increment starts from what is applied."""
    from so3control.loop import scenario as sc

    scen = sc.load("saturation_mismatch").with_overrides({"simulation.dt": 1e-3, "simulation.duration": 12.0})
    runs = {}
    for preset in ("crazyflie", "crazyflie_feedback"):
        s = scen.with_overrides({"controller.type": "indi", "controller.preset": preset})
        runs[preset] = s.run().loop_metrics
    assert runs["crazyflie_feedback"]["final_error_deg"] < 1.0
    assert runs["crazyflie"]["final_error_deg"] > 10.0


# -- ESO ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("omega_o", [20.0, 50.0])
def test_eso_estimate_error_decays_at_its_bandwidth(omega_o):
    """After a step Δd the error of d̄ is Δd (1 + ω_o τ) e^(−ω_o τ) whatever the motion (exact model)."""
    dd, onset = np.array([0.08, -0.05, 0.03]), 0.3
    res = simulate(make_controller("eso_geometric", J_PAPER, omega_o=omega_o),
                   ConstantAttitude(so3.exp([0.5, -0.4, 0.3])), Constant(dd, onset=onset), J=J_PAPER,
                   Omega0=[0.3, -0.2, 0.5], dt=1e-4, duration=onset + 8 / omega_o, log_interval=1e-4)
    tau = res.t - onset
    after = tau >= 0.0
    err = dd - res.dhat[after]
    theory = np.outer((1 + omega_o * tau[after]) * np.exp(-omega_o * tau[after]), dd)
    assert np.max(np.abs(err - theory)) < 5e-4 * np.abs(dd).max()  # the step onset falls within an RK4 step
    # the decay rate, first order: the slope of log(|err| / (1 + ω_o τ)) on 2/ω_o ≤ τ ≤ 6/ω_o
    win = (tau[after] >= 2 / omega_o) & (tau[after] <= 6 / omega_o)
    slope = np.polyfit(tau[after][win], np.log(np.abs(err[win, 0]) / (1 + omega_o * tau[after][win])), 1)[0]
    assert -slope == pytest.approx(omega_o, rel=0.01)
    assert np.max(np.abs(res.dhat[~after])) < 1e-9  # no disturbance, exact model: nothing estimated


@pytest.mark.parametrize("scenario", ["saturation_mismatch", "paper_flight"])
def test_eso_fed_the_applied_torque_holds_where_fed_its_command_it_tumbles(scenario):
    """Fed its own command, the observer reads the actuators' shortfall (a ±0.1 N·m clip; rotor limits
    and 30 ms motor lag) as disturbance and the cancellation winds up; fed the torque the actuators
    deliver (preset lee2010_gao_applied) it holds the attitude (measured: 0.073° and 0.145° final)."""
    from so3control.loop import scenario as sc

    base = sc.load(scenario)  # (35): its nearest rotation, as `project = true` asks
    final = {}
    for preset in ("lee2010_gao", "lee2010_gao_applied"):
        s = base.with_overrides({"controller.type": "eso_geometric", "controller.preset": preset})
        final[preset] = s.run().loop_metrics["final_error_deg"]
    assert final["lee2010_gao_applied"] < 0.5
    assert final["lee2010_gao"] > 10.0


def test_eso_applied_torque_off_is_the_observer_fed_its_command():
    """k_fb = 0 (the default): the torque state is not advanced and the applied torque is not read."""
    rng = np.random.default_rng(8)
    ctrl = make_controller("eso_geometric", J_PAPER)
    for _ in range(20):
        inputs = random_inputs(rng)
        c = rng.normal(size=9)
        tau_a, dc_a, _ = call(ctrl, inputs, rng.normal(size=3), c.copy())
        tau_b, dc_b, _ = call(ctrl, inputs, (0.0, 0.0, 0.0), c.copy())
        assert np.array_equal(tau_a, tau_b) and np.array_equal(dc_a, dc_b)
        assert np.array_equal(dc_a[6:9], np.zeros(3))


# -- the ablation: the two halves of the paper's law -------------------------------------------------


def random_inputs(rng):
    R, R_d = so3.exp(rng.normal(size=3)), so3.exp(rng.normal(size=3))
    Omega, W, dW, ddW = (tuple(rng.normal(size=3)) for _ in range(4))
    return tuple(R.ravel()), Omega, tuple(R_d.ravel()), W, dW, ddW


def call(ctrl, inputs, tau_applied, c):
    R, Omega, R_d, W, dW, ddW = inputs
    dc, aux = np.zeros(ctrl.state_size), np.full(12, np.nan)
    tau = type(ctrl).law(0.0, R, Omega, R_d, W, dW, ddW, tuple(tau_applied), c, ctrl.params, dc, aux)
    return np.array(tau), dc, aux


def test_sliding_only_is_the_papers_law_with_the_estimator_at_rest():
    """At x̄1 = x1, d̄ = e = 0 (so v1 = 0) the paper's law gives the ablation's dtau/dt, every input."""
    rng = np.random.default_rng(3)
    paper = make_controller("continuous_smc", J_PAPER, "levant", k_aw=7.0)
    only = make_controller("ablation_sliding_only", J_PAPER, k_aw=7.0)
    for _ in range(50):
        inputs = random_inputs(rng)
        tau, tau_a = rng.normal(size=3), rng.normal(size=3)
        R, Omega, R_d, W = inputs[:4]
        x1 = continuous_smc.x1_t(R, Omega, R_d, W, paper.params.J, paper.gains.k1)
        _, dc_p, _ = call(paper, inputs, tau_a, np.concatenate([tau, x1, np.zeros(6)]))
        _, dc_o, _ = call(only, inputs, tau_a, tau.copy())
        assert np.array_equal(dc_p[0:3], dc_o)
        assert np.array_equal(dc_p[6:9], np.zeros(3))  # v1 = 0: the estimate stays at rest


def test_estimator_pd_runs_the_papers_differentiator_on_the_same_signals():
    """The ablation's (x̄1, d̄, e) move exactly as the paper's do when the paper's law applies the
    same torque; its torque is the PD's minus d̄."""
    rng = np.random.default_rng(4)
    paper = make_controller("continuous_smc", J_PAPER, "levant")
    est = make_controller("ablation_estimator_pd", J_PAPER)
    pd = make_controller("geometric_pd", J_PAPER)
    for _ in range(50):
        inputs = random_inputs(rng)
        c = rng.normal(size=9)
        tau, dc_e, aux = call(est, inputs, (0.0, 0.0, 0.0), c.copy())
        _, dc_p, _ = call(paper, inputs, tau, np.concatenate([tau, c]))
        assert np.array_equal(dc_e, dc_p[3:12])
        tau_pd, _, _ = call(pd, inputs, (0.0, 0.0, 0.0), np.zeros(0))
        assert np.allclose(tau, tau_pd - c[3:6], rtol=0, atol=1e-14)
        assert np.array_equal(aux[3:6], c[3:6])


def test_rejoined_halves_are_the_papers_law_in_closed_loop():
    """Without a disturbance the estimator stays at rest, so the sliding mode alone flies the paper's
    trajectory; with one, it does not, and the estimator is what holds the attitude."""
    from so3control import Sinusoid

    ref = ConstantAttitude(so3.exp([0.4, -0.3, 0.5]))
    kw = dict(J=J_PAPER, dt=1e-4, duration=3.0, log_interval=1e-2)
    a = simulate(make_controller("continuous_smc", J_PAPER, "levant"), ref, **kw)
    b = simulate(make_controller("ablation_sliding_only", J_PAPER), ref, **kw)
    assert np.allclose(a.quat_wxyz, b.quat_wxyz, atol=1e-6)
    assert np.allclose(a.tau, b.tau, atol=1e-5)
    d = Sinusoid(0.1, 0.5, onset=1.0)
    a = simulate(make_controller("continuous_smc", J_PAPER, "levant"), ref, d, **kw)
    b = simulate(make_controller("ablation_sliding_only", J_PAPER), ref, d, **kw)
    assert b.loop_metrics["peak_error_after_onset_deg"] > 3 * a.loop_metrics["peak_error_after_onset_deg"]


def test_the_ablations_reuse_the_papers_functions():
    assert ablation_sliding_only.sliding_rate_t is continuous_smc.sliding_rate_t
    assert ablation_estimator_pd.estimator_t is continuous_smc.estimator_t


# -- rotor-level INDI on the quad_x mixer --------------------------------------------------------


def indi_rotor_step_run(d0, axis, tau_model=None, t0=0.05, duration=1.0, dt=1e-4):
    """``indi_step_run`` for the rotor-level law: the body's quad_x rotors (an independent numpy
    mixer, its rotor speeds lagging their command with the law's time constant) hold the identity;
    d = d0 e_axis from t0. Returns t, the residual r on that axis, the gains and ω_f."""
    from so3control import QuadXMixer

    g = make_controller("indi_rotor", J_PAPER).gains
    ctrl = make_controller("indi_rotor", J_PAPER, tau_act=tau_model or g.tau_act)
    mix = QuadXMixer(motor_time_constant=g.tau_act)
    M, kf, F = mix.mixer_matrix, mix.thrust_coefficient, mix.collective_thrust
    Minv = np.linalg.inv(M)

    def rotors(tau):
        return np.sqrt(np.clip(Minv @ np.r_[F, tau], mix.thrust_min, mix.thrust_max) / kf)

    w = rotors(np.zeros(3))
    Jinv = np.linalg.inv(J_PAPER)
    R, W, y = np.eye(3), np.zeros(3), np.zeros(3)
    ctrl.reset(0.0, R, W, R_d=np.eye(3))
    n = round(duration / dt)
    t, r = np.zeros(n), np.zeros(n)
    for k in range(n):
        tk = k * dt
        d = np.zeros(3)
        if tk >= t0:
            d[axis] = d0
        tau = ctrl.update(tk, R, W, dt, R_d=np.eye(3))
        tau_a = M[1:] @ (kf * w * w)
        t[k], r[k] = tk, d[axis] + tau_a[axis] - y[axis]
        y = y + dt / g.tau_act * (tau + ctrl.dhat - y)  # A(J alpha_ref), the lag linearised
        W_next = W + dt * Jinv @ (tau_a + d - np.cross(W, J_PAPER @ W))
        w = w + dt / g.tau_act * (rotors(tau) - w)
        R, W = R @ so3.exp(dt * W), W_next
    return t, r, g, ctrl.params.omega_f


@pytest.mark.parametrize("axis, d0", [(0, 0.05), (2, 0.02)])
def test_indi_rotor_cancels_a_torque_step_within_one_motor_time_constant_and_the_filter_delay(axis, d0):
    """The torque-level law's fact on the rotors: ∫ r dt = d (tau_act + √2/ω_f), r → 0. Exact for a
    linear actuator; the rotors' thrust is k_f ω², so d stays small beside the hover thrust
    (measured: within 0.05 % on roll, 0.4 % on yaw, whose weak drag needs 6× larger rotor changes)."""
    t, r, g, w = indi_rotor_step_run(d0, axis)
    delay = g.tau_act + math.sqrt(2) / w
    after = t >= 0.05
    assert np.sum(r[after]) * 1e-4 == pytest.approx(d0 * delay, rel=0.01)
    assert abs(r[t >= 0.05 + 5 * delay]).max() < 0.01 * d0
    assert r[after][0] == pytest.approx(d0, rel=1e-9)


def test_indi_rotor_with_a_wrong_motor_model_no_longer_has_that_delay():
    g = make_controller("indi_rotor", J_PAPER).gains
    t, r, _, w = indi_rotor_step_run(0.05, 0, tau_model=3 * g.tau_act)
    delay = g.tau_act + math.sqrt(2) / w
    assert abs(np.sum(r[t >= 0.05]) * 1e-4 / (0.05 * delay) - 1.0) > 0.1


def rotor_law_inputs(rng, ctrl):
    """Random filtered rotor speeds near hover, their rate, model rotors and a torque increment."""
    from so3control.components.controllers import indi_rotor

    W0 = np.array(indi_rotor.rotor_speeds_t(ctrl.params, (0.0, 0.0, 0.0)))
    return (tuple(W0 * rng.uniform(0.7, 1.3, 4)), tuple(rng.normal(0, 200, 4)), tuple(W0 * rng.uniform(0.7, 1.3, 4)),
            tuple(rng.normal(0, 0.3, 3)))


@pytest.mark.parametrize("I_r", [0.0, 3e-5])
def test_indi_rotor_increment_solves_the_linearised_rotor_equations(I_r):
    """Δ solves [2 k_f W_fᵀ; G1 + G2/tau_act] Δ = [F − k_f |W_f|²; b − G2 ((W_f − ω_a)/tau_act − dW_f)],
    with G1 the finite-difference Jacobian of the torque of four rotors k_f ω² through the mixer and
    G2 = e_z I_r sᵀ (s: the yaw row's signs), solved here by numpy; the torque change is G1 Δ."""
    from so3control import QuadXMixer
    from so3control.components.controllers import indi_rotor

    ctrl = make_controller("indi_rotor", J_PAPER, rotor_inertia=I_r)
    mix = QuadXMixer()
    M, kf, F, ta = mix.mixer_matrix, mix.thrust_coefficient, mix.collective_thrust, ctrl.gains.tau_act
    s = np.sign(M[3])
    rng = np.random.default_rng(5)
    for _ in range(30):
        W_f, dW_f, W_a, b = rotor_law_inputs(rng, ctrl)
        Wf = np.array(W_f)
        G1 = np.zeros((3, 4))
        for i in range(4):
            e = np.zeros(4)
            e[i] = 1e-3 * Wf[i]
            G1[:, i] = (M[1:] @ (kf * (Wf + e) ** 2) - M[1:] @ (kf * (Wf - e) ** 2)) / (2 * e[i])
        G2 = np.outer([0.0, 0.0, 1.0], I_r * s)
        A = np.vstack([2 * kf * Wf, G1 + G2 / ta])
        rhs = np.r_[F - kf * Wf @ Wf, np.array(b) - G2 @ ((Wf - np.array(W_a)) / ta - np.array(dW_f))]
        delta, G1D = indi_rotor.rotor_increment_t(ctrl.params, W_f, dW_f, W_a, b)
        assert np.allclose(delta, np.linalg.solve(A, rhs), rtol=1e-9, atol=1e-9)
        assert np.allclose(G1D, G1 @ np.array(delta), rtol=1e-9, atol=1e-12)
        if I_r == 0.0:  # no rotor inertia: the G2 terms vanish and G1 Δ is the torque increment b itself
            assert np.array_equal(G1D, b)


def test_indi_rotor_without_rotor_inertia_is_the_increment_on_the_rotors_torque():
    """With I_r = 0 the G2 term changes nothing: tau = τ(W_f) + J (alpha_ref − a_f), every state."""
    from so3control.components.controllers import indi, indi_rotor

    ctrl = make_controller("indi_rotor", J_PAPER)
    p = ctrl.params
    rng = np.random.default_rng(6)
    for _ in range(30):
        R, Omega, R_d, W, dW, ddW = random_inputs(rng)
        W_f, dW_f, W_a, _ = rotor_law_inputs(rng, ctrl)
        c = np.concatenate([rng.normal(size=9), W_f, dW_f])
        c[6:9] = indi_rotor.rotor_torque_t(p, W_a)
        tau, _, _ = call(ctrl, (R, Omega, R_d, W, dW, ddW), (0.0, 0.0, 0.0), c)
        alpha_ref = np.array(indi.alpha_reference_t(R, Omega, R_d, W, dW, p.k_att, p.k_rate))
        expected = np.array(indi_rotor.rotor_torque_t(p, W_f)) + J_PAPER @ (alpha_ref - c[3:6])
        assert np.allclose(tau, expected, rtol=1e-12, atol=1e-12)


def test_rotor_inertia_gives_the_body_the_yaw_momentum_the_rotors_lose():
    """Yaw of the body and its rotors: J_z ΔΩ_z = ∫ (drag yaw torque) dt + I_r Σ s_i Δω_i, the rotors'
    spin momentum −s_i I_r ω_i exchanged with the body (a yaw step, roll and pitch at rest)."""
    from so3control import QuadXMixer

    I_r = 5e-5
    act = QuadXMixer(motor_time_constant=0.03, rotor_inertia=I_r)
    res = simulate(make_controller("indi_rotor", J_PAPER), ConstantAttitude(so3.exp([0.0, 0.0, 0.02])), None,
                   J=J_PAPER, dt=1e-4, duration=0.4, actuator=act, log_interval=1e-4)
    w = np.column_stack([res.column(f"rotor_{i}") for i in range(1, 5)])
    M = act.mixer_matrix
    drag = (w * w * act.thrust_coefficient) @ M[3]
    s = np.sign(M[3])
    dt = np.diff(res.t)
    integral = np.sum(0.5 * (drag[1:] + drag[:-1]) * dt)
    lhs = J_PAPER[2, 2] * (res.Omega[-1, 2] - res.Omega[0, 2])
    exchange = I_r * s @ (w[-1] - w[0])
    assert abs(exchange) > 0.05 * abs(lhs)  # the reaction matters in this manoeuvre
    assert lhs == pytest.approx(integral + exchange, rel=1e-4)


def yaw_tracking_rms(I_r_plant, I_r_model):
    from so3control import EulerZYXProfile, QuadXMixer, SineTerm

    act = QuadXMixer(motor_time_constant=0.03, rotor_inertia=I_r_plant)
    ref = EulerZYXProfile([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], (SineTerm("yaw", 0.02, 1.0),))
    ctrl = make_controller("indi_rotor", J_PAPER, rotor_inertia=I_r_model, tau_act=0.03)
    res = simulate(ctrl, ref, None, J=J_PAPER, dt=1e-4, duration=4.0, actuator=act, control="sampled",
                   control_rate=500)
    assert res.success
    return res.loop_metrics["rms_error_deg"]


def test_the_g2_term_tracks_a_yaw_manoeuvre_better_where_the_rotors_have_inertia():
    """A yaw sine of 1.1° at 1 Hz, 500 Hz sampling, 30 ms motors (the model exact): with I_r = 5e-5
    kg·m² the reaction's effectiveness I_r/τ_m is 3× the drag's 2 k_m ω, and the law that knows it
    (G2) tracks with a smaller RMS error (measured: 0.0503° against 0.0590°)."""
    with_g2, without = yaw_tracking_rms(5e-5, 5e-5), yaw_tracking_rms(5e-5, 0.0)
    assert with_g2 < 0.92 * without
