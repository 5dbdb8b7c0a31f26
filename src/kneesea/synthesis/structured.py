"""Robust stability of a torque loop against several parameters at once: the structured
singular value μ of the SEA loop with k_s, J_eq, the drive's velocity-loop k_p and k_i
(real) and the PC → drive delay (complex) uncertain together.

The uncertain loop as M–Δ
-------------------------
Each uncertain parameter enters the actuator of eq. (12) once (output locked, θ_l = 0):

* k_s = k_s0 (1 + r_k δ_k): τ_s = k_s0 θ_ww + w_k, z_k = r_k k_s0 θ_ww;
* J_eq = J_0 (1 + r_J δ_J): J_0 ω̇ = T − w_J, z_J = r_J J_0 ω̇ (T the net torque on the rotor);
* k_p = k_p0 (1 + r_p δ_p), k_i = k_i0 (1 + r_i δ_i): the drive's current
  i = k_p0 e + k_i0 q + w_p + w_i, z_p = r_p k_p0 e, z_i = r_i k_i0 q (e = ω_m^d − N ω_ww,
  q = ∫e);
* the delay d = d_0 + Δd, |Δd| ≤ r_d samples: z^(−Δd) lies in the disk 1 + W δ_d,
  |δ_d| ≤ 1, W(ω) = 2 sin(min(r_d ω T, π)/2) — a complex block covering the real delays
  (conservative: the disk holds more than the r_d-sample arcs);

with w = δ z for each, the loop from w to z is M(jω) (5 × 5), and the loop is stable for every
perturbation of the ranges if the nominal loop is and μ(M(jω)) < 1 at every ω
(:mod:`kneesea.control.mu`; the upper bound treats the real blocks as complex, so it is
conservative; the gridded lower bound is a perturbation inside the structure that
destabilises the loop once scaled by 1/μ_lower).

The digital parts — the controller K(z), the torque filter F(z), the delay, the sampler and
zero-order hold — are taken at z = e^(jωT) with the hold as (1 − e^(−jωT))/(jωT), the
fundamental of the sampled loop, without the aliased terms. How good that is for a given loop is
measured, not assumed: ``model_error`` is max over ω of |L_h − L|/|1 + L|, L the exact loop
gain of :mod:`kneesea.synthesis.general_loop` (ZOH-exact for a locked output) and L_h the
same loop gain of this model; it is small (a few per cent) when the loop's dynamics are well
below the Nyquist frequency.

Friction, backlash, the current limit and the encoders' quantisation are not linear and are
not in μ; the wearer (output locked here) neither. The Monte Carlo
(:mod:`kneesea.experiments.robustness`) has them all.

Examples
--------
>>> from kneesea.model.params import paper_control_loop
>>> from kneesea.synthesis.baselines import tune_pi
>>> from kneesea.synthesis.controllers import ControllerKind, from_design
>>> pi = from_design(tune_pi(3), ControllerKind.PI, paper_control_loop())
>>> r = structured_mu(pi, UncertaintyRadii(0.2, 0.2, 0.3, 0.3, 1.0), points=40)
>>> r.peak_lower <= r.peak_upper, r.model_error < 0.1
(True, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kneesea.control.filters import butterworth_lowpass
from kneesea.control.mu import BlockKind, mu_lower, mu_upper
from kneesea.synthesis.controllers import TorqueController
from kneesea.synthesis.general_loop import IN_TAU_F, IN_THETA_WW, actuator_model, closed_loop

__all__ = ["PARAMETERS", "STRUCTURE", "StructuredMu", "UncertaintyRadii", "structured_mu"]

PARAMETERS = ("stiffness", "inertia", "kp", "ki", "delay")
"""The blocks of Δ, in order."""
STRUCTURE = (BlockKind.REAL, BlockKind.REAL, BlockKind.REAL, BlockKind.REAL, BlockKind.COMPLEX)
LOWER_AT = 6
"""Frequencies (the highest of the upper bound) at which the lower bound is computed."""


@dataclass(frozen=True)
class UncertaintyRadii:
    """Half-widths of the uncertain parameters around the nominal the controller was tuned for.

    Attributes
    ----------
    stiffness, inertia, kp, ki
        Relative (−): k_s ∈ k_s0 (1 ± stiffness), and so on.
    delay_samples
        Largest change of the PC → drive delay (samples) either way.
    """

    stiffness: float
    inertia: float
    kp: float
    ki: float
    delay_samples: float

    def __post_init__(self) -> None:
        for name in ("stiffness", "inertia", "kp", "ki"):
            v = getattr(self, name)
            if not 0.0 <= v < 1.0:
                raise ValueError(f"UncertaintyRadii.{name} = {v!r}: must lie in [0, 1)")
        if not self.delay_samples >= 0.0:
            raise ValueError(f"UncertaintyRadii.delay_samples = {self.delay_samples!r}: >= 0")


@dataclass(frozen=True)
class StructuredMu:
    """μ of one controller's loop over frequency (module docstring).

    Attributes
    ----------
    radii
        The ranges Δ is normalised to.
    frequencies_hz, upper
        The grid and the upper bound on it.
    peak_upper, peak_upper_hz
        Its maximum and where: the loop is guaranteed stable for every perturbation of
        ``1/peak_upper`` times the ranges (``guaranteed``: the whole ranges).
    peak_lower, peak_lower_hz
        The largest lower bound (at the :data:`LOWER_AT` highest frequencies of the upper):
        a perturbation of ``1/peak_lower`` times the ranges destabilises the linear loop
        (``destabilised``: one inside the ranges).
    destabilising_factors
        That perturbation, as factors on k_s, J_eq, k_p, k_i and |z^(−Δd) − 1| of the delay
        disk (empty if none was found).
    nominal_stable
        The exact sampled nominal loop is stable (μ means nothing otherwise).
    model_error
        max |L_h − L|/|1 + L| over the grid (module docstring).
    """

    radii: UncertaintyRadii
    frequencies_hz: tuple[float, ...]
    upper: tuple[float, ...]
    peak_upper: float
    peak_upper_hz: float
    peak_lower: float
    peak_lower_hz: float
    destabilising_factors: dict[str, float]
    nominal_stable: bool
    model_error: float
    guaranteed: bool
    """Every perturbation of the ranges keeps the linear loop stable (nominal stable and
    peak_upper < 1)."""
    destabilised: bool
    """A perturbation inside the ranges makes the linear loop unstable (peak_lower ≥ 1, or
    the nominal loop unstable)."""
    stability_margin: float
    """1/peak_upper: the fraction of the ranges guaranteed."""


def _hybrid(
    tc: TorqueController, radii: UncertaintyRadii, f: NDArray[np.float64]
) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """M(jω) (nf, 5, 5) and the nominal loop gain L_h (nf,) of the model."""
    p, lp = tc.plant_params, tc.loop
    n, kt, ks = p.gear_ratio, p.torque_constant_nm_per_a, p.spring_stiffness_nm_per_rad
    j, b, kp, ki = (
        p.equivalent_inertia_kg_m2,
        p.equivalent_damping_nm_s_per_rad,
        p.kp_a_s_per_rad,
        p.ki_a_per_rad,
    )
    g = lp.velocity_unit.loop_gain
    dt = lp.sample_time_s
    kf = tc.controller.frequency_response(f)[:, 0, :]
    k_tau, k_th = kf[:, IN_TAU_F], kf[:, IN_THETA_WW]
    filt = butterworth_lowpass(lp.torque_filter_cutoff_hz, lp.rate_hz, lp.torque_filter_order)
    fz = filt.frequency_response(f)[:, 0, 0]
    w = 2.0 * np.pi * f
    s = 1j * w
    zinv = np.exp(-s * dt)
    hold = (1.0 - zinv) / (s * dt)
    act = g * hold * zinv**lp.delay_samples  # u_K (+ w_d) → the drive's set-point
    wd = 2.0 * np.sin(np.minimum(radii.delay_samples * w * dt, np.pi) / 2.0)
    m = np.zeros((f.size, 5, 5), dtype=complex)
    lh = np.zeros(f.size, dtype=complex)
    # unknowns x = [θ, q, i, τ_s, w_d, u_K]; A x = B w; z = C x
    for idx in range(f.size):
        si = s[idx]
        a = np.zeros((6, 6), dtype=complex)
        bw = np.zeros((6, 5), dtype=complex)
        # J s² θ + B s θ + τ_s − N k_t i + w_J = 0
        a[0, 0], a[0, 3], a[0, 2] = j * si**2 + b * si, 1.0, -n * kt
        bw[0, 1] = -1.0
        # s q − w_d + N s θ = 0
        a[1, 1], a[1, 4], a[1, 0] = si, -1.0, n * si
        # i − k_p (w_d − N s θ) − k_i q = w_p + w_i
        a[2, 2], a[2, 4], a[2, 0], a[2, 1] = 1.0, -kp, kp * n * si, -ki
        bw[2, 2] = bw[2, 3] = 1.0
        # τ_s − k_s θ = w_k
        a[3, 3], a[3, 0] = 1.0, -ks
        bw[3, 0] = 1.0
        # u_K − K_τ F τ_s − K_θ θ = 0
        a[5, 5], a[5, 3], a[5, 0] = 1.0, -k_tau[idx] * fz[idx], -k_th[idx]
        # w_d − act (u_K + w_dly) = 0
        a[4, 4], a[4, 5] = 1.0, -act[idx]
        bw[4, 4] = act[idx]
        c = np.zeros((5, 6), dtype=complex)
        c[0, 0] = radii.stiffness * ks  # z_k
        c[1, 0] = radii.inertia * j * si**2  # z_J = r_J J ω̇
        c[2, 4], c[2, 0] = radii.kp * kp, -radii.kp * kp * n * si  # z_p = r_p k_p e
        c[3, 1] = radii.ki * ki  # z_i
        c[4, 5] = wd[idx]  # z_d = W u_K
        # z_J's feedthrough: J_0 s² θ already net of w_J, so z_J = r_J J_0 s² θ exactly
        m[idx] = c @ np.linalg.solve(a, bw)
        # nominal loop broken at u_K: u_in → w_d = act u_in → θ → u_K; L = −u_K / u_in
        cs = kp + ki / si
        theta = n * kt * cs / (j * si**2 + b * si + ks + n * n * kt * cs * si)
        lh[idx] = -act[idx] * theta * (k_tau[idx] * fz[idx] * ks + k_th[idx])
    return m, lh


def structured_mu(
    tc: TorqueController, radii: UncertaintyRadii, *, points: int = 150
) -> StructuredMu:
    """μ bounds of ``tc``'s loop against ``radii`` on ``points`` frequencies (0.05 Hz to
    just below Nyquist, log-spaced)."""
    lp = tc.loop
    f = np.logspace(math.log10(0.05), math.log10(0.5 * lp.rate_hz * 0.98), points)
    m, lh = _hybrid(tc, radii, f)
    act = actuator_model(tc.plant_params, lp)
    opened = closed_loop(act, tc.controller, open_loop=True).system
    ld = -opened.frequency_response(f)[:, 1, 0]
    err = float(np.max(np.abs(lh - ld) / np.abs(1.0 + ld)))
    upper: list[float] = []
    start = None
    for mk in m:
        ub = mu_upper(mk, STRUCTURE, start=start)
        d = np.abs(np.asarray(ub.scaling))
        start = list(np.log(d[1:] / d[0]))
        upper.append(ub.value)
    top = np.argsort(upper)[::-1][:LOWER_AT]
    lower, lower_hz, factors = 0.0, math.nan, {}
    for k in top:
        lb = mu_lower(m[k], STRUCTURE)
        if lb.value > lower and lb.scaling:
            lower, lower_hz = lb.value, float(f[k])
            dl = _signed(m[k], lb.scaling, lb.value)  # det(I − M Δ/λ) = 0, |λ| = μ_lower
            rel = (radii.stiffness, radii.inertia, radii.kp, radii.ki)
            factors = {PARAMETERS[i]: float(1.0 + rel[i] * dl[i].real) for i in range(4)}
            factors["delay_disk"] = float(abs(dl[4]))
    i_up = int(np.argmax(upper))
    peak, nominal = float(upper[i_up]), bool(tc.analysis.stable)
    return StructuredMu(
        radii=radii,
        frequencies_hz=tuple(float(x) for x in f),
        upper=tuple(upper),
        peak_upper=peak,
        peak_upper_hz=float(f[i_up]),
        peak_lower=lower,
        peak_lower_hz=lower_hz,
        destabilising_factors=factors,
        nominal_stable=nominal,
        model_error=err,
        guaranteed=nominal and peak < 1.0,
        destabilised=(not nominal) or lower >= 1.0,
        stability_margin=math.inf if peak == 0.0 else 1.0 / peak,
    )


def _signed(m: NDArray[np.complex128], delta: tuple[complex, ...], mu: float) -> list[complex]:
    """Δ/λ for the real eigenvalue λ = ±mu of MΔ: the perturbation with det(I − M Δ/λ) = 0."""
    dv = np.asarray(delta)
    lam = np.linalg.eigvals(m * dv[None, :])
    k = int(np.argmin(np.abs(np.abs(lam) - mu) + np.abs(lam.imag)))
    return list(dv / lam[k].real)
