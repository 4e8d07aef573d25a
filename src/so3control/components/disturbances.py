"""Disturbance torques d(t, state) [N·m], body frame: the d of the plant (1).

Built-in terms are packed into a table, one row a term, and summed by the compiled loop at every
integrator stage:

- ``Constant(value, onset)``: d = value for t ≥ onset.
- ``Sinusoid(amplitude, frequency, phase, onset)``: d_i = A_i sin(2π f_i t + φ_i) for t ≥ onset,
  with t the absolute time (so the paper's 0.1 sin(πt) from t = 10 s is frequency 0.5 Hz, onset 10).
- ``Ramp(slope, onset, duration)``: d = slope·min(t − onset, duration) for t ≥ onset.
- ``Impulse(impulse, onset, width)``: a rectangular pulse of area ``impulse`` [N·m·s] and length
  ``width`` [s] from the onset.
- ``Gust(std, cutoff, onset, seed)``: band-limited random torque, white noise through a first-order
  low-pass of corner ``cutoff`` [Hz] (an Ornstein-Uhlenbeck process, exact discretisation) with
  stationary standard deviation ``std`` [N·m] per axis, starting from 0 at the onset. It is drawn
  before the run from ``numpy.random.default_rng(seed)`` on a grid of 1/(20·cutoff) s (at most
  0.01 s) and interpolated linearly, so every integrator stage sees the same continuous signal.

A list or ``a + b`` of terms is their sum. Two kinds of user disturbance are accepted too:

- a compiled term: a ``Disturbance`` subclass with a compiled ``law(t, R, Omega, p) -> (3-tuple)``
  (use ``so3control.jit``; R a row-major 9-tuple, Omega a 3-tuple) and ``params()`` returning its
  parameters p. The simulator binds the law into the compiled loop and evaluates it at every
  integrator stage: full speed, full order.
- a Python callable ``d(t, R, Omega) -> (3,)``: the slow path. The simulator calls it once per
  integration step with copies of R (3, 3) and Omega (3,), and holds its value over the step's
  stages (zero-order hold), which lowers the integrator's order on that term to one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.signal

from so3control._jit import jit
from so3control.exceptions import InputError
from so3control.validate import finite_array

CONSTANT, SINUSOID, RAMP, IMPULSE, GUST = 0, 1, 2, 3, 4
ROW = 12  # kind, onset, 9 parameters, a flag (sinusoid: one frequency and phase on every axis)


@jit
def _row(table, i):
    """Row i of the table as a tuple (no array view per call)."""
    return (table[i, 0], table[i, 1], table[i, 2], table[i, 3], table[i, 4], table[i, 5], table[i, 6],
            table[i, 7], table[i, 8], table[i, 9], table[i, 10], table[i, 11])


@jit
def _gust_at(row, t, series):
    """Linear interpolation of a gust's pre-drawn samples; row = (.., spacing, offset, n)."""
    x = (t - row[1]) / row[5]
    i = int(x)
    n = int(row[7])
    if i >= n - 1:
        j = int(row[6]) + n - 1
        return (series[j, 0], series[j, 1], series[j, 2])
    a = x - i
    j = int(row[6]) + i
    return ((1 - a) * series[j, 0] + a * series[j + 1, 0], (1 - a) * series[j, 1] + a * series[j + 1, 1],
            (1 - a) * series[j, 2] + a * series[j + 1, 2])


