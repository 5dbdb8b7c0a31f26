"""The host watchdog: stops the drive when the control loop stalls while the bus lives.

The CANopen heartbeat is produced by a thread of the CANopen stack, so it keeps beating when
the control loop hangs — and the drive, still seeing its heartbeat, keeps the last velocity
set-point. The watchdog closes that gap: the loop :meth:`HostWatchdog.kick`\\ s it every cycle;
whoever polls it (:class:`WatchdogThread` on the real clock, a
:meth:`~kneesea.runtime.clock.SimulatedClock.call_every` timer in tests) trips it once more
than ``stall_ns`` has passed since the last kick, and the trip action stops the drive. The
limit is a time, not a number of cycles (:attr:`~kneesea.safety.SafetyLimits.max_stall_s`,
15 ms: 3 periods at 200 Hz, 15 at 1 kHz), so it means the same at every rate; with a poll
every quarter period the drive is stopped at most a quarter period after it. The loop sees :attr:`HostWatchdog.tripped` on its next cycle and latches a
``loop-stall`` safe stop.

Examples
--------
>>> stops = []
>>> wd = HostWatchdog(period_ns=5_000_000, stall_ns=15_000_000, on_trip=lambda: stops.append(1))
>>> wd.kick(0)
>>> wd.poll(14_000_000), wd.poll(15_000_001), stops
(False, True, [1])
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from kneesea.runtime.clock import Clock
from kneesea.safety.limits import SafetyLimits

__all__ = ["HostWatchdog", "WatchdogThread"]


class HostWatchdog:
    """Trips when no kick came for more than ``stall_ns``.

    Parameters
    ----------
    period_ns
        Loop period (ns); the polling thread's default interval is a quarter of it.
    stall_ns
        Time without a kick that trips it (ns): ``SafetyLimits.max_stall_s`` (see
        :meth:`for_limits`).
    on_trip
        Called once, from the polling thread, when it trips (e.g. the drive's quick stop).
    """

    def __init__(
        self, period_ns: int, *, stall_ns: int, on_trip: Callable[[], None] | None = None
    ) -> None:
        if period_ns <= 0 or stall_ns <= 0:
            raise ValueError(
                f"HostWatchdog: period_ns = {period_ns!r} and stall_ns = {stall_ns!r} must be > 0"
            )
        self.period_ns = int(period_ns)
        self.timeout_ns = int(stall_ns)
        self._on_trip = on_trip
        self._lock = threading.Lock()
        self._last_kick_ns: int | None = None
        self._armed = False
        self.tripped = False
        self.trip_time_ns: int | None = None
        self.last_kick_before_trip_ns: int | None = None
        self.trip_error: BaseException | None = None

    @classmethod
    def for_limits(
        cls, period_ns: int, limits: SafetyLimits, on_trip: Callable[[], None] | None = None
    ) -> HostWatchdog:
        """The watchdog of a loop of ``period_ns`` under ``limits`` (``max_stall_s``).

        >>> from kneesea.safety import SafetyLimits
        >>> HostWatchdog.for_limits(1_000_000, SafetyLimits()).timeout_ns
        15000000
        """
        return cls(period_ns, stall_ns=round(limits.max_stall_s * 1e9), on_trip=on_trip)

    def kick(self, now_ns: int) -> None:
        """The loop is alive at ``now_ns``; arms the watchdog."""
        with self._lock:
            self._last_kick_ns = now_ns
            self._armed = True

    def suspend(self) -> None:
        """Disarm (during a blocking restart or before the loop runs)."""
        with self._lock:
            self._armed = False

    def reset(self) -> None:
        """Clear a trip (after an explicit restart)."""
        with self._lock:
            self.tripped = False
            self.trip_time_ns = None
            self._armed = False

    def poll(self, now_ns: int) -> bool:
        """Check at ``now_ns``; trip (once) when the kick is overdue. Returns ``tripped``."""
        with self._lock:
            if self.tripped or not self._armed or self._last_kick_ns is None:
                return self.tripped
            if now_ns - self._last_kick_ns <= self.timeout_ns:
                return False
            self.tripped = True
            self.trip_time_ns = now_ns
            self.last_kick_before_trip_ns = self._last_kick_ns
        if self._on_trip is not None:
            try:
                self._on_trip()
            except BaseException as exc:  # the loop reports it; the trip itself stands
                self.trip_error = exc
        return True


class WatchdogThread:
    """Polls a :class:`HostWatchdog` on a real clock every ``poll_ns`` (a daemon thread).

    The default poll is a quarter period (at least 0.1 ms): the trip comes at most that long
    after the limit.
    """

    def __init__(self, watchdog: HostWatchdog, clock: Clock, poll_ns: int | None = None) -> None:
        self.watchdog = watchdog
        self.clock = clock
        self.poll_ns = int(
            poll_ns if poll_ns is not None else max(watchdog.period_ns // 4, 100_000)
        )
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        """Start polling."""
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="kneesea-watchdog", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop polling and join."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def _run(self) -> None:
        while not self._stop.is_set():
            self.watchdog.poll(self.clock.now_ns())
            self._stop.wait(self.poll_ns * 1e-9)
