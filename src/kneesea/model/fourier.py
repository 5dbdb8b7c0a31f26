"""Real Fourier series of periodic signals: least-squares fit, analytic derivatives, spectrum.

A signal of one gait cycle, sampled at cycle fractions φ ∈ [0, 1), is represented as

    x(φ) = a₀ + Σₖ aₖ cos(2πkφ) + bₖ sin(2πkφ),   k = 1 … K

Derivatives with respect to φ are analytic (units of x per cycleⁿ); dividing by Tⁿ, T the cycle
duration in seconds, gives time derivatives. The mean-square power of harmonic k is
(aₖ² + bₖ²)/2 — for a periodic signal these lines *are* its power spectral density.

Examples
--------
>>> import numpy as np
>>> phase = np.arange(50) / 50
>>> fit = FourierSeries.fit(phase, 1.0 + 2.0 * np.sin(2 * np.pi * phase), harmonics=3)
>>> round(fit.series.mean, 12), np.round(fit.series.sine, 12).tolist()
(1.0, [2.0, 0.0, 0.0])
>>> round(float(fit.series.evaluate(0.0, derivative=1)), 9)  # 2·2π
12.566370614
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import overload

import numpy as np
import numpy.typing as npt

from kneesea.model.validation import ParameterError

__all__ = ["FourierFit", "FourierSeries"]

FloatArray = npt.NDArray[np.float64]

_BLOCK = 8192  # phases evaluated at once (a block × K complex matrix)


def _readonly(values: npt.ArrayLike) -> FloatArray:
    arr = np.array(values, dtype=np.float64)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class FourierSeries:
    """x(φ) = mean + Σₖ cosine[k−1] cos(2πkφ) + sine[k−1] sin(2πkφ), φ in cycles.

    Attributes
    ----------
    mean
        a₀, the mean value (units of x).
    cosine, sine
        aₖ and bₖ for k = 1 … K (units of x); read-only arrays of equal length.
    """

    mean: float
    cosine: FloatArray
    sine: FloatArray

    def __post_init__(self) -> None:
        cos, sin = _readonly(self.cosine), _readonly(self.sine)
        if cos.ndim != 1 or cos.shape != sin.shape:
            raise ParameterError(
                "FourierSeries",
                "sine",
                sin.shape,
                f"must be a 1-d array of the same length as cosine {cos.shape}",
            )
        if not (np.all(np.isfinite(cos)) and np.all(np.isfinite(sin)) and np.isfinite(self.mean)):
            raise ParameterError("FourierSeries", "cosine", "non-finite", "must be finite")
        object.__setattr__(self, "mean", float(self.mean))
        object.__setattr__(self, "cosine", cos)
        object.__setattr__(self, "sine", sin)

    @property
    def harmonics(self) -> int:
        """Number K of harmonics."""
        return int(self.cosine.shape[0])

    @overload
    def evaluate(self, phase: float, derivative: int = 0) -> float: ...
    @overload
    def evaluate(self, phase: npt.ArrayLike, derivative: int = 0) -> FloatArray: ...
    def evaluate(self, phase: npt.ArrayLike, derivative: int = 0) -> float | FloatArray:
        """The series or its ``derivative``-th derivative with respect to φ (units per cycleⁿ).

        Parameters
        ----------
        phase
            Cycle fraction(s) φ; any real value (the series is 1-periodic).
        derivative
            Order n ≥ 0 of the derivative.
        """
        if isinstance(derivative, bool) or not isinstance(derivative, int) or derivative < 0:
            raise ParameterError("FourierSeries", "derivative", derivative, "must be an int >= 0")
        phi = np.asarray(phase, dtype=np.float64)
        k = np.arange(1, self.harmonics + 1, dtype=np.float64)
        w = 2.0 * np.pi * k
        # Re Σ cₖ (iω)ⁿ e^{iωφ} with cₖ = aₖ − i bₖ, in blocks to bound the memory.
        c = (self.cosine - 1j * self.sine) * (1j * w) ** derivative
        flat = phi.reshape(-1)
        out = np.empty(flat.shape, dtype=np.float64)
        for start in range(0, flat.size, _BLOCK):
            block = flat[start : start + _BLOCK]
            out[start : start + _BLOCK] = np.real(np.exp(1j * np.multiply.outer(block, w)) @ c)
        value = out.reshape(phi.shape)
        if derivative == 0:
            value = value + self.mean
        if np.ndim(phase) == 0:
            return float(value)
        return np.asarray(value, dtype=np.float64)

    def harmonic_power(self) -> FloatArray:
        """Mean-square power (aₖ² + bₖ²)/2 of each harmonic k = 1 … K (units of x squared)."""
        return (self.cosine**2 + self.sine**2) / 2.0

    def scaled(self, factor: float) -> FourierSeries:
        """The series multiplied by ``factor``."""
        return FourierSeries(
            mean=self.mean * factor, cosine=self.cosine * factor, sine=self.sine * factor
        )

    @staticmethod
    def fit(phase: npt.ArrayLike, values: npt.ArrayLike, harmonics: int) -> FourierFit:
        """Least-squares fit of ``harmonics`` harmonics to samples of one period.

        Parameters
        ----------
        phase
            Cycle fractions φ of the samples (one period, no repeated end point).
        values
            Sampled values, same length.
        harmonics
            K ≥ 0 with 2K + 1 ≤ number of samples.
        """
        phi = np.asarray(phase, dtype=np.float64)
        y = np.asarray(values, dtype=np.float64)
        if phi.ndim != 1 or phi.shape != y.shape:
            raise ParameterError(
                "FourierSeries.fit", "values", y.shape, f"must match phase {phi.shape}"
            )
        if not (np.all(np.isfinite(phi)) and np.all(np.isfinite(y))):
            raise ParameterError("FourierSeries.fit", "values", "non-finite", "must be finite")
        n = int(phi.shape[0])
        if isinstance(harmonics, bool) or not isinstance(harmonics, int) or harmonics < 0:
            raise ParameterError("FourierSeries.fit", "harmonics", harmonics, "must be an int >= 0")
        if 2 * harmonics + 1 > n:
            raise ParameterError(
                "FourierSeries.fit",
                "harmonics",
                harmonics,
                f"must satisfy 2*harmonics + 1 <= {n} samples",
            )
        w = 2.0 * np.pi * np.arange(1, harmonics + 1)
        arg = np.multiply.outer(phi, w)
        design = np.hstack([np.ones((n, 1)), np.cos(arg), np.sin(arg)])
        coef = np.asarray(np.linalg.lstsq(design, y, rcond=None)[0], dtype=np.float64)
        series = FourierSeries(
            mean=float(coef[0]), cosine=coef[1 : harmonics + 1], sine=coef[harmonics + 1 :]
        )
        residual = design @ coef - y
        return FourierFit(
            series=series,
            rms_residual=float(np.sqrt(np.mean(residual**2))),
            max_abs_residual=float(np.max(np.abs(residual))),
            samples=n,
        )


@dataclass(frozen=True, eq=False)
class FourierFit:
    """A least-squares Fourier fit and how well it reproduces its samples.

    Attributes
    ----------
    series
        The fitted series.
    rms_residual, max_abs_residual
        Root-mean-square and largest absolute residual at the samples (units of x).
    samples
        Number of samples fitted.
    """

    series: FourierSeries
    rms_residual: float
    max_abs_residual: float
    samples: int
