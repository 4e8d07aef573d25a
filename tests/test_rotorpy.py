"""The RotorPy adapter (``so3control.apps.rotorpy``): the traps a user meets gluing an attitude law on.

Trap 1: a moving R_d needs its rates. Trap 3: a law that integrates its torque must be told the
torque the lagging rotors actually apply. Trap 4: RotorPy's quaternions are [x, y, z, w].
Flights are short (RotorPy is pure Python: about 1 s of wall time per simulated second at 500 Hz).
"""

import dataclasses
import importlib

import numpy as np
import pytest

pytest.importorskip("rotorpy")

from rotorpy.vehicles.multirotor import Multirotor  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from so3control.apps import flight as F  # noqa: E402
from so3control.apps.rotorpy import SO3AttitudeControl, applied_torque, attitude_from_force  # noqa: E402
from so3control.exceptions import InputError  # noqa: E402
from so3control.geometry import so3  # noqa: E402

VEHICLES = ("crazyflie", "hummingbird")


def quad_params(name):
    return importlib.import_module(f"rotorpy.vehicles.{name}_params").quad_params


def hover_state(qp, q_xyzw=(0.0, 0.0, 0.0, 1.0)):
    w = np.sqrt(qp["mass"] * 9.81 / (4 * qp["k_eta"]))
    return {"x": np.zeros(3), "v": np.zeros(3), "q": np.array(q_xyzw), "w": np.zeros(3), "wind": np.zeros(3),
            "rotor_speeds": np.full(4, w)}


HOVER_FLAT = {"x": np.zeros(3), "x_dot": np.zeros(3), "x_ddot": np.zeros(3), "x_dddot": np.zeros(3),
              "x_ddddot": np.zeros(3), "yaw": 0.0, "yaw_dot": 0.0, "yaw_ddot": 0.0}


def only(flight_name, vehicle, duration, **controller):
    """The built-in flight with one levant controller (changed by ``controller``)."""
    fl = F.load(flight_name).with_changes(vehicle=vehicle, duration=duration)
    spec = dataclasses.replace(fl.controllers[0], **{"label": "test", **controller})
    return dataclasses.replace(fl, controllers=[spec], startup=min(fl.startup, 1.0))


# -- trap 4: quaternion order ----------------------------------------------------------------------


def test_rotorpy_identity_quaternion_is_identity():
    assert np.array_equal(so3.R_from_quat_xyzw([0.0, 0.0, 0.0, 1.0]), np.eye(3))
    q = Rotation.from_euler("zyx", [40, -20, 10], degrees=True).as_quat()  # scipy and RotorPy: [x, y, z, w]
    np.testing.assert_allclose(so3.R_from_quat_xyzw(q), Rotation.from_quat(q).as_matrix(), atol=1e-14)
    np.testing.assert_allclose(so3.quat_xyzw_from_R(Rotation.from_quat(q).as_matrix()) * np.sign(q[3]), q, atol=1e-14)


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_adapter_reads_state_q_as_xyzw(vehicle):
    """At hover with RotorPy's identity [0, 0, 0, 1] the law asks for no moment; read as [w, x, y, z]
    the same numbers are a 180° rotation and the moment would be large."""
    qp = quad_params(vehicle)
    ctrl = SO3AttitudeControl(qp, "continuous_smc", "levant")
    out = ctrl.update(0.0, hover_state(qp), HOVER_FLAT)
    out = ctrl.update(0.002, hover_state(qp), HOVER_FLAT)
    assert np.abs(out["cmd_moment"]).max() < 1e-12
    np.testing.assert_allclose(out["cmd_R_d"], np.eye(3), atol=1e-12)


