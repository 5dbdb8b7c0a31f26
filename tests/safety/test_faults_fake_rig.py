"""End to end, on the fake rig (simulated time): inject each fault, assert its pass criterion.

The rig: ``FakeDrive`` (tests/runtime/fake_rig.py) — a plant with backlash, spring and a
person walking the normal gait — under the real :class:`kneesea.runtime.Runtime`, its
supervisor, torque loop, host watchdog and telemetry rows. Every test calibrates, walks in a
mode, injects one fault in the fast part of the swing and reads the criterion off the rows
the runtime logged and the commands the drive received.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fake_rig import make_rig

from kneesea.runtime import (
    CalibrationRequiredError,
    ConstantTorque,
    RuntimeFault,
    TorqueMode,
    ZeroTorqueMode,
)
from kneesea.safety import SafetyLimits

LIM = SafetyLimits()
PERIOD = 0.005
WALK = 3.0
T_INJ = WALK + 0.65 * 2.2  # 65 % of the cycle: fast swing


def walk_and_inject(name: str, *, mode=None, until: float = T_INJ + 1.0, runtime_fault=None):
    rig = make_rig(walk_start_s=WALK)
    if runtime_fault is not None:
        rig.runtime.at(T_INJ, lambda rt: rt.inject(runtime_fault))
    elif name:
        rig.runtime.at(T_INJ, lambda rt: rig.drive.inject(name))
    result = rig.runtime.run(until, mode=mode or ZeroTorqueMode(), calibrate=True)
    df = rig.sink.frame()
    return rig, result, df


def first_stop_row(df):
    stops = df.index[df.verdict == "safe-stop"]
    return None if len(stops) == 0 else int(stops[0])


def row_at(df, t):
    return int(np.searchsorted(df.t_s.to_numpy(), t - 1e-9))


def assert_no_motion_sent_after(rig, t):
    assert [v for (ts, v) in rig.drive.sent if ts > t + 1e-9 and v != 0.0] == []


def test_healthy_walk_runs_without_a_stop():
    _rig, result, df = walk_and_inject("", until=WALK + 2 * 2.2)
    assert result.latched == ()
    assert set(df.verdict) == {"ok"}
    assert df.calibrated.iloc[-1]


# --------------------------------------------------------------------- set-point faults


def test_torque_spike_is_clamped_and_slew_limited_never_sent_beyond_the_limit():
    _rig, result, df = walk_and_inject("", runtime_fault=RuntimeFault.TORQUE_SPIKE)
    spike = df[(df.t_s >= T_INJ) & (df.t_s <= T_INJ + 0.1)]
    assert (spike.torque_request_nm > 90).all()
    assert (spike.verdict == "clamp").all()
    sp = df.torque_setpoint_nm.dropna().to_numpy()
    assert np.abs(sp).max() <= LIM.torque_limit_nm + 1e-9
    assert np.abs(np.diff(sp)).max() <= LIM.torque_slew_nm_per_s * PERIOD + 1e-9
    assert result.latched == ()  # clamping is not a fault


def test_nan_setpoint_is_rejected_in_the_same_cycle_and_never_sent():
    rig, _result, df = walk_and_inject("", runtime_fault=RuntimeFault.NAN_SETPOINT)
    k = first_stop_row(df)
    assert k == row_at(df, T_INJ)
    assert df.reasons[k] == "setpoint-not-finite"
    assert math.isnan(df.motor_velocity_cmd_rad_s[k])
    assert_no_motion_sent_after(rig, T_INJ)  # FakeDrive also raises on a non-finite set-point


# ------------------------------------------------------------------------ knee motion


def test_soft_range_no_torque_pushes_further_out():
    """−4 N m of extension on the hanging leg: driven to −5°, then the torque is removed."""
    rig = make_rig(walk=False)
    result = rig.runtime.run(6.0, mode=TorqueMode(ConstantTorque(-4.0)), calibrate=True)
    df = rig.sink.frame()
    beyond = df[df.calibrated & (df.knee_angle_rad < LIM.soft_min_knee_rad)]
    assert len(beyond) > 0, "the torque should drive the knee past the soft limit"
    assert (beyond.torque_setpoint_nm >= 0.0).all()
    assert df.knee_angle_rad.min() > LIM.hard_min_knee_rad
    assert result.latched == ()


def test_hyperextension_beyond_the_hard_range_stops_within_one_cycle():
    rig, _result, df = walk_and_inject("hyperextension", until=T_INJ + 1.5)
    outside = df.index[df.calibrated & (df.knee_angle_rad < LIM.hard_min_knee_rad)]
    assert len(outside) > 0
    k = first_stop_row(df)
    assert k == int(outside[0])
    assert df.reasons[k] == "hard-range"
    assert_no_motion_sent_after(rig, df.t_s[k])


def test_overspeed_stops_within_two_cycles():
    rig, _result, df = walk_and_inject("overspeed")
    hist = np.array(rig.drive.history)
    fast = hist[np.abs(hist[:, 2]) > LIM.max_knee_speed_rad_s]
    assert len(fast) > 0
    t_fast = fast[0, 0]
    k = first_stop_row(df)
    assert df.reasons[k] == "overspeed"
    # The first cycle that can see it reads feedback after t_fast; stop at most one later.
    assert df.t_s[k] <= t_fast + 2 * PERIOD + 1e-9


# ---------------------------------------------------------------------- link and loop


def test_bus_unplug_host_reports_it_and_drive_stops_on_heartbeat_timeout():
    rig, result, df = walk_and_inject("bus-unplug")
    k = first_stop_row(df)
    assert k == row_at(df, T_INJ) + 1 or k == row_at(df, T_INJ)
    assert df.reasons[k] == "link-lost" and not df.link_ok[k]
    assert any("link lost" in e for _, e in result.events)
    assert rig.drive.stopped_at_s is not None
    assert rig.drive.stopped_at_s - T_INJ <= 3 * 0.05 + 0.001


def test_host_kill_drive_stops_on_heartbeat_timeout():
    """(Fake-rig version: the drive double's consumer time-out; see the sim-node test.)"""
    rig, _result, _df = walk_and_inject("", until=T_INJ)
    rig.drive.inject("host-kill")  # the host is gone: no more cycles, no heartbeat
    rig.clock.advance_ns(300_000_000)
    rig.drive.advance()
    assert rig.drive.stopped_at_s is not None
    assert rig.drive.stopped_at_s - T_INJ <= 3 * 0.05 + 0.001
    assert any(f.name == "heartbeat_lost" for f in rig.drive.faults)


def test_loop_stall_host_watchdog_stops_the_drive_within_three_missed_cycles():
    rig, _result, df = walk_and_inject("", runtime_fault=RuntimeFault.LOOP_STALL)
    wd = rig.watchdog
    assert wd.tripped
    last_kick = wd.last_kick_before_trip_ns * 1e-9
    # Stopped before the fourth missed deadline (3 periods + the quarter-period poll).
    assert wd.trip_time_ns * 1e-9 - last_kick <= 3.25 * PERIOD + 1e-9
    assert rig.drive.stopped_at_s == pytest.approx(wd.trip_time_ns * 1e-9)
    k = first_stop_row(df)
    assert df.reasons[k].split("|")[0] == "loop-stall"


def test_repeated_overruns_are_a_fault():
    _rig, _result, df = walk_and_inject("", runtime_fault=RuntimeFault.OVERRUNS)
    k = first_stop_row(df)
    assert k is not None and "overruns" in df.reasons[k]
    assert df.t_s[k] - T_INJ < 1.0  # within the 1 s episode
    # Five overrunning cycles in a row, one deadline each: 50 ms (max_overrun_span_s).
    assert (df.skipped_before[row_at(df, T_INJ) : k + 1] >= 1).sum() >= 5


def test_dropped_frames_are_tolerated_and_a_silent_node_stops():
    rig = make_rig(walk_start_s=WALK)
    rig.runtime.at(T_INJ, lambda rt: rig.drive.inject("drop-frames"))
    rig.runtime.at(T_INJ + 1.0, lambda rt: rig.drive.inject("silent-node"))
    rig.runtime.run(T_INJ + 1.5, mode=ZeroTorqueMode(), calibrate=True)
    df = rig.sink.frame()
    during = df[(df.t_s > T_INJ) & (df.t_s < T_INJ + 1.0)]
    assert (during.verdict != "safe-stop").all()
    assert (during.sample_time_s.diff() == 0).sum() >= 30  # stale samples seen, tolerated
    k = first_stop_row(df)
    # The silent node is noticed by the first read after it went silent.
    assert 0 <= k - row_at(df, T_INJ + 1.0) <= 1
    assert df.reasons[k] == "link-lost"


# ------------------------------------------------------------------------------ encoders


@pytest.mark.parametrize(
    ("fault", "reason"),
    [
        ("frozen-motor-encoder", "motor-encoder-frozen"),
        ("frozen-output-encoder", "output-encoder-frozen"),
        ("spike-motor-encoder", "motor-encoder-spike"),
        ("spike-output-encoder", "output-encoder-spike"),
        ("encoder-disagreement", "encoder-disagreement"),
    ],
)
def test_encoder_faults_stop_within_two_cycles(fault, reason):
    rig, _result, df = walk_and_inject(fault)
    k = first_stop_row(df)
    k_inj = row_at(df, T_INJ)
    assert k is not None and k_inj <= k <= k_inj + 2, (k_inj, k)
    assert reason in df.reasons[k]
    assert_no_motion_sent_after(rig, df.t_s[k])


# ---------------------------------------------------------------------- drive faults


@pytest.mark.parametrize(
    ("fault", "code"),
    [
        ("emcy-overcurrent", 0x2310),
        ("emcy-overtemperature", 0x4210),
        ("emcy-undervoltage", 0x3220),
        ("supply-loss", 0x3220),
    ],
)
def test_emcy_safe_state_code_logged_no_automatic_reset(fault, code):
    rig, result, df = walk_and_inject(fault, until=T_INJ + 2.0)
    k = first_stop_row(df)
    assert k == row_at(df, T_INJ) + 1  # the first feedback after the EMCY
    assert df.reasons[k] == "drive-fault"
    assert (df.fault_code[k:] == code).all()
    assert (df.verdict[k:] == "safe-stop").all()
    assert result.fault_code == code
    assert not any(c == "fault_reset" for _, c in rig.drive.calls)  # never reset by itself


def test_supply_loss_restart_is_refused_while_the_cause_remains():
    rig = make_rig(walk_start_s=WALK)
    rig.runtime.at(T_INJ, lambda rt: rig.drive.inject("supply-loss"))
    rig.runtime.at(T_INJ + 0.5, lambda rt: rt.request_restart())
    result = rig.runtime.run(T_INJ + 1.0, mode=ZeroTorqueMode(), calibrate=True)
    assert any("restart refused" in e for _, e in result.events)
    assert result.latched


def test_a_restart_on_a_drive_state_the_supervisor_does_not_know_is_refused_not_a_crash():
    """The drive answers the restart's read with a state that is no DriveState (a raw
    statusword, as a drive implementation that forgot to map it): the restart is refused
    with that named in the log, the run goes on stopped, and a later restart is accepted."""
    from kneesea.runtime import StopCause, Zeros

    rig = make_rig(walk=False, zeros=Zeros(referenced=True))
    read, reset = rig.drive.read_feedback, rig.drive.fault_reset
    odd = {"resets": 0, "pending": False}

    def fault_reset() -> None:  # the first restart's read gets the odd state, once
        reset()
        odd["resets"] += 1
        odd["pending"] = odd["resets"] == 1

    def read_feedback():
        fb = read()
        if odd["pending"]:
            odd["pending"] = False
            return fb._replace(state=0x0027)
        return fb

    rig.drive.fault_reset, rig.drive.read_feedback = fault_reset, read_feedback
    rig.runtime.at(0.1, lambda rt: rt.set_estop(True))
    rig.runtime.at(0.2, lambda rt: rt.set_estop(False))
    rig.runtime.at(0.3, lambda rt: rt.request_restart())
    result = rig.runtime.run(0.5, mode=ZeroTorqueMode())
    assert result.stopped_by is StopCause.DURATION and result.latched  # not a host failure
    why = "restart refused: drive state 39 is no known state"
    assert any(text == why for _, text in result.events)
    assert any(why in e for e in rig.sink.frame().events)  # logged, where the console reads it
    assert_no_motion_sent_after(rig, 0.1)
    rig.runtime.request_restart()  # the drive answers in its own words now
    result = rig.runtime.run(0.2)
    assert not result.latched and any("restart accepted" in e for _, e in result.events)


def test_estop_latched_release_causes_no_motion_restart_needs_a_command():
    rig = make_rig(walk_start_s=WALK)
    rig.runtime.at(T_INJ, lambda rt: rt.inject(RuntimeFault.ESTOP))  # released after 1 s
    result = rig.runtime.run(T_INJ + 2.0, mode=ZeroTorqueMode(), calibrate=True)
    df = rig.sink.frame()
    k = first_stop_row(df)
    assert df.reasons[k] == "estop" and k == row_at(df, T_INJ)
    released = df[df.t_s > T_INJ + 1.0]
    assert not released.estop.any() and (released.verdict == "safe-stop").all()
    assert_no_motion_sent_after(rig, T_INJ)
    assert abs(rig.drive.x.motor_vel) < 1e-6  # nothing moves the motor after the release
    # An explicit restart resumes (zero torque, ramped from zero).
    rig.runtime.request_restart()
    result = rig.runtime.run(1.0)
    df = rig.sink.frame()
    assert df.verdict.iloc[-1] != "safe-stop"
    assert any("restart accepted" in e for _, e in result.events)


def test_torque_mode_without_calibration_is_refused():
    rig = make_rig(walk=False)
    with pytest.raises(CalibrationRequiredError, match="calibration"):
        rig.runtime.run(1.0, mode=TorqueMode(ConstantTorque(2.0)))
    with pytest.raises(CalibrationRequiredError):
        rig.runtime.request_mode(ZeroTorqueMode())
    assert rig.drive.sent == []
