"""μ bounds against closed forms: a scalar, a diagonal and a rank-one M (complex and real
blocks), and the ordering ρ(M) ≤ μ ≤ σ̄(M) of any M with complex scalar blocks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kneesea.control.mu import BlockKind, mu_lower, mu_upper

C, R = BlockKind.COMPLEX, BlockKind.REAL


def _complex(rng: np.random.Generator, *shape: int) -> np.ndarray:
    return rng.normal(size=shape) + 1j * rng.normal(size=shape)


def test_a_scalar_block_has_mu_the_modulus():
    assert mu_upper([[3 - 4j]], (C,)).value == pytest.approx(5.0)
    assert mu_lower([[3 - 4j]], (C,)).value == pytest.approx(5.0)


@pytest.mark.parametrize("kind", [C, R])
def test_a_diagonal_matrix_has_mu_its_largest_entry(kind):
    rng = np.random.default_rng(1)
    d = _complex(rng, 4) if kind is C else rng.normal(size=4)
    m = np.diag(d) + np.triu(_complex(rng, 4, 4), 1)  # triangular: the same eigenvalues
    expected = float(np.max(np.abs(d)))
    assert mu_upper(m, (kind,) * 4).value == pytest.approx(expected, rel=1e-6)
    assert mu_lower(m, (kind,) * 4).value == pytest.approx(expected, rel=1e-9)


def test_rank_one_with_complex_blocks_is_the_sum_of_the_moduli():
    """μ(a bᴴ) = Σ |a_i| |b_i| for complex scalar blocks; the D-scaled bound is exact."""
    rng = np.random.default_rng(2)
    a, b = _complex(rng, 5), _complex(rng, 5)
    m = np.outer(a, b.conj())
    expected = float(np.sum(np.abs(a) * np.abs(b)))
    assert mu_upper(m, (C,) * 5).value == pytest.approx(expected, rel=1e-6)
    # the phase grid (48 steps) finds it within cos(π/48) of the optimum, never above
    low = mu_lower(m, (C,) * 5).value
    assert expected * np.cos(np.pi / 48) ** 4 <= low <= expected * (1 + 1e-12)


def test_rank_one_real_with_real_blocks_is_attained_at_a_vertex():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=4), rng.normal(size=4)
    m = np.outer(a, b)
    expected = float(np.sum(np.abs(a * b)))
    assert mu_lower(m, (R,) * 4).value == pytest.approx(expected, rel=1e-12)
    assert mu_upper(m, (R,) * 4).value == pytest.approx(expected, rel=1e-6)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 5), mixed=st.booleans())
def test_the_bounds_are_ordered(seed, n, mixed):
    rng = np.random.default_rng(seed)
    m = _complex(rng, n, n)
    structure = (R,) * (n - 1) + (C,) if mixed else (C,) * n
    up, low = mu_upper(m, structure).value, mu_lower(m, structure).value
    assert low <= up * (1 + 1e-9) and up <= np.linalg.norm(m, 2) * (1 + 1e-9)
    if not mixed:  # δ I is in the structure: μ ≥ ρ(M)
        assert up >= max(abs(np.linalg.eigvals(m))) * (1 - 1e-9)


def test_the_lower_bound_is_attained_by_its_perturbation():
    """det(I − M Δ/λ) = 0 for the Δ the lower bound reports (|λ| = the bound)."""
    rng = np.random.default_rng(4)
    m = _complex(rng, 4, 4)
    structure = (R, R, R, C)
    low = mu_lower(m, structure)
    delta = np.asarray(low.scaling)
    assert np.all(np.abs(delta) <= 1 + 1e-12) and np.all(np.abs(delta[:3].imag) == 0)
    lam = np.linalg.eigvals(m * delta[None, :])
    k = int(np.argmin(np.abs(np.abs(lam) - low.value)))
    assert abs(lam[k].imag) <= 1e-8 * low.value
    assert abs(np.linalg.det(np.eye(4) - m * (delta / lam[k].real)[None, :])) < 1e-8
