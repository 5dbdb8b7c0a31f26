"""The current/torque consistency rule on scripted feedback (``kneesea.safety.drivetrain``)."""

from __future__ import annotations

import dataclasses
import math

import feedback
import pytest
from feedback import DT

from kneesea.hal import DriveState
from kneesea.model.params import paper_sea
from kneesea.model.validation import ParameterError
from kneesea.safety import Command, CommandKind, SafetyFeedback, SafetyLimits, check, initial_state
from kneesea.safety.drivetrain import DrivetrainBounds

LIM = SafetyLimits()
B = LIM.drivetrain
TORQUE0 = Command(CommandKind.TORQUE, 0.0)
WARMUP = 5  # fault-free cycles before the scripted event (the rule needs two earlier samples)


def fb(k: int, **kw) -> SafetyFeedback:
    """The supervisor tests' feedback of cycle k, with the drive's velocity reading 0."""
    return feedback.fb(k, **{"motor_velocity_rad_s": 0.0, **kw})


def first_stop(feedbacks, limits=LIM) -> int | None:
    state = initial_state()
    for k, f in enumerate(feedbacks):
        d, state = check(f, TORQUE0, state, limits)
        if d.verdict.value == "safe-stop":
            assert [r.value for r in d.reasons] == ["current-torque-mismatch"], d.detail
            return k
    return None


def held_current(currents, deflection=0.0):
    """The motor at rest, the given currents (A) after the warm-up, a constant deflection."""
    seq = [0.0] * WARMUP + list(currents)
    return [fb(k, current_a=i, deflection_rad=deflection) for k, i in enumerate(seq)]


def test_defaults_come_from_the_paper_sea_and_the_margin_is_two_output_counts():
    sea = paper_sea()
    assert B.gear_ratio == sea.gear.ratio
    assert B.torque_constant_nm_per_a == sea.motor.torque_constant_nm_per_a
    assert B.efficiency == sea.gear.efficiency
    assert B.motor_inertia_kg_m2 == pytest.approx(sea.equivalent_inertia_kg_m2 / 150.0**2)
    assert B.margin_nm == pytest.approx(2 * 2 * math.pi / 2000 * 106.0)
    assert (B.min_cycles, B.window_cycles) == (6, 12)


def test_least_spring_torque_is_the_forward_efficiency_share_of_the_net_motor_torque():
    i = 5.0
    net = B.torque_constant_nm_per_a * i - B.motor_coulomb_nm
    expected = (1 - B.parameter_uncertainty) * B.efficiency * B.gear_ratio * net
    low = B.least_spring_torque_nm(current_a=i, motor_speed_rad_s=0.0, motor_accel_rad_s2=0.0)
    assert low == pytest.approx(expected - B.output_coulomb_nm)
    # The whole current accelerating the rotor implies no spring torque at all.
    a = B.torque_constant_nm_per_a * i / B.motor_inertia_kg_m2
    assert B.least_spring_torque_nm(current_a=i, motor_speed_rad_s=0.0, motor_accel_rad_s2=a) < 0


def test_bad_parameters_are_refused_naming_the_field():
    with pytest.raises(ParameterError, match="parameter_uncertainty"):
        DrivetrainBounds.from_sea(paper_sea(), parameter_uncertainty=1.0)
    with pytest.raises(ParameterError, match="min_cycles"):
        dataclasses.replace(B, min_cycles=B.window_cycles + 1)
    with pytest.raises(ParameterError, match="efficiency"):
        dataclasses.replace(B, efficiency=0.0)
    with pytest.raises(ParameterError, match="drivetrain"):
        SafetyLimits(drivetrain=None)  # type: ignore[arg-type]


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_sustained_mismatch_stops_after_exactly_min_cycles(sign):
    """5 A held, the deflection showing nothing: the stop comes on the min_cycles-th sample."""
    k = first_stop(held_current([sign * 5.0] * 40))
    assert k == WARMUP + B.min_cycles - 1


def test_deflection_opposite_to_the_current_is_a_mismatch_too():
    k = first_stop(held_current([5.0] * 40, deflection=-0.02))
    assert k == WARMUP + B.min_cycles - 1


def test_current_matched_by_the_deflection_runs_on():
    i = 5.0
    low = B.least_spring_torque_nm(current_a=i, motor_speed_rad_s=0.0, motor_accel_rad_s2=0.0)
    for delta in (low / B.max_spring_stiffness_nm_per_rad, 0.1):
        assert first_stop(held_current([i] * 200, deflection=delta)) is None
    # ... and a shortfall within the margin is tolerated
    delta = (low - 0.9 * B.margin_nm) / B.max_spring_stiffness_nm_per_rad
    assert first_stop(held_current([i] * 200, deflection=delta)) is None


def test_brief_saturations_do_not_stop():
    """A 200 Hz set-point step saturates the current (10 A) for one or two samples, the
    deflection not yet showing it; repeated every few cycles, fewer than min_cycles fall in
    any window."""
    period = B.window_cycles // (B.min_cycles - 1) + 1
    for burst in (1, 2):
        pattern = ([10.0] * burst + [0.0] * (period * burst - burst)) * 30
        assert first_stop(held_current(pattern)) is None
        assert sum(pattern[: B.window_cycles]) / 10.0 < B.min_cycles


def test_a_chattering_current_half_of_the_time_stops_within_the_window():
    """Two short samples, two not (a velocity loop stuck against the frozen reading, as the
    end-to-end run shows): stopped once min_cycles short samples fall in the window."""
    k = first_stop(held_current([3.4, 3.4, 0.1, 0.1] * 20))
    assert k is not None and k - WARMUP < B.window_cycles


def test_fast_accelerating_swing_at_the_current_limit_does_not_stop():
    """10 A accelerating the free rotor (k_t i = J_m θ̈_m) with no spring torque, then braking:
    the inertia term, from the drive's own velocity, accounts for the current."""
    a = B.torque_constant_nm_per_a * 10.0 / B.motor_inertia_kg_m2
    seq, w, th = [], 0.0, 0.0
    for k in range(80):
        phase = k - WARMUP
        cur = 0.0 if phase < 0 else (10.0 if phase < 10 else (-10.0 if phase < 20 else 0.0))
        w_next = w + cur / 10.0 * a * DT
        th += 0.5 * (w + w_next) * DT
        w = w_next
        seq.append(fb(k, current_a=cur, motor_velocity_rad_s=w, motor_angle_rad=th))
    assert max(abs(f.motor_velocity_rad_s or 0.0) for f in seq) > 500.0
    assert first_stop(seq) is None


def test_not_counted_before_the_calibration_nor_while_disabled():
    feedbacks = [f._replace(referenced=False) for f in held_current([5.0] * 40)]
    assert first_stop(feedbacks) is None
    # disabled: the drive state rule is not triggered by an IDLE-free torque command here, so
    # check the rule alone through the state it keeps
    state = initial_state()
    for f in held_current([5.0] * 40):
        _, state = check(
            f._replace(drive_state=DriveState.DISABLED),
            Command(CommandKind.IDLE, 0.0),
            state,
            LIM,
        )
    assert state.ct_short == ()


def test_the_stop_is_latched():
    state = initial_state()
    fbs = held_current([5.0] * 10 + [0.0] * 30)
    verdicts = []
    for f in fbs:
        d, state = check(f, TORQUE0, state, LIM)
        verdicts.append(d.verdict.value)
    k = verdicts.index("safe-stop")
    assert all(v == "safe-stop" for v in verdicts[k:])
