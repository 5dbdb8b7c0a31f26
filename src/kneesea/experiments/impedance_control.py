"""Section 4.4: damping control T_b = τ_l/θ̇_l (Fig. 16) and stiffness control T_k = τ_l/θ_l
(Fig. 17, Table 5), with the output shaft moved by a simulated operator.

The impedance law of eq. (17) runs outside the H∞ torque loop with θ_l^d = θ̇_l^d = 0: pure
damping (k_v = 0, b_v = 5, 10, 15 N m s/rad) or pure stiffness (b_v = 0, k_v = 10, 30,
60 N m/rad). The operator (:class:`~kneesea.experiments.config.OperatorConfig`) intends a
band-limited random angle and imposes it through their arm's impedance; T_b and T_k are
estimated from the signals the PC has: θ_l from the output encoder and τ_l from the encoders'
deflection; T_b = τ_l/θ̇_l is T_k's estimate divided by jω (exact for θ̇_l = jω θ_l, and it
does not differentiate the encoder's quantisation noise, which would bias H1 down). The magnitudes are what the paper
plots (τ_l opposes the motion: the phase is 180° from the rendered impedance's).

Numbers read off them:

* **bandwidth** — :attr:`~kneesea.identification.BandwidthDefinition.DEPARTURE`: the lowest
  frequency where |T| differs by 3 dB from its low-frequency value (``docs/identification.md``);
* **rendered damping** — mean |T_b| over ``damping_fit_band_hz``; the **intrinsic damping** is
  the fit b_measured = b_v + b_int over the three b_v (section 4.4.1).

The linear prediction of :mod:`kneesea.experiments.loops` (b_int = N/(g_u K(0)),
f_k ≈ k_v/(2π b_int)) is reported beside the measured values.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from kneesea.control.filters import velocity_filter
from kneesea.control.impedance import ImpedanceLaw
from kneesea.experiments.common import (
    agreement,
    impedance_identification,
    intrinsic_damping_record,
    loop_params,
    measured_output_angle,
    record_of,
    reported_bandwidth,
    run_configured,
)
from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.engine import EngineRun
from kneesea.experiments.loops import (
    LoopDesign,
    linear_impedance_response,
    predicted_stiffness_departure_hz,
)
from kneesea.experiments.outcome import FRFCurve, RunRecord, TaskOutcome
from kneesea.experiments.registry import (
    VIRTUAL_DAMPING_NM_S_PER_RAD,
    VIRTUAL_STIFFNESS_NM_PER_RAD,
    ExperimentId,
    LoopVariant,
    Task,
    result_spec,
)
from kneesea.identification import (
    BandwidthDefinition,
    BandwidthResult,
    BandwidthStatus,
    EstimateRecord,
    FRFEstimate,
    GainResult,
    bandwidth,
    fit_intrinsic_damping,
    frf_bandwidth,
    frf_gain,
)
from kneesea.model.params import LegParams
from kneesea.model.validation import ParameterError
from kneesea.safety import SafetyLimits
from kneesea.sim import HumanLeg
from kneesea.sim.programs import ImpedanceControl
from kneesea.sim.scenario import Scenario, SimulationResult
from kneesea.sim.signals import SampledSignal

__all__ = [
    "SATURATED_FRACTION",
    "operator_run",
    "operator_supervisor",
    "run_damping_control",
    "run_stiffness_control",
]

SATURATED_FRACTION = 0.03
"""A run whose current is at the drive's limit in more than this fraction of the samples is
not in the linear range; it is left out of the intrinsic-damping fit."""


def _handle(config: ExperimentConfig) -> LegParams:
    """The handle on the output shaft as a 'leg' without gravity (axis vertical)."""
    return LegParams(
        mass_kg=1e-3,
        com_distance_m=1e-3,
        inertia_about_knee_kg_m2=config.operator.handle_inertia_kg_m2,
        joint_damping_nm_s_per_rad=0.0,
        joint_stiffness_nm_per_rad=0.0,
    )


def operator_run(
    config: ExperimentConfig,
    spring: int,
    design: LoopDesign,
    law: ImpedanceLaw,
    run_index: int,
    *,
    duration_s: float | None = None,
    supervisor: SafetyLimits | None = None,
) -> EngineRun:
    """One operator record with impedance law ``law``, on ``config.engine`` (only its first
    ``duration_s``, if given: the operator's motion is the whole record's up to there), under
    ``supervisor`` (default :func:`operator_supervisor`)."""
    loop = loop_params(config, design.variant)
    angle = config.operator.angle(run_index).samples(loop.rate_hz)
    load = HumanLeg(
        leg=_handle(config),
        human=config.operator.arm,
        trajectory=SampledSignal(angle.values, loop.rate_hz),
    )
    sc = Scenario(
        sea=config.sea_with(spring),
        loop=loop,
        load=load,
        program=ImpedanceControl(
            torque_loop=design.torque_loop,
            law=law,
            velocity_filter=velocity_filter(config.impedance_velocity_filter_hz, loop.rate_hz),
        ),
        duration_s=config.operator.duration_s if duration_s is None else duration_s,
        options=config.sim,
        name=f"operator, spring {spring}, {design.variant.value}, {law}",
    )
    limits = operator_supervisor(config) if supervisor is None else supervisor
    return run_configured(config, sc, supervisor=limits)


def operator_supervisor(config: ExperimentConfig) -> SafetyLimits:
    """The supervisor's limits for the operator's handle: the configuration's, with the
    knee-deceleration bound of the handle (``OperatorConfig.max_deceleration_rad_s2``), not
    of a leg in walking (:meth:`~kneesea.safety.SafetyLimits.for_deceleration`; only the
    frozen-output rule uses it)."""
    return config.supervisor.for_deceleration(
        config.operator.max_deceleration_rad_s2, config.sea.output_encoder.counts_per_rev
    )


def _identify(
    config: ExperimentConfig, r: SimulationResult, spring: int, velocity: bool
) -> tuple[FRFEstimate, BandwidthResult | None, str]:
    """The FRF and its bandwidth; the bandwidth is None (with the reason) if unreadable."""
    sea = config.sea_with(spring)
    theta = measured_output_angle(r, sea.output_encoder.counts_per_rev)
    settings = impedance_identification(config, damping=velocity)
    frf = settings.estimate(theta, r.column("torque_measured_nm"), r.rate_hz)
    try:
        bw = frf_bandwidth(frf, settings.bandwidth)
    except ParameterError as exc:
        return frf, None, f"No reference gain: {exc.rule}."
    return frf, bw, ""


def _prediction(
    config: ExperimentConfig, spring: int, design: LoopDesign, law: ImpedanceLaw, velocity: bool
) -> tuple[NDArray[np.float64], NDArray[np.complex128], float]:
    """The linear loop's response and its bandwidth by the same definition and band."""
    f = np.linspace(0.01, config.operator.analysis_max_frequency_hz, 3000)
    h = linear_impedance_response(
        design,
        config.sea_with(spring).linear(),
        loop_params(config, design.variant),
        f,
        stiffness_nm_per_rad=law.stiffness_nm_per_rad,
        damping_nm_s_per_rad=law.damping_nm_s_per_rad,
        velocity_filter=velocity_filter(config.impedance_velocity_filter_hz, config.loop.rate_hz),
    )
    band = config.damping_fit_band_hz if velocity else config.impedance_reference_band_hz
    bw = bandwidth(f, h, definition=BandwidthDefinition.DEPARTURE, reference_band_hz=band)
    return f, h, bw.frequency_hz


