"""The report's frequency-response figure reads well (issue 13, item 7): every phase curve on
one branch without ±360° jumps, the legend beside the axes (never over the data), and each
computed model in the colour of the measurement it models."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import to_rgba
from scipy import signal

from kneesea.app.figures import frf_figure, png_bytes
from kneesea.identification import FRFSettings, estimate_frf

RATE = 200.0


def _damping_like(gain: float, seed: int) -> tuple[object, np.ndarray, np.ndarray]:
    """τ = −b θ̇ through a lag: a phase that sits at ±180°, where a wrapped phase jumps."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(40_000)
    b, a = signal.butter(2, 6.0, fs=RATE)
    y = -gain * signal.lfilter(b, a, x) + 0.05 * rng.standard_normal(x.size)
    frf = estimate_frf(x, y, RATE, FRFSettings(segment_length=1024))
    f = np.linspace(0.05, 10.0, 200)
    _, h = signal.freqz(b, a, worN=f, fs=RATE)
    return frf, f, -gain * h


def test_phases_on_one_branch_legend_beside_models_in_their_curves_colour() -> None:
    curves, models = [], []
    for k, gain in enumerate((5.0, 10.0, 15.0)):
        frf, f, h = _damping_like(gain, k)
        curves.append((f"b_v = {gain:g}", frf))
        models.append((f"b_v = {gain:g} (linear)", f, h))
    fig = frf_figure(curves, max_frequency_hz=10.0, models=models, model_of=[0, 1, 2])
    png_bytes(fig)  # lay the figure out as the report does
    ax_m, ax_p, _ = fig.axes[:3]
    phases = [line.get_ydata() for line in ax_p.get_lines()]
    assert len(phases) == 9  # H1, H2 of three curves, three models
    for ph in phases:
        ph = np.asarray(ph, dtype=float)
        assert np.max(np.abs(np.diff(ph))) < 90.0  # unwrapped: no ±360° jump
    means = [float(np.mean(np.asarray(ph, dtype=float))) for ph in phases]
    assert max(means) - min(means) < 90.0  # one branch for all (near ±180° here)
    # the legend lies outside every axes
    renderer = fig.canvas.get_renderer()
    legend = ax_m.get_legend().get_window_extent(renderer)
    for ax in fig.axes[:3]:
        assert not legend.overlaps(ax.get_window_extent(renderer))
    # a model takes the colour of its measurement (dotted), not one black for all
    lines = ax_m.get_lines()
    solid = {line.get_label(): to_rgba(line.get_color()) for line in lines if line.get_ls() == "-"}
    dotted = {line.get_label(): to_rgba(line.get_color()) for line in lines if line.get_ls() == ":"}
    for label, colour in solid.items():
        assert dotted[f"{label} (linear)"] == colour
    assert len(set(dotted.values())) == 3
