"""Modes, gait-phase detection, the variable-impedance schedule and bumpless switching."""

from __future__ import annotations

import numpy as np
import pytest
from fake_rig import make_rig

from kneesea.control.gait_phase import FootSwitchPhaseDetector, GaitPhase, KneeAnglePhaseDetector
from kneesea.control.impedance import ImpedanceLaw
from kneesea.control.trajectory import (
    DelayedTrajectory,
    HoldTrajectory,
    normal_gait,
)
from kneesea.control.variable_impedance import ImpedanceSchedule
from kneesea.runtime import (
    ConstantTorque,
    ImpedanceMode,
    ModeInput,
    SineTorque,
    TorqueMode,
    TrajectoryMode,
    VariableImpedanceMode,
    ZeroTorqueMode,
)
from kneesea.runtime.switching import enter, step, switch

DT = 0.005


def inp(t, theta=0.0, omega=0.0, contact=None):
    return ModeInput(t, DT, theta, omega, 0.0, contact)


def test_trajectory_velocity_is_the_derivative_of_the_angle():
    g = normal_gait(2.2)
    t = np.linspace(0, 2.2, 2001)
    th = np.array([g.at(x).angle_rad for x in t])
    w = np.array([g.at(x).velocity_rad_s for x in t])
    np.testing.assert_allclose(np.gradient(th, t)[5:-5], w[5:-5], atol=2e-3)
    assert g.at(0.3).angle_rad == pytest.approx(g.at(2.5).angle_rad)  # periodic


def test_fourier_fit_reproduces_the_gait_data_table():
    """The shipped data's mean knee flexion (51 rows) against the fit: RMS ≈ 0.09° per README."""
    from kneesea.model.gait import load_normative_gait

    data = load_normative_gait()
    s = data.cycle_fraction
    deg = data.flexion_deg_mean
    g = normal_gait(1.0)
    fit = np.degrees([g.at(x).angle_rad for x in s])
    assert np.sqrt(np.mean((fit - deg) ** 2)) < 0.1


def test_angle_phase_detector_on_the_normal_gait():
    """Swing onset near toe-off (60 %), stance onset near heel strike (100 %)."""
    cycle = 2.2
    g = normal_gait(cycle)
    det = KneeAnglePhaseDetector()
    st = det.initial_state(GaitPhase.STANCE, 0.0)
    onsets = {GaitPhase.SWING: [], GaitPhase.STANCE: []}
    prev = GaitPhase.STANCE
    for k in range(int(3 * cycle / DT)):
        t = k * DT
        p = g.at(t)
        st, ph = det.step(st, time_s=t, angle_rad=p.angle_rad, velocity_rad_s=p.velocity_rad_s)
        if ph is not prev:
            onsets[ph].append((t / cycle) % 1.0)
            prev = ph
    assert len(onsets[GaitPhase.SWING]) == 3
    assert all(abs(s - 0.60) < 0.01 for s in onsets[GaitPhase.SWING])
    assert all(abs(s - 0.977) < 0.01 for s in onsets[GaitPhase.STANCE])


def test_foot_switch_detector_debounces():
    det = FootSwitchPhaseDetector(min_phase_s=0.05)
    st = det.initial_state(GaitPhase.STANCE, 0.0)
    st, ph = det.step(st, time_s=0.02, contact=False)  # too early: bounce
    assert ph is GaitPhase.STANCE
    st, ph = det.step(st, time_s=0.06, contact=False)
    assert ph is GaitPhase.SWING


def test_schedule_moves_linearly_and_hard_switch_is_available():
    sched = ImpedanceSchedule(transition_s=0.1)
    st = sched.initial_state(GaitPhase.STANCE)
    ks = []
    for _ in range(25):
        st, law = sched.step(st, GaitPhase.SWING, dt_s=DT)
        ks.append(law.stiffness_nm_per_rad)
    assert ks[0] == pytest.approx(100 - 75 * DT / 0.1)
    assert ks[-1] == 25.0 and min(ks) == 25.0
    hard = ImpedanceSchedule(transition_s=0.0)
    _, law = hard.step(hard.initial_state(GaitPhase.STANCE), GaitPhase.SWING, dt_s=DT)
    assert law.stiffness_nm_per_rad == 25.0


def test_variable_impedance_uses_k1_in_stance_and_k2_in_swing():
    g = normal_gait(2.2)
    mode = VariableImpedanceMode(ImpedanceSchedule(), g, KneeAnglePhaseDetector())
    st = mode.initial_state(inp(0.0))
    seen = {}
    for k in range(int(2.2 / DT)):
        t = k * DT
        p = g.at(t)
        st, out = mode.step(st, inp(t, p.angle_rad - 0.05, p.velocity_rad_s))
        seen.setdefault(out.phase, set()).add(round(out.stiffness_nm_per_rad, 6))
        # eq. 17 with zero damping: τ = k (θ_d − θ) = k × 0.05
        assert out.command.value == pytest.approx(out.stiffness_nm_per_rad * 0.05)
    assert 100.0 in seen[GaitPhase.STANCE] and 25.0 in seen[GaitPhase.SWING]
    foot = VariableImpedanceMode(ImpedanceSchedule(transition_s=0.0), g, FootSwitchPhaseDetector())
    st = foot.initial_state(inp(0.0))
    st, out = foot.step(st, inp(1.0, contact=False))
    assert out.phase is GaitPhase.SWING and out.stiffness_nm_per_rad == 25.0


