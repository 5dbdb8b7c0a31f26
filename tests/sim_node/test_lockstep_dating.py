"""Lock-step: what the driver receives is dated by the simulated time it was sent at, whatever
the threads' scheduling (the simulated clock waits for the bus to settle before it moves on).

The interleaving that made two runs differ is forced here: the simulated node answers each
SYNC only once the loop is about to move the simulated clock on (it has entered the clock's
barrier) — before the barrier existed, only once the clock had moved. The driver dates a TPDO
pair, and an EMCY, when it arrives (:mod:`kneesea.hardware.link`); they must carry the time of
the SYNC that made the node send them.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import can
import pytest
from node_support import PERIOD_S, lock_step_drive_config, unique_channel

from kneesea.hal import DriveFeedback
from kneesea.hal.epos.emcy import HEARTBEAT_CONSUMER_EMCY, EmcyMessage
from kneesea.hardware import CanBusConfig, CycleMode, EposDrive
from kneesea.hardware.faults import FEEDBACK_LATE
from kneesea.runtime import SimulatedClock
from kneesea.sim.epos_faults import FrameKind, SimFault
from kneesea.sim.epos_loopback_plant import LoopbackPlant
from kneesea.sim.epos_node import SimulatedEpos, SimulatedEposConfig, TimingMode
from kneesea.sim.virtual_can import INTERFACE, wait_until_settled

PERIOD_NS = round(PERIOD_S * 1e9)
_HOLD_LIMIT_S = 5.0  # wall; only a broken barrier would reach it


class _AnswersAtTheLastMoment(LoopbackPlant):
    """A plant whose SYNC step waits until ``may_go()`` (the node answers after it)."""

    def __init__(self) -> None:
        super().__init__()
        self.may_go: Callable[[], bool] | None = None
        self.steps_held = 0
        """Steps that waited for ``may_go()`` (it was false when the step came)."""
        self.steps_let_go = 0
        """Steps taken with ``may_go()`` true."""

    def advance(self, duration_s: float) -> None:
        may_go = self.may_go
        if may_go is not None:
            if not may_go():
                self.steps_held += 1
            end = time.monotonic() + _HOLD_LIMIT_S
            while not may_go() and time.monotonic() < end:
                time.sleep(1e-4)
            self.steps_let_go += may_go()
        super().advance(duration_s)


@dataclass
class _Session:
    """What a pipelined lock-step session of :func:`_pipelined` saw."""

    syncs: list[float]
    """Host time of each cycle's pipelined SYNC (s)."""
    feedbacks: list[DriveFeedback]
    """Each cycle's read (of the SYNC sent the cycle before)."""
    node_start_s: float
    """The node's time before the first of these SYNCs; each adds a period (s)."""
    emcy_log: tuple[tuple[float, EmcyMessage], ...]
    """The driver's EMCY log (host time s)."""
    node_emcy: tuple[tuple[float, int], ...]
    """The node's (node time s)."""
    plant: _AnswersAtTheLastMoment


def _pipelined(
    cycles: int, before: dict[int, Callable[[SimulatedEpos, EposDrive], object]], **config: float
) -> _Session:
    """``cycles`` runtime-like cycles (read, set-point and the next SYNC, sleep to the next
    period) on a SimulatedClock whose barrier waits for the bus to settle; ``before[k]`` acts
    at the start of cycle k; ``config``: driver settings."""
    channel = unique_channel()
    clock = SimulatedClock(start_ns=10 * PERIOD_NS)
    at_barrier = threading.Event()

    def barrier() -> None:  # the lock-step session's (kneesea.rig.session.SimSession.settle)
        at_barrier.set()
        assert wait_until_settled(channel, _HOLD_LIMIT_S)
        at_barrier.clear()

    clock.add_barrier(barrier)
    plant = _AnswersAtTheLastMoment()
    node = SimulatedEpos(
        plant,
        SimulatedEposConfig(timing=TimingMode.LOCK_STEP, sync_period_s=PERIOD_S),
        channel=channel,
    )
    drive = EposDrive(
        CanBusConfig(interface=INTERFACE, channel=channel),
        lock_step_drive_config(cycle_mode=CycleMode.PIPELINED, **config),
        clock=lambda: clock.now_ns() * 1e-9,
    )
    syncs: list[float] = []
    feedbacks = []
    with node, drive:
        drive.enable()
        drive.read_feedback()  # its own SYNC, answered at once
        node_s = node.time_s
        sync_ns = [clock.now_ns()]
        # From here on the node answers a SYNC only once the loop is at the clock's barrier
        # (without the barrier: once the clock has moved on).
        plant.may_go = lambda: at_barrier.is_set() or clock.now_ns() > sync_ns[0]
        for k in range(cycles):
            if k in before:
                before[k](node, drive)
            sync_ns[0] = clock.now_ns()
            syncs.append(sync_ns[0] * 1e-9)
            drive.send_velocity(50.0)  # RPDO, then the next SYNC (pipelined)
            clock.sleep_until_ns(sync_ns[0] + PERIOD_NS)
            feedbacks.append(drive.read_feedback())
        return _Session(syncs, feedbacks, node_s, drive.emcy_log, node.emcy_log, plant)


