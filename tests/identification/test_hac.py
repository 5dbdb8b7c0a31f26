"""The Newey–West sandwich of a least-squares estimate against the spread of the estimate
over many independent records (Monte Carlo, seeded): it covers correlated residuals, where
Gauss–Newton's s²(JᵀJ)⁻¹ is too narrow, and equals Gauss–Newton on white ones."""

from __future__ import annotations

import numpy as np
import pytest

from kneesea.identification import hac_covariance
from kneesea.model.validation import ParameterError


def _ar1(rng: np.random.Generator, n: int, rho: float, records: int) -> np.ndarray:
    e = np.zeros((records, n))
    w = rng.standard_normal((records, n))
    e[:, 0] = w[:, 0] / np.sqrt(1 - rho**2)
    for i in range(1, n):
        e[:, i] = rho * e[:, i - 1] + w[:, i]
    return e


@pytest.mark.parametrize("rho", [0.0, 0.8])
def test_the_sandwich_is_the_spread_of_the_estimate(rho: float) -> None:
    """y = a + b sin(3πt) + e, e AR(1), 400 samples, 300 records: averaged over the records,
    the sandwich's variance of b is 0.6–1.25 × b's variance over them and ±2 of its σ cover
    b's truth in at least 85 % of the records; Gauss–Newton's variance is the same at ρ = 0
    and less than a fifth at ρ = 0.8. (A sandwich's known small-sample bias is downward:
    0.72 × here at ρ = 0.8, Andrews 1991.)"""
    rng = np.random.default_rng(11)
    n, records = 400, 300
    t = np.linspace(-1.0, 1.0, n)
    X = np.column_stack([np.ones(n), np.sin(3 * np.pi * t)])
    e = _ar1(rng, n, rho, records)
    coef = np.linalg.lstsq(X, e.T, rcond=None)[0]  # 2 × records (the truth is 0)
    resid = e - (X @ coef).T
    fits = [hac_covariance(-X, r) for r in resid]  # r = y − Xθ: J = −X
    hac = np.array([h.covariance[1, 1] for h in fits])
    gn = np.array([h.gauss_newton[1, 1] for h in fits])
    spread = float(np.var(coef[1]))
    assert 0.6 * spread <= np.mean(hac) <= 1.25 * spread
    assert np.mean(np.abs(coef[1]) <= 2 * np.sqrt(hac)) >= 0.85
    if rho == 0.0:
        assert np.mean(gn) == pytest.approx(spread, rel=0.2)
    else:
        assert np.mean(gn) < 0.2 * spread


def test_groups_are_independent_and_checked() -> None:
    """Two groups of one record each are two independent records: the bandwidth is chosen per
    group, and the lengths must add up to the residuals."""
    rng = np.random.default_rng(2)
    e = _ar1(rng, 300, 0.8, 2)
    J = np.ones((600, 1))
    r = (e - e.mean()).ravel()
    h = hac_covariance(J, r, [300, 300])
    assert len(h.bandwidths) == 2 and all(b > 2 for b in h.bandwidths)
    assert all(0.6 < a < 0.95 for a in h.ar1)
    with pytest.raises(ParameterError, match="groups"):
        hac_covariance(J, r, [300, 299])
