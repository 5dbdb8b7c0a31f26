"""The pure supervisor on scripted feedback sequences: every rule and its pass criterion."""

from __future__ import annotations

import dataclasses
import math

import pytest
from feedback import DT, fb
from hypothesis import given, settings
from hypothesis import strategies as st

from kneesea.hal import DriveFault, DriveState, FaultSeverity
from kneesea.model.validation import ParameterError
from kneesea.safety import (
    Command,
    CommandKind,
    Reason,
    SafetyLimits,
    Verdict,
    check,
    check_output,
    initial_state,
    restart,
)

LIM = SafetyLimits()
TORQUE0 = Command(CommandKind.TORQUE, 0.0)


def run(feedbacks, commands, state=None, limits=LIM, velocities=None):
    """Run a scripted sequence; returns the decisions and the final state."""
    state = state or initial_state()
    out = []
    for i, (f, c) in enumerate(zip(feedbacks, commands, strict=True)):
        d, state = check(f, c, state, limits)
        if velocities is not None and d.verdict.allows_motion:
            d2, state = check_output(velocities[i], state, limits, f.time_s)
            d = d2 if d2.verdict is Verdict.SAFE_STOP else d
        out.append(d)
    return out, state


def first_stop(decisions) -> int | None:
    return next((i for i, d in enumerate(decisions) if d.verdict is Verdict.SAFE_STOP), None)


# ------------------------------------------------------------------------------ limits


def test_limits_defaults_and_validation():
    assert LIM.torque_limit_nm == 15.0
    assert LIM.torque_slew_nm_per_s == 500.0
    assert math.degrees(LIM.soft_min_knee_rad) == pytest.approx(-5.0)
    assert math.degrees(LIM.soft_max_knee_rad) == pytest.approx(110.0)
    assert LIM.max_knee_speed_rad_s == pytest.approx(55 * 2 * math.pi / 60)
    for bad in (math.nan, math.inf, -1.0):
        with pytest.raises(ParameterError, match="torque_limit_nm"):
            SafetyLimits(torque_limit_nm=bad)
    with pytest.raises(ParameterError, match="soft_max_knee_rad"):
        SafetyLimits(soft_max_knee_rad=math.radians(125.0))


def test_deflection_bound_default_is_backlash_plus_one_and_a_half_limits_on_the_softest_spring():
    from kneesea.model.params import paper_spring, worm_gear_150

    k_min = min(
        paper_spring(s).stiffness_extension_nm_per_rad for s in (1, 2, 3)
    )  # spring 1 in extension: 82 N m/rad
    expected = worm_gear_150().backlash_rad + 1.5 * LIM.torque_limit_nm / k_min
    assert LIM.max_deflection_rad == pytest.approx(expected, abs=0.005)


# ----------------------------------------------------------------- torque set-point rules


def test_torque_above_limit_is_clamped_in_the_same_cycle_and_never_exceeds_it():
    cmds = [Command(CommandKind.TORQUE, 40.0)] * 20
    ds, _ = run([fb(k) for k in range(20)], cmds)
    values = [d.command.value for d in ds]
    assert all(abs(v) <= 15.0 for v in values)
    assert ds[0].verdict is Verdict.CLAMP and Reason.TORQUE_LIMIT in ds[0].reasons
    assert values[-1] == 15.0  # reached after the slew ramp, then held at the limit


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_setpoint_is_rejected_in_the_same_cycle(bad):
    ds, st_ = run([fb(0), fb(1)], [TORQUE0, Command(CommandKind.TORQUE, bad)])
    assert ds[1].verdict is Verdict.SAFE_STOP
    assert ds[1].reason is Reason.SETPOINT_NOT_FINITE
    assert ds[1].command.kind is CommandKind.IDLE
    assert st_.is_latched


def test_slew_limit_ramps_a_step():
    cmds = [TORQUE0] + [Command(CommandKind.TORQUE, 10.0)] * 6
    ds, _ = run([fb(k) for k in range(7)], cmds)
    values = [d.command.value for d in ds]
    assert values == pytest.approx([0.0, 2.5, 5.0, 7.5, 10.0, 10.0, 10.0])
    assert ds[1].reasons == (Reason.SLEW_LIMIT,)
    assert ds[5].verdict is Verdict.OK


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-200, 200, allow_nan=False), min_size=2, max_size=40))
def test_property_admissible_torque_respects_magnitude_and_slew(requests):
    ds, _ = run(
        [fb(k) for k in range(len(requests))], [Command(CommandKind.TORQUE, r) for r in requests]
    )
    prev = 0.0
    for d in ds:
        v = d.command.value
        assert abs(v) <= LIM.torque_limit_nm + 1e-12
        assert abs(v - prev) <= LIM.torque_slew_nm_per_s * DT + 1e-9
        prev = v


