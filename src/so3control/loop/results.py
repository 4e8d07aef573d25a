"""The result of a simulation: the decimated log, the loop's metrics, and a status.

``SimulationResult`` keeps data apart from export and plotting: ``to_arrow``/``to_pandas`` give
the log as a table, ``write_log`` writes it (CSV or Parquet, by pyarrow), ``summary()`` gathers
the metrics (``metrics`` module), ``plot`` draws into given axes (``plotting``).

Status: one vocabulary across the package, ``STATUSES``: "ok" (the run completed), "diverged"
(|Omega| exceeded the limit or a state became non-finite; the message says when). Sweeps add
"invalid" for a trial whose drawn parameters were rejected before it ran.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from so3control._text import jsonable as _jsonable

SUCCESS, DIVERGED, INVALID = "ok", "diverged", "invalid"
STATUSES = (SUCCESS, DIVERGED, INVALID)
LOG_FORMATS = ("csv", "parquet")


# How a result draws itself (``plot``, ``_repr_html_``): the applications' figures and report pages,
# set by the package (``so3control/__init__.py``, the top of the house), so that this layer imports
# nothing above it. Keys: "plot" (result, quantity, ax) -> axes; "html" (result) -> str.
PRESENTATION: dict = {}


@dataclass
class SimulationResult:
    """Decimated log ``data`` (n_rows, len(columns)) and what the run measured.

    Columns (units; ``simulator.COLUMNS``): t [s]; the attitude q (quat_wxyz, R body to inertial)
    and Omega [rad/s] (body); the reference's qd (quat_wxyz) and Omega_d [rad/s]; e_R [-] and
    e_Omega [rad/s] of (2); tau, the commanded torque, and tau_applied, what the body receives
    [N·m]; dtau [N·m/s] (NaN where the controller has none); d [N·m] the true disturbance; dhat
    [N·m] the estimate (NaN where none); psi = Ψ of (4) [-]; s (16) and x1 (9) of the paper's law,
    on its normalised body J/α (NaN for other controllers); then the actuator's state (rotor
    speeds ``rotor_1..4`` [rad/s] of a quadrotor mixer with motor lag). ``loop_metrics`` are
    accumulated at every integration step; ``disturbance_onset`` [s] is None without disturbance.
    """

    columns: tuple[str, ...]
    data: np.ndarray
    status: str = SUCCESS
    message: str = "completed"
    loop_metrics: dict[str, float] = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    final_R: np.ndarray | None = None  # (3, 3) attitude at the end (or at the last finite step)
    final_Omega: np.ndarray | None = None  # (3,) [rad/s]
    final_controller_state: np.ndarray | None = None
    disturbance_onset: float | None = None

    @property
    def success(self) -> bool:
        return self.status == SUCCESS

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]

    def _vec(self, prefix: str) -> np.ndarray:
        return np.column_stack([self.column(f"{prefix}_{a}") for a in "xyz"])

    @property
    def t(self) -> np.ndarray:
        return self.column("t")

    @property
    def e_R(self) -> np.ndarray:
        return self._vec("eR")

    @property
    def e_Omega(self) -> np.ndarray:
        return self._vec("eOmega")

    @property
    def tau(self) -> np.ndarray:
        return self._vec("tau")

    @property
    def dtau(self) -> np.ndarray:
        return self._vec("dtau")

    @property
    def d(self) -> np.ndarray:
        return self._vec("d")

    @property
    def dhat(self) -> np.ndarray:
        return self._vec("dhat")

    @property
    def s(self) -> np.ndarray:
        """s of (16), (n, 3), in the law's units (NaN for controllers without it)."""
        return self._vec("s")

    @property
    def x1(self) -> np.ndarray:
        """x1 of (9), (n, 3) [N·m·s], on the law's body J/α (NaN for controllers without it)."""
        return self._vec("x1")

    @property
    def psi(self) -> np.ndarray:
        return self.column("psi")

    @property
    def quat_wxyz(self) -> np.ndarray:
        """The attitude as unit quaternions (w, x, y, z), w ≥ 0, shape (n, 4)."""
        return np.column_stack([self.column(f"q_{a}") for a in "wxyz"])

    @property
    def R(self) -> np.ndarray:
        """The attitude R (body to inertial), shape (n, 3, 3)."""
        return _rotations(self.quat_wxyz)

    @property
    def R_d(self) -> np.ndarray:
        """The desired attitude, shape (n, 3, 3)."""
        return _rotations(np.column_stack([self.column(f"qd_{a}") for a in "wxyz"]))

    @property
    def Omega(self) -> np.ndarray:
        return self._vec("Omega")

    @property
    def Omega_d(self) -> np.ndarray:
        return self._vec("Omegad")

    @property
    def tau_applied(self) -> np.ndarray:
        return self._vec("tau_applied")

    @property
    def error_angle_deg(self) -> np.ndarray:
        """Attitude error angle θ [deg] as atan2(‖e_R‖, 1 − Ψ): ‖e_R‖ = sin θ and 1 − Ψ = cos θ, so
        it is exact from 0° to 180° and resolves a small angle down to the round-off of R (about
        1e-14°), where arccos(1 − Ψ) alone stops near 1e-6° (Ψ ≈ θ²/2 under 1e-16 rounds to 0)."""
        return np.degrees(np.arctan2(np.linalg.norm(self.e_R, axis=1), 1.0 - self.psi))

    # -- the log as data ----------------------------------------------------------------------

    def to_arrow(self):
        """The log as a ``pyarrow.Table``, one float64 column per entry of ``columns``."""
        import pyarrow as pa

        cols = np.ascontiguousarray(self.data.T)  # one transposed copy: each column then passes without a copy
        return pa.table({name: cols[i] for i, name in enumerate(self.columns)})

    def to_pandas(self):
        """The log as a ``pandas.DataFrame`` indexed by t [s] (needs pandas)."""
        try:
            import pandas  # noqa: F401
        except ImportError:
            raise ImportError("to_pandas() needs pandas: pip install pandas (or use to_arrow())") from None
        return self.to_arrow().to_pandas().set_index("t")

    def write_log(self, path, format: str | None = None) -> Path:
        """Write the log by pyarrow: ``format`` "csv" (a header row of ``columns``; every float
        with the digits to read it back exactly; NaN as ``nan``) or "parquet"; by default from the
        file's suffix (.parquet, else CSV). Written to a temporary file, then renamed (none left behind
        when the write fails)."""
        path = Path(path)
        fmt = format or ("parquet" if path.suffix == ".parquet" else "csv")
        if fmt not in LOG_FORMATS:
            from so3control.exceptions import InputError

            raise InputError(f"log format {fmt!r} is not one of {', '.join(LOG_FORMATS)}")
        from so3control._files import atomic_write_to

        path.parent.mkdir(parents=True, exist_ok=True)
        table = self.to_arrow()
        if fmt == "parquet":
            import pyarrow.parquet as pq

            atomic_write_to(path, lambda tmp: pq.write_table(table, tmp))
        else:
            import pyarrow.csv as pacsv

            text = _as_text(table)
            atomic_write_to(path, lambda tmp: pacsv.write_csv(text, tmp, pacsv.WriteOptions(quoting_style="none")))
        return path

    def to_csv(self, path) -> Path:
        """Write the log as CSV (``write_log``)."""
        return self.write_log(path, "csv")

    def to_parquet(self, path) -> Path:
        """Write the log as Parquet (``write_log``)."""
        return self.write_log(path, "parquet")

    def plot(self, quantity: str = "error_angle_deg", ax=None):
        """Draw ``quantity`` against t [s] into ``ax`` (a new figure when None) and return the axes,
        every curve labelled: "error_angle_deg" (the default, on a log scale [deg]), the vectors
        "e_R", "e_Omega" [rad/s], "tau", "tau_applied" [N·m], "dtau" [N·m/s], "d", "dhat" [N·m],
        "Omega", "Omega_d" [rad/s], "s", "x1" by their x, y, z components, "psi", the quaternion
        "quat_wxyz", and "R", "R_d" by their nine entries (``so3control.apps.plotting.QUANTITIES``).
        Another name is an InputError listing these."""
        return PRESENTATION["plot"](self, quantity, ax)

    def _repr_html_(self) -> str:
        """In a notebook, the result shows itself: the figures of its ``report.html`` (time series on
        linked axes, the body frame against the desired frame animated); plotly.js comes with the
        first result shown in the session only (``so3control.apps.html.result_html``)."""
        return PRESENTATION["html"](self)

    # -- metrics -------------------------------------------------------------------------------

    def summary(self) -> dict:
        """Status, the run's settings, its in-loop metrics (every step) and the metrics only the
        log has (``metrics.log_metrics``), each computed once."""
        from so3control.loop.metrics import log_metrics

        out = {"status": self.status, "message": self.message, **self.info,
               "disturbance_onset": self.disturbance_onset}
        out.update(self.loop_metrics)
        out.update(log_metrics(self))
        return out

    def write_metrics(self, path) -> Path:
        from so3control._files import atomic_write_bytes

        path = Path(path)
        atomic_write_bytes(path, (json.dumps(_jsonable(self.summary()), indent=2) + "\n").encode(), durable=False)
        return path


