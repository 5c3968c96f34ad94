"""The loops' clock: a fixed release grid, late cycles and missed slots counted (simulated clock)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spm_mechanism.control.looptimer import LoopTimer

from ..clocks import Clock


def _run(work: list[float], period: float = 1e-3, oversleep: float = 0.0) -> tuple[LoopTimer, list[float]]:
    clock = Clock(100.0)

    def sleep(dt: float) -> None:
        clock.sleep(dt + oversleep)

    timer = LoopTimer(period, clock=clock, sleep=sleep)
    t0 = timer.start()
    starts = []
    for w in work:
        starts.append(timer.wait() - t0)
        clock.t += w
    return timer, starts


def test_cycles_that_fit_start_on_the_grid() -> None:
    timer, starts = _run([0.3e-3] * 50)
    tm = timer.timing()
    assert np.allclose(starts, np.arange(50) * 1e-3)
    assert tm.overruns == 0 and tm.missed == 0 and tm.cycles == tm.slots == 50


def test_a_long_cycle_misses_the_slots_it_spans_and_the_grid_does_not_move() -> None:
    work = [0.2e-3] * 10 + [3.4e-3] + [0.2e-3] * 10
    timer, starts = _run(work)
    tm = timer.timing()
    # cycle 10 starts at 10 ms and ends at 13.4 ms: slots 11 and 12 are missed, slot 13 runs 0.4 ms late
    assert tm.missed == 2
    assert starts[11] == pytest.approx(13.4e-3)
    assert starts[12] == pytest.approx(14e-3)  # back on the original grid
    assert tm.late == 0  # 0.4 ms late is within half a period
    assert tm.overruns == 2 and tm.slots == 23


def test_sleeping_too_long_is_an_overrun_even_when_the_work_is_short() -> None:
    # the old count (work > period) saw none of these
    timer, _ = _run([0.1e-3] * 20, oversleep=0.6e-3)
    tm = timer.timing()
    assert tm.late == 19 and tm.overruns >= 19
    assert tm.to_json()["overrun_pct"] > 90


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 5e-3), min_size=2, max_size=80), st.floats(0.0, 1.2e-3))
def test_every_slot_is_served_or_missed(work: list[float], oversleep: float) -> None:
    period = 1e-3
    timer, starts = _run(work, period, oversleep)
    tm = timer.timing()
    span = starts[-1] - starts[0]
    # every slot up to the last cycle's is either served by one cycle or missed
    assert tm.slots == round(span / period - float(tm.lateness[-1]) / period) + 1
    assert np.all(tm.lateness >= 0) and np.all(tm.lateness < period + 1e-9)
    assert np.all(np.diff(starts) >= 0)
    assert tm.overruns == tm.late + tm.missed
    js = tm.to_json()
    assert js["overrun_pct"] == pytest.approx(100 * tm.overruns / tm.slots)


def test_timing_can_leave_out_the_cycle_that_never_ran() -> None:
    timer, _ = _run([0.1e-3] * 5)
    assert timer.timing(4).cycles == 4


def test_bad_periods_are_refused() -> None:
    for p in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="period"):
            LoopTimer(p)
