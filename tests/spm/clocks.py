"""A simulated clock for loop tests: time moves only when the loop sleeps or a test moves it."""

from __future__ import annotations


class Clock:
    """``clock()`` reads the time; ``clock.sleep(dt)`` and ``clock.t += dt`` move it."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += max(dt, 0.0)
