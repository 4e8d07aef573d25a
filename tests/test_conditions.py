"""Real flight conditions: actuators (saturation, quadrotor X mixer), sensors (noise, bias, delay),
more disturbances (ramp, impulse, gusts) and model mismatch."""

import numpy as np
import pytest

from so3control import ConstantAttitude, ContinuousSMC, GeometricPD, InputError, simulate
from so3control.components import disturbances as D
from so3control.components.actuators import QuadXMixer, TorqueSaturation
from so3control.components.sensors import Sensors
from so3control.geometry import so3
from so3control.loop import scenario as sc
from tests.conftest import J_PAPER


def test_saturation_clips_per_axis():
    a = TorqueSaturation([0.1, 0.2, 0.05])
    assert np.allclose(a.applied([0.05, -0.5, 0.5]), [0.05, -0.2, 0.05])


def test_mixer_returns_the_command_inside_its_limits():
    m = QuadXMixer(motor_time_constant=0.0)
    M = m.mixer_matrix
    assert np.allclose(M @ np.linalg.inv(M), np.eye(4))
    # hover with no torque: four equal thrusts F/4
    f = np.linalg.inv(M) @ [m.collective_thrust, 0, 0, 0]
    assert np.allclose(f, m.collective_thrust / 4)
    rng = np.random.default_rng(1)
    for _ in range(50):
        tau = rng.uniform(-0.2, 0.2, 3) * [1, 1, 0.1]
        assert np.allclose(m.applied(tau), tau, atol=1e-12)


def test_mixer_saturates_outside_its_limits():
    m = QuadXMixer(motor_time_constant=0.0)
    tau = np.array([5.0, 0.0, 0.0])  # far beyond what 8 N rotors on a 0.17 m arm can give
    f = np.clip(np.linalg.inv(m.mixer_matrix) @ [m.collective_thrust, *tau], m.thrust_min, m.thrust_max)
    applied = m.applied(tau)
    assert np.allclose(applied, (m.mixer_matrix @ f)[1:])
    assert applied[0] < tau[0] and applied[0] > 0
    c = m.arm_length / np.sqrt(2)
    assert applied[0] <= 2 * c * (m.thrust_max - m.thrust_min) + 1e-12  # two rotors up, two down


def test_mixer_motor_lag_settles_to_the_command():
    m = QuadXMixer(motor_time_constant=0.03)
    w0 = m.initial_state(np.zeros(3))
    assert np.allclose(m.applied(np.zeros(3), w0), 0.0, atol=1e-12)
    assert np.allclose(m.thrust_coefficient * w0**2, m.collective_thrust / 4)
    # a constant torque command under lag: after many time constants the applied torque equals it
    tau = np.array([0.05, -0.03, 0.005])
    r = simulate(GeometricPD(J_PAPER), ConstantAttitude(np.eye(3)), D.Constant(-tau), J=J_PAPER, dt=1e-4,
                 duration=3.0, actuator=m, log_interval=3.0)
    assert so3.rotation_angle(r.final_R) < np.radians(1.0)


def test_sensor_noise_is_reproducible_from_its_seed_and_has_its_std():
    s = Sensors(gyro_noise_std=0.01, attitude_noise_std=0.002, gyro_bias=[0.001, 0, 0])
    a, b, c = s.noise_table(20000, 2e-3, 5), s.noise_table(20000, 2e-3, 5), s.noise_table(20000, 2e-3, 6)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.std(a[:, :3]) == pytest.approx(0.002, rel=0.03)
    assert np.std(a[:, 4:]) == pytest.approx(0.01, rel=0.03)
    assert np.mean(a[:, 3]) == pytest.approx(0.001, abs=3e-4)


def test_bias_random_walk_grows_like_sqrt_time():
    s = Sensors(gyro_bias_walk=0.01)
    walks = np.array([s.noise_table(2501, 2e-3, k)[-1, 3:] for k in range(200)])  # after 5 s
    assert np.std(walks) == pytest.approx(0.01 * np.sqrt(5.0), rel=0.1)


