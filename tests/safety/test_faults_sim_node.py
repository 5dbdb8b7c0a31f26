"""End to end through the real stack: each fault injected in the simulated EPOS node (or the
person, or the host loop), over python-can's virtual bus, through the unchanged EposDrive, the
runtime and its supervisor — and the pass criterion asserted on the log and on the node.

Lock-step (deterministic) except the host-kill test, which needs the node's own clock.
"""

from __future__ import annotations

import functools
import math
import time

import numpy as np
import pytest
from sim_node_rig import PERIOD, sim_rig

from kneesea.app.run_backend import inject
from kneesea.hal.epos.state_machine import DeviceState
from kneesea.runtime import (
    ImpedanceMode,
    RuntimeFault,
    SineTorque,
    TorqueMode,
    TrajectoryMode,
    VariableImpedanceMode,
    ZeroTorqueMode,
)
from kneesea.safety import SafetyLimits

LIM = SafetyLimits()


@functools.cache
def fast_swing_s() -> float:
    """When the person's intended knee speed peaks in the first gait cycle (walking from 1 s,
    after a 1 s ramp): the injection point of the tests, two cycles early."""
    from kneesea.control.trajectory import normal_gait

    g = normal_gait(2.2)
    t = np.arange(0.0, 2.2, PERIOD)
    speed = np.abs([g.at(x).velocity_rad_s for x in t])
    return 1.0 + float(t[int(np.argmax(speed))]) - 2 * PERIOD


