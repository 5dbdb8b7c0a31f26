"""Section 4.3.1: the torque-control frequency response (Fig. 14) for springs 1–3.

The output is fixed (the torque sensor); the PC's torque loop follows the paper's chirp (5 N m,
0 → 20 → 0 Hz in 20 s, four times). H1, H2 and the coherence are estimated from the torque
reference τ_l^d to the torque τ_l the PC computes from the encoders (τ_l = k_s(θ_m/N − θ_l),
with the backlash compensation), exactly as from a real log; the bandwidth is the −3 dB point
relative to the low-frequency gain.

To say what limits the bandwidth, the same chirp is also run (i) with the drive's current limit
switched off and (ii) at a tenth of the amplitude, where no limit is reached; the linear
sampled-loop analysis of the design gives a third reference. The experiment itself runs on the
configuration's engine (the runtime by default); these counterfactual runs on the kernel,
the accelerator. The large-torque limit in
numbers: to make τ at frequency ω with the output fixed the wheel must accelerate as
ω²τ/k_s, so the drive must supply N k_t i ≥ τ |1 − J_eq ω²/k_s|; with the EPOS's 10 A peak,
k_t = 0.03 N m/A, N = 150 and the gear's efficiency this caps the 5 N m bandwidth.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from kneesea.experiments.common import (
    agreement,
    loop_params,
    record_of,
    reported_bandwidth,
    torque_identification,
)
from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.engine import Engine, EngineRun, run_scenario, supervisor_limits
from kneesea.experiments.loops import LoopDesign
from kneesea.experiments.outcome import FRFCurve, TaskOutcome
from kneesea.experiments.registry import ExperimentId, LoopVariant, Task, result_spec
from kneesea.identification import BandwidthResult, FRFEstimate, identify
from kneesea.sim import CurrentLimitModel, FixedOutput
from kneesea.sim.programs import TorqueControl
from kneesea.sim.scenario import Scenario
from kneesea.sim.signals import SampledSignal

__all__ = ["chirp_response", "large_torque_limit_hz", "run_torque_bandwidth"]


def large_torque_limit_hz(
    amplitude_nm: float,
    stiffness_nm_per_rad: float,
    inertia_kg_m2: float,
    max_output_torque_nm: float,
    attenuation: float = 1.0 / math.sqrt(2.0),
) -> float:
    """Frequency (Hz) above which the drive cannot make ``attenuation × amplitude`` of torque.

    From τ_motor,out = τ (J ω²/k_s − 1) ≤ τ_max with τ = attenuation × amplitude (the output
    fixed, damping neglected).
    """
    tau = attenuation * amplitude_nm
    return math.sqrt((max_output_torque_nm / tau + 1.0) * stiffness_nm_per_rad / inertia_kg_m2) / (
        2 * math.pi
    )


def chirp_response(
    config: ExperimentConfig,
    spring: int,
    design: LoopDesign,
    *,
    amplitude_scale: float = 1.0,
    current_limit: bool | None = None,
    efficiency: bool | None = None,
    peak_current_only: bool = False,
    engine: Engine = Engine.KERNEL,
) -> tuple[EngineRun, FRFEstimate, BandwidthResult]:
    """Run the chirp and identify τ_l/τ_l^d; returns the run, the FRF and the bandwidth.

    ``engine``: the experiment itself runs on ``config.engine``; the counterfactual
    diagnostics (a limit switched off, a tenth of the amplitude) on the kernel, the
    accelerator, which runs the same loop (``docs/architecture.md``).
    """
    chirp = dataclasses.replace(
        config.torque_chirp, amplitude=config.torque_chirp.amplitude * amplitude_scale
    )
    loop = loop_params(config, design.variant)
    x = chirp.samples(loop.rate_hz)
    options = config.sim
    if current_limit is not None:
        options = dataclasses.replace(options, current_limit=current_limit)
    if efficiency is not None:
        options = dataclasses.replace(options, efficiency=efficiency)
    if peak_current_only:
        options = dataclasses.replace(options, current_limit_model=CurrentLimitModel.PEAK)
    sc = Scenario(
        sea=config.sea_with(spring),
        loop=loop,
        load=FixedOutput(),
        program=TorqueControl(
            torque_loop=design.torque_loop,
            torque_reference=SampledSignal(x.values, loop.rate_hz),
        ),
        duration_s=chirp.duration_s,
        options=options,
        name=f"torque chirp spring {spring} {design.variant.value} x{amplitude_scale:g}",
    )
    run = run_scenario(
        sc,
        engine,
        limits=supervisor_limits(config.supervisor, loop),
        velocity_cutoff_hz=config.impedance_velocity_filter_hz,
    )
    r = run.result
    ident = identify(
        r.column("torque_reference_nm"),
        r.column("torque_measured_nm"),
        loop.rate_hz,
        torque_identification(config),
    )
    return run, ident.frf, ident.bandwidth


def _fmt_hz(bw: BandwidthResult, band: float) -> str:
    """A counterfactual bandwidth with its 95 % interval (same identification as the number),
    or why it is not determined."""
    if bw.determined:
        lo, hi = bw.interval_hz
        iv = f" [{lo:.1f}, {hi:.1f}]" if math.isfinite(lo) and math.isfinite(hi) else ""
        return f"{bw.frequency_hz:.1f} Hz{iv}"
    if bw.found:
        return f"not determined ({bw.status.value} near {bw.frequency_hz:.1f} Hz)"
    return f"above {band:g} Hz"


def run_torque_bandwidth(
    config: ExperimentConfig, spring: int, variant: LoopVariant, design: LoopDesign
) -> TaskOutcome:
    """Fig. 14 for one spring and loop variant, with the diagnostics that explain it."""
    task = Task(ExperimentId.TORQUE_BANDWIDTH, spring, variant)
    rid = f"torque_bandwidth.spring{spring}.{variant.value}"
    paper = result_spec(rid).paper
    band = config.torque_chirp.peak_frequency_hz
    run, frf, bw = chirp_response(config, spring, design, engine=config.engine)
    r = run.result
    _, frf_nolim, bw_nolim = chirp_response(config, spring, design, current_limit=False)
    _, frf_small, bw_small = chirp_response(config, spring, design, amplitude_scale=0.1)
    _, _, bw_ideal_gear = chirp_response(config, spring, design, efficiency=False)
    i2t = config.sim.current_limit and config.sim.current_limit_model is CurrentLimitModel.I2T
    bw_peak = chirp_response(config, spring, design, peak_current_only=True)[2] if i2t else bw
    sea = config.sea_with(spring)
    i_max = sea.drive.peak_current_a
    current = np.abs(np.asarray(r.column("current_a")))
    sat = float(np.mean(current >= 0.98 * i_max))
    tau_max = i_max * sea.motor.torque_constant_nm_per_a * sea.gear.ratio
    tau_max_eff = tau_max * sea.gear.efficiency
    lim = large_torque_limit_hz(
        config.torque_chirp.amplitude,
        sea.spring.model_stiffness_nm_per_rad,
        sea.equivalent_inertia_kg_m2,
        tau_max_eff,
    )
    reported = reported_bandwidth(bw, (task.key,))
    value = reported.value
    i_cont = sea.drive.continuous_current_a
    above_cont = float(np.mean(current >= 0.98 * i_cont))
    parts = [
        f"|τ_l/τ_l^d| stays within 3 dB up to the chirp's {band:g} Hz."
        if not bw.found
        else agreement(value, paper),
        reported.note,
    ]
    diag = [
        f"no current limit {_fmt_hz(bw_nolim, band)}",
        f"ideal gear (η = 1) {_fmt_hz(bw_ideal_gear, band)}",
    ]
    if i2t:
        diag.append(f"peak current only (no I²t) {_fmt_hz(bw_peak, band)}")
    diag.append(f"{0.1 * config.torque_chirp.amplitude:g} N m {_fmt_hz(bw_small, band)}")
    diag.append(
        "linear sampled loop "
        + (
            f"{design.predicted_bandwidth_hz:.1f} Hz"
            if math.isfinite(design.predicted_bandwidth_hz)
            else "n/a"
        )
    )
    parts.append("Same chirp with (identified alike, 95 % intervals): " + "; ".join(diag) + ".")
    lim_cont = large_torque_limit_hz(
        config.torque_chirp.amplitude,
        sea.spring.model_stiffness_nm_per_rad,
        sea.equivalent_inertia_kg_m2,
        tau_max_eff * i_cont / i_max,
    )
    parts.append(
        f"Current at the {i_max:g} A peak in {100 * sat:.0f} % of the samples, at or above the "
        f"{i_cont:g} A continuous rating in {100 * above_cont:.0f} %. Against J_eq = "
        f"{sea.equivalent_inertia_kg_m2:.2f} kg m², I × k_t × N × η caps "
        f"{config.torque_chirp.amplitude:g} N m near {lim:.1f} Hz at {i_max:g} A and "
        f"{lim_cont:.1f} Hz at {i_cont:g} A, where the I²t model cuts back during the "
        f"{config.torque_chirp.duration_s:g} s record (sea.drive.peak_current_a, "
        "sea.drive.continuous_current_a, sea.gear.efficiency)."
    )
    notes = (
        f"Torque bandwidth, spring {spring}, {variant.label}: "
        f"{_fmt_hz(bw, band)} at {config.torque_chirp.amplitude:g} N m; "
        f"{_fmt_hz(bw_nolim, band)} without the current limit; {_fmt_hz(bw_ideal_gear, band)} "
        f"with an ideal gear; {_fmt_hz(bw_small, band)} at a "
        f"tenth of the amplitude; current limit active in {100 * sat:.0f} % of the samples.",
    )
    return TaskOutcome(
        task=task,
        values={rid: value},
        estimates={} if reported.record is None else {rid: reported.record},
        explanations={rid: " ".join(p for p in parts if p)},
        runs=(record_of(task.key, run, "5 N m chirp, output fixed"),),
        frfs={
            "chirp": FRFCurve(f"spring {spring}, {variant.value}", frf, bw),
            "no_current_limit": FRFCurve("no current limit", frf_nolim, bw_nolim),
            "small": FRFCurve("0.1 amplitude", frf_small, bw_small),
        },
        notes=notes,
        data={
            "current_limited_fraction": sat,
            "above_continuous_current_fraction": above_cont,
            "bandwidth_no_current_limit_hz": bw_nolim.frequency_hz,
            "bandwidth_small_signal_hz": bw_small.frequency_hz,
            "bandwidth_ideal_gear_hz": bw_ideal_gear.frequency_hz,
            "bandwidth_peak_current_only_hz": bw_peak.frequency_hz,
            "predicted_bandwidth_hz": design.predicted_bandwidth_hz,
            "large_torque_limit_hz": lim,
            "large_torque_limit_continuous_hz": lim_cont,
        },
    )
