"""What every controller shares: frozen validated gains, parameters by name, explicit state.

A controller is a class with a compiled law, a gains dataclass and presets; the simulator binds
its law into the compiled loop (``so3control.loop._kernel``), so a user's own controller, in its own
file, runs there exactly as fast as a built-in one. The law is one compiled function,

    tau = law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux)

R (9-tuple, row-major) maps body to inertial; Omega, Omega_d, dOmega_d, ddOmega_d are body-frame
3-tuples [rad/s, rad/s², rad/s³] (the reference's); ``c`` is the controller's state (an array of
``state_size`` entries: the differentiator, the integrated torque, an integral, ...). It returns
the commanded torque [N·m] (3-tuple), writes dc/dt into ``dc[:state_size]`` and, where it has
them, dtau/dt into ``aux[0:3]`` and its disturbance estimate d̄ into ``aux[3:6]`` (left NaN
otherwise); ``aux[6:AUX_SIZE]`` is free for what the controller's own monitor reads. ``p`` is
the class's ``Params`` named tuple: ``p.J`` and ``p.Jinv`` (9-tuples, the normalised body J/α, see
``Controller``), every gain by its field name (``p.k1``, ``p.k_o``), and
the constants the class derives from its gains (``derived_params``). A controller whose torque is
its own state (``torque_state_index`` ≥ 0, the paper's) is told in ``tau_applied`` the torque the
actuators actually deliver for it (zeros for the others).

A controller may also declare ``monitor_law``, a compiled function the loop calls once per step to
check its theory while it runs, and ``MONITOR``, the names of its results (``monitor``: the
paper's controller checks the steps of Theorem 1); ``monitor_settings`` gives the monitor its
settings and ``monitor_results`` turns its memory into entries of ``loop_metrics``.

The simulator integrates ``c`` with the plant (continuous time) or advances it by one explicit
Euler step per control period (sampled). ``update`` does the latter for a user's own loop.

Writing one (``examples/my_pd.py`` is a complete example)::

    @so3control.jit
    def my_law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
        ...

    @dataclasses.dataclass(frozen=True)
    class MyGains(Gains):
        k_R: float
        def __post_init__(self):
            self._validate(positive=("k_R",))

    class MyController(Controller):
        name = "my_controller"
        law = my_law
        GainsType = MyGains
        PRESETS = {"default": {"k_R": 8.8}}
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import ClassVar

import numpy as np

from so3control._jit import jit
from so3control._text import suggest
from so3control.components import monitor as _monitor
from so3control.exceptions import InputError
from so3control.geometry import _la
from so3control.validate import finite_array, spd_matrix


@dataclasses.dataclass(frozen=True)
class Gains:
    """Base of every controller's gains: frozen, validated in ``__post_init__``."""

    def _validate(self, positive=(), nonnegative=(), defaults=None) -> None:
        """Make every field a finite float (naming ``gains.<field>`` otherwise), then require the
        ``positive`` fields > 0 and the ``nonnegative`` ones ≥ 0; ``defaults`` are quoted in the fix."""
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (bool, str)) or not np.isscalar(v):
                raise InputError(f"`gains.{f.name}` must be a number, got {v!r}")
            object.__setattr__(self, f.name, float(finite_array(f"gains.{f.name}", getattr(self, f.name), ())))
        rules = ((positive, lambda v: v > 0.0, "positive", "> 0"), (nonnegative, lambda v: v >= 0.0, "≥ 0", "≥ 0"))
        for names, ok, word, bound in rules:
            for name in names:
                v = getattr(self, name)
                if not ok(v):
                    hint = f" (default {defaults[name]:.4g})" if defaults and name in defaults else ""
                    raise InputError(f"`gains.{name}` must be {word}, got {v:g}; give a value {bound}{hint}")

    def replace(self, **changes) -> Gains:
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise InputError(f"unknown gain(s) {sorted(unknown)} for {type(self).__name__}; "
                             f"valid: {[f.name for f in dataclasses.fields(self)]}")
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


