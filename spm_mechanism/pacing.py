"""The control loop's timing: one deadline per cycle, sleeping (not spinning) until it.

Everything about *when* a cycle starts lives here, apart from what the cycle does
(:func:`spm_mechanism.tracking.run`), so the scheduling can change on its own.
"""

from __future__ import annotations

from collections.abc import Callable


class Pacer:
    """Deadlines every ``period`` s from :meth:`start`; :meth:`wait` sleeps to the next one.

    A cycle whose work passes its period is an overrun: the next cycle then starts at
    once, and a loop more than a cycle behind drops the missed cycles rather than
    bursting to catch up.
    """

    def __init__(self, period: float, clock: Callable[[], float], sleep: Callable[[float], None]) -> None:
        self.period = period
        self._clock = clock
        self._sleep = sleep
        self._deadline = 0.0

    def start(self) -> float:
        """Start the clock; returns the time of the first cycle."""
        self._deadline = self._clock()
        return self._deadline

    def wait(self) -> None:
        """Sleep until the next cycle's deadline (at once if it has passed)."""
        self._deadline += self.period
        now = self._clock()
        if now < self._deadline:
            self._sleep(self._deadline - now)  # sleeping, not spinning: the I/O threads need the GIL
        elif now - self._deadline > self.period:  # more than a cycle behind: drop the missed cycles, don't burst
            self._deadline = now