@pytest.mark.parametrize(
    ("knee_deg", "request_nm", "expected_nm"),
    [
        (112.0, 5.0, 0.0),  # beyond the soft max, flexion torque removed
        (112.0, -2.0, -2.0),  # torque back into the range allowed
        (-6.0, -2.0, 0.0),  # beyond the soft min, extension torque removed
        (-6.0, 2.0, 2.0),
        (60.0, 2.0, 2.0),
    ],
)
def test_soft_range_removes_torque_pushing_further_out(knee_deg, request_nm, expected_nm):
    ds, _ = run(
        [fb(0, knee_angle_rad=math.radians(knee_deg))], [Command(CommandKind.TORQUE, request_nm)]
    )
    assert ds[0].command.value == pytest.approx(expected_nm)
    if expected_nm != request_nm:
        assert Reason.SOFT_RANGE in ds[0].reasons


def test_soft_range_wins_over_the_slew_limit():
    """Entering the soft-range margin with 10 N m of flexion torque: removed at once."""
    knee = [math.radians(a) for a in (109.6, 109.8, 110.0, 110.2)]
    pre = [Command(CommandKind.TORQUE, 10.0)] * 4
    ds, _ = run([fb(k, knee_angle_rad=knee[k % 4]) for k in range(4)], pre)
    assert ds[2].command.value > 0.0
    assert ds[3].command.value == 0.0


def test_soft_range_is_not_applied_before_calibration():
    ds, _ = run(
        [fb(0, knee_angle_rad=math.radians(112.0), referenced=False)],
        [Command(CommandKind.TORQUE, 2.0)],
    )
    assert ds[0].command.value == 2.0


# ------------------------------------------------------------------- range and speed


@pytest.mark.parametrize("direction", [+1, -1])
def test_hard_range_stops_within_one_cycle(direction):
    start = 119.0 if direction > 0 else -9.0
    angles = [math.radians(start + direction * 0.3 * k) for k in range(8)]
    ds, _ = run([fb(k, knee_angle_rad=a) for k, a in enumerate(angles)], [TORQUE0] * 8)
    first_out = next(
        k for k, a in enumerate(angles) if not LIM.hard_min_knee_rad <= a <= LIM.hard_max_knee_rad
    )
    assert first_stop(ds) == first_out
    assert ds[first_out].reason is Reason.HARD_RANGE
    assert all(d.verdict is Verdict.SAFE_STOP for d in ds[first_out:])


def _knee_profile(speeds):
    th, out = math.radians(30.0), []
    for v in speeds:
        th += v * DT
        out.append(th)
    return out


def test_overspeed_stops_within_two_cycles():
    """Knee at 5.0 rad/s, then 6.5 rad/s (55 rpm = 5.76): stop at most two cycles after."""
    k0 = 30
    speeds = [5.0] * k0 + [6.5] * 20
    angles = _knee_profile(speeds)
    ds, _ = run([fb(k, knee_angle_rad=a) for k, a in enumerate(angles)], [TORQUE0] * len(angles))
    stop = first_stop(ds)
    assert stop is not None and stop <= k0 + 1
    assert ds[stop].reason is Reason.OVERSPEED