AUX_SIZE = 12  # entries of the law's aux array: dtau/dt, d̄, and 6 for its monitor
J_REF = np.diag([0.1, 0.1, 0.15])  # [kg·m²] the paper's body: every preset's gains are stated for it


class Controller:
    """Base class. Subclasses set ``name``, ``law``, ``state_size``, ``GainsType``, ``PRESETS``.

    Gains carry over between vehicles by an exact normalisation: the gains are those of a body of
    inertia ``J_ref`` (default ``J_REF``, the paper's), and on a vehicle whose model inertia is J the
    law runs on the normalised body J/α with α = tr J / tr J_ref. The torque it returns is
    multiplied by α, the applied torque it is told is divided by α, and its d̄ and dτ/dt are
    multiplied by α. Since J dΩ/dt = τ + d − Ω × JΩ is linear in (J, τ, d), the closed loop on
    (J, α·τ, α·d) has exactly the trajectory (R, Ω) of the loop on (J/α, τ, d): a preset tuned on
    the paper's body behaves on a 30 g quadrotor as it does there. On the paper's body α = 1.
    Pass ``J_ref=J`` to use the gains as absolute values.
    """

    SLOT = "controllers"  # a plugin's entry-point group: so3control.controllers

    name: ClassVar[str]
    law: ClassVar[object]  # the compiled law (module docstring)
    state_size: ClassVar[int] = 0
    torque_state_index: ClassVar[int] = -1  # ≥ 0: the torque is state[i:i+3] (told the applied torque)
    GainsType: ClassVar[type]
    DERIVED: ClassVar[tuple[str, ...]] = ()  # names of the constants derived_params() adds to Params
    Params: ClassVar[type]  # named tuple (J, Jinv, *gains, *DERIVED), made for each subclass
    PRESETS: ClassVar[dict[str, dict[str, float]]] = {}
    DEFAULT_PRESET: ClassVar[str] = "default"
    GAINS_SOURCE: ClassVar[str | dict[str, str]] = ""  # one line: where the default gains come from (or preset → line)
    monitor_law: ClassVar[object] = _monitor.no_monitor  # compiled in-loop check (``monitor``)
    MONITOR: ClassVar[tuple[str, ...]] = ()  # names of the monitor's results (loop_metrics keys)

    def __init__(self, J, preset: str | None = None, *, J_ref=None, **gains):
        """``J`` [kg·m²] is the controller's model of the inertia (it may differ from the plant's).
        Gains start from ``preset`` (default ``DEFAULT_PRESET``) and are overridden by keywords;
        they are the gains of a body of inertia ``J_ref`` (default the paper's, ``J_REF``)."""
        cls = type(self)
        missing = [a for a in ("name", "law", "GainsType", "Params") if not hasattr(cls, a)]
        if missing:
            raise InputError(f"controller class {cls.__qualname__} lacks {', '.join(missing)}: a controller sets "
                             "name, law (a @so3control.jit function), GainsType and PRESETS (see examples/my_pd.py)")
        if not _law_is_compiled(cls.law):
            raise InputError(f"`{cls.__qualname__}.law` is not compiled; decorate it with @so3control.jit")
        self.J = spd_matrix("controller.J", J)
        self.J_ref = J_REF.copy() if J_ref is None else spd_matrix("J_ref", J_ref)
        self.alpha = float(np.trace(self.J) / np.trace(self.J_ref))
        if abs(self.alpha - 1.0) < 1e-12:
            self.alpha = 1.0  # the trace ratio's round-off: the body is the reference one
        self.J_law = self.J / self.alpha  # the normalised body the law runs on
        if preset is None:
            preset = self.DEFAULT_PRESET
        if not isinstance(preset, str) or preset not in self.PRESETS:
            raise InputError(f"unknown preset {preset!r} for controller {self.name!r}; "
                             f"choose one of {sorted(self.PRESETS)}")
        self.preset = preset
        valid = [f.name for f in dataclasses.fields(self.GainsType)]
        unknown = sorted(set(gains) - set(valid))
        if unknown:
            raise InputError(f"unknown gain(s) {', '.join(unknown)} for controller {self.name!r}"
                             + suggest(unknown[0], valid) + f" (valid gains: {', '.join(valid)})")
        self.gains = self.GainsType(**{**self.PRESETS[preset], **gains})
        self.params = self.pack()
        self.state = np.zeros(self.state_size)
        self._dc = np.zeros(max(self.state_size, 1))
        self._aux = np.full(AUX_SIZE, np.nan)
        self._t_last = None  # time of the last update (None: none since reset)
        self._pending = False  # the last update left its state derivative in _dc, to apply at the next t
        self._tau_last = np.zeros(3)

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "GainsType" in cls.__dict__ or "DERIVED" in cls.__dict__:
            fields = ("J", "Jinv", *(f.name for f in dataclasses.fields(cls.GainsType)), *cls.DERIVED)
            params = collections.namedtuple("Params", fields)
            # importable by qualified name, so numba's disk cache can pickle the type
            params.__module__, params.__qualname__ = cls.__module__, f"{cls.__qualname__}.Params"
            cls.Params = params

    def __repr__(self) -> str:
        g = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v!r}" for k, v in self.gains.as_dict().items())
        return f"{type(self).__name__}(preset={self.preset!r}, {g})"

    # -- what subclasses provide -----------------------------------------------------------

    def derived_params(self) -> dict[str, float]:
        """Constants of the law computed once from the gains (names in ``DERIVED``)."""
        return {}

    def initial_state(self, t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d) -> np.ndarray:
        """State at the start of a run: written by the class's compiled ``init_law(t, R, Omega, R_d,
        Omega_d, dOmega_d, ddOmega_d, p, c)`` where it has one (the same source is exported to C),
        zeros otherwise."""
        c = np.zeros(self.state_size)
        init = getattr(type(self), "init_law", None)
        if init is not None:
            init(float(t), _la.mat(R), _as_t(Omega), _la.mat(R_d), _as_t(Omega_d), _as_t(dOmega_d),
                 _as_t(ddOmega_d), self.params, c)
        return c

    def monitor_settings(self, tolerances, onset: float, dt: float):
        """The settings of ``monitor_law`` for a run (``monitor.MonitorSettings``); ``tolerances``
        a ``monitor.Tolerances`` or None for the defaults at step dt [s]."""
        return _monitor.NO_SETTINGS

    def monitor_state(self) -> np.ndarray:
        """The monitor's memory at the start of a run."""
        return np.zeros(1)

    def monitor_results(self, m, onset: float, t_end: float, dt: float, diverged: bool) -> dict[str, float]:
        """The monitor's results by ``MONITOR`` name (empty without a monitor)."""
        return {}

    # -- shared ----------------------------------------------------------------------------

    def pack(self):
        """The law's ``Params``: the normalised body J/α and J⁻¹ (9-tuples), the gains, the derived
        constants, by name."""
        return self.Params(J=_la.mat(self.J_law), Jinv=_la.mat(np.linalg.inv(self.J_law)),
                           **self.gains.as_dict(), **self.derived_params())

    def reset(self, t=0.0, R=None, Omega=None, reference=None, **ref) -> None:
        """Set the state for a run starting at t from (R, Omega) (default: identity, at rest), with the
        reference at t."""
        R = np.eye(3) if R is None else R
        Omega = np.zeros(3) if Omega is None else Omega
        R = _rotation("R", R)
        Omega = _vector("Omega", Omega)
        R_d, W, dW, ddW = _reference_at(t, reference, ref)
        self.state = np.asarray(self.initial_state(t, R, Omega, R_d, W, dW, ddW), dtype=float)
        self._t_last, self._pending = None, False

    def update(self, t, R, Omega, dt=None, reference=None, tau_applied=None, **ref) -> np.ndarray:
        """One control period of a user's own loop: the torque tau [N·m] (3,) to apply until the
        next call. Call ``reset`` first.

        R (3, 3) maps body to inertial, Omega (3,) [rad/s] is the body rate. The reference is an
        object with ``evaluate(t)`` or the keywords ``R_d, Omega_d, dOmega_d, ddOmega_d`` (missing
        rates are zero: give them for a moving R_d). The internal state advances by explicit Euler,
        as the simulator's sampled mode does: with ``dt`` [s] by dt right away; without it, by the
        time since the previous call, at the next call. A call at the same t as the previous one
        returns the previous torque without stepping. ``tau_applied`` (3,) [N·m]: the torque your
        actuators actually deliver, where you know it (the paper's controller feeds it to its
        differentiator; default: the commanded torque)."""
        t = _finite_scalar("t", t)
        if dt is not None:
            dt = _finite_scalar("dt", dt)
            if dt <= 0.0:
                raise InputError(f"`dt` must be positive [s], got {dt:g}; or omit it to use the time between calls")
        if self._t_last is not None:
            if t == self._t_last:
                return self._tau_last.copy()
            if t < self._t_last:
                raise InputError(f"`t` = {t:g} s is before the previous call's {self._t_last:g} s; "
                                 "call reset() to start again")
            if self._pending:
                self._advance(t - self._t_last, "the time since the previous call")
        R = _rotation_t("R", R)
        Omega = _vector_t("Omega", Omega)
        R_d, W, dW, ddW = _reference_t(t, reference, ref)
        a = self.alpha
        applied = (0.0, 0.0, 0.0)
        if self.torque_state_index >= 0:
            i = self.torque_state_index
            applied = _as_t(self.state[i:i + 3] if tau_applied is None else _vector("tau_applied", tau_applied) / a)
        tau = type(self).law(t, R, Omega, R_d, W, dW, ddW, applied, self.state, self.params, self._dc, self._aux)
        if not np.isfinite(tau).all():
            raise InputError(f"the law's torque at t = {t:g} s is not finite (state {self.state!r}); "
                             "check the inputs and the gains, or call reset()")
        if dt is not None:
            self._advance(dt, "`dt`")
        self._pending = dt is None
        self._t_last = t
        self._tau_last = a * _la.as_array(tau)
        return self._tau_last.copy()

    def _advance(self, h: float, what: str) -> None:
        """One explicit Euler step of the state over h [s], refused (state kept) if it is not finite."""
        new = self.state + h * self._dc[: self.state_size]
        if not np.isfinite(new).all():
            raise InputError(f"a step of {h:g} s ({what}) makes the controller's state non-finite; step by the "
                             "control period (e.g. dt = 0.002 for 500 Hz) or call reset(); the state is kept")
        self.state = new

    @property
    def dtau(self) -> np.ndarray:
        """dtau/dt [N·m/s] from the last ``update`` (NaN when the controller has none)."""
        return self.alpha * self._aux[:3]

    @property
    def dhat(self) -> np.ndarray:
        """The disturbance estimate d̄ [N·m] from the last ``update`` (NaN when none)."""
        return self.alpha * self._aux[3:6]


