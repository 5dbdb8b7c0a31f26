"""Golden decisions of the stop rules of issue 11: the measured torque beyond its hard limit,
the drive not following the commanded velocity, and a torque request no working mode makes.

Scripted feedback on the pure supervisor (no clock, no bus): the cycle and the reason of each
stop are exact; the mutable :class:`Supervisor` and the pure functions give the same answers.
"""

from __future__ import annotations

import math

import pytest
from feedback import DT, fb

from kneesea.hal import DriveState
from kneesea.model.validation import ParameterError
from kneesea.safety import (
    Command,
    CommandKind,
    Reason,
    SafetyLimits,
    Supervisor,
    Verdict,
    check,
    check_output,
    initial_state,
)

LIM = SafetyLimits()
TORQUE0 = Command(CommandKind.TORQUE, 0.0)


def velocity_run(measured: list[float], sent: list[float], limits: SafetyLimits = LIM):
    """Cycle k sees the measured motor velocity ``measured[k]`` (the angle integrates it, so
    the encoder rules agree) and then sends ``sent[k]``; returns the verdicts and reasons."""
    sup = Supervisor(limits)
    angle = 0.0
    out = []
    for k, (w, v) in enumerate(zip(measured, sent, strict=True)):
        if k:
            angle += 0.5 * (measured[k - 1] + w) * DT
        d = sup.check(fb(k, motor_angle_rad=angle, motor_velocity_rad_s=w), TORQUE0)
        if d.verdict.allows_motion:
            d2 = sup.check_output(v, k * DT)
            d = d2 if d2.verdict is Verdict.SAFE_STOP else d
        out.append(d)
    return out


def first_stop(decisions) -> int | None:
    return next((i for i, d in enumerate(decisions) if d.verdict is Verdict.SAFE_STOP), None)


# ---------------------------------------------------------------- measured torque


def test_measured_torque_default_and_validation():
    assert LIM.max_measured_torque_nm == pytest.approx(1.1 * LIM.torque_limit_nm)
    with pytest.raises(ParameterError, match="max_measured_torque_nm"):
        SafetyLimits(max_measured_torque_nm=14.0)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_measured_torque_beyond_the_hard_limit_stops_in_that_cycle(sign):
    sup = Supervisor(LIM)
    torques = [0.0, 10.0, 16.4, 16.6, 0.0]
    verdicts = [
        sup.check(fb(k, measured_torque_nm=sign * tau), TORQUE0) for k, tau in enumerate(torques)
    ]
    assert [d.verdict for d in verdicts[:3]] == [Verdict.OK] * 3
    assert verdicts[3].verdict is Verdict.SAFE_STOP and verdicts[3].newly_latched
    assert verdicts[3].reasons == (Reason.MEASURED_TORQUE,)
    assert "16.6" in verdicts[3].detail
    assert verdicts[4].verdict is Verdict.SAFE_STOP  # latched


def test_measured_torque_is_not_judged_before_the_calibration():
    sup = Supervisor(LIM)
    for k in range(3):
        d = sup.check(fb(k, referenced=False, measured_torque_nm=40.0), TORQUE0)
        assert d.verdict is Verdict.OK


def test_non_finite_measured_torque_stops():
    d, _ = check(fb(0, measured_torque_nm=math.nan), TORQUE0, initial_state(), LIM)
    assert d.reason is Reason.SENSOR_NOT_FINITE


# ---------------------------------------------------------------- drive not following


def test_a_motor_accelerating_away_from_a_zero_command_stops_at_the_second_sample():
    # A foreign 8000 rpm set-point: the current-limited motor gains ≈ 70 rad/s per period.
    measured = [0.0, 0.0, 0.0, 70.0, 140.0, 210.0]
    ds = velocity_run(measured, [0.0] * len(measured))
    k = first_stop(ds)
    assert k == 4
    assert ds[k].reasons == (Reason.DRIVE_NOT_FOLLOWING,)
    assert "140.0 rad/s off" in ds[k].detail


