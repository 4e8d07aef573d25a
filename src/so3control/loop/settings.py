"""Simulation settings, validated in one place, and the run budget checked before any work.

``Settings.check(dt, duration, method, control, control_rate, log_interval)`` applies the
simulator's rules and returns a frozen ``Settings`` with the step counts the loop uses:

    dt [s] > 0, duration [s] > 0        n_steps = max(1, round(duration / dt))
    method        "rk4" | "euler" | "heun", or a user's "file.py:Class" (``integrators``)
    control       "continuous" | "sampled"; sampled needs control_rate [Hz] > 0, and the control
                  period 1/control_rate must be a whole number of dt (sample_every steps)
    log_interval  [s] > 0, a whole number of dt (log_every steps), at most the run (default: the
                  shortest whole number of dt ≥ 1 ms)

``check_budget(n_steps, log_rows, delay_periods, gust_samples, noise_samples)`` refuses a run whose
integration steps or memory exceed a limit, before anything is allocated. The limits default to
``DEFAULT_MAX_STEPS`` steps and ``DEFAULT_MAX_MEMORY_GB`` GB; a user raises them with the
environment variables ``SO3CONTROL_MAX_STEPS`` and ``SO3CONTROL_MAX_MEMORY_GB`` or the arguments
``max_steps`` and ``max_bytes`` (the arguments win).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass

from so3control.exceptions import InputError
from so3control.validate import positive

METHODS = ("rk4", "euler", "heun")  # the built-ins (``integrators``); or a user's 'file.py:Class'
CONTROL_MODES = ("continuous", "sampled")

DEFAULT_MAX_STEPS = 100_000_000  # about 4 min of the compiled RK4 loop on the paper scenario
DEFAULT_MAX_MEMORY_GB = 4.0
MAX_STEPS_ENV = "SO3CONTROL_MAX_STEPS"
MAX_MEMORY_ENV = "SO3CONTROL_MAX_MEMORY_GB"

# bytes per item of what a run allocates before it starts (simulator.simulate)
LOG_COLUMNS = 47  # the log's columns by default: len(simulator.COLUMNS) + 4 rotor speeds (float64 each)
DELAY_PERIOD_BYTES = 12 * 8  # one delayed measurement (R, Omega)
GUST_SAMPLE_BYTES = 3 * 3 * 8  # a gust sample (3 axes), drawn, filtered and concatenated: 3 copies
NOISE_SAMPLE_BYTES = 4 * 6 * 8  # a control sample's sensor noise (6 values), ~4 temporaries
DEFAULT_LOG_INTERVAL = 1e-3  # [s]
MAX_STEP_RATIO = 1e15  # an interval over dt above this is no run (the budget's limit is far below)


def _whole_steps(name: str, interval: float, dt: float) -> int:
    """``interval`` as a whole number of steps of ``dt`` (the simulator's rule), or an InputError."""
    n = interval / dt
    if not math.isfinite(n) or n > MAX_STEP_RATIO:
        raise InputError(f"`{name}` = {interval:g} s is {n:.3g} steps of dt = {dt:g} s, beyond any run; "
                         "give a shorter interval or a larger dt")
    k = int(round(n))
    if k < 1 or abs(n - k) > 1e-9 * max(1.0, n):
        raise InputError(f"`{name}` = {interval:g} s is not a whole number of steps of dt = {dt:g} s "
                         f"({n:.6g} steps); choose a multiple of dt")
    return k


@dataclass(frozen=True)
class Settings:
    """Validated fixed-step settings of one run (build with ``Settings.check``).

    dt [s], duration [s] (as asked; the run lasts ``n_steps * dt``), method (integrator),
    control (mode), control_rate [Hz] (None unless sampled), log_interval [s]."""

    dt: float = 1e-4
    duration: float = 20.0
    method: str = "rk4"
    control: str = "continuous"
    control_rate: float | None = None
    log_interval: float = 1e-3

    @classmethod
    def check(cls, dt=1e-4, duration=20.0, method="rk4", control="continuous", control_rate=None,
              log_interval=None, *, names: Mapping[str, str] | None = None) -> Settings:
        """Validated settings, or an InputError naming the field and the fix.

        ``names`` maps an argument name to the name the user wrote (e.g. ``{"dt": "simulation.dt"}``)
        so that the message names the user's field. ``log_interval`` None: the shortest whole number
        of dt ≥ ``DEFAULT_LOG_INTERVAL``, at most the run."""
        n = {k: k for k in ("dt", "duration", "method", "control", "control_rate", "log_interval")}
        n.update(names or {})
        dt = positive(n["dt"], dt)
        duration = positive(n["duration"], duration)
        if duration < dt:
            raise InputError(f"`{n['duration']}` = {duration:g} s is shorter than one step (`{n['dt']}` = {dt:g} s); "
                             f"give a duration ≥ dt or a smaller dt")
        steps = duration / dt
        if not math.isfinite(steps) or steps > MAX_STEP_RATIO:
            raise InputError(f"`{n['duration']}` / `{n['dt']}` = {steps:.3g} steps, beyond any run; "
                             "give a larger dt or a shorter duration")
        if abs(steps - round(steps)) > 1e-6 * steps:
            from so3control.exceptions import warn

            warn(f"`{n['duration']}` = {duration:g} s is not a whole number of steps of dt = {dt:g} s; "
                 f"the run lasts {round(steps)} steps = {round(steps) * dt:g} s")
        if not isinstance(method, str) or method not in METHODS:
            from so3control.components._component import is_user_type

            if not is_user_type(method):
                raise InputError(f"`{n['method']}` must be one of {', '.join(METHODS)} or your own 'file.py:Class' "
                                 f"(a subclass of so3control.components.integrators.Integrator), got {method!r}")
            from so3control.components.integrators import resolve

            resolve(method, n["method"])  # loadable, a subclass, its tableau sound: refused here, before any work
        if not isinstance(control, str) or control not in CONTROL_MODES:
            raise InputError(f"`{n['control']}` must be one of {', '.join(CONTROL_MODES)}, got {control!r}")
        if control_rate is not None:
            control_rate = positive(n["control_rate"], control_rate)
        if control == "sampled":
            if control_rate is None:
                raise InputError(f"`{n['control_rate']}` [Hz] is required when `{n['control']}` = 'sampled'")
            _whole_steps(f"control period (1/{n['control_rate']})", 1.0 / control_rate, dt)
        if log_interval is None:
            log_interval = dt * min(max(1, math.ceil(DEFAULT_LOG_INTERVAL / dt - 1e-9)), max(1, round(steps)))
        log_interval = positive(n["log_interval"], log_interval)
        _whole_steps(n["log_interval"], log_interval, dt)
        if log_interval > round(steps) * dt * (1 + 1e-9):
            raise InputError(f"`{n['log_interval']}` = {log_interval:g} s is longer than the run "
                             f"({round(steps) * dt:g} s): only t = 0 would be logged; give a log interval ≤ "
                             f"`{n['duration']}`")
        return cls(dt, duration, method, control, control_rate, log_interval)

    def as_dict(self) -> dict:
        """The settings as keyword arguments of ``simulator.simulate``."""
        return asdict(self)

    @property
    def sampled(self) -> bool:
        return self.control == "sampled"

    @property
    def n_steps(self) -> int:
        """Integration steps of the run."""
        return max(1, int(round(self.duration / self.dt)))

    @property
    def log_every(self) -> int:
        return _whole_steps("log_interval", self.log_interval, self.dt)

    @property
    def log_rows(self) -> int:
        """Rows of the log (the start, every ``log_every`` steps, and the end when on the grid)."""
        return self.n_steps // self.log_every + 1

    @property
    def sample_every(self) -> int:
        """Steps per control period (1 in continuous control)."""
        return _whole_steps("control period", 1.0 / self.control_rate, self.dt) if self.sampled else 1

    @property
    def control_period(self) -> float:
        """The control period actually used, a whole number of dt [s] (dt in continuous control)."""
        return self.sample_every * self.dt

    @property
    def control_samples(self) -> int:
        """Control samples of the run (the sensor noise table's rows)."""
        return self.n_steps // self.sample_every + 1


def _limit(value, env: str, default: float, scale: float, what: str) -> float:
    if value is not None:
        v = float(value)
        if not v > 0:
            raise InputError(f"`{what}` must be positive, got {value!r}")
        return v
    text = os.environ.get(env)
    if text is None or text.strip() == "":
        return default * scale
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (v > 0 and math.isfinite(v)):
        raise InputError(f"environment variable {env} = {text!r} must be a positive number; fix or unset it")
    return v * scale


def check_budget(n_steps, log_rows, delay_periods=0, gust_samples=0, noise_samples=0, *, max_steps=None,
                 max_bytes=None, log_columns=LOG_COLUMNS) -> int:
    """Refuse, before any work, a run whose steps or memory exceed the limit; else its memory [bytes].

    n_steps: integration steps; log_rows, log_columns: the log's size; delay_periods: ``sensors.delay_periods``;
    gust_samples: pre-drawn gust samples of all gust terms; noise_samples: control samples with
    sensor noise (0 with exact sensors). Limits: ``max_steps`` (default: ``SO3CONTROL_MAX_STEPS``,
    else ``DEFAULT_MAX_STEPS``) and ``max_bytes`` (default: ``SO3CONTROL_MAX_MEMORY_GB`` GB, else
    ``DEFAULT_MAX_MEMORY_GB`` GB)."""
    steps_limit = _limit(max_steps, MAX_STEPS_ENV, DEFAULT_MAX_STEPS, 1.0, "max_steps")
    bytes_limit = _limit(max_bytes, MAX_MEMORY_ENV, DEFAULT_MAX_MEMORY_GB, 1e9, "max_bytes")
    n_steps = int(n_steps)
    if n_steps > steps_limit:
        raise InputError(
            f"the run needs {n_steps:.3g} integration steps (duration / dt), more than the limit of "
            f"{steps_limit:.3g}; use a larger dt or a shorter duration, or raise the limit with "
            f"{MAX_STEPS_ENV}={_up(n_steps)}" + (" (in Python also max_steps=)" if max_steps is None else "")
        )
    parts = {
        "the log (`log_interval`)": int(log_rows) * int(log_columns) * 8,
        "the delay buffer (`sensors.delay_periods`)": (int(delay_periods) + 1) * DELAY_PERIOD_BYTES,
        "the gust samples (a gust's `cutoff_hz`)": int(gust_samples) * GUST_SAMPLE_BYTES,
        "the sensor noise (`control_rate_hz`)": int(noise_samples) * NOISE_SAMPLE_BYTES,
    }
    total = sum(parts.values())
    if total > bytes_limit:
        what, size = max(parts.items(), key=lambda kv: kv[1])
        raise InputError(
            f"the run needs about {total / 1e9:.3g} GB, mostly {what}: {size / 1e9:.3g} GB, more than the "
            f"limit of {bytes_limit / 1e9:.3g} GB; reduce it, or raise the limit with "
            f"{MAX_MEMORY_ENV}={_up(total / 1e9)}" + (" (in Python also max_bytes=)" if max_bytes is None else "")
        )
    return total


def _up(x: float) -> str:
    """A round number above x, for the message."""
    e = math.floor(math.log10(x)) if x > 0 else 0
    return f"{math.ceil(x / 10**e) * 10**e:g}" if e < 6 else f"{math.ceil(x / 10**e)}e{e}"