@jit
def table_law(t, R, Omega, p):
    """Sum of the built-in terms packed by ``pack``, p = (table, series), at time t (R, Omega unused
    by the built-in terms); ``series`` holds the pre-drawn gust samples."""
    table, series = p
    dx = 0.0
    dy = 0.0
    dz = 0.0
    for i in range(table.shape[0]):
        row = _row(table, i)
        if t < row[1]:
            continue
        kind = int(row[0])
        if kind == CONSTANT:
            dx += row[2]
            dy += row[3]
            dz += row[4]
        elif kind == SINUSOID:
            w = 2.0 * math.pi * t
            sx = math.sin(w * row[5] + row[8])
            if row[11] > 0.0:
                sy = sz = sx  # one frequency and phase on every axis (the paper's): one sine
            else:
                sy = math.sin(w * row[6] + row[9])
                sz = math.sin(w * row[7] + row[10])
            dx += row[2] * sx
            dy += row[3] * sy
            dz += row[4] * sz
        elif kind == RAMP:
            s = min(t - row[1], row[5])
            dx += row[2] * s
            dy += row[3] * s
            dz += row[4] * s
        elif kind == IMPULSE:
            if t < row[1] + row[5]:
                dx += row[2] / row[5]
                dy += row[3] / row[5]
                dz += row[4] / row[5]
        elif kind == GUST:
            g = _gust_at(row, t, series)
            dx += g[0]
            dy += g[1]
            dz += g[2]
    return (dx, dy, dz)


class Disturbance:
    """A disturbance torque term; ``a + b`` gives a ``Sum``. User terms subclass it with a compiled
    ``law(t, R, Omega, p)`` and ``params()`` (module docstring); ``onset`` [s] is when it starts
    (for the metrics before and after it; 0 unless the subclass says otherwise)."""

    SLOT = "disturbances"  # a plugin's entry-point group: so3control.disturbances

    law = None
    onset = 0.0

    def params(self):
        raise NotImplementedError

    def __add__(self, other):
        return Sum(as_terms(self) + as_terms(other))

    def __call__(self, t: float, R=None, Omega=None) -> np.ndarray:
        """d at time t [N·m], shape (3,), for the state R (3, 3), Omega (3,) (default: identity, rest)."""
        R = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0) if R is None else tuple(np.asarray(R, float).reshape(9))
        Omega = (0.0, 0.0, 0.0) if Omega is None else tuple(np.asarray(Omega, float).reshape(3))
        return np.array(type(self).law(float(t), R, Omega, self.params()))


class Term(Disturbance):
    """A built-in term: one row of the table that ``table_law`` sums. Each kind owns its table in a
    scenario file: ``TYPE`` (its ``type``), ``KEYS``, ``REQUIRED`` and ``from_table``."""

    law = table_law
    TYPE = ""
    KEYS: frozenset = frozenset()
    REQUIRED: tuple = ()  # the keys it cannot do without (a default of zero would be a silent no-op)

    @classmethod
    def from_table(cls, sec: dict, where: str):
        """The term of a ``[[disturbance]]`` table (its keys checked against ``KEYS`` by the caller)."""
        for req in cls.REQUIRED:
            if req not in sec:
                raise InputError(f"`{where}.{req}` is required with type = {cls.TYPE!r}: {HINTS[req]}")
        for key in ("frequency_hz", "cutoff_hz"):
            if key in sec:
                f = finite_array(f"{where}.{key}", sec[key])
                if np.any(f <= 0):
                    raise InputError(f"`{where}.{key}` must be positive [Hz], got {sec[key]!r}")
        try:
            return cls._from_keys(sec, where, sec.get("onset", 0.0))
        except InputError as e:
            raise InputError(f"{where}: {e}") from None

    @classmethod
    def _from_keys(cls, sec: dict, where: str, onset):
        raise NotImplementedError

    def row(self) -> np.ndarray:
        raise NotImplementedError

    def __call__(self, t: float, R=None, Omega=None) -> np.ndarray:
        """d at time t [N·m], shape (3,) (built-in terms depend on t alone)."""
        return np.array(table_law(float(t), (0.0,) * 9, (0.0,) * 3, pack([self], float(t) + 1.0)))


HINTS = {  # what a required key holds, for the message that asks for it
    "value": "the torque [N·m], a number or 3 (x, y, z)",
    "amplitude": "the amplitude [N·m], a number or 3 (x, y, z)",
    "frequency_hz": "the frequency [Hz] > 0, a number or 3 (x, y, z)",
    "slope": "the slope [N·m/s], a number or 3 (x, y, z)",
    "impulse": "the impulse [N·m·s], a number or 3 (x, y, z)",
    "std": "the standard deviation [N·m] per axis, a number or 3 (x, y, z)",
}


