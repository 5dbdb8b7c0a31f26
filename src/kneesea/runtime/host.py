"""What the machine did to a real-time run: the hypervisor's steal time, and the waits of the
``SCHED_FIFO`` threads in a scheduler trace.

``SCHED_FIFO`` orders the threads of one (virtual) machine; it cannot make a hypervisor run a
virtual CPU. On the project's 2-core VM the stops of ``kneesea run`` under load
(``loop-stall``, ``feedback-stale``) came from the host taking the virtual CPUs away: in a
``perf sched`` trace both CPUs show no event at all, not even the 250 Hz tick, for 13 ms
while a ``SCHED_FIFO`` thread was runnable, and the guest accounted 1.2 ms of CPU time to the
task it "ran" meanwhile (``docs/runtime.md``, "What the runtime needs from the machine").
The guest kernel counts that stolen time (``CONFIG_PARAVIRT_TIME_ACCOUNTING``): per CPU in
``/proc/stat`` (:func:`parse_proc_stat`, :func:`steal_fraction`) and, excluded, in the
``runtime`` of each ``sched_stat_runtime`` event (:func:`fifo_waits`).

Everything here is pure: it parses the text it is given (``/proc/stat``; the output of
``perf script -F time,cpu,event,trace`` on a ``perf sched record -a`` trace); the shells are
``bench/soak.py`` and ``bench/rt_trace.py``.

Examples
--------
>>> a = parse_proc_stat("cpu  100 0 50 800 0 0 0 50 0 0")
>>> b = parse_proc_stat("cpu  200 0 100 1600 0 0 0 100 0 0")
>>> round(steal_fraction(a, b), 4)
0.05
"""

from __future__ import annotations

import bisect
import itertools
import re
from collections.abc import Iterable
from dataclasses import dataclass

__all__ = [
    "CpuTimes",
    "FifoWait",
    "SchedEvent",
    "VcpuGap",
    "fifo_waits",
    "parse_perf_script",
    "parse_proc_stat",
    "steal_fraction",
    "vcpu_gaps",
]

_RT_PRIO_LIMIT = 100
"""Kernel priorities below 100 are real-time (``SCHED_FIFO`` priority p is 99 − p)."""


@dataclass(frozen=True)
class CpuTimes:
    """The machine's aggregate CPU times from ``/proc/stat`` (clock ticks, ``USER_HZ``).

    Attributes
    ----------
    total
        All time: user, nice, system, idle, iowait, irq, softirq and steal.
    steal
        Time the hypervisor ran something else while a virtual CPU wanted to run.
    """

    total: int
    steal: int


def parse_proc_stat(text: str) -> CpuTimes:
    """The aggregate ``cpu`` line of ``/proc/stat`` (``guest`` times are inside ``user``)."""
    for line in text.splitlines():
        fields = line.split()
        if fields and fields[0] == "cpu":
            values = [int(v) for v in fields[1:9]]  # user … steal
            if len(values) < 8:
                break
            return CpuTimes(total=sum(values), steal=values[7])
    raise ValueError("/proc/stat: no aggregate 'cpu' line with a steal column")


def steal_fraction(before: CpuTimes, after: CpuTimes) -> float:
    """Stolen / all CPU time between two readings (0 when no time passed)."""
    span = after.total - before.total
    return (after.steal - before.steal) / span if span > 0 else 0.0


@dataclass(frozen=True)
class SchedEvent:
    """One scheduler trace event.

    Attributes
    ----------
    time_s
        Trace time (s).
    cpu
        CPU that recorded it.
    name
        ``sched_switch``, ``sched_waking``, ``sched_migrate_task``, ``sched_stat_runtime``, …
    fields
        Its ``key=value`` fields (``sched_switch``'s ``prev_*`` and ``next_*`` together).
    """

    time_s: float
    cpu: int
    name: str
    fields: dict[str, str]


_EVENT = re.compile(r"\s*\[(\d+)\]\s+([\d.]+):\s+sched:(\w+):\s*(.*)")
_FIELD = re.compile(r"(\w+)=(\S+)")


def parse_perf_script(lines: Iterable[str]) -> list[SchedEvent]:
    """Events of ``perf script -F time,cpu,event,trace``, in time order; other lines skipped."""
    out = []
    for line in lines:
        m = _EVENT.match(line)
        if m:
            fields = dict(_FIELD.findall(m[4].replace("==>", " ")))
            out.append(SchedEvent(float(m[2]), int(m[1]), m[3], fields))
    out.sort(key=lambda e: e.time_s)
    return out


