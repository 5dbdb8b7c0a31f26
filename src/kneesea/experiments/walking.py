"""Section 5: the orthosis worn while walking — zero torque (Fig. 18), torque tracking (Fig. 19),
impedance control on a gait trajectory (Fig. 20) and variable impedance (Fig. 21). Spring 3.

The wearer is the simulator's :class:`~kneesea.sim.loads.HumanLeg`: the shank and foot
(Winter's anthropometry) moved by a person who follows an intended knee trajectory through
their joint impedance, plus an active torque. The gait trajectory is the normative knee of
:mod:`kneesea.model.gait` (Schwartz et al. 2008, see its README) at the paper's cycle
durations. The first gait cycle (or the first second of the tracking test) is a start-up
transient and is left out of every number.

* **Zero-torque walk** — τ_d = 0; the wearer (``people.walking``) walks a 3 s cycle. The
  interaction torque (the spring torque, from the encoders) against the knee velocity (from
  the output encoder, differentiated offline with a zero-phase 10 Hz low-pass) is fitted with a
  line; minus its slope is the damping the wearer feels.
* **Torque tracking** — τ_d = 6 sin(2π 0.1 t) N m with the subject holding the knee at 0
  (``people.resisting``) or letting it move (``people.compliant``); the rms of τ_d − τ_l.
* **Impedance on the gait** — θ_d = the 2.2 s gait, k_v = 20 and 100 N m/rad, b_v = 0, the
  wearer compliant and walking along; the rms of θ_d − θ_l.
* **Variable impedance** — k_v = K1 in stance and K2 in swing, the phase found by the runtime's
  gait-phase detector (:class:`~kneesea.control.gait_phase.KneeAnglePhaseDetector`, the mode
  of ``kneesea run``; on the kernel engine a time mask, stance 0–60 % of the cycle); without
  external torque, then with the subject pushing towards extension with ``gait.push_torque_nm``
  (an assumption: the paper does not say how hard); the rms error in each phase.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from kneesea.control.filters import velocity_filter
from kneesea.control.gait_phase import GaitPhase, KneeAnglePhaseDetector
from kneesea.control.impedance import ImpedanceLaw
from kneesea.control.variable_impedance import ImpedanceSchedule
from kneesea.experiments.common import (
    agreement,
    loop_params,
    measured_output_angle,
    record_of,
    rms,
    run_configured,
)
from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.engine import Engine, EngineRun, SampledTrajectory
from kneesea.experiments.loops import LoopDesign
from kneesea.experiments.outcome import RunRecord, Series, TaskOutcome
from kneesea.experiments.registry import (
    GAIT_STIFFNESS_NM_PER_RAD,
    ExperimentId,
    LoopVariant,
    Task,
    result_spec,
)
from kneesea.identification import fit_line
from kneesea.model.gait import GaitTrajectory, gait_trajectory
from kneesea.runtime.modes import Mode, VariableImpedanceMode
from kneesea.sim import HumanLeg, HumanParams
from kneesea.sim.programs import ImpedanceControl, TorqueControl
from kneesea.sim.scenario import Scenario
from kneesea.sim.signals import SampledSignal

__all__ = [
    "run_impedance_gait",
    "run_torque_tracking",
    "run_variable_impedance",
    "run_zero_torque_walking",
]

SPRING = 3
"""Section 5 uses spring 3 (Figs. 18–21)."""


def _gait(config: ExperimentConfig, cycle_s: float) -> GaitTrajectory:
    return gait_trajectory(cycle_duration_s=cycle_s, body_mass_kg=config.people.body_mass_kg)


def _times(config: ExperimentConfig, duration_s: float) -> NDArray[np.float64]:
    n = math.ceil(duration_s * config.loop.rate_hz - 1e-9)
    return np.arange(n) / config.loop.rate_hz


def _simulate(
    config: ExperimentConfig,
    design: LoopDesign,
    human: HumanParams,
    trajectory: NDArray[np.float64],
    program: TorqueControl | ImpedanceControl,
    duration_s: float,
    name: str,
    active_torque: NDArray[np.float64] | float = 0.0,
    mode: Mode | None = None,
) -> EngineRun:
    loop = loop_params(config, design.variant)
    load = HumanLeg(
        leg=config.people.leg,
        human=human,
        trajectory=SampledSignal(trajectory, loop.rate_hz),
        active_torque=(
            SampledSignal(active_torque, loop.rate_hz)
            if isinstance(active_torque, np.ndarray)
            else active_torque
        ),
    )
    sc = Scenario(
        sea=config.sea_with(SPRING),
        loop=loop,
        load=load,
        program=program,
        duration_s=duration_s,
        options=config.sim,
        name=name,
    )
    return run_configured(config, sc, mode=mode)


def knee_velocity(
    theta: NDArray[np.float64], rate_hz: float, cutoff_hz: float = 10.0
) -> NDArray[np.float64]:
    """Offline velocity of an encoder angle: central differences, zero-phase low-pass (rad/s)."""
    v = np.gradient(theta, 1.0 / rate_hz)
    sos = signal.butter(2, cutoff_hz, fs=rate_hz, output="sos")
    return np.asarray(signal.sosfiltfilt(sos, v))


def run_zero_torque_walking(
    config: ExperimentConfig, variant: LoopVariant, design: LoopDesign
) -> TaskOutcome:
    """Fig. 18: τ_d = 0 while walking a 3 s gait cycle; torque vs velocity slope."""
    task = Task(ExperimentId.ZERO_TORQUE_WALKING, SPRING, variant)
    cycle = config.gait.zero_torque_cycle_s
    duration = cycle * config.gait.cycles
    t = _times(config, duration)
    gait = _gait(config, cycle)
    theta_h = np.asarray(gait.angle_rad(t))
    run = _simulate(
        config,
        design,
        config.people.walking,
        theta_h,
        TorqueControl(torque_loop=design.torque_loop, torque_reference=0.0),
        duration,
        f"zero-torque walk {variant.value}",
    )
    r = run.result
    sea = config.sea_with(SPRING)
    theta = measured_output_angle(r, sea.output_encoder.counts_per_rev)
    vel = knee_velocity(theta, r.rate_hz)
    tau = np.asarray(r.column("torque_measured_nm"))
    keep = t >= cycle
    fit = fit_line(vel[keep], tau[keep])
    rid = f"zero_torque_walking.damping.{variant.value}"
    damping = -fit.slope
    pred = design.intrinsic_damping_nm_s_per_rad
    return TaskOutcome(
        task=task,
        values={rid: damping},
        explanations={
            rid: f"{agreement(damping, result_spec(rid).paper)} Fit R² = {fit.r_squared:.2f}; "
            f"linear prediction Re N/(g_u K) = {pred:.2f} N m s/rad. rms torque "
            f"{rms(tau[keep]):.2f} N m."
        },
        runs=(record_of(task.key, run, "zero-torque walk, 3 s gait cycle"),),
        series={
            "walk": {
                "time_s": t,
                "knee_angle_rad": theta,
                "knee_velocity_rad_s": vel,
                "interaction_torque_nm": tau,
                "intended_angle_rad": theta_h,
            }
        },
        data={"fit": {"slope": fit.slope, "intercept": fit.intercept, "r2": fit.r_squared}},
    )


def run_torque_tracking(
    config: ExperimentConfig, variant: LoopVariant, design: LoopDesign
) -> TaskOutcome:
    """Fig. 19: 6 N m, 0.1 Hz sine, subject resisting (a) and compliant (b)."""
    task = Task(ExperimentId.TORQUE_TRACKING, SPRING, variant)
    g = config.gait
    duration = g.tracking_periods / g.tracking_frequency_hz
    t = _times(config, duration)
    ref = g.tracking_amplitude_nm * np.sin(2 * math.pi * g.tracking_frequency_hz * t)
    values: dict[str, float | None] = {}
    explanations: dict[str, str] = {}
    runs: list[RunRecord] = []
    series: dict[str, Series] = {}
    sea = config.sea_with(SPRING)
    for case, human in (
        ("resisting", config.people.resisting),
        ("compliant", config.people.compliant),
    ):
        run = _simulate(
            config,
            design,
            human,
            np.zeros(t.size),
            TorqueControl(
                torque_loop=design.torque_loop,
                torque_reference=SampledSignal(ref, config.loop.rate_hz),
            ),
            duration,
            f"torque tracking {case} {variant.value}",
        )
        r = run.result
        tau = np.asarray(r.column("torque_measured_nm"))
        err = ref - tau
        keep = t >= 1.0
        rid = f"torque_tracking.{case}.rms_error.{variant.value}"
        e = rms(err[keep])
        theta = measured_output_angle(r, sea.output_encoder.counts_per_rev)
        vel = knee_velocity(theta, r.rate_hz)
        values[rid] = e
        explanations[rid] = (
            f"{agreement(e, result_spec(rid).paper)} Knee moved "
            f"{np.ptp(theta[keep]):.3f} rad peak to peak (peak velocity "
            f"{np.max(np.abs(vel[keep])):.2f} rad/s); one output-encoder count is "
            f"{sea.spring.model_stiffness_nm_per_rad * sea.output_encoder.resolution_rad:.2f} "
            "N m of torque."
        )
        runs.append(
            record_of(f"torque_tracking.{case}.{variant.value}", run, f"torque sine, {case}")
        )
        series[case] = {
            "time_s": t,
            "knee_angle_rad": theta,
            "torque_reference_nm": ref,
            "torque_nm": tau,
            "torque_error_nm": err,
        }
    return TaskOutcome(
        task=task, values=values, explanations=explanations, runs=tuple(runs), series=series
    )


def _impedance_run(
    config: ExperimentConfig,
    design: LoopDesign,
    gait: GaitTrajectory,
    t: NDArray[np.float64],
    stiffness: NDArray[np.float64] | float,
    push_nm: float,
    name: str,
) -> tuple[EngineRun, NDArray[np.float64], NDArray[np.float64]]:
    """One impedance run along ``gait``; a stiffness per sample (the variable impedance) runs,
    on the runtime, as its variable-impedance mode with the gait-phase detector, the
    schedule being only the kernel's."""
    theta_d = np.asarray(gait.angle_rad(t))
    omega_d = np.asarray(gait.velocity_rad_s(t))
    rate = config.loop.rate_hz
    k0 = float(np.max(stiffness)) if isinstance(stiffness, np.ndarray) else float(stiffness)
    program = ImpedanceControl(
        torque_loop=design.torque_loop,
        law=ImpedanceLaw(stiffness_nm_per_rad=k0, damping_nm_s_per_rad=0.0),
        angle_reference=SampledSignal(theta_d, rate),
        velocity_reference=SampledSignal(omega_d, rate),
        stiffness_schedule=(
            SampledSignal(stiffness, rate) if isinstance(stiffness, np.ndarray) else None
        ),
        velocity_filter=velocity_filter(config.impedance_velocity_filter_hz, rate),
    )
    mode: Mode | None = None
    if isinstance(stiffness, np.ndarray) and config.engine is Engine.RUNTIME:
        g = config.gait
        schedule = ImpedanceSchedule(
            stance=ImpedanceLaw(
                stiffness_nm_per_rad=g.stance_stiffness_nm_per_rad, damping_nm_s_per_rad=0.0
            ),
            swing=ImpedanceLaw(
                stiffness_nm_per_rad=g.swing_stiffness_nm_per_rad, damping_nm_s_per_rad=0.0
            ),
        )
        mode = VariableImpedanceMode(
            schedule, SampledTrajectory(theta_d, omega_d, rate), KneeAnglePhaseDetector()
        )
        program = dataclasses.replace(program, stiffness_schedule=None)
    run = _simulate(
        config,
        design,
        config.people.compliant,
        theta_d,
        program,
        float(t.size / rate),
        name,
        active_torque=-push_nm if push_nm else 0.0,
        mode=mode,
    )
    theta = measured_output_angle(run.result, config.sea_with(SPRING).output_encoder.counts_per_rev)
    return run, theta_d, theta


