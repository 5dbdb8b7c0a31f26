"""What the drive's own frames say: TPDO values, its heartbeat and its EMCY messages.

:class:`DriveLink` is updated by network callbacks on python-canopen's notifier thread and read
by the control loop; all its state sits behind one condition variable. It also tells the
cycle when both TPDOs of a SYNC have arrived. Time stamps come from the injected clock, read
on the notifier thread when a frame arrives: on hardware the host's monotonic clock; in a
lock-step session the runtime's simulated clock, which does not move on until every frame sent
has been handled (:meth:`kneesea.runtime.SimulatedClock.add_barrier`), so a frame is dated at
the simulated time it was sent at (docs/canopen.md, *Dating in lock-step*).

**Matching answers to SYNCs.** An EPOS SYNC carries no counter, but the drive answers each
SYNC with its TPDO pair (TPDO1 then TPDO2) in order, and CAN keeps that order. So the link
keeps the SYNCs sent and not yet answered (:meth:`DriveLink.arm` numbers them) and gives
each complete pair to the oldest of them, dated by that SYNC. A pair with a frame missing
(a TPDO1 after a TPDO1, or a TPDO2 alone) answers its SYNC without a sample. A late answer
— a starved node answering a backlog of SYNCs in a burst — is thus dated by its own SYNC,
never by a later one.

A SYNC whose whole answer is lost would shift every later pair by one SYNC: each read would
find its own SYNC unanswered while a pair did come, taken for an older SYNC's. A starved
node answering a backlog does that at most once (its burst drains), so when
:data:`RESYNC_READS` (4) reads in a row are like that, the newest pair is taken for the newest
SYNC's and every SYNC before it is given up (``syncs_unanswered``). The read in between
returns a sample dated too early (older than it is: the safe side for the supervisor's
checks). The case this cannot tell from a lost answer is a drive that answers every SYNC
late by more than a period: its pairs are then taken for the newest SYNC's, as fresh (the
supervisor's checks on the measurements must catch a drive that lags, as without a SYNC
counter they always had to). The rule counts reads and pairs, not time, so it behaves the
same on a simulated clock.
"""

from __future__ import annotations

import struct
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from kneesea.hal.drive import DriveFault
from kneesea.hal.epos.emcy import ERRORS_CLEARED, EmcyMessage, decode_emcy, parse_emcy_frame
from kneesea.hal.epos.od import NmtState
from kneesea.hardware.pdo import STATUS_TPDO, VELOCITY_TPDO

__all__ = ["RESYNC_READS", "DriveLink", "LinkSnapshot"]

_STATUS_BIT = 1
_VELOCITY_BIT = 2
_ALL_TPDOS = _STATUS_BIT | _VELOCITY_BIT
_EMCY_LOG_LENGTH = 64
RESYNC_READS = 4
"""Reads in a row that found their SYNC unanswered though a pair came: the older are lost.

Four, not fewer: a node that is only late (a loaded machine) can lag for a read or two with
its pairs trickling in, and a resync then would date them too late; a lost answer costs four
late reads whose samples are dated a period early (the safe side)."""


@dataclass(frozen=True)
class LinkSnapshot:
    """The drive's latest values as the host has them.

    Attributes
    ----------
    statusword, motor_counts, current_ma, velocity_rpm
        From the last complete TPDO pair (or the reads at connection).
    sample_s
        Host time at which that pair was complete (s).
    sample_sync_s
        Host time of the SYNC that produced it (s).
    active_emcy
        EMCY faults received and not cleared.
    rebooted
        A boot-up message arrived since the link was (re)started.
    nmt_state
        NMT state of the last heartbeat (None before the first).
    """

    statusword: int
    motor_counts: int
    current_ma: int
    velocity_rpm: int
    sample_s: float
    sample_sync_s: float
    active_emcy: tuple[DriveFault, ...]
    rebooted: bool
    nmt_state: int | None


