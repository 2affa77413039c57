"""PID controller with the integral averaged over a fixed frame buffer (as the paper's)."""

from __future__ import annotations

from collections import deque

from expert.config import PIDGains


class PID:
    """u = kp * e + ki * mean(e over the last `buffer` frames) + kd * (e - e_prev)."""

    def __init__(self, gains: PIDGains):
        self.g = gains
        self.window: deque[float] = deque(maxlen=gains.buffer)
        self.total = 0.0  # running sum of the window

    def step(self, error: float) -> float:
        w = self.window
        prev = w[-1] if w else error
        if len(w) == w.maxlen:
            self.total -= w[0]
        w.append(error)
        self.total += error
        g = self.g
        return g.kp * error + g.ki * self.total / len(w) + g.kd * (error - prev)

    def copy(self) -> PID:
        other = PID(self.g)
        other.window.extend(self.window)
        other.total = self.total
        return other