# -- trap 3: the torque actually applied -----------------------------------------------------------


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_applied_torque_is_allocation_of_rotor_thrusts(vehicle):
    """The torque rebuilt from rotor speeds equals RotorPy's own body moment without aerodynamics."""
    qp = quad_params(vehicle)
    body = Multirotor(qp, aero=False)
    ctrl = SO3AttitudeControl(qp)
    rng = np.random.default_rng(3)
    for _ in range(20):
        w = rng.uniform(0.3, 1.0, 4) * qp["rotor_speed_max"]
        _, M = body.compute_body_wrench(rng.normal(size=3), w, rng.normal(size=3))
        np.testing.assert_allclose(applied_torque(w, ctrl.f_to_TM, qp["k_eta"]), M, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(ctrl.applied_torque(w), M, rtol=1e-12, atol=1e-15)


def test_adapter_feeds_the_applied_torque_to_a_torque_integrating_law():
    """The law is told the torque from state["rotor_speeds"], not what it commanded."""
    qp = quad_params("crazyflie")
    ctrl = SO3AttitudeControl(qp, "continuous_smc", "levant")
    seen = []
    original = ctrl.attitude.update

    def spy(*a, **kw):
        seen.append(kw.get("tau_applied"))
        return original(*a, **kw)

    ctrl.attitude.update = spy
    s = hover_state(qp)
    s["rotor_speeds"] = s["rotor_speeds"] * np.array([1.01, 1.0, 0.99, 1.0])
    ctrl.update(0.0, s, HOVER_FLAT)
    np.testing.assert_allclose(seen[-1], applied_torque(s["rotor_speeds"], ctrl.f_to_TM, qp["k_eta"]))
    assert np.abs(seen[-1]).max() > 1e-6


def test_motor_lag_flight_stays_bounded():
    """The Crazyflie's rotors lag by τ_m = 72 ms. With the applied torque fed back (no lead), the
    circle stays bounded; with the lead τ + τ_m dτ/dt as well, the attitude tracks tightly."""
    no_lead = F.fly(only("circle", "crazyflie", 2.5, lead=False))
    lead = F.fly(only("circle", "crazyflie", 2.5))
    assert no_lead.success and lead.success
    assert no_lead.metrics["attitude_peak_deg"] < 10.0
    assert lead.metrics["attitude_rms_deg"] < 0.01
    assert lead.metrics["attitude_rms_deg"] < 0.01 * no_lead.metrics["attitude_rms_deg"]


# -- trap 1: the rates of a moving R_d -------------------------------------------------------------


def test_attitude_from_force_derivatives_match_finite_differences():
    """dR_d and d²R_d from flatness against central differences of R_d(F(t), ψ(t))."""

    def F_of(t):
        return np.array([np.sin(t), 0.5 * np.cos(2 * t), 9.81 + 0.3 * np.sin(3 * t)])

    def dF(t):
        return np.array([np.cos(t), -np.sin(2 * t), 0.9 * np.cos(3 * t)])

    def ddF(t):
        return np.array([-np.sin(t), -2 * np.cos(2 * t), -2.7 * np.sin(3 * t)])

    psi, dpsi, ddpsi = (lambda t: 0.4 * np.sin(t)), (lambda t: 0.4 * np.cos(t)), (lambda t: -0.4 * np.sin(t))
    t, h = 0.7, 1e-4
    R, dR, ddR = attitude_from_force(F_of(t), dF(t), ddF(t), psi(t), dpsi(t), ddpsi(t))
    Rp = attitude_from_force(F_of(t + h), dF(t + h), ddF(t + h), psi(t + h), dpsi(t + h), ddpsi(t + h))[0]
    Rm = attitude_from_force(F_of(t - h), dF(t - h), ddF(t - h), psi(t - h), dpsi(t - h), ddpsi(t - h))[0]
    assert so3.is_rotation(R)
    np.testing.assert_allclose(dR, (Rp - Rm) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(ddR, (Rp - 2 * R + Rm) / h**2, atol=1e-5)


@pytest.mark.parametrize("name", ["circle", "step"])
def test_flatness_rates_match_a_difference_of_R_d(name):
    """Along a flown circle (feed-forward) and a hover step (the position loop's feedback moves R_d),
    the adapter's Ω_d equals the central difference of the logged R_d."""
    res = F.fly(only(name, "hummingbird", 1.5))
    assert res.success
    q = res.vec("quat_d_xyzw", "xyzw")
    R_d = np.array([so3.R_from_quat_xyzw(x) for x in q])
    h = res.t[1] - res.t[0]
    W = res.vec("Omega_d")
    fd = np.array([so3.log(R_d[k - 1].T @ R_d[k + 1]) / (2 * h) for k in range(1, len(R_d) - 1)])
    sel = slice(int(0.3 / h), None)
    err = np.abs(fd[sel] - W[1:-1][sel]).max()
    assert np.abs(W[sel]).max() > 0.05  # R_d does move
    assert err < 0.02 * np.abs(W[sel]).max(), err


def test_zero_rates_track_worse_than_the_adapters():
    """The user's first glue (Ω_d = dΩ_d = 0) against the adapter's flatness rates, on the circle."""
    zero = F.fly(only("circle", "hummingbird", 2.0, rates="zero"))
    flat = F.fly(only("circle", "hummingbird", 2.0))
    assert flat.success
    assert flat.metrics["attitude_rms_deg"] < 0.01
    assert zero.metrics["attitude_rms_deg"] > 100 * flat.metrics["attitude_rms_deg"]


def test_difference_rates_track_too():
    res = F.fly(only("circle", "hummingbird", 2.0, rates="difference"))
    assert res.success and res.metrics["attitude_rms_deg"] < 0.05


def test_dhat_is_in_physical_units():
    """A constant payload torque on the Crazyflie (N·m of its own size) is estimated as such."""
    fl = F.from_dict({
        "vehicle": {"name": "crazyflie"}, "trajectory": {"type": "hover"},
        "disturbance": [{"type": "constant", "value": [4e-5, -3e-5, 1e-5], "onset": 0.3}],
        "controller": [{"type": "continuous_smc", "preset": "levant"}],
        "simulation": {"duration": 1.5, "startup": 1.0}})
    res = F.fly(fl)
    assert res.success
    np.testing.assert_allclose(res.vec("dhat")[-1], [4e-5, -3e-5, 1e-5], atol=2e-6)


def test_the_aerodynamics_switch_follows_the_vehicle_and_a_mismatch_is_refused():
    import inspect

    qp = quad_params("crazyflie")
    default = inspect.signature(Multirotor).parameters["aero"].default
    assert SO3AttitudeControl(qp).body.aero is default  # as RotorPy's own default (True)
    for aero in (True, False):
        assert SO3AttitudeControl(qp, vehicle=Multirotor(qp, aero=aero)).body.aero is aero
    with pytest.raises(InputError, match="leave `aero` out to take it from the vehicle"):
        SO3AttitudeControl(qp, aero=False, vehicle=Multirotor(qp, aero=True))


@pytest.mark.parametrize("controller", [{"type": "indi", "preset": "crazyflie_feedback"},
                                        {"type": "indi_rotor", "preset": "crazyflie_feedback"},
                                        {"type": "eso_geometric", "preset": "lee2010_gao_applied"},
                                        {"type": "eso_geometric", "gains": {"omega_o": 10.0}}])
def test_the_practitioners_laws_fly_on_rotorpy(controller):
    """INDI torque- and rotor-level, told the torque of the rotor speeds RotorPy reports (the
    rotor-level law given the vehicle's mixer), and the ESO law fed that torque at its default
    ω_o = 50 rad/s, or fed its command at a bandwidth the Crazyflie's 72 ms motors allow (at 50 rad/s
    it diverges here), fly RotorPy's circle."""
    fl = F.from_dict({"vehicle": {"name": "crazyflie"}, "trajectory": {"type": "circle"},
                      "controller": [{**controller, "label": controller["type"]}],
                      "simulation": {"duration": 2.0, "startup": 1.0}})
    res = F.fly(fl)
    assert res.success
    assert res.metrics["attitude_rms_deg"] < 0.5 and res.metrics["position_rms_mm"] < 5.0


def test_the_rotor_level_indi_gets_the_vehicles_mixer():
    """Arm, k_η, k_m, m g and the rotor-speed limits of RotorPy's Crazyflie, the torque rows divided
    by α = tr J / tr J_ref (the law's mixer is of the body J_ref)."""
    qp = quad_params("crazyflie")
    ctrl = SO3AttitudeControl(qp, "indi_rotor").attitude
    g, a = ctrl.gains, ctrl.alpha
    assert g.arm_length * a == pytest.approx(np.hypot(*qp["rotor_pos"]["r1"][:2]), rel=1e-12)
    assert g.drag_coefficient * a == pytest.approx(qp["k_m"], rel=1e-12) and g.thrust_coefficient == qp["k_eta"]
    assert g.collective_thrust == pytest.approx(qp["mass"] * 9.81, rel=1e-12)
    assert g.thrust_max == pytest.approx(qp["k_eta"] * qp["rotor_speed_max"] ** 2, rel=1e-12)
    assert SO3AttitudeControl(qp, "indi_rotor", gains={"arm_length": 0.3}).attitude.gains.arm_length == 0.3


def test_the_adapters_position_loop_is_se3controls():
    """The adapter's compiled position loop gives what RotorPy's own SE3Control.update gives (thrust,
    R_d, and the commands of RotorPy's other control abstractions) at random states, to round-off;
    a gain changed on the object reaches it."""
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.vehicles.crazyflie_params import quad_params
    from scipy.spatial.transform import Rotation

    from so3control.apps.rotorpy import SO3AttitudeControl, _R_xyzw

    rng = np.random.default_rng(7)
    se3, ours = SE3Control(quad_params), SO3AttitudeControl(quad_params, "geometric_pd", aero=False)
    se3.kp_pos = ours.kp_pos = np.array([5.0, 6.0, 14.0])
    for _ in range(100):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        state = {"x": rng.normal(size=3), "v": rng.normal(size=3), "q": q, "w": rng.normal(size=3)}
        flat = {"x": rng.normal(size=3), "x_dot": rng.normal(size=3), "x_ddot": rng.normal(size=3),
                "yaw": rng.uniform(-3.0, 3.0), "yaw_dot": rng.normal()}
        a = se3.update(0.0, state, flat)
        b, R_d = ours.position_loop(state, flat, _R_xyzw(q), state["w"])
        R_a = Rotation.from_quat(a["cmd_q"]).as_matrix()
        assert b["cmd_thrust"] == pytest.approx(a["cmd_thrust"], rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(R_d, R_a, atol=1e-12)
        np.testing.assert_allclose(Rotation.from_quat(b["cmd_q"]).as_matrix(), R_a, atol=1e-12)
        for k in ("cmd_w", "cmd_v", "cmd_acc"):
            np.testing.assert_allclose(b[k], a[k], rtol=1e-12, atol=1e-10)
