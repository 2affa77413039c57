"""A watchdog on the driver's calls, as the leaderboard's agent watchdog: a call (the driver's
reset, which sets a leaderboard agent up, or one step) that takes longer than the timeout is
interrupted with `DriverTimeout`, which the route runner scores as the leaderboard scores an
agent that crashed.

It uses the interval timer (SIGALRM), so it works in the main thread of a process (the
route runner's, or a pool worker's) and in nothing else: elsewhere the calls run unwatched.
A call blocked inside C code without returning to Python is interrupted when it returns.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

LEADERBOARD_TIMEOUT_S = 300.0  # the leaderboard's --timeout default (agent setup and steps)


class DriverTimeout(RuntimeError):
    """The driver did not return in time."""


class Watchdog:
    """Arms the timer around each watched call; `close` puts the old SIGALRM handler back.
    timeout_s None or <= 0: no watchdog."""

    def __init__(self, timeout_s: float | None):
        self.timeout_s = timeout_s if timeout_s and timeout_s > 0 else None
        self.what = ""
        self._old = None
        if self.timeout_s and threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGALRM, self._expired)
        else:
            self.timeout_s = None

    def _expired(self, signum, frame) -> None:
        raise DriverTimeout(f"{self.what} took longer than {self.timeout_s:g} s")

    @contextmanager
    def watch(self, what: str) -> Iterator[None]:
        """Run the block under the timeout; `what` names the call in the error."""
        if self.timeout_s is None:
            yield
            return
        self.what = what
        signal.setitimer(signal.ITIMER_REAL, self.timeout_s)
        try:
            yield
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0.0)

    def close(self) -> None:
        if self._old is not None:
            signal.signal(signal.SIGALRM, self._old)
            self._old = None


__all__ = ["LEADERBOARD_TIMEOUT_S", "DriverTimeout", "Watchdog"]
