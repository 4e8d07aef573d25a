"""What a sampled controller measures: attitude and gyro noise, gyro bias, measurement delay.

At control sample k the controller reads, instead of the true (R, Omega),

    R_meas     = R exp(hat n_R),           n_R ~ N(0, attitude_noise_std² I)      [rad]
    Omega_meas = Omega + b_k + n_g,        n_g ~ N(0, gyro_noise_std² I)          [rad/s]
    b_k+1      = b_k + gyro_bias_walk·√T·N(0, I),   b_0 = gyro_bias               [rad/s]

taken ``delay_periods`` control periods earlier (whole periods; the first samples of a run see the
initial state). The noise is drawn before the run from ``numpy.random.default_rng(seed)``, so a
run is reproducible from its seed whatever the compiled or uncompiled path. Noise and delay need
``control = "sampled"``: white noise in the integrator's stages would not be a sensor.

A sensor model of your own is a subclass of ``Sensors`` named in a scenario's ``[sensors]`` table
(``type = "my_sensors.py:MyGyro"``, its other keys its constructor's arguments; ``seed`` stays the
scenario's): it overrides ``noise_table`` (and ``ideal`` where it differs), and its table is drawn
once before the run, so the compiled loop reads it as it reads the built-in one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from so3control.exceptions import InputError
from so3control.validate import finite_array


@dataclass(frozen=True)
class Sensors:
    """The built-in sensor model (module docstring): ``gyro_noise_std`` [rad/s] per sample,
    ``gyro_bias`` [rad/s] (a number or 3), ``gyro_bias_walk`` [rad/s/√s], ``attitude_noise_std``
    [rad], ``delay_periods`` (whole control periods). A model of your own subclasses it and
    overrides ``noise_table`` (and ``ideal`` where it differs)."""

    SLOT = "sensors"  # a plugin's entry-point group: so3control.sensors
    gyro_noise_std: float = 0.0  # [rad/s] per sample
    gyro_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [rad/s]
    gyro_bias_walk: float = 0.0  # [rad/s/√s]
    attitude_noise_std: float = 0.0  # [rad]
    delay_periods: int = 0

    def __post_init__(self):
        for name in ("gyro_noise_std", "gyro_bias_walk", "attitude_noise_std"):
            v = float(finite_array(f"sensors.{name}", getattr(self, name), ()))
            if v < 0:
                raise InputError(f"`sensors.{name}` must be ≥ 0, got {v:g}")
            object.__setattr__(self, name, v)
        b = finite_array("sensors.gyro_bias", self.gyro_bias)
        object.__setattr__(self, "gyro_bias", np.full(3, float(b)) if b.shape == () else b)
        if self.gyro_bias.shape != (3,):
            raise InputError("`sensors.gyro_bias` must be a number or 3 numbers [rad/s]")
        d = self.delay_periods
        if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 0:
            raise InputError(f"`sensors.delay_periods` must be a whole number ≥ 0 of control periods, got {d!r}")

    @property
    def ideal(self) -> bool:
        """True when the controller reads the true state: no noise, bias or delay, and the
        ``noise_table`` this class draws is the base's (a subclass that overrides ``noise_table``
        and not ``ideal`` is not ideal: its table is drawn and applied)."""
        if type(self).noise_table is not Sensors.noise_table:
            return False
        return (self.gyro_noise_std == 0 and self.gyro_bias_walk == 0 and self.attitude_noise_std == 0
                and not np.any(self.gyro_bias) and self.delay_periods == 0)

    def noise_table(self, n_samples: int, T: float, seed) -> np.ndarray:
        """(n_samples, 6): at each control sample k (period T [s]), the attitude noise as a rotation
        vector [rad] (R_meas = R exp(hat n_R)) and the gyro error (bias + noise) [rad/s], drawn from
        ``seed``."""
        rng = np.random.default_rng(seed)
        out = np.zeros((n_samples, 6))
        if self.attitude_noise_std > 0:
            out[:, :3] = rng.normal(scale=self.attitude_noise_std, size=(n_samples, 3))
        bias = np.tile(self.gyro_bias, (n_samples, 1))
        if self.gyro_bias_walk > 0:
            steps = rng.normal(scale=self.gyro_bias_walk * np.sqrt(T), size=(n_samples, 3))
            bias += np.vstack([np.zeros(3), np.cumsum(steps[:-1], axis=0)])
        out[:, 3:] = bias
        if self.gyro_noise_std > 0:
            out[:, 3:] += rng.normal(scale=self.gyro_noise_std, size=(n_samples, 3))
        return out
