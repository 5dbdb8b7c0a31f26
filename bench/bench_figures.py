"""Benchmark of the report's figures: CPU time of one frequency-response figure to PNG.

A Fig. 16-like figure (three log-x axes sharing x, H1/H2 and a model per curve, the minor
grid) through :func:`kneesea.app.figures.png_bytes` (minor ticks as two lines per axis); the
anchor is the same figure with matplotlib's own minor ticks (so the ratio is the speed-up of
:func:`kneesea.app.minor_ticks.minor_ticks_as_lines`; the images are the same). CPU time
(``time.process_time``), the median of 5: less sensitive than wall time to the shared machine.
"""

from __future__ import annotations

import io
import time
from collections.abc import Callable

import numpy as np
from run import record
from scipy import signal

from kneesea.app.figures import frf_figure, png_bytes
from kneesea.identification import FRFSettings, estimate_frf

__all__ = ["run"]

RATE = 200.0


def _figure() -> object:
    rng = np.random.default_rng(0)
    b, a = signal.butter(2, 6.0, fs=RATE)
    f = np.geomspace(0.01, 10.0, 3000)
    _, h = signal.freqz(b, a, worN=f, fs=RATE)
    curves, models = [], []
    for gain in (5.0, 10.0, 15.0):
        x = rng.standard_normal(40_000)
        y = -gain * signal.lfilter(b, a, x) + 0.05 * rng.standard_normal(x.size)
        curves.append(
            (f"b_v = {gain:g}", estimate_frf(x, y, RATE, FRFSettings(segment_length=1024)))
        )
        models.append((f"b_v = {gain:g} (linear)", f, -gain * h))
    return frf_figure(curves, max_frequency_hz=8.0, models=models, model_of=[0, 1, 2])


def _cpu(render: Callable[[object], bytes], repeat: int = 5) -> float:
    times = []
    for _ in range(repeat):
        fig = _figure()
        t0 = time.process_time()
        render(fig)
        times.append(time.process_time() - t0)
    times.sort()
    return times[len(times) // 2]


def _matplotlib_minor_ticks(fig: object) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=96)  # type: ignore[attr-defined]
    return buf.getvalue()


def run() -> list[dict]:
    """The records."""
    png_bytes(_figure())  # warm-up: imports, fonts, mathtext
    ours = _cpu(png_bytes)  # type: ignore[arg-type]
    theirs = _cpu(_matplotlib_minor_ticks)
    return [record("report.frf_figure_png_cpu", ours, "s", theirs)]