class DriveLink:
    """Collects the drive's TPDOs, heartbeat and EMCY (thread-safe).

    Parameters
    ----------
    clock
        Host clock (s).
    """

    def __init__(self, clock: Callable[[], float]) -> None:
        self._clock = clock
        self._pairs_since_read = 0
        """Complete pairs matched since the last :meth:`wait_sample`."""
        self._lagging_reads = 0
        self._cond = threading.Condition()
        self._partial = 0
        self._partial_values = (0, 0, 0, 0)
        self._outstanding: deque[tuple[int, float]] = deque()  # (number, clock s) of SYNCs
        self._sent = 0
        """SYNCs numbered by :meth:`arm`."""
        self._settled = 0
        """The newest SYNC answered or given up (SYNCs settle in order)."""
        self._answered = 0
        """The newest SYNC answered by a complete pair."""
        self.pairs_unmatched = 0
        """Complete pairs that came with no SYNC outstanding (another master's SYNC)."""
        self.syncs_unanswered = 0
        """SYNCs given up: answer lost or incomplete."""
        self._sample_s = 0.0
        self._sample_sync_s = 0.0
        self._values = (0, 0, 0, 0)  # statusword, counts, mA, rpm
        self._heartbeat_s = -float("inf")
        self._nmt_state: int | None = None
        self._rebooted = False
        self._watch_reboots = False
        self._active_emcy: list[DriveFault] = []
        self._emcy_log: deque[tuple[float, EmcyMessage]] = deque(maxlen=_EMCY_LOG_LENGTH)
        self.emcy_count = 0
        """EMCY frames received (including code 0)."""

    # -- set-up -------------------------------------------------------------------------------

    def start(self, statusword: int, motor_counts: int, current_ma: int, velocity_rpm: int) -> None:
        """Seed the values read by SDO at connection; count from now for the heartbeat."""
        now = self._clock()
        with self._cond:
            self._values = (statusword, motor_counts, current_ma, velocity_rpm)
            self._sample_s = self._sample_sync_s = now
            self._heartbeat_s = max(self._heartbeat_s, now)
            self._watch_reboots = True

    def stop(self) -> None:
        """No longer treat a boot-up message as a reboot (the host is disconnecting)."""
        with self._cond:
            self._watch_reboots = False

    # -- the cycle ----------------------------------------------------------------------------

    def arm(self, sync_s: float) -> int:
        """Just before a SYNC is sent at ``sync_s`` (host clock): its number (1, 2, …)."""
        with self._cond:
            self._sent += 1
            self._outstanding.append((self._sent, sync_s))
            return self._sent

    def wait_sample(self, number: int, timeout_s: float) -> bool:
        """Wait (wall time) until SYNC ``number`` is settled; True if a complete pair answered
        it or a newer SYNC (the snapshot then holds the newest answered sample)."""
        with self._cond:
            self._cond.wait_for(lambda: self._settled >= number, timeout=timeout_s)
            came, self._pairs_since_read = self._pairs_since_read, 0
            if self._answered >= number or not came:
                self._lagging_reads = 0
                return self._answered >= number
            self._lagging_reads += 1
            if self._lagging_reads < RESYNC_READS:
                return False
            self._lagging_reads = 0
            # Answers were lost: the newest pair is the newest SYNC's (module docstring); the
            # SYNC it had been given to, and the ones up to this, are unanswered.
            while self._outstanding and self._outstanding[0][0] <= number:
                self._sample_sync_s = self._outstanding.popleft()[1]
                self.syncs_unanswered += 1
            self._answered = self._settled = number
            return True

    def heartbeat_silence_s(self) -> float:
        """Time since the drive's last heartbeat (or since :meth:`start`) (s)."""
        with self._cond:
            return self._clock() - self._heartbeat_s

    def snapshot(self) -> LinkSnapshot:
        """The current values."""
        with self._cond:
            statusword, counts, current, velocity = self._values
            return LinkSnapshot(
                statusword=statusword,
                motor_counts=counts,
                current_ma=current,
                velocity_rpm=velocity,
                sample_s=self._sample_s,
                sample_sync_s=self._sample_sync_s,
                active_emcy=tuple(self._active_emcy),
                rebooted=self._rebooted,
                nmt_state=self._nmt_state,
            )

    def clear_emcy(self) -> None:
        """Forget the active EMCY faults (after a successful fault reset)."""
        with self._cond:
            self._active_emcy.clear()

    @property
    def emcy_log(self) -> tuple[tuple[float, EmcyMessage], ...]:
        """The last EMCY frames, as (host time s, message), oldest first."""
        with self._cond:
            return tuple(self._emcy_log)

    # -- network callbacks (notifier thread) --------------------------------------------------

    def on_status_tpdo(self, can_id: int, data: Any, timestamp: float) -> None:
        """TPDO1: statusword, position, current."""
        try:
            statusword, position, current = STATUS_TPDO.unpack(data)
        except struct.error:
            return
        with self._cond:
            if self._partial & _STATUS_BIT:  # the previous pair's TPDO2 was lost
                self._settle(complete=False)
            self._partial_values = (statusword, position, current, self._partial_values[3])
            self._partial |= _STATUS_BIT

    def on_velocity_tpdo(self, can_id: int, data: Any, timestamp: float) -> None:
        """TPDO2: velocity."""
        try:
            (velocity,) = VELOCITY_TPDO.unpack(data)
        except struct.error:
            return
        with self._cond:
            self._partial_values = (*self._partial_values[:3], velocity)
            self._partial |= _VELOCITY_BIT
            self._settle(complete=self._partial == _ALL_TPDOS)

    def _settle(self, *, complete: bool) -> None:
        """A pair (complete or not) has come: it answers the oldest outstanding SYNC."""
        self._partial = 0
        now = self._clock()
        pending = self._outstanding
        if not pending:
            self.pairs_unmatched += complete
            return
        number, sync_s = pending.popleft()
        self._settled = number
        if complete:
            self._answered = number
            self._pairs_since_read += 1
            self._values = self._partial_values
            self._sample_s = now
            self._sample_sync_s = sync_s
        else:
            self.syncs_unanswered += 1
        self._cond.notify_all()

    def on_heartbeat(self, can_id: int, data: Any, timestamp: float) -> None:
        """The drive's heartbeat (0x700 + node ID); state 0 is a boot-up message."""
        if not data:
            return
        state = data[0] & 0x7F
        with self._cond:
            self._heartbeat_s = self._clock()
            self._nmt_state = state
            if state == NmtState.BOOT_UP and self._watch_reboots:
                self._rebooted = True
                self._values = (0, *self._values[1:])  # a rebooted drive is disabled

    def on_emcy(self, can_id: int, data: Any, timestamp: float) -> None:
        """An EMCY frame: code 0 clears the active faults, others add one."""
        try:
            message = parse_emcy_frame(data)
        except ValueError:
            return
        with self._cond:
            self.emcy_count += 1
            self._emcy_log.append((self._clock(), message))
            if message.code == ERRORS_CLEARED:
                self._active_emcy.clear()
            else:
                fault = decode_emcy(message.code)
                if fault not in self._active_emcy:
                    self._active_emcy.append(fault)
