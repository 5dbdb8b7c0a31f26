"""Section 3.1: the spring characterisation (Table 2, Fig. 7) and the one-pulse backlash probe.

**Characterisation.** With the output on the torque sensor (a fixed output), the PC runs a
worm-wheel position loop through a staircase of 0.14° steps held 10 s each, loading and
unloading in compression and extension. For each step the last half is averaged: the deflection
from the two encoders, δ = θ_m/N − θ_l, and the sensor torque. A line is fitted in compression
to the points with δ ≥ +0.01 rad and in extension to those with δ ≤ −0.01 rad (outside the
backlash: the paper's compensation knee, Fig. 7(d)). Their slopes are Table 2's stiffnesses;
where they cross zero torque gives the backlash, δ0 = −intercept/slope, half-width
(δ0_c − δ0_e)/2. The compensation of Fig. 7(d) is
:class:`~kneesea.control.torque_estimation.BacklashCompensatedSpring` built from the two lines.

The simulated spring *is* Table 2's (``SpringParams``), so this experiment checks the
procedure and the simulator's spring and backlash, not the physical spring.

**One-pulse probe** ("an initial positioning procedure", section 3.1): with the output free
(axis vertical: no gravity), the motor moves slowly in one direction until the output encoder
shows one pulse; then in the other direction until it shows one pulse. The motor travel between
the two events, referred to the wheel, estimates the full backlash. Run as two simulations: the
first ramps up until the first output count change; the second ramps up to that instant and
then back down.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from kneesea.control.torque_estimation import BacklashCompensatedSpring
from kneesea.experiments.common import record_of, run_configured
from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.outcome import Series, TaskOutcome
from kneesea.experiments.registry import ExperimentId, Task
from kneesea.identification import LineFit, fit_line
from kneesea.model.params import ControlLoopParams, LegParams
from kneesea.sim import FixedOutput, FreeLeg
from kneesea.sim.programs import MotorPositionControl
from kneesea.sim.scenario import Scenario, SimulationResult
from kneesea.sim.signals import SampledSignal, Steps
from kneesea.units import VelocityUnitReading

__all__ = [
    "COMPENSATION_KNEE_RAD",
    "SpringFit",
    "fit_spring",
    "one_pulse_backlash",
    "run_spring_characterisation",
    "steady_state_points",
]

COMPENSATION_KNEE_RAD = 0.01
"""Fig. 7(d): the compensation lines meet the regression at ±0.01 rad; also the regression's
exclusion zone."""


@dataclasses.dataclass(frozen=True)
class SpringFit:
    """The two regression lines of Fig. 7 and what follows from them.

    Attributes
    ----------
    compression, extension
        τ = slope δ + intercept for δ ≥ +knee and δ ≤ −knee.
    backlash_half_width_rad
        (δ0_c − δ0_e)/2 with δ0 = −intercept/slope.
    compensation
        The Fig. 7(d) torque estimate built from the two lines.
    """

    compression: LineFit
    extension: LineFit
    backlash_half_width_rad: float
    compensation: BacklashCompensatedSpring


def steady_state_points(
    result: SimulationResult, step_s: float, n_levels: int, levels: np.ndarray
) -> Series:
    """Mean deflection (encoders) and sensor torque over the last half of each step."""
    rate = result.rate_hz
    per = round(step_s * rate)
    d = np.asarray(result.column("deflection_measured_rad"))
    tau = np.asarray(result.column("torque_spring_nm"))
    delta, torque = np.empty(n_levels), np.empty(n_levels)
    for k in range(n_levels):
        seg = slice(k * per + per // 2, (k + 1) * per)
        delta[k], torque[k] = d[seg].mean(), tau[seg].mean()
    mag = np.abs(np.asarray(levels, dtype=float))
    loading = np.concatenate([[1.0], (mag[1:] > mag[:-1]).astype(float)])
    return {
        "command_rad": np.asarray(levels, dtype=float),
        "deflection_rad": delta,
        "torque_nm": torque,
        "loading": loading,
    }


def fit_spring(points: Series, knee_rad: float = COMPENSATION_KNEE_RAD) -> SpringFit:
    """Regression lines in compression and extension, backlash and compensation."""
    d, tau = points["deflection_rad"], points["torque_nm"]
    comp = fit_line(d[d >= knee_rad], tau[d >= knee_rad])
    ext = fit_line(d[d <= -knee_rad], tau[d <= -knee_rad])
    d0_c = -comp.intercept / comp.slope
    d0_e = -ext.intercept / ext.slope
    est = BacklashCompensatedSpring(
        compression_slope_nm_per_rad=comp.slope,
        compression_offset_nm=comp.intercept,
        extension_slope_nm_per_rad=ext.slope,
        extension_offset_nm=ext.intercept,
        knee_rad=knee_rad,
    )
    return SpringFit(comp, ext, 0.5 * (d0_c - d0_e), est)


def _position_loop_config(config: ExperimentConfig) -> ControlLoopParams:
    """The position loop converts its command correctly (it is not the H∞ loop)."""
    return dataclasses.replace(config.loop, velocity_unit=VelocityUnitReading.AS_DESIGNED)


def one_pulse_backlash(config: ExperimentConfig, spring: int) -> tuple[float, Series]:
    """The paper's one-pulse procedure; returns (full backlash estimate in rad, series)."""
    st = config.spring_test
    sea = config.sea_with(spring)
    loop = _position_loop_config(config)
    rate = loop.rate_hz
    flange = LegParams(
        mass_kg=1e-3,
        com_distance_m=1e-3,
        inertia_about_knee_kg_m2=st.probe_inertia_kg_m2,
        joint_damping_nm_s_per_rad=st.probe_damping_nm_s_per_rad,
        joint_stiffness_nm_per_rad=0.0,
    )
    load = FreeLeg(leg=flange)
    travel = 6.0 * sea.gear.backlash_rad + 4.0 * sea.output_encoder.resolution_rad + 0.01
    t_up = travel / st.probe_speed_rad_s
    n_up = math.ceil(t_up * rate) + 1
    ramp = st.probe_speed_rad_s * np.arange(n_up) / rate

    # The simulator integrates the dead zone exactly (no spring torque, no step-dependent
    # coupling across it, docs/simulator.md), so the probe runs at the configured step.
    options = config.sim

    def run(reference: np.ndarray, name: str) -> SimulationResult:
        program = MotorPositionControl(
            wheel_angle_reference=SampledSignal(reference, rate),
            gain_per_s=st.position_gain_per_s,
        )
        sc = Scenario(
            sea=sea,
            loop=loop,
            load=load,
            program=program,
            duration_s=reference.size / rate,
            options=options,
            name=name,
        )
        return run_configured(config, sc).result

    first = run(ramp, "backlash probe, up")
    counts = np.asarray(first.column("output_counts"))
    moved = np.flatnonzero(counts != counts[0])
    if moved.size == 0:
        return math.nan, {}
    k1 = int(moved[0])
    back = ramp[k1] - st.probe_speed_rad_s * np.arange(1, n_up) / rate
    second = run(np.concatenate([ramp[: k1 + 1], back]), "backlash probe, up and down")
    c2 = np.asarray(second.column("output_counts"))
    m2 = np.asarray(second.column("motor_counts"))
    after = np.flatnonzero(c2[k1 + 1 :] != c2[k1])
    if after.size == 0:
        return math.nan, {}
    k2 = k1 + 1 + int(after[0])
    res_m = 2.0 * math.pi / sea.motor_encoder.counts_per_rev
    estimate = abs(float(m2[k1] - m2[k2])) * res_m / sea.gear.ratio
    series: Series = {
        "time_s": np.asarray(second.column("time_s"), dtype=float),
        "wheel_from_motor_rad": m2.astype(float) * res_m / sea.gear.ratio,
        "output_rad": c2.astype(float) * sea.output_encoder.resolution_rad,
        "event_index": np.array([k1, k2], dtype=float),
    }
    return estimate, series


