"""Figures of the report and of ``kneesea identify``, with matplotlib's object API.

Figures are built on :class:`matplotlib.figure.Figure` directly (no pyplot, no global
backend state), so they can be made in worker processes and tests. :func:`png_base64` turns a
figure into the inline ``data:`` URI the self-contained HTML report embeds.
"""

from __future__ import annotations

import base64
import io
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.legend import Legend

    from kneesea.identification import FRFEstimate

__all__ = [
    "TimeSeriesPanel",
    "figure_legend",
    "frf_figure",
    "legend_beside",
    "math_label",
    "new_figure",
    "on_branch",
    "png_base64",
    "save_png",
    "time_series_figure",
    "unwrapped_phase_deg",
]


_GREEK = {"τ": r"\tau", "θ": r"\theta", "σ": r"\sigma", "γ": r"\gamma", "ω": r"\omega"}
_GREEK.update({"δ": r"\delta"})
_SYMBOL = re.compile(
    r"(?<![\w$\\])([A-Za-zτθσγωδ])(\u0307?)"  # a one-letter symbol, perhaps dotted (θ̇)
    r"(?:_([A-Za-z0-9]{1,2})(?:\^([A-Za-z0-9]{1,2}))?|\^([A-Za-z0-9]{1,2}))"
    r"(?![\w])"
)


def _math(m: re.Match[str]) -> str:
    base = _GREEK.get(m.group(1), m.group(1))
    if m.group(2):
        base = rf"\dot{{{base}}}"
    sub, sup = m.group(3), m.group(4) or m.group(5)
    return "$" + base + (f"_{{{sub}}}" if sub else "") + (f"^{{{sup}}}" if sup else "") + "$"


def math_label(text: str) -> str:
    r"""``text`` with its symbols' subscripts and superscripts as mathtext (``τ_l^d`` →
    ``$\tau_{l}^{d}$``), for axis labels, titles and legends; words with an underscore
    (``as_built``) are left alone.

    >>> print(math_label("|τ_l/τ_l^d| (dB)"))
    |$\tau_{l}$/$\tau_{l}^{d}$| (dB)
    >>> print(math_label("b_v = 5 N m s/rad, spring 1, as_built"))
    $b_{v}$ = 5 N m s/rad, spring 1, as_built
    >>> print(math_label("|τ_l/θ̇_l|"))
    |$\tau_{l}$/$\dot{\theta}_{l}$|
    """
    return _SYMBOL.sub(_math, text)


