"""What limits each number of the report: measures computed from the run that produced it.

For every result record, :func:`limiting_factors` computes the few measures that bound how far
the number can be trusted or how high it can go, from the run itself rather than from a note
typed beside the number:

* **current** — the fraction of the record's time the drive's current was at a limit (the
  peak/I²t limit or the voltage limit of the back-EMF), from the simulator's
  ``current_limited_fraction`` column;
* **coherence** — the coherence where an FRF number was read (its random error grows as it falls);
* **resolution** — the FRF's bin width over the number (a bandwidth cannot be finer than a bin);
* **sampling** — the number over the Nyquist frequency of the 200 Hz loop (the one-sample delay
  costs 360° f/f_s of phase);
* **excitation** — the number over the top of the excited band (the chirp's 20 Hz, the
  operator's corner frequency above which the excitation falls as 1/f);
* **quantisation** — the output encoder's step over the number (spring and backlash tests).

A measure past its threshold is *binding* (printed in bold in the report). Numbers computed
from a model only (design figures, γ) have no run and get a single ``MODEL`` entry.

Examples
--------
>>> f = Limit(LimitKind.CURRENT, 0.23)
>>> f.binding, f.text()
(True, 'current 23 %')
>>> Limit(LimitKind.COHERENCE, 0.97).binding
False
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.outcome import RunRecord, TaskOutcome
from kneesea.experiments.records import ResultRecord
from kneesea.experiments.registry import ExperimentId

__all__ = ["Limit", "LimitKind", "limiting_factors"]


class LimitKind(enum.Enum):
    """What can limit a number (see the module docstring)."""

    CURRENT = "current"
    COHERENCE = "coherence"
    RESOLUTION = "resolution"
    SAMPLING = "sampling"
    EXCITATION = "excitation"
    QUANTISATION = "quantisation"
    MODEL = "model"


_THRESHOLD: dict[LimitKind, float] = {
    LimitKind.CURRENT: 0.03,  # impedance_test.SATURATED_FRACTION: beyond it the run is nonlinear
    LimitKind.COHERENCE: 0.8,  # below: the random error of |H| exceeds about ±1 dB at 30 averages
    LimitKind.RESOLUTION: 0.1,  # a bin wider than 10 % of the value
    LimitKind.SAMPLING: 0.1,  # 36° of phase from one sample of delay at f = 0.1 f_N
    LimitKind.EXCITATION: 1.0,  # read at or beyond the top of the excited band
    LimitKind.QUANTISATION: 0.1,  # an encoder step larger than 10 % of the value
}
"""Where each measure becomes binding (a coherence binds *below* its threshold)."""


@dataclass(frozen=True)
class Limit:
    """One measure of what limits a number.

    Attributes
    ----------
    kind
        What it measures.
    value
        The measure: a fraction (current, resolution, sampling, excitation, quantisation) or the
        coherence (0–1); NaN for :attr:`LimitKind.MODEL`.
    """

    kind: LimitKind
    value: float

    @property
    def binding(self) -> bool:
        """Whether the measure is past its threshold."""
        if self.kind is LimitKind.MODEL or not math.isfinite(self.value):
            return False
        t = _THRESHOLD[self.kind]
        return self.value < t if self.kind is LimitKind.COHERENCE else self.value >= t

    def text(self) -> str:
        """Short text, e.g. ``current 23 %``, ``coherence 0.42``, ``f/f_N 0.07``."""
        k, v = self.kind, self.value
        if k is LimitKind.MODEL:
            return "computed (no measurement)"
        if k is LimitKind.COHERENCE:
            return f"coherence {v:.2f}"
        if k is LimitKind.CURRENT:
            return f"current {100 * v:.0f} %"
        if k is LimitKind.RESOLUTION:
            return f"bin/value {100 * v:.0f} %"
        if k is LimitKind.SAMPLING:
            return f"f/f_N {v:.2f}"
        if k is LimitKind.EXCITATION:
            return f"f/f_excited {v:.2f}"
        return f"encoder step/value {100 * v:.0f} %"

    def describe(self) -> str:
        """One sentence for a tooltip."""
        k = self.kind
        what = {
            LimitKind.CURRENT: "fraction of the record's time at the drive's current limit",
            LimitKind.COHERENCE: "coherence of the FRF where the number was read",
            LimitKind.RESOLUTION: "FRF bin width over the number",
            LimitKind.SAMPLING: "the number over the loop's Nyquist frequency",
            LimitKind.EXCITATION: "the number over the top of the excited band",
            LimitKind.QUANTISATION: "output encoder step over the number",
            LimitKind.MODEL: "a model figure, computed without a simulated measurement",
        }[k]
        if k is LimitKind.MODEL:
            return what
        side = "below" if k is LimitKind.COHERENCE else "at or above"
        return f"{what}; binding {side} {_THRESHOLD[k]:g}"


def _tokens(name: str) -> set[str]:
    return set(name.split("."))


def _runs_for(record_id: str, outcome: TaskOutcome) -> list[RunRecord]:
    """The runs of ``outcome`` that share the most id tokens with ``record_id`` (ties: all)."""
    if not outcome.runs:
        return []
    want = _tokens(record_id)
    score = [len(want & _tokens(r.name)) for r in outcome.runs]
    best = max(score)
    return [r for r, s in zip(outcome.runs, score, strict=True) if s == best]


def _current_fraction(runs: Sequence[RunRecord]) -> float:
    vals = [
        float(np.mean(r.columns["current_limited_fraction"]))
        for r in runs
        if "current_limited_fraction" in r.columns and r.columns["current_limited_fraction"].size
    ]
    return max(vals) if vals else math.nan


def _excited_top_hz(outcome: TaskOutcome, config: ExperimentConfig) -> float:
    e = outcome.task.experiment
    if e is ExperimentId.TORQUE_BANDWIDTH:
        return config.torque_chirp.peak_frequency_hz
    if e in (ExperimentId.DAMPING_CONTROL, ExperimentId.STIFFNESS_CONTROL):
        return config.operator.corner_frequency_hz
    return math.nan


def _encoder_step_rad(config: ExperimentConfig) -> float:
    return 2.0 * math.pi / config.sea.output_encoder.counts_per_rev


def _factors(
    record: ResultRecord, outcome: TaskOutcome | None, config: ExperimentConfig
) -> tuple[Limit, ...]:
    if outcome is None or not outcome.runs:
        return (Limit(LimitKind.MODEL, math.nan),)
    out: list[Limit] = []
    cur = _current_fraction(_runs_for(record.id, outcome))
    if math.isfinite(cur):
        out.append(Limit(LimitKind.CURRENT, cur))
    ident = record.identification
    value = record.kneesea
    if ident is not None:
        if math.isfinite(ident.coherence):
            out.append(Limit(LimitKind.COHERENCE, ident.coherence))
        f = value if value is not None else ident.value
        if ident.kind.value == "bandwidth" and f is not None and math.isfinite(f) and f > 0:
            out.append(Limit(LimitKind.RESOLUTION, ident.rate_hz / ident.frf.segment_length / f))
            out.append(Limit(LimitKind.SAMPLING, f / (0.5 * ident.rate_hz)))
            top = _excited_top_hz(outcome, config)
            if math.isfinite(top):
                out.append(Limit(LimitKind.EXCITATION, f / top))
    if (
        outcome.task.experiment is ExperimentId.SPRING_CHARACTERISATION
        and record.unit == "rad"
        and value
    ):
        out.append(Limit(LimitKind.QUANTISATION, _encoder_step_rad(config) / abs(value)))
    return tuple(out)


def limiting_factors(
    outcomes: Sequence[TaskOutcome],
    records: Sequence[ResultRecord],
    config: ExperimentConfig,
) -> Mapping[str, tuple[Limit, ...]]:
    """Record id → the measures that limit it, computed from the run that produced it.

    Parameters
    ----------
    outcomes
        Every task outcome of the reproduction (with their raw runs).
    records
        The result records.
    config
        The configuration the outcomes were run with (chirp band, operator, encoders).
    """
    by_id: dict[str, TaskOutcome] = {}
    for o in outcomes:
        for k in o.values:
            by_id[k] = o
    return {r.id: _factors(r, by_id.get(r.id), config) for r in records}
