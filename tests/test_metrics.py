"""Each metric on signals with a known answer."""

import numpy as np
import pytest

from so3control.loop import metrics as M

t = np.linspace(0.0, 10.0, 10001)


def test_error_angle_from_psi():
    theta = np.radians([0.0, 30.0, 90.0, 179.0])
    assert np.allclose(M.error_angle_deg(1 - np.cos(theta)), [0, 30, 90, 179])


def test_rms_and_max_of_a_sine():
    x = 2.0 * np.sin(2 * np.pi * t)
    assert M.rms(t, x) == pytest.approx(np.sqrt(2.0), rel=1e-3)
    assert M.max_abs(t, x) == pytest.approx(2.0, rel=1e-6)
    assert M.rms(t, x, (20.0, 30.0)) != M.rms(t, x, (20.0, 30.0))  # empty window: NaN


def test_rms_of_vectors_uses_the_norm():
    v = np.column_stack([np.full_like(t, 3.0), np.full_like(t, 4.0), np.zeros_like(t)])
    assert M.rms(t, v) == pytest.approx(5.0)


def test_settling_time_of_an_exponential():
    a = 40.0 * np.exp(-2.0 * t)
    # stays below 2 % of 40 from t = ln(50)/2 on
    assert M.settling_time(t, a, 0.8) == pytest.approx(np.log(50) / 2, abs=2e-3)
    assert np.isnan(M.settling_time(t, 40.0 + 0 * t, 0.8))  # never settles


def test_peak_and_recovery_after_an_onset():
    a = np.where(t < 5.0, 0.0, 3.0 * (t - 5.0) * np.exp(-(t - 5.0)))  # peak 3/e at t = 6
    assert M.peak_after(t, a, 5.0) == pytest.approx(3.0 / np.e, rel=1e-5)
    rec = M.recovery_time(t, a, 5.0, 0.5)
    assert 3.0 * rec * np.exp(-rec) == pytest.approx(0.5, abs=2e-3) and rec > 1.0


def test_control_effort_of_a_constant_torque():
    tau = np.tile([0.1, -0.2, 0.2], (len(t), 1))
    assert M.control_effort(t, tau) == pytest.approx(0.09 * 10.0)


def test_chattering_index_of_a_square_wave_and_a_ramp():
    sq = np.where(np.floor(t * 10) % 2 == 0, 1.0, -1.0)[:, None] * np.array([[1.0, 0.0, 0.0]])
    # 100 switches of height 2 over 10 s (the first interval starts at +1): 99 or 100 jumps
    assert M.chattering_index(t, sq) == pytest.approx(2.0 * 99 / 10.0, rel=0.02)
    ramp = np.column_stack([0.5 * t, 0 * t, 0 * t])
    assert M.chattering_index(t, ramp) == pytest.approx(0.5)  # total variation of a monotone signal


def test_estimation_error():
    d = np.column_stack([np.sin(t), 0 * t, 0 * t])
    assert M.estimation_error_rms(t, d, d + 0.01) == pytest.approx(0.01 * np.sqrt(3))
    assert np.isnan(M.estimation_error_rms(t, d, np.full_like(d, np.nan)))


def test_exponential_rate():
    assert M.exponential_rate(t, 0.6 * np.exp(-3.0 * t), (0.0, 5.0)) == pytest.approx(3.0, rel=1e-6)


def _result(t, angle_deg):
    """A SimulationResult whose log has the error angle ``angle_deg`` (zero torque, no estimate)."""
    from so3control.loop.results import SimulationResult
    from so3control.loop.simulator import COLUMNS

    data = np.zeros((len(t), len(COLUMNS)))
    data[:, 0] = t
    data[:, COLUMNS.index("psi")] = 1.0 - np.cos(np.radians(angle_deg))
    for c in ("dtau", "dhat"):
        for a in "xyz":
            data[:, COLUMNS.index(f"{c}_{a}")] = np.nan
    return SimulationResult(COLUMNS, data)


def test_summarize_settling_is_measured_before_the_onset():
    # settles by ln(50)/2 = 1.96 s; a disturbance at 5 s throws it out of the band and it recovers
    a = 40.0 * np.exp(-2.0 * t) + np.where(t >= 5.0, 3.0 * (t - 5.0) * np.exp(-(t - 5.0)), 0.0)
    s = M.summarize(_result(t, a), disturbance_onset=5.0)
    assert s["settling_time"] == pytest.approx(np.log(50) / 2, abs=2e-3)
    assert s["recovery_time"] > 1.0 and s["peak_error_after_onset_deg"] == pytest.approx(3 / np.e, rel=1e-3)


