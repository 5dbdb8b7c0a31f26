"""Issue 10 item 4: the compiled kernel and the Runtime on PlantDrive are one loop.

For the torque chirp (the sampled H∞ design in the drive as designed, the published design in
the drive as built), impedance control with the human leg, zero-torque walking and variable
impedance over the gait, both engines run 10 s (2000 cycles at 200 Hz) of the same scenario
and give the same encoder counts and the same torques, sample by sample — bit for bit, so the
asserted bound is zero. They run the same code on the same numbers: the kernel compiles the
control functions the runtime calls (:func:`kneesea.control.torque_loop.torque_loop_cycle`,
:func:`kneesea.control.lti.step_flat`, :func:`kneesea.control.impedance.impedance_torque`,
:func:`kneesea.control.torque_estimation.piecewise_linear`), converts the counts as the
runtime's sensor estimator does, starts its filters at rest as the runtime does, samples the
references at the same instants (``Scenario.sample_times``), and PlantDrive applies the drive's
delay and unit reading as the kernel does.

The one difference between the engines is the runtime's supervisor, which the kernel does not
have: where it limits a command (the 500 N m/s slew limit on the chirp, the 15 N m torque
limit in the stiff stance) the runs part. Here its limits are opened so that it never acts,
and that it never acted is asserted; the experiments record its verdicts (``Supervision``).
The variable impedance's phases come, on the runtime, from its gait-phase detector; the kernel
gets the stiffness the runtime's schedule produced, so the comparison is of the loops, not of
two phase sources.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from kneesea.control.filters import velocity_filter
from kneesea.control.gait_phase import KneeAnglePhaseDetector
from kneesea.control.impedance import ImpedanceLaw
from kneesea.control.variable_impedance import ImpedanceSchedule
from kneesea.experiments.common import loop_params
from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.designs import make_design
from kneesea.experiments.engine import (
    Engine,
    EngineRun,
    SampledTrajectory,
    run_scenario,
    supervisor_limits,
)
from kneesea.experiments.registry import LoopVariant
from kneesea.model.gait import gait_trajectory
from kneesea.runtime.modes import VariableImpedanceMode
from kneesea.safety import SafetyLimits
from kneesea.sim import FixedOutput, HumanLeg
from kneesea.sim.programs import ImpedanceControl, TorqueControl
from kneesea.sim.scenario import Scenario
from kneesea.sim.signals import SampledSignal

CFG = ExperimentConfig()
DURATION_S = 10.0
COUNTS = ("motor_counts", "output_counts")
TORQUES = (
    "torque_spring_nm",
    "torque_measured_nm",
    "torque_filtered_nm",
    "torque_reference_nm",
    "motor_velocity_command_rad_s",
    "motor_velocity_setpoint_rad_s",
)


@functools.cache
def _design(variant: LoopVariant):
    return make_design(CFG, 3, variant)


def _open_limits(variant: LoopVariant) -> SafetyLimits:
    """The experiments' supervisor limits, opened where the supervisor would act here."""
    base = supervisor_limits(CFG.supervisor, loop_params(CFG, variant))
    return dataclasses.replace(
        base,
        torque_limit_nm=40.0,
        max_measured_torque_nm=44.0,
        torque_slew_nm_per_s=1e6,
    )


