"""Fixed-rate scheduling without burst catch-up, and per-cycle timing statistics.

Cycle k is due at ``t0 + k P``. When a cycle ends after the next deadline (an *overrun*), the
schedule skips to the first deadline still in the future and counts the deadlines it
skipped: the loop never runs a burst of back-to-back cycles to catch up (each would act on
stale data and hammer the bus). On the project's shared machines a plain Python 1 kHz loop
was measured late by a median 0.1 ms but a p99 of 94 ms, so overruns are normal events:
counted, logged, and judged by the supervisor.

Examples
--------
A cycle due at 10 ms with a 5 ms period that ends at 27 ms skips the deadlines at 15, 20
and 25 ms and runs next at 30 ms:

>>> next_deadline(scheduled_ns=10_000_000, end_ns=27_000_000, period_ns=5_000_000)
NextDeadline(deadline_ns=30000000, skipped=3)
>>> s = summarize([0.1e-3, 0.2e-3, 0.3e-3, 5e-3])
>>> round(s.p50 * 1e3, 2), round(s.max * 1e3, 2)
(0.25, 5.0)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

__all__ = [
    "CycleTiming",
    "NextDeadline",
    "Percentiles",
    "TimingStats",
    "TimingSummary",
    "next_deadline",
    "summarize",
]


class NextDeadline(NamedTuple):
    """Where the schedule goes after a cycle.

    Attributes
    ----------
    deadline_ns
        Start time of the next cycle (ns).
    skipped
        Deadlines skipped because the cycle ended after them (0 when on time).
    """

    deadline_ns: int
    skipped: int


def next_deadline(scheduled_ns: int, end_ns: int, period_ns: int) -> NextDeadline:
    """The next cycle's deadline after a cycle due at ``scheduled_ns`` ended at ``end_ns``."""
    if period_ns <= 0:
        raise ValueError(f"next_deadline: period_ns = {period_ns!r} must be > 0")
    nxt = scheduled_ns + period_ns
    if end_ns < nxt:
        return NextDeadline(nxt, 0)
    skipped = (end_ns - nxt) // period_ns + 1
    return NextDeadline(nxt + skipped * period_ns, int(skipped))


@dataclass(frozen=True)
class CycleTiming:
    """Timing of one cycle.

    Attributes
    ----------
    index
        Cycle number since the start (counting skipped deadlines, so time = index × P).
    scheduled_ns
        When the cycle was due (ns, clock time).
    start_ns
        When it started (ns).
    end_ns
        When its work ended (ns), before the sleep.
    skipped_before
        Deadlines skipped just before this cycle (the previous cycle overran).
    """

    index: int
    scheduled_ns: int
    start_ns: int
    end_ns: int
    skipped_before: int

    @property
    def lateness_s(self) -> float:
        """Start − due (s): the wake-up jitter."""
        return (self.start_ns - self.scheduled_ns) * 1e-9

    @property
    def compute_s(self) -> float:
        """Work time of the cycle (s)."""
        return (self.end_ns - self.start_ns) * 1e-9


@dataclass(frozen=True)
class Percentiles:
    """Median, 99th percentile and maximum of a sample (same unit as the sample)."""

    p50: float
    p99: float
    max: float


def summarize(values: Sequence[float] | np.ndarray) -> Percentiles:
    """p50/p99/max of ``values`` (NaN for an empty sample)."""
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return Percentiles(float("nan"), float("nan"), float("nan"))
    p50, p99 = np.percentile(a, [50.0, 99.0])
    return Percentiles(float(p50), float(p99), float(a.max()))


@dataclass(frozen=True)
class TimingSummary:
    """What a run's timing was.

    Attributes
    ----------
    rate_hz
        Nominal rate (Hz).
    cycles
        Cycles run.
    skipped
        Deadlines skipped in total.
    overruns
        Cycles after which at least one deadline was skipped.
    late_cycles
        Cycles that started later than ``late_threshold_s``.
    late_threshold_s
        The lateness counted as late (s): a quarter of the period.
    lateness_s, compute_s, interval_s
        Percentiles of start − due, of the work time, and of the time between cycle starts (s).
    """

    rate_hz: float
    cycles: int
    skipped: int
    overruns: int
    late_cycles: int
    late_threshold_s: float
    lateness_s: Percentiles
    compute_s: Percentiles
    interval_s: Percentiles

    def lines(self) -> list[str]:
        """Human-readable summary, one statistic per line."""

        def ms(p: Percentiles) -> str:
            return f"p50 {p.p50 * 1e3:.3f} ms, p99 {p.p99 * 1e3:.3f} ms, max {p.max * 1e3:.3f} ms"

        return [
            f"rate {self.rate_hz:g} Hz, {self.cycles} cycles, {self.overruns} overruns, "
            f"{self.skipped} deadlines skipped, {self.late_cycles} late (> "
            f"{self.late_threshold_s * 1e3:.2f} ms)",
            f"lateness  {ms(self.lateness_s)}",
            f"compute   {ms(self.compute_s)}",
            f"interval  {ms(self.interval_s)}",
        ]


@dataclass
class TimingStats:
    """Accumulates :class:`CycleTiming` records (a thin, mutable shell around arrays)."""

    period_ns: int
    lateness_ns: list[int] = field(default_factory=list)
    compute_ns: list[int] = field(default_factory=list)
    start_ns: list[int] = field(default_factory=list)
    skipped: int = 0
    overruns: int = 0

    def add(self, timing: CycleTiming, skipped_after: int) -> None:
        """Record one cycle and the deadlines skipped after it."""
        self.record(timing.scheduled_ns, timing.start_ns, timing.end_ns, skipped_after)

    def record(self, scheduled_ns: int, start_ns: int, end_ns: int, skipped_after: int) -> None:
        """:meth:`add` from the times themselves (ns; the loop's call, no record built)."""
        self.lateness_ns.append(start_ns - scheduled_ns)
        self.compute_ns.append(end_ns - start_ns)
        self.start_ns.append(start_ns)
        self.skipped += skipped_after
        self.overruns += skipped_after > 0

    def summary(self) -> TimingSummary:
        """Statistics so far."""
        late_ns = np.asarray(self.lateness_ns, dtype=float)
        threshold = 0.25 * self.period_ns
        return TimingSummary(
            rate_hz=1e9 / self.period_ns,
            cycles=len(self.lateness_ns),
            skipped=self.skipped,
            overruns=self.overruns,
            late_cycles=int(np.sum(late_ns > threshold)),
            late_threshold_s=threshold * 1e-9,
            lateness_s=summarize(late_ns * 1e-9),
            compute_s=summarize(np.asarray(self.compute_ns, dtype=float) * 1e-9),
            interval_s=summarize(np.diff(np.asarray(self.start_ns, dtype=float)) * 1e-9),
        )