class LogWriter:
    """A run's log written as the run goes (``simulate(..., log_sink=LogWriter(path))``): every
    batch of rows is cast to text (CSV) or encoded (Parquet) and appended in a thread of its own,
    on another core while the compiled loop, which releases the GIL, computes the next. ``close()``
    waits for the last batch and renames the file into place (a failed or interrupted run leaves no
    file: ``abort()``). The CSV is byte for byte what ``SimulationResult.write_log`` writes; the
    Parquet file reads back the same table (in a row group per batch)."""

    def __init__(self, path, format: str | None = None):
        import queue
        import threading

        self.path = Path(path)
        self.format = format or ("parquet" if self.path.suffix == ".parquet" else "csv")
        if self.format not in LOG_FORMATS:
            from so3control.exceptions import InputError

            raise InputError(f"log format {self.format!r} is not one of {', '.join(LOG_FORMATS)}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        from so3control._files import _create_new

        # created here, new (never an existing file or a link), before pyarrow opens it by name
        self._tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        os.close(_create_new(self._tmp))
        self._rows = False
        self._queue: queue.Queue = queue.Queue()
        self._error: BaseException | None = None
        self._writer = None
        self._thread = threading.Thread(target=self._work, name="so3control-log", daemon=True)
        self._thread.start()

    def __call__(self, columns, rows) -> None:
        if self._error is not None:
            raise self._error
        self._queue.put((tuple(columns), np.array(rows, dtype=float)))  # a copy: the loop goes on

    def _work(self) -> None:
        import pyarrow as pa

        while True:
            item = self._queue.get()
            if item is None:
                return
            if self._error is not None:
                continue
            columns, rows = item
            try:
                table = pa.table({c: rows[:, i] for i, c in enumerate(columns)})
                if self.format == "parquet":
                    import pyarrow.parquet as pq

                    if self._writer is None:
                        self._writer = pq.ParquetWriter(self._tmp, table.schema)
                    self._writer.write_table(table)
                else:
                    import pyarrow.csv as pacsv

                    text = _as_text(table, parts=1)  # one core: the loop has the other
                    if self._writer is None:
                        self._writer = pacsv.CSVWriter(self._tmp, text.schema,
                                                       write_options=pacsv.WriteOptions(quoting_style="none"))
                    self._writer.write_table(text)
                self._rows = True
            except BaseException as e:  # kept, raised by close() in the caller's thread
                self._error = e

    def _finish(self) -> None:
        self._queue.put(None)
        self._thread.join()
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def close(self) -> Path:
        """Wait for the last batch and move the file into place; the path."""
        self._finish()
        if self._error is not None:
            self.abort()
            raise self._error
        if not self._rows:
            self.abort()
            raise RuntimeError("LogWriter.close(): no rows were written")
        os.replace(self._tmp, self.path)  # a link at ``path`` is replaced, its target not touched
        return self.path

    def abort(self) -> None:
        """Stop and remove the partial file (a second Ctrl-C or SIGTERM meanwhile waits until it is gone)."""
        from so3control._files import _Uninterrupted

        with _Uninterrupted():
            if self._thread.is_alive():
                self._finish()
            self._tmp.unlink(missing_ok=True)


def _rotations(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def _as_text(table, parts: int | None = None):
    """``table`` with every column cast to text as pyarrow's CSV writer casts it (the same shortest
    round-trip digits, ``nan``), the columns split between threads: the cast is most of a CSV
    log's writing (≈ 80 ms of 90 for 20,000 rows × 43 columns), pyarrow does it for one column at a
    time on one core, and it runs without the GIL. Written with ``quoting_style="none"`` the file
    is byte for byte what ``write_csv(table)`` writes (numbers need no quotes; the header is quoted
    either way)."""
    from concurrent.futures import ThreadPoolExecutor

    import pyarrow as pa
    import pyarrow.compute as pc

    def cast(cols):
        return [pc.cast(c, pa.string()) for c in cols]

    n = table.num_columns
    if parts is None:
        parts = min(n, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)
    if parts <= 1 or table.num_rows < 1000:
        return pa.table(cast(table.columns), names=table.column_names)
    bounds = [n * k // parts for k in range(parts + 1)]
    with ThreadPoolExecutor(parts) as ex:
        pieces = ex.map(cast, [table.columns[a:b] for a, b in zip(bounds, bounds[1:])])
        return pa.table([c for piece in pieces for c in piece], names=table.column_names)
