"""PID controller with the integral averaged over a fixed frame buffer (as the paper's)."""

from __future__ import annotations

from collections import deque

from expert.config import PIDGains


class PID:
    """u = kp * e + ki * mean(e over the last `buffer` frames) + kd * (e - e_prev)."""

    def __init__(self, gains: PIDGains):
        self.g = gains
        self.window: deque[float] = deque(maxlen=gains.buffer)

    def step(self, error: float) -> float:
        prev = self.window[-1] if self.window else error
        self.window.append(error)
        integral = sum(self.window) / len(self.window)
        return self.g.kp * error + self.g.ki * integral + self.g.kd * (error - prev)

    def copy(self) -> PID:
        other = PID(self.g)
        other.window.extend(self.window)
        return other