def test_torque_and_position_modes():
    sine = TorqueMode(SineTorque(6.0, 0.1))
    st = sine.initial_state(inp(10.0))
    _, out = sine.step(st, inp(12.5))  # a quarter period after entry
    assert out.command.value == pytest.approx(6.0)
    pos = TrajectoryMode(HoldTrajectory(0.5))
    _, out = pos.step(None, inp(0.0, theta=0.45, omega=0.1))
    assert out.command.value == pytest.approx(200 * 0.05 + 2.0 * (0.0 - 0.1))


def test_blend_bounds_the_reference_step_and_a_hard_switch_does_not():
    """Zero torque → impedance with a 0.2 rad error (20 N m/rad: a 4 N m jump if hard)."""
    law = ImpedanceLaw(stiffness_nm_per_rad=20.0, damping_nm_s_per_rad=0.0)
    target = ImpedanceMode(law, HoldTrajectory(0.2))
    blend_s = 0.1

    def taus(duration):
        run = enter(ZeroTorqueMode(), inp(0.0))
        out = []
        for k in range(60):
            t = k * DT
            if k == 10:
                run = switch(run, target, inp(t), duration)
            run, o, _ = step(run, inp(t))
            out.append(o.command.value)
        return np.array(out)

    smooth = np.abs(np.diff(taus(blend_s))).max()
    hard = np.abs(np.diff(taus(0.0))).max()
    bound = 4.0 * DT / blend_s  # |τ_new − τ_old| T / T_blend; both modes constant here
    assert smooth <= bound + 1e-12
    assert hard == pytest.approx(4.0)


def test_switch_during_a_blend_stays_continuous():
    a = TorqueMode(ConstantTorque(5.0))
    b = TorqueMode(ConstantTorque(-5.0))
    run = enter(ZeroTorqueMode(), inp(0.0))
    vals = []
    for k in range(100):
        t = k * DT
        if k == 5:
            run = switch(run, a, inp(t), 0.1)
        if k == 12:
            run = switch(run, b, inp(t), 0.1)
        run, o, _ = step(run, inp(t))
        vals.append(o.command.value)
    assert np.abs(np.diff(vals)).max() <= 10.0 * DT / 0.1 + 1e-9
    assert vals[-1] == -5.0


def _switch_on_rig(blend_s: float):
    from kneesea.runtime import RuntimeConfig

    rig = make_rig(walk_start_s=3.0, config=RuntimeConfig(blend_s=blend_s))
    g = DelayedTrajectory(normal_gait(2.2), 3.0 + 0.3, from_angle_rad=0.0, ramp_s=1.0)
    imp = ImpedanceMode(ImpedanceLaw(stiffness_nm_per_rad=60.0, damping_nm_s_per_rad=0.0), g)
    t_sw = 5.0
    rig.runtime.at(t_sw, lambda rt: rt.request_mode(imp))
    rig.runtime.run(7.0, mode=ZeroTorqueMode(), calibrate=True)
    df = rig.sink.frame()
    k = int(np.searchsorted(df.t_s.to_numpy(), t_sw - 1e-9))
    return rig, df, k


def test_mode_switch_on_the_rig_keeps_torque_reference_and_velocity_continuous():
    """Walking in zero torque, switch to impedance with a lagging trajectory (a large error)."""
    rig, df, k = _switch_on_rig(0.5)
    assert df["mode"][k] == "impedance" and df.blend_weight[k] == 0.0
    req = df.torque_request_nm.to_numpy()
    jump_at_switch = np.abs(np.diff(req[k - 5 : k + 100])).max()
    # Without the blend, the first impedance request minus the last zero-torque one:
    hard_step = abs(60.0 * (df.desired_angle_rad[k] - df.knee_angle_rad[k]))
    assert hard_step > 1.0
    # Bound: the impedance law's own change per cycle plus the blend's share of the gap.
    own = np.abs(
        np.diff(60.0 * (df.desired_angle_rad - df.knee_angle_rad).to_numpy()[k : k + 100])
    ).max()
    assert jump_at_switch <= own + hard_step * DT / rig.runtime.config.blend_s * 1.5 + 1e-9
    assert (df.verdict[k : k + 100] != "safe-stop").all()
    # The velocity command: its step at the switch exceeds the steps of normal operation by at
    # most the controller's direct gain (k_p = 50 rad/s per N m here) times the blend's share of
    # the torque gap; the hard switch steps it by k_p × the slew-limited gap (2.5 N m).
    v = df.motor_velocity_cmd_rad_s.to_numpy()
    across = np.abs(np.diff(v[k - 1 : k + 3])).max()
    before = np.abs(np.diff(v[k - 100 : k])).max()
    kp = 50.0
    assert across <= before + kp * hard_step * DT / rig.runtime.config.blend_s * 1.5
    _, hard_df, kh = _switch_on_rig(0.0)
    vh = hard_df.motor_velocity_cmd_rad_s.to_numpy()
    assert np.abs(np.diff(vh[kh - 1 : kh + 3])).max() > 2 * across
