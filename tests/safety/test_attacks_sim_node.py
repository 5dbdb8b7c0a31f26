"""Every stop is a real stop (issue 11, item 3), through the real stack on the lock-step
simulated EPOS: the quick stop brings the motor from full speed to rest in ≤ 100 ms, and a
foreign set-point on the bus, a SYNC flood and a 1e6 N m request each end in a latched stop
with the spring torque (the plant's truth, sampled between the SYNCs) never above 1.2 × the
15 N m torque limit, and the knee never driven out of the hard range after the stop.

A foreign bus participant is a second python-can bus on the session's virtual channel, driven
by the simulated clock's timers: deterministic whatever the machine's load.
"""

from __future__ import annotations

import math

import can
import numpy as np
import pytest
from sim_node_rig import PERIOD, sim_rig

from kneesea.hal.epos.od import SYNC_COB_ID
from kneesea.runtime import ConstantTorque, TorqueMode, ZeroTorqueMode
from kneesea.safety import SafetyLimits
from kneesea.units import rpm_to_rad_s

LIM = SafetyLimits()
TORQUE_BOUND = 1.2 * LIM.torque_limit_nm
FULL_SPEED = rpm_to_rad_s(8200.0)
T_ATTACK = 1.5


def _record_truth(rig) -> list[tuple[float, ...]]:
    """(time, spring torque, knee angle, motor velocity, power on) of the plant, per cycle."""
    truth: list[tuple[float, ...]] = []

    def sample(now_ns: int) -> None:
        r = rig.session.plant.readout()
        truth.append(
            (
                now_ns * 1e-9,
                r.spring_torque_nm,
                r.output_angle_rad,
                r.motor_velocity_rad_s,
                float(rig.session.plant.power_enabled),
            )
        )

    rig.clock.call_every(round(PERIOD * 1e9), sample, first_ns=round(PERIOD * 0.5e9))
    return truth


def _attack(kind: str, after_s: float = 0.5):
    rig = sim_rig()
    intruder = can.Bus(interface="virtual", channel=rig.session.channel)
    truth = _record_truth(rig)
    mode = ZeroTorqueMode()
    if kind == "foreign-rpdo":  # 8000 rpm in the set-point RPDO, after ours, every period
        frame = can.Message(
            arbitration_id=0x201,
            data=(8000).to_bytes(4, "little", signed=True),
            is_extended_id=False,
        )
        rig.clock.call_every(
            round(PERIOD * 1e9),
            lambda now: intruder.send(frame) if now * 1e-9 >= T_ATTACK else None,
            first_ns=round(PERIOD * 0.6e9),
        )
    elif kind == "sync-flood":  # a second SYNC producer at 2 kHz
        sync = can.Message(arbitration_id=SYNC_COB_ID, data=b"", is_extended_id=False)
        rig.clock.call_every(
            500_000,
            lambda now: intruder.send(sync) if now * 1e-9 >= T_ATTACK else None,
            first_ns=250_000,
        )
    else:  # a mode asking 1e6 N m from the start
        mode = TorqueMode(ConstantTorque(1e6))
    try:
        result = rig.runtime.run(T_ATTACK + after_s, mode=mode)
        df = rig.frame()
    finally:
        rig.close()
        intruder.shutdown()
    return result, df, np.array(truth)


@pytest.mark.parametrize(
    ("kind", "reason"),
    [
        ("foreign-rpdo", "drive-not-following"),
        pytest.param("sync-flood", None, marks=pytest.mark.slow),
        ("torque-1e6", "setpoint-implausible"),
    ],
)
def test_attack_ends_in_a_stop_with_bounded_torque(kind, reason):
    result, df, truth = _attack(kind)
    assert result.latched, "no safe stop"
    if reason is not None:
        assert result.latched[0].value == reason
    stop = int((df.verdict == "safe-stop").idxmax())
    t_stop = float(df.t_s[stop])
    if kind != "torque-1e6":
        assert T_ATTACK <= t_stop <= T_ATTACK + 4 * PERIOD
    # The spring torque the plant really carries, and what the log measured.
    assert np.max(np.abs(truth[:, 1])) <= TORQUE_BOUND
    assert np.nanmax(np.abs(df.torque_measured_nm)) <= TORQUE_BOUND
    # After the stop the drive never drives the knee out of the hard range: the quick stop
    # brings the motor to rest and the driver disables it (power off) within 100 ms and a
    # period; what moves after that is the person.
    after = truth[truth[:, 0] >= t_stop]
    assert (after[:, 2] >= LIM.hard_min_knee_rad).all()
    assert (after[:, 2] <= LIM.hard_max_knee_rad).all()
    off = after[after[:, 0] >= t_stop + 0.1 + PERIOD]
    assert len(off) and not off[:, 4].any()
    # Nothing but zero was commanded after it, and the last rows show the power stage off.
    assert df.motor_velocity_cmd_rad_s[stop:].fillna(0.0).eq(0.0).all()
    assert df.drive_state.iloc[-1] in ("disabled", "fault")


def test_quick_stop_brings_the_motor_from_full_speed_to_rest_within_100_ms():
    rig = sim_rig(walk=False)
    drive = rig.session.drive
    truth = _record_truth(rig)
    period_ns = round(PERIOD * 1e9)
    try:
        drive.enable()
        for _ in range(30):  # 150 ms at the full-speed set-point (60 ms at 10 A to get there)
            drive.read_feedback()
            drive.send_velocity(FULL_SPEED)
            rig.clock.sleep_until_ns(rig.clock.now_ns() + period_ns)
        drive.read_feedback()
        v0 = rig.session.plant.readout().motor_velocity_rad_s
        t0 = rig.clock.now_ns() * 1e-9
        drive.quick_stop()
        for _ in range(40):
            rig.clock.sleep_until_ns(rig.clock.now_ns() + period_ns)
            drive.read_feedback()
        state = rig.session.node.device_state
    finally:
        rig.session.close()
    tr = np.array(truth)
    # The 24 V supply (0.9 × 24 V against k_t = 0.03 V s/rad of back-EMF) and the loaded
    # spring keep the motor below its rated 8200 rpm: this is its full speed here.
    assert 0.55 * FULL_SPEED < v0 < FULL_SPEED
    after = tr[tr[:, 0] > t0]
    rest = after[np.abs(after[:, 3]) < 1.0]
    assert len(rest), "the motor did not come to rest"
    t_rest = float(rest[0, 0]) - t0
    decel = rpm_to_rad_s(100_000.0)  # 0x6085 as the driver configures it (rad/s²)
    assert v0 / decel - PERIOD <= t_rest <= v0 / decel + 2 * PERIOD <= 0.1
    assert math.isclose(FULL_SPEED / decel, 0.082, abs_tol=1e-3)  # from 8200 rpm: 82 ms
    assert state.name == "SWITCH_ON_DISABLED"  # the driver disabled it once at rest