def test_a_steady_velocity_of_the_wrong_sign_stops():
    measured = [0.0, 0.0, -100.0, -100.0, -100.0]
    ds = velocity_run(measured, [0.0, 100.0, 100.0, 100.0, 100.0])
    assert first_stop(ds) == 3
    assert ds[3].reason is Reason.DRIVE_NOT_FOLLOWING


def test_a_motor_lagging_a_large_step_while_it_approaches_does_not_stop():
    # The command jumps to 800 rad/s; the current-limited motor needs 12 periods to get there.
    measured = [0.0, 0.0] + [min(70.0 * j, 800.0) for j in range(1, 16)]
    ds = velocity_run(measured, [0.0] + [800.0] * (len(measured) - 1))
    assert first_stop(ds) is None


def test_within_the_margin_does_not_stop_and_one_sample_off_does_not_stop():
    m = LIM.following_margin_rad_s
    measured = [0.0, 0.0, 0.9 * m, 0.9 * m, 0.9 * m, 2 * m, 0.0, 0.0]
    ds = velocity_run(measured, [0.0] * len(measured))
    assert first_stop(ds) is None


def test_following_uses_the_physical_velocity_of_the_as_built_reading():
    # As built, a command of 100 "rad/s" is read as 100 rpm = 10.5 rad/s.
    gain = 2 * math.pi / 60
    measured = [0.0, 0.0] + [100 * gain] * 6
    sent = [100.0] * len(measured)
    assert (
        first_stop(velocity_run(measured, sent, SafetyLimits(velocity_command_gain=gain))) is None
    )
    assert (
        first_stop(
            velocity_run([0.0, 0.0] + [100.0] * 6, sent, SafetyLimits(velocity_command_gain=gain))
        )
        is not None
    )


def test_not_judged_while_the_drive_is_not_enabled():
    sup = Supervisor(LIM)
    for k in range(6):
        d = sup.check(
            fb(
                k,
                drive_state=DriveState.QUICK_STOP,
                motor_velocity_rad_s=200.0 * k,
                motor_angle_rad=0.0 if k == 0 else 0.5 * k * k * 200.0 * DT,
            ),
            Command(CommandKind.IDLE),
        )
        if d.verdict.allows_motion:
            sup.check_output(0.0, k * DT)
        assert Reason.DRIVE_NOT_FOLLOWING not in d.reasons


# ---------------------------------------------------------------- implausible request


def test_a_request_no_mode_makes_stops_and_a_large_one_is_clamped():
    ds = [
        check(fb(0), Command(CommandKind.TORQUE, x), initial_state(), LIM)[0]
        for x in (
            100.0,
            -5000.0,
            1e6,
        )
    ]
    assert ds[0].verdict is Verdict.CLAMP and ds[0].command.value == pytest.approx(2.5)
    assert ds[1].verdict is Verdict.CLAMP
    assert ds[2].verdict is Verdict.SAFE_STOP and ds[2].reason is Reason.SETPOINT_IMPLAUSIBLE


# ---------------------------------------------------------------- one implementation


def test_the_supervisor_object_and_the_pure_functions_agree():
    measured = [0.0, 0.0, 0.0, 70.0, 140.0, 210.0]
    ds_obj = velocity_run(measured, [0.0] * 6)
    state = initial_state()
    angle = 0.0
    ds_fn = []
    for k, w in enumerate(measured):
        if k:
            angle += 0.5 * (measured[k - 1] + w) * DT
        before = state
        d, state = check(fb(k, motor_angle_rad=angle, motor_velocity_rad_s=w), TORQUE0, state, LIM)
        assert before is not state
        if d.verdict.allows_motion:
            d2, state = check_output(0.0, state, LIM, k * DT)
            d = d2 if d2.verdict is Verdict.SAFE_STOP else d
        ds_fn.append(d)
    assert ds_fn == ds_obj


def test_latch_from_outside_records_a_host_failure_once():
    sup = Supervisor(LIM)
    sup.check(fb(0), TORQUE0)
    d = sup.latch(Reason.HOST_FAILURE, 0.01, "telemetry not written")
    assert d.newly_latched and d.reason is Reason.HOST_FAILURE
    again = sup.latch(Reason.HOST_FAILURE, 0.02, "again")
    assert not again.newly_latched and sup.state.latched_time_s == 0.01