def run_impedance_gait(
    config: ExperimentConfig, variant: LoopVariant, design: LoopDesign
) -> TaskOutcome:
    """Fig. 20: gait trajectory with k_v = 20 and 100 N m/rad."""
    task = Task(ExperimentId.IMPEDANCE_GAIT, SPRING, variant)
    cycle = config.gait.impedance_cycle_s
    gait = _gait(config, cycle)
    t = _times(config, cycle * config.gait.cycles)
    keep = t >= cycle
    values: dict[str, float | None] = {}
    explanations: dict[str, str] = {}
    runs: list[RunRecord] = []
    series: dict[str, Series] = {}
    errs: dict[float, float] = {}
    for kv in GAIT_STIFFNESS_NM_PER_RAD:
        run, theta_d, theta = _impedance_run(config, design, gait, t, kv, 0.0, f"gait kv{kv:g}")
        r = run.result
        e = rms((theta_d - theta)[keep])
        errs[kv] = e
        rid = f"impedance_gait.kv{kv:g}.rms_error.{variant.value}"
        values[rid] = e
        runs.append(
            record_of(f"impedance_gait.kv{kv:g}.{variant.value}", run, f"gait, k_v = {kv:g}")
        )
        series[f"kv{kv:g}"] = {
            "time_s": t,
            "angle_reference_rad": theta_d,
            "knee_angle_rad": theta,
            "torque_nm": np.asarray(r.column("torque_measured_nm")),
        }
    lo, hi = GAIT_STIFFNESS_NM_PER_RAD
    holds = errs[hi] < errs[lo]
    for kv in GAIT_STIFFNESS_NM_PER_RAD:
        rid = f"impedance_gait.kv{kv:g}.rms_error.{variant.value}"
        explanations[rid] = (
            "The paper prints no number. Its claim, higher stiffness → greater accuracy, "
            + ("holds" if holds else "does NOT hold")
            + f" here: {errs[lo]:.3f} rad at k_v = {lo:g}, {errs[hi]:.3f} rad at {hi:g}."
        )
    return TaskOutcome(
        task=task, values=values, explanations=explanations, runs=tuple(runs), series=series
    )