def _vec(name, v):
    a = finite_array(name, v)
    if a.shape == ():
        a = np.full(3, float(a))
    if a.shape != (3,):
        raise InputError(f"`{name}` must be a number or 3 numbers (x, y, z), got {v!r}")
    return a


@dataclass(frozen=True)
class Constant(Term):
    """d = value [N·m] (3,) for t ≥ onset [s]."""

    value: np.ndarray
    onset: float = 0.0
    TYPE = "constant"
    KEYS = frozenset({"type", "value", "onset"})
    REQUIRED = ("value",)

    @classmethod
    def _from_keys(cls, sec, where, onset):
        return cls(sec["value"], onset)

    def __post_init__(self):
        object.__setattr__(self, "value", _vec("value", self.value))
        object.__setattr__(self, "onset", float(finite_array("onset", self.onset, ())))

    def row(self):
        return np.concatenate([[CONSTANT, self.onset], self.value, np.zeros(7)])


@dataclass(frozen=True)
class Sinusoid(Term):
    """d_i = amplitude_i [N·m] sin(2π frequency_i [Hz] t + phase_i [rad]) for t ≥ onset [s]."""

    amplitude: np.ndarray
    frequency: np.ndarray
    phase: np.ndarray = 0.0
    onset: float = 0.0
    TYPE = "sinusoid"
    KEYS = frozenset({"type", "amplitude", "frequency_hz", "phase_deg", "onset"})
    REQUIRED = ("amplitude", "frequency_hz")

    @classmethod
    def _from_keys(cls, sec, where, onset):
        phase = np.radians(finite_array(f"{where}.phase_deg", sec.get("phase_deg", 0.0)))
        return cls(sec["amplitude"], sec["frequency_hz"], phase, onset)

    def __post_init__(self):
        for name in ("amplitude", "frequency", "phase"):
            object.__setattr__(self, name, _vec(name, getattr(self, name)))
        object.__setattr__(self, "onset", float(finite_array("onset", self.onset, ())))

    def row(self):
        same = np.all(self.frequency == self.frequency[0]) and np.all(self.phase == self.phase[0])
        return np.concatenate([[SINUSOID, self.onset], self.amplitude, self.frequency, self.phase, [float(same)]])


def _nonneg(name, v):
    v = float(finite_array(name, v, ()))
    if v < 0:
        raise InputError(f"`{name}` must be ≥ 0, got {v:g}")
    return v


@dataclass(frozen=True)
class Ramp(Term):
    """d = slope [N·m/s] (3,) · min(t − onset, duration) for t ≥ onset [s]; then held."""

    slope: np.ndarray
    onset: float = 0.0
    duration: float = 1e300
    TYPE = "ramp"
    KEYS = frozenset({"type", "slope", "onset", "duration"})
    REQUIRED = ("slope",)

    @classmethod
    def _from_keys(cls, sec, where, onset):
        return cls(sec["slope"], onset, sec.get("duration", 1e300))

    def __post_init__(self):
        object.__setattr__(self, "slope", _vec("slope", self.slope))
        object.__setattr__(self, "onset", float(finite_array("onset", self.onset, ())))
        object.__setattr__(self, "duration", _nonneg("duration", self.duration))

    def row(self):
        return np.concatenate([[RAMP, self.onset], self.slope, [self.duration], np.zeros(6)])


@dataclass(frozen=True)
class Impulse(Term):
    """A pulse of area impulse [N·m·s] (3,) spread over width [s] from the onset [s]."""

    impulse: np.ndarray
    onset: float = 0.0
    width: float = 0.01
    TYPE = "impulse"
    KEYS = frozenset({"type", "impulse", "onset", "width"})
    REQUIRED = ("impulse",)

    @classmethod
    def _from_keys(cls, sec, where, onset):
        return cls(sec["impulse"], onset, sec.get("width", 0.01))

    def __post_init__(self):
        object.__setattr__(self, "impulse", _vec("impulse", self.impulse))
        object.__setattr__(self, "onset", float(finite_array("onset", self.onset, ())))
        w = float(finite_array("width", self.width, ()))
        if w <= 0:
            raise InputError(f"`width` of an impulse must be positive [s], got {w:g}")
        object.__setattr__(self, "width", w)

    def row(self):
        return np.concatenate([[IMPULSE, self.onset], self.impulse, [self.width], np.zeros(6)])


