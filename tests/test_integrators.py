"""The integrators' measured convergence order matches the declared one; R stays on SO(3)."""

import numpy as np
import pytest

from so3control import ConstantAttitude, EulerZYXProfile, GeometricPD, SineTerm, Sinusoid, simulate
from so3control.geometry import so3
from so3control.loop.simulator import COLUMNS

J = np.array([[0.1, 0.01, 0.0], [0.01, 0.12, 0.005], [0.0, 0.005, 0.15]])  # not diagonal on purpose
REF = EulerZYXProfile([0.3, 0.1, -0.2], [0.5, 0.0, 0.2],
                      (SineTerm("roll", 0.5, 0.7), SineTerm("pitch", 0.3, 0.5, 1.0)))
D = Sinusoid([0.05, -0.03, 0.02], [0.8, 0.5, 1.1], [0.0, 1.0, 2.0])
R0 = so3.exp([0.4, -0.3, 0.2])


def final(method, dt, duration=2.0):
    r = simulate(GeometricPD(J), REF, D, J=J, R0=R0, Omega0=[0.5, -0.5, 1.0], dt=dt, duration=duration,
                 method=method, log_interval=duration)
    return r.final_R, r.final_Omega


def error(a, b):
    return so3.rotation_angle(a[0].T @ b[0]) + np.linalg.norm(a[1] - b[1])


@pytest.mark.parametrize("method, order, dts", [("rk4", 4, (8e-3, 4e-3, 2e-3)), ("euler", 1, (2e-3, 1e-3, 5e-4))])
def test_convergence_order(method, order, dts):
    exact = final("rk4", 2.5e-4)
    errs = [error(final(method, dt), exact) for dt in dts]
    rates = [np.log2(errs[i] / errs[i + 1]) for i in range(len(errs) - 1)]
    assert all(abs(r - order) < 0.3 for r in rates), (errs, rates)


def test_rotation_stays_on_so3_over_a_long_run():
    r = simulate(GeometricPD(J), REF, D, J=J, R0=R0, dt=1e-4, duration=20.0, log_interval=20.0)
    det, orth = so3.rotation_residuals(r.final_R)
    assert abs(det - 1) < 1e-12 and orth < 1e-12


def test_log_is_decimated_and_ends_at_the_final_time():
    r = simulate(GeometricPD(J), ConstantAttitude(np.eye(3)), J=J, R0=R0, dt=1e-4, duration=1.0, log_interval=1e-2)
    assert r.data.shape == (101, len(COLUMNS))
    assert np.allclose(r.t, np.arange(101) * 1e-2)


def test_torque_free_body_conserves_energy_and_angular_momentum():
    from so3control import OpenLoop, RigidBody

    body = RigidBody(J)
    W0 = np.array([2.0, -1.0, 3.0])  # not about a principal axis: the rate precesses
    r = simulate(OpenLoop(J), ConstantAttitude(np.eye(3)), J=J, R0=R0, Omega0=W0, dt=1e-3, duration=10.0,
                 log_interval=10.0)
    assert np.linalg.norm(r.final_Omega - W0) > 0.5  # it did move
    E0, E1 = body.kinetic_energy(W0), body.kinetic_energy(r.final_Omega)
    assert abs(E1 - E0) < 1e-9 * E0
    L0, L1 = body.angular_momentum(R0, W0), body.angular_momentum(r.final_R, r.final_Omega)
    assert np.linalg.norm(L1 - L0) < 1e-9 * np.linalg.norm(L0)


def test_torque_free_euler_drifts_at_first_order():
    from so3control import OpenLoop, RigidBody

    body = RigidBody(J)
    W0 = np.array([2.0, -1.0, 3.0])
    drift = []
    for dt in (2e-3, 1e-3):
        r = simulate(OpenLoop(J), ConstantAttitude(np.eye(3)), J=J, Omega0=W0, dt=dt, duration=2.0,
                     method="euler", log_interval=2.0)
        drift.append(abs(body.kinetic_energy(r.final_Omega) - body.kinetic_energy(W0)))
    assert 1.7 < drift[0] / drift[1] < 2.3


