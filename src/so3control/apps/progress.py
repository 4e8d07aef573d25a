"""A progress bar for long runs (sweeps, comparison suites, tuning): done, rate, time left.

tqdm draws it (a bar on a terminal; a line every ``line_interval`` seconds otherwise, so logs stay
short); ``advance`` also counts integration steps, shown as steps per second.
"""

from __future__ import annotations

import sys

from tqdm import tqdm


class Progress:
    """Items done, their rate, steps per second and time left, on ``stream`` (default stderr)."""

    def __init__(self, total: int, done: int = 0, stream=None, line_interval: float = 30.0, unit: str = "trials"):
        stream = sys.stderr if stream is None else stream
        tty = bool(getattr(stream, "isatty", lambda: False)())
        self.steps = 0
        self._bar = tqdm(total=total, initial=done, file=stream, unit=f" {unit}", dynamic_ncols=True,
                         mininterval=0.2 if tty else line_interval, ascii=not tty, smoothing=0.1)

    @property
    def done(self) -> int:
        return self._bar.n

    def advance(self, items: int, steps: int) -> None:
        self.steps += steps
        elapsed = self._bar.format_dict["elapsed"]
        if elapsed > 0:
            self._bar.set_postfix_str(f"{self.steps / elapsed / 1e3:,.0f}k steps/s", refresh=False)
        self._bar.update(items)

    def close(self) -> None:
        self._bar.close()
