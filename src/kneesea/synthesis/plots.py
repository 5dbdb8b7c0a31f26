"""Fig. 13 (σ(S) vs γ/|W_e|, σ(KS) vs γ/|W_u|) and loop comparisons, as matplotlib Figures.

Figures are built with the object-oriented API (:class:`matplotlib.figure.Figure`, rendered
by the Agg canvas when saved), so importing or plotting never touches pyplot's global state
or a display.

For a sampled design, S and KS are those of the sampled loop on the unit circle; the bounds
are the w-plane weights at the warped frequency ν = (2/T) tan(ωT/2) — the exact image of the
problem that was solved.

Examples
--------
>>> from kneesea.synthesis.design import synthesize
>>> b = sensitivity_bounds(synthesize(spring=1))
>>> bool((b.sensitivity <= b.sensitivity_bound).all())
True
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from kneesea.model.files import save_figure
from kneesea.model.params import ControlLoopParams
from kneesea.synthesis.analysis import analyse_sampled
from kneesea.synthesis.loop import sampled_plant_blocks
from kneesea.synthesis.norms import response_function
from kneesea.synthesis.results import ControllerDesign
from kneesea.units import VelocityUnitReading

__all__ = [
    "SensitivityBounds",
    "plot_sensitivity_bounds",
    "plot_tracking_responses",
    "sensitivity_bounds",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class SensitivityBounds:
    """|S|, |KS| and their bounds γ/|W_e|, γ/|W_u| on a frequency grid.

    Attributes
    ----------
    omega_rad_s
        Physical angular frequencies (rad/s).
    sensitivity, control_sensitivity
        |S| and |KS| (KS in rad/s per N m).
    sensitivity_bound, control_bound
        γ/|W_e| and γ/|W_u| (the paper's Fig. 13 curves).
    gamma
        The design's γ.
    norm_factor
        1 or √2 (:attr:`~kneesea.synthesis.mixsens.ExogenousInputs.norm_factor`): the tight
        bound is √(|W_e S|² + |W_u KS|²) ≤ γ / norm_factor.
    """

    omega_rad_s: FloatArray
    sensitivity: FloatArray
    control_sensitivity: FloatArray
    sensitivity_bound: FloatArray
    control_bound: FloatArray
    gamma: float
    norm_factor: float

    @property
    def weighted_norm(self) -> FloatArray:
        """norm_factor · √(|W_e S|² + |W_u KS|²) at each frequency (≤ γ everywhere)."""
        we = self.gamma / self.sensitivity_bound
        wu = self.gamma / self.control_bound
        return self.norm_factor * np.hypot(we * self.sensitivity, wu * self.control_sensitivity)


def sensitivity_bounds(
    design: ControllerDesign, omega_rad_s: FloatArray | None = None
) -> SensitivityBounds:
    """Fig. 13's curves for an H∞ design, on ``omega_rad_s`` (default a dense log grid).

    Raises
    ------
    ValueError
        For a design without mixed-sensitivity data (the PI).
    """
    ms = design.mixed_sensitivity
    if ms is None or ms.gamma is None:
        raise ValueError(f"design {design.name!r} has no weights (it is not an H-infinity design)")
    dt = ms.w_plane_sample_time_s
    if omega_rad_s is None:
        top = np.log10(0.999 * np.pi / dt) if dt is not None else 6.0
        omega_rad_s = np.logspace(-3, top, 3000)
    w = np.asarray(omega_rad_s, dtype=float)
    nu = w if dt is None else (2.0 / dt) * np.tan(w * dt / 2.0)
    g = response_function(ms.synthesis_plant)(nu)[:, 0, 0]
    k = response_function(design.w_plane_controller())(nu)[:, 0, 0]
    s = 1.0 / (1.0 + g * k)
    we = np.abs(ms.weights.performance.frequency_response(nu))
    wu = np.abs(ms.weights.control.frequency_response(nu))
    return SensitivityBounds(
        omega_rad_s=w,
        sensitivity=np.abs(s),
        control_sensitivity=np.abs(k * s),
        sensitivity_bound=ms.gamma / we,
        control_bound=ms.gamma / wu,
        gamma=ms.gamma,
        norm_factor=ms.inputs.norm_factor,
    )


def _db(x: FloatArray) -> FloatArray:
    return np.asarray(20.0 * np.log10(x))


def plot_sensitivity_bounds(design: ControllerDesign, path: str | Path | None = None) -> Figure:
    """Fig. 13 for ``design``; saved to ``path`` (PNG, PDF, SVG by suffix) when given."""
    b = sensitivity_bounds(design)
    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.semilogx(b.omega_rad_s, _db(b.sensitivity), label="σ(S)")
    ax1.semilogx(b.omega_rad_s, _db(b.sensitivity_bound), "--", label=r"$\gamma/|W_e|$")
    ax1.set_ylabel("magnitude (dB)")
    ax1.legend(loc="lower right")
    ax1.set_title(f"{design.name}: γ = {b.gamma:.4g}")
    ax2.semilogx(b.omega_rad_s, _db(b.control_sensitivity), label="σ(KS)")
    ax2.semilogx(b.omega_rad_s, _db(b.control_bound), "--", label=r"$\gamma/|W_u|$")
    ax2.set_xlabel("frequency (rad/s)")
    ax2.set_ylabel("magnitude (dB, rad/s per N m)")
    ax2.legend(loc="lower right")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
    if path is not None:
        save_figure(fig, path)
    return fig


def plot_tracking_responses(
    designs: Sequence[ControllerDesign],
    loop: ControlLoopParams,
    variant: VelocityUnitReading | None = None,
    path: str | Path | None = None,
) -> Figure:
    """|τ_l/τ_l^d| of the sampled loop for several designs, with their −3 dB bandwidths."""
    fig = Figure(figsize=(7.0, 4.5), layout="constrained")
    ax = fig.subplots()
    f = np.logspace(-1, np.log10(0.4999 * loop.rate_hz), 800)
    v = loop.velocity_unit if variant is None else variant
    for d in designs:
        blocks = sampled_plant_blocks(d.plant_params, loop, v)
        k = d.discrete_controller(loop.sample_time_s)
        w = 2.0 * np.pi * f
        fwd = (
            v.loop_gain
            * response_function(k)(w)[:, 0, 0]
            * response_function(blocks.delay)(w)[:, 0, 0]
            * response_function(blocks.plant)(w)[:, 0, 0]
        )
        t = fwd / (1.0 + fwd * response_function(blocks.torque_filter)(w)[:, 0, 0])
        res = analyse_sampled(d, loop, v)
        bw = "unstable" if not res.stable else f"{res.bandwidth_hz or np.nan:.3g} Hz"
        ax.semilogx(f, _db(np.abs(t)), label=f"{d.name} ({bw})")
    ax.axhline(-3.0, color="k", lw=0.8, ls=":")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(r"$|\tau_l/\tau_l^d|$ (dB)")
    ax.set_title(f"sampled loop at {loop.rate_hz:g} Hz, drive {v.value}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    if path is not None:
        save_figure(fig, path)
    return fig