def test_samples_and_emcy_are_dated_at_their_sync_when_the_node_answers_last() -> None:
    # the node's heartbeat consumer times out 150 ms after the host stops its heartbeat: EMCY
    run = _pipelined(60, {20: lambda node, drive: drive.stop_heartbeat()})
    assert run.plant.steps_let_go == 60 * 5  # every SYNC answered at the last moment (5 steps)
    for k, fb in enumerate(run.feedbacks):  # each read collects the SYNC sent a period earlier
        assert fb.timestamp_s == run.syncs[k], k
        assert fb.sample_age_s == pytest.approx(PERIOD_S, abs=1e-12)
    (t_node,) = [t for t, code in run.node_emcy if code == HEARTBEAT_CONSUMER_EMCY]
    j = round((t_node - run.node_start_s) / PERIOD_S) - 1  # the SYNC whose step raised it
    assert 20 < j < 60
    dated = [t for t, msg in run.emcy_log if msg.code == HEARTBEAT_CONSUMER_EMCY]
    assert dated == [run.syncs[j]]


def test_a_late_pair_is_dated_when_it_comes_and_aged_from_its_own_sync() -> None:
    """TPDOs held back two periods: the pair of SYNC k comes with the step of SYNC k + 2 and is
    dated then (its arrival), while its age counts from SYNC k: late, as it is."""
    late = frozenset({FrameKind.TPDO})
    run = _pipelined(
        8,
        {
            3: lambda node, drive: node.inject(
                SimFault.LATE_FRAMES, delay_s=2 * PERIOD_S, kinds=late
            )
        },
        feedback_timeout_s=0.02,
    )
    fbs, syncs = run.feedbacks, run.syncs
    for k in range(3):
        assert fbs[k].timestamp_s == syncs[k] and FEEDBACK_LATE not in fbs[k].faults
    for k in (3, 4):  # nothing came: the last sample again, older by a period each time
        assert FEEDBACK_LATE in fbs[k].faults
        assert fbs[k].timestamp_s == syncs[2]
        assert fbs[k].sample_age_s == pytest.approx((k - 1) * PERIOD_S, abs=1e-12)
    for k in (5, 6, 7):  # the pair of SYNC k - 2 (sent in cycle k - 3), dated at SYNC k
        assert FEEDBACK_LATE in fbs[k].faults
        assert fbs[k].timestamp_s == syncs[k]
        assert fbs[k].sample_age_s == pytest.approx(3 * PERIOD_S, abs=1e-12)


def test_a_bus_that_does_not_settle_is_counted_and_said(monkeypatch, caplog) -> None:
    """SimSession.settle gives up after SETTLE_LIMIT_S (a receiver that stopped reading):
    counted, and said (execute_run puts it in the run's notes)."""
    from kneesea.rig import session as rig_session
    from kneesea.sim.virtual_can import FastVirtualBus

    channel = unique_channel()
    monkeypatch.setattr(rig_session, "SETTLE_LIMIT_S", 0.01)
    sess = rig_session.SimSession(None, None, None, None, channel, True)  # type: ignore[arg-type]
    with FastVirtualBus(channel) as sender, FastVirtualBus(channel):  # the second never reads
        sess.settle()
        assert sess.unsettled == 0
        sender.send(can.Message(arbitration_id=0x80, data=b"", is_extended_id=False))
        sess.settle()
    assert sess.unsettled == 1
    assert "not settled" in caplog.text
