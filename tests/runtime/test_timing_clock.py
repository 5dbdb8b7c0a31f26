"""Clocks, the skip-don't-burst schedule and the timing statistics."""

from __future__ import annotations

import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from kneesea.runtime import MonotonicClock, SimulatedClock, next_deadline
from kneesea.runtime.timing import CycleTiming, TimingStats, summarize


@given(
    st.integers(0, 10**9),
    st.integers(0, 10**8),
    st.integers(1, 10**7),
)
def test_next_deadline_is_the_first_grid_point_after_the_end(scheduled, work, period):
    end = scheduled + work
    nd = next_deadline(scheduled, end, period)
    assert nd.deadline_ns > end
    assert nd.deadline_ns - period <= max(end, scheduled)  # the first one, no later
    assert (nd.deadline_ns - scheduled) % period == 0
    assert nd.skipped == (nd.deadline_ns - scheduled) // period - 1


def test_on_time_cycle_skips_nothing():
    assert next_deadline(0, 4_999_999, 5_000_000).skipped == 0
    assert next_deadline(0, 5_000_000, 5_000_000).skipped == 1  # ended on the deadline: missed


def test_simulated_clock_timers_fire_at_exact_times_during_sleep_and_advance():
    clk = SimulatedClock(start_ns=100)
    seen: list[int] = []
    clk.call_every(10, seen.append)
    clk.advance_ns(25)
    clk.sleep_until_ns(150)
    clk.sleep_until_ns(120)  # in the past: no-op
    assert seen == [110, 120, 130, 140, 150]
    assert clk.now_ns() == 150
    with pytest.raises(ValueError):
        clk.advance_ns(-1)


def test_simulated_clock_waits_for_its_barriers_before_every_move_of_time():
    """Each barrier runs before time leaves a value (to a timer's time, to the deadline), sees
    the time it is leaving, and not when time stays where it is."""
    clk = SimulatedClock(start_ns=100)
    log: list[tuple[str, int]] = []
    clk.call_every(10, lambda now: log.append(("timer", now)))
    clk.add_barrier(lambda: log.append(("first", clk.now_ns())))
    clk.add_barrier(lambda: log.append(("second", clk.now_ns())))
    clk.sleep_until_ns(125)
    clk.sleep_until_ns(125)  # no move: no barrier
    clk.advance_ns(0)
    clk.sleep_until_ns(130)  # a timer due at the deadline: one move
    assert log == [
        ("first", 100),
        ("second", 100),
        ("timer", 110),
        ("first", 110),
        ("second", 110),
        ("timer", 120),
        ("first", 120),
        ("second", 120),
        ("first", 125),
        ("second", 125),
        ("timer", 130),
    ]


def test_monotonic_clock_never_returns_before_the_deadline():
    clk = MonotonicClock()
    for _ in range(20):
        deadline = clk.now_ns() + 1_000_000
        clk.sleep_until_ns(deadline)
        assert time.monotonic_ns() >= deadline
    clk.sleep_until_ns(0)  # long past: returns at once


def test_timing_stats_summary():
    stats = TimingStats(period_ns=5_000_000)
    late = [0, 100_000, 200_000, 3_000_000]
    for k, lt in enumerate(late):
        due = k * 5_000_000
        timing = CycleTiming(k, due, due + lt, due + lt + 1_000_000, 0)
        stats.add(timing, skipped_after=1 if k == 3 else 0)
    s = stats.summary()
    assert s.cycles == 4 and s.overruns == 1 and s.skipped == 1
    assert s.late_cycles == 1  # 3 ms > a quarter of 5 ms
    assert s.lateness_s.max == pytest.approx(3e-3)
    assert s.compute_s.p50 == pytest.approx(1e-3)
    assert s.interval_s.p50 == pytest.approx(5.1e-3)
    assert len(s.lines()) == 4


def test_summarize_matches_numpy_and_handles_empty():
    x = np.random.default_rng(1).exponential(size=1000)
    p = summarize(x)
    assert p.p50 == pytest.approx(np.median(x)) and p.max == x.max()
    assert np.isnan(summarize([]).p50)
