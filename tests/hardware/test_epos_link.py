"""DriveLink: TPDO pairs matched to the outstanding SYNCs in order (no CAN: frames by hand)."""

from __future__ import annotations

import struct

from kneesea.hardware.link import RESYNC_READS, DriveLink

PERIOD = 0.005


class Clock:
    def __init__(self) -> None:
        self.t_s = 0.0

    def __call__(self) -> float:
        return self.t_s


def _pair(link: DriveLink, counts: int, *, tpdo1: bool = True, tpdo2: bool = True) -> None:
    if tpdo1:
        link.on_status_tpdo(0x181, struct.pack("<HiH", 0x0337, counts, 0), 0.0)
    if tpdo2:
        link.on_velocity_tpdo(0x281, struct.pack("<i", counts), 0.0)


def _link() -> tuple[DriveLink, Clock]:
    clock = Clock()
    link = DriveLink(clock)
    link.start(0x0337, 0, 0, 0)
    return link, clock


def test_each_pair_answers_the_oldest_outstanding_sync_and_is_dated_by_it():
    link, clock = _link()
    a = link.arm(0.0)
    clock.t_s = 0.002
    b = link.arm(0.002)  # a second SYNC before the first one's answer (a late pair)
    clock.t_s = 0.003
    _pair(link, 10)
    assert link.wait_sample(a, 0.0) and not link.wait_sample(b, 0.0)
    snap = link.snapshot()
    assert (snap.motor_counts, snap.sample_sync_s, snap.sample_s) == (10, 0.0, 0.003)
    _pair(link, 20)
    assert link.wait_sample(b, 0.0)
    assert (link.snapshot().motor_counts, link.snapshot().sample_sync_s) == (20, 0.002)
    assert link.syncs_unanswered == 0 and link.pairs_unmatched == 0


def test_a_backlog_answered_in_a_burst_is_dated_sync_by_sync():
    """A starved node answers three SYNCs at once: each pair is its own SYNC's."""
    link, clock = _link()
    numbers = []
    for k in range(3):
        clock.t_s = k * PERIOD
        numbers.append(link.arm(k * PERIOD))
    clock.t_s = 2 * PERIOD + 0.003
    for k in range(3):
        _pair(link, 100 + k)
        assert link.wait_sample(numbers[k], 0.0)
        assert (link.snapshot().motor_counts, link.snapshot().sample_sync_s) == (
            100 + k,
            k * PERIOD,
        )
    assert link.syncs_unanswered == 0


def test_after_a_lost_answer_the_reads_lag_then_the_pairs_are_matched_again():
    """Lost answer: each next pair is taken for the SYNC before its own, and the reads are
    late with it (dated a period early, the safe side); after RESYNC_READS such reads the
    newest pair is the newest SYNC's and the older SYNCs are given up."""
    link, clock = _link()
    a = link.arm(0.0)  # its answer never comes
    assert not link.wait_sample(a, 0.0)
    for k in range(1, RESYNC_READS):
        clock.t_s = k * PERIOD
        n = link.arm(k * PERIOD)
        _pair(link, 30 + k)
        assert not link.wait_sample(n, 0.0)
        assert (link.snapshot().motor_counts, link.snapshot().sample_sync_s) == (
            30 + k,
            (k - 1) * PERIOD,
        )
    clock.t_s = RESYNC_READS * PERIOD
    n = link.arm(RESYNC_READS * PERIOD)
    _pair(link, 40)
    assert link.wait_sample(n, 0.0)
    assert (link.snapshot().motor_counts, link.snapshot().sample_sync_s) == (
        40,
        RESYNC_READS * PERIOD,
    )
    assert link.syncs_unanswered == 1
    clock.t_s = (RESYNC_READS + 1) * PERIOD
    d = link.arm(clock.t_s)
    _pair(link, 41)
    assert link.wait_sample(d, 0.0) and link.snapshot().sample_sync_s == clock.t_s


def test_a_late_burst_is_not_taken_for_lost_answers():
    """A starved node: one read finds only part of the backlog answered; the next finds the
    rest: no pair is moved to a newer SYNC."""
    link, _ = _link()
    numbers = [link.arm(0.0), link.arm(PERIOD)]
    _pair(link, 1)
    assert not link.wait_sample(numbers[1], 0.0)  # one lagging read
    numbers.append(link.arm(2 * PERIOD))
    _pair(link, 2)
    _pair(link, 3)
    assert link.wait_sample(numbers[2], 0.0)
    assert (link.snapshot().motor_counts, link.snapshot().sample_sync_s) == (3, 2 * PERIOD)
    assert link.syncs_unanswered == 0


def test_a_pair_with_a_frame_missing_answers_its_sync_without_a_sample():
    link, _ = _link()
    a = link.arm(0.0)
    _pair(link, 40, tpdo2=False)  # TPDO2 lost …
    b = link.arm(0.001)
    _pair(link, 50, tpdo2=False)  # … the next TPDO1 closes the first pair, incomplete
    assert not link.wait_sample(a, 0.0)
    assert link.snapshot().motor_counts == 0  # the seeded sample stays
    _pair(link, 50, tpdo1=False)
    assert link.wait_sample(b, 0.0)
    assert (link.snapshot().motor_counts, link.syncs_unanswered) == (50, 1)
    c = link.arm(0.002)
    _pair(link, 60, tpdo1=False)  # a TPDO2 alone
    assert not link.wait_sample(c, 0.0)
    assert (link.snapshot().motor_counts, link.syncs_unanswered) == (50, 2)


def test_a_pair_with_no_sync_outstanding_is_counted_and_not_taken():
    link, _ = _link()
    _pair(link, 70)
    assert (link.snapshot().motor_counts, link.pairs_unmatched) == (0, 1)
