"""The report's section on the named gaps to the paper (issue 13 item 4), computed.

Every number in it comes from :mod:`kneesea.experiments.gaps` on this reproduction's records,
designs, outcomes and configuration; the tests that check each mechanism are named beside it
(``tests/experiments/test_gaps.py``). Where an explanation needs a parameter the paper does not
publish, the text says which.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence

from kneesea.app.report import ReportSection
from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.gaps import (
    MAX_REGIME_EXPONENT,
    gamma_readings,
    stance_oscillation,
    stiffness_gaps,
    torque_trend,
)
from kneesea.experiments.loops import LoopDesign
from kneesea.experiments.outcome import TaskOutcome
from kneesea.experiments.records import ResultRecord
from kneesea.experiments.registry import ExperimentId, LoopVariant
from kneesea.synthesis.weights import PAPER_GAMMA

__all__ = ["gaps_sections", "spring_geometry_section"]


def _f(x: float, fmt: str = ".2f") -> str:
    return "—" if not math.isfinite(x) else format(x, fmt)


def _pct(xs: Sequence[float]) -> str:
    xs = [x for x in xs if math.isfinite(x)]
    if not xs:
        return "—"
    return f"{100 * min(xs):.0f}–{100 * max(xs):.0f} % (median {100 * statistics.median(xs):.0f} %)"


def _torque(
    records: Sequence[ResultRecord],
    designs: Mapping[tuple[int, LoopVariant], LoopDesign],
    outcomes: Sequence[TaskOutcome],
    config: ExperimentConfig,
) -> list[str]:
    t = torque_trend(records, designs, outcomes, config)
    p = t.exponents
    k = t.stiffness_nm_per_rad
    return [
        "Torque bandwidth against stiffness. Writing f ∝ k_s^p from spring 1 to spring 3 "
        f"(k_s {k[0]:g} → {k[-1]:g} N m/rad): the paper's bandwidths give p = {_f(p['paper'])}; "
        f"the as-built simulation {_f(p['simulation (as built)'])}, its linear sampled loop "
        f"{_f(p['linear loop (as built)'])} ({_f(t.linear_hz[0], '.1f')} → "
        f"{_f(t.linear_hz[-1], '.1f')} Hz) and the current limit's cap on 5 N m against the "
        f"reflected inertia {_f(p['current limit cap'])} ({_f(t.current_cap_hz[0], '.1f')} → "
        f"{_f(t.current_cap_hz[-1], '.1f')} Hz). No regime of the loop has p above "
        f"{MAX_REGIME_EXPONENT:g}: the current cap √(k_s(T_max/τ + 1)/J_eq)/2π gives ½, the "
        "motor-speed cap (2π f τ/k_s · N ≤ ω_max) 1, the linear loop of an integrating plant "
        "whose gain is ∝ k_s at most 1, and less where each spring's H∞ design re-normalises "
        "its loop to the same weights. The 5 N m chirp here is held near the current cap "
        "(the table's 'what limits it'). So the paper's +41 % is more than its stiffnesses can "
        "explain through any mechanism of the model: it needs a difference between the "
        "springs' sessions the paper does not publish (e.g. the drive's current limit or the "
        "controller's tuning per spring) — not closed "
        "(test_no_regime_of_the_loop_scales_the_torque_bandwidth_like_the_paper)."
    ]


def _stiffness(
    records: Sequence[ResultRecord],
    designs: Mapping[tuple[int, LoopVariant], LoopDesign],
    config: ExperimentConfig,
) -> tuple[list[str], tuple[tuple[str, ...], ...]]:
    gaps = stiffness_gaps(records, designs, config)
    if not gaps:
        return [], ()
    rel = [g.one_line_hz / g.paper_hz - 1 for g in gaps]
    ideal = [g.ideal_torque_loop_hz / g.paper_hz - 1 for g in gaps]
    ratio = [g.linear_hz / g.paper_hz for g in gaps]
    lags = [g.lag_deg for g in gaps]
    allowed = [g.allowed_lag_deg for g in gaps]
    paras = [
        "Stiffness control against |k_v + jω b_int|. The rendered impedance is "
        "T_k = k_v T(jω) + Z(jω): T the torque loop (τ_l per τ_d) and Z the loop's own output "
        "impedance, ≈ jω b_int below the torque bandwidth. With an ideal torque loop (T = 1) the "
        "linear model's k_v + Z departs from k_v within "
        f"{_pct([abs(x) for x in ideal])} of Table 5, like the one-line model with the "
        f"measured b_int ({_pct([abs(x) for x in rel])}); the whole linear loop departs at "
        f"{min(r for r in ratio if math.isfinite(r)):.1f}–"
        f"{max(r for r in ratio if math.isfinite(r)):.1f}× Table 5. The difference is the "
        f"torque loop's lag: φ = {min(lags):.0f}–{max(lags):.0f}° at the one-line departure, "
        "which turns k_v into k_v e^{−jφ} — a negative damping k_v sin φ/ω that cancels part "
        "of b_int (column Δb). The simulation agrees with the linear loop, and its kv10 and "
        "kv30 bandwidths move by less than 5 % with the current limit removed and no delay "
        "(test_stiffness_bandwidths_are_linear_not_saturation): neither saturation nor the "
        "operator makes the difference. What the paper's numbers ask for, with the measured "
        f"b_int, is a torque-loop lag of {min(allowed):.0f}° to {max(allowed):.0f}° at its "
        "bandwidths (negative: phase lead, which a minimum-phase torque loop has only where "
        "its |T| rises) — far less than the published loop's. The paper's Table 5 is what a "
        "lag-free torque loop would render; what made the device's loop look lag-free is not "
        "in the paper (the torque-loop phase of Fig. 14 is not printed, nor how T_k was "
        "computed from the operator's records) — not closed "
        "(test_table5_is_what_a_lag_free_torque_loop_renders).",
    ]
    table: list[tuple[str, ...]] = [
        (
            "spring",
            "k_v (N m/rad)",
            "Table 5 (Hz)",
            "simulated (Hz)",
            "|k_v + jω b_int| (Hz)",
            "ideal torque loop (Hz)",
            "linear loop (Hz)",
            "lag φ (deg)",
            "Δb = k_v sin φ/ω (N m s/rad)",
            "lag the paper allows (deg)",
        )
    ]
    for g in gaps:
        table.append(
            (
                str(g.spring),
                f"{g.stiffness_nm_per_rad:g}",
                f"{g.paper_hz:g}",
                _f(g.simulated_hz),
                _f(g.one_line_hz),
                _f(g.ideal_torque_loop_hz),
                _f(g.linear_hz),
                _f(g.lag_deg, ".0f"),
                _f(g.lag_damping_nm_s_per_rad),
                _f(g.allowed_lag_deg, ".0f"),
            )
        )
    return paras, tuple(table)


def _negative_damping(outcomes: Sequence[TaskOutcome]) -> list[str]:
    fr: list[float] = []
    pred: list[float] = []
    for o in outcomes:
        if (
            o.task.experiment is ExperimentId.DAMPING_CONTROL
            and o.task.variant is LoopVariant.AS_DESIGNED
        ):
            fr += [float(x) for x in o.data.get("current_limited_fraction", [])]
            pred.append(float(o.data.get("predicted_intrinsic_damping_nm_s_per_rad", math.nan)))
    if not fr:
        return []
    return [
        "Negative intrinsic damping as designed. The linear loop predicts b_int = Re N/(g_u K) "
        f"= {min(pred):.2f}–{max(pred):.2f} N m s/rad for the sampled design; its damping runs "
        f"are at the drive's current limit in {100 * min(fr):.0f}–{100 * max(fr):.0f} % of "
        "the record: with the operator coupled the loop sits in a limit cycle bounded by the "
        "current limit, and 'low-frequency |T_b| − b_v' then measures the describing function "
        "of the saturated loop, not a damping. Closed: with the current limit removed the same "
        "runs give a positive b_int within 25 % of the linear prediction "
        "(test_negative_intrinsic_damping_as_designed_is_the_current_limit)."
    ]


def _gamma(records: Sequence[ResultRecord]) -> list[str]:
    readings = gamma_readings(1)
    mine = next((r.kneesea for r in records if r.id == "hinf_gamma.spring1"), None)
    listed = "; ".join(f"{g.reading}, w = {g.inputs}: {g.gamma:.3f}" for g in readings)
    near = min(readings, key=lambda g: abs(g.gamma - PAPER_GAMMA))
    return [
        f"γ = {_f(mine if mine is not None else math.nan, '.3f')} vs {PAPER_GAMMA:g}. The "
        f"published synthesis of spring 1 under every reading of Table 4 and both exogenous "
        f"inputs: {listed}. The nearest is {near.gamma:.3f} ({near.reading}, {near.inputs}); "
        "the shift of eq. (14)'s integrator, the one synthesis number the paper does not give, "
        "does not move γ (checked over three decades). No reading of the printed weights "
        "gives 0.137: it needs weights or a solver setting not printed — not closed "
        "(test_gamma_of_no_reading_is_the_papers_and_the_shift_does_not_move_it)."
    ]


def _fig21(
    designs: Mapping[tuple[int, LoopVariant], LoopDesign], config: ExperimentConfig
) -> list[str]:
    d = designs.get((3, LoopVariant.AS_BUILT))
    if d is None:
        return []
    c, w = config.people.compliant, config.people.walking
    p = stance_oscillation(
        d,
        config,
        wearer_stiffness_nm_per_rad=c.stiffness_nm_per_rad,
        wearer_damping_nm_s_per_rad=c.damping_nm_s_per_rad,
    )
    q = stance_oscillation(
        d,
        config,
        wearer_stiffness_nm_per_rad=w.stiffness_nm_per_rad,
        wearer_damping_nm_s_per_rad=w.damping_nm_s_per_rad,
    )
    k2 = config.gait.swing_stiffness_nm_per_rad
    return [
        "Fig. 21's stance oscillation and swing tracking. In stance the shank "
        f"({p.inertia_kg_m2:.2f} kg m² about the knee) sits on K1 + the wearer + gravity = "
        f"{p.stiffness_nm_per_rad:.0f} N m/rad: a natural frequency of "
        f"{p.natural_frequency_hz:.1f} Hz, where the loop renders only "
        f"{p.rendered_damping_nm_s_per_rad:.2f} N m s/rad of damping (the torque loop's lag takes "
        "the rest of b_int at K1), so with the "
        f"{p.wearer_damping_nm_s_per_rad:.1f} N m s/rad of the wearer and the leg's own joint "
        "damping the damping ratio is "
        f"ζ = {p.damping_ratio:.2f}: the oscillation. In swing, K2 = {k2:g} N m/rad must carry "
        "the passive shank's gravity and inertia torque, and the error is that torque over K2. "
        "Both come from the wearer of Fig. 21, the 'compliant' preset "
        f"({c.stiffness_nm_per_rad:g} N m/rad, {c.damping_nm_s_per_rad:g} N m s/rad): a passive "
        "leg. The paper's subject walked on a treadmill 'asked to follow the orthosis "
        "trajectory'; with the walking preset's joint impedance "
        f"({w.stiffness_nm_per_rad:g} N m/rad, {w.damping_nm_s_per_rad:g} N m s/rad) following "
        f"the same trajectory, ζ = {q.damping_ratio:.2f} and both phase errors fall by more "
        "than half (test_fig21_stance_oscillation_and_swing_are_the_passive_wearer). Explained; "
        "it rests on the wearer's impedance, which the paper does not publish "
        "(people.compliant, an unpublished parameter)."
    ]


def spring_geometry_section() -> ReportSection:
    """Default vs fitted spring geometry (issue 13 item 6), two FEM solves and Fig. 5's ends
    per geometry (four gmsh meshes and solves, several CPU-seconds; it depends on no run, so
    ``kneesea reproduce`` computes it in a process of its own beside the experiments)."""
    from kneesea.spring.analysis import CONVERGED_MESH
    from kneesea.spring.geometry import table1_geometry
    from kneesea.spring.inverse import (
        FemCache,
        fig5_check,
        fitted_geometry,
        misfit,
        paper_targets,
    )

    t = paper_targets()
    cache = FemCache()
    rows: list[tuple[str, ...]] = [
        (
            "geometry",
            "elements",
            "connector radii (mm)",
            "bore (mm)",
            "k at E = 6/7/8 mm (N m/rad)",
            "σ_vm at 15 N m (MPa)",
            "steel area (mm²)",
            "Fig. 5: k, σ from R4 = 2.5 to 3.5 mm",
        )
    ]
    for name, g in (("default rules", table1_geometry()), ("fitted", fitted_geometry())):
        m = misfit(g, t, mesh=CONVERGED_MESH, cache=cache)
        f5 = fig5_check(g, (2.5e-3, 3.5e-3), cache=cache)
        ks = [m.stiffness_nm_per_rad * e / t.thickness_m[-1] for e in t.thickness_m]
        ss = [m.stress_pa * t.thickness_m[-1] / e / 1e6 for e in t.thickness_m]
        r_in, r_out = g.meander_levels_m
        rows.append(
            (
                name,
                str(g.n_elements),
                f"{r_in * 1e3:.1f} / {r_out * 1e3:.1f}",
                f"{g.bore_radius_m * 1e3:g}",
                " / ".join(f"{k:.0f}" for k in ks),
                " / ".join(f"{x:.0f}" for x in ss),
                f"{g.area_m2 * 1e6:.0f}",
                f"k {'rises' if f5.stiffness_rises else 'falls'}, "
                f"σ {'falls' if f5.stress_falls else 'rises'}",
            )
        )
    rows.append(
        (
            "paper",
            "—",
            "—",
            "—",
            " / ".join(f"{k:g}" for k in t.stiffness_nm_per_rad),
            " / ".join(f"{x / 1e6:g}" for x in t.stress_pa),
            f"{t.area_m2 * 1e6:.0f}",
            "k rises (linear), σ falls",
        )
    )
    return ReportSection(
        "The spring's unpublished geometry (issue 13)",
        (
            "Table 1 and Fig. 4 leave the meander's connector radii, the number of elements and "
            "the bore open. kneesea.spring.inverse fits them (offsets of the connector radii "
            "from the default rule, so they follow R4; the bore within 4–10 mm; valid over the "
            "paper's R4 sweep) to the paper's FEM stiffness and stress at E = 6/7/8 mm and to "
            "Table 2's masses, on a coarse mesh; the table re-solves both geometries on the "
            "converged mesh. Fig. 5's trends were not used by the fit. No admissible geometry "
            "of this topology meets the paper's stiffness and stress together (moving the "
            "connectors out lowers the stress and stiffens the spring): the paper's elements "
            "hold more steel in bending than this meander can (docs/spring.md, "
            "`kneesea spring inverse`).",
        ),
        table=tuple(rows),
    )


def gaps_sections(
    records: Sequence[ResultRecord],
    outcomes: Sequence[TaskOutcome],
    config: ExperimentConfig,
    designs: Mapping[tuple[int, LoopVariant], LoopDesign],
    *,
    spring: ReportSection | None = None,
) -> list[ReportSection]:
    """The sections on the named gaps, then ``spring`` (:func:`spring_geometry_section`) if
    given; empty where the reproduction lacks what they need."""
    paras: list[str] = []
    paras += _torque(records, designs, outcomes, config)
    stiff, table = _stiffness(records, designs, config)
    paras += stiff
    paras += _negative_damping(outcomes)
    paras += _gamma(records)
    paras += _fig21(designs, config)
    out = []
    if paras:
        out.append(
            ReportSection(
                "The named gaps to the paper, explained or not (issue 13)",
                tuple(paras),
                table=table,
            )
        )
    if spring is not None:
        out.append(spring)
    return out
