"""The report's sections on the unpublished parameters: ranges, sensitivity, calibration.

:func:`calibration_report` reads the screening of ``kneesea sensitivity`` and the calibrations
of ``kneesea calibrate --paper`` from the reproduction's output directory
(``DIR/sensitivity/sensitivity.json``, ``DIR/calibration/calibration.VARIANT.json``) or, when
they are not there, the runs shipped in :mod:`kneesea.experiments` (``data/``: made by the same
commands, their settings and commit recorded in them), and returns the report's sections and
figures. Nothing is rerun: a full screening takes tens of minutes, longer than the
reproduction itself.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from kneesea.app.report import ReportFigure, ReportSection
from kneesea.experiments.registry import LoopVariant, result_spec

__all__ = ["CalibrationReport", "calibration_report", "shipped"]


def shipped(name: str) -> Path:
    """A result shipped with kneesea (``kneesea/experiments/data/NAME``)."""
    return Path(str(resources.files("kneesea.experiments").joinpath("data", name)))


@dataclass(frozen=True)
class CalibrationReport:
    """The report's sections and figures on the unpublished parameters."""

    sections: tuple[ReportSection, ...]
    figures: tuple[ReportFigure, ...]


def _pick(out_dir: Path | None, rel: str, name: str) -> tuple[Path | None, str]:
    if out_dir is not None and (out_dir / rel).is_file():
        return out_dir / rel, f"{out_dir / rel} (this output directory)"
    p = shipped(name)
    if p.is_file():
        return p, f"the run shipped with kneesea ({name})"
    return None, ""


def _fmt(x: float | None, digits: int = 3) -> str:
    return "n.d." if x is None else f"{x:.{digits}g}"


def _pct(x: float | None) -> str:
    return "—" if x is None else f"{100 * x:+.0f} %"


def _ranges() -> ReportSection:
    from kneesea.experiments.unpublished import UNPUBLISHED

    rows: list[tuple[str, ...]] = [("parameter", "enters", "default", "admissible range", "why")]
    for p in UNPUBLISHED:
        rows.append((p.name, p.enters(), f"{p.default():g}", p.range_text, p.why))
    return ReportSection(
        "The unpublished parameters and their admissible ranges",
        (
            "The sensitivity analysis and the calibrations vary these and nothing else; a "
            "published value cannot be put in the table (docs/calibration.md).",
        ),
        table=tuple(rows),
    )


def _sensitivity(path: Path, where: str) -> tuple[ReportSection, ReportFigure | None]:
    from kneesea.experiments.sensitivity import FIXED_SPREAD, MOVES_THRESHOLD, load_result

    res = load_result(path)
    s = res.settings
    rows: list[tuple[str, ...]] = [
        (
            "number",
            "paper",
            "default",
            "sampled range",
            "closest to the paper",
            "moved by (μ*/|value|)",
        )
    ]
    for o in res.outputs:
        if o.n_missing:
            moved = f"not determined at {o.n_missing} of {res.n_points - 1} points"
        elif o.fixed:
            moved = "nothing: fixed"
        else:
            rel = dict(zip(o.names, o.relative_mu_star, strict=True))
            moved = ", ".join(f"{n} {100 * rel[n]:.0f} %" for n in o.moved_by[:4]) or "—"
        c = o.closest_relative
        reach = "—" if c is None else "reached" if c == 0 else _pct(c)
        rng = "n.d." if o.low is None else f"{_fmt(o.low)} – {_fmt(o.high)}"
        rows.append(
            (o.id, "—" if o.paper is None else f"{o.paper:g}", _fmt(o.default), rng, reach, moved)
        )
    unreachable = [
        o.id for o in res.outputs if (c := o.closest_relative) is not None and abs(c) > 0.2
    ]
    paragraphs = (
        f"Morris screening (SALib) of {len(res.outputs)} section-4–5 numbers against "
        f"{len(res.parameters)} unpublished parameters: {s.trajectories} trajectories, "
        f"{s.levels} levels, seed {s.seed}, {'quick' if s.quick else 'full'} records, "
        f"{res.n_points} runs of the experiments on the compiled kernel "
        f"({res.elapsed_s / 60:.0f} min; {res.provenance.get('workers', '?')} Dask workers, "
        f"commit {res.provenance.get('commit', '?')}). Source: {where}; rerun with "
        "`kneesea sensitivity`.",
        f"μ* is the mean absolute change of a number when one parameter moves over its whole "
        f"admissible range; a parameter moves a number when μ* is at least "
        f"{100 * MOVES_THRESHOLD:.0f} % of it. Fixed: no parameter moves it and all sampled "
        f"values lie within {100 * FIXED_SPREAD:.0f} % — no admissible unpublished value brings "
        "it to the paper. 'closest to the paper': the sampled value nearest the paper's, "
        "relative to it ('reached': the paper's value lies within the sampled values).",
        "Fixed numbers: " + (", ".join(res.fixed) or "none") + ".",
        "No sampled admissible point comes within 20 % of the paper: "
        + (", ".join(unreachable) or "none")
        + ".",
    )
    return (
        ReportSection(
            "Which unpublished parameter moves which number", paragraphs, table=tuple(rows)
        ),
        _heatmap(res),
    )


