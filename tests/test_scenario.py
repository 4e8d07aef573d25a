"""A scenario is one immutable value: its spec (TOML-shaped) is the source of truth, the run's
objects are derived from it, and it round-trips through TOML."""

import pickle
import tomllib

import numpy as np
import pytest

from so3control.exceptions import InputError
from so3control.loop import scenario as sc
from so3control.loop.scenario import Scenario

PY = {
    "plant": {"J": np.array([0.1, 0.1, 0.15])},  # numpy arrays and tuples, as a Python user writes them
    "initial": {"euler_zyx_deg": (30.0, -10.0, 5.0), "Omega": np.zeros(3)},
    "reference": {"type": "constant", "quat_wxyz": [1.0, 0.0, 0.0, 0.0]},
    "disturbance": {"type": "constant", "value": np.array([0.01, 0.0, -0.01]), "onset": np.float64(0.5)},
    "controller": {"type": "geometric_pd", "gains": {"k_R": 2.0}},
    "simulation": {"dt": 1e-3, "duration": 1.0, "control": "sampled", "control_rate_hz": np.int64(250)},
}


def test_builtin_scenarios_round_trip_through_toml(quiet):
    for name in sc.builtin_names():
        s = sc.load(name)
        text = s.to_toml()
        assert sc.loads(text) == s, name
        assert tomllib.loads(text) == s.to_dict()


def test_a_scenario_built_in_python_round_trips_and_derives_its_objects():
    s = Scenario.from_dict(PY, source="mine")
    assert s.name == "mine"
    again = sc.loads(s.to_toml())
    assert again == s and hash(again) == hash(s)
    assert s.control == "sampled" and s.control_rate == 250.0 and s.dt == 1e-3
    assert s.controller.name == "geometric_pd" and s.controller.gains.k_R == 2.0
    assert s.disturbance_onset == 0.5 and len(s.disturbance) == 1
    np.testing.assert_allclose(s.J, np.diag([0.1, 0.1, 0.15]))
    d = s.to_dict()
    assert d["disturbance"] == [{"type": "constant", "value": [0.01, 0.0, -0.01], "onset": 0.5}]
    assert isinstance(d["simulation"]["control_rate_hz"], int)


def test_overrides_change_the_spec_and_the_objects_and_round_trip():
    s = Scenario.from_dict(PY)
    o = s.with_overrides({"simulation.duration": 2.0, "controller.gains.k_R": 3.0, "disturbance.0.onset": 0.0,
                          "simulation.control": "continuous", "simulation.control_rate_hz": None})
    assert (o.duration, o.controller.gains.k_R, o.disturbance_onset, o.control_rate) == (2.0, 3.0, 0.0, None)
    assert "control_rate_hz" not in o.to_dict()["simulation"]  # None removes the key
    assert sc.loads(o.to_toml()) == o
    assert s.duration == 1.0 and s.controller.gains.k_R == 2.0  # the original is unchanged
    assert o != s


def test_overrides_are_validated():
    s = Scenario.from_dict(PY)
    with pytest.raises(InputError, match="simulation.dt"):
        s.with_overrides({"simulation.dt": -1.0})
    with pytest.raises(InputError, match="disturbance.3"):
        s.with_overrides({"disturbance.3.onset": 1.0})
    with pytest.raises(InputError, match="controller.gains.k_R"):
        s.with_overrides({"controller.gains.k_R": "2"})


def test_a_scenario_cannot_be_changed_in_place():
    s = Scenario.from_dict(PY)
    with pytest.raises(AttributeError):
        s.dt = 1.0
    s.raw["simulation"]["dt"] = 5.0  # a copy
    s.to_dict()["plant"]["J"][0] = 9.0
    s.J[0, 0] = 9.0
    assert s.dt == 1e-3 and s.J[0, 0] == 0.1 and s.to_dict()["plant"]["J"] == [0.1, 0.1, 0.15]


def test_a_scenario_pickles_for_worker_processes(quiet):
    s = sc.load("gusts_noise")
    again = pickle.loads(pickle.dumps(s))
    assert again == s and again.sensors.delay_periods == 1 and again.controller.preset == "levant"


def test_run_checks_overridden_settings_before_running():
    s = Scenario.from_dict(PY)
    with pytest.raises(InputError, match="whole number"):
        s.run(dt=3e-4)  # the 1/250 s control period is not a whole number of 3e-4 s steps
    with pytest.raises(InputError, match="SO3CONTROL_MAX_STEPS"):
        s.run(dt=1e-9, duration=1000.0)


def test_the_default_log_interval_fits_any_dt():
    base = {"plant": {"J": [0.1, 0.1, 0.15]}, "controller": {"type": "geometric_pd"}}
    for dt, log in ((1e-4, 1e-3), (3e-4, 1.2e-3), (2e-3, 2e-3)):
        s = Scenario.from_dict({**base, "simulation": {"dt": dt, "duration": 1.0}})
        assert s.log_interval == pytest.approx(log) and s.settings.log_every == round(log / dt)
    with pytest.raises(InputError, match="simulation.log_interval"):  # one the user gives is checked
        Scenario.from_dict({**base, "simulation": {"dt": 2e-3, "duration": 1.0, "log_interval": 1e-3}})


@pytest.mark.parametrize("changes", [
    {"controller.gains.k_o": 5.0},
    {"plant.J": [0.2, 0.2, 0.3]},
    {"simulation.dt": 2e-4, "simulation.control": "sampled", "simulation.control_rate_hz": 500.0},
    {"initial.R": None, "initial.quat_wxyz": [0.9, 0.1, 0.3, 0.2]},
    {"disturbance.0.onset": 0.05},
    {"disturbance": None},
    {"actuators.type": "saturation", "actuators.tau_max": 0.3},
    {"reference.R": None, "reference.euler_zyx_deg": [10.0, 20.0, 30.0]},
    {"controller.type": "geometric_pd", "controller.preset": None, "controller.gains": None},
])
def test_an_override_rebuilds_what_it_touches_and_equals_a_fresh_build(quiet, changes):
    """``with_overrides`` checks and rebuilds only the sections a change touches; the scenario it
    gives runs bit for bit as the same spec read afresh (every part that depends on a changed section
    is rebuilt: the controller follows the plant's J and the simulation's control rate)."""
    base = sc.load("paper").with_overrides({"simulation.duration": 0.2})
    changed = base.with_overrides(changes)
    fresh = sc.Scenario(changed.to_dict())
    assert changed == fresh
    a, b = changed.run(log_interval=changed.dt * 10), fresh.run(log_interval=fresh.dt * 10)
    np.testing.assert_array_equal(a.data, b.data)
    assert a.loop_metrics.keys() == b.loop_metrics.keys()
    np.testing.assert_array_equal(np.array(list(a.loop_metrics.values())), np.array(list(b.loop_metrics.values())))
    assert base == sc.load("paper").with_overrides({"simulation.duration": 0.2})  # the base is untouched
