"""Real-time scheduling where permitted (kneesea.runtime.realtime): granted, refused, restored."""

from __future__ import annotations

import os
import resource
import threading

import pytest

from kneesea.runtime import realtime as rt
from kneesea.runtime.realtime import RealtimeStatus, realtime

linux = pytest.mark.skipif(not hasattr(os, "SCHED_FIFO"), reason="needs SCHED_FIFO (Linux)")


def _policy() -> tuple[int, int]:
    return os.sched_getscheduler(0), os.sched_getparam(0).sched_priority


def test_none_leaves_the_scheduling_alone():
    before = _policy() if hasattr(os, "sched_getscheduler") else None
    with realtime(None) as status:
        assert status == RealtimeStatus(False, 0, 0, "not requested")
        if before is not None:
            assert _policy() == before
    assert "not used (not requested)" in status.line()


@pytest.mark.parametrize("priority", [0, 100, -3])
def test_a_priority_outside_1_to_99_is_refused(priority):
    with pytest.raises(ValueError, match="1 to 99"), realtime(priority):
        pass


@linux
def test_refused_by_the_os_it_says_why_and_changes_nothing(monkeypatch):
    def refuse(*args: object) -> None:
        raise PermissionError(1, "Operation not permitted")

    before = _policy()
    limits = resource.getrlimit(resource.RLIMIT_RTTIME)
    monkeypatch.setattr(rt.os, "sched_setscheduler", refuse)
    with realtime(10) as status:
        assert not status.granted and status.priority == 0
        assert status.reason == "not permitted: needs root or CAP_SYS_NICE"
        assert _policy() == before
    assert resource.getrlimit(resource.RLIMIT_RTTIME) == limits
    assert status.line() == (
        "real-time scheduling: not used (not permitted: needs root or CAP_SYS_NICE)"
    )


@linux
def test_granted_every_thread_runs_fifo_inside_and_ordinary_after():
    before = _policy()
    limits = resource.getrlimit(resource.RLIMIT_RTTIME)
    seen: list[int] = []
    with realtime(7) as status:
        if not status.granted:
            pytest.skip(f"this machine refuses SCHED_FIFO: {status.reason}")
        assert status.priority == 7 and status.threads >= 1
        assert _policy() == (os.SCHED_FIFO, 7)
        assert resource.getrlimit(resource.RLIMIT_RTTIME)[0] == round(rt.RT_CPU_BUDGET_S * 1e6)
        t = threading.Thread(target=lambda: seen.append(os.sched_getscheduler(0)))
        t.start()
        t.join()
        assert status.line() == "real-time scheduling: SCHED_FIFO priority 7"
    assert seen == [os.SCHED_FIFO]  # a thread started inside inherits the policy
    assert _policy() == before
    assert resource.getrlimit(resource.RLIMIT_RTTIME) == limits


@linux
def test_the_telemetry_writer_runs_below_the_loop():
    """The bulk-work thread gets the background priority: at equal SCHED_FIFO priority it
    would keep the CAN receive thread off the CPU for its whole Parquet part."""
    go = threading.Event()
    seen: list[int] = []

    def writer() -> None:
        go.wait()
        seen.append(os.sched_getparam(0).sched_priority)

    t = threading.Thread(target=writer, name="kneesea-telemetry")
    t.start()
    with realtime(20) as status:
        go.set()
        t.join()
        if not status.granted:
            pytest.skip(f"this machine refuses SCHED_FIFO: {status.reason}")
        assert _policy() == (os.SCHED_FIFO, 20)
    assert seen == [rt.BACKGROUND_PRIORITY]


@linux
def test_every_thread_of_the_process_is_switched_the_writer_lower(monkeypatch):
    """All threads that exist at the start, those started before the block included (the
    watchdog, a CAN receive thread, the writer): each gets the policy, the writer the
    background priority, and each gets the previous policy back at the end. The calls are
    recorded, not made: the scheduling of this process does not change."""
    go = threading.Event()
    started = threading.Barrier(3)

    def idle() -> None:
        started.wait()
        go.wait()

    threads = [
        threading.Thread(target=idle, name="kneesea-telemetry"),
        threading.Thread(target=idle, name="can-receive"),
    ]
    for t in threads:
        t.start()
    started.wait()
    calls: list[tuple[int, int, int]] = []
    monkeypatch.setattr(
        rt.os, "sched_setscheduler", lambda tid, pol, p: calls.append((tid, pol, p.sched_priority))
    )
    try:
        tids = {int(p.name) for p in rt._TASKS.iterdir()}
        before = _policy()
        with realtime(20) as status:
            assert status.granted and status.threads == len(tids)
            entered = list(calls)
        writer = threads[0].native_id
        assert {c[0] for c in entered} == tids and len(entered) == len(tids)
        assert {(tid, pol, p) for tid, pol, p in entered} == {
            (tid, os.SCHED_FIFO, rt.BACKGROUND_PRIORITY if tid == writer else 20) for tid in tids
        }
        restored = calls[len(entered) :]
        assert {c[0] for c in restored} == tids
        assert {(pol, p) for _, pol, p in restored} == {before}
    finally:
        go.set()
        for t in threads:
            t.join()
