"""Every slot as open as the controllers: a user's disturbance, reference and actuator named in a
scenario file (`type = "file.py:Class"`), checked to subclass the slot's base, built from the
table's keys, compiled into the loop, and reachable by sweeps over their own keys."""

import os
import textwrap

import numpy as np
import pytest

from so3control.exceptions import InputError
from so3control.loop import scenario as sc

PARTS = '''
import math
import numpy as np
import so3control
from so3control.components.actuators import Actuator
from so3control.components.disturbances import Disturbance
from so3control.components.references import Reference


@so3control.jit
def wobble_law(t, R, Omega, p):
    if t < p[0]:
        return (0.0, 0.0, 0.0)
    v = p[1] * math.sin(2.0 * math.pi * p[2] * t)
    return (v, v, v)


class Wobble(Disturbance):
    """The paper's disturbance, written as a user would: amplitude [N·m] on every axis."""
    law = wobble_law

    def __init__(self, amplitude, frequency_hz, onset=0.0):
        self.amplitude, self.frequency, self.onset = float(amplitude), float(frequency_hz), float(onset)

    def params(self):
        return (self.onset, self.amplitude, self.frequency)


@so3control.jit
def weak_applied(tau_cmd, x, i, p):
    return (p * tau_cmd[0], p * tau_cmd[1], p * tau_cmd[2])


@so3control.jit
def no_rates(tau_cmd, x, dx, i, p):
    return


class Weak(Actuator):
    """Every rotor gives a fraction `efficiency` of the torque asked of it."""
    applied_law = weak_applied
    rates_law = no_rates

    def __init__(self, efficiency):
        self.efficiency = float(efficiency)

    def params(self):
        return self.efficiency


@so3control.jit
def spin_law(t, p):
    c, s = math.cos(p * t), math.sin(p * t)
    return (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0), (0.0, 0.0, p), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)


class Spin(Reference):
    """R_d turning about z at `rate` [rad/s]."""
    law = spin_law

    def __init__(self, rate):
        self.rate = float(rate)

    def params(self):
        return self.rate


class NotOne:
    def __init__(self, **kw):
        pass


from so3control.components.sensors import Sensors


class BiasedGyro(Sensors):
    """A gyro with a constant bias about x [rad/s] and a delay, drawn by the user's own noise table."""

    def __init__(self, bias_x, delay_periods=0):
        super().__init__(delay_periods=delay_periods)
        object.__setattr__(self, "bias_x", float(bias_x))

    @property
    def ideal(self):
        return self.bias_x == 0.0 and self.delay_periods == 0

    def noise_table(self, n_samples, T, seed):
        out = np.zeros((n_samples, 6))
        out[:, 3] = self.bias_x
        return out


class ForgetfulGyro(Sensors):
    """BiasedGyro without its `ideal`: the base's (no noise, bias or delay in its fields) must not
    hide this class's own table."""

    def __init__(self, bias_x):
        super().__init__()
        object.__setattr__(self, "bias_x", float(bias_x))

    def noise_table(self, n_samples, T, seed):
        out = np.zeros((n_samples, 6))
        out[:, 3] = self.bias_x
        return out


class BadTable(BiasedGyro):
    def noise_table(self, n_samples, T, seed):
        return np.zeros((n_samples, 5))
'''


@pytest.fixture(scope="module")
def parts(tmp_path_factory):
    """One file for the module: a user's module is imported once, by its name."""
    path = tmp_path_factory.mktemp("user") / "my_user_parts.py"
    path.write_text(PARTS)
    return str(path)


def paper(**over):
    return sc.load("paper").with_overrides({"controller.preset": "levant", **over})


def test_a_users_disturbance_from_a_file_is_the_builtin_one_it_mirrors(parts, quiet):
    mine = paper(disturbance=[{"type": f"{parts}:Wobble", "amplitude": 0.1, "frequency_hz": 0.5, "onset": 10.0}])
    a, b = mine.run(duration=12.0), paper().run(duration=12.0)
    assert a.success and b.success
    assert a.loop_metrics["peak_error_after_onset_deg"] == pytest.approx(b.loop_metrics["peak_error_after_onset_deg"],
                                                                         rel=1e-6)
    np.testing.assert_allclose(a.d, b.d, atol=1e-12)
    assert sc.loads(mine.to_toml()) == mine  # the spec round-trips with the user's keys