@dataclass(frozen=True)
class VcpuGap:
    """A stretch in which a CPU (or, with ``cpu`` None, every CPU) recorded no event at all.

    On a busy CPU the scheduler tick alone records one every 1/HZ: a longer gap is time the
    virtual CPU did not run."""

    start_s: float
    duration_s: float
    cpu: int | None


def vcpu_gaps(events: list[SchedEvent], threshold_s: float) -> list[VcpuGap]:
    """Gaps longer than ``threshold_s``, per CPU and across all CPUs (``cpu`` None)."""
    out: list[VcpuGap] = []
    by_cpu: dict[int | None, list[float]] = {None: [e.time_s for e in events]}
    for e in events:
        by_cpu.setdefault(e.cpu, []).append(e.time_s)
    for cpu, ts in by_cpu.items():
        for a, b in itertools.pairwise(ts):
            if b - a > threshold_s:
                out.append(VcpuGap(a, b - a, cpu))
    return sorted(out, key=lambda g: g.start_s)


@dataclass(frozen=True)
class FifoWait:
    """A real-time thread runnable but not running for longer than the threshold.

    Attributes
    ----------
    start_s, end_s
        When it became runnable (woken or preempted) and when it ran (s).
    tid
        The thread.
    cpu
        The CPU it was queued on (its last wake-up target or migration).
    accounted_s
        CPU time the guest accounted on that CPU over the wait (``sched_stat_runtime``).
    """

    start_s: float
    end_s: float
    tid: int
    cpu: int
    accounted_s: float

    @property
    def wait_s(self) -> float:
        """How long it waited (s)."""
        return self.end_s - self.start_s

    @property
    def stolen_s(self) -> float:
        """Wall time of the wait the guest did not account on its CPU: the hypervisor's."""
        return max(self.wait_s - self.accounted_s, 0.0)


def _accounted(reports: list[tuple[float, float]], t0: float, t1: float) -> float:
    """CPU time accounted in (t0, t1]: each report covers the time since the one before it,
    clipped to the window; the share of the next report after t1 covers the tail."""
    times = [t for t, _ in reports]
    a, b = bisect.bisect_right(times, t0), bisect.bisect_right(times, t1)
    total, prev = 0.0, t0
    for t, r in reports[a:b]:
        total += min(r, t - prev)
        prev = t
    if b < len(reports) and t1 > prev:
        t_next, r_next = reports[b]
        total += min(t1 - prev, r_next * (t1 - prev) / (t_next - prev))
    return total


def fifo_waits(events: list[SchedEvent], threshold_s: float) -> list[FifoWait]:
    """Every wait longer than ``threshold_s`` of a real-time thread (kernel priority < 100),
    with the CPU time the guest accounted meanwhile on the CPU it was queued on."""
    reports: dict[int, list[tuple[float, float]]] = {}
    running: dict[int, str] = {}  # cpu -> tid
    since: dict[str, float] = {}
    queued: dict[str, int] = {}
    found: list[tuple[float, float, str, int]] = []
    for e in events:
        f = e.fields
        if e.name == "sched_stat_runtime":
            reports.setdefault(e.cpu, []).append((e.time_s, int(f["runtime"]) * 1e-9))
        elif e.name == "sched_waking" and int(f["prio"]) < _RT_PRIO_LIMIT:
            if f["pid"] not in running.values():  # woken while still on its CPU: no wait
                since.setdefault(f["pid"], e.time_s)
                queued[f["pid"]] = int(f["target_cpu"])
        elif e.name == "sched_migrate_task" and f["pid"] in since:
            queued[f["pid"]] = int(f["dest_cpu"])
        elif e.name == "sched_switch":
            prev = f["prev_pid"]
            if not f["prev_state"].startswith("R"):
                since.pop(prev, None)
            elif int(f["prev_prio"]) < _RT_PRIO_LIMIT:  # preempted: runnable from now
                since.setdefault(prev, e.time_s)
                queued[prev] = e.cpu
            nxt = f["next_pid"]
            if nxt in since:
                t0 = since.pop(nxt)
                if e.time_s - t0 > threshold_s:
                    found.append((t0, e.time_s, nxt, queued.get(nxt, e.cpu)))
            running[e.cpu] = nxt
    return [
        FifoWait(t0, t1, int(tid), cpu, _accounted(reports.get(cpu, []), t0, t1))
        for t0, t1, tid, cpu in found
    ]
