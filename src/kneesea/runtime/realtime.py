"""Real-time scheduling of the control loop's process, where the operating system allows it.

On a shared or loaded machine a 200 Hz loop (and the simulated node answering it) loses
deadlines mostly by waiting for a CPU, not by computing. Linux lets a privileged process
(root or ``CAP_SYS_NICE``) run its threads under ``SCHED_FIFO``: they then preempt every
ordinary (``SCHED_OTHER``) task, so the wake-up at a deadline and the hand-over of a CAN
frame between threads no longer queue behind other programs. :func:`realtime` applies it to
every thread of the process for the duration of a ``with`` block and restores the previous
policy afterwards; where it is not permitted (an unprivileged user, a container without the
capability, another operating system) nothing changes and the returned
:class:`RealtimeStatus` says why, so that the caller can report it.

Threads and processes started inside the block inherit the policy, so enter it once the
long start-up work (building the controller, starting a child process such as the
simulated node, which asks for itself) is done. A guard keeps a real-time process from
taking a machine: ``RLIMIT_RTTIME`` bounds the CPU time a real-time thread may use without
blocking; a thread that spins that long (a bug: the loop sleeps in every cycle) gets
``SIGXCPU``, on which the process drops back to ordinary scheduling.

Examples
--------
>>> with realtime(priority=None) as status:  # priority None: leave the scheduling alone
...     status.granted, status.reason
(False, 'not requested')
"""

from __future__ import annotations

import contextlib
import os
import resource
import signal
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import FrameType

__all__ = [
    "BACKGROUND_PRIORITY",
    "BACKGROUND_THREADS",
    "DEFAULT_PRIORITY",
    "NODE_PRIORITY",
    "RT_CPU_BUDGET_S",
    "RealtimeStatus",
    "realtime",
]

DEFAULT_PRIORITY = 20
"""``SCHED_FIFO`` priority of the control loop (1–99): above every ordinary task, below the
kernel's threaded interrupt handlers (50 by default), which carry the CAN frames."""

NODE_PRIORITY = DEFAULT_PRIORITY + 1
"""Priority of a simulated drive's process on the same machine: it answers first, as the
drive's own processor would."""

BACKGROUND_PRIORITY = 10
"""Priority of the threads that do bulk work for the loop (the telemetry writer): above
every ordinary task (so that one holding the interpreter lock is not preempted by them),
below the loop's threads. At equal ``SCHED_FIFO`` priority a thread runs until it blocks:
the writer's 10 ms of Parquet work per part then kept the CAN receive thread off the CPU,
and the cycle waited for its feedback."""

BACKGROUND_THREADS = frozenset({"kneesea-telemetry"})
"""Names of the threads :func:`realtime` runs at :data:`BACKGROUND_PRIORITY`."""

RT_CPU_BUDGET_S = 0.5
"""``RLIMIT_RTTIME`` soft limit (s): CPU time a real-time thread may use without blocking, a
hundred 200 Hz periods. The loop blocks in every cycle."""

_TASKS = Path("/proc/self/task")


@dataclass(frozen=True)
class RealtimeStatus:
    """What :func:`realtime` obtained.

    Attributes
    ----------
    granted
        The process's threads run under ``SCHED_FIFO``.
    priority
        Their priority (0 when not granted).
    threads
        How many threads were switched.
    reason
        Why it was not granted ("" when granted).
    """

    granted: bool
    priority: int
    threads: int
    reason: str

    def line(self) -> str:
        """One line for the console."""
        if self.granted:
            return f"real-time scheduling: SCHED_FIFO priority {self.priority}"
        return f"real-time scheduling: not used ({self.reason})"


def _thread_ids() -> list[int]:
    try:
        return sorted(int(p.name) for p in _TASKS.iterdir())
    except OSError:
        return [0]


def _set_all(policy: int, priority: int) -> int:
    """Set every thread of the process; the number switched. Raises OSError on the first.

    Under ``SCHED_FIFO`` the threads named in :data:`BACKGROUND_THREADS` get
    :data:`BACKGROUND_PRIORITY` (when it is lower than ``priority``)."""
    background = {t.native_id for t in threading.enumerate() if t.name in BACKGROUND_THREADS}
    count = 0
    for tid in _thread_ids():
        low = policy == os.SCHED_FIFO and tid in background and priority > BACKGROUND_PRIORITY
        param = os.sched_param(BACKGROUND_PRIORITY if low else priority)
        try:
            os.sched_setscheduler(tid, policy, param)
        except ProcessLookupError:  # the thread ended meanwhile
            continue
        count += 1
    return count


def _demote(signum: int, frame: FrameType | None) -> None:
    """SIGXCPU: a real-time thread ran too long without blocking; back to ordinary."""
    with contextlib.suppress(OSError):
        _set_all(os.SCHED_OTHER, 0)


@contextlib.contextmanager
def realtime(priority: int | None = DEFAULT_PRIORITY) -> Iterator[RealtimeStatus]:
    """Run the process's threads under ``SCHED_FIFO`` at ``priority`` inside the block.

    Every thread that exists at the start is switched; threads started inside the block
    inherit the policy. The previous policy (of the threads that still exist) is restored at
    the end.

    Parameters
    ----------
    priority
        ``SCHED_FIFO`` priority, 1–99; ``None`` leaves the scheduling as it is.

    Yields
    ------
    RealtimeStatus
        What was obtained; never raises for a refusal.
    """
    if priority is None:
        yield RealtimeStatus(False, 0, 0, "not requested")
        return
    if not 1 <= priority <= 99:
        raise ValueError(f"realtime.priority = {priority!r} is not allowed: must be 1 to 99")
    if not hasattr(os, "sched_setscheduler") or not hasattr(os, "SCHED_FIFO"):
        yield RealtimeStatus(False, 0, 0, "the operating system has no SCHED_FIFO")
        return
    previous = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    limits = resource.getrlimit(resource.RLIMIT_RTTIME)
    budget_us = round(RT_CPU_BUDGET_S * 1e6)
    hard = limits[1] if limits[1] == resource.RLIM_INFINITY else max(limits[1], budget_us)
    old_handler = None
    try:
        resource.setrlimit(resource.RLIMIT_RTTIME, (budget_us, hard))
        if threading.current_thread() is threading.main_thread():
            old_handler = signal.signal(signal.SIGXCPU, _demote)
        threads = _set_all(os.SCHED_FIFO, priority)
    except (OSError, ValueError) as exc:
        with contextlib.suppress(OSError):  # threads switched before the refusal go back
            _set_all(previous[0], previous[1])
        with contextlib.suppress(OSError, ValueError):
            resource.setrlimit(resource.RLIMIT_RTTIME, limits)
            if old_handler is not None:
                signal.signal(signal.SIGXCPU, old_handler)
        reason = (
            "not permitted: needs root or CAP_SYS_NICE"
            if isinstance(exc, PermissionError)
            else str(exc)
        )
        yield RealtimeStatus(False, 0, 0, reason)
        return
    try:
        yield RealtimeStatus(True, priority, threads, "")
    finally:
        with contextlib.suppress(OSError):
            _set_all(previous[0], previous[1])
        with contextlib.suppress(OSError, ValueError):
            resource.setrlimit(resource.RLIMIT_RTTIME, limits)
        if old_handler is not None:
            signal.signal(signal.SIGXCPU, old_handler)
