"""The controller comparison in the report: one section and a figure per quantity.

:func:`comparison_section` and :func:`comparison_figures` turn a
:class:`~kneesea.experiments.controller_comparison.Comparison` into the report's
:class:`~kneesea.app.report.ReportSection` and :class:`~kneesea.app.report.ReportFigure` s;
``kneesea compare --out DIR`` writes them as ``DIR/index.html``, and
:func:`comparison_report` puts the shipped comparison (or one in the output directory) into
``kneesea reproduce``'s report — reproduce does not rerun it (it takes longer than the whole
reproduction); the section says which run it shows.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from kneesea.app.provenance import made_by
from kneesea.app.report import ReportFigure, ReportSection

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from kneesea.experiments.controller_comparison import ComparedController, Comparison

__all__ = ["ComparisonReport", "comparison_figures", "comparison_report", "comparison_section"]

SHIPPED_NAME = "comparison.json"
"""The comparison shipped in ``kneesea/experiments/data`` (made by ``kneesea compare --out``)."""


@dataclass(frozen=True)
class ComparisonReport:
    """The comparison's part of reproduce's report (empty when there is no comparison)."""

    sections: tuple[ReportSection, ...]
    figures: tuple[ReportFigure, ...]


def comparison_report(out_dir: Path | None = None) -> ComparisonReport:
    """The section and figures of ``out_dir/comparison/comparison.json`` if there is one,
    else of the comparison shipped with kneesea; nothing if neither exists."""
    from kneesea.app.report_calibration import shipped
    from kneesea.experiments.controller_comparison import Comparison
    from kneesea.model.files import read_text

    local = None if out_dir is None else out_dir / "comparison" / SHIPPED_NAME
    if local is not None and local.is_file():
        path, where = local, f"{local} (this output directory)"
    else:
        path, where = shipped(SHIPPED_NAME), f"the run shipped with kneesea ({SHIPPED_NAME})"
        if not path.is_file():
            return ComparisonReport((), ())
    data = json.loads(read_text(path, what="controller comparison (JSON)"))
    c = Comparison.from_dict(data)
    sec = comparison_section(c)
    if "provenance" in data:
        made = made_by(data["provenance"])
    else:  # written before compare recorded its provenance: the note typed beside it
        note = data.get("made_by", {})
        at = f" at commit {note['commit']} ({note.get('date', '')})" if "commit" in note else ""
        made = f"`kneesea compare --out DIR`{at}"
    sec = ReportSection(
        sec.title,
        (
            *sec.paragraphs,
            f"Shown: {where}, made by {made}; not rerun by reproduce "
            "(`kneesea compare` recomputes it).",
        ),
        sec.items,
        sec.table,
    )
    return ComparisonReport((sec,), tuple(comparison_figures(c)))


def _f(x: float | None, digits: int = 1) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def comparison_section(c: Comparison, provenance: Mapping[str, Any] | None = None) -> ReportSection:
    """The section: what was compared, how, and a table with one row per controller; with
    ``provenance`` (:meth:`kneesea.app.provenance.Provenance.as_dict`), what made it."""
    amps = c.settings.amplitudes_nm
    head = (
        "controller",
        "spring",
        "rate (Hz)",
        "stable",
        "small-signal BW (Hz)",
        *(f"BW {a:g} N m (Hz)" for a in amps),
        "GM (dB)",
        "PM (°)",
        "max |S| (dB)",
        "b_int 1 Hz (N m s/rad)",
        "Z-width strict / wearer / simulated (N m/rad)",
    )
    rows = []
    for e in c.entries:
        zw = e.z_width
        sim = zw.check.simulated_nm_per_rad if zw.check is not None else None
        rows.append(
            (
                f"{e.kind.value} ({e.variant.value})",
                str(e.spring),
                f"{e.rate_hz:g}",
                "yes" if e.stable else "no (refused)",
                _f(e.small_signal_bandwidth_hz),
                *(_f(e.bandwidth_at(a)) for a in amps),
                _f(e.gain_margin_db),
                _f(e.phase_margin_deg, 0),
                _f(e.peak_sensitivity_db),
                _f(e.intrinsic_damping_nm_s_per_rad, 2),
                f"{_f(zw.strict_nm_per_rad, 0)} / {_f(zw.with_wearer_nm_per_rad, 0)} / "
                f"{_f(sim, 0)}",
            )
        )
    paras: tuple[str, ...] = (
        "Five torque controllers on the same actuator, each tuned by a stated rule "
        "(kneesea.synthesis.controllers) and checked stable in the sampled loop with the "
        "drive's delay and velocity-unit reading. 'paper' is the published H∞ run as built "
        "(the drive reads rad/s as rpm); the others run with the correct conversion.",
        "Bandwidth at an amplitude: nonlinear simulator, output locked, stepped sines, the "
        "frequency where the spring torque's fundamental falls below 1/√2 of the reference. "
        "The physical envelope (current, voltage, speed; an upper bound for any controller) "
        "is in the figure beside it. Z-width: largest rendered stiffness with Re Z ≥ 0 "
        "(strict), with Re Z ≥ −b_h (together with the compliant wearer's knee damping), and "
        "the largest whose free swing of the damped shank decays in simulation.",
    )
    if provenance is not None:
        paras += (f"Made by {made_by(provenance)}.",)
    return ReportSection("Torque controllers compared", paras, (), (head, *rows) if rows else ())


def _by_series(c: Comparison) -> dict[tuple[int, float], list[ComparedController]]:
    out: dict[tuple[int, float], list[ComparedController]] = {}
    for e in c.entries:
        out.setdefault((e.spring, e.rate_hz), []).append(e)
    return out


def _bars(
    entries: Sequence[ComparedController],
    title: str,
    ylabel: str,
    series: Sequence[tuple[str, Callable[[ComparedController], float | None]]],
) -> str:
    import numpy as np

    from kneesea.app.figures import legend_beside, math_label, new_figure, png_base64

    fig = new_figure(8.0, 4.0)
    ax: Axes = fig.add_subplot(1, 1, 1)
    labels = [f"{e.kind.value}, s{e.spring} {e.rate_hz:g} Hz" for e in entries]
    x = np.arange(len(labels))
    width = 0.8 / max(1, len(series))
    for i, (name, fn) in enumerate(series):
        vals = [fn(e) for e in entries]
        y = [v if v is not None and math.isfinite(v) else 0.0 for v in vals]
        ax.bar(x + (i - (len(series) - 1) / 2) * width, y, width, label=math_label(name))
    ax.set_xticks(x, labels, fontsize=6, rotation=90)  # one label per bar group, none overlap
    ax.set_ylabel(math_label(ylabel))
    ax.set_title(math_label(title))
    if len(series) > 1:
        legend_beside(ax, fontsize=7)
    return png_base64(fig)


def _bandwidth_figure(c: Comparison) -> str:
    from kneesea.app.figures import figure_legend, new_figure, png_base64

    groups = _by_series(c)
    fig = new_figure(8.0, 3.0 * max(1, math.ceil(len(groups) / 2)))
    for i, ((spring, rate), entries) in enumerate(sorted(groups.items())):
        ax: Axes = fig.add_subplot(max(1, math.ceil(len(groups) / 2)), 2, i + 1)
        amps = [b.amplitude_nm for b in entries[0].bandwidth]
        env = [b.envelope.bandwidth_hz for b in entries[0].bandwidth]
        ax.plot(amps, env, "k--", label="physical envelope")
        for e in entries:
            y = [b.bandwidth_hz if b.bandwidth_hz is not None else math.nan for b in e.bandwidth]
            ax.plot(amps, y, "o-", label=e.kind.value)
        ax.set_xlabel("amplitude (N m)")
        ax.set_ylabel("bandwidth (Hz)")
        ax.set_title(f"spring {spring}, {rate:g} Hz", fontsize=9)
    figure_legend(fig, loc="outside upper center", ncols=6)
    return png_base64(fig)


def comparison_figures(c: Comparison) -> list[ReportFigure]:
    """One figure per quantity: bandwidth vs amplitude, Z-width, damping, margins, walking."""

    def sim_zw(e: ComparedController) -> float | None:
        return e.z_width.check.simulated_nm_per_rad if e.z_width.check is not None else None

    figs = [
        ReportFigure(
            "cmp-bandwidth",
            "Torque bandwidth against amplitude",
            "Nonlinear simulator, output locked, stepped sines; dashed: the physical envelope "
            "(smallest of the current-, voltage- and speed-limited bandwidths).",
            _bandwidth_figure(c),
        ),
        ReportFigure(
            "cmp-zwidth",
            "Z-width",
            "Largest rendered stiffness: Re Z ≥ 0 (strict), Re Z ≥ −b_h (with the wearer's "
            "damping), and the largest whose damped free swing decays in simulation.",
            _bars(
                c.entries,
                "Z-width",
                "k_v (N m/rad)",
                [
                    ("strict", lambda e: e.z_width.strict_nm_per_rad),
                    ("with wearer b_h", lambda e: e.z_width.with_wearer_nm_per_rad),
                    ("simulated", sim_zw),
                ],
            ),
        ),
        ReportFigure(
            "cmp-damping",
            "Intrinsic damping",
            "Re Z(j2π·1 Hz) at zero rendered stiffness: the damping the wearer feels in "
            "zero-torque mode.",
            _bars(
                c.entries,
                "intrinsic damping at 1 Hz",
                "N m s/rad",
                [("Re Z", lambda e: e.intrinsic_damping_nm_s_per_rad)],
            ),
        ),
        ReportFigure(
            "cmp-margins",
            "Sensitivity peak and margins",
            "Sampled loop, output locked, broken at the controller's output.",
            _bars(
                c.entries,
                "margins",
                "dB / 10°",
                [
                    ("max |S| (dB)", lambda e: e.peak_sensitivity_db),
                    ("GM (dB)", lambda e: e.gain_margin_db),
                    (
                        "PM (10°)",
                        lambda e: None if e.phase_margin_deg is None else e.phase_margin_deg / 10,
                    ),
                ],
            ),
        ),
    ]
    walked = [e for e in c.entries if e.walking]
    if walked:
        keys = sorted({k for e in walked for k in e.walking})
        figs.append(
            ReportFigure(
                "cmp-walking",
                "The paper's walking tests",
                "Spring 3, 200 Hz: zero-torque walk damping (N m s/rad) and torque-tracking rms "
                "errors (N m), wearer resisting and compliant.",
                _bars(
                    walked,
                    "walking tests",
                    "N m s/rad or N m",
                    [(k, lambda e, k=k: e.walking.get(k)) for k in keys],
                ),
            )
        )
    return figs