def test_speed_just_below_the_limit_runs_on_quantised_encoder():
    """±5.6 rad/s (back and forth) on the 2000-count encoder for 2 s: no false trip."""
    res = 2 * math.pi / 2000
    speeds = [5.6 if (k // 40) % 2 == 0 else -5.6 for k in range(400)]
    angles = [math.floor(a / res) * res for a in _knee_profile(speeds)]
    ds, _ = run([fb(k, knee_angle_rad=a) for k, a in enumerate(angles)], [TORQUE0] * 400)
    assert first_stop(ds) is None


# ----------------------------------------------------------------- link and timing


def test_link_lost_stops_in_the_same_cycle():
    ds, _ = run([fb(0), fb(1, link_ok=False)], [TORQUE0, TORQUE0])
    assert ds[1].verdict is Verdict.SAFE_STOP and ds[1].reason is Reason.LINK_LOST


def test_stale_feedback_tolerated_for_15_ms_then_stops():
    fbs = [fb(0)] + [fb(k, sample_time_s=0.0) for k in range(1, 6)]
    ds, _ = run(fbs, [TORQUE0] * 6)
    assert LIM.max_stale_s == 0.015  # 3 cycles of 5 ms
    assert first_stop(ds) == 4
    assert ds[4].reason is Reason.FEEDBACK_STALE


def test_an_old_output_sample_is_not_a_frozen_encoder_but_too_many_are_stale():
    """The EPOS's output encoder comes by SDO and may repeat while the PDO data is fresh."""
    res = 2 * math.pi / 2000
    angles = [math.floor(a / res) * res for a in _knee_profile([3.0] * 12)]
    fbs = [fb(k, knee_angle_rad=angles[k], output_sample_time_s=k * DT) for k in range(8)]
    # Cycles 8–10: the SDO answer is late, the previous output sample is reported again.
    fbs += [fb(k, knee_angle_rad=angles[7], output_sample_time_s=7 * DT) for k in range(8, 11)]
    ds, _ = run(fbs, [TORQUE0] * len(fbs))
    assert first_stop(ds) is None
    fbs.append(fb(11, knee_angle_rad=angles[7], output_sample_time_s=7 * DT))
    ds, _ = run(fbs, [TORQUE0] * len(fbs))
    assert first_stop(ds) == 11 and ds[11].reason is Reason.FEEDBACK_STALE


def test_loop_stall_of_three_missed_cycles_stops():
    ds, _ = run([fb(0), fb(3, missed_cycles=2), fb(7, missed_cycles=3)], [TORQUE0] * 3)
    assert ds[1].verdict is not Verdict.SAFE_STOP
    assert ds[2].verdict is Verdict.SAFE_STOP and ds[2].reason is Reason.LOOP_STALL


def test_watchdog_trip_is_a_loop_stall():
    ds, _ = run([fb(0), fb(1, watchdog_tripped=True)], [TORQUE0] * 2)
    assert ds[1].reason is Reason.LOOP_STALL


def test_repeated_overruns_fault_but_sparse_ones_do_not():
    # Five overrunning cycles in a row, each one deadline late (50 ms): the loop cannot keep
    # its rate.
    assert LIM.max_overrun_span_s == 0.05
    dense = [fb(2 * k, missed_cycles=1) for k in range(5)]
    ds, _ = run(dense, [TORQUE0] * len(dense))
    assert first_stop(ds) == 4
    assert ds[-1].reason is Reason.OVERRUNS
    # More than a quarter of the deadlines of one second skipped: an on-time cycle, then one
    # after two skipped deadlines (no stall), and so on (never two overruns in a row).
    bursts, k = [], 0
    while k < 200:
        bursts += [fb(k), fb(k + 3, missed_cycles=2)]
        k += 4
    ds, _ = run(bursts, [TORQUE0] * len(bursts))
    stop = first_stop(ds)
    assert stop is not None and ds[stop].reason is Reason.OVERRUNS
    skipped_before_stop = sum(f.missed_cycles for f in bursts[: stop + 1])
    assert skipped_before_stop > 0.25 * 200
    # One overrun every 0.2 s (a shared machine) is counted, never a fault.
    sparse = [fb(k, missed_cycles=1 if k % 40 == 0 else 0) for k in range(1, 1000)]
    ds, _ = run(sparse, [TORQUE0] * len(sparse))
    assert first_stop(ds) is None


# --------------------------------------------------------------------------- encoders


def test_encoder_disagreement_stops_in_the_same_cycle():
    ds, _ = run([fb(0), fb(1, deflection_rad=0.5)], [TORQUE0] * 2)
    assert ds[1].reason is Reason.ENCODER_DISAGREEMENT


def test_motor_encoder_frozen_while_current_flows_stops_within_two_cycles():
    """Commanded 50 rad/s, 1 A, motor angle no longer moving from cycle 5 on."""
    n = 12
    motor = [min(k, 5) * 50.0 * DT for k in range(n)]
    fbs = [fb(k, motor_angle_rad=motor[k], current_a=1.0) for k in range(n)]
    ds, _ = run(
        fbs,
        [Command(CommandKind.MOTOR_VELOCITY, 5.0)] * n,
        velocities=[50.0] * n,
        limits=dataclasses.replace(LIM, max_direct_motor_velocity_rad_s=100.0),
    )
    stop = first_stop(ds)
    assert stop is not None and stop <= 5 + 2
    assert ds[stop].reason is Reason.MOTOR_ENCODER_FROZEN


def test_still_motor_without_command_or_current_is_not_frozen():
    # holding torque, zero command; the spring shows the torque the current implies (else the
    # current/torque consistency rule stops, test_current_torque.py)
    fbs = [fb(k, current_a=2.0, deflection_rad=0.05) for k in range(20)]
    ds, _ = run(fbs, [TORQUE0] * 20, velocities=[0.0] * 20)
    assert first_stop(ds) is None
    fbs = [fb(k, current_a=0.0) for k in range(20)]  # commanded but no current
    ds, _ = run(fbs, [Command(CommandKind.MOTOR_VELOCITY, 5.0)] * 20, velocities=[5.0] * 20)
    assert first_stop(ds) is None


# A current-limited limit cycle of the damping-control experiment (reproduce, spring 1, b_v = 15,
# as designed, 154.675–154.715 s): the motor reverses every sample or two, and three samples in a
# row end on count 739. Motor counts (4096 per rev), the drive's velocity (rad/s), the command
# sent in that cycle (rad/s) and the current (A), as recorded.
_REVERSING_COUNTS = [418, 530, 523, 523, 637, 747, 739, 739, 739]
_REVERSING_VELOCITY = [52.98, 15.81, -18.74, 17.70, 52.36, 15.18, -19.06, 17.70, -16.13]
_REVERSING_COMMAND = [-28.05, 246.19, 140.88, -248.81, -170.38, 232.25, -91.03, -379.88, 0.0]
_REVERSING_CURRENT = [5.0, -5.0, -5.0, 5.0, 5.0, -5.0, -5.0, 5.0, -5.0]


def _reversing_motor(frozen_from: int | None = None) -> list:
    """The recorded reversals as feedback; from ``frozen_from`` on, a frozen encoder instead:
    the count held and the drive's velocity (from the same encoder) reading 0."""
    out = []
    for k, (c, w, i) in enumerate(
        zip(_REVERSING_COUNTS, _REVERSING_VELOCITY, _REVERSING_CURRENT, strict=True)
    ):
        if frozen_from is not None and k >= frozen_from:
            c, w = _REVERSING_COUNTS[frozen_from - 1], 0.0
        out.append(
            fb(k, motor_angle_rad=c * 2 * math.pi / 4096, motor_velocity_rad_s=w, current_a=i)
        )
    return out


def test_a_motor_reversing_within_the_sample_is_not_a_frozen_encoder():
    """Still counts for two samples at −91 … −380 rad/s commanded, but the drive's velocity
    changes sign over each: the motor turned round (the false stop the reproduction had)."""
    n = len(_REVERSING_COUNTS)
    ds, _ = run(_reversing_motor(), [TORQUE0] * n, velocities=_REVERSING_COMMAND)
    assert first_stop(ds) is None


def test_a_frozen_motor_encoder_among_reversals_is_still_caught():
    """The same commands with the encoder frozen after count 747: its velocity reads 0, no
    sign change — stopped within frozen_cycles samples."""
    n = len(_REVERSING_COUNTS)
    k0 = 6
    ds, _ = run(_reversing_motor(frozen_from=k0), [TORQUE0] * n, velocities=_REVERSING_COMMAND)
    stop = first_stop(ds)
    assert stop is not None and stop <= k0 + LIM.frozen_cycles - 1
    assert Reason.MOTOR_ENCODER_FROZEN in ds[stop].reasons


def test_output_encoder_frozen_while_the_knee_moves_stops_within_two_cycles():
    res = 2 * math.pi / 2000
    k0 = 20
    angles = [math.floor(a / res) * res for a in _knee_profile([2.5] * 40)]
    frozen = angles[:k0] + [angles[k0 - 1]] * 20
    ds, _ = run([fb(k, knee_angle_rad=a) for k, a in enumerate(frozen)], [TORQUE0] * 40)
    stop = first_stop(ds)
    assert stop is not None and stop <= k0 + 1
    assert ds[stop].reason is Reason.OUTPUT_ENCODER_FROZEN


def _frozen_stop_after(speed: float, offset_counts: float, limits=LIM) -> int | None:
    """Samples from the first still sample to the stop, a knee at constant ``speed`` whose
    output encoder (2000 counts, starting ``offset_counts`` into a count) freezes at k0."""
    res = 2 * math.pi / 2000
    k0 = 20
    true = [a + offset_counts * res for a in _knee_profile([speed] * 40)]
    angles = [math.floor(a / res) * res for a in true]
    frozen = angles[:k0] + [angles[k0 - 1]] * 20
    ds, _ = run(
        [fb(k, knee_angle_rad=a) for k, a in enumerate(frozen)], [TORQUE0] * 40, limits=limits
    )
    stop = first_stop(ds)
    if stop is None:
        return None
    assert ds[stop].reason is Reason.OUTPUT_ENCODER_FROZEN
    return stop - k0 + 1


@pytest.mark.parametrize("margin", [0.0, 0.5, 2.0])
def test_above_the_detection_speed_a_frozen_output_encoder_stops_within_frozen_cycles(margin):
    """At (or above) the computed detection speed the stop comes at the frozen_cycles-th still
    sample, whatever the encoder's phase."""
    v = LIM.frozen_output_detection_speed_rad_s(DT) + margin
    for i in range(20):
        assert _frozen_stop_after(v, i / 20) == LIM.frozen_cycles, (v, i)


def test_below_the_detection_speed_two_cycles_are_not_claimed():
    """Below the limit the claim would be false: at a constant 1.69 rad/s (the simulated
    person's knee where the end-to-end test first injected, at the 2.2 s gait) some encoder
    phases are caught only at the third still sample; at 1.2 rad/s, below √(2ad) + the speed
    estimate's 0.31 rad/s of quantisation, no phase is caught — for all the encoder shows, the
    knee could have stopped short of the next edge."""
    assert LIM.frozen_output_detection_speed_rad_s(DT) > 1.69
    at_169 = {_frozen_stop_after(1.69, i / 20) for i in range(20)}
    assert at_169 - {LIM.frozen_cycles}, at_169
    assert {_frozen_stop_after(1.2, i / 20) for i in range(20)} == {None}


# The reproduction's false stop (damping control, spring 1, b_v = 15, as built, 5.600–5.695 s):
# the operator's 0.02 kg m² handle swings in the loop's current-limited oscillation and turns
# round after +9 counts (2000 per rev), within 20 ms, as recorded.
_HANDLE_COUNTS = [0, -1, -4, -6, -9, -11, -13, -14, -15, -14, -12, -10, -7, -3, 0, 4, 7, 9, 9, 9]
OPERATOR = LIM.for_deceleration(250.0, 2000)
"""The operator experiments' limits (``impedance_control.operator_supervisor``)."""


def _handle_feedback() -> list:
    """The record as feedback, dated as the runtime dates it (whole ns from 5.600 s: which
    samples are 10 ms apart in floating point decides the speed window, as in the record)."""
    res = 2 * math.pi / 2000
    out = []
    for k, c in enumerate(_HANDLE_COUNTS):
        t = (1120 + k) * 5_000_000 * 1e-9
        out.append(fb(k, time_s=t, sample_time_s=t, knee_angle_rad=c * res))
    return out


def test_the_recorded_turn_round_is_not_a_frozen_encoder():
    """The recorded turn-round was stopped because the speed window had come out 15 ms (three
    samples: 9 counts, "after 1.88 rad/s") and the lag of a 15 ms window, 0.75 rad/s at
    100 rad/s², is more than the rule's 0.8 rad/s of uncertainty allows for; over the 10 ms
    window (6 → 5 counts, 1.57 rad/s) it runs on, under a leg's limits and the handle's."""
    n = len(_HANDLE_COUNTS)
    for lim in (LIM, OPERATOR):
        ds, _ = run(_handle_feedback(), [TORQUE0] * n, limits=lim)
        assert first_stop(ds) is None


def _turn_round(v0: float, decel: float, phase: float, limits) -> int | None:
    """A knee at ``v0`` that turns round at ``decel`` to −``v0`` (quantised, 2000 counts,
    ``phase`` into a count, dated as the runtime dates): the first stop, if any."""
    res = 2 * math.pi / 2000
    speeds = [v0] * 20 + [max(-v0, v0 - decel * DT * k) for k in range(1, 60)]
    th, fbs = 0.5, []
    for k, v in enumerate(speeds):
        th += v * DT
        t = (1000 + k) * 5_000_000 * 1e-9
        a = math.floor(th / res + phase) * res
        fbs.append(fb(k, time_s=t, sample_time_s=t, knee_angle_rad=a))
    ds, _ = run(fbs, [TORQUE0] * len(fbs), limits=limits)
    return first_stop(ds)


def test_a_handle_turning_round_is_a_frozen_encoder_only_under_a_legs_bound():
    """The handle turns round at up to 180 rad/s² (the damping records): from 2 rad/s at
    150 rad/s², beyond a leg's 100, some encoder phases make a frozen encoder of it under the
    leg's limits; under the handle's own bound (250 rad/s²) no turn-round within that bound
    ever does."""
    assert any(_turn_round(2.0, 150.0, i / 20, LIM) is not None for i in range(20))
    for v0 in (1.5, 2.0, 2.5, 3.0):
        for decel in (100.0, 150.0, 180.0, 200.0, 250.0):
            for i in range(0, 20, 2):
                assert _turn_round(v0, decel, i / 20, OPERATOR) is None, (v0, decel, i)


def test_the_operators_limits_keep_the_claim_above_their_own_detection_speed():
    """The price of the handle's bound: the two-cycle claim starts at 4.51 rad/s (2.61 for a
    leg); above it a freeze is caught at the frozen_cycles-th still sample, whatever the
    encoder's phase; at the leg's detection speed no longer always."""
    v = OPERATOR.frozen_output_detection_speed_rad_s(DT)
    assert v == pytest.approx(4.51, abs=0.005)
    for margin in (0.0, 0.5):
        for i in range(20):
            assert _frozen_stop_after(v + margin, i / 20, OPERATOR) == OPERATOR.frozen_cycles
    leg = LIM.frozen_output_detection_speed_rad_s(DT)
    at_leg = {_frozen_stop_after(leg, i / 20, OPERATOR) for i in range(20)}
    assert at_leg - {OPERATOR.frozen_cycles}, at_leg


def test_the_speed_window_is_two_samples_however_the_times_round():
    """Samples dated in whole nanoseconds, as the runtime dates them, far from 0: the window
    is the 10 ms of two 200 Hz samples (not three because 5.685 − 5.675 came out 9.999… ms),
    so one count per sample reads 0.31 rad/s everywhere."""
    res = 2 * math.pi / 2000
    speeds = set()
    st = initial_state()
    for k in range(400):
        t = (1000 + k) * 5_000_000 * 1e-9
        f = fb(k, time_s=t, sample_time_s=t, knee_angle_rad=0.3 + k * res)
        _, st = check(f, TORQUE0, st, LIM)
        if k >= 2:
            speeds.add(round(st.knee_speed_rad_s, 9))
    assert speeds == {round(2 * res / 0.01, 9)}


def test_knee_that_decelerates_to_rest_is_not_frozen():
    """2.5 rad/s braked at 80 rad/s² (harder than walking) to standstill, quantised."""
    res = 2 * math.pi / 2000
    speeds = [2.5] * 20 + [max(0.0, 2.5 - 80.0 * DT * k) for k in range(1, 60)]
    angles = [math.floor(a / res) * res for a in _knee_profile(speeds)]
    ds, _ = run([fb(k, knee_angle_rad=a) for k, a in enumerate(angles)], [TORQUE0] * len(angles))
    assert first_stop(ds) is None


@pytest.mark.parametrize(
    ("field", "jump", "reason"),
    [
        ("motor_angle_rad", 40.0, Reason.MOTOR_ENCODER_SPIKE),
        ("knee_angle_rad", 0.5, Reason.OUTPUT_ENCODER_SPIKE),
    ],
)
def test_encoder_spike_stops_in_the_same_cycle(field, jump, reason):
    base = {"motor_angle_rad": 0.0, "knee_angle_rad": 0.5}
    fbs = [fb(0, **base), fb(1, **base), fb(2, **{**base, field: base[field] + jump})]
    ds, _ = run(fbs, [TORQUE0] * 3)
    assert first_stop(ds) == 2 and reason in ds[2].reasons


def test_motor_jump_the_drive_velocity_does_not_show_is_a_spike():
    """2000 counts in one sample (the simulated node's default spike) at 10 rad/s measured."""
    jump = 2000 * 2 * math.pi / 4096  # 3.07 rad: 614 rad/s, plausible for a motor by itself
    fbs = [
        fb(0, motor_velocity_rad_s=10.0),
        fb(1, motor_angle_rad=10.0 * DT, motor_velocity_rad_s=10.0),
        fb(2, motor_angle_rad=20.0 * DT + jump, motor_velocity_rad_s=10.0),
    ]
    ds, _ = run(fbs, [TORQUE0] * 3)
    assert first_stop(ds) == 2 and ds[2].reason is Reason.MOTOR_ENCODER_SPIKE
    # A real acceleration from 10 to 400 rad/s within the sample is consistent.
    fbs[2] = fb(2, motor_angle_rad=10.0 * DT + 200.0 * DT, motor_velocity_rad_s=400.0)
    ds, _ = run(fbs, [TORQUE0] * 3)
    assert first_stop(ds) is None
    # A sample dated one period wrong (its answer came late: 7.8 ms of motion at −350 rad/s
    # in a 5 ms interval, as logged on the real-time simulated node) is not a spike.
    late = [
        fb(0, motor_angle_rad=0.0, motor_velocity_rad_s=-340.0),
        fb(1, motor_angle_rad=-2.706, motor_velocity_rad_s=-363.5),
    ]
    ds, _ = run(late, [TORQUE0] * 2)
    assert first_stop(ds) is None
    # …while the node's 2000-count spike at that speed still is.
    late[1] = fb(1, motor_angle_rad=-350.0 * DT - jump, motor_velocity_rad_s=-350.0)
    ds, _ = run(late, [TORQUE0] * 2)
    assert first_stop(ds) == 1


# ------------------------------------------------------------------ drive faults, e-stop


@pytest.mark.parametrize(
    ("code", "name"),
    [(0x2310, "over_current"), (0x4210, "over_temperature"), (0x3220, "under_voltage")],
)
def test_emcy_stops_logs_its_code_and_never_resets_itself(code, name):
    fault = DriveFault(code, name)
    fbs = [fb(0), fb(1, drive_faults=(fault,), drive_state=DriveState.FAULT)] + [
        fb(k) for k in range(2, 200)
    ]
    ds, state = run(fbs, [TORQUE0] * len(fbs))
    assert ds[1].verdict is Verdict.SAFE_STOP and ds[1].reason is Reason.DRIVE_FAULT
    assert ds[1].fault_code == code and name in ds[1].detail
    assert all(d.verdict is Verdict.SAFE_STOP and d.fault_code == code for d in ds[1:])
    # A restart while the drive still reports it is refused; once cleared it is accepted.
    r, state = restart(fb(200, drive_faults=(fault,)), state, LIM)
    assert not r.accepted and state.is_latched
    r, state = restart(fb(201), state, LIM)
    assert r.accepted and not state.is_latched


def test_warning_severity_does_not_stop():
    w = DriveFault(0x1000, "warn", severity=FaultSeverity.WARNING)
    ds, _ = run([fb(0, drive_faults=(w,))], [TORQUE0])
    assert ds[0].verdict is Verdict.OK


def test_drive_leaving_operation_on_its_own_stops():
    ds, _ = run([fb(0), fb(1, drive_state=DriveState.DISABLED)], [TORQUE0] * 2)
    assert ds[1].reason is Reason.DRIVE_STATE
    ds, _ = run([fb(0, drive_state=DriveState.UNKNOWN)], [TORQUE0])
    assert ds[0].verdict is Verdict.SAFE_STOP


def test_estop_latches_release_causes_no_motion_restart_needs_a_command():
    n = 60
    pressed = [10 <= k < 30 for k in range(n)]
    fbs = [fb(k, estop_pressed=p) for k, p in enumerate(pressed)]
    ds, state = run(fbs, [Command(CommandKind.TORQUE, 5.0)] * n)
    assert first_stop(ds) == 10 and ds[10].reason is Reason.ESTOP
    # Released at cycle 30: still stopped, nothing but IDLE allowed.
    assert all(
        d.verdict is Verdict.SAFE_STOP and d.command.kind is CommandKind.IDLE for d in ds[10:]
    )
    r, _state2 = restart(fb(n, estop_pressed=True), state, LIM)
    assert not r.accepted and "emergency stop" in r.detail
    r, state = restart(fb(n), state, LIM)
    assert r.accepted
    d, _ = check(fb(n + 1), Command(CommandKind.TORQUE, 5.0), state, LIM)
    assert d.verdict is Verdict.CLAMP and d.command.value == pytest.approx(2.5)  # slew from 0


# ------------------------------------------------------------------------ fail closed


def test_fails_closed_on_anything_it_does_not_understand():
    d, _s = check(None, TORQUE0, initial_state(), LIM)  # type: ignore[arg-type]
    assert d.verdict is Verdict.SAFE_STOP and d.reason is Reason.COMMAND_NOT_UNDERSTOOD
    d, _ = check(fb(0), "torque please", initial_state(), LIM)  # type: ignore[arg-type]
    assert d.verdict is Verdict.SAFE_STOP
    d, _ = check(fb(0, drive_faults=("boom",)), TORQUE0, initial_state(), LIM)  # type: ignore[arg-type]
    assert d.verdict is Verdict.SAFE_STOP
    d, _ = check(fb(0, knee_angle_rad=math.nan), TORQUE0, initial_state(), LIM)
    assert d.reason is Reason.SENSOR_NOT_FINITE
    d, _ = check(fb(0, current_a="3 A"), TORQUE0, initial_state(), LIM)  # type: ignore[arg-type]
    assert d.verdict is Verdict.SAFE_STOP
    d, _ = check(fb(0), Command(CommandKind.TORQUE, "5"), initial_state(), LIM)  # type: ignore[arg-type]
    assert d.verdict is Verdict.SAFE_STOP


@pytest.mark.parametrize(
    ("changes", "refusals", "detail"),
    [
        ({"drive_state": None}, ["feedback-not-understood"], "drive state None is no known"),
        ({"drive_state": "enabled"}, ["feedback-not-understood"], "drive state 'enabled'"),
        ({"drive_state": 3}, ["feedback-not-understood"], "drive state 3 is no known state"),
        ({"drive_state": DriveState.UNKNOWN}, ["drive-not-enabled"], "drive is unknown"),
        ({"drive_faults": ("boom",)}, ["feedback-not-understood"], "unknown fault object"),
        ({"drive_faults": "boom"}, ["feedback-not-understood"], "drive faults 'boom'"),
        ({"estop_pressed": None}, ["feedback-not-understood"], "emergency-stop level None"),
        (
            {"estop_pressed": True, "link_ok": False, "drive_state": DriveState.FAULT},
            ["estop-pressed", "no-link", "drive-not-enabled"],
            "emergency stop still pressed; no link to the drive; drive is fault",
        ),
    ],
)
def test_a_restart_on_feedback_it_does_not_understand_is_refused_not_raised(
    changes, refusals, detail
):
    """Fail closed at the restart too: a drive state that is no DriveState (what a new drive
    implementation might report), an unknown fault object or a non-bool level refuses the
    restart with its reason named; the latch and the memory stay as they were."""
    _, state = check(fb(0, estop_pressed=True), TORQUE0, initial_state(), LIM)
    r, after = restart(fb(1, **changes), state, LIM)
    assert not r.accepted and [x.value for x in r.refusals] == refusals
    assert detail in r.detail
    assert after.latched == (Reason.ESTOP,) and after == state
    r, _ = restart(("not feedback",), state, LIM)  # type: ignore[arg-type]
    assert not r.accepted and [x.value for x in r.refusals] == ["feedback-not-understood"]
    r, cleared = restart(fb(1), state, LIM)  # the cause gone: accepted, no refusal
    assert r.accepted and r.refusals == () and not cleared.is_latched


def test_output_guard_rejects_non_finite_and_clamps_large_velocities():
    s = initial_state()
    d, s2 = check_output(math.nan, s, LIM, 0.0)
    assert d.verdict is Verdict.SAFE_STOP and s2.is_latched
    d, _ = check_output(5000.0, s, LIM, 0.0)
    assert d.verdict is Verdict.CLAMP and d.command.value == pytest.approx(
        LIM.max_motor_velocity_rad_s
    )


def test_check_is_pure():
    s = initial_state()
    f = fb(0)
    a = check(f, Command(CommandKind.TORQUE, 20.0), s, LIM)
    b = check(f, Command(CommandKind.TORQUE, 20.0), s, LIM)
    assert a == b and s == initial_state()
