"""Bounds of the structured singular value μ for scalar real and complex uncertainty blocks.

For a complex matrix M (n × n) and the structure Δ = diag(δ_1, …, δ_n), each δ_i a real or a
complex scalar,

    μ_Δ(M) = 1 / min{ σ̄(Δ) : Δ in the structure, det(I − M Δ) = 0 }

(0 if no Δ makes I − MΔ singular): the loop of M and Δ is stable for every structured Δ with
max |δ_i| < 1/μ. Two bounds bracket it:

* **upper** (:func:`mu_upper`): min over positive diagonal D of σ̄(D M D⁻¹) — D commutes with
  every structured Δ, so σ̄(D M D⁻¹) < 1/‖Δ‖ rules out det(I − MΔ) = 0 by the small-gain
  theorem. It treats real blocks as complex (a real δ is a complex one with its phase fixed),
  so for a mixed structure it is conservative; it is exact for one full block, a diagonal M
  and a rank-one M with complex blocks (tests). D starts from the Perron balancing of |M| and
  is refined by BFGS on log d (σ̄(e^L M e^−L) is convex in L; its gradient from the singular
  vectors).
* **lower** (:func:`mu_lower`): ρ_R(MΔ) for Δ on a grid of the unit ball of the structure —
  real δ_i at its vertices ±1, complex δ_i = e^(jφ) on a grid of phases. ρ_R is the largest |λ| of
  the *real* eigenvalues λ of MΔ (λ real means det(I − MΔ/λ) = 0 with Δ/λ in the structure,
  so μ ≥ |λ|). With complex blocks an eigenvalue is real only on a curve, found where its
  imaginary part changes sign between grid phases and refined (regula falsi) — along the
  phase of the first complex block, any others at phase 0; with complex blocks only, every
  ρ(MΔ) counts (a common phase rotates λ onto the real axis) and the phases are searched one
  block at a time. With real blocks only and a complex M (no vertex with a real eigenvalue)
  it finds nothing and says 0: valid, useless — give such a structure a complex block.

Examples
--------
>>> import numpy as np
>>> m = np.array([[0.5, 2.0], [0.0, 0.3]])
>>> structure = (BlockKind.COMPLEX, BlockKind.COMPLEX)
>>> round(mu_upper(m, structure).value, 6), round(float(np.linalg.norm(m, 2)), 3)
(0.5, 2.082)
>>> round(mu_lower(m, structure).value, 6)
0.5
"""

from __future__ import annotations

import enum
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

__all__ = ["BlockKind", "MuBound", "mu_lower", "mu_upper"]

ComplexArray = NDArray[np.complex128]


class BlockKind(enum.Enum):
    """A scalar uncertainty block."""

    REAL = "real"
    """δ real, |δ| ≤ 1 (a parameter)."""
    COMPLEX = "complex"
    """δ complex, |δ| ≤ 1 (an unmodelled dynamic, a delay covered by a disk)."""


@dataclass(frozen=True)
class MuBound:
    """One bound of μ and what attains it.

    Attributes
    ----------
    value
        The bound (-).
    scaling
        Upper bound: the diagonal D of σ̄(D M D⁻¹) (normalised, d_0 = 1). Lower bound: the
        structured Δ (unit size) with ρ_R(MΔ) = ``value``; empty if none was found.
    """

    value: float
    scaling: tuple[complex, ...]


def _matrix(m: ArrayLike, structure: Sequence[BlockKind]) -> ComplexArray:
    a = np.asarray(m, dtype=complex)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] != len(structure):
        raise ValueError(f"M must be square with one row per block, got {a.shape}")
    return a


def _sigma(m: ComplexArray) -> float:
    return float(np.linalg.norm(m, 2))