def _run_set(
    config: ExperimentConfig,
    spring: int,
    variant: LoopVariant,
    design: LoopDesign,
    damping: bool,
) -> tuple[list[_Run], list[RunRecord]]:
    params = VIRTUAL_DAMPING_NM_S_PER_RAD if damping else VIRTUAL_STIFFNESS_NM_PER_RAD
    kind = "bv" if damping else "kv"
    out: list[_Run] = []
    runs = []
    for i, p in enumerate(params):
        law = (
            ImpedanceLaw(stiffness_nm_per_rad=0.0, damping_nm_s_per_rad=p)
            if damping
            else ImpedanceLaw(stiffness_nm_per_rad=p, damping_nm_s_per_rad=0.0)
        )
        run = operator_run(config, spring, design, law, i)
        r = run.result
        frf, bw, why = _identify(config, r, spring, velocity=damping)
        f, h, pred = _prediction(config, spring, design, law, velocity=damping)
        sat = float(
            np.mean(
                np.abs(np.asarray(r.column("current_a"))) >= 0.98 * config.sea.drive.peak_current_a
            )
        )
        name = "damping" if damping else "stiffness"
        source = f"{name}_control.spring{spring}.{kind}{p:g}.{variant.value}"
        out.append(_Run(p, frf, bw, why, f, h, pred, sat, source))
        runs.append(
            record_of(source, run, f"operator-driven output, {name} control {kind} = {p:g}")
        )
    return out, runs


