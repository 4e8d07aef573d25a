"""The baseline controllers: geometric PD/PID, PX4 cascade, sliding mode (sign, boundary layer),
super-twisting, INDI, geometric PD + ESO and the two ablations of the paper's law, beside the
paper's controller, on the paper's scenario (EQUATIONS.md)."""

import math

import numpy as np
import pytest

from so3control import CONTROLLERS, Constant, ConstantAttitude, InputError, Sinusoid, make_controller, simulate
from so3control.components.controllers import px4_cascade
from so3control.geometry import so3
from tests.conftest import J_PAPER, RD_PRINTED

BASELINES = [("continuous_smc", "levant"), ("geometric_pd", None), ("geometric_pid", None),
             ("px4_cascade", None), ("sliding_mode", "sign"), ("sliding_mode", "boundary_layer"),
             ("super_twisting", None), ("indi", None), ("indi_rotor", None), ("eso_geometric", None),
             ("ablation_estimator_pd", None), ("ablation_sliding_only", None)]
ESTIMATORS = {"continuous_smc", "super_twisting", "indi", "indi_rotor", "eso_geometric",
              "ablation_estimator_pd"}  # write d̄
DT = 1e-4


@pytest.fixture(scope="module")
def paper_ref():
    return ConstantAttitude(RD_PRINTED, project=True)  # (35) is not a rotation: its nearest one is used


def run(name, preset, ref, disturbance=None, duration=10.0, **kw):
    return simulate(make_controller(name, J_PAPER, preset), ref, disturbance, J=J_PAPER, dt=DT,
                    duration=duration, method="rk4", **kw)


def settling_time(res) -> float:
    """Time after which the error angle stays below 2 % of its initial value [s]."""
    a = res.error_angle_deg
    above = np.nonzero(a >= 0.02 * a[0])[0]
    return float(res.t[above[-1] + 1]) if len(above) else 0.0


def chattering_index(res) -> float:
    """Total variation of tau per second of run [N·m/s]."""
    return res.loop_metrics["tau_total_variation"] / res.info["duration"]


@pytest.fixture(scope="module")
def nominal(paper_ref):
    return {(n, p): run(n, p, paper_ref) for n, p in BASELINES}


def test_every_controller_module_is_registered_with_its_own_law():
    assert {n for n, _ in BASELINES} | {"open_loop"} == set(CONTROLLERS)  # open loop stabilises nothing
    laws = [c.law for c in CONTROLLERS.values()]
    assert len(set(laws)) == len(laws)
    for cls in CONTROLLERS.values():
        assert cls.DEFAULT_PRESET in cls.PRESETS
        assert cls.Params._fields[:2] == ("J", "Jinv")


@pytest.mark.parametrize("name, preset", BASELINES)
def test_each_controller_stabilises_the_nominal_paper_case(nominal, name, preset):
    res = nominal[(name, preset)]
    assert res.success, res.message
    assert abs(res.error_angle_deg[0] - 38.2) < 0.1
    assert res.error_angle_deg[-1] < 0.1
    assert np.all(np.isfinite(res.tau))


@pytest.mark.parametrize("name, preset", BASELINES)
def test_default_gains_settle_within_a_factor_1_5_of_the_papers_controller(nominal, name, preset):
    t_paper = settling_time(nominal[("continuous_smc", "levant")])
    assert 0.6 < t_paper < 0.9  # 0.73 s, measured
    t = settling_time(nominal[(name, preset)])
    assert t_paper / 1.5 <= t <= 1.5 * t_paper, f"{name}/{preset}: {t:.3f} s, paper's {t_paper:.3f} s"


# -- integral action --------------------------------------------------------------------------


def test_pid_removes_the_steady_error_a_constant_torque_leaves_under_pd(paper_ref):
    d = np.array([0.05, -0.03, 0.02])
    pd = run("geometric_pd", None, paper_ref, Constant(d))
    pid = run("geometric_pid", None, paper_ref, Constant(d))
    k_R = CONTROLLERS["geometric_pd"].PRESETS["lee2010"]["k_R"]
    theory = math.degrees(np.linalg.norm(d) / k_R)  # PD at rest: k_R e_R = d, |e_R| ≈ angle
    assert pd.error_angle_deg[-1] == pytest.approx(theory, rel=0.05)  # 0.40°
    assert pid.error_angle_deg[-1] < 0.01 * pd.error_angle_deg[-1]


