"""The machine's share of a real-time run (kneesea.runtime.host): steal from /proc/stat, vCPU
gaps and SCHED_FIFO waits in a scripted scheduler trace."""

from __future__ import annotations

import pytest

from kneesea.runtime.host import (
    CpuTimes,
    VcpuGap,
    fifo_waits,
    parse_perf_script,
    parse_proc_stat,
    steal_fraction,
    vcpu_gaps,
)

PROC_STAT = """cpu  2883914 4044066 796845 1365940 17876 0 24098 40877 0 0
cpu0 1441957 2022033 398422 682970 8938 0 12049 20438 0 0
intr 1 2 3
"""


def test_proc_stat_sums_the_eight_times_and_takes_the_eighth_as_steal():
    t = parse_proc_stat(PROC_STAT)
    assert t == CpuTimes(total=2883914 + 4044066 + 796845 + 1365940 + 17876 + 24098 + 40877,
                         steal=40877)  # fmt: skip
    assert steal_fraction(t, t) == 0.0
    later = CpuTimes(t.total + 1000, t.steal + 30)
    assert steal_fraction(t, later) == pytest.approx(0.03)


def test_proc_stat_without_a_cpu_line_is_refused():
    with pytest.raises(ValueError, match="no aggregate 'cpu' line"):
        parse_proc_stat("intr 1 2 3\n")


def _switch(cpu: int, t: float, prev: tuple[str, int, int, str], nxt: tuple[str, int, int]) -> str:
    return (
        f"[{cpu:03d}] {t:.6f}:       sched:sched_switch: prev_comm={prev[0]} prev_pid={prev[1]} "
        f"prev_prio={prev[2]} prev_state={prev[3]} ==> next_comm={nxt[0]} next_pid={nxt[1]} "
        f"next_prio={nxt[2]}"
    )


def _waking(cpu: int, t: float, pid: int, prio: int, target: int) -> str:
    return (
        f"[{cpu:03d}] {t:.6f}:       sched:sched_waking: comm=python pid={pid} prio={prio} "
        f"target_cpu={target:03d}"
    )


def _runtime(cpu: int, t: float, pid: int, ns: int) -> str:
    return f"[{cpu:03d}] {t:.6f}: sched:sched_stat_runtime: comm=x pid={pid} runtime={ns} [ns]"


# The 13 ms stop of the 2026-12-25 trace, reduced: the loop (FIFO 20, kernel prio 79) is woken
# onto cpu0, which runs an ordinary task (prio 120) and records nothing for 13 ms; when it
# comes back it accounts 1.2 ms to that task. cpu1 runs a FIFO 21 thread (prio 78) throughout
# and reports its run time every 4 ms.
STOLEN = [
    _switch(0, 10.000000, ("python", 50, 79, "S"), ("burner", 60, 120)),
    _waking(1, 10.000500, 50, 79, 0),
    _runtime(1, 10.004000, 70, 4_000_000),
    _runtime(1, 10.008000, 70, 4_000_000),
    _runtime(1, 10.012000, 70, 4_000_000),
    _runtime(0, 10.013500, 60, 1_200_000),
    _switch(0, 10.013500, ("burner", 60, 120, "R"), ("python", 50, 79)),
    "some other line perf prints",
]


def test_a_wait_on_a_cpu_that_did_not_run_is_stolen():
    events = parse_perf_script(STOLEN)
    assert len(events) == 7 and [e.time_s for e in events] == sorted(e.time_s for e in events)
    (w,) = fifo_waits(events, threshold_s=2e-3)
    assert (w.tid, w.cpu) == (50, 0)
    assert w.wait_s == pytest.approx(13.0e-3)
    assert w.accounted_s == pytest.approx(1.2e-3)  # the one report, shorter than the wait
    assert w.stolen_s == pytest.approx(11.8e-3)
    gaps = vcpu_gaps(events, threshold_s=5e-3)
    assert gaps == [VcpuGap(10.0, pytest.approx(13.5e-3), 0)]  # cpu1 reports every 4 ms


def test_a_wait_behind_a_higher_real_time_thread_is_not_stolen():
    """The same wait, but cpu0 ran a FIFO 21 thread (prio 78) and accounted all of it."""
    lines = [
        _switch(0, 10.000000, ("python", 50, 79, "S"), ("node", 70, 78)),
        _waking(1, 10.000500, 50, 79, 0),
        _runtime(0, 10.004000, 70, 4_000_000),
        _runtime(0, 10.008000, 70, 4_000_000),
        _runtime(0, 10.012000, 70, 4_000_000),
        _runtime(0, 10.013500, 70, 1_500_000),
        _switch(0, 10.013500, ("node", 70, 78, "S"), ("python", 50, 79)),
    ]
    (w,) = fifo_waits(parse_perf_script(lines), threshold_s=2e-3)
    assert w.wait_s == pytest.approx(13.0e-3)
    assert w.stolen_s == pytest.approx(0.0, abs=1e-9)
    assert vcpu_gaps(parse_perf_script(lines), threshold_s=5e-3) == []


def test_short_waits_ordinary_threads_and_wakeups_of_a_running_thread_are_not_waits():
    lines = [
        _switch(0, 1.0, ("idle", 0, 120, "S"), ("python", 50, 79)),
        _waking(1, 1.001, 50, 79, 0),  # still on cpu0: ttwu of a running thread
        _waking(1, 1.002, 61, 120, 1),  # an ordinary thread
        _switch(1, 1.010, ("a", 62, 120, "R"), ("b", 61, 120)),
        _switch(0, 1.020, ("python", 50, 79, "S"), ("idle", 0, 120)),
        _waking(1, 1.030, 50, 79, 0),
        _switch(0, 1.0305, ("idle", 0, 120, "S"), ("python", 50, 79)),  # 0.5 ms: short
    ]
    assert fifo_waits(parse_perf_script(lines), threshold_s=2e-3) == []