@dataclasses.dataclass(frozen=True, eq=False)
class _Run:
    parameter: float
    frf: FRFEstimate
    bandwidth: BandwidthResult | None
    why: str
    model_f: NDArray[np.float64]
    model_h: NDArray[np.complex128]
    predicted_hz: float
    saturated: float
    source: str


def _chatter(sat: float) -> str:
    if sat < 0.01:
        return ""
    return (
        f" The current is at its limit in {100 * sat:.0f} % of the samples: the loop with the "
        "operator coupled saturates the drive (a limit cycle bounded by the current limit; it "
        "persists with every other nonlinearity off), so the linear prediction does not apply."
    )


def _bw_text(run: _Run, unit: str, band_edge: float) -> str:
    pred = (
        f"The linear loop predicts {run.predicted_hz:.2f} Hz."
        if math.isfinite(run.predicted_hz)
        else f"The linear loop stays within 3 dB up to {band_edge:g} Hz."
    )
    if run.bandwidth is None:
        return f"{run.why} {pred}"
    if run.bandwidth.status is BandwidthStatus.NOT_REACHED:
        return (
            f"|T| stays within 3 dB of {run.bandwidth.reference_gain:.1f} {unit} up to the "
            f"operator's {band_edge:g} Hz band edge. {pred}"
        )
    return pred


@dataclasses.dataclass(frozen=True, eq=False)
class _Bandwidths:
    """One impedance experiment: its runs, each one's bandwidth and their explanations."""

    task: Task
    results: list[_Run]
    runs: tuple[RunRecord, ...]
    values: dict[str, float | None]
    explanations: dict[str, str]
    frfs: dict[str, FRFCurve]
    estimates: dict[str, EstimateRecord]

    def outcome(self, data: dict[str, object], notes: tuple[str, ...] = ()) -> TaskOutcome:
        """The task's outcome, with ``data`` and ``notes``."""
        return TaskOutcome(
            task=self.task,
            values=self.values,
            explanations=self.explanations,
            estimates=self.estimates,
            runs=self.runs,
            frfs=self.frfs,
            data=data,
            notes=notes,
        )


def _bandwidths(
    config: ExperimentConfig,
    spring: int,
    variant: LoopVariant,
    design: LoopDesign,
    *,
    damping: bool,
    before: Callable[[_Run], str] = lambda run: "",
    after: Callable[[_Run], str] = lambda run: "",
) -> _Bandwidths:
    """Run the three records of damping (T_b) or stiffness (T_k) control and read each one's
    bandwidth; ``before(run)`` and ``after(run)`` are the experiment's own words in that
    run's explanation, before and after the bandwidth's."""
    experiment = ExperimentId.DAMPING_CONTROL if damping else ExperimentId.STIFFNESS_CONTROL
    quantity, kind = ("damping_bandwidth", "bv") if damping else ("stiffness_bandwidth", "kv")
    label, unit = ("b_v", "N m s/rad") if damping else ("k_v", "N m/rad")
    results, runs = _run_set(config, spring, variant, design, damping=damping)
    values: dict[str, float | None] = {}
    explanations: dict[str, str] = {}
    frfs: dict[str, FRFCurve] = {}
    estimates: dict[str, EstimateRecord] = {}
    edge = config.operator.analysis_max_frequency_hz
    for run in results:
        p = run.parameter
        rid = f"{quantity}.spring{spring}.{kind}{p:g}.{variant.value}"
        bw = run.bandwidth
        reported = reported_bandwidth(bw, (run.source,), run.why)
        values[rid] = reported.value
        if reported.record is not None:
            estimates[rid] = reported.record
        explanations[rid] = (
            agreement(values[rid], result_spec(rid).paper)
            + before(run)
            + " "
            + ("" if bw is None else reported.note + " ")
            + _bw_text(run, unit, edge)
            + after(run)
            + _chatter(run.saturated)
        ).strip()
        frfs[f"{kind}{p:g}"] = FRFCurve(
            f"{label} = {p:g} {unit}", run.frf, bw, run.model_f, run.model_h
        )
    return _Bandwidths(
        Task(experiment, spring, variant),
        results,
        tuple(runs),
        values,
        explanations,
        frfs,
        estimates,
    )


def _low_frequency_gain(config: ExperimentConfig, run: _Run) -> GainResult | None:
    """Mean |T_b| over the damping fit band, ``None`` where its coherence is too low."""
    try:
        return frf_gain(run.frf, config.damping_fit_band_hz, min_coherence=config.min_coherence)
    except ParameterError:
        return None