def test_a_users_actuator_and_reference_from_a_file(parts, quiet):
    s = paper(actuators={"type": f"{parts}:Weak", "efficiency": 0.8},
              reference={"type": f"{parts}:Spin", "rate": 0.5}, disturbance=[])
    r = s.run(duration=3.0)
    assert r.success
    np.testing.assert_allclose(r.tau_applied, 0.8 * r.tau, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(r.column("Omegad_z"), 0.5)
    assert r.loop_metrics["final_error_deg"] < 1.0  # the law tracks the turning R_d despite the weak rotors


@pytest.mark.parametrize("table, message", [
    ({"type": "{p}:Wobble", "amplitude": 0.1, "frequncy_hz": 0.5}, "did you mean 'frequency_hz'"),
    ({"type": "{p}:Wobble", "amplitude": 0.1}, "needs `frequency_hz`"),
    ({"type": "{p}:NotOne"}, "not a subclass of so3control.components.disturbances.Disturbance"),
    ({"type": "os:system", "command": "true"}, "not imported"),  # refused before import: no plugin names it
    ({"type": "{p}:Spin", "rate": 1.0}, "not a subclass of so3control.components.disturbances.Disturbance"),
    ({"type": "{p}:BiasedGyro", "bias_x": 0.1}, "not a subclass of so3control.components.disturbances.Disturbance"),
])
def test_bad_user_components_are_one_line_naming_the_field(parts, table, message, quiet):
    table = {k: v.format(p=parts) if isinstance(v, str) else v for k, v in table.items()}
    with pytest.raises(InputError, match=message) as e:
        paper(disturbance=[table])
    assert "disturbance[0]" in str(e.value) and "\n" not in str(e.value)


def test_a_sweep_draws_a_users_disturbance_key(parts, tmp_path, quiet):
    from so3control.apps import sweep as sw

    spec = sw.loads(textwrap.dedent(f"""
        scenario = "paper"
        trials = 4
        [scenario_overrides]
        "controller.preset" = "levant"
        "simulation.dt" = 1e-3
        "simulation.duration" = 3.0
        "disturbance" = [{{ type = "{parts}:Wobble", amplitude = 0.1, frequency_hz = 0.5, onset = 1.0 }}]
        [[param]]
        key = "disturbance.0.amplitude"
        dist = "uniform"
        low = 0.05
        high = 0.2
    """), source="mine")
    with open(os.devnull, "w") as null:
        s = sw.run(spec, tmp_path / "sw", workers=1, report=False, stream=null)
    assert s["n_trials"] == 4
    import pyarrow.parquet as pq

    t = pq.read_table(tmp_path / "sw" / "trials.parquet").to_pydict()
    assert all(0.05 <= a <= 0.2 for a in t["disturbance.0.amplitude"]) and len(set(t["disturbance.0.amplitude"])) == 4


SAMPLED = {"simulation.control": "sampled", "simulation.control_rate_hz": 500.0, "simulation.dt": 1e-4}


def test_a_users_sensor_model_from_a_file_is_the_builtin_bias_it_mirrors(parts, tmp_path, quiet):
    """`[sensors] type = "file.py:Class"`: a Sensors subclass with its own keys and noise table runs
    bit for bit as the built-in gyro bias it mirrors, and a sweep draws its key."""
    mine = paper(**SAMPLED, sensors={"type": f"{parts}:BiasedGyro", "bias_x": 0.02, "delay_periods": 1})
    theirs = paper(**SAMPLED, sensors={"gyro_bias": [0.02, 0.0, 0.0], "delay_periods": 1})
    a, b = mine.run(duration=2.0), theirs.run(duration=2.0)
    assert a.success and type(mine.sensors).__name__ == "BiasedGyro"
    np.testing.assert_array_equal(a.data, b.data)
    assert sc.loads(mine.to_toml()) == mine
    with pytest.raises(InputError, match=r"`sensors.bias` is not an argument of BiasedGyro; did you mean 'bias_x'"):
        paper(**SAMPLED, sensors={"type": f"{parts}:BiasedGyro", "bias": 0.02})
    with pytest.raises(InputError, match=r"BadTable.noise_table\(\d+, T, seed\) must return finite values of shape"):
        paper(**SAMPLED, sensors={"type": f"{parts}:BadTable", "bias_x": 0.02}).run(duration=0.1)
    with pytest.raises(InputError, match="need `simulation.control = 'sampled'`"):
        paper(sensors={"type": f"{parts}:BiasedGyro", "bias_x": 0.02})
    from so3control.apps import sweep as sw

    spec = sw.from_dict({"scenario": "paper", "trials": 3, "scenario_overrides": {
        "controller.preset": "levant", **SAMPLED, "simulation.duration": 1.0,
        "sensors": {"type": f"{parts}:BiasedGyro", "bias_x": 0.02}},
        "param": [{"key": "sensors.bias_x", "dist": "uniform", "low": 0.01, "high": 0.03}]}, source="mine")
    with open(os.devnull, "w") as null:
        sw.run(spec, tmp_path / "sw", workers=1, report=False, stream=null)
    import pyarrow.parquet as pq

    t = pq.read_table(tmp_path / "sw" / "trials.parquet").to_pydict()
    assert all(0.01 <= v <= 0.03 for v in t["sensors.bias_x"]) and len(set(t["sensors.bias_x"])) == 3


METRICS_FILE = '''
import so3control
from so3control.loop.metrics import LoopMetric


@so3control.jit
def peak_applied_law(t, h, R, Omega, R_d, tau, tau_applied, d, m, p):
    for i in range(3):
        m[i] = max(m[i], abs(tau_applied[i]))


class PeakApplied(LoopMetric):
    """The largest |tau_applied_i| [N·m] per axis, every step."""
    law = peak_applied_law

    def names(self):
        return ("peak_applied_x", "peak_applied_y", "peak_applied_z")

    def units(self):
        return ("N·m",) * 3


class Clash(PeakApplied):
    def names(self):
        return ("effort", "b", "c")
'''


@pytest.fixture(scope="module")
def metric_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("metric") / "my_metrics.py"
    path.write_text(METRICS_FILE)
    return str(path)


def test_in_loop_metrics_of_a_file_and_built_in_equal_the_log_of_every_step(metric_file, quiet):
    """`[[metric]]`: a user's LoopMetric from a file and the built-in time_above run every step in the
    compiled loop; against a log of every step (its last row is the end state, never stepped from)
    they are exact."""
    s = paper(**{"simulation.duration": 2.0, "simulation.dt": 1e-3, "actuators.type": "saturation",
                 "actuators.tau_max": 0.4},
              metric=[{"type": f"{metric_file}:PeakApplied"}, {"type": "time_above", "threshold_deg": 7.3}])
    assert s.metric_names == ("peak_applied_x", "peak_applied_y", "peak_applied_z", "time_above_7.3_deg")
    r = s.run(log_interval=1e-3)
    lm = r.loop_metrics
    np.testing.assert_array_equal([lm["peak_applied_x"], lm["peak_applied_y"], lm["peak_applied_z"]],
                                  np.abs(r.tau_applied[:-1]).max(axis=0))
    assert lm["peak_applied_x"] <= 0.4 and max(lm["peak_applied_x"], lm["peak_applied_y"]) == 0.4  # it saturates
    above = np.count_nonzero(r.error_angle_deg[:-1] > 7.3) * 1e-3
    assert lm["time_above_7.3_deg"] == pytest.approx(above, abs=1.5e-3) and above > 0.1
    assert sc.loads(s.to_toml()) == s
    with pytest.raises(InputError, match="the metric name 'effort' is taken"):
        paper(metric=[{"type": f"{metric_file}:Clash"}])
    with pytest.raises(InputError, match="not a subclass of so3control.loop.metrics.LoopMetric"):
        paper(metric=[{"type": f"{metric_file}:peak_applied_law"}])
    with pytest.raises(InputError, match=r"metric\[0\].threshold_deg` \[deg\] is required"):
        paper(metric=[{"type": "time_above"}])


def test_a_sweep_a_tuning_and_a_comparison_report_a_scenarios_own_metric(metric_file, tmp_path, quiet):
    from so3control.apps import compare, tune
    from so3control.apps import sweep as sw

    base = {"controller.preset": "levant", "simulation.dt": 1e-3, "simulation.duration": 1.0,
            "metric": [{"type": "time_above", "threshold_deg": 5.0}]}
    spec = sw.from_dict({"scenario": "paper", "trials": 2, "scenario_overrides": base}, source="own")
    with open(os.devnull, "w") as null:
        sw.run(spec, tmp_path / "sw", workers=1, report=False, stream=null)
    import pyarrow.parquet as pq

    t = pq.read_table(tmp_path / "sw" / "trials.parquet").to_pydict()
    assert all(v > 0.2 for v in t["time_above_5_deg"])
    scen = sc.load("paper").with_overrides(base)
    (tmp_path / "own.toml").write_text(scen.to_toml())
    tu = tune.from_dict({"scenario": str(tmp_path / "own.toml"), "samples": 1, "validation": {"samples": 0},
                         "controller": {"type": "continuous_smc", "preset": "levant"},
                         "gain": [{"name": "k1", "low": 0.5, "high": 4.0}],
                         "objective": [{"metric": "time_above_5_deg", "statistic": "mean"}],
                         "search": {"trials": 2, "batch": 2}}, source="own")
    assert tu.objectives[0].metric == "time_above_5_deg"
    with pytest.raises(InputError, match="is not a metric"):
        tune.from_dict({"scenario": "paper", "controller": {"type": "continuous_smc"},
                        "gain": [{"name": "k1", "low": 0.5, "high": 4.0}],
                        "objective": [{"metric": "time_above_5_deg"}]}, source="no")
    suite = compare.suite_from_dict({"name": "own", "controller": [{"type": "geometric_pd", "label": "pd"}],
                                     "scenario": [{"name": str(tmp_path / "own.toml"), "label": "own"}]},
                                    tmp_path, "own")
    rows = compare.run_suite(suite, tmp_path / "cmp", progress=False, workers=1)
    assert rows[0]["time_above_5_deg"] > 0.2
    header = (tmp_path / "cmp" / "results.csv").read_text().splitlines()[0]
    assert header.endswith(",time_above_5_deg")


def test_a_sensor_model_that_does_not_say_ideal_still_runs_and_metrics_name_it(parts, tmp_path, quiet):
    """A subclass that overrides `noise_table` and not `ideal` was silently the ideal sensor (the
    base's `ideal` read the base's zero fields): its table now applies, as the built-in bias it
    mirrors, and metrics.json names every component that ran."""
    mine = paper(**SAMPLED, sensors={"type": f"{parts}:ForgetfulGyro", "bias_x": 0.02})
    theirs = paper(**SAMPLED, sensors={"gyro_bias": [0.02, 0.0, 0.0]})
    ideal = paper(**SAMPLED)
    a, b, c = mine.run(duration=1.0), theirs.run(duration=1.0), ideal.run(duration=1.0)
    np.testing.assert_array_equal(a.data, b.data)
    assert not np.array_equal(a.data, c.data)
    a.write_metrics(tmp_path / "metrics.json")
    import json

    ran = json.loads((tmp_path / "metrics.json").read_text())["components"]
    assert ran["sensors"] == f"{parts}:ForgetfulGyro"
    assert c.info["components"]["sensors"] == "Sensors (ideal)"
    assert ran["controller"] == "continuous_smc (preset levant)" and ran["disturbance"] == ["Sinusoid"]
    assert ran["integrator"] == "rk4" and ran["actuator"] == "IdealActuator"
