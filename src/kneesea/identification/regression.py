"""Least-squares lines and the intrinsic-damping estimate of the impedance experiments.

* :func:`fit_line` — y = slope x + intercept with the coefficient of determination and the
  standard error of the slope: the spring regression of section 3.1 (torque vs deflection in
  extension and compression) and the zero-torque walking test (interaction torque vs knee
  velocity, Fig. 18: the slope is the actuator's intrinsic damping).
* :func:`fit_intrinsic_damping` — section 4.4.1: "a difference of 3 N m s/rad was evidenced
  between the desired value of b_v and the actual value". Given the low-frequency damping
  measured for several b_v, the model b_measured = b_v + b_intrinsic is fitted by least squares
  (slope fixed at 1: b_intrinsic is the mean difference); a free-slope fit is reported beside
  it so that a rendered damping that does not scale with b_v shows.
* :func:`hac_covariance` — the covariance of a nonlinear least-squares estimate whose
  residuals are not independent white noise (a model that is not the process that made the
  data leaves a residual correlated in time): the Newey–West sandwich with Andrews' automatic
  bandwidth, per group of residuals (the digital twin's, :mod:`kneesea.experiments.twin`).
* :func:`random_effects` — estimates of one quantity from several records pooled with their
  heterogeneity (DerSimonian–Laird): the spread between records that their own intervals do
  not explain widens the pooled interval.

Examples
--------
>>> fit = fit_line([0.0, 1.0, 2.0, 3.0], [1.0, 3.0, 5.0, 7.0])
>>> round(fit.slope, 6), round(fit.intercept, 6), round(fit.r_squared, 6)
(2.0, 1.0, 1.0)
>>> d = fit_intrinsic_damping([5.0, 10.0, 15.0], [8.1, 12.9, 18.0])
>>> round(d.intrinsic_nm_s_per_rad, 3), round(d.free_slope, 3)
(3.0, 0.99)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from kneesea.model.validation import ParameterError

__all__ = [
    "DampingFit",
    "HACCovariance",
    "LineFit",
    "RandomEffects",
    "fit_intrinsic_damping",
    "fit_line",
    "hac_covariance",
    "random_effects",
]


@dataclass(frozen=True)
class LineFit:
    """y ≈ slope x + intercept.

    Attributes
    ----------
    slope, intercept
        Least-squares coefficients (y unit per x unit; y unit).
    r_squared
        Coefficient of determination (1 for a perfect fit; NaN if y is constant).
    slope_stderr
        Standard error of the slope (NaN with fewer than 3 points).
    n_points
        Number of points used.
    """

    slope: float
    intercept: float
    r_squared: float
    slope_stderr: float
    n_points: int

    def predict(self, x: ArrayLike) -> np.ndarray:
        """slope x + intercept."""
        return self.slope * np.asarray(x, dtype=float) + self.intercept


def fit_line(x: ArrayLike, y: ArrayLike) -> LineFit:
    """Ordinary least squares of y on x (both finite, same length, at least 2 distinct x)."""
    xa = np.asarray(x, dtype=float).ravel()
    ya = np.asarray(y, dtype=float).ravel()
    if xa.size != ya.size:
        raise ParameterError("fit_line", "y", f"{ya.size} points", f"must match x ({xa.size})")
    if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(ya))):
        raise ParameterError("fit_line", "x, y", "non-finite values", "must be finite")
    if xa.size < 2 or np.ptp(xa) == 0:
        raise ParameterError(
            "fit_line", "x", f"{xa.size} points", "needs at least 2 distinct x values"
        )
    xm, ym = xa.mean(), ya.mean()
    sxx = float(np.sum((xa - xm) ** 2))
    slope = float(np.sum((xa - xm) * (ya - ym)) / sxx)
    intercept = float(ym - slope * xm)
    resid = ya - (slope * xa + intercept)
    ss_res = float(np.sum(resid**2))
    ss_tot = float(np.sum((ya - ym) ** 2))
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else float("nan")
    stderr = float(np.sqrt(ss_res / (xa.size - 2) / sxx)) if xa.size > 2 else float("nan")
    return LineFit(slope, intercept, r2, stderr, int(xa.size))


@dataclass(frozen=True)
class DampingFit:
    """The intrinsic damping of a damping-control experiment.

    Attributes
    ----------
    intrinsic_nm_s_per_rad
        b_intrinsic of b_measured = b_v + b_intrinsic (N m s/rad), least squares, slope 1.
    per_run_nm_s_per_rad
        b_measured − b_v for each run (N m s/rad).
    free_slope, free_intercept_nm_s_per_rad
        The unconstrained fit b_measured = a b_v + c (a dimensionless; c in N m s/rad).
    intrinsic_stderr_nm_s_per_rad
        Standard error of ``intrinsic_nm_s_per_rad`` from the runs' standard errors,
        sqrt(Σ s_i²)/m (N m s/rad; NaN when they are not given).
    """

    intrinsic_nm_s_per_rad: float
    per_run_nm_s_per_rad: tuple[float, ...]
    free_slope: float
    free_intercept_nm_s_per_rad: float
    intrinsic_stderr_nm_s_per_rad: float = float("nan")


def fit_intrinsic_damping(
    virtual_damping_nm_s_per_rad: ArrayLike,
    measured_damping_nm_s_per_rad: ArrayLike,
    measured_stderr_nm_s_per_rad: ArrayLike | None = None,
) -> DampingFit:
    """Fit b_measured = b_v + b_intrinsic over runs with different b_v (section 4.4.1).

    ``measured_stderr_nm_s_per_rad`` (one per run, e.g. from the FRF's random error) gives
    the standard error of b_intrinsic, the runs being independent records.
    """
    bv = np.asarray(virtual_damping_nm_s_per_rad, dtype=float).ravel()
    bm = np.asarray(measured_damping_nm_s_per_rad, dtype=float).ravel()
    if bv.size != bm.size or bv.size == 0:
        raise ParameterError(
            "fit_intrinsic_damping",
            "measured_damping_nm_s_per_rad",
            f"{bm.size} values",
            f"must be as many as virtual_damping_nm_s_per_rad ({bv.size}), at least 1",
        )
    diff = bm - bv
    if bv.size >= 2 and np.ptp(bv) > 0:
        free = fit_line(bv, bm)
        slope, icpt = free.slope, free.intercept
    else:
        slope, icpt = float("nan"), float("nan")
    stderr = float("nan")
    if measured_stderr_nm_s_per_rad is not None:
        se = np.asarray(measured_stderr_nm_s_per_rad, dtype=float).ravel()
        if se.size != bm.size:
            raise ParameterError(
                "fit_intrinsic_damping",
                "measured_stderr_nm_s_per_rad",
                f"{se.size} values",
                f"must be one per run ({bm.size})",
            )
        stderr = float(np.sqrt(np.sum(se**2)) / se.size)
    return DampingFit(
        intrinsic_nm_s_per_rad=float(np.mean(diff)),
        per_run_nm_s_per_rad=tuple(float(d) for d in diff),
        free_slope=slope,
        free_intercept_nm_s_per_rad=icpt,
        intrinsic_stderr_nm_s_per_rad=stderr,
    )


_MAX_AR1 = 0.97
"""Andrews' AR(1) plug-in is capped here: at ρ → 1 the bandwidth formula diverges."""


@dataclass(frozen=True)
class HACCovariance:
    """A least-squares estimate's covariance from :func:`hac_covariance`.

    Attributes
    ----------
    covariance
        The Newey–West sandwich (JᵀJ)⁻¹ Ω (JᵀJ)⁻¹ (parameter units squared).
    gauss_newton
        s² (JᵀJ)⁻¹, s² = rᵀr/(m − p): what the same J and r give for independent residuals of
        equal variance.
    bandwidths
        Bartlett bandwidth (lags, Andrews' AR(1) rule) of each group of residuals.
    ar1
        The scores' first-order autocorrelation the bandwidth of each group comes from (the
        variance-weighted mean over the parameters).
    """

    covariance: NDArray[np.float64]
    gauss_newton: NDArray[np.float64]
    bandwidths: tuple[int, ...]
    ar1: tuple[float, ...]


def _andrews_bandwidth(scores: NDArray[np.float64]) -> tuple[int, float]:
    """Andrews (1991, eq. 6.4, 6.2) Bartlett bandwidth from AR(1) fits of each score column."""
    t = scores.shape[0]
    if t < 3:
        return 0, 0.0
    num = den = wsum = rsum = 0.0
    for g in scores.T:
        g0, g1 = g[:-1], g[1:]
        ss = float(g0 @ g0)
        if ss <= 0.0:
            continue
        rho = float(np.clip((g0 @ g1) / ss, -_MAX_AR1, _MAX_AR1))
        var = float(np.mean(np.square(g1 - rho * g0)))
        num += 4 * rho**2 * var**2 / ((1 - rho) ** 6 * (1 + rho) ** 2)
        den += var**2 / (1 - rho) ** 4
        wsum += var
        rsum += rho * var
    if den <= 0.0:
        return 0, 0.0
    lags = 1.1447 * (num / den * t) ** (1 / 3)
    return min(int(lags), t - 1), rsum / wsum


def hac_covariance(
    jacobian: ArrayLike, residuals: ArrayLike, groups: Sequence[int] | None = None
) -> HACCovariance:
    """Heteroscedasticity- and autocorrelation-consistent covariance of a least-squares fit.

    At the minimum of ½ Σ rᵢ(θ)², θ̂ − θ* ≈ −(JᵀJ)⁻¹ Jᵀ r, so its covariance is the sandwich
    (JᵀJ)⁻¹ Ω (JᵀJ)⁻¹ with Ω the long-run covariance of the scores gᵢ = Jᵢ rᵢ (White 1982,
    for a misspecified model; Newey & West 1987, Econometrica 55:703, for correlated
    residuals). Ω is estimated within each group of consecutive residuals (a time series, or
    the bins of one frequency response) with Bartlett weights 1 − l/(L + 1) up to lag L, and
    the groups are taken as independent of each other. L comes from Andrews' (1991,
    Econometrica 59:817) AR(1) plug-in rule for each group: white scores give L ≈ 0 and the
    sandwich then equals s²(JᵀJ)⁻¹ up to the residuals' spread in variance; a residual that
    wanders slowly (ρ₁ → 1) gets a long bandwidth and a wider interval. The scale m/(m − p)
    of Gauss–Newton's s² is applied to Ω as well.

    Parameters
    ----------
    jacobian
        J, m × p: d rᵢ / d θⱼ at the solution.
    residuals
        r, m values at the solution.
    groups
        Lengths of the consecutive groups (summing to m); default: one group.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> J = np.ones((4000, 1))                   # estimating a mean
    >>> e = np.zeros(4000)
    >>> for i in range(1, 4000):                 # AR(1), ρ = 0.8: long-run var 9 × var
    ...     e[i] = 0.8 * e[i - 1] + rng.standard_normal()
    >>> h = hac_covariance(J, e - e.mean())
    >>> bool(6 < h.covariance[0, 0] / h.gauss_newton[0, 0] < 12)
    True
    """
    J = np.atleast_2d(np.asarray(jacobian, dtype=float))
    r = np.asarray(residuals, dtype=float).ravel()
    m, p = J.shape
    if r.size != m:
        raise ParameterError("hac_covariance", "residuals", r.size, f"must be {m} (rows of J)")
    sizes = [m] if groups is None else [int(g) for g in groups]
    if any(g < 0 for g in sizes) or sum(sizes) != m:
        raise ParameterError(
            "hac_covariance", "groups", list(sizes), f"must be lengths >= 0 summing to {m}"
        )
    bread = np.linalg.pinv(J.T @ J, rcond=1e-10)
    dof = m / max(m - p, 1)
    s2 = float(r @ r) / max(m - p, 1)
    omega = np.zeros((p, p))
    lags_of: list[int] = []
    rho_of: list[float] = []
    start = 0
    for size in sizes:
        g = J[start : start + size] * r[start : start + size, None]
        start += size
        lags, rho = _andrews_bandwidth(g)
        part = g.T @ g
        for lag in range(1, lags + 1):
            gamma = g[lag:].T @ g[:-lag]
            part += (1 - lag / (lags + 1)) * (gamma + gamma.T)
        omega += part
        lags_of.append(lags)
        rho_of.append(0.0 if math.isnan(rho) else rho)
    cov = dof * bread @ omega @ bread
    return HACCovariance(
        covariance=0.5 * (cov + cov.T),
        gauss_newton=s2 * bread,
        bandwidths=tuple(lags_of),
        ar1=tuple(rho_of),
    )


@dataclass(frozen=True)
class RandomEffects:
    """Estimates pooled by :func:`random_effects`.

    Attributes
    ----------
    mean, std
        The pooled estimate and its standard deviation (the estimates' unit).
    tau
        The between-records standard deviation beyond the estimates' own (0: they agree).
    q
        Cochran's Q, Σ wᵢ (θᵢ − θ̄)² with wᵢ = 1/vᵢ (≈ n − 1 when they agree).
    n
        The estimates pooled.
    """

    mean: float
    std: float
    tau: float
    q: float
    n: int


def random_effects(estimates: ArrayLike, variances: ArrayLike) -> RandomEffects:
    """Pool estimates θᵢ of one quantity with variances vᵢ, allowing a spread between them.

    DerSimonian & Laird (1986, Controlled Clinical Trials 7:177): τ² = max(0, (Q − (n − 1))
    / (Σw − Σw²/Σw)), the pooled estimate Σ wᵢ* θᵢ / Σ wᵢ* with wᵢ* = 1/(vᵢ + τ²), its
    variance 1/Σ wᵢ*. Estimates that agree within their intervals give τ = 0 and the
    inverse-variance mean; ones that disagree widen the pooled interval to their spread.

    Examples
    --------
    >>> round(random_effects([1.0, 1.0], [0.01, 0.01]).std, 4)   # agree: √(0.01/2)
    0.0707
    >>> r = random_effects([1.0, 2.0], [0.01, 0.01])             # they do not
    >>> round(r.mean, 3), round(r.tau, 3), round(r.std, 3)
    (1.5, 0.7, 0.5)
    """
    th = np.asarray(estimates, dtype=float).ravel()
    v = np.asarray(variances, dtype=float).ravel()
    if th.size != v.size or th.size == 0 or not np.all(np.isfinite(th)):
        raise ParameterError(
            "random_effects",
            "estimates",
            th.size,
            f"must be finite, as many as variances ({v.size})",
        )
    if not np.all(np.isfinite(v) & (v > 0)):
        raise ParameterError("random_effects", "variances", v.tolist(), "must be finite and > 0")
    w = 1.0 / v
    fixed = float(w @ th / w.sum())
    q = float(w @ np.square(th - fixed))
    denom = float(w.sum() - (w @ w) / w.sum())
    tau2 = max(0.0, (q - (th.size - 1)) / denom) if denom > 0 else 0.0
    ws = 1.0 / (v + tau2)
    return RandomEffects(
        mean=float(ws @ th / ws.sum()),
        std=float(math.sqrt(1.0 / ws.sum())),
        tau=math.sqrt(tau2),
        q=q,
        n=int(th.size),
    )