def _heatmap(res: Any) -> ReportFigure | None:
    from kneesea.app.figures import new_figure, png_base64

    outs = [o for o in res.outputs if o.mu_star]
    if not outs:
        return None
    m = np.array([o.relative_mu_star for o in outs])
    fig = new_figure(8.0, max(4.0, 0.17 * len(outs) + 1.5))
    ax = fig.add_subplot(1, 1, 1)
    im = ax.imshow(
        np.log10(np.clip(m, 1e-3, None)), aspect="auto", cmap="viridis", vmin=-3, vmax=0.5
    )
    ax.set_xticks(range(len(res.parameters)), res.parameters, rotation=60, ha="right", fontsize=7)
    ax.set_yticks(range(len(outs)), [o.id for o in outs], fontsize=6)
    cb = fig.colorbar(im, ax=ax)
    cb.set_label("log10 μ*/|value| (per full range)")
    return ReportFigure(
        "sensitivity",
        "Sensitivity of the section-4–5 numbers to the unpublished parameters (Morris μ*)",
        "Each cell: the mean absolute change of the number (row) when the parameter (column) "
        "moves over its admissible range, relative to the number at the defaults; numbers not "
        "determined at every sampled point are left out.",
        png_base64(fig),
    )


def _calibration(results: Sequence[tuple[Any, str]]) -> ReportSection:
    from kneesea.experiments.calibration import Half
    from kneesea.experiments.unpublished import unpublished

    rows: list[tuple[str, ...]] = [
        ("variant", "half", "number", "paper", "default", "Δ", "calibrated", "Δ")
    ]
    paragraphs: list[str] = [
        "The split is by experiment, fixed before fitting (docs/calibration.md): training = "
        "Fig. 14's torque bandwidths and Fig. 16's damping experiment; held out = γ, Table 5, "
        "Figs. 18–19. The fit varies the unpublished parameters that enter the training "
        "experiments, jointly within their ranges; the held-out numbers are computed once at "
        "the fitted point. The calibrated set is the named preset 'calibrated' beside the "
        "default (`kneesea reproduce --config` with the TOML written by `kneesea calibrate "
        "--paper --out`)."
    ]
    for res, where in results:
        v = res.variant.value
        for h in Half:
            n = len(res.half(h))
            paragraphs.append(
                f"{v}, {h.value.replace('_', '-')}: {res.within(h, calibrated=False)}/{n} within "
                f"20 % of the paper at the default, {res.within(h)}/{n} calibrated."
            )
        fitted = ", ".join(
            f"{k} {res.defaults.get(k, float('nan')):.3g} → {val:.3g} {unpublished(k).unit}".rstrip()
            for k, val in res.values.items()
        )
        paragraphs.append(
            f"{v} calibrated values (default → calibrated): {fitted}. {res.n_evaluations} runs, "
            f"{res.elapsed_s / 60:.0f} min, commit {res.provenance.get('commit', '?')}; "
            f"source: {where}."
        )
        for r in res.rows:
            rows.append(
                (
                    v,
                    r.half.value.replace("_", "-"),
                    r.id,
                    f"{r.paper:g}",
                    _fmt(r.default),
                    _pct(r.default_relative),
                    _fmt(r.calibrated),
                    _pct(r.calibrated_relative),
                )
            )
    return ReportSection(
        "Joint calibration on the training half, checked on the held-out half",
        tuple(paragraphs),
        table=tuple(rows),
    )


def calibration_report(out_dir: Path | None = None) -> CalibrationReport:
    """The sections and figures, from ``out_dir``'s results or the shipped ones."""
    from kneesea.experiments.calibration import load_calibration

    sections: list[ReportSection] = [_ranges()]
    figures: list[ReportFigure] = []
    path, where = _pick(out_dir, "sensitivity/sensitivity.json", "sensitivity.json")
    if path is not None:
        sec, fig = _sensitivity(path, where)
        sections.append(sec)
        if fig is not None:
            figures.append(fig)
    cals = []
    for v in LoopVariant:
        name = f"calibration.{v.value}.json"
        p, w = _pick(out_dir, f"calibration/{name}", name)
        if p is not None:
            cals.append((load_calibration(p), w))
    if cals:
        sections.append(_calibration(cals))
    assert all(result_spec(r.id) for res, _ in cals for r in res.rows)
    return CalibrationReport(tuple(sections), tuple(figures))