def mu_upper(
    m: ArrayLike, structure: Sequence[BlockKind], *, start: Sequence[float] | None = None
) -> MuBound:
    """min over positive diagonal D of σ̄(D M D⁻¹) (module docstring).

    ``start``: log d_1 … log d_{n−1} to start from (e.g. the previous frequency's), else the
    Perron balancing of |M|.
    """
    a = _matrix(m, structure)
    n = a.shape[0]
    if n == 1:
        return MuBound(abs(complex(a[0, 0])), (1.0,))

    def scaled(logd: NDArray[np.float64]) -> ComplexArray:
        d = np.exp(np.concatenate(([0.0], logd)))
        return np.asarray(d[:, None] * a / d[None, :])

    def cost(logd: NDArray[np.float64]) -> float:
        return math.log(max(_sigma(scaled(logd)), 1e-300))

    def cost_and_gradient(logd: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        # A = e^L M e^−L, Av = σu, uᴴA = σvᴴ: ∂ log σ / ∂L_i = |u_i|² − |v_i|²
        u, sv, vh = np.linalg.svd(scaled(logd))
        grad = np.abs(u[:, 0]) ** 2 - np.abs(vh[0, :]) ** 2
        return math.log(max(float(sv[0]), 1e-300)), np.asarray(grad[1:])

    candidates = [np.zeros(n - 1), _perron(a)]
    if start is not None and len(start) == n - 1:
        candidates.append(np.asarray(start, dtype=float))
    x0 = min(candidates, key=cost)
    res = scipy.optimize.minimize(
        cost_and_gradient, x0, jac=True, method="BFGS", options={"gtol": 1e-7}
    )
    best = res.x if res.fun < cost(x0) else x0
    d = np.exp(np.concatenate(([0.0], best)))
    return MuBound(_sigma(scaled(best)), tuple(complex(x) for x in d))


def _perron(a: ComplexArray) -> NDArray[np.float64]:
    """log d of the Perron scaling of |M|: d_i = sqrt(y_i/x_i), x and y its Perron vectors."""
    b = np.abs(a) + 1e-12 * max(1e-300, float(np.abs(a).max()))  # irreducible
    w, v = np.linalg.eig(b)
    wl, vl = np.linalg.eig(b.T)
    x = np.abs(v[:, int(np.argmax(w.real))])
    y = np.abs(vl[:, int(np.argmax(wl.real))])
    logd = 0.5 * (np.log(y + 1e-300) - np.log(x + 1e-300))
    return np.asarray(logd[1:] - logd[0])


def mu_lower(m: ArrayLike, structure: Sequence[BlockKind], *, phases: int = 48) -> MuBound:
    """max of ρ_R(MΔ) over a grid of the structure's unit ball (module docstring)."""
    a = _matrix(m, structure)
    real = [i for i, k in enumerate(structure) if k is BlockKind.REAL]
    cplx = [i for i, k in enumerate(structure) if k is BlockKind.COMPLEX]
    best = MuBound(0.0, ())
    levels = (-1.0, 1.0)  # the vertices
    grid = 2.0 * np.pi * np.arange(phases) / phases
    for r in itertools.product(levels, repeat=len(real)):
        if not cplx:
            delta = np.zeros(a.shape[0], dtype=complex)
            delta[real] = r
            best = _better(best, a, delta, real_only=True)
            continue
        if not real:  # complex blocks only: any eigenvalue counts
            best = _phase_ascent(best, a, cplx, grid)
            continue
        # mixed: real eigenvalues along the phase of the first complex block (the others at
        # phase 0), where Im λ changes sign
        best = _along_phase(best, a, real, r, cplx, [0.0] * (len(cplx) - 1), grid)
    return best


def _phase_ascent(
    best: MuBound, a: ComplexArray, cplx: list[int], grid: NDArray[np.float64], sweeps: int = 4
) -> MuBound:
    """ρ(MΔ) over the phases of complex blocks, one block at a time on the grid (a local
    search: every ρ it meets is a lower bound)."""
    phases = np.zeros(len(cplx))
    for _ in range(sweeps):
        for b in range(1, len(cplx)):  # the first block's phase is a common rotation
            trial = np.repeat(phases[None, :], len(grid), axis=0)
            trial[:, b] = grid
            deltas = np.zeros((len(grid), a.shape[0]), dtype=complex)
            deltas[:, cplx] = np.exp(1j * trial)
            rho = np.max(np.abs(np.linalg.eigvals(a[None, :, :] * deltas[:, None, :])), axis=1)
            phases[b] = grid[int(np.argmax(rho))]
    delta = np.zeros(a.shape[0], dtype=complex)
    delta[cplx] = np.exp(1j * phases)
    return _better(best, a, delta, real_only=False)


def _delta(
    n: int, real: list[int], r: Sequence[float], cplx: list[int], phases: NDArray[np.float64]
) -> ComplexArray:
    delta = np.zeros(n, dtype=complex)
    delta[real] = r
    delta[cplx] = np.exp(1j * phases)
    return delta


def _along_phase(
    best: MuBound,
    a: ComplexArray,
    real: list[int],
    r: Sequence[float],
    cplx: list[int],
    others: Sequence[float],
    grid: NDArray[np.float64],
) -> MuBound:
    n = a.shape[0]

    def delta(phi: float) -> ComplexArray:
        return _delta(n, real, r, cplx, np.concatenate(([phi], others)))

    stack = np.array([a * delta(phi)[None, :] for phi in grid])
    lam = np.linalg.eigvals(stack)  # (phases, n)
    # an eigenvalue crosses the real axis between two grid phases: the count of eigenvalues
    # above the axis changes, or one lies on it
    above = np.sum(lam.imag > 0.0, axis=1)
    on = np.any(np.abs(lam.imag) <= 1e-12 * np.maximum(np.abs(lam), 1e-300), axis=1)
    step = 2.0 * np.pi / len(grid)
    for j in range(len(grid)):
        if on[j]:
            best = _better(best, a, delta(float(grid[j])), real_only=True)
        j2 = (j + 1) % len(grid)
        if above[j] == above[j2]:
            continue
        # each eigenvalue at grid[j] whose imaginary part has the other sign at its nearest
        # neighbour at grid[j + 1] crosses the axis: follow it there by the Illinois method
        for lam0 in lam[j]:
            lam1 = lam[j2][np.argmin(np.abs(lam[j2] - lam0))]
            # (a crossing far below the best so far cannot beat it: not followed)
            if lam0.imag * lam1.imag < 0.0 and max(abs(lam0), abs(lam1)) > 0.9 * best.value:
                phi = _real_crossing(a, delta, float(grid[j]), step, complex(lam0), complex(lam1))
                best = _better(best, a, delta(phi), real_only=True)
    return best


def _real_crossing(
    a: ComplexArray,
    delta: Callable[[float], ComplexArray],
    lo: float,
    step: float,
    lam_lo: complex,
    lam_hi: complex,
) -> float:
    """The phase in [lo, lo + step] where the eigenvalue followed from ``lam_lo`` to
    ``lam_hi`` is real (Illinois regula falsi on its imaginary part)."""
    hi = lo + step
    f_lo, f_hi = lam_lo.imag, lam_hi.imag
    track = lam_lo
    phi = lo
    for _ in range(20):
        phi = hi - f_hi * (hi - lo) / (f_hi - f_lo)
        lam = np.linalg.eigvals(a * delta(phi)[None, :])
        track = complex(lam[np.argmin(np.abs(lam - track))])
        f = track.imag
        if abs(f) <= 1e-11 * max(abs(track), 1e-300):
            break
        if f * f_hi < 0.0:
            lo, f_lo = hi, f_hi
        else:
            f_lo *= 0.5
        hi, f_hi = phi, f
    return phi


def _better(best: MuBound, a: ComplexArray, delta: ComplexArray, *, real_only: bool) -> MuBound:
    lam = np.linalg.eigvals(a * delta[None, :])
    if real_only:
        mag = np.abs(lam)
        lam = lam[np.abs(lam.imag) <= 1e-9 * np.maximum(mag, 1e-300)]
    if lam.size == 0:
        return best
    value = float(np.max(np.abs(lam)))
    return MuBound(value, tuple(complex(x) for x in delta)) if value > best.value else best