def run_spring_characterisation(config: ExperimentConfig, spring: int) -> TaskOutcome:
    """Table 2's stiffnesses, the backlash (regression and, for spring 3, the one-pulse probe)."""
    st = config.spring_test
    sea = config.sea_with(spring)
    loop = _position_loop_config(config)
    n_up = max(2, round(st.max_deflection_rad / st.step_rad))
    steps = Steps.loading_unloading(st.step_rad, n_up, st.step_duration_s)
    sc = Scenario(
        sea=sea,
        loop=loop,
        load=FixedOutput(),
        program=MotorPositionControl(
            wheel_angle_reference=steps, gain_per_s=st.position_gain_per_s
        ),
        duration_s=steps.duration_s,
        options=config.sim,
        name=f"spring characterisation, spring {spring}",
    )
    engine_run = run_configured(config, sc)
    result = engine_run.result
    points = steady_state_points(result, st.step_duration_s, steps.levels.size, steps.levels)
    fit = fit_spring(points)
    task = Task(ExperimentId.SPRING_CHARACTERISATION, spring)
    sp = sea.spring
    values: dict[str, float | None] = {
        f"spring_stiffness.spring{spring}.extension": fit.extension.slope,
        f"spring_stiffness.spring{spring}.compression": fit.compression.slope,
        f"spring_stiffness.spring{spring}.mean": 0.5
        * (fit.extension.slope + fit.compression.slope),
        f"backlash.spring{spring}.regression": fit.backlash_half_width_rad,
    }
    same = (
        "The simulated spring is Table 2's (extension "
        f"{sp.stiffness_extension_nm_per_rad:g}, compression "
        f"{sp.stiffness_compression_nm_per_rad:g} N m/rad): this checks the procedure."
    )
    explanations = {k: same for k in values if k.startswith("spring_stiffness")}
    explanations[f"spring_stiffness.spring{spring}.mean"] = (
        "Mean of the two regression slopes; the paper's Fig. 7 captions and Table 3 give "
        f"{sp.model_stiffness_nm_per_rad:g} N m/rad (the mean of Table 2 is "
        f"{sp.mean_measured_stiffness_nm_per_rad:g})."
    )
    explanations[f"backlash.spring{spring}.regression"] = (
        f"The simulated gear has ±{sea.gear.backlash_rad:g} rad "
        "(sea.gear.backlash_rad); the regression recovers it."
    )
    runs = [
        record_of(
            f"spring_characterisation.spring{spring}", engine_run, "position steps, torque sensor"
        )
    ]
    series: dict[str, Series] = {"points": points}
    notes: list[str] = []
    if spring == 3:
        full, probe = one_pulse_backlash(config, spring)
        values["backlash.one_pulse"] = 0.5 * full if math.isfinite(full) else None
        explanations["backlash.one_pulse"] = (
            "Half the motor travel between the two one-pulse events, referred to the wheel; it "
            "includes up to one output-encoder count "
            f"({sea.output_encoder.resolution_rad:.5f} rad) of travel."
            if math.isfinite(full)
            else "The output encoder never moved during the probe (increase the probe travel)."
        )
        if probe:
            series["one_pulse"] = probe
    return TaskOutcome(
        task=task,
        values=values,
        explanations=explanations,
        runs=tuple(runs),
        series=series,
        notes=tuple(notes),
        data={
            "compression_fit": dataclasses.asdict(fit.compression),
            "extension_fit": dataclasses.asdict(fit.extension),
            "compensation": dataclasses.asdict(fit.compensation),
        },
    )
