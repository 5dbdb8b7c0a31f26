"""The supervisor's restructured hot path decides exactly as the rules evaluated the
straightforward way (``reference_supervisor``): every Decision field and every state slot,
cycle by cycle, over a seeded stream of walking cycles with faults that trip every stop rule,
clamps, malformed inputs, restarts and outside latches."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from kneesea.hal import DriveFault, DriveState, FaultSeverity
from kneesea.safety import (
    Command,
    CommandKind,
    Reason,
    SafetyFeedback,
    SafetyLimits,
    Supervisor,
    SupervisorState,
)

from .reference_supervisor import ReferenceSupervisor

DT = 0.005
_FAULT = DriveFault(0x2310, "over_current", "current too high", FaultSeverity.FAULT)
_WARN = DriveFault(0x4210, "temperature", "warm", FaultSeverity.WARNING)


def _same(a: object, b: object) -> bool:
    """Equal and of the same type, floats bit for bit, recursively through tuples."""
    if type(a) is not type(b):
        return False
    if isinstance(a, tuple):
        return len(a) == len(b) and all(map(_same, a, b))  # type: ignore[arg-type]
    if isinstance(a, float):  # bit for bit: NaN equals NaN, -0.0 differs from 0.0
        if a != a:
            return b != b  # type: ignore[comparison-overlap]
        return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)  # type: ignore[arg-type]
    return a == b


def _state_diff(a: SupervisorState, b: SupervisorState) -> list[str]:
    out = []
    for name in SupervisorState.__slots__:
        x, y = getattr(a, name), getattr(b, name)
        if hasattr(x, "maxlen"):  # deques compared as tuples
            x, y = tuple(x), tuple(y)
        if not _same(x, y):
            out.append(f"{name}: {x!r} != {y!r}")
    return out


def _faulty(k: int, rng: random.Random, state: dict) -> tuple[object, object]:
    """Feedback and command of cycle k: a walking knee, with a fault now and then."""
    t = k * DT
    knee = math.radians(35.0 + 30.0 * math.sin(2 * math.pi * 0.9 * t))
    w = 60.0 * math.cos(2 * math.pi * 0.9 * t)
    state["motor"] += w * DT
    kw: dict[str, object] = dict(
        time_s=t,
        sample_time_s=t,
        period_s=DT,
        drive_state=DriveState.ENABLED,
        motor_angle_rad=state["motor"],
        knee_angle_rad=knee,
        deflection_rad=0.002 * math.sin(7 * t),
        current_a=0.3 * math.sin(3 * t),
        motor_velocity_rad_s=w,
        measured_torque_nm=5.0 * math.sin(7 * t),
    )
    cmd: object = Command(CommandKind.TORQUE, 8.0 * math.sin(2 * math.pi * 0.9 * t))
    fault = rng.randrange(60)
    if fault == 0:
        kw["estop_pressed"] = True
    elif fault == 1:
        kw["link_ok"] = False
    elif fault == 2:
        kw["missed_cycles"] = rng.choice([1, 2, 3, 5])
    elif fault == 3:
        kw["watchdog_tripped"] = True
    elif fault == 4:
        kw["drive_faults"] = rng.choice([(_FAULT,), (_WARN,), (_WARN, _FAULT), ("junk",)])
    elif fault == 5:
        kw["drive_state"] = rng.choice([DriveState.FAULT, DriveState.DISABLED, "on"])
    elif fault == 6:
        name = rng.choice(["knee_angle_rad", "current_a", "motor_velocity_rad_s", "time_s"])
        kw[name] = rng.choice([math.nan, math.inf, True, np.float64(0.1), "x", None])
    elif fault == 7:
        kw["sample_time_s"] = state["held"]  # a stale motor sample
    elif fault == 8:
        kw["output_sample_time_s"] = rng.choice([state["held"], t - DT, t])
    elif fault == 9:
        kw["motor_angle_rad"] = state["motor"] + rng.choice([5.0, -3.0, 0.5])  # spike
    elif fault == 10:
        kw["knee_angle_rad"] = knee + rng.choice([0.3, -0.05, 0.01])  # spike / speed
    elif fault == 11:
        kw["deflection_rad"] = rng.choice([0.2, -0.5])
    elif fault == 12:
        kw["measured_torque_nm"] = rng.choice([80.0, -200.0, math.nan])
    elif fault == 13:
        kw["knee_angle_rad"] = math.radians(rng.choice([125.0, -10.0, 118.0, 2.0]))
    elif fault == 14:
        kw["current_a"] = rng.choice([8.0, -8.0, 2.0])  # current without torque
    elif fault == 15:
        kw["motor_velocity_rad_s"] = rng.choice([-w, w + 200.0, 0.0])  # not following
    elif fault == 16:
        kw["referenced"] = False
    elif fault == 17:
        cmd = Command(CommandKind.TORQUE, rng.choice([60.0, -45.0, 2e4, math.nan, math.inf]))
    elif fault == 18:
        cmd = rng.choice(
            [
                Command(CommandKind.IDLE, 0.0),
                Command(CommandKind.MOTOR_VELOCITY, rng.choice([3.0, 400.0, -1e3])),
                ("torque", 1.0),
                Command("torque", 1.0),  # type: ignore[arg-type]
                Command(CommandKind.TORQUE, np.float64(1.0)),
            ]
        )
    elif fault == 19:
        kw["motor_velocity_rad_s"] = None
    elif fault == 20:
        kw["measured_torque_nm"] = None
    if state["frozen"] > 0:  # both encoders stuck while the motor is driven
        state["frozen"] -= 1
        kw["motor_angle_rad"] = state["stuck_motor"]
        kw["knee_angle_rad"] = state["stuck_knee"]
        kw["current_a"] = 3.0
        kw["motor_velocity_rad_s"] = 0.0
    elif fault == 21:
        state["frozen"] = rng.randrange(2, 12)
        state["stuck_motor"] = kw["motor_angle_rad"]
        state["stuck_knee"] = kw["knee_angle_rad"]
    if state["stale"] > 0:  # a run of stale samples
        state["stale"] -= 1
        kw["sample_time_s"] = state["held"]
    elif fault == 22:
        state["stale"] = rng.randrange(2, 8)
    else:
        state["held"] = kw["sample_time_s"]
    if state["ct"] > 0:  # current without the spring torque it implies, sustained
        state["ct"] -= 1
        kw["current_a"] = 9.0 if w >= 0.0 else -9.0
        kw["deflection_rad"] = 0.0
    elif fault == 24:
        state["ct"] = rng.randrange(3, 20)
    if state["over"] > 0:  # a run of overrunning cycles
        state["over"] -= 1
        kw["missed_cycles"] = 1
    elif fault == 25:
        state["over"] = rng.randrange(3, 30)
    if fault == 23:
        return ("not feedback",), cmd
    return SafetyFeedback(**kw), cmd  # type: ignore[arg-type]


def _replay(seed: int, cycles: int, limits: SafetyLimits) -> set[Reason]:
    rng = random.Random(seed)
    new, ref = Supervisor(limits), ReferenceSupervisor(limits)
    gen = {"motor": 0.0, "held": 0.0, "frozen": 0, "stale": 0, "ct": 0, "over": 0}
    seen: set[Reason] = set()
    for k in range(cycles):
        fb, cmd = _faulty(k, rng, gen)
        d_new, d_ref = new.check(fb, cmd), ref.check(fb, cmd)  # type: ignore[arg-type]
        assert _same(d_new, d_ref), (k, d_new, d_ref)
        seen.update(d_ref.reasons)
        v = (
            d_ref.command.value * rng.choice([20.0, 50.0, 1.0])
            if rng.random() < 0.97
            else rng.choice([math.nan, 1e4])
        )
        o_new, o_ref = new.check_output(v, k * DT), ref.check_output(v, k * DT)
        assert _same(o_new, o_ref), (k, o_new, o_ref)
        seen.update(o_ref.reasons)
        if rng.random() < 0.002:
            l_new = new.latch(Reason.HOST_FAILURE, k * DT, "telemetry")
            l_ref = ref.latch(Reason.HOST_FAILURE, k * DT, "telemetry")
            assert _same(l_new, l_ref), (k, l_new, l_ref)
        assert not _state_diff(new.state, ref.state), (k, _state_diff(new.state, ref.state))
        if (
            ref.state.latched
            and rng.random() < 0.1
            and isinstance(fb, SafetyFeedback)
            and type(fb.drive_state) is DriveState
            and all(isinstance(f, DriveFault) for f in fb.drive_faults)
        ):
            # (the frozen reference predates RestartResult.refusals; the malformed feedback it
            # raised on is refused now: test_supervisor.py::test_a_restart_on_feedback_…)
            r_new, r_ref = new.restart(fb), ref.restart(fb)
            assert (r_new.accepted, r_new.detail) == (r_ref.accepted, r_ref.detail), k
            assert not _state_diff(new.state, ref.state), k
            gen["motor"] = fb.motor_angle_rad if _finite_float(fb.motor_angle_rad) else 0.0
    return seen


def _finite_float(x: object) -> bool:
    return type(x) is float and math.isfinite(x)


# Every rule the supervisor has (OPERATOR_STOP is the runtime's, never the supervisor's).
_RULES = set(Reason) - {Reason.OPERATOR_STOP}


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_fast_path_decides_as_the_reference_rules(seed):
    seen = _replay(seed, 6000, SafetyLimits())
    # The stream is no vacuous comparison: it tripped (nearly) every rule.
    assert len(seen & _RULES) >= len(_RULES) - 2, sorted(r.value for r in _RULES - seen)


def test_the_stream_trips_every_rule():
    seen: set[Reason] = set()
    for seed in (1, 2, 3, 4):
        seen |= _replay(seed, 6000, SafetyLimits())
    assert seen >= _RULES, sorted(r.value for r in _RULES - seen)


def test_the_fast_path_decides_as_the_reference_with_other_limits():
    lim = SafetyLimits(torque_limit_nm=6.0, max_knee_speed_rad_s=4.0, frozen_cycles=2)
    _replay(7, 4000, lim)
