"""The results directory of a sweep: its manifest, its chunk files (written atomically) and the
assembled table.

    DIR/sweep.json         the normalized spec and its digest; a different sweep is refused
    DIR/.lock              held by the one process that runs the sweep
    DIR/chunks/            trials-START-STOP.parquet, one per finished chunk
    DIR/trials.parquet     every trial, ordered by trial

Every file is written to a temporary file beside it, flushed to disk and renamed over it, with
Ctrl-C held back meanwhile, so a kill at any moment leaves whole files or none.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from so3control._files import (  # noqa: F401 (public here too)
    ManifestDir,
    atomic_write,
    atomic_write_bytes,
    atomic_write_table,
    first_difference,
    real_dir,
)
from so3control.apps.sweep.spec import FORMAT, Sweep
from so3control.exceptions import warn

CHUNK_RE = re.compile(r"^trials-(\d+)-(\d+)\.parquet$")


class ResultsDir(ManifestDir):
    """DIR of one sweep: the manifest, the chunk files and the assembled table."""

    MANIFEST = "sweep.json"
    WHAT = "sweep"

    def __init__(self, out, sweep: Sweep):
        super().__init__(out, FORMAT)
        self.sweep = sweep
        self.chunks = self.out / "chunks"

    def open(self, spec_arg: str) -> None:
        """Create or check DIR (refusing another spec's results) and lock it for this process."""
        self.open_manifest(self.sweep.digest, self.sweep.normalized(), name=self.sweep.name, spec_arg=spec_arg,
                           n_trials=self.sweep.n_trials)
        real_dir(self.out, "chunks")  # a real folder: a link named chunks is refused
        for p in list(self.chunks.glob(".*.part")) + list(self.out.glob(".*.part")):
            p.unlink(missing_ok=True)  # left by a killed run; we hold the lock

    def done_ranges(self) -> list[tuple[int, int]]:
        out = []
        for p in self.chunks.iterdir():
            m = CHUNK_RE.match(p.name)
            if m:
                out.append((int(m.group(1)), int(m.group(2))))
        return sorted(out)

    def check_chunks(self) -> list[str]:
        """Set aside every chunk file that is not this sweep's: unreadable (truncated, corrupt),
        other columns, other trials than its name says, or seeds that are not this sweep's seeds.
        Each is renamed to ``*.parquet.bad`` with a warning, so its trials are computed again.
        Returns the names set aside."""
        bad = []
        for a, b in self.done_ranges():
            path = self.chunk_path(a, b)
            why = self._chunk_problem(path, a, b)
            if why:
                path.replace(path.with_name(path.name + ".bad"))
                warn(f"{path.name} in {self.chunks} {why}; recomputing its {b - a} trial(s) "
                     f"(the file is kept as {path.name}.bad)")
                bad.append(path.name)
        return bad

    def _chunk_problem(self, path: Path, a: int, b: int) -> str | None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        if b > self.sweep.n_trials or a >= b:
            return f"holds trials {a} .. {b - 1}, not all of this sweep's 0 .. {self.sweep.n_trials - 1}"
        try:
            table = pq.read_table(path)
        except (OSError, pa.ArrowException) as e:
            return f"cannot be read ({type(e).__name__}: {' '.join(str(e).split())[:120]})"
        if not table.schema.equals(self.schema(), check_metadata=False):
            return "has other columns than this sweep's table"
        if table.column("trial").to_pylist() != list(range(a, b)):
            return f"does not hold trials {a} .. {b - 1} in order"
        if table.column("seed").to_pylist() != [self.sweep.trial_seed(k) for k in range(a, b)]:
            return "holds trials with other seeds, not this sweep's seeds"
        return None

    def chunk_path(self, a: int, b: int) -> Path:
        return self.chunks / f"trials-{a:07d}-{b:07d}.parquet"

    def missing(self) -> list[int]:
        """Trial indices without a chunk file."""
        have = np.zeros(self.sweep.n_trials, dtype=bool)
        for a, b in self.done_ranges():
            have[a:min(b, len(have))] = True
        return np.flatnonzero(~have).tolist()

    def write_chunk(self, result: dict) -> None:
        table = self.to_table(result["columns"])
        atomic_write_table(self.chunk_path(result["start"], result["stop"]), table)

    def schema(self):
        """The pyarrow schema of this sweep's table."""
        import pyarrow as pa

        types = {"int64": pa.int64(), "float64": pa.float64(), "string": pa.string(), "bool": pa.bool_()}
        return pa.schema([(n, types[t]) for n, t in self.sweep.schema()])

    def to_table(self, columns: dict):
        import pyarrow as pa

        schema = self.schema()
        return pa.table({n: pa.array(columns[n], type=schema.field(n).type) for n in schema.names}, schema=schema)

    def assemble(self):
        """All chunk files as one table ordered by trial; written to trials.parquet atomically."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        tables = [pq.read_table(self.chunk_path(a, b)) for a, b in self.done_ranges()]
        table = pa.concat_tables(tables).sort_by("trial")
        trial = table.column("trial").to_numpy()
        if not np.array_equal(trial, np.arange(self.sweep.n_trials)):
            raise RuntimeError(f"{self.chunks} does not hold every trial exactly once "
                               f"({len(trial)} rows for {self.sweep.n_trials} trials)")
        table = table.replace_schema_metadata({"so3control.sweep_digest": self.sweep.digest})
        atomic_write_table(self.out / "trials.parquet", table)
        return table
