"""A progress bar for long runs (sweeps, comparison suites, tuning): done, rate, time left.

tqdm draws it (a bar on a terminal; a line every ``line_interval`` seconds otherwise, so logs stay
short); ``advance`` also counts integration steps, shown as steps per second.
"""

from __future__ import annotations

import sys

from tqdm import tqdm


def note(line: str, stream=None) -> None:
    """Print ``line`` on ``stream`` (default stderr) on a line of its own, also while a bar is drawn
    on it (in this process or, forked, in its parent): the bar goes on below it."""
    stream = sys.stderr if stream is None else stream
    print(("\n" if Progress.drawn else "") + line, file=stream, flush=True)


class Progress:
    """Items done, their rate, steps per second and time left, on ``stream`` (default stderr).

    workers: the time left from the runs' own seconds (``advance(..., seconds=)``), run by this many
    workers side by side, instead of tqdm's from the time elapsed, which counts the compiles of the
    first runs (a cold ``compare`` showed 1:28:48 left for a minute's work)."""

    drawn = 0  # bars drawn and not closed (``note``)

    def __init__(self, total: int, done: int = 0, stream=None, line_interval: float = 30.0, unit: str = "trials",
                 workers: int | None = None):
        stream = sys.stderr if stream is None else stream
        tty = bool(getattr(stream, "isatty", lambda: False)())
        self.steps = 0
        self._workers, self._runs, self._run_seconds = workers, 0, 0.0
        fmt = None if workers is None else "{l_bar}{bar}| {n_fmt}/{total_fmt}{unit} [{elapsed}{postfix}]"
        Progress.drawn += 1
        self._bar = tqdm(total=total, initial=done, file=stream, unit=f" {unit}", dynamic_ncols=True,
                         mininterval=0.2 if tty else line_interval, ascii=not tty, smoothing=0.1, bar_format=fmt)

    @property
    def done(self) -> int:
        return self._bar.n

    def advance(self, items: int, steps: int, seconds: float | None = None) -> None:
        """``items`` more done, of ``steps`` integration steps; ``seconds``: the wall time their runs
        took, None for runs that compiled their loop (left out of the time left, with ``workers``)."""
        self.steps += steps
        if seconds is not None:
            self._runs, self._run_seconds = self._runs + items, self._run_seconds + seconds
        elapsed = self._bar.format_dict["elapsed"]
        postfix = [f"{self.steps / elapsed / 1e3:,.0f}k steps/s"] if elapsed > 0 else []
        if self._workers is not None and self._runs:
            left = (self._bar.total - self._bar.n - items) * self._run_seconds / self._runs / self._workers
            postfix.append(f"ETA {tqdm.format_interval(left)}")
        if postfix:
            self._bar.set_postfix_str(", ".join(postfix), refresh=False)
        self._bar.update(items)

    def close(self) -> None:
        if not self._bar.disable:  # once
            Progress.drawn -= 1
        self._bar.close()
