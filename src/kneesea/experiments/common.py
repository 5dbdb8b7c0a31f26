"""Helpers shared by the experiment modules: loop parameters per variant, records, sub-series,
and the identification settings and reported numbers of the FRF experiments."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.engine import EngineRun, run_scenario, supervisor_limits
from kneesea.experiments.outcome import RunRecord
from kneesea.experiments.registry import LoopVariant
from kneesea.identification import (
    BandwidthDefinition,
    BandwidthResult,
    BandwidthSettings,
    BandwidthStatus,
    DampingFit,
    EstimateKind,
    EstimateRecord,
    GainResult,
    IdentificationSettings,
)
from kneesea.identification.uncertainty import interval_quantile
from kneesea.model.params import ControlLoopParams
from kneesea.safety import SafetyLimits

if TYPE_CHECKING:
    from kneesea.runtime.modes import Mode
    from kneesea.sim.result import SimulationResult
    from kneesea.sim.scenario import Scenario

__all__ = [
    "ReportedNumber",
    "agreement",
    "impedance_identification",
    "intrinsic_damping_record",
    "loop_params",
    "measured_output_angle",
    "record_of",
    "relative",
    "reported_bandwidth",
    "rms",
    "run_configured",
    "torque_identification",
]


def loop_params(config: ExperimentConfig, variant: LoopVariant) -> ControlLoopParams:
    """The PC loop of ``config`` with the drive's velocity-unit reading of ``variant``."""
    return dataclasses.replace(config.loop, velocity_unit=variant.velocity_unit)


def run_configured(
    config: ExperimentConfig,
    sc: Scenario,
    *,
    mode: Mode | None = None,
    supervisor: SafetyLimits | None = None,
) -> EngineRun:
    """Run ``sc`` on ``config.engine`` with the configuration's supervisor limits (or
    ``supervisor``, an experiment's own), for the scenario's loop variant, and impedance
    velocity filter."""
    return run_scenario(
        sc,
        config.engine,
        limits=supervisor_limits(config.supervisor if supervisor is None else supervisor, sc.loop),
        velocity_cutoff_hz=config.impedance_velocity_filter_hz,
        mode=mode,
    )


def record_of(name: str, run: EngineRun | SimulationResult, description: str) -> RunRecord:
    """A run as a raw-series record (columns carry units in their names), with the
    supervisor's verdicts and the telemetry rows of a runtime run."""
    result = run.result if isinstance(run, EngineRun) else run
    return RunRecord(
        name=name,
        columns={k: np.asarray(v, dtype=float) for k, v in result.columns.items()},
        rate_hz=result.rate_hz,
        description=description,
        supervision=run.supervision if isinstance(run, EngineRun) else None,
        telemetry=run.telemetry if isinstance(run, EngineRun) else None,
    )


def measured_output_angle(result: SimulationResult, counts_per_rev: int) -> NDArray[np.float64]:
    """θ_l from the output encoder's counts (rad), as the PC sees it."""
    return np.asarray(result.column("output_counts"), dtype=float) * (2 * math.pi / counts_per_rev)


def rms(x: NDArray[np.float64]) -> float:
    """Root mean square."""
    return float(np.sqrt(np.mean(np.square(x))))


def relative(value: float | None, paper: float | None) -> float | None:
    """(value − paper)/paper, or None."""
    if value is None or paper is None or paper == 0 or not math.isfinite(value):
        return None
    return (value - paper) / abs(paper)


def agreement(value: float | None, paper: float | None) -> str:
    """A few words on how close a value is to the paper's ("" without both values)."""
    r = relative(value, paper)
    if r is None:
        return ""
    pct = 100 * r
    if abs(pct) < 0.5:
        return "Matches the paper."
    if abs(pct) <= 10:
        return f"Within {abs(pct):.0f} % of the paper."
    word = "above" if pct > 0 else "below"
    return f"{abs(pct):.0f} % {word} the paper."


# --- identification: the one definition of the settings, and what is reported --------------
# (issue 13: every FRF-derived number carries its settings and interval)