def _gait_signals(rate: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(int(DURATION_S * rate) + 1) * (1.0 / rate)
    gait = gait_trajectory(cycle_duration_s=2.2, body_mass_kg=CFG.people.body_mass_kg)
    return np.asarray(gait.angle_rad(t)), np.asarray(gait.velocity_rad_s(t))


def _scenario(variant: LoopVariant, load, program) -> Scenario:
    return Scenario(
        sea=CFG.sea_with(3),
        loop=loop_params(CFG, variant),
        load=load,
        program=program,
        duration_s=DURATION_S,
        options=CFG.sim,
        seed=4,
    )


def _runtime(sc: Scenario, variant: LoopVariant, mode=None) -> EngineRun:
    run = run_scenario(
        sc,
        Engine.RUNTIME,
        limits=_open_limits(variant),
        velocity_cutoff_hz=CFG.impedance_velocity_filter_hz,
        mode=mode,
    )
    sup = run.supervision
    assert sup is not None and not sup.stopped and sup.clamped_cycles == 0, sup
    return run


def _assert_same(kernel: EngineRun, runtime: EngineRun) -> None:
    a, b = kernel.result, runtime.result
    assert len(a) == len(b) == int(DURATION_S * 200)
    for name in COUNTS:
        np.testing.assert_array_equal(b.column(name), a.column(name), err_msg=name)
    for name in TORQUES:
        np.testing.assert_array_equal(b.column(name), a.column(name), err_msg=name)
    # a real run: the motor turned through many counts
    assert np.ptp(a.column("motor_counts")) > 100


@pytest.mark.parametrize("variant", [LoopVariant.AS_DESIGNED, LoopVariant.AS_BUILT])
def test_torque_chirp_is_the_same_in_both_engines(variant):
    """Fig. 15's chirp (its first 10 s) against the fixed output."""
    d = _design(variant)
    rate = loop_params(CFG, variant).rate_hz
    x = CFG.torque_chirp.samples(rate).values[: int(DURATION_S * rate)]
    sc = _scenario(
        variant,
        FixedOutput(),
        TorqueControl(torque_loop=d.torque_loop, torque_reference=SampledSignal(x, rate)),
    )
    kernel = run_scenario(sc, Engine.KERNEL)
    _assert_same(kernel, _runtime(sc, variant))
    assert np.max(np.abs(kernel.result.column("torque_reference_nm"))) > 1.0


def test_zero_torque_walking_is_the_same_in_both_engines():
    """Fig. 18: τ_d = 0 while the person walks a 2.2 s gait cycle."""
    variant = LoopVariant.AS_DESIGNED
    d = _design(variant)
    theta, _ = _gait_signals(200.0)
    leg = HumanLeg(
        leg=CFG.people.leg, human=CFG.people.walking, trajectory=SampledSignal(theta, 200.0)
    )
    sc = _scenario(variant, leg, TorqueControl(torque_loop=d.torque_loop, torque_reference=0.0))
    _assert_same(run_scenario(sc, Engine.KERNEL), _runtime(sc, variant))


def _impedance_program(d, stiffness: float, damping: float, theta, omega, schedule=None):
    n = int(DURATION_S * 200)
    return ImpedanceControl(
        torque_loop=d.torque_loop,
        law=ImpedanceLaw(stiffness_nm_per_rad=stiffness, damping_nm_s_per_rad=damping),
        angle_reference=SampledSignal(theta[:n], 200.0),
        velocity_reference=SampledSignal(omega[:n], 200.0),
        stiffness_schedule=schedule,
        velocity_filter=velocity_filter(CFG.impedance_velocity_filter_hz, 200.0),
    )


def test_impedance_with_the_human_leg_is_the_same_in_both_engines():
    """Eq. (17) along the gait, k_v = 30 N m/rad, b_v = 0.5 N m s/rad (the damping term
    through the runtime's knee-velocity filter), the person walking beneath."""
    variant = LoopVariant.AS_DESIGNED
    d = _design(variant)
    theta, omega = _gait_signals(200.0)
    leg = HumanLeg(
        leg=CFG.people.leg, human=CFG.people.walking, trajectory=SampledSignal(theta, 200.0)
    )
    sc = _scenario(variant, leg, _impedance_program(d, 30.0, 0.5, theta, omega))
    _assert_same(run_scenario(sc, Engine.KERNEL), _runtime(sc, variant))


def test_variable_impedance_over_the_gait_is_the_same_in_both_engines():
    """Fig. 21: K1 = 100 N m/rad in stance, K2 = 25 in swing, the phases from the runtime's
    knee-angle detector (with the schedule's 0.1 s ramps); the kernel runs the stiffness
    the runtime's schedule produced, cycle by cycle."""
    variant = LoopVariant.AS_DESIGNED
    d = _design(variant)
    theta, omega = _gait_signals(200.0)
    n = int(DURATION_S * 200)
    leg = HumanLeg(
        leg=CFG.people.leg, human=CFG.people.compliant, trajectory=SampledSignal(theta, 200.0)
    )
    program = _impedance_program(d, 100.0, 0.0, theta, omega)
    sc = _scenario(variant, leg, program)
    mode = VariableImpedanceMode(
        ImpedanceSchedule(),
        SampledTrajectory(theta[:n], omega[:n], 200.0),
        KneeAnglePhaseDetector(),
    )
    runtime = _runtime(sc, variant, mode=mode)
    tel = runtime.telemetry
    assert tel is not None
    stiffness = np.asarray(tel["stiffness_nm_per_rad"][:n], dtype=float)
    assert set(tel["phase"][:n]) == {"stance", "swing"}
    assert stiffness.min() == 25.0 and stiffness.max() == 100.0
    ramps = np.count_nonzero((stiffness > 25.0) & (stiffness < 100.0))
    assert ramps > 0  # the schedule's transitions are in the comparison
    on_schedule = dataclasses.replace(
        sc, program=dataclasses.replace(program, stiffness_schedule=SampledSignal(stiffness, 200.0))
    )
    _assert_same(run_scenario(on_schedule, Engine.KERNEL), runtime)
