"""The loop-stall and stale-feedback rules are times (``SafetyLimits.max_stall_s``,
``max_stale_s``, 15 ms both), the same at every rate.

At 200 Hz, 500 Hz and 1 kHz, on the simulated clock: a cycle that begins at most 15 ms after
the previous one (one late cycle, its skipped deadlines included) runs on; one that begins
later is a ``loop-stall``, and the host watchdog stops the drive once 15 ms have passed
since the last cycle began, whatever the period. The numbers of skipped deadlines below are
the closed form of 15 ms at each period, written out (not computed by the rule under test).
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from fake_rig import make_rig

from kneesea.hal import DriveState
from kneesea.runtime import HostWatchdog, RuntimeConfig, RuntimeFault, ZeroTorqueMode
from kneesea.runtime.clock import SimulatedClock
from kneesea.runtime.sensors import Zeros
from kneesea.safety import (
    Command,
    CommandKind,
    Reason,
    SafetyFeedback,
    SafetyLimits,
    Verdict,
    check,
    initial_state,
)
from kneesea.units import rpm_to_rad_s

LIM = SafetyLimits()
RATES_HZ = (200.0, 500.0, 1000.0)
# rate → (most deadlines skipped at once that run on, fewest that stop): a cycle that
# begins (skipped + 1) periods after the previous one; 15 ms is 3, 7.5 and 15 periods.
TOLERATED = {200.0: (2, 3), 500.0: (6, 7), 1000.0: (14, 15)}


def test_the_default_is_15_ms_and_a_stale_top_speed_command_stays_inside_the_margin():
    """The justification of the default (docs/safety.md): during a stall the drive runs on
    the last command, at most 8200 rpm through the 150:1 gear, 5.72 rad/s at the worm wheel;
    15 ms of it turns the wheel less than the 5° between the soft and the hard range."""
    assert LIM.max_stall_s == 0.015
    wheel_rad_s = rpm_to_rad_s(8200.0) / 150.0
    assert LIM.stall_travel_rad() == pytest.approx(0.015 * wheel_rad_s, rel=1e-12)
    margin = min(
        LIM.soft_min_knee_rad - LIM.hard_min_knee_rad, LIM.hard_max_knee_rad - LIM.soft_max_knee_rad
    )
    assert margin == pytest.approx(math.radians(5.0))
    assert LIM.stall_travel_rad() < margin < LIM.stall_travel_rad() * 1.05
    # The as-built reading turns the motor at a different gain: the limit is on the motor.
    assert LIM.for_command_gain(0.5).stall_travel_rad() == pytest.approx(LIM.stall_travel_rad())


def _fb(
    t: float, period: float, missed: int = 0, sample_time_s: float | None = None
) -> SafetyFeedback:
    return SafetyFeedback(
        time_s=t,
        sample_time_s=t if sample_time_s is None else sample_time_s,
        period_s=period,
        drive_state=DriveState.ENABLED,
        motor_angle_rad=0.0,
        knee_angle_rad=0.5,
        deflection_rad=0.0,
        current_a=0.0,
        missed_cycles=missed,
    )


def _stops_after(rate_hz: float, missed: int) -> Verdict:
    """The verdict of a cycle that began after ``missed`` skipped deadlines."""
    period = 1.0 / rate_hz
    torque0 = Command(CommandKind.TORQUE, 0.0)
    state = initial_state()
    for k in range(5):
        d, state = check(_fb(k * period, period), torque0, state, LIM)
        assert d.verdict is Verdict.OK
    d, _ = check(_fb((5 + missed) * period, period, missed), torque0, state, LIM)
    if d.verdict is Verdict.SAFE_STOP:
        assert d.reason is Reason.LOOP_STALL
        assert f"beyond {LIM.max_stall_s * 1e3:g} ms" in d.detail
    return d.verdict


@pytest.mark.parametrize("rate_hz", RATES_HZ)
def test_the_supervisor_counts_a_stall_in_time(rate_hz):
    most_ok, fewest_stop = TOLERATED[rate_hz]
    assert _stops_after(rate_hz, 1) is Verdict.OK
    assert _stops_after(rate_hz, most_ok) is Verdict.OK  # one late cycle within 15 ms
    assert _stops_after(rate_hz, fewest_stop) is Verdict.SAFE_STOP


@pytest.mark.parametrize("rate_hz", RATES_HZ)
def test_stale_feedback_is_tolerated_for_15_ms_at_every_rate(rate_hz):
    """The drive's answers stop coming (the sample stays the one of cycle 4) while the loop
    runs on time: the 15 ms after the last fresh cycle run on, the next cycle stops."""
    period = 1.0 / rate_hz
    # The most stale cycles within 15 ms: 3 × 5 ms, 7 × 2 ms (8 would be 16 ms), 15 × 1 ms.
    most_stale = {200.0: 3, 500.0: 7, 1000.0: 15}[rate_hz]
    torque0 = Command(CommandKind.TORQUE, 0.0)
    state = initial_state()
    verdicts = []
    for k in range(40):
        sample = min(k, 4) * period
        d, state = check(_fb(k * period, period, sample_time_s=sample), torque0, state, LIM)
        verdicts.append(d.verdict)
    first = verdicts.index(Verdict.SAFE_STOP)
    assert first == 4 + most_stale + 1
    assert set(verdicts[:first]) == {Verdict.OK}


@pytest.mark.parametrize("rate_hz", RATES_HZ)
def test_the_host_watchdog_trips_after_15_ms_at_every_rate(rate_hz):
    period_ns = round(1e9 / rate_hz)
    clk = SimulatedClock()
    trips: list[int] = []
    wd = HostWatchdog.for_limits(period_ns, LIM, on_trip=lambda: trips.append(clk.now_ns()))
    clk.call_every(period_ns // 4, wd.poll)
    wd.kick(clk.now_ns())
    clk.sleep_until_ns(15_000_000)  # exactly the limit: not beyond it
    assert not wd.tripped
    clk.sleep_until_ns(40_000_000)
    assert wd.tripped and len(trips) == 1
    assert 15_000_000 < trips[0] <= 15_000_000 + period_ns // 4


def _stall_run(rate_hz: float, stall_s: float):
    cfg = dataclasses.replace(RuntimeConfig(rate_hz=rate_hz), stall_injection_s=stall_s)
    rig = make_rig(rate_hz=rate_hz, walk=False, config=cfg, zeros=Zeros(referenced=True))
    t_inj = 0.2
    rig.runtime.at(t_inj, lambda rt: rt.inject(RuntimeFault.LOOP_STALL))
    result = rig.runtime.run(0.4, mode=ZeroTorqueMode())
    return rig, result, rig.sink.frame()


@pytest.mark.parametrize("rate_hz", RATES_HZ)
def test_one_late_cycle_within_15_ms_runs_on_at_every_rate(rate_hz):
    period = 1.0 / rate_hz
    most_ok = TOLERATED[rate_hz][0]
    # Resumes at the deadline (most_ok + 1) periods later: 15 ms, 14 ms, 15 ms after the start.
    rig, result, df = _stall_run(rate_hz, (most_ok + 0.7) * period)
    assert result.latched == ()
    assert not rig.watchdog.tripped
    assert rig.drive.stopped_at_s is None
    assert df.skipped_before.max() == most_ok  # the late cycle happened


@pytest.mark.parametrize("rate_hz", RATES_HZ)
def test_a_stall_beyond_15_ms_stops_the_drive_at_every_rate(rate_hz):
    period = 1.0 / rate_hz
    rig, result, df = _stall_run(rate_hz, LIM.max_stall_s + 0.3 * period)
    wd = rig.watchdog
    assert wd.tripped
    stalled_s = (wd.trip_time_ns - wd.last_kick_before_trip_ns) * 1e-9
    assert LIM.max_stall_s < stalled_s <= LIM.max_stall_s + period / 4 + 1e-9
    assert rig.drive.stopped_at_s == pytest.approx(wd.trip_time_ns * 1e-9)
    assert Reason.LOOP_STALL in result.latched
    stops = df.index[df.verdict == "safe-stop"]
    assert len(stops) and df.reasons[stops[0]].split("|")[0] == "loop-stall"


@pytest.mark.parametrize("rate_hz", RATES_HZ)
def test_overruns_in_a_row_are_a_fault_after_50_ms_at_every_rate(rate_hz):
    """Cycles each one deadline late (two periods apart): 5, 12.5 and 25 of them span 50 ms at
    200 Hz, 500 Hz and 1 kHz; the fault comes at the cycle that completes 50 ms."""
    period = 1.0 / rate_hz
    first_fault = {200.0: 5, 500.0: 13, 1000.0: 25}[rate_hz]  # overrunning cycles
    torque0 = Command(CommandKind.TORQUE, 0.0)
    state = initial_state()
    d, state = check(_fb(0.0, period), torque0, state, LIM)
    verdicts = []
    for k in range(1, 40):
        d, state = check(_fb(2 * k * period, period, missed=1), torque0, state, LIM)
        verdicts.append(d.verdict)
        if d.verdict is Verdict.SAFE_STOP:
            assert d.reason is Reason.OVERRUNS
            break
    assert len(verdicts) == first_fault
    assert set(verdicts[:-1]) == {Verdict.OK}