def _law_is_compiled(func) -> bool:
    from so3control._jit import _is_compiled

    return _is_compiled(func)


def _as_t(v) -> tuple:
    return tuple(float(x) for x in np.asarray(v, dtype=float).reshape(3))


def _finite_scalar(name: str, v) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise InputError(f"`{name}` must be a number, got {v!r}") from None
    if not math.isfinite(x) or isinstance(v, bool):
        raise InputError(f"`{name}` must be a finite number, got {v!r}")
    return x


def _vector(name: str, v) -> np.ndarray:
    """A finite (3,) float array (cheap: this runs at the control rate)."""
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"`{name}` must be 3 finite numbers, got {v!r}") from None
    if a.shape != (3,) or not np.isfinite(a).all():
        raise InputError(f"`{name}` must be 3 finite numbers, got {v!r}")
    return a


def _rotation(name: str, R, tol: float = 1e-6) -> np.ndarray:
    """A finite rotation matrix (|RᵀR − I| ≤ tol, det > 0), checked cheaply at the control rate."""
    try:
        a = np.asarray(R, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"`{name}` must be a finite 3x3 rotation matrix, got {R!r}") from None
    if a.shape != (3, 3) or not np.isfinite(a).all():
        raise InputError(f"`{name}` must be a finite 3x3 rotation matrix, got {R!r}")
    err = float(np.abs(a.T @ a - np.eye(3)).max())
    if err > tol or np.linalg.det(a) <= 0.0:
        raise InputError(f"`{name}` is not a rotation (max |RᵀR − I| = {err:.3g}, det = {np.linalg.det(a):.4g}); "
                         "pass a rotation matrix (so3.nearest_rotation projects one)")
    return a