def torque_identification(config: ExperimentConfig) -> IdentificationSettings:
    """How τ_l/τ_l^d is identified (Fig. 14): ``config.torque_frf``, −3 dB drop from the mean
    over ``config.torque_reference_band_hz``, searched up to the chirp's top frequency.

    ``kneesea identify`` uses this, with the default configuration, as its defaults.
    """
    return IdentificationSettings(
        frf=config.torque_frf,
        bandwidth=BandwidthSettings(
            definition=BandwidthDefinition.DROP,
            reference_band_hz=config.torque_reference_band_hz,
            max_frequency_hz=config.torque_chirp.peak_frequency_hz,
            min_coherence=config.min_coherence,
        ),
    )


def impedance_identification(config: ExperimentConfig, *, damping: bool) -> IdentificationSettings:
    """How T_k = τ_l/θ_l (``damping=False``) or T_b = τ_l/θ̇_l is identified (Figs. 16–17):
    ``config.impedance_frf``, ±3 dB departure from the low-frequency gain, searched up to the
    operator's analysis band; T_b per derivative of the measured angle."""
    band = config.damping_fit_band_hz if damping else config.impedance_reference_band_hz
    return IdentificationSettings(
        frf=config.impedance_frf,
        bandwidth=BandwidthSettings(
            definition=BandwidthDefinition.DEPARTURE,
            reference_band_hz=band,
            max_frequency_hz=config.operator.analysis_max_frequency_hz,
            min_coherence=config.min_coherence,
        ),
        input_derivative=damping,
    )


@dataclass(frozen=True)
class ReportedNumber:
    """A registry value as reported: the number (or None), its record, and a sentence.

    Attributes
    ----------
    value
        The number if determined, else None.
    record
        Its estimator settings and interval (None if there is no FRF behind it).
    note
        For the explanation: the interval, or why the number is not determined.
    """

    value: float | None
    record: EstimateRecord | None
    note: str


def _interval_text(record: EstimateRecord, unit: str) -> str:
    lo, hi = record.interval
    if not math.isfinite(lo):
        return ""
    top = "∞" if hi == math.inf else f"{hi:.3g}"
    return f"{100 * record.confidence:.0f} % interval {lo:.3g}–{top} {unit}"


def reported_bandwidth(
    bw: BandwidthResult | None, sources: Sequence[str], why_missing: str = ""
) -> ReportedNumber:
    """The value, record and sentence of a bandwidth (``bw`` None: ``why_missing``)."""
    if bw is None:
        return ReportedNumber(None, None, why_missing)
    rec = bw.record(sources)
    if bw.determined:
        iv = _interval_text(rec, "Hz")
        text = f"{iv[:1].upper()}{iv[1:]}, γ² = {bw.coherence_at_crossing:.2f} at the crossing."
        return ReportedNumber(bw.frequency_hz, rec, text)
    if bw.status is BandwidthStatus.NOT_REACHED:
        # The experiments say in their own words that the threshold is never crossed.
        lo = rec.interval[0]
        bound = f" (above {lo:.3g} Hz at {100 * rec.confidence:.0f} %)" if math.isfinite(lo) else ""
        return ReportedNumber(None, rec, f"Not reached{bound}.")
    return ReportedNumber(None, rec, f"Not determined: {bw.reason}.")


def intrinsic_damping_record(
    fit: DampingFit, gains: Sequence[GainResult], sources: Sequence[str]
) -> EstimateRecord:
    """The record of b_int = mean(b_measured − b_v) from the runs' band gains |T_b|."""
    g = gains[0]
    half = interval_quantile(g.confidence, min(x.effective_averages for x in gains))
    half *= fit.intrinsic_stderr_nm_s_per_rad
    b = fit.intrinsic_nm_s_per_rad
    return EstimateRecord(
        kind=EstimateKind.INTRINSIC_DAMPING,
        value=b,
        interval=(b - half, b + half),
        confidence=g.confidence,
        estimator=g.estimator,
        frf=g.frf_settings,
        rate_hz=g.rate_hz,
        n_averages=min(x.n_segments for x in gains),
        effective_averages=min(x.effective_averages for x in gains),
        reference_band_hz=g.band_hz,
        min_coherence=g.min_coherence,
        coherence=min(x.coherence_min for x in gains),
        sources=tuple(sources),
    )
