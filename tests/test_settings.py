"""Simulation settings checked in one place, and the run budget refused before any work."""

import pytest

from so3control.exceptions import InputError
from so3control.loop.settings import DEFAULT_MAX_STEPS, Settings, check_budget


def test_valid_settings_give_the_step_counts():
    s = Settings.check(1e-4, 2.0, "rk4", "sampled", 500, 1e-3)
    assert (s.n_steps, s.log_every, s.sample_every, s.log_rows, s.control_samples) == (20000, 10, 20, 2001, 1001)
    assert s.control_period == pytest.approx(2e-3)
    assert Settings.check(1e-3, 1.0).as_dict() == dict(dt=1e-3, duration=1.0, method="rk4", control="continuous",
                                                      control_rate=None, log_interval=1e-3)


@pytest.mark.parametrize("args, words", [
    ((1e-4, 1.0, "rk5"), ["method", "rk4, euler"]),
    ((1e-4, 1.0, "rk4", "sample"), ["control", "continuous, sampled"]),
    ((1e-4, 1.0, "rk4", "sampled"), ["control_rate", "required"]),
    ((1e-3, 1.0, "rk4", "sampled", 300), ["control period", "whole number"]),
    ((1e-3, 1.0, "rk4", "continuous", -5), ["control_rate", "positive"]),
    ((1e-3, 1.0, "rk4", "continuous", None, 1.5e-3), ["log_interval", "multiple of dt"]),
    ((True, 1.0), ["dt", "not numbers"]),
    (("1e-3", 1.0), ["dt", "without quotes"]),
    ((1e-3, 0.0), ["duration", "positive"]),
])
def test_bad_settings_name_the_argument(args, words):
    with pytest.raises(InputError) as e:
        Settings.check(*args)
    for w in words:
        assert w in str(e.value)


def test_names_map_the_arguments_to_the_users_fields():
    with pytest.raises(InputError, match="simulation.integrator"):
        Settings.check(1e-3, 1.0, "rk5", names={"method": "simulation.integrator"})


def test_budget_refuses_too_many_steps_and_says_how_to_raise_it(monkeypatch):
    monkeypatch.delenv("SO3CONTROL_MAX_STEPS", raising=False)
    assert check_budget(DEFAULT_MAX_STEPS, 1000) > 0
    with pytest.raises(InputError, match="SO3CONTROL_MAX_STEPS"):
        check_budget(DEFAULT_MAX_STEPS + 1, 1000)
    monkeypatch.setenv("SO3CONTROL_MAX_STEPS", "1e9")
    check_budget(DEFAULT_MAX_STEPS + 1, 1000)
    with pytest.raises(InputError, match="integration steps"):
        check_budget(101, 10, max_steps=100)  # the argument wins over the environment
    monkeypatch.setenv("SO3CONTROL_MAX_STEPS", "many")
    with pytest.raises(InputError, match="SO3CONTROL_MAX_STEPS = 'many'"):
        check_budget(10, 10)


@pytest.mark.parametrize("sizes, what", [
    (dict(log_rows=10**9), "log_interval"),
    (dict(delay_periods=10**9), "sensors.delay_periods"),
    (dict(gust_samples=10**9), "cutoff_hz"),
    (dict(noise_samples=10**9), "control_rate_hz"),
])
def test_budget_refuses_too_much_memory_naming_the_largest_part(monkeypatch, sizes, what):
    monkeypatch.delenv("SO3CONTROL_MAX_MEMORY_GB", raising=False)
    kw = dict(log_rows=10, **{k: v for k, v in sizes.items() if k != "log_rows"})
    if "log_rows" in sizes:
        kw["log_rows"] = sizes["log_rows"]
    with pytest.raises(InputError) as e:
        check_budget(1000, **kw)
    assert what in str(e.value) and "SO3CONTROL_MAX_MEMORY_GB" in str(e.value)
    monkeypatch.setenv("SO3CONTROL_MAX_MEMORY_GB", "1000")
    assert check_budget(1000, **kw) > 1e10
    with pytest.raises(InputError, match="GB"):
        check_budget(1000, **kw, max_bytes=1e9)