def new_figure(width_in: float = 7.0, height_in: float = 4.5) -> Figure:
    """A figure with an Agg canvas attached (no pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def legend_beside(ax: Axes, **kwargs: Any) -> Legend:
    """The legend of ``ax`` beside it, its top at the axes' top right (never over the data;
    the constrained layout makes room for it). ``kwargs`` go to :meth:`Axes.legend`."""
    where: dict[str, Any] = {
        "fontsize": "small",
        "loc": "upper left",
        "bbox_to_anchor": (1.01, 1.0),
        "borderaxespad": 0.0,
    }
    return ax.legend(**(where | kwargs))


def figure_legend(
    fig: Figure,
    *,
    extra: Sequence[tuple[Artist, str]] = (),
    loc: str = "outside right upper",
    **kwargs: Any,
) -> Legend | None:
    """One legend for all the axes of ``fig``, outside them (never over the data): each label
    of their artists once, in the order drawn, then ``extra`` (handle, label) pairs, e.g. a
    line style that means the same in every panel. ``loc`` is one of matplotlib's
    ``"outside …"`` places; ``None`` when nothing is labelled."""
    handles: dict[str, Artist] = {}
    for ax in fig.axes:
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(label, h)
    for h, label in extra:
        handles.setdefault(label, h)
    if not handles:
        return None
    kw: dict[str, Any] = {"fontsize": "small", "loc": loc} | kwargs
    return fig.legend(handles=list(handles.values()), labels=list(handles), **kw)


def png_bytes(fig: Figure, dpi: int = 96) -> bytes:
    """The figure as PNG bytes (its minor ticks drawn the cheap way, same image:
    :func:`kneesea.app.minor_ticks.minor_ticks_as_lines`)."""
    from kneesea.app.minor_ticks import minor_ticks_as_lines

    minor_ticks_as_lines(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def png_base64(fig: Figure, dpi: int = 96) -> str:
    """A ``data:image/png;base64,...`` URI of the figure."""
    return "data:image/png;base64," + base64.b64encode(png_bytes(fig, dpi)).decode("ascii")


def save_png(fig: Figure, path: Path, dpi: int = 120) -> None:
    """Write the figure to ``path`` as PNG (atomically: what was there stays on a failure)."""
    from kneesea.model.files import write_bytes_atomic

    write_bytes_atomic(path, png_bytes(fig, dpi), what="PNG figure")


def frf_figure(
    curves: Sequence[tuple[str, FRFEstimate]],
    *,
    title: str = "",
    max_frequency_hz: float | None = None,
    bandwidths: Sequence[float] | None = None,
    magnitude_label: str = "|H| (dB)",
    show_h2: bool = True,
    models: Sequence[tuple[str, np.ndarray, np.ndarray]] = (),
    model_of: Sequence[int] = (),
) -> Figure:
    """Bode magnitude and phase of H1 (solid) and H2 (dashed), and the coherence.

    Parameters
    ----------
    curves
        (label, estimate) pairs, one colour each.
    max_frequency_hz
        Upper limit of the frequency axis (default: Nyquist).
    bandwidths
        One bandwidth per curve (Hz, NaN for none), marked on the magnitude plot.
    models
        (label, frequency_hz, complex response) of computed curves to overlay (dotted).
    model_of
        For each model, the index of the curve it models: it is drawn in that curve's colour
        (black without).
    """
    from kneesea.identification import Estimator

    fig = new_figure(8.2, 6.0)
    ax_m, ax_p, ax_c = fig.subplots(3, 1, sharex=True, height_ratios=(2.0, 1.3, 1.0))
    colours = [f"C{i}" for i in range(10)]
    branch: float | None = None  # the first curve's mean phase: every curve on its branch
    for i, (label, frf) in enumerate(curves):
        c = colours[i % 10]
        f = frf.frequency_hz
        keep = f > 0
        if max_frequency_hz is not None:
            keep &= f <= max_frequency_hz
        ax_m.semilogx(
            f[keep], frf.magnitude_db(Estimator.H1)[keep], color=c, label=math_label(label)
        )
        ph1 = unwrapped_phase_deg(np.exp(1j * np.radians(frf.phase_deg(Estimator.H1)[keep])))
        if branch is None and ph1.size:
            branch = float(np.mean(ph1))
        ph1 = on_branch(ph1, branch)
        ax_p.semilogx(f[keep], ph1, color=c)
        if show_h2:
            ph2 = unwrapped_phase_deg(np.exp(1j * np.radians(frf.phase_deg(Estimator.H2)[keep])))
            ax_m.semilogx(f[keep], frf.magnitude_db(Estimator.H2)[keep], color=c, ls="--", lw=0.8)
            ax_p.semilogx(
                f[keep],
                on_branch(ph2, float(np.mean(ph1)) if ph1.size else None),
                color=c,
                ls="--",
                lw=0.8,
            )
        ax_c.semilogx(f[keep], frf.coherence[keep], color=c)
        if bandwidths is not None and i < len(bandwidths) and np.isfinite(bandwidths[i]):
            ax_m.axvline(bandwidths[i], color=c, ls=":", lw=1.0)
    for j, (label, f, h) in enumerate(models):
        keep = f > 0
        mc = colours[model_of[j] % 10] if j < len(model_of) else "k"
        ax_m.semilogx(
            f[keep],
            20 * np.log10(np.abs(h[keep])),
            color=mc,
            ls=":",
            lw=1.2,
            label=math_label(label),
        )
        ph = unwrapped_phase_deg(h[keep])
        if branch is None and ph.size:
            branch = float(np.mean(ph))
        ax_p.semilogx(f[keep], on_branch(ph, branch), color=mc, ls=":", lw=1.2)
    ax_m.set_ylabel(math_label(magnitude_label))
    ax_p.set_ylabel("phase (deg)")
    ax_c.set_ylabel("coherence")
    ax_c.set_ylim(0.0, 1.05)
    ax_c.set_xlabel("frequency (Hz)")
    for ax in (ax_m, ax_p, ax_c):
        ax.grid(True, which="both", lw=0.3)
    if title:
        ax_m.set_title(math_label(title))
    if curves or models:
        legend_beside(
            ax_m, title="H1 solid, H2 dashed" if show_h2 else None, title_fontsize="x-small"
        )
    return fig


def unwrapped_phase_deg(h: np.ndarray) -> np.ndarray:
    """The phase of a complex response (deg), unwrapped along frequency (no ±360° jumps).

    >>> unwrapped_phase_deg(np.exp(1j * np.radians([170.0, 179.0, -178.0]))).round(1).tolist()
    [170.0, 179.0, 182.0]
    """
    return np.degrees(np.unwrap(np.angle(np.asarray(h, dtype=complex))))


def on_branch(phase_deg: np.ndarray, centre_deg: float | None) -> np.ndarray:
    """``phase_deg`` shifted by a whole number of turns so its mean is nearest ``centre_deg``
    (itself taken into (−180°, 180°]); unchanged centre when ``centre_deg`` is None.

    >>> on_branch(np.array([-185.0, -175.0]), None).tolist()
    [175.0, 185.0]
    >>> on_branch(np.array([-185.0, -175.0]), 170.0).tolist()
    [175.0, 185.0]
    """
    if phase_deg.size == 0:
        return phase_deg
    mean = float(np.mean(phase_deg))
    centre = mean if centre_deg is None else centre_deg
    centre = centre - 360.0 * math.ceil((centre - 180.0) / 360.0)
    return phase_deg - 360.0 * round((mean - centre) / 360.0)


class TimeSeriesPanel:
    """One panel of :func:`time_series_figure`: curves sharing a y axis."""

    def __init__(
        self,
        ylabel: str,
        curves: Sequence[tuple[str, np.ndarray, np.ndarray]],
        *,
        shade: Sequence[tuple[float, float]] = (),
    ) -> None:
        self.ylabel = ylabel
        self.curves = list(curves)
        self.shade = list(shade)

    def draw(self, ax: Axes) -> None:
        """Draw onto ``ax``."""
        for lo, hi in self.shade:
            ax.axvspan(lo, hi, color="0.9", lw=0)
        for label, t, y in self.curves:
            ax.plot(t, y, label=math_label(label), lw=1.0)
        ax.set_ylabel(math_label(self.ylabel))
        ax.grid(True, lw=0.3)
        if len(self.curves) > 1:
            legend_beside(ax)


def time_series_figure(
    panels: Sequence[TimeSeriesPanel], *, title: str = "", xlabel: str = "time (s)"
) -> Figure:
    """Stacked panels sharing the time axis."""
    fig = new_figure(7.0, 1.8 + 1.6 * len(panels))
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    for ax, panel in zip(axes, panels, strict=True):
        panel.draw(ax)
    axes[-1].set_xlabel(math_label(xlabel))
    if title:
        axes[0].set_title(math_label(title))
    return fig