def test_pid_integral_stops_at_its_bound_and_unwinds_at_once():
    g = dict(k_R=8.81, k_I=4.0, c2=4.0, e_I_max=0.05)
    ctrl = make_controller("geometric_pid", J_PAPER, **g)
    R = so3.exp([0.5, 0.0, 0.0])  # a constant error at rest: e_R = sin(0.5) x, integrand c2 sin(0.5) > 0
    ctrl.reset(0.0, R, np.zeros(3), R_d=np.eye(3))
    for k in range(200):
        tau = ctrl.update(k * 1e-2, R, np.zeros(3), 1e-2, R_d=np.eye(3))
    step = 1e-2 * g["c2"] * math.sin(0.5)  # one Euler step of the integrand
    held = ctrl.state[0]
    assert g["e_I_max"] <= held <= g["e_I_max"] + step  # stopped at the bound: no windup
    assert tau[0] == pytest.approx(-g["k_R"] * math.sin(0.5) - g["k_I"] * g["e_I_max"])  # clamped e_I
    ctrl.update(2.0, R.T, np.zeros(3), 1e-2, R_d=np.eye(3))  # the integrand reverses
    assert ctrl.state[0] == pytest.approx(held - step)  # unwinds at the first step


# -- chattering -------------------------------------------------------------------------------


@pytest.fixture(scope="module", params=[{}, {"control": "sampled", "control_rate": 1000.0}],
                ids=["continuous", "sampled_1kHz"])
def disturbed(request, paper_ref):
    d = Sinusoid(0.1, 0.5, 0.0, onset=10.0)  # the paper's d = 0.1 sin(πt) from t = 10 s
    runs = [("continuous_smc", "levant"), ("sliding_mode", "sign"), ("sliding_mode", "boundary_layer")]
    return {p: run(n, p, paper_ref, d, duration=12.0, **request.param) for n, p in runs}


def test_sign_sliding_mode_chatters_and_the_papers_controller_does_not(disturbed):
    paper, sign = chattering_index(disturbed["levant"]), chattering_index(disturbed["sign"])
    assert paper < 1.0  # 0.31 N·m/s
    assert sign > 100 * paper  # ≥ 1000 N·m/s: the torque switches between ±K


def test_boundary_layer_chatters_much_less_than_the_sign_function(disturbed):
    layer, sign = chattering_index(disturbed["boundary_layer"]), chattering_index(disturbed["sign"])
    assert layer < 0.01 * sign
    assert disturbed["boundary_layer"].error_angle_deg[-1] < 0.1  # and still holds the attitude


# -- super-twisting ---------------------------------------------------------------------------


def test_super_twisting_integral_estimates_the_disturbance(paper_ref):
    d = np.array([0.05, -0.03, 0.02])
    res = run("super_twisting", None, paper_ref, Constant(d), duration=5.0)
    assert np.allclose(res.dhat[-1], d, atol=1e-3)  # d̄ = −J v, v → −J⁻¹ d
    assert res.error_angle_deg[-1] < 0.01


# -- PX4 cascade: published checks and the 180° / antipodal cases -------------------------------


def rate_sp(R, R_d, P=(6.5, 6.5, 2.8), yaw_weight=0.4):
    w = px4_cascade.attitude_rate_setpoint_t(tuple(np.ravel(R)), tuple(np.ravel(R_d)), P, yaw_weight)
    return np.array(w)


def test_px4_yaw_weight_keeps_the_small_error_yaw_gain():
    """PX4's AttitudeControlTest.YawWeightScaling: a 0.1 rad yaw step gives rate_z = 0.1·MC_YAW_P."""
    R_d = so3.exp([0.0, 0.0, 0.1])
    w = rate_sp(np.eye(3), R_d)
    assert np.allclose(w[:2], 0.0, atol=1e-12) and w[2] == pytest.approx(0.28, abs=1e-4)
    assert np.all(rate_sp(np.eye(3), R_d, yaw_weight=0.0) == 0.0)  # zero weight: no yaw, no NaN


QUATS = [(1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1), (0.698, 0.024, -0.681, -0.220),
         (-0.820, -0.313, 0.225, -0.423), (0.599, -0.172, 0.755, -0.204), (0.216, -0.662, 0.290, -0.656)]


def test_px4_attitude_loop_converges_on_the_grid_of_attitude_pairs():
    """PX4's AttitudeControlConvergence grid (180° pairs included), each step rotating by the setpoint."""
    for q0 in QUATS:
        for q1 in QUATS:
            R, R_d = so3.R_from_quat_wxyz(q0), so3.R_from_quat_wxyz(q1)
            for _ in range(200):
                w = rate_sp(R, R_d, P=(0.5, 0.6, 0.3))
                assert np.all(np.isfinite(w))
                R = R @ so3.exp(w)
            assert so3.rotation_angle(R_d.T @ R) < 1e-6, (q0, q1)


