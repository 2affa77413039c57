"""A progress line for long jobs: done / total, samples per second and the ETA, redrawn in
place on a terminal and printed every `every_s` seconds otherwise (logs stay readable)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


def _clock(s: float) -> str:
    s = max(int(s), 0)
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}"


class Progress:
    """Counts finished jobs and their samples. `skipped` jobs (already done on a resume)
    count as done but not towards the rate."""

    def __init__(self, total: int, skipped: int = 0, label: str = "scenarios",
                 stream: TextIO | None = None, every_s: float = 10.0):
        self.total, self.done, self.fresh = total, skipped, 0
        self.samples = 0
        self.label = label
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.every_s = every_s
        self.t0 = time.perf_counter()
        self._last = -1e9

    def line(self) -> str:
        dt = max(time.perf_counter() - self.t0, 1e-9)
        left = self.total - self.done
        eta = dt / self.fresh * left if self.fresh else float("nan")
        width = 24
        fill = int(width * self.done / max(self.total, 1))
        return (f"[{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} {self.label} "
                f"| {self.samples} samples, {self.samples / dt:.1f} samples/s | "
                f"elapsed {_clock(dt)} ETA {_clock(eta) if eta == eta else '?'}")

    def update(self, samples: int) -> None:
        """One more job finished with `samples` samples."""
        self.done += 1
        self.fresh += 1
        self.samples += samples
        now = time.perf_counter()
        if self.tty:
            self.stream.write("\r" + self.line())
            self.stream.flush()
        elif now - self._last >= self.every_s or self.done == self.total:
            self.stream.write(self.line() + "\n")
            self._last = now

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")


__all__ = ["Progress"]