@functools.cache
def plant_knee_speed(cycle_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(times, speeds): the plant's true knee speed (rad/s) between cycles over the ramp and the
    first gait cycle of a fault-free walk in zero torque (the person carrying the orthosis)."""
    rig = sim_rig(cycle_s=cycle_s)
    truth: list[tuple[float, float]] = []
    rig.clock.call_every(
        round(PERIOD * 1e9),
        lambda now: truth.append((now * 1e-9, rig.session.plant.readout().output_angle_rad)),
        first_ns=round(PERIOD * 0.5e9),
    )
    try:
        result = rig.runtime.run(1.0 + cycle_s, mode=ZeroTorqueMode())
    finally:
        rig.close()
    assert result.latched == (), result.events
    tr = np.array(truth)
    return 0.5 * (tr[1:, 0] + tr[:-1, 0]), np.diff(tr[:, 1]) / np.diff(tr[:, 0])


def walk_and_inject(
    name: str,
    *,
    after_s: float = 0.3,
    record_plant: bool = False,
    at_s: float | None = None,
    **rig_kw,
):
    rig = sim_rig(**rig_kw)
    t_inj = fast_swing_s() if at_s is None else at_s
    truth: list[tuple[float, float]] = []
    if record_plant:  # the plant's true knee angle once per cycle (between the SYNCs)
        rig.clock.call_every(
            round(PERIOD * 1e9),
            lambda now: truth.append(
                (
                    now * 1e-9,
                    rig.session.plant.readout().output_angle_rad,
                    rig.session.plant.readout().spring_torque_nm,
                )
            ),
            first_ns=round(PERIOD * 0.5e9),
        )
    rig.runtime.at(t_inj, lambda rt: inject(name, rt, rig.session))
    try:
        result = rig.runtime.run(t_inj + after_s, mode=ZeroTorqueMode())
        df = rig.frame()
        state = rig.session.node.device_state
        emcy = rig.session.node.emcy_log
        plant_v = rig.session.plant.readout().motor_velocity_rad_s
        power = rig.session.plant.power_enabled
        setpoint_rpm = rig.session.node.velocity_setpoint_rpm
    finally:
        rig.close()
    return {
        "df": df,
        "result": result,
        "t": t_inj,
        "row": int((df.t_s >= t_inj - 1e-9).idxmax()),
        "state": state,
        "emcy": emcy,
        "truth": truth,
        "plant_v": plant_v,
        "rig": rig,
        "power": power,
        "setpoint_rpm": setpoint_rpm,
    }


def first_stop(df) -> int:
    stops = df.index[df.verdict == "safe-stop"]
    assert len(stops), "no safe stop"
    return int(stops[0])


def test_every_mode_over_canopen_after_the_calibration_with_bumpless_switches():
    """Calibrate through the node, then zero torque → torque → impedance → variable
    impedance → position, 2 s each, the person walking; no stop, each mode does its job."""
    from kneesea.control.gait_phase import KneeAnglePhaseDetector
    from kneesea.control.impedance import ImpedanceLaw
    from kneesea.control.variable_impedance import ImpedanceSchedule

    rig = sim_rig(calibrated=False, walk=False)
    walk = rig.session.walk
    rig.runtime.on_calibrated(lambda rt, r: walk.begin(rig.session.plant_time_s, rt.time_s))
    traj = walk.orthosis_trajectory()
    modes = [
        TorqueMode(SineTorque(3.0, 0.5)),
        ImpedanceMode(ImpedanceLaw(stiffness_nm_per_rad=20.0, damping_nm_s_per_rad=0.0), traj),
        VariableImpedanceMode(ImpedanceSchedule(), traj, KneeAnglePhaseDetector()),
        TrajectoryMode(traj),
    ]
    t_cal = 2.5
    for i, m in enumerate(modes):
        rig.runtime.at(t_cal + 2.0 * (i + 1), lambda rt, m=m: rt.request_mode(m))
    try:
        result = rig.runtime.run(
            t_cal + 2.0 * (len(modes) + 1), mode=ZeroTorqueMode(), calibrate=True
        )
        df = rig.frame()
    finally:
        rig.close()
    assert result.latched == (), result.events
    r = result.calibration
    assert r is not None and r.backlash_half_width_rad == pytest.approx(0.0044, rel=0.25)
    seen = list(dict.fromkeys(df["mode"]))
    assert seen == [
        "calibration",
        "zero-torque",
        "torque",
        "impedance",
        "variable-impedance",
        "trajectory",
    ]
    sp = df.torque_setpoint_nm.to_numpy()
    ok = ~np.isnan(sp)
    assert np.abs(np.diff(sp[ok])).max() <= LIM.torque_slew_nm_per_s * PERIOD + 1e-9
    # Torque mode (after its blend): the filtered torque follows the 3 N m, 0.5 Hz sine.
    tq = df[(df["mode"] == "torque") & (df.blend_weight == 1.0)]
    err = (tq.torque_setpoint_nm - tq.torque_filtered_nm).to_numpy()
    # (the paper: 1.06 N m rms with a compliant, moving subject, 6 N m at 0.1 Hz)
    assert np.sqrt(np.mean(err**2)) < 1.5
    # Impedance: the set-point is eq. (17) of the logged quantities (within the limits).
    imp = df[(df["mode"] == "impedance") & (df.blend_weight == 1.0) & (df.verdict == "ok")]
    expected = 20.0 * (imp.desired_angle_rad - imp.knee_angle_rad)
    np.testing.assert_allclose(imp.torque_setpoint_nm, expected, atol=1e-9)
    # Variable impedance: K1 in stance, K2 in swing.
    vi = df[df["mode"] == "variable-impedance"]
    assert set(vi.phase) == {"stance", "swing"}
    assert vi[vi.phase == "stance"].stiffness_nm_per_rad.max() == 100.0
    assert vi[vi.phase == "swing"].stiffness_nm_per_rad.min() == 25.0
    # Position: the stiff impedance tracks closer than the 20 N m/rad one.
    pos = df[(df["mode"] == "trajectory") & (df.blend_weight == 1.0)]
    e_pos = np.abs(pos.desired_angle_rad - pos.knee_angle_rad).mean()
    e_imp = np.abs(imp.desired_angle_rad - imp.knee_angle_rad).mean()
    assert e_pos < e_imp


# The fake-rig suite (test_faults_fake_rig.py) runs every case fast; here the ones that
# repeat a criterion already shown through the node are marked slow.
@pytest.mark.parametrize(
    ("fault", "reason"),
    [
        # The drive's velocity (0x606C) comes from the same encoder: frozen, the motor seems
        # not to follow the command either, and that rule may see it first.
        pytest.param(
            "frozen-motor-encoder",
            "motor-encoder-frozen|drive-not-following",
            marks=pytest.mark.slow,
        ),
        ("spike-motor-encoder", "motor-encoder-spike"),
        pytest.param("spike-output-encoder", "output-encoder-spike", marks=pytest.mark.slow),
        ("encoder-disagreement", "encoder-disagreement|output-encoder-spike"),
    ],
)
def test_encoder_faults_through_the_node_stop_within_two_cycles(fault, reason):
    out = walk_and_inject(fault)
    df, k0 = out["df"], out["row"]
    k = first_stop(df)
    # The node applies the fault from the next SYNC: the first affected sample is row k0 + 1;
    # the stop comes within two cycles of it.
    assert k0 + 1 <= k <= k0 + 3
    assert set(df.reasons[k].split("|")) & set(reason.split("|"))
    assert out["state"] is not DeviceState.OPERATION_ENABLE  # the drive was stopped


def test_frozen_output_encoder_through_the_node_stops_within_two_cycles_above_the_limit():
    """The two-cycle claim holds only where the knee is faster than the detection speed the
    limits imply (2.61 rad/s at 200 Hz, docs/safety.md); the simulated person reaches it when
    walking at the normal adult cadence (1.1 s), not at the paper's 2.2 s treadmill pace
    (next test). Inject two cycles before the plant's true peak knee speed, and check that the
    true speed exceeds the limit over the speed window at the last count and the frozen
    samples."""
    v_min = LIM.frozen_output_detection_speed_rad_s(PERIOD)
    t, v = plant_knee_speed(1.1)
    t_peak = float(t[np.argmax(np.abs(v))])
    t_inj = round(t_peak / PERIOD) * PERIOD - 2 * PERIOD
    around = (t > t_inj - LIM.knee_speed_window_s - 2 * PERIOD) & (t < t_inj + 3 * PERIOD)
    assert np.abs(v[around]).min() > v_min + 0.5, (np.abs(v[around]).min(), v_min)
    out = walk_and_inject("frozen-output-encoder", at_s=t_inj, cycle_s=1.1)
    df, k0 = out["df"], out["row"]
    k = first_stop(df)
    assert k0 + 1 <= k <= k0 + 3
    assert "output-encoder-frozen" in df.reasons[k].split("|")
    assert out["state"] is not DeviceState.OPERATION_ENABLE


def test_at_the_treadmill_pace_the_knee_stays_below_the_frozen_output_detection_speed():
    """Walking at 2.2 s per cycle the person, carrying the orthosis in zero torque, moves the
    knee at 1.9 rad/s at most (the intended gait: 2.8 rad/s): below the speed at which a frozen
    output encoder is sure to be caught within two cycles, and the end-to-end run at 1.69 rad/s
    is not caught by that rule at all (the documented detection limit, docs/safety.md; the
    current/torque consistency rule catches it, next test)."""
    _, v = plant_knee_speed(2.2)
    assert np.abs(v).max() < LIM.frozen_output_detection_speed_rad_s(PERIOD)
    assert 1.5 < np.abs(v).max() < 2.2


def test_slow_frozen_output_encoder_is_caught_by_the_current_torque_rule():
    """At the treadmill pace the frozen-output rule cannot prove the freeze (previous test):
    the torque loop then holds the motor against the frozen reading, the current rises while
    the deflection shows nothing, and the current/torque consistency rule stops the orthosis
    within 0.2 s of the freeze, the real spring torque staying under the torque limit
    (measured 0.125 s and 13.2 N m: the spring winds up while the motor brakes at
    the freeze, before the current can say anything; docs/safety.md)."""
    out = walk_and_inject("frozen-output-encoder", record_plant=True)
    df, k0 = out["df"], out["row"]
    k = first_stop(df)
    assert "current-torque-mismatch" in df.reasons[k].split("|")
    assert df.t_s[k] - out["t"] <= 0.2
    # the fault-free walk before the freeze never counted a short sample: no earlier stop
    assert k > k0 + LIM.drivetrain.min_cycles
    truth = np.array(out["truth"])
    before = truth[(truth[:, 0] >= out["t"]) & (truth[:, 0] <= df.t_s[k] + PERIOD)]
    assert np.abs(before[:, 2]).max() < LIM.torque_limit_nm, np.abs(before[:, 2]).max()
    assert out["state"] is not DeviceState.OPERATION_ENABLE


@pytest.mark.parametrize(
    ("fault", "code"),
    [
        ("emcy-overcurrent", 0x2310),
        pytest.param("emcy-overtemperature", 0x4210, marks=pytest.mark.slow),
        pytest.param("emcy-undervoltage", 0x3220, marks=pytest.mark.slow),
    ],
)
def test_emcy_through_the_node_safe_state_code_logged_no_automatic_reset(fault, code):
    out = walk_and_inject(fault, after_s=0.5)
    df, k0 = out["df"], out["row"]
    k = first_stop(df)
    assert k == k0 + 1
    assert df.reasons[k] == "drive-fault" and df.fault_code[k] == code
    assert (df.verdict[k:] == "safe-stop").all() and (df.fault_code[k:] == code).all()
    assert out["state"] is DeviceState.FAULT  # still in fault: nothing reset it
    assert out["result"].fault_code == code


def test_supply_loss_through_the_node():
    out = walk_and_inject("supply-loss", after_s=0.1, wait_s=0.02)
    df, k0 = out["df"], out["row"]
    k = first_stop(df)
    assert k == k0 + 1 and df.fault_code[k] == 0x3220
    assert not out["power"]  # the power stage is off


def test_hyperextension_through_the_plant_stops_within_one_cycle():
    # In mid-stance (35 % of the first cycle, the knee near 7°) the person pushes 0.6 rad back.
    out = walk_and_inject("hyperextension", after_s=0.4, at_s=1.0 + 0.35 * 2.2)
    df = out["df"]
    outside = df.index[df.knee_angle_rad < LIM.hard_min_knee_rad]
    assert len(outside)
    assert first_stop(df) == int(outside[0]) and df.reasons[int(outside[0])] == "hard-range"


def test_overspeed_through_the_plant_stops_within_two_cycles():
    out = walk_and_inject("overspeed", record_plant=True)
    df = out["df"]
    truth = np.array(out["truth"])
    speed = np.abs(np.diff(truth[:, 1]) / np.diff(truth[:, 0]))
    fast = np.flatnonzero(speed > LIM.max_knee_speed_rad_s)
    assert len(fast), "the jerk should exceed 55 rpm"
    t_fast = truth[fast[0] + 1, 0]  # the true speed exceeded the limit by this cycle
    k = first_stop(df)
    assert df.reasons[k] == "overspeed"
    assert df.t_s[k] <= t_fast + 2 * PERIOD + 1e-9


def test_nan_setpoint_never_reaches_the_node():
    out = walk_and_inject(RuntimeFault.NAN_SETPOINT.value)
    df, k0 = out["df"], out["row"]
    assert first_stop(df) == k0 and df.reasons[k0] == "setpoint-not-finite"
    assert out["state"] is not DeviceState.OPERATION_ENABLE


def test_loop_stall_watchdog_quick_stops_the_node_within_three_missed_cycles():
    rig = sim_rig()
    t_inj = fast_swing_s()
    seen: list[DeviceState] = []

    def probe(now_ns: int) -> None:
        # During the stall, once the watchdog has tripped: wait (wall time, generously: a
        # loaded machine may keep the bus thread off the CPU) for the node to take the
        # frame, then look at the drive (no SYNC has been sent since).
        if rig.watchdog.tripped and not seen:
            deadline = time.monotonic() + 10.0
            node = rig.session.node
            while node.device_state is DeviceState.OPERATION_ENABLE:
                if time.monotonic() > deadline:
                    break
                time.sleep(0.005)
            seen.append(node.device_state)

    rig.clock.call_every(round(PERIOD * 1e9), probe)
    rig.runtime.at(t_inj, lambda rt: rt.inject(RuntimeFault.LOOP_STALL))
    try:
        rig.runtime.run(t_inj + 0.4, mode=ZeroTorqueMode())
        df = rig.frame()
    finally:
        rig.close()
    wd = rig.watchdog
    assert wd.tripped
    assert wd.trip_time_ns * 1e-9 - wd.last_kick_before_trip_ns * 1e-9 <= 3.5 * PERIOD + 1e-9
    assert wd.trip_time_ns * 1e-9 < t_inj + 0.2  # during the stall
    assert seen == [DeviceState.QUICK_STOP_ACTIVE]
    k0 = int((df.t_s >= t_inj - 1e-9).idxmax())
    assert "loop-stall" in df.reasons[k0 + 1].split("|")


def test_estop_release_causes_no_motion_and_restart_needs_a_command():
    rig = sim_rig()
    t_inj = fast_swing_s()
    rig.runtime.at(t_inj, lambda rt: rt.inject(RuntimeFault.ESTOP))
    try:
        rig.runtime.run(t_inj + 1.5, mode=ZeroTorqueMode())
        df = rig.frame()
        k = first_stop(df)
        assert df.reasons[k] == "estop"
        after = df[df.t_s > t_inj + 1.1]  # released at +1 s
        assert not after.estop.any() and (after.verdict == "safe-stop").all()
        # Nothing drives the motor: power stage off, zero set-point, no command sent (the
        # person still walks and back-drives the passive orthosis).
        assert after.motor_velocity_cmd_rad_s.isna().all()
        assert not rig.session.plant.power_enabled
        assert rig.session.node.velocity_setpoint_rpm == 0
        assert rig.session.node.device_state is not DeviceState.OPERATION_ENABLE
        rig.runtime.request_restart()
        result = rig.runtime.run(0.5)
        assert any("restart accepted" in e for _, e in result.events)
        assert rig.frame().verdict.iloc[-1] != "safe-stop"
        assert rig.session.node.device_state is DeviceState.OPERATION_ENABLE
    finally:
        rig.close()


def test_silent_node_host_reports_it_and_the_node_stops_on_its_heartbeat_timeout():
    """Bus unplugged: the host sees stale feedback within its tolerance (15 ms); the node,
    no longer hearing the host's heartbeat, faults within its 3 × 50 ms consumer time-out."""
    out = walk_and_inject("bus-unplug", after_s=0.25, wait_s=0.02)
    df, k0 = out["df"], out["row"]
    k = first_stop(df)
    assert df.reasons[k] in ("feedback-stale", "link-lost")
    assert k - k0 <= round(LIM.max_stale_s / PERIOD) + 2
    hb = [t for t, code in out["emcy"] if code == 0x8130]
    assert hb and hb[0] - out["t"] <= 3 * 0.05 + 2 * PERIOD


def test_dropped_frames_are_tolerated():
    # The default wait (0.25 s of wall time): with 0.02 s, a loaded machine that keeps the
    # bus thread off the CPU for a few reads in a row made this test stop on stale feedback.
    rig = sim_rig()
    t_inj = fast_swing_s()
    from kneesea.sim.epos_faults import SimFault

    rig.runtime.at(
        t_inj, lambda rt: rig.session.node.inject(SimFault.DROP_FRAMES, probability=0.03)
    )
    try:
        result = rig.runtime.run(t_inj + 0.6, mode=ZeroTorqueMode())
        df = rig.frame()
        dropped = rig.session.node.frames_dropped
    finally:
        rig.close()
    assert dropped > 0
    assert result.latched == ()
    assert (df[df.t_s > t_inj].sample_time_s.diff() == 0).any() or dropped > 0


@pytest.mark.slow
def test_host_kill_real_time_node_stops_on_its_heartbeat_consumer():
    """Real time: the host dies (no SYNC, no heartbeat); the node faults (EMCY 0x8130) within
    3 × 50 ms of node time."""
    from kneesea.app.run_backend import open_sim_session
    from kneesea.model.params import paper_control_loop, paper_sea

    sess = open_sim_session(sea=paper_sea(3), loop=paper_control_loop())
    try:
        sess.drive.enable()
        for _ in range(20):
            sess.drive.read_feedback()
            sess.drive.send_velocity(5.0)
            time.sleep(PERIOD)
        t_kill = sess.plant_time_s
        sess.drive.stop_heartbeat()  # and no more cycles
        time.sleep(0.5)
        hb = [t for t, code in sess.node.emcy_log if code == 0x8130]
        assert hb, sess.node.emcy_log
        assert hb[0] - t_kill <= 3 * 0.05 + 0.01
        assert sess.node.device_state in (
            DeviceState.FAULT,
            DeviceState.FAULT_REACTION_ACTIVE_ENABLED,
        )
        assert math.isclose(sess.plant.readout().motor_velocity_rad_s, 0.0, abs_tol=1.0)
    finally:
        sess.close()


def test_late_frames_beyond_the_tolerance_stop_on_stale_feedback():
    """The node's frames leave 20 ms (4 cycles) late: more than the 15 ms of stale feedback
    allowed."""
    out = walk_and_inject("late-frames", after_s=0.1, wait_s=0.02)
    df, k0 = out["df"], out["row"]
    k = first_stop(df)
    assert df.reasons[k] == "feedback-stale"
    assert k - k0 <= round(LIM.max_stale_s / PERIOD) + 2