@jit
def _rotation_residuals_t(R):
    """(max |RᵀR − I|, det R) of a 9-tuple; NaN when an entry is not finite."""
    A = _la.matTmul(R, R)
    err = 0.0
    for k in range(9):
        v = abs(A[k] - (1.0 if k % 4 == 0 else 0.0))
        if not v <= err:  # NaN stays
            err = v
    det = (R[0] * (R[4] * R[8] - R[5] * R[7]) - R[1] * (R[3] * R[8] - R[5] * R[6])
           + R[2] * (R[3] * R[7] - R[4] * R[6]))
    return err, det


def _rotation_t(name: str, R, tol: float = 1e-6) -> tuple:
    """``_rotation`` for the control rate: the 9-tuple the law takes, checked by one compiled call."""
    try:
        a = np.asarray(R, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"`{name}` must be a finite 3x3 rotation matrix, got {R!r}") from None
    if a.shape != (3, 3):
        raise InputError(f"`{name}` must be a finite 3x3 rotation matrix, got {R!r}")
    t = tuple(a.ravel().tolist())
    err, det = _rotation_residuals_t(t)
    if not (err <= tol and det > 0.0):
        _rotation(name, a, tol)  # the full check, for its message
    return t


def _vector_t(name: str, v) -> tuple:
    """``_vector`` for the control rate: the 3-tuple the law takes."""
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"`{name}` must be 3 finite numbers, got {v!r}") from None
    if a.shape != (3,):
        raise InputError(f"`{name}` must be 3 finite numbers, got {v!r}")
    t = tuple(a.tolist())
    if not (math.isfinite(t[0]) and math.isfinite(t[1]) and math.isfinite(t[2])):
        raise InputError(f"`{name}` must be 3 finite numbers, got {v!r}")
    return t