def test_summarize_run_shorter_than_the_onset_has_nan_after_it():
    short = t[t <= 1.0]  # 1 s of a 40° error decaying at 2/s: not yet inside the 0.8° band
    s = M.summarize(_result(short, 40.0 * np.exp(-2.0 * short)), disturbance_onset=10.0)
    assert np.isnan(s["settling_time"])  # not settled: not the run's length
    for k in ("peak_error_after_onset_deg", "rms_error_after_onset_deg", "recovery_time"):
        assert np.isnan(s[k]), k  # no sample after the onset: not 0.0
    settled = M.summarize(_result(t[t <= 3.0], 40.0 * np.exp(-2.0 * t[t <= 3.0])), disturbance_onset=10.0)
    assert settled["settling_time"] == pytest.approx(np.log(50) / 2, abs=2e-3)


def test_summarize_with_a_disturbance_from_the_start_settles_over_the_whole_run():
    a = 40.0 * np.exp(-2.0 * t) + 0.1  # a constant offset of 0.1° under the disturbance
    s = M.summarize(_result(t, a), disturbance_onset=0.0)
    assert s["settling_time"] == pytest.approx(np.log(40 / 0.7) / 2, abs=2e-3)
    assert np.isnan(M.summarize(_result(t, 0 * t + 5.0), disturbance_onset=0.0)["settling_time"])


def test_summary_of_a_run_shorter_than_the_onset(quiet):
    from so3control.loop import scenario as sc

    s = sc.load("paper").with_overrides({"controller.preset": "levant", "simulation.duration": 0.3,
                                         "simulation.dt": 1e-3})
    m = s.run().summary()
    assert np.isnan(m["settling_time"]) and np.isnan(m["peak_error_after_onset_deg"])


def test_one_registry_names_every_metric_every_command_reports():
    """Each metric is defined once (``metrics.REGISTRY``) and every command's columns come from it."""
    from so3control.apps import compare
    from so3control.apps.html import report as html_report
    from so3control.apps.sweep import report as sweep_report
    from so3control.apps.tune import objective
    from so3control.loop import simulator

    assert len({m.name for m in M._METRICS}) == len(M._METRICS)
    assert simulator.METRIC_NAMES == M.names(M.LOOP, M.RUN, M.PROOF)
    used = ([c for c, _, _ in compare.METRICS] + [c for c, _, _ in sweep_report.METRICS] + list(objective.ALL_METRICS)
            + [c for c, _ in html_report.RUN_METRICS if c != "status"])
    try:
        from so3control.apps import flight

        used += [c for c, _, _ in flight.METRICS] + ["disturbance_rms"]
    except ImportError:
        pass
    assert set(used) <= set(M.REGISTRY)
    assert all(M.REGISTRY[c].unit for c in used)


def test_the_run_metrics_derived_in_the_loop_equal_the_logs_own_at_every_step():
    """chattering_index and max_dtau_dt come from the loop's accumulators; computed again here from a
    log of every step, they agree; and a discontinuous law's max |Δτ|/Δt grows as 1/dt."""
    from so3control import simulate
    from so3control.components.controllers import make_controller
    from so3control.components.disturbances import Constant
    from so3control.components.references import ConstantAttitude

    J = np.diag([0.1, 0.1, 0.15])
    R0 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    runs = {}
    for dt in (1e-3, 5e-4):
        ctrl = make_controller("sliding_mode", J, "sign")
        res = simulate(ctrl, ConstantAttitude(np.eye(3)), J=J, R0=R0, duration=1.0, dt=dt, log_interval=dt,
                       disturbance=Constant([0.05, 0.0, 0.0], onset=0.3))
        lm = res.loop_metrics
        tau = res.tau[:-1]  # the last row is the end state: its torque is never applied
        steps = np.abs(np.diff(tau, axis=0))
        assert lm["chattering_index"] == pytest.approx(np.sum(np.linalg.norm(np.diff(tau, axis=0), axis=1)) / 1.0,
                                                       rel=1e-9)
        assert lm["max_dtau_dt"] == pytest.approx(steps.max() / dt, rel=1e-9)
        runs[dt] = lm["max_dtau_dt"]
    assert runs[5e-4] / runs[1e-3] == pytest.approx(2.0, rel=0.05)
