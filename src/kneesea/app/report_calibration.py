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

__all__ = [
    "CalibrationReport",
    "calibration_report",
    "convergence_markdown",
    "held_out_markdown",
    "reach_markdown",
    "shipped",
    "sobol_markdown",
]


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
    from kneesea.experiments.presets import preset_name
    from kneesea.experiments.unpublished import unpublished

    rows: list[tuple[str, ...]] = [
        ("variant", "half", "number", "paper", "default", "Δ", "calibrated", "Δ")
    ]
    names = ", ".join(f"'{preset_name(res.variant)}' for {res.variant.value}" for res, _ in results)
    paragraphs: list[str] = [
        "The split is by experiment, fixed before fitting (docs/calibration.md): training = "
        "Fig. 14's torque bandwidths and Fig. 16's damping experiment; held out = γ, Table 5, "
        "Figs. 18–19. The fit varies the unpublished parameters that enter the training "
        "experiments, jointly within their ranges; the held-out numbers are computed once at "
        f"the fitted point. Each variant's calibrated set is a named preset beside 'default' "
        f"— {names} — run by `kneesea reproduce --preset NAME`; a set of one's own is run by "
        "`kneesea reproduce --config FILE.toml` with the TOML written by `kneesea calibrate "
        "--paper --out FILE.toml`."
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
        paragraphs.append(_convergence_text(v, res.settings, res.provenance))
        check = shipped(f"calibration.{res.variant.value}.check.json")
        if check.is_file():
            from kneesea.experiments.calibration import load_calibration

            other = load_calibration(check)
            made = other.provenance.get("commit", "?")
            # a check made at another commit than the fit checks an earlier fit, not this one
            of = (
                ""
                if made == res.provenance.get("commit")
                else f" of the earlier fit (made at commit {made}, not of this one)"
            )
            paragraphs.append(
                f"{v}, convergence check{of}: an independent run "
                f"({_start_text(other.settings, other.provenance)}, "
                f"{other.settings.get('generations_run')} "
                f"generations, {other.n_evaluations} runs) reached cost {other.cost:.4g} against "
                f"{res.cost:.4g} ({other.within(Half.TRAINING)}/{len(other.half(Half.TRAINING))} "
                f"training, {other.within(Half.HELD_OUT)}/{len(other.half(Half.HELD_OUT))} held "
                "out within 20 %); not shipped as a preset."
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


def _start_text(settings: dict[str, Any], provenance: dict[str, Any]) -> str:
    """Where a differential evolution started, from what the result recorded: the start point
    (``settings.start``) and the commit of the calibration it came from (``start_commit``) —
    not the start file's path, which may hold another result by the time the report is read."""
    start = settings.get("start")
    if not start:
        return f"a Latin hypercube (seed {settings.get('seed', '?')})"
    values = ", ".join(f"{k} {float(x):.3g}" for k, x in start.items())
    if settings.get("start_commit"):
        origin = f"a calibration made at commit {settings['start_commit']}"
    elif provenance.get("segments"):
        origin = (
            "the values of the --start file of the first segment's command as it was at that "
            f"segment's commit {provenance['segments'][0].get('commit', '?')}"
        )
    else:
        origin = str(settings.get("start_from", "a recorded start point"))
    return (
        f"the recorded start point ({values}; {origin}) in the first population, the rest a "
        f"Latin hypercube (seed {settings.get('seed', '?')})"
    )


def _segment_parts(segments: Sequence[dict[str, Any]]) -> str:
    """The generations each segment ran, ``"25 + 24 + 0 + 51†"``: a segment that ran its
    resumed population again (another model) is marked †."""
    return " + ".join(
        f"{g.get('generations_run', '?')}" + ("†" if g.get("reused_energies") is False else "")
        for g in segments
    )


def _generations_text(settings: dict[str, Any], provenance: dict[str, Any]) -> str:
    """How many generations ran, and how: by segment, and how many segments ended before
    their budget (stopped, then resumed from a checkpoint), so that the sum of the segments'
    budgets is not read as the run's budget."""
    run = settings.get("generations_run")
    segs = [g for g in provenance.get("segments", ()) if isinstance(g, dict)]
    if len(segs) <= 1:
        return f"{run} of at most {settings.get('generations')} generations"
    last = len(segs) - 1
    early = sum(
        1
        for i, g in enumerate(segs)
        if int(g.get("generations") or 0) > int(g.get("generations_run") or 0)
        and not (i == last and settings.get("converged"))
    )
    text = f"{run} generations in {len(segs)} segments ({_segment_parts(segs)})"
    if early:
        text += f", {early} of them stopped before their budget"
    return text


def _convergence_text(variant: str, settings: dict[str, Any], provenance: dict[str, Any]) -> str:
    trace = settings.get("trace") or []
    if not trace:
        return (
            f"{variant}: a local fit (no convergence record): "
            f"{settings.get('method', 'least squares from a Latin-hypercube start')}."
        )
    from kneesea.experiments.calibration import stall

    best = [t["best"] for t in trace]
    st = stall(trace)
    fall = (
        ""
        if st["relative_fall"] is None
        else f"; over the last {st['window']} generations it fell by "
        f"{100 * st['relative_fall']:.1f} % (a stall record beside the criterion, not a "
        "convergence test)"
    )
    return (
        f"{variant}: {settings.get('method')}, population {settings.get('population')}, "
        f"{_generations_text(settings, provenance)}; criterion {settings.get('convergence_criterion')} with tol "
        f"{settings.get('tol')}: {'met' if settings.get('converged') else 'not met'} "
        f"(final spread {trace[-1]['spread']:.3g}). Best cost {best[0]:.4g} after the first "
        f"generation → {best[-1]:.4g}{fall}. Started from: {_start_text(settings, provenance)}."
    )


def _trace_figure(results: Sequence[tuple[Any, str]]) -> ReportFigure | None:
    from kneesea.app.figures import legend_beside, new_figure, png_base64

    traced = [(res, w) for res, w in results if res.settings.get("trace")]
    if not traced:
        return None
    fig = new_figure(7.0, 3.2)
    ax = fig.add_subplot(1, 1, 1)
    for res, _ in traced:
        tr = res.settings["trace"]
        g = [t["generation"] for t in tr]
        ax.semilogy(g, [t["best"] for t in tr], "-o", ms=3, label=f"{res.variant.value}: best")
        ax.semilogy(g, [t["mean"] for t in tr], "--", label=f"{res.variant.value}: mean")
    ax.set_xlabel("generation")
    ax.set_ylabel("training cost ½Σr² (−)")
    legend_beside(ax, fontsize=7)
    return ReportFigure(
        "calibration_trace",
        "Joint calibration: the training cost by generation of the differential evolution",
        "Best and mean cost of the population per generation, for each loop variant; the "
        "criterion is the population's spread of costs relative to its mean.",
        png_base64(fig),
    )


def _needed_text(variant: str, r: Any) -> str:
    """What value an 'unseen' number needs of its one unseen parameter (from the run's
    profile), and why the held-out check cannot test it."""
    from kneesea.experiments.config import ExperimentConfig
    from kneesea.experiments.unpublished import unpublished

    name = r.unseen.parameters[0]
    p = unpublished(name)
    grid = ", ".join(f"{x:.3g}: {_fmt(v)}" for x, v in r.profile)
    need = r.needed()
    span = (
        "at no grid value"
        if need is None
        else f"only for {name} between {need[0]:.3g} and {need[1]:.3g} {p.unit}"
    )
    text = (
        f"{variant}, {r.reach.id} (unseen): within 20 % of the paper's {r.reach.paper:g} "
        f"{span} (grid of {len(r.profile)} values over its admissible range "
        f"[{p.low:g}, {p.high:g}] {p.unit}, everything else at the calibrated set; default "
        f"{p.default():g}). The number at each value — {grid}. No training experiment has a "
        "wearer, so the training half says nothing about this value and the held-out check "
        "cannot test it; kneesea does not fit it on the held-out number (that would be "
        "fitting on the held-out half): the preset keeps the default."
    )
    if name.startswith("knee_"):
        # small-angle gravity stiffness of the hanging shank: m g d (N m/rad)
        mgd = ExperimentConfig().people.leg.max_gravity_torque_nm
        text += (
            f" In the model the hanging shank's gravity adds m g d = {mgd:.1f} N m/rad "
            "(Winter's anthropometry) to the knee's own stiffness, so the leg stays within "
            "its range of motion at every admissible value; whether a relaxed subject's own "
            "knee is that soft is not published for the paper's subject — the value lies "
            "inside the admissible range argued from Zhang et al. (1998), and pendulum tests "
            "of the relaxed knee (Wartenberg's test) are the measurement that would decide it."
        )
    return text


def _reach(reports: Sequence[tuple[Any, str, str]]) -> ReportSection:
    from kneesea.experiments.reach import MECHANISMS, TOLERANCE, Why

    rows: list[tuple[str, ...]] = [
        (
            "variant",
            "number",
            "paper",
            "calibrated",
            "closest reachable (Δ)",
            "sampled range",
            "at a bound there",
            "why",
            "training numbers broken there",
        )
    ]
    counts: dict[str, dict[str, int]] = {}
    mechanisms: dict[str, str] = {}
    needs: list[str] = []
    sources: list[str] = []
    for rep_list, variant, where in reports:
        sources.append(f"{variant}: {where}")
        c = counts.setdefault(variant, {})
        for r in rep_list:
            c[r.why.value] = c.get(r.why.value, 0) + 1
            b = r.reach
            rng = (
                "n.d."
                if b.sampled_low is None
                else f"{_fmt(b.sampled_low)} – {_fmt(b.sampled_high)}"
            )
            why = r.why.value
            if r.why is Why.UNSEEN and r.unseen is not None:
                why += f" (by {', '.join(r.unseen.parameters)} alone: {_fmt(r.unseen.bound)})"
            broken = (
                ", ".join(f"{k} {'n.d.' if x is None else _pct(x)}" for k, x in r.broken.items())
                or "—"
            )
            rows.append(
                (
                    variant,
                    b.id,
                    f"{b.paper:g}",
                    _fmt(r.calibrated),
                    f"{_fmt(b.bound)} ({_pct(b.bound_relative)})",
                    rng,
                    ", ".join(b.at_bound) or "—",
                    why,
                    broken,
                )
            )
            exp = result_spec(b.id).experiment.value
            # the documented text of the current code; the run's own if it has none
            mechanisms[exp] = MECHANISMS.get(exp, r.mechanism)
            if r.why is Why.UNSEEN and r.profile:
                needs.append(_needed_text(variant, r))
    paragraphs = [
        f"Every held-out number more than {100 * TOLERANCE:.0f} % from the paper at the "
        "calibrated set, with its reachable range: the value closest to the paper over the "
        "admissible box of every parameter that enters its experiment (found by minimising "
        "|ln(value/paper)| of that number alone — a bound, not a preset: nothing is tuned; "
        "Latin hypercube then a bounded Powell search from the calibrated set), the range "
        "over every run of that search, and the parameters on a bound of their range at the "
        "closest point. 'unreachable': no admissible point found within the tolerance; "
        "'trade-off': a point reaches it but breaks the training numbers listed, and the "
        "parameters no training experiment sees do not reach it alone; 'unseen': reached "
        "by parameters no training number depends on (the training fit untouched), which the "
        "held-out check therefore cannot test; 'compatible': reached by a point that breaks "
        "no training number the calibration met — the training half does not decide it and "
        "the fit did not land there.",
    ]
    for variant, c in counts.items():
        paragraphs.append(
            f"{variant}: " + ", ".join(f"{n} {k}" for k, n in sorted(c.items())) + "."
        )
    for exp, text in mechanisms.items():
        paragraphs.append(f"Mechanism, {exp}: {text}.")
    paragraphs.extend(needs)
    paragraphs.append("Source: " + "; ".join(sources) + " (`kneesea calibrate --paper --reach`).")
    return ReportSection(
        "Why each missed held-out number misses: its reach over the admissible box",
        tuple(paragraphs),
        table=tuple(rows),
    )


def convergence_markdown(results: Sequence[Any]) -> str:
    """The convergence table of differential-evolution calibrations as Markdown, one row per
    result (docs/calibration.md holds the one made from the shipped runs; a test checks it is
    this text): generations by segment, runs, wall time, the best cost from the first
    generation to the end, SciPy's criterion (final spread against tol), the stall record,
    and how many numbers of each half land within 20 % of the paper."""
    from kneesea.experiments.calibration import Half

    lines = [
        "| variant | generations (segments) | runs | wall time | best cost: first generation "
        "→ end | final spread (tol) | criterion | best-cost fall over the last 10 generations "
        "| training within 20 % | held out within 20 % |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for res in results:
        s = res.settings
        trace = s.get("trace") or []
        if not trace:
            continue
        segs = res.provenance.get("segments", ())
        parts = _segment_parts(segs)
        fall = s.get("stall", {}).get("relative_fall")
        wall = sum(float(g.get("elapsed_s", 0.0)) for g in segs) or res.elapsed_s
        lines.append(
            f"| {res.variant.value} | {s.get('generations_run')} ({parts}) "
            f"| {res.n_evaluations} | {wall / 3600:.1f} h "
            f"| {trace[0]['best']:.4g} → {trace[-1]['best']:.4g} "
            f"| {trace[-1]['spread']:.3g} ({s.get('tol')}) "
            f"| {'met' if s.get('converged') else 'not met'} "
            f"| {'—' if fall is None else f'{100 * fall:.1f} %'} "
            f"| {res.within(Half.TRAINING)}/{len(res.half(Half.TRAINING))} "
            f"({res.within(Half.TRAINING, calibrated=False)} at the defaults) "
            f"| {res.within(Half.HELD_OUT)}/{len(res.half(Half.HELD_OUT))} "
            f"({res.within(Half.HELD_OUT, calibrated=False)} at the defaults) |"
        )
    return "\n".join(lines) + "\n"


def held_out_markdown(results: Sequence[Any]) -> str:
    """The held-out half of calibrations against the paper as Markdown (the numbers the fit
    did not see, at the defaults and at the calibrated set; docs/calibration.md holds the one
    made from the shipped runs, a test checks it is this text)."""
    from kneesea.experiments.calibration import Half

    lines = [
        "| variant | number | paper | default (Δ) | calibrated (Δ) |",
        "|---|---|---|---|---|",
    ]
    for res in results:
        for r in res.half(Half.HELD_OUT):
            lines.append(
                f"| {res.variant.value} | `{r.id}` | {r.paper:g} "
                f"| {_fmt(r.default)} ({_pct(r.default_relative)}) "
                f"| {_fmt(r.calibrated)} ({_pct(r.calibrated_relative)}) |"
            )
    return "\n".join(lines) + "\n"


def reach_markdown(reports: Sequence[tuple[str, Sequence[Any]]]) -> str:
    """The reach table of the held-out misses as Markdown (docs/calibration.md holds the one
    made from the shipped runs; a test checks it is this text)."""
    lines = [
        "| variant | number | paper | calibrated | closest reachable (Δ) | at a bound there "
        "| why |",
        "|---|---|---|---|---|---|---|",
    ]
    for variant, reps in reports:
        for r in reps:
            b = r.reach
            why = r.why.value
            if r.broken:
                why += f": breaks {len(r.broken)} training number(s)"
            if r.unseen is not None and r.unseen.reachable:
                why += f" (by {', '.join(r.unseen.parameters)} alone)"
            lines.append(
                f"| {variant} | `{b.id}` | {b.paper:g} | {_fmt(r.calibrated)} "
                f"| {_fmt(b.bound)} ({_pct(b.bound_relative)}) | {', '.join(b.at_bound) or '—'} "
                f"| {why} |"
            )
    return "\n".join(lines) + "\n"


def _sobol_row(o: Any) -> tuple[str, ...]:
    """One row of the Sobol table: the number, its runs, its indices or why it has none."""
    from kneesea.experiments.sensitivity import SobolBasis

    rng = "n.d." if o.low is None else f"{_fmt(o.low)} – {_fmt(o.high)}"
    if o.basis is SobolBasis.NOTHING_ENTERS:
        return (
            o.id,
            "0",
            "S1 = ST = 0 for every parameter, by construction: the Morris screening finds "
            "that no unpublished parameter enters it",
            "0",
            rng,
        )
    count = f"determined at {o.n_runs - o.n_missing} of {o.n_runs} runs" if o.n_missing else ""
    decides = ""
    if o.determined_st:
        idx = {n: i for i, n in enumerate(o.names)}
        # only the indices whose 95 % interval excludes 0: at small N the indicator's
        # estimates are mostly noise
        top = [
            n
            for n in o.ranked_determined()
            if o.determined_st[idx[n]] - o.determined_st_conf[idx[n]] > 0
        ][:3]
        decides = ", ".join(
            f"{n} {o.determined_st[idx[n]]:.2f} ± {o.determined_st_conf[idx[n]]:.2f}" for n in top
        )
        decides = (
            f"; whether it is determined: ST {decides}"
            if decides
            else "; what decides whether it is determined: not resolved at this N (every "
            "interval includes 0)"
        )
    if o.basis is SobolBasis.CONSTANT:
        return (o.id, str(o.n_runs), "constant over every run: no index", "—", rng)
    if o.basis is SobolBasis.NOT_DETERMINED:
        share = o.determined_share or 0.0
        lost = f"; an index lost {o.n_dropped} of its N base samples" if o.n_dropped else ""
        why = f"no index: {count or 'never determined'} ({100 * share:.0f} %){lost}{decides}"
        return (o.id, str(o.n_runs), why, "—", rng)
    idx = {n: i for i, n in enumerate(o.names)}
    top = [n for n in o.ranked() if o.st[idx[n]] >= 0.05][:4] or list(o.ranked()[:1])
    left_out = f" (≤ {o.n_dropped} base samples of an index left out: n.d.)" if o.n_dropped else ""
    return (
        o.id,
        str(o.n_runs) + left_out,
        ", ".join(f"{n} {o.st[idx[n]]:.2f} ± {o.st_conf[idx[n]]:.2f}" for n in top)
        + (f"; {count}" if count else "")
        + decides,
        ", ".join(f"{o.s1[idx[n]]:.2f} ± {o.s1_conf[idx[n]]:.2f}" for n in top),
        rng,
    )


def sobol_markdown(doc: dict[str, Any]) -> str:
    """The Sobol table as Markdown, one row a number as in the report (docs/calibration.md
    holds the one made from the shipped run; a test checks it is this text)."""
    from kneesea.experiments.sensitivity import SobolOutput

    lines = [
        "| number | runs | largest total indices ST ± 95 % (or why none) | range |",
        "|---|---|---|---|",
    ]
    for o in doc["outputs"]:
        row = _sobol_row(SobolOutput.from_dict(o))
        lines.append(f"| `{row[0]}` | {row[1]} | {row[2]} | {row[4]} |")
    return "\n".join(lines) + "\n"


def _sobol(doc: dict[str, Any], where: str) -> tuple[ReportSection, ReportFigure | None]:
    from kneesea.experiments.sensitivity import SobolOutput

    outs = [SobolOutput.from_dict(o) for o in doc["outputs"]]
    rows: list[tuple[str, ...]] = [
        ("number", "N × (k + 2) runs", "largest total indices ST ± 95 %", "S1 of those", "range")
    ]
    rows += [_sobol_row(o) for o in outs]
    s = doc["settings"]
    parts = []
    for e in doc["experiments"]:
        label = e["experiment"] + (f" {e['variant']}" if e.get("variant") else "")
        if not e.get("runs"):
            parts.append(f"{label}: nothing enters, no runs")
            continue
        p = e.get("provenance", {})
        at = f", commit {p['commit']}" if "commit" in p else ""
        load = p.get("load_average_1_5_15min")
        at += f", load {load[1]:.1f}" if load else ""
        parts.append(
            f"{label}: N = {e['N']}, k = {len(e['parameters'])}, {e['runs']} runs, "
            f"{float(e.get('elapsed_s', 0.0)) / 60:.1f} min{at}"
        )
    prov = doc.get("provenance", {})
    commands = prov.get("commands") or ([prov["command"]] if "command" in prov else [])
    made = f" Made by {'; '.join(f'`{c}`' for c in commands)}." if commands else ""
    workers = {e.get("provenance", {}).get("workers") for e in doc["experiments"] if e.get("runs")}
    workers.discard(None)
    w = ", ".join(str(x) for x in sorted(workers)) or str(prov.get("workers", "?"))
    paragraphs = (
        f"Sobol indices (SALib: Saltelli's sampling on a scrambled Sobol' sequence, first-order "
        f"S1 and total ST with {s['resamples']}-resample bootstrap 95 % intervals) of the "
        f"{', '.join(s['variants'])} section-4–5 numbers; one analysis per experiment and loop "
        "variant over the parameters that enter it according to the Morris screening (the "
        f"others have index 0 by construction). {'; '.join(parts)}. "
        f"{doc['elapsed_s'] / 60:.0f} min in all on {w} Dask worker(s) of a shared 2-core "
        f"machine (load: the 5-min average at the end of each analysis).{made} Source: {where}. "
        "With N this small the intervals are wide: read the ranking, not the second digit.",
        "A run where a number is not determined costs the base sample of the one index it "
        "belongs to (all of them if it is run A or B); an index that loses more than 10 % of "
        "its base samples leaves the number without indices: its range is given, the share of "
        'runs that determine it, and the total indices of the indicator "determined or not" '
        "(which parameters decide whether the number can be read at all).",
    )
    return (
        ReportSection(
            "Sobol indices: how much of each number's variance each parameter explains",
            paragraphs,
            table=tuple(rows),
        ),
        _sobol_figure(outs),
    )


def _sobol_figure(outs: Sequence[Any]) -> ReportFigure | None:
    from kneesea.app.figures import new_figure, png_base64

    panels = []
    for v in LoopVariant:
        rows = [o for o in outs if o.st and any(o.st) and o.id.endswith("." + v.value)]
        if rows:
            panels.append((v.value.replace("_", " "), rows))
    if not panels:
        return None
    names = sorted({n for _, rows in panels for o in rows for n in o.names})
    height = max(3.5, 0.2 * max(len(rows) for _, rows in panels) + 2.2)
    fig = new_figure(6.0 * len(panels) + 1.0, height)
    im = None
    for k, (title, rows) in enumerate(panels):
        m = np.full((len(rows), len(names)), np.nan)
        for i, o in enumerate(rows):
            for n, st in zip(o.names, o.st, strict=True):
                m[i, names.index(n)] = st
        ax = fig.add_subplot(1, len(panels), k + 1)
        im = ax.imshow(np.clip(m, 0.0, 1.0), aspect="auto", cmap="magma_r", vmin=0.0, vmax=1.0)
        ax.set_xticks(range(len(names)), names, rotation=60, ha="right", fontsize=7)
        ax.set_yticks(
            range(len(rows)),
            [o.id.removesuffix("." + title.replace(" ", "_")) for o in rows],
            fontsize=6,
        )
        ax.set_title(title, fontsize=9)
    assert im is not None
    cb = fig.colorbar(im, ax=fig.axes)
    cb.set_label("total Sobol index ST (−)")
    return ReportFigure(
        "sobol",
        "Total Sobol indices of the section-4–5 numbers, as built and as designed (blank: "
        "the parameter does not enter, or the number has no index)",
        "Each cell: the share of the number's variance over the admissible box due to the "
        "parameter, with all its interactions; intervals in the table. γ is not shown: "
        "nothing enters it (all indices 0 by construction).",
        png_base64(fig),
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
        trace = _trace_figure(cals)
        if trace is not None:
            figures.append(trace)
    reaches = []
    for v in LoopVariant:
        name = f"reach.{v.value}.json"
        p, w = _pick(out_dir, f"calibration/{name}", name)
        if p is not None:
            from kneesea.experiments.reach import load_reach

            reaches.append((load_reach(p)[0], v.value, w))
    if reaches:
        sections.append(_reach(reaches))
    p, w = _pick(out_dir, "sensitivity/sobol.json", "sobol.json")
    if p is not None:
        import json

        from kneesea.model.files import read_text

        sec, fig = _sobol(json.loads(read_text(p, what="Sobol result (JSON)")), w)
        sections.append(sec)
        if fig is not None:
            figures.append(fig)
    assert all(result_spec(r.id) for res, _ in cals for r in res.rows)
    return CalibrationReport(tuple(sections), tuple(figures))