def test_px4_takes_the_shorter_rotation_across_the_antipodal_quaternion():
    R, R_d = so3.exp([math.radians(179.0), 0, 0]), so3.exp([math.radians(-179.0), 0, 0])  # 2° apart
    assert np.sign(so3.quat_wxyz_from_R(R)[1]) != np.sign(so3.quat_wxyz_from_R(R_d)[1])
    w = rate_sp(R, R_d)
    assert w[0] == pytest.approx(2 * 6.5 * math.sin(math.radians(1.0)), rel=1e-6)  # +2°, not −358°
    ctrl = make_controller("px4_cascade", J_PAPER)
    ctrl.reset(0.0, R, np.zeros(3), R_d=R_d)
    tau = ctrl.update(0.0, R, np.zeros(3), 1e-3, R_d=R_d)
    assert np.all(np.isfinite(tau)) and tau[0] > 0


@pytest.mark.parametrize("axis", [[1, 0, 0], [0, 0, 1], [1, 1, 0], [1, -2, 3]])
@pytest.mark.parametrize("angle_deg", [180.0, 179.9999])
def test_px4_gives_a_finite_nonzero_torque_at_180_degrees(axis, angle_deg):
    R_d = so3.exp(math.radians(angle_deg) * np.asarray(axis, float) / np.linalg.norm(axis))
    ctrl = make_controller("px4_cascade", J_PAPER)
    ctrl.reset(0.0, np.eye(3), np.zeros(3), R_d=R_d)
    tau = ctrl.update(0.0, np.eye(3), np.zeros(3), 1e-3, R_d=R_d)
    assert np.all(np.isfinite(tau)) and np.linalg.norm(tau) > 0.1  # it leaves the 180° equilibrium


def test_px4_recovers_from_a_half_turn_in_simulation():
    res = simulate(make_controller("px4_cascade", J_PAPER), ConstantAttitude(np.diag([1.0, -1.0, -1.0])),
                   J=J_PAPER, dt=1e-3, duration=5.0)
    assert res.success and res.error_angle_deg[0] == pytest.approx(180.0)
    assert res.error_angle_deg[-1] < 0.1


# -- bad gains, user loop ----------------------------------------------------------------------


@pytest.mark.parametrize("name, gain, value", [
    ("geometric_pid", "k_I", -1.0), ("geometric_pid", "e_I_max", 0.0), ("geometric_pid", "c2", math.nan),
    ("px4_cascade", "roll_p", 0.0), ("px4_cascade", "yaw_weight", 1.5), ("px4_cascade", "rr_int_lim", -0.1),
    ("px4_cascade", "accel_scale", -5.0), ("sliding_mode", "K", 0.0), ("sliding_mode", "phi", -0.1),
    ("super_twisting", "k2", -1.0), ("super_twisting", "lam", "fast"),
    ("indi", "f_cut", 0.0), ("indi", "tau_act", -0.03), ("indi", "k_fb", 1.5), ("eso_geometric", "omega_o", -50.0),
    ("indi_rotor", "rotor_inertia", -1e-5), ("indi_rotor", "arm_length", 0.0),
    ("indi_rotor", "collective_thrust", 40.0),
    ("indi_rotor", "thrust_max", 0.1), ("indi_rotor", "k_fb", -0.5),
    ("ablation_sliding_only", "xi", 1.5), ("ablation_sliding_only", "a", 10.0), ("ablation_estimator_pd", "L", 0.0),
])  # fmt: skip
def test_invalid_gains_raise_an_input_error_naming_the_field(name, gain, value):
    with pytest.raises(InputError, match=f"`gains.{gain}`"):
        make_controller(name, J_PAPER, **{gain: value})


@pytest.mark.parametrize("name, preset", BASELINES)
def test_user_loop_api_stabilises(name, preset):
    """ctrl.reset, then ctrl.update at 1 kHz driving a hand-written Euler plant for 3 s."""
    T = 1e-3
    R_d = so3.exp([0.4, -0.3, 0.2])
    R, W = np.eye(3), np.zeros(3)
    Jinv = np.linalg.inv(J_PAPER)
    ctrl = make_controller(name, J_PAPER, preset)
    ctrl.reset(0.0, R, W, R_d=R_d)
    for k in range(3000):
        tau = ctrl.update(k * T, R, W, T, R_d=R_d)
        R, W = R @ so3.exp(T * W), W + T * Jinv @ (tau - np.cross(W, J_PAPER @ W))
    assert math.degrees(so3.rotation_angle(R_d.T @ R)) < 0.5
    assert ctrl.state.shape == (ctrl.state_size,)
    assert ctrl.dtau.shape == ctrl.dhat.shape == (3,)
    assert np.all(np.isfinite(ctrl.dhat)) == (name in ESTIMATORS)
