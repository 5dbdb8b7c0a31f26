"""Injected time: the :class:`Clock` protocol, the real :class:`MonotonicClock` and a
:class:`SimulatedClock` for tests.

The loop asks a clock for ``now_ns()`` and sleeps with ``sleep_until_ns(deadline)``: an
absolute deadline, so sleeping never accumulates drift. :class:`SimulatedClock` is a small
discrete-event clock: time moves only when someone sleeps or calls :meth:`advance_ns`, and
timers registered with :meth:`SimulatedClock.call_every` fire at their exact simulated times
on the way (the host watchdog and the simulated plant use them in tests).

**Peers on other threads.** In a lock-step session the simulated EPOS and the driver's
receive thread act on the CAN frames the loop sends, on their own threads, and read this
clock (the driver dates what it receives by it). Time must not move on while they are still
at it, or what they date depends on how the OS schedules the threads. So a barrier
registered with :meth:`SimulatedClock.add_barrier` — the session's "wait until every frame
sent has been handled" — is called, and waited for, every time before simulated time moves
on: whatever a frame sent at time t causes happens at t.

Examples
--------
>>> clk = SimulatedClock()
>>> ticks = []
>>> clk.call_every(1_000_000, lambda now: ticks.append(now))
>>> clk.sleep_until_ns(3_500_000)
>>> clk.now_ns(), ticks
(3500000, [1000000, 2000000, 3000000])
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

__all__ = ["Clock", "MonotonicClock", "SimulatedClock"]


@runtime_checkable
class Clock(Protocol):
    """A monotonic clock in integer nanoseconds with an absolute-deadline sleep."""

    def now_ns(self) -> int:
        """Current time (ns, arbitrary origin, never decreasing)."""
        ...

    def sleep_until_ns(self, deadline_ns: int) -> None:
        """Return at or after ``deadline_ns`` (immediately when it has passed)."""
        ...


class MonotonicClock:
    """``time.monotonic_ns`` with a deadline-based sleep.

    ``sleep_until_ns`` sleeps in ``time.sleep`` until ``spin_ns`` before the deadline, then
    yields in short sleeps of zero length until it has passed, so the wake-up error is set by
    the scheduler, not by ``time.sleep``'s rounding, without burning a core on a shared
    machine. ``spin_ns = 0`` disables the final phase.

    Parameters
    ----------
    spin_ns
        Length of the final, yielding phase (ns) [200 µs].
    """

    def __init__(self, spin_ns: int = 200_000) -> None:
        if spin_ns < 0:
            raise ValueError(f"MonotonicClock.spin_ns = {spin_ns!r} must be >= 0")
        self._spin_ns = int(spin_ns)

    def now_ns(self) -> int:
        """``time.monotonic_ns()``."""
        return time.monotonic_ns()

    def sleep_until_ns(self, deadline_ns: int) -> None:
        """Sleep until the deadline (see the class docstring)."""
        while True:
            remaining = deadline_ns - time.monotonic_ns()
            if remaining <= 0:
                return
            if remaining > self._spin_ns:
                time.sleep((remaining - self._spin_ns) * 1e-9)
            else:
                time.sleep(0)


@dataclass
class _Timer:
    period_ns: int
    next_ns: int
    callback: Callable[[int], object]


class SimulatedClock:
    """Simulated time for tests: moves only by sleeping or :meth:`advance_ns`.

    Parameters
    ----------
    start_ns
        Initial time (ns).
    """

    def __init__(self, start_ns: int = 0) -> None:
        self._now = int(start_ns)
        self._timers: list[_Timer] = []
        self._barriers: list[Callable[[], object]] = []

    def now_ns(self) -> int:
        """Current simulated time (ns)."""
        return self._now

    def call_every(
        self, period_ns: int, callback: Callable[[int], object], *, first_ns: int | None = None
    ) -> None:
        """Call ``callback(now_ns)`` every ``period_ns`` of simulated time.

        The first call is at ``first_ns`` (default: one period from now).
        """
        if period_ns <= 0:
            raise ValueError(f"SimulatedClock.call_every: period_ns = {period_ns!r} must be > 0")
        start = self._now + period_ns if first_ns is None else int(first_ns)
        self._timers.append(_Timer(int(period_ns), start, callback))

    def add_barrier(self, barrier: Callable[[], object]) -> None:
        """Call ``barrier()`` (blocking) every time before simulated time moves on.

        It returns once what happened at the current simulated time on other threads is
        over (the module docstring); the barriers run on the thread that moves the time, in
        the order they were added, and not when a sleep or advance leaves the time where it
        is.
        """
        self._barriers.append(barrier)

    def advance_ns(self, duration_ns: int) -> None:
        """Let ``duration_ns`` of simulated time pass (e.g. a cycle's compute time or a stall)."""
        if duration_ns < 0:
            raise ValueError(f"SimulatedClock.advance_ns: duration_ns = {duration_ns!r} < 0")
        self._run_until(self._now + int(duration_ns))

    def sleep_until_ns(self, deadline_ns: int) -> None:
        """Advance to ``deadline_ns`` (no-op when it has passed)."""
        if deadline_ns > self._now:
            self._run_until(int(deadline_ns))

    def _run_until(self, end_ns: int) -> None:
        while self._timers:
            timer = min(self._timers, key=lambda t: t.next_ns)
            if timer.next_ns > end_ns:
                break
            self._move_to(timer.next_ns)
            timer.next_ns += timer.period_ns
            timer.callback(self._now)
        self._move_to(end_ns)

    def _move_to(self, t_ns: int) -> None:
        if t_ns > self._now:
            for barrier in self._barriers:
                barrier()
            self._now = t_ns
