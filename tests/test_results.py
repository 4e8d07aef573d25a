"""The result as data: the whole state in the log, written by pyarrow, read back exactly; one status
vocabulary; the onset on the result; metrics computed once; the in-loop settling, recovery and RMS
in the cases that were wrong (disturbance from t = 0, a diverged run)."""

import math

import numpy as np
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest

from so3control import (
    Constant,
    ConstantAttitude,
    GeometricPD,
    GeometricPID,
    OpenLoop,
    QuadXMixer,
    Sinusoid,
    make_controller,
    simulate,
)
from so3control.geometry.so3 import R_from_quat_wxyz, exp, rotation_angle
from so3control.loop.metrics import log_metrics
from so3control.loop.results import STATUSES
from so3control.loop.simulator import COLUMNS, LOOP_METRICS, METRIC_NAMES

J = np.diag([0.1, 0.1, 0.15])
R0 = exp([0.6, -0.2, 0.4])


@pytest.fixture(scope="module")
def paper_run():
    return simulate(make_controller("continuous_smc", J), ConstantAttitude(np.eye(3)), Sinusoid(0.1, 0.5, onset=1.0),
                    J=J, R0=R0, dt=1e-3, duration=2.0, log_interval=1e-2)


def test_the_log_holds_the_state_and_the_reference(paper_run):
    r = paper_run
    assert r.columns == COLUMNS and r.data.shape == (201, len(COLUMNS))
    # the logged attitude is a unit quaternion, and the angle it gives is the one Ψ gives
    assert np.allclose(np.linalg.norm(r.quat_wxyz, axis=1), 1.0, atol=1e-12)
    angles = np.degrees([rotation_angle(R) for R in r.R_d.transpose(0, 2, 1) @ r.R])
    assert np.allclose(angles, r.error_angle_deg, atol=1e-5)
    assert np.allclose(R_from_quat_wxyz(r.quat_wxyz[-1]), r.final_R, atol=1e-12)
    assert np.allclose(r.Omega[-1], r.final_Omega, atol=1e-12)
    assert np.allclose(r.tau, r.tau_applied)  # ideal actuators
    assert r.status in STATUSES and r.status == "ok"
    assert r.disturbance_onset == 1.0


def test_rotor_speeds_are_logged_for_a_mixer_with_motor_lag():
    r = simulate(GeometricPD(J), ConstantAttitude(np.eye(3)), J=J, R0=R0, dt=1e-3, duration=0.5,
                 actuator=QuadXMixer())
    assert r.columns[-4:] == ("rotor_1", "rotor_2", "rotor_3", "rotor_4")
    w = r.data[:, -4:]
    assert np.all(w > 0) and np.all(np.isfinite(w))
    assert not np.allclose(r.tau, r.tau_applied)  # the lag: applied differs from commanded


def test_written_logs_read_back_exactly(paper_run, tmp_path):
    for fmt in ("csv", "parquet"):
        path = paper_run.write_log(tmp_path / f"log.{fmt}")
        table = pacsv.read_csv(path) if fmt == "csv" else pq.read_table(path)
        assert tuple(table.column_names) == COLUMNS
        back = np.column_stack([table.column(c).to_numpy() for c in COLUMNS])
        assert np.array_equal(back, paper_run.data, equal_nan=True)


def test_to_arrow_and_to_pandas(paper_run):
    t = paper_run.to_arrow()
    assert t.num_rows == 201 and t.column_names == list(COLUMNS)
    df = paper_run.to_pandas()
    assert df.index.name == "t" and np.array_equal(df["psi"].to_numpy(), paper_run.psi)


def test_plot_draws_into_given_axes_and_returns_them(paper_run):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    assert paper_run.plot(ax=ax) is ax and len(ax.lines) == 1
    assert paper_run.plot("tau", ax=ax) is ax and len(ax.lines) == 4
    plt.close(fig)