USER_INTEGRATORS = '''
from so3control.components.integrators import Integrator


class Kutta3(Integrator):
    """Kutta's third-order method."""
    A = ((0, 0, 0), (0.5, 0, 0), (-1, 2, 0))
    b = (1 / 6, 2 / 3, 1 / 6)
    ORDER = 3


class Classic4(Integrator):
    """The classical RK4 tableau, run from its numbers (the built-in rk4 is written out by hand)."""
    A = ((0, 0, 0, 0), (0.5, 0, 0, 0), (0, 0.5, 0, 0), (0, 0, 1, 0))
    b = (1 / 6, 1 / 3, 1 / 3, 1 / 6)
    ORDER = 4


class Implicit(Integrator):
    A = ((0.5,),)
    b = (1.0,)


class Heavy(Integrator):
    A = ((0, 0), (1, 0))
    b = (0.6, 0.6)
'''


@pytest.fixture(scope="module")
def user_integrators(tmp_path_factory):
    path = tmp_path_factory.mktemp("integ") / "my_integrators.py"
    path.write_text(USER_INTEGRATORS)
    return str(path)


@pytest.mark.parametrize("name, order, dts", [
    ("heun", 2, (4e-3, 2e-3, 1e-3)),
    ("{p}:Kutta3", 3, (8e-3, 4e-3, 2e-3)),
    ("{p}:Classic4", 4, (8e-3, 4e-3, 2e-3)),
])
def test_a_tableau_integrator_has_the_order_of_its_tableau(name, order, dts, user_integrators):
    """The integrator slot: a built-in run from its tableau (Heun) and a user's own from a file, in
    the compiled loop; each converges at its stated order against a fine RK4 solution, and R stays
    on SO(3)."""
    method = name.format(p=user_integrators)
    exact = final("rk4", 2.5e-4)
    errs = [error(final(method, dt), exact) for dt in dts]
    rates = [np.log2(errs[i] / errs[i + 1]) for i in range(len(errs) - 1)]
    assert all(abs(r - order) < 0.3 for r in rates), (errs, rates)
    det, orth = so3.rotation_residuals(final(method, dts[0])[0])
    assert abs(det - 1) < 1e-12 and orth < 1e-12


def test_the_rk4_tableau_run_from_its_numbers_is_the_handwritten_rk4(user_integrators):
    """The tableau path with the classical RK4 numbers is the same method as the built-in rk4 (the
    sums are ordered differently: equal to round-off, not bit for bit)."""
    a, b = final(f"{user_integrators}:Classic4", 2e-3), final("rk4", 2e-3)
    assert error(a, b) < 1e-12


@pytest.mark.parametrize("cls, message", [
    ("Implicit", "A must be zero on and above its diagonal"),
    ("Heavy", "the weights b must sum to 1"),
    ("Nowhere", "has no 'Nowhere'"),
])
def test_a_bad_tableau_is_refused_before_any_work(cls, message, user_integrators, quiet):
    from so3control.exceptions import InputError
    from so3control.loop import scenario as sc

    with pytest.raises(InputError, match=message):
        sc.load("paper").with_overrides({"simulation.integrator": f"{user_integrators}:{cls}"})


def test_a_scenario_names_its_own_integrator_and_round_trips(user_integrators, quiet):
    from so3control.loop import scenario as sc

    s = sc.load("paper").with_overrides({"simulation.integrator": f"{user_integrators}:Kutta3",
                                          "simulation.duration": 1.0, "simulation.dt": 1e-3})
    r = s.run()
    assert r.success and r.info["method"].endswith(":Kutta3")
    assert sc.loads(s.to_toml()) == s
    assert r.loop_metrics["final_error_deg"] == pytest.approx(
        s.with_overrides({"simulation.integrator": "rk4"}).run().loop_metrics["final_error_deg"], rel=1e-3)