@dataclass(frozen=True)
class Gust(Term):
    """Band-limited random torque: std [N·m] (3,), corner frequency cutoff [Hz], from onset [s]."""

    std: np.ndarray
    cutoff: float = 2.0
    onset: float = 0.0
    seed: int = 0
    TYPE = "gust"
    KEYS = frozenset({"type", "std", "cutoff_hz", "onset", "seed"})
    REQUIRED = ("std",)

    @classmethod
    def _from_keys(cls, sec, where, onset):
        return cls(sec["std"], sec.get("cutoff_hz", 2.0), onset, sec.get("seed", 0))

    def __post_init__(self):
        object.__setattr__(self, "std", _vec("std", self.std))
        if np.any(self.std < 0):
            raise InputError(f"`std` of a gust must be ≥ 0 [N·m], got {self.std}")
        c = float(finite_array("cutoff", self.cutoff, ()))
        if c <= 0 or c > 1e12:
            raise InputError(f"`cutoff` of a gust must be positive and at most 1e12 [Hz], got {c:g}")
        object.__setattr__(self, "cutoff", c)
        object.__setattr__(self, "onset", float(finite_array("onset", self.onset, ())))
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise InputError(f"`seed` must be a whole number ≥ 0, got {self.seed!r}")

    @property
    def spacing(self) -> float:
        return min(1.0 / (20.0 * self.cutoff), 0.01)

    def samples(self, t_end: float) -> np.ndarray:
        """The pre-drawn signal on its grid from the onset to t_end (n, 3) [N·m]."""
        h = self.spacing
        n = max(2, int(np.ceil(max(t_end - self.onset, 0.0) / h)) + 2)
        a = np.exp(-2 * np.pi * self.cutoff * h)
        w = np.random.default_rng(self.seed).normal(size=(n, 3)) * self.std * np.sqrt(1 - a * a)
        w[0] = 0.0  # x[0] = 0, then x[k] = a x[k−1] + w[k]: a first-order low-pass, run by scipy in C
        return scipy.signal.lfilter([1.0], [1.0, -a], w, axis=0)

    def row(self):
        # columns 6, 7: the offset and number of its samples in the series, set by pack()
        return np.array([GUST, self.onset, *self.std, self.spacing, 0.0, 0.0, self.cutoff, 0.0, 0.0, 0.0])


@dataclass(frozen=True)
class Sum(Disturbance):
    """The sum of several terms (built-in or compiled user terms)."""

    terms: tuple

    def __call__(self, t: float, R=None, Omega=None) -> np.ndarray:
        return sum((term(t, R, Omega) for term in self.terms), np.zeros(3))


def as_terms(d) -> list:
    """Flatten None, a term, a Sum or a list of them into a list of terms."""
    if d is None:
        return []
    if isinstance(d, Sum):
        return list(d.terms)
    if isinstance(d, Disturbance):
        return [d]
    if isinstance(d, (list, tuple)):
        out = []
        for x in d:
            out += as_terms(x)
        return out
    raise InputError(f"`disturbance` must be built-in terms or a callable d(t, R, Omega), got {type(d).__name__}")


def pack(terms, t_end: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(table (n_terms, ROW), gust samples (m, 3)) of the built-in terms among ``terms``, for the
    compiled loop over [0, t_end] (gusts are drawn up to t_end: required when there is a gust)."""
    rows, series = [], [np.zeros((0, 3))]
    offset = 0
    for term in as_terms(terms):
        if not isinstance(term, Term):
            continue
        if isinstance(term, Gust) and t_end is None:
            raise ValueError("pack: a gust needs t_end, the end of the drawn signal")
        row = term.row()
        if isinstance(term, Gust):
            x = term.samples(t_end)
            row[6], row[7] = offset, len(x)
            series.append(x)
            offset += len(x)
        rows.append(row)
    return np.array(rows, dtype=float).reshape(len(rows), ROW), np.concatenate(series)