def _reference_t(t, reference, ref: dict):
    """``_reference_at`` as the tuples the law takes."""
    if reference is not None or set(ref) - {"R_d", "Omega_d", "dOmega_d", "ddOmega_d"}:
        R_d, W, dW, ddW = _reference_at(t, reference, ref)
        return _la.mat(R_d), _as_t(W), _as_t(dW), _as_t(ddW)
    z = (0.0, 0.0, 0.0)
    R_d = ref.get("R_d")
    return (_rotation_t("R_d", R_d) if R_d is not None else (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
            *(_vector_t(k, ref[k]) if ref.get(k) is not None else z for k in ("Omega_d", "dOmega_d", "ddOmega_d")))


def _reference_at(t, reference, ref: dict):
    if reference is not None:
        if not callable(getattr(reference, "evaluate", None)):
            raise InputError(f"`reference` must have evaluate(t) -> (R_d, Omega_d, dOmega_d, ddOmega_d), got "
                             f"{type(reference).__name__}; or pass R_d=..., Omega_d=... as keywords")
        try:
            R_d, W, dW, ddW = reference.evaluate(float(t))
        except (TypeError, ValueError) as e:
            raise InputError(f"`reference.evaluate(t)` must return (R_d, Omega_d, dOmega_d, ddOmega_d): {e}") from None
    else:
        unknown = set(ref) - {"R_d", "Omega_d", "dOmega_d", "ddOmega_d"}
        if unknown:
            raise InputError(f"unknown reference keyword(s) {sorted(unknown)}; use R_d, Omega_d, dOmega_d, ddOmega_d")
        z = np.zeros(3)
        R_d, W, dW, ddW = (ref.get("R_d", np.eye(3)), ref.get("Omega_d", z), ref.get("dOmega_d", z),
                           ref.get("ddOmega_d", z))
    return (_rotation("R_d", R_d), _vector("Omega_d", W), _vector("dOmega_d", dW), _vector("ddOmega_d", ddW))
