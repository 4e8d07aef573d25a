"""Flying a ``Flight`` on RotorPy: ``fly`` returns a ``FlightResult``, the log of one flight with its
metrics and status, in the shape of a simulation's result (``to_arrow``, ``to_pandas``, ``plot``,
the package's status vocabulary ``results.STATUSES``).
"""

from __future__ import annotations

import math
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from so3control.apps.flight.parts import initial_state, make_controller, make_trajectory, make_wind, payload
from so3control.apps.flight.spec import LOST_DEG, SE3_LABEL, Flight
from so3control.geometry import so3
from so3control.loop.metrics import select as select_metrics
from so3control.loop.results import DIVERGED, SUCCESS

# a flight's metrics (entries of ``metrics.REGISTRY``), in its table's order; each better when smaller
COLUMNS = ("position_rms_mm", "position_peak_mm", "attitude_rms_deg", "attitude_peak_deg", "saturation_time_s",
           "dhat_error_rms", "wall_time_s")
METRICS = tuple((m.name, m.unit, m.meaning) for m in select_metrics(COLUMNS))  # (column, unit, meaning)

# -- flying --------------------------------------------------------------------------------------


@dataclass
class FlightResult:
    """The log of one flight, in the shape of ``results.SimulationResult``.

    ``data`` (n, len(columns)), columns named ``<signal>_<axis>`` (SI units; the quaternions in
    RotorPy's order, ``quat_xyzw``); ``metrics`` (the flight's entries of ``metrics.REGISTRY``);
    ``status`` one of ``results.STATUSES`` ("ok", or "diverged" with ``message`` saying when and
    why: RotorPy's own exit, a non-finite state, or an attitude error above ``LOST_DEG``);
    ``controller`` its label."""

    flight: str
    vehicle: str
    controller: str
    columns: tuple[str, ...]
    data: np.ndarray
    metrics: dict
    status: str
    has_dhat: bool
    message: str = "completed"

    @property
    def success(self) -> bool:
        return self.status == SUCCESS

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]

    def vec(self, prefix: str, axes: str = "xyz") -> np.ndarray:
        return np.column_stack([self.column(f"{prefix}_{a}") for a in axes])

    @property
    def t(self) -> np.ndarray:
        return self.column("t")

    def _repr_html_(self) -> str:
        from so3control.apps.html import flight_html  # in a notebook: the figures of the fly report page

        return flight_html(self)

    def to_arrow(self):
        """The log as a ``pyarrow.Table``, one float64 column per entry of ``columns``."""
        import pyarrow as pa

        return pa.table({c: self.data[:, i] for i, c in enumerate(self.columns)})

    def to_pandas(self):
        """The log as a ``pandas.DataFrame`` indexed by t [s] (needs pandas)."""
        try:
            import pandas  # noqa: F401
        except ImportError:
            raise ImportError("to_pandas() needs pandas: pip install pandas (or use to_arrow())") from None
        return self.to_arrow().to_pandas().set_index("t")

    def to_parquet(self, path) -> Path:
        """Write the log as Parquet (temporary file, then renamed: whole or absent)."""
        import pyarrow.parquet as pq

        from so3control._files import atomic_write_to

        path = Path(path)
        table = self.to_arrow()
        atomic_write_to(path, lambda tmp: pq.write_table(table, tmp))
        return path

    def plot(self, quantity: str = "attitude_error_deg", ax=None):
        """Draw ``quantity`` against t into ``ax`` (a new figure when None) and return the axes: a
        scalar column (``attitude_error_deg``, ``position_error_m``: log scale) or the components of
        a vector signal (``x``, ``e_x``, ``Omega``, ``tau_cmd``, ``tau_applied``, ``d``, ``dhat``,
        ``rotor_speed``, ...)."""
        if ax is None:
            from matplotlib.figure import Figure

            ax = Figure(figsize=(7.0, 3.6)).add_subplot()
        if quantity in self.columns:
            y = self.column(quantity)
            ax.semilogy(self.t, np.maximum(np.abs(y), 1e-12), lw=1.0, label=self.controller)
            ax.set_ylabel(f"{quantity} (floored at 1e-12)")
        else:
            names = [c for c in self.columns if c.startswith(quantity + "_") and "_" not in c[len(quantity) + 1:]]
            if not names:
                signals = sorted({c.rsplit("_", 1)[0] for c in self.columns if c != "t"})
                from so3control._text import suggest
                from so3control.exceptions import InputError

                raise InputError(f"no quantity {quantity!r} in a flight's log" + suggest(quantity, signals))
            for c in names:
                ax.plot(self.t, self.column(c), lw=0.9, label=c)
            ax.set_ylabel(quantity)
        ax.set_xlabel("t [s]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        return ax


def _figures() -> set:
    """The numbers of pyplot's open figures (none when pyplot was never imported)."""
    plt = sys.modules.get("matplotlib.pyplot")
    return set(plt.get_fignums()) if plt is not None else set()


def _close_new_figures(before: set) -> None:
    """Close the figures RotorPy opened during a flight, and only those: the user's stay open."""
    plt = sys.modules.get("matplotlib.pyplot")
    for n in (_figures() - before) if plt is not None else ():
        plt.close(n)


def fly(flight: Flight, controller: str | None = None) -> FlightResult:
    """Fly the flight with the listed controller of label ``controller`` (default the first;
    ``"se3"``: RotorPy's SE3Control), every one under RotorPy's ``cmd_ctbm`` abstraction."""
    from rotorpy.environments import Environment

    from so3control.apps.rotorpy import PayloadMultirotor, applied_torque

    spec = flight.controller(controller)
    label = SE3_LABEL if spec is None else spec.label
    qp = flight.quad_params
    rng_state = np.random.get_state()
    np.random.seed(flight.seed)
    try:
        trajectory = make_trajectory(flight.trajectory)
        torque = payload(flight)
        vehicle = PayloadMultirotor(qp, initial_state=initial_state(flight, trajectory),
                                    control_abstraction="cmd_ctbm", aero=flight.aero, disturbance=torque)
        ctrl = make_controller(flight, spec)
        env = Environment(vehicle, ctrl, trajectory, wind_profile=make_wind(flight.wind, 1.0 / flight.control_rate_hz),
                          sim_rate=flight.control_rate_hz)
        before = _figures()
        t0 = time.perf_counter()
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            r = env.run(t_final=flight.duration, terminate=False)
        wall = time.perf_counter() - t0
        _close_new_figures(before)
    finally:
        np.random.set_state(rng_state)
    st, cmd, flat = r["state"], r["control"], r["flat"]
    t = np.asarray(r["time"], dtype=float)
    n = len(t)
    R = np.array([so3.R_from_quat_xyzw(q) for q in st["q"]])  # RotorPy's q is [x, y, z, w]
    R_d = (np.array(cmd["cmd_R_d"]) if "cmd_R_d" in cmd else
           np.array([so3.R_from_quat_xyzw(q) for q in cmd["cmd_q"]]))  # SE3's R_d, [x, y, z, w]
    att = np.degrees([so3.rotation_angle(Rd.T @ Ri) for Rd, Ri in zip(R_d, R)])
    e_x = st["x"] - flat["x"]
    f_to_TM = ctrl.f_to_TM
    tau_app = np.array([applied_torque(w, f_to_TM, qp["k_eta"]) for w in st["rotor_speeds"]])
    d_true = np.zeros((n, 3))
    base = super(PayloadMultirotor, vehicle)  # Multirotor's own wrench: rotors (+ aerodynamics)
    for i in range(n):
        if flight.aero:
            airspeed = R[i].T @ (st["v"][i] - st["wind"][i])
            d_true[i] = base.compute_body_wrench(st["w"][i], st["rotor_speeds"][i], airspeed)[1] - tau_app[i]
        d_true[i] += vehicle.payload_torque(t[i])
    dhat = np.array(cmd["dhat"]) if "dhat" in cmd else np.full((n, 3), np.nan)
    speeds_cmd = np.asarray(cmd["cmd_motor_speeds"], dtype=float)
    sat = (speeds_cmd < qp["rotor_speed_min"]) | (speeds_cmd > qp["rotor_speed_max"]) | ~np.isfinite(speeds_cmd)
    quat_d = np.array([so3.quat_xyzw_from_R(Rd) for Rd in R_d])
    columns, blocks = ["t"], [t[:, None]]

    def add(prefix, x, axes="xyz"):
        columns.extend(f"{prefix}_{a}" for a in axes)
        blocks.append(np.asarray(x, dtype=float).reshape(n, len(axes)))

    add("x_ref", flat["x"])
    add("x", st["x"])
    add("e_x", e_x)
    add("v", st["v"])
    add("quat_xyzw", st["q"], "xyzw")
    add("quat_d_xyzw", quat_d, "xyzw")
    add("Omega", st["w"])
    add("Omega_d", cmd["Omega_d"] if "Omega_d" in cmd else np.full((n, 3), np.nan))
    add("attitude_error", att[:, None], ("deg",))
    add("position_error", np.linalg.norm(e_x, axis=1)[:, None], ("m",))
    add("tau_cmd", cmd["cmd_moment"])
    add("tau_applied", tau_app)
    add("dhat", dhat)
    add("d", d_true)
    add("wind", st["wind"])
    rotors = "".join(str(i + 1) for i in range(int(qp["num_rotors"])))
    add("rotor_speed", st["rotor_speeds"], rotors)
    add("rotor_speed_cmd", speeds_cmd, rotors)
    data = np.hstack(blocks)
    exit_ok = r["exit"].name in ("TIMEOUT", "COMPLETE")
    finite = all(bool(np.isfinite(np.asarray(st[k], dtype=float)).all()) for k in ("x", "v", "q", "w", "rotor_speeds"))
    lost = np.flatnonzero(att > LOST_DEG)
    status = DIVERGED
    if lost.size:
        message = f"attitude error above {LOST_DEG:g}° at t = {t[lost[0]]:.3g} s"
    elif exit_ok and finite and t[-1] >= flight.duration - 1.5 / flight.control_rate_hz:
        status, message = SUCCESS, "completed"
    elif not exit_ok:
        message = f"RotorPy stopped at t = {t[-1]:.3g} s: {r['exit'].value}"
    else:
        message = f"a non-finite state by t = {t[-1]:.3g} s"
    res = FlightResult(flight.name, flight.vehicle, label, tuple(columns), data, {}, status,
                       has_dhat=bool(np.isfinite(dhat).any()), message=message)
    res.metrics = measure(res, flight, sat, wall)
    return res


def measure(res: FlightResult, flight: Flight, saturated, wall: float) -> dict:
    """``COLUMNS`` and ``disturbance_rms`` of a flight, after ``flight.startup`` (``metrics.REGISTRY``)."""
    from so3control.loop import metrics as M

    t = res.t
    win = (flight.startup, None)
    dt = 1.0 / flight.control_rate_hz
    e = res.column("position_error_m")
    a = res.column("attitude_error_deg")
    d, dhat = res.vec("d"), res.vec("dhat")
    m = {
        "status": res.status,
        "message": res.message,
        "position_rms_mm": 1e3 * M.rms(t, e, win),
        "position_peak_mm": 1e3 * M.max_abs(t, e, win),
        "attitude_rms_deg": M.rms(t, a, win),
        "attitude_peak_deg": M.max_abs(t, a, win),
        "saturation_time_s": float(np.count_nonzero(np.asarray(saturated).any(axis=1)) * dt),
        "dhat_error_rms": M.rms(t, dhat - d, win) if res.has_dhat else math.nan,
        "disturbance_rms": M.rms(t, d, win),
        "wall_time_s": wall,
    }
    return {k: (float(v) if not isinstance(v, str) else v) for k, v in m.items()}