def _phases(
    run: EngineRun, stance_of_time: NDArray[np.bool_], schedule: NDArray[np.float64]
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Stance mask and stiffness of each sample: the runtime's detected phase and scheduled
    stiffness (its telemetry), or, on the kernel, the time mask it was run with."""
    tel = run.telemetry
    if tel is None:
        return stance_of_time, schedule
    n = stance_of_time.size  # the run's cycles; the stop sequence's rows follow them
    stance = np.array([p == GaitPhase.STANCE.value for p in tel["phase"][:n]], dtype=bool)
    stiffness = np.asarray(tel["stiffness_nm_per_rad"][:n], dtype=np.float64)
    return stance, stiffness


def run_variable_impedance(
    config: ExperimentConfig, variant: LoopVariant, design: LoopDesign
) -> TaskOutcome:
    """Fig. 21: K1 in stance, K2 in swing; without and with the subject pushing."""
    task = Task(ExperimentId.VARIABLE_IMPEDANCE, SPRING, variant)
    g = config.gait
    cycle = g.impedance_cycle_s
    gait = _gait(config, cycle)
    t = _times(config, cycle * g.cycles)
    frac = np.mod(t / cycle, 1.0)
    stance_of_time = frac < gait.toe_off_fraction
    schedule = np.where(stance_of_time, g.stance_stiffness_nm_per_rad, g.swing_stiffness_nm_per_rad)
    keep = t >= cycle
    values: dict[str, float | None] = {}
    explanations: dict[str, str] = {}
    runs: list[RunRecord] = []
    series: dict[str, Series] = {}
    errors: dict[tuple[str, str], float] = {}
    for case, push in (("free", 0.0), ("pushing", g.push_torque_nm)):
        run, theta_d, theta = _impedance_run(
            config, design, gait, t, schedule, push, f"variable {case}"
        )
        r = run.result
        stance, stiffness = _phases(run, stance_of_time, schedule)
        err = theta_d - theta
        for phase, mask in (("stance", stance), ("swing", ~stance)):
            e = rms(err[keep & mask])
            errors[(case, phase)] = e
            values[f"variable_impedance.{case}.{phase}.rms_error.{variant.value}"] = e
        runs.append(
            record_of(
                f"variable_impedance.{case}.{variant.value}", run, f"variable impedance, {case}"
            )
        )
        series[case] = {
            "time_s": t,
            "angle_reference_rad": theta_d,
            "knee_angle_rad": theta,
            "stiffness_nm_per_rad": stiffness,
            "stance": stance.astype(float),
            "torque_nm": np.asarray(r.column("torque_measured_nm")),
            "human_torque_nm": np.asarray(r.column("human_torque_nm")),
        }
    claim_free = max(errors[("free", "stance")], errors[("free", "swing")])
    pushed_ratio = errors[("pushing", "swing")] / max(errors[("pushing", "stance")], 1e-12)
    for case in ("free", "pushing"):
        for phase in ("stance", "swing"):
            rid = f"variable_impedance.{case}.{phase}.rms_error.{variant.value}"
            k = g.stance_stiffness_nm_per_rad if phase == "stance" else g.swing_stiffness_nm_per_rad
            if case == "free":
                txt = (
                    f"Paper: followed in both phases without external torque; here the larger "
                    f"phase error is {claim_free:.3f} rad ({math.degrees(claim_free):.1f}°)."
                )
            else:
                txt = (
                    f"Paper: with the push, followed only in the stiff phase; here the swing "
                    f"error is {pushed_ratio:.1f}× the stance error (push {g.push_torque_nm:g} "
                    f"N m: ≈ push/k = {g.push_torque_nm / k:.3f} rad at k_v = {k:g})."
                )
            explanations[rid] = txt
    return TaskOutcome(
        task=task, values=values, explanations=explanations, runs=tuple(runs), series=series
    )