def test_noisy_delayed_run_is_reproducible_and_matches_a_hand_loop():
    sens = Sensors(gyro_noise_std=0.005, attitude_noise_std=0.003, gyro_bias=[0.002, -0.001, 0.0], delay_periods=2)
    T, dt, n = 2e-3, 2e-4, 200
    R_d = so3.exp([0.3, 0.2, -0.1])
    kw = dict(J=J_PAPER, dt=dt, duration=n * T, control="sampled", control_rate=1 / T, sensors=sens, seed=11,
              log_interval=n * T)
    a = simulate(ContinuousSMC(J_PAPER, "levant"), ConstantAttitude(R_d), **kw)
    b = simulate(ContinuousSMC(J_PAPER, "levant"), ConstantAttitude(R_d), **kw)
    assert np.array_equal(a.final_R, b.final_R)
    # the same noise and delay by hand, through the user-loop API, with an independent plant integrator
    from tests.test_user_loop import plant_rk4

    noise = sens.noise_table(n + 1, T, 11)
    ctrl = ContinuousSMC(J_PAPER, "levant")
    R, W = np.eye(3), np.zeros(3)
    ctrl.reset(0.0, R, W, R_d=R_d)
    seen = []
    for k in range(n):
        seen.append((R @ so3.exp(noise[k, :3]), W + noise[k, 3:]))
        Rm, Wm = seen[max(k - 2, 0)]
        tau = ctrl.update(k * T, Rm, Wm, T, R_d=R_d)
        for _ in range(10):
            R, W = plant_rk4(R, W, tau, dt, J_PAPER)
    assert so3.rotation_angle(a.final_R.T @ R) < 1e-7


def test_noise_needs_sampled_control():
    with pytest.raises(InputError, match="sampled"):
        simulate(GeometricPD(J_PAPER), ConstantAttitude(np.eye(3)), J=J_PAPER, duration=0.1,
                 sensors=Sensors(gyro_noise_std=0.01))


def test_ramp_and_impulse():
    r = D.Ramp([0.01, -0.02, 0.0], onset=1.0, duration=2.0)
    assert np.allclose(r(0.5), 0) and np.allclose(r(2.0), [0.01, -0.02, 0]) and np.allclose(r(5.0), [0.02, -0.04, 0])
    imp = D.Impulse([0.01, 0.0, 0.0], onset=1.0, width=0.02)
    ts = np.arange(0.0, 2.0, 1e-4)
    area = np.sum([imp(t)[0] for t in ts]) * 1e-4
    assert area == pytest.approx(0.01, rel=1e-3)


def test_gust_has_its_std_and_bandwidth_and_starts_at_zero():
    g = D.Gust([0.02, 0.01, 0.0], cutoff=1.0, onset=2.0, seed=4)
    x = g.samples(2.0 + 2000.0)
    assert np.allclose(x[0], 0.0) and np.allclose(g(2.0), 0.0)
    assert np.std(x[1000:, 0]) == pytest.approx(0.02, rel=0.05)
    assert np.std(x[1000:, 1]) == pytest.approx(0.01, rel=0.05)
    # first-order low-pass: autocorrelation exp(−2π f_c τ) at τ = 0.1 s
    lag = int(round(0.1 / g.spacing))
    rho = np.corrcoef(x[1000:-lag, 0], x[1000 + lag:, 0])[0, 1]
    assert rho == pytest.approx(np.exp(-2 * np.pi * 0.1), abs=0.03)
    assert not np.array_equal(x, D.Gust([0.02, 0.01, 0.0], 1.0, 2.0, seed=5).samples(2002.0))


def test_scenario_flight_conditions_and_mismatch():
    text = sc.builtin_text("sampled") + """
[sensors]
gyro_noise_std = 0.003
delay_periods = 1
seed = 3

[[disturbance]]
type = "gust"
std = 0.02
cutoff_hz = 2.0

[actuators]
type = "saturation"
tau_max = 0.2
"""
    text = text.replace('preset = "levant"', 'preset = "levant"\nJ_scale = 0.7')
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = sc.loads(text)
    assert np.allclose(s.controller.J, 0.7 * s.J)
    assert isinstance(s.actuator, TorqueSaturation) and s.sensors.delay_periods == 1
    r1, r2 = s.run(duration=2.0), s.run(duration=2.0)
    assert r1.success and np.array_equal(r1.data, r2.data, equal_nan=True)
    with pytest.raises(InputError, match="actuators.tau_max"):
        sc.loads(text.replace("tau_max = 0.2", "tau_max = -1"))
    with pytest.raises(InputError, match="sampled"):
        sc.loads(text.replace('control = "sampled"', 'control = "continuous"'))
    with pytest.raises(InputError, match="arm_length"):
        sc.loads(text.replace('type = "saturation"\ntau_max = 0.2', 'type = "quad_x"\narm_lenght = 0.2'))