def test_metrics_are_computed_once(paper_run):
    s = paper_run.summary()
    assert list(paper_run.loop_metrics) == list(METRIC_NAMES)
    assert not set(log_metrics(paper_run)) & set(METRIC_NAMES)  # no key computed twice
    for k, v in paper_run.loop_metrics.items():
        assert s[k] == v or (math.isnan(s[k]) and math.isnan(v))
    assert s["status"] == "ok" and s["disturbance_onset"] == 1.0


def test_settling_with_a_disturbance_from_the_start():
    """A constant disturbance from t = 0, integrated away by the PID: settling is measured over the
    whole run (it was always NaN)."""
    r = simulate(GeometricPID(J), ConstantAttitude(np.eye(3)), Constant([0.05, -0.05, 0.02], onset=0.0), J=J, R0=R0,
                 dt=1e-3, duration=8.0)
    lm = r.loop_metrics
    assert lm["final_error_deg"] < lm["settling_threshold_deg"]
    assert 0.5 < lm["settling_time"] < 8.0
    assert math.isnan(lm["recovery_time"])  # no onset after the start to recover from


def test_a_diverged_run_reports_over_the_time_it_reached():
    r = simulate(OpenLoop(J, tau_x=200.0), ConstantAttitude(np.eye(3)), J=J, dt=1e-3, duration=20.0)
    assert r.status == "diverged" and r.loop_metrics["diverged_at"] < 10.0
    lm = r.loop_metrics
    assert math.isfinite(lm["rms_error_deg"]) and 0.0 < lm["rms_error_deg"] <= lm["max_error_deg"] + 1e-9
    assert math.isnan(lm["settling_time"])


def test_peak_after_onset_is_nan_without_a_step_after_it():
    r = simulate(GeometricPD(J), ConstantAttitude(np.eye(3)), Sinusoid(0.1, 0.5, onset=5.0), J=J, R0=R0, dt=1e-3,
                 duration=1.0)
    assert math.isnan(r.loop_metrics["peak_error_after_onset_deg"])
    assert math.isnan(r.loop_metrics["recovery_time"])
    assert set(LOOP_METRICS) <= set(r.loop_metrics)


def test_an_oversized_run_is_refused_before_any_work():
    from so3control.exceptions import InputError

    with pytest.raises(InputError, match="integration steps"):
        simulate(GeometricPD(J), ConstantAttitude(np.eye(3)), J=J, dt=1e-4, duration=1e9)
    with pytest.raises(InputError, match="GB"):
        simulate(GeometricPD(J), ConstantAttitude(np.eye(3)), J=J, dt=1e-3, duration=5e4, log_interval=1e-3)


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_the_log_written_beside_the_run_is_the_log_of_the_run(fmt, tmp_path, monkeypatch, quiet):
    """`simulate(..., log_sink=LogWriter(path))` hands the rows over chunk by chunk while the loop
    (which releases the GIL) goes on: the run is bit for bit the run in one chunk, the CSV byte for
    byte what write_log writes, the Parquet file the same table; an aborted one leaves no file."""
    from so3control.loop import scenario as sc
    from so3control.loop import simulator
    from so3control.loop.results import LogWriter

    scen = sc.load("sampled").with_overrides({"simulation.duration": 0.5})
    whole = scen.run()
    monkeypatch.setattr(simulator, "LOG_CHUNK_STEPS", 700)  # many chunks, rows cut mid-way
    path = tmp_path / f"log.{fmt}"
    sink = LogWriter(path, fmt)
    chunked = scen.run(log_sink=sink)
    sink.close()
    np.testing.assert_array_equal(chunked.data, whole.data)
    assert chunked.loop_metrics == pytest.approx(whole.loop_metrics, nan_ok=True, rel=0, abs=0)
    if fmt == "csv":
        whole.write_log(tmp_path / "ref.csv", "csv")
        assert path.read_bytes() == (tmp_path / "ref.csv").read_bytes()
    else:
        assert pq.read_table(path).equals(whole.to_arrow())
    failed = LogWriter(tmp_path / "gone.csv")
    failed(COLUMNS, whole.data[:3, : len(COLUMNS)])
    failed.abort()
    assert not list(tmp_path.glob("*gone*"))
