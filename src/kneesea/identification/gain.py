"""Gains of identified frequency responses: the mean |H| over a band, with its random error.

The mean over the usable bins of a band (coherence at or above the threshold) is the
low-frequency reference of every bandwidth (:mod:`kneesea.identification.bandwidth`) and the
rendered damping of the impedance experiments (mean |T_b| over 0.2–1 Hz). Its normalised
random error combines the bins' Bendat & Piersol errors with the window's bin-to-bin
correlation (:func:`~kneesea.identification.uncertainty.mean_random_error`).

Examples
--------
>>> import numpy as np
>>> from kneesea.identification.frf import FRFSettings, estimate_frf
>>> rng = np.random.default_rng(0)
>>> x = rng.standard_normal(20000)
>>> frf = estimate_frf(x, 2.0 * x + 0.5 * rng.standard_normal(x.size), 200.0,
...                    FRFSettings(segment_length=1024))
>>> g = frf_gain(frf, (1.0, 5.0))
>>> round(g.value, 2), g.n_bins, g.interval[0] < 2.0 < g.interval[1]
(2.01, 20, True)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from kneesea.identification.frf import Estimator, FRFEstimate, FRFSettings
from kneesea.identification.provenance import EstimateKind, EstimateRecord
from kneesea.identification.uncertainty import (
    DEFAULT_CONFIDENCE,
    DEFAULT_MIN_COHERENCE,
    bin_correlation,
    gain_random_error,
    interval_quantile,
    mean_random_error,
    required_coherence,
)
from kneesea.model.validation import ParameterError

__all__ = ["GainResult", "check_band", "frf_gain", "low_frequency_gain", "usable_bins"]

FloatArray = NDArray[np.float64]


def check_band(owner: str, name: str, band: object) -> tuple[float, float] | None:
    """``band`` as a (low, high) tuple of Hz, or ``None``; raises naming ``owner.name``."""
    if band is None:
        return None
    ok = (
        isinstance(band, tuple | list)
        and len(band) == 2
        and all(isinstance(b, int | float) and math.isfinite(b) for b in band)
        and 0 <= band[0] < band[1]
    )
    if not ok:
        raise ParameterError(owner, name, band, "must be (low, high) Hz, 0 <= low < high")
    assert isinstance(band, tuple | list)
    return (float(band[0]), float(band[1]))


@dataclass(frozen=True)
class GainResult:
    """The mean |H| over a band, with its random error.

    Attributes
    ----------
    value
        Mean |H| over the usable bins of ``band_hz`` (output unit per input unit).
    relative_error
        Its normalised random error (NaN without coherence and averages).
    interval
        Confidence interval of ``value`` at ``confidence``.
    band_hz, n_bins
        The band and the usable bins in it.
    coherence_min
        Lowest γ² of the bins used.
    min_coherence, confidence
        Threshold applied and level of the interval.
    estimator, frf_settings, n_segments, effective_averages, rate_hz
        Provenance.
    """

    value: float
    relative_error: float
    interval: tuple[float, float]
    band_hz: tuple[float, float]
    n_bins: int
    coherence_min: float
    min_coherence: float
    confidence: float
    estimator: Estimator
    frf_settings: FRFSettings
    n_segments: int
    effective_averages: float
    rate_hz: float

    @property
    def standard_error(self) -> float:
        """value × relative_error (the unit of ``value``)."""
        return self.value * self.relative_error

    def record(self, sources: Sequence[str] = ()) -> EstimateRecord:
        """The :class:`~kneesea.identification.provenance.EstimateRecord` of this gain."""
        return EstimateRecord(
            kind=EstimateKind.GAIN,
            value=self.value,
            interval=self.interval,
            confidence=self.confidence,
            estimator=self.estimator,
            frf=self.frf_settings,
            rate_hz=self.rate_hz,
            n_averages=self.n_segments,
            effective_averages=self.effective_averages,
            reference_band_hz=self.band_hz,
            min_coherence=self.min_coherence,
            coherence=self.coherence_min,
            sources=tuple(sources),
        )


def usable_bins(
    f: FloatArray, h: NDArray[np.complex128], coherence: FloatArray | None, min_coherence: float
) -> NDArray[np.bool_]:
    """Bins with a finite, non-zero response and (if given) γ² ≥ ``min_coherence``."""
    ok = np.isfinite(h) & (np.abs(h) > 0) & np.isfinite(f)
    if coherence is not None:
        with np.errstate(invalid="ignore"):
            ok &= np.nan_to_num(coherence, nan=-1.0) >= min_coherence
    return np.asarray(ok)


def band_bins(
    f: FloatArray, ok: NDArray[np.bool_], band_hz: tuple[float, float], who: str, threshold: float
) -> NDArray[np.intp]:
    lo, hi = band_hz
    sel = np.flatnonzero(ok & (f > 0.0) & (f >= lo) & (f <= hi))
    if sel.size == 0:
        raise ParameterError(
            who,
            "band_hz",
            band_hz,
            f"contains no bin above 0 Hz with coherence >= {threshold:.2f} "
            f"(bin spacing {f[1] - f[0] if f.size > 1 else float('nan'):g} Hz)",
        )
    return sel


def gain_error(
    sel: NDArray[np.intp], eps: FloatArray | None, correlation: Sequence[float]
) -> float:
    """Normalised random error of the mean |H| over the bins ``sel`` (contiguous or not)."""
    if eps is None:
        return float("nan")
    # Bins of the band that are not adjacent are treated as if they were: an upper bound.
    return mean_random_error(eps[sel], correlation)


def low_frequency_gain(
    frequency_hz: ArrayLike,
    response: ArrayLike,
    band_hz: tuple[float, float],
    *,
    coherence: ArrayLike | None = None,
    min_coherence: float = 0.0,
) -> float:
    """Mean |H| over the bins in ``band_hz`` (DC bin excluded) with γ² ≥ ``min_coherence``.

    Raises
    ------
    ParameterError
        If no usable bin lies in the band.
    """
    f = np.asarray(frequency_hz, dtype=float)
    h = np.asarray(response, dtype=complex)
    coh = None if coherence is None else np.asarray(coherence, dtype=float)
    sel = band_bins(
        f, usable_bins(f, h, coh, min_coherence), band_hz, "low_frequency_gain", min_coherence
    )
    return float(np.mean(np.abs(h[sel])))


def window_correlations(settings: FRFSettings) -> tuple[float, ...]:
    """The window's :func:`~kneesea.identification.uncertainty.bin_correlation` at lags
    1, 2, … while it is not negligible."""
    out = []
    for lag in range(1, 9):
        rho = bin_correlation(settings.window.value, settings.segment_length, lag)
        if rho < 1e-6:
            break
        out.append(rho)
    return tuple(out)


def frf_gain(
    frf: FRFEstimate,
    band_hz: tuple[float, float],
    *,
    estimator: Estimator = Estimator.H1,
    min_coherence: float = DEFAULT_MIN_COHERENCE,
    confidence: float = DEFAULT_CONFIDENCE,
) -> GainResult:
    """Mean |H| over the usable bins of ``band_hz``, with its random error and interval.

    Raises
    ------
    ParameterError
        If no bin of the band reaches the coherence threshold.
    """
    band = check_band("frf_gain", "band_hz", band_hz)
    assert band is not None
    n_eff = frf.effective_averages
    threshold = required_coherence(n_eff, min_coherence)
    f, h, coh = frf.frequency_hz, frf.response(estimator), frf.coherence
    sel = band_bins(f, usable_bins(f, h, coh, threshold), band, "frf_gain", threshold)
    value = float(np.mean(np.abs(h[sel])))
    err = gain_error(sel, gain_random_error(coh, n_eff), window_correlations(frf.settings))
    half = interval_quantile(confidence, n_eff) * err * value
    return GainResult(
        value=value,
        relative_error=err,
        interval=(value - half, value + half),
        band_hz=band,
        n_bins=int(sel.size),
        coherence_min=float(np.min(coh[sel])),
        min_coherence=threshold,
        confidence=confidence,
        estimator=estimator,
        frf_settings=frf.settings,
        n_segments=frf.n_averages,
        effective_averages=n_eff,
        rate_hz=frf.rate_hz,
    )