def run_damping_control(
    config: ExperimentConfig, spring: int, variant: LoopVariant, design: LoopDesign
) -> TaskOutcome:
    """T_b for b_v = 5, 10, 15 N m s/rad; bandwidths and the intrinsic damping."""

    def level(run: _Run) -> str:
        g = _low_frequency_gain(config, run)
        if g is None:
            return ""
        return f" Low-frequency |T_b| {g.value:.1f} N m s/rad (b_v = {run.parameter:g})."

    table = _bandwidths(config, spring, variant, design, damping=True, before=level)
    results = table.results
    values, explanations, estimates = table.values, table.explanations, table.estimates
    gains = [_low_frequency_gain(config, r) for r in results]
    measured = [math.nan if g is None else g.value for g in gains]
    iid = f"intrinsic_damping.spring{spring}.{variant.value}"
    usable = [
        (b, g, r)
        for b, g, r in zip(VIRTUAL_DAMPING_NM_S_PER_RAD, gains, results, strict=True)
        if g is not None
    ]
    linear = [(b, g, r) for b, g, r in usable if r.saturated <= SATURATED_FRACTION]
    ok = linear or usable
    dropped = sorted({b for b, _, _ in usable} - {b for b, _, _ in ok})
    pred = design.intrinsic_damping_nm_s_per_rad
    if ok:
        fit = fit_intrinsic_damping(
            [b for b, _, _ in ok], [g.value for _, g, _ in ok], [g.standard_error for _, g, _ in ok]
        )
        values[iid] = fit.intrinsic_nm_s_per_rad
        rec = intrinsic_damping_record(fit, [g for _, g, _ in ok], [r.source for _, _, r in ok])
        estimates[iid] = rec
        lo, hi = rec.interval
        explanations[iid] = (
            f"{agreement(fit.intrinsic_nm_s_per_rad, result_spec(iid).paper)} "
            f"{100 * rec.confidence:.0f} % interval {lo:.2f}–{hi:.2f} N m s/rad. Linear prediction "
            f"Re N/(g_u K) = {pred:.2f} N m s/rad at 1 Hz (K the torque controller, g_u = "
            f"{design.velocity_unit_gain:.3f} the drive's unit gain); free-fit slope "
            f"{fit.free_slope:.2f}."
            + (
                f" Left out of the fit (current at its limit in more than "
                f"{100 * SATURATED_FRACTION:g} % of the samples, the response is not linear): "
                + ", ".join(f"b_v = {b:g}" for b in dropped)
                + "."
                if dropped
                else ""
            )
            + (" Every run saturated; all are used." if not linear and usable else "")
        )
    else:
        fit = None
        values[iid] = None
        explanations[iid] = (
            f"No usable low-frequency |T_b| (coherence below {config.min_coherence:g} in "
            f"{config.damping_fit_band_hz} Hz). Linear prediction {pred:.2f} N m s/rad."
        )
    return table.outcome(
        {
            "measured_damping_nm_s_per_rad": measured,
            "predicted_intrinsic_damping_nm_s_per_rad": pred,
            "predicted_bandwidth_hz": [r.predicted_hz for r in results],
            "current_limited_fraction": [r.saturated for r in results],
            "free_slope": None if fit is None else fit.free_slope,
        },
        (
            f"Damping control, spring {spring}, {variant.label}: rendered "
            + ", ".join(
                f"{m:.1f} for b_v = {b:g}"
                for m, b in zip(measured, VIRTUAL_DAMPING_NM_S_PER_RAD, strict=True)
            )
            + f" N m s/rad; predicted intrinsic damping {pred:.2f} N m s/rad.",
        ),
    )


def run_stiffness_control(
    config: ExperimentConfig, spring: int, variant: LoopVariant, design: LoopDesign
) -> TaskOutcome:
    """T_k for k_v = 10, 30, 60 N m/rad; Table 5's bandwidths."""
    b_int = design.intrinsic_damping_nm_s_per_rad

    def simple(run: _Run) -> str:
        hz = predicted_stiffness_departure_hz(run.parameter, b_int)
        return f" (k_v + jω b_int alone, b_int = {b_int:.2f} N m s/rad: {hz:.2f} Hz.)"

    table = _bandwidths(config, spring, variant, design, damping=False, after=simple)
    return table.outcome(
        {
            "predicted_intrinsic_damping_nm_s_per_rad": b_int,
            "predicted_bandwidth_hz": [r.predicted_hz for r in table.results],
            "current_limited_fraction": [r.saturated for r in table.results],
        }
    )
