"""The control loops' clock: cycles released on a fixed grid, and an honest count of overruns.

A loop at ``rate`` Hz releases cycle ``k`` at ``r_k = t0 + k T`` (``T = 1 / rate``); the grid
never moves.  The cycle for slot ``k`` starts at ``s_k >= r_k`` and is ``s_k - r_k`` late.

* A cycle more than ``tolerance`` late (half a period by default) is **late**.
* When the loop falls a whole period or more behind, the slots it can no longer serve in
  time are **missed**: the next cycle serves the latest released slot instead of bursting
  through the backlog (a burst would send servo goals meant for the past).
* **Overruns** are late cycles plus missed slots, out of all slots the run spanned; so a loop
  that "runs at 1 kHz" with 1 % overruns served 99 % of its 1 ms slots within 0.5 ms.

(The loops once counted as an overrun a cycle whose own *work* passed its period: that misses
cycles that start late because the process was not scheduled or slept too long, and the
slots skipped after them.)

Waiting: ``time.sleep`` until ``spin`` seconds before the release, then a busy wait for the
rest; ``spin=0`` sleeps the whole way (the default: on a 2-core machine the busy wait takes a
core from the simulators and the mocap thread; with SCHED_FIFO a sleep already wakes within
tens of microseconds).  :func:`tighten_timer_slack` lowers the kernel's timer slack (50 us
for normal threads) so a plain sleep ends closer to its deadline.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: Busy-wait before each release (s) and whether to freeze the garbage collector's view of
#: the objects alive when a loop starts (module settings so a bench can compare variants).
DEFAULT_SPIN = 0.0
FREEZE_GC = True


@dataclass(frozen=True, slots=True)
class LoopTiming:
    """What a loop's clock saw (seconds unless named otherwise).

    ``starts`` are the cycles' start times, ``lateness`` each cycle's delay past its release;
    ``slots`` counts the release slots the run spanned (``cycles + missed``).
    """

    period: float
    tolerance: float
    starts: np.ndarray
    lateness: np.ndarray
    missed: int

    @property
    def cycles(self) -> int:
        return int(len(self.starts))

    @property
    def slots(self) -> int:
        return self.cycles + self.missed

    @property
    def late(self) -> int:
        return int(np.sum(self.lateness > self.tolerance))

    @property
    def overruns(self) -> int:
        return self.late + self.missed

    def to_json(self) -> dict[str, float | int | None]:
        """Rate (Hz), overruns (count and %), period and lateness percentiles (ms)."""
        dt = np.diff(self.starts)
        span = float(self.starts[-1] - self.starts[0]) + self.period if self.cycles else 0.0

        def ms(a: np.ndarray, q: float) -> float | None:
            return float(np.percentile(a, q) * 1e3) if len(a) else None

        return {
            "rate_hz": float(self.cycles / span) if span > 0 else None,
            "slots": self.slots,
            "overruns": self.overruns,
            "overrun_pct": float(100.0 * self.overruns / self.slots) if self.slots else 0.0,
            "late_cycles": self.late,
            "missed_slots": self.missed,
            "overrun_tolerance_ms": self.tolerance * 1e3,
            "period_p50_ms": ms(dt, 50),
            "period_p99_ms": ms(dt, 99),
            "period_max_ms": float(dt.max() * 1e3) if len(dt) else None,
            "late_p50_ms": ms(self.lateness, 50),
            "late_p99_ms": ms(self.lateness, 99),
            "late_max_ms": float(self.lateness.max() * 1e3) if self.cycles else None,
        }


class LoopTimer:
    """Releases a loop's cycles on a fixed grid (see the module docstring).

    Usage::

        timer = LoopTimer(1.0 / rate, clock=clock, sleep=sleep)
        t0 = timer.start()            # slot 0 is released at t0
        while ...:
            start = timer.wait()      # waits for the next release
            ...                       # the cycle's work
        timing = timer.timing(cycles_run)

    Parameters
    ----------
    period : seconds between releases.
    clock, sleep : the loop's clock and sleep (a simulated clock works: nothing spins on it).
    spin : busy-wait this long before each release instead of sleeping (real clock only).
    tolerance : a cycle later than this is an overrun; default half a period.
    capacity : cycles to preallocate (more are appended).
    """

    def __init__(
        self,
        period: float,
        *,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        spin: float = 0.0,
        tolerance: float | None = None,
        capacity: int = 0,
    ) -> None:
        if not (period > 0 and math.isfinite(period)):
            raise ValueError(f"loop period {period} s must be positive")
        if spin < 0 or (tolerance is not None and tolerance < 0):
            raise ValueError(f"spin {spin} s and tolerance {tolerance} s must be >= 0")
        self.period = float(period)
        self.tolerance = 0.5 * self.period if tolerance is None else float(tolerance)
        self._clock, self._sleep = clock, sleep
        # Spinning on a simulated clock would never end: only the real sleep gets a busy wait.
        self._spin = float(spin) if sleep is time.sleep else 0.0
        self._starts = [0.0] * capacity
        self._late = [0.0] * capacity
        self._n = 0
        self._missed = 0
        self._slot = -1
        self._frozen = False
        self.t0: float | None = None

    def start(self, at: float | None = None) -> float:
        """Start the grid now (slot 0 is released at once), or at ``at`` on the clock (slot 0 released then: a
        loop phased to another stream, :func:`spm_mechanism.control.tracking.mocap_phased_start`); returns ``t0``."""
        self.t0 = self._clock() if at is None else float(at)
        self._slot = -1
        return self.t0

    def wait(self) -> float:
        """Wait for the next slot's release and return the cycle's start time (on ``clock``)."""
        clock = self._clock
        if self.t0 is None:
            self.start()
        assert self.t0 is not None
        k = self._slot + 1
        release = self.t0 + k * self.period
        now = clock()
        if now < release:
            ahead = release - now - self._spin
            if ahead > 0:
                self._sleep(ahead)
            now = clock()
            while now < release and self._spin:  # the last stretch, busy
                now = clock()
        if now - release >= self.period:
            # A period or more behind: serve the latest released slot, count the rest missed.
            j = max(k, int((now - self.t0) / self.period))
            self._missed += j - k
            k, release = j, self.t0 + j * self.period
        self._slot = k
        return self._record(now, max(0.0, now - release))

    def _record(self, start: float, late: float) -> float:
        n = self._n
        if n < len(self._starts):
            self._starts[n], self._late[n] = start, late
        else:
            self._starts.append(start)
            self._late.append(late)
        self._n = n + 1
        return start

    def timing(self, cycles: int | None = None) -> LoopTiming:
        """The first ``cycles`` cycles (default all: a loop that stops after :meth:`wait` passes its count).

        Also gives the garbage collector back what :func:`for_loop` froze.
        """
        if self._frozen:
            gc.unfreeze()
            self._frozen = False
        n = self._n if cycles is None else min(int(cycles), self._n)
        return LoopTiming(self.period, self.tolerance, np.array(self._starts[:n]), np.array(self._late[:n]), self._missed)


def tighten_timer_slack(ns: int = 1) -> bool:
    """Set this thread's timer slack to ``ns`` (Linux ``prctl(PR_SET_TIMERSLACK)``); False where unsupported.

    Normal threads get 50 us of slack: every ``time.sleep`` may end that much late, a
    twentieth of a 1 kHz period.  Real-time threads have none already.
    """
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return bool(libc.prctl(29, ctypes.c_ulong(ns), 0, 0, 0) == 0)  # 29: PR_SET_TIMERSLACK
    except (OSError, AttributeError):
        return False


def for_loop(period: float, clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep,
             capacity: int = 0) -> LoopTimer:  # fmt: skip
    """A :class:`LoopTimer` for a control loop, with the process set up for it (real clock only).

    Lowers the timer slack (sleeps end closer to their release) and, with :data:`FREEZE_GC`,
    collects once and freezes what is alive (the model, the trajectory, the imports) so the
    collections the loop's own garbage triggers scan only that garbage, not the whole heap.
    """
    timer = LoopTimer(period, clock=clock, sleep=sleep, spin=DEFAULT_SPIN, capacity=capacity)
    if sleep is time.sleep:
        tighten_timer_slack()
        if FREEZE_GC and not gc.get_freeze_count():
            gc.collect()
            gc.freeze()
            timer._frozen = True  # undone by timing(), the loop's last call
    return timer
