"""The words of the report: the verdict on the loop variants, the method, the findings.

Everything here is computed from the records, the outcomes and the configuration; nothing is
a canned result. The method section states each reading the reproduction makes of the paper.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from kneesea.app.report import ReportSection
from kneesea.experiments.compare import score_variants, verdict
from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.loops import LoopDesign
from kneesea.experiments.outcome import TaskOutcome
from kneesea.experiments.records import ResultRecord
from kneesea.experiments.registry import ExperimentId, LoopVariant

__all__ = ["report_preamble", "report_sections"]


def report_preamble(records: Sequence[ResultRecord], *, quick: bool) -> list[str]:
    """The paragraphs under the title: what this is, and the verdict on the two loop variants."""
    n_paper = sum(r.paper is not None for r in records)
    n_ok = sum(r.kneesea is not None for r in records)
    out = [
        "Every experiment of sections 3.1, 4 and 5 of dos Santos, Caurin & Siqueira (2015), run on "
        "kneesea's nonlinear simulator through the same controller objects the runtime uses, "
        "identified from the simulated signals as from a real recording. "
        f"{len(records)} numbers, {n_paper} of them printed in the paper; {n_ok} obtained here.",
        verdict(score_variants(records)),
    ]
    if quick:
        out.append(
            "This is a --quick run: shorter records and coarser frequency resolution (60 s "
            "operator records, 0.1 Hz bins, three gait cycles); the impedance bandwidths below "
            "1 Hz are coarse. Run without --quick for the full records."
        )
    return out


def _num(x: Any, fmt: str = ".3g") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return format(x, fmt)


def _method(config: ExperimentConfig) -> ReportSection:
    op = config.operator
    return ReportSection(
        "How the experiments are run (and how the paper is read)",
        (
            "Two loop variants run every experiment that uses the torque loop. As designed: the "
            "sampled-data H∞ design (kneesea.synthesis.synthesize_sampled: Table 4's weights on "
            "the 200 Hz loop with its one-sample delay, zero-order hold and 50 Hz Butterworth), "
            "its rad/s converted to the drive's rpm. As built: the published continuous H∞ "
            "design (kneesea.synthesis.synthesize) discretised with Tustin, its rad/s number "
            "read by the drive as rpm, so the loop gain falls by 2π/60. The controller is the "
            "same TorqueLoop object the runtime runs, with the backlash-compensated torque "
            "estimate of Fig. 7(d) built from Table 2's stiffnesses and the ±0.0044 rad "
            "backlash.",
            "The command clamp of the torque loop limits the physical motor speed to 8200 rpm in "
            "both variants (config.command_clamp = "
            f"'{config.command_clamp.value}'). A clamp on the number 858.7 would, as built, "
            "limit the motor to 858.7 rpm and the knee to 0.6 rad/s, and make the paper's "
            "zero-torque walk impossible.",
            "The chirp of section 4.3.1: 0 → 20 → 0 Hz in one 20 s period (10 s each way), "
            "four periods, 80 s — the only reading of 'in 20 s' consistent with the paper's "
            "80 s total. The torque FRF is τ_l/τ_l^d with τ_l the PC's estimate from the "
            "encoders; the bandwidth is where |H1| falls 3 dB below its mean over "
            f"{config.torque_reference_band_hz} Hz.",
            "Section 4.4's operator is simulated: they intend a band-limited random angle "
            f"({op.angle_rms_rad:g} rad rms, flat from {op.min_frequency_hz:g} to "
            f"{op.corner_frequency_hz:g} Hz and falling as 1/f above, "
            f"{op.duration_s:g} s) and impose it through their arm's impedance "
            f"({op.arm.stiffness_nm_per_rad:g} N m/rad, {op.arm.damping_nm_s_per_rad:g} N m s/rad) "
            f"on a {op.handle_inertia_kg_m2:g} kg m² handle. T_b = τ_l/θ̇_l and T_k = τ_l/θ_l are "
            "identified from the encoder angle, the loop's filtered velocity and the encoder "
            "torque. The paper does not define its impedance bandwidths; here it is the lowest "
            "frequency where |T| departs by 3 dB from its low-frequency value (mean over "
            f"{config.impedance_reference_band_hz} Hz for T_k, {config.damping_fit_band_hz} Hz "
            "for T_b), which makes the paper's remark that the bandwidth is largest when "
            "k_v = k_s true. The rendered damping is the mean |T_b| over the latter band; the "
            "intrinsic damping is the fit b_measured = b_v + b_int over the three b_v.",
            # issue 13: how the FRF numbers are made trustworthy (docs/identification.md)
            f"Every FRF number uses Hann windows ({config.torque_frf.segment_length}-sample "
            f"segments for the torque chirp, {config.impedance_frf.segment_length} for the "
            "operator records, 50 % overlap) and H1, and carries a 95 % confidence interval "
            "from the coherence and the number of averages (Bendat & Piersol). Bins with "
            f"coherence below {config.min_coherence:g} are not used; a crossing must hold for "
            "three bins; a bandwidth whose crossing lies where the coherence is below the "
            "threshold, or whose interval is not bounded within the analysed band, is reported "
            "as not determined, with the reason.",
            "Section 5's wearer is the simulator's human leg (Winter's anthropometry, "
            f"{config.people.body_mass_kg:g} kg) following the normative gait of "
            "kneesea.model.gait (Schwartz et al. 2008) at the paper's cycle durations through "
            "the joint impedance of the simulator's 'resisting' (walking, Fig. 19a) or "
            "'compliant' (Figs. 19b–21) presets; the first cycle is left out of every number.",
        ),
    )


def _unpublished(config: ExperimentConfig) -> ReportSection:
    sea = config.sea
    items = (
        f"sea.gear.efficiency = {sea.gear.efficiency:g} — the worm gear's efficiency (the lowest "
        "that meets the paper's 1.8 safety factor); it scales the torque the drive can make and "
        "so the large-torque bandwidth.",
        f"sea.drive.peak_current_a = {sea.drive.peak_current_a:g} A, continuous "
        f"{sea.drive.continuous_current_a:g} A (EPOS 24/5 datasheet) with the simulator's I²t "
        "model — the current limit that caps the 5 N m torque bandwidth.",
        f"sea.gear.coulomb_friction_nm = {sea.gear.coulomb_friction_nm:g} N m — the gear's Coulomb "
        "friction (assumed).",
        "sim.damping = "
        f"'{config.sim.damping.value}' — B_eq = 60 N m s/rad of Table 3 is a small-signal "
        "figure (as a friction torque it would need 345 N m at 55 rpm); the simulator's default "
        "uses the motor's datasheet damping and the gear's friction and efficiency instead.",
        "operator.arm, operator.handle_inertia_kg_m2, operator.angle_rms_rad — the operator of "
        "section 4.4 (not described in the paper).",
        "people.walking, people.resisting, people.compliant — the wearer's joint impedance "
        "(the paper gives none).",
        f"gait.push_torque_nm = {config.gait.push_torque_nm:g} N m — how hard the subject pushes "
        "in Fig. 21(b).",
        f"spring_test.max_deflection_rad = {config.spring_test.max_deflection_rad:g} rad, "
        f"spring_test.probe_damping_nm_s_per_rad = {config.spring_test.probe_damping_nm_s_per_rad:g}"
        " — the range of Fig. 7 and the output friction during the one-pulse probe.",
    )
    return ReportSection(
        "Parameters the paper does not publish (change them with --set PATH=VALUE)",
        (
            "Each is a field of the configuration; `kneesea reproduce --set PATH=VALUE` reruns "
            "everything with another value, and config.json records what was used.",
        ),
        items,
    )


def _synthesis(outcomes: Sequence[TaskOutcome], designs: Mapping[Any, LoopDesign]) -> ReportSection:
    rows: list[tuple[str, ...]] = [
        (
            "spring",
            "variant",
            "controller",
            "γ",
            "order",
            "stable (sampled)",
            "GM (dB)",
            "PM (deg)",
            "linear bandwidth (Hz)",
            "b_int = Re N/(g_u K) (N m s/rad)",
        )
    ]
    for (n, v), d in sorted(designs.items(), key=lambda kv: (kv[0][0], kv[0][1].value)):
        rows.append(
            (
                str(n),
                v.value,
                d.description,
                _num(d.gamma, ".4f"),
                str(d.order),
                "yes" if d.stable else "no",
                _num(d.gain_margin_db, ".1f"),
                _num(d.phase_margin_deg, ".0f"),
                _num(d.predicted_bandwidth_hz, ".1f"),
                _num(d.intrinsic_damping_nm_s_per_rad, ".2f"),
            )
        )
    paras = []
    for o in outcomes:
        if o.task.experiment is ExperimentId.HINF_SYNTHESIS:
            pd = o.data.get("paper_design_as_designed", {})
            if isinstance(pd, Mapping) and not pd.get("stable", True):
                paras.append(
                    f"Spring {o.task.spring}: the published design with the correct unit "
                    f"conversion is unstable at 200 Hz with one sample of delay (gain margin "
                    f"{_num(pd.get('gain_margin_db'), '.1f')} dB), hence the sampled design."
                )
    return ReportSection(
        "The torque controllers",
        tuple(paras)
        or ("The published design and the sampled-data design, analysed in the sampled loop.",),
        table=tuple(rows),
    )


def _findings(outcomes: Sequence[TaskOutcome]) -> ReportSection:
    notes: list[str] = []
    for o in outcomes:
        notes.extend(o.notes)
    paras = (
        "Intrinsic damping, from eq. (13): with the torque loop closed and the output moved, "
        "τ_l = −Z θ_l/(1 + G K) and, below the loop's bandwidth, Z/G → N s, so "
        "τ_l ≈ −N θ̇_l/(g_u K): a damping b_int = Re N/(g_u K) — about 3 N m s/rad for the "
        "published design read as built, the paper's 'about 3'. The stiffness loop then renders "
        "T_k ≈ k_v + jω b_int, which departs from k_v by 3 dB near k_v/(2π b_int); the table's "
        "'linear loop' predictions include the torque loop's lag, the delay and the filters.",
    )
    return ReportSection("Findings", paras, tuple(notes))


def _design_table(outcomes: Sequence[TaskOutcome]) -> ReportSection | None:
    for o in outcomes:
        if o.task.experiment is ExperimentId.DESIGN:
            rows = o.data.get("figures")
            if not isinstance(rows, list):
                return None
            table: list[tuple[str, ...]] = [("group", "figure", "kneesea", "unit", "paper", "note")]
            for r in rows:
                table.append(
                    (
                        str(r["group"]),
                        str(r["label"]),
                        _num(r["value"], ".4g"),
                        str(r["unit"]),
                        _num(r["paper"], ".4g"),
                        str(r["note"]),
                    )
                )
            return ReportSection(
                "Design numbers (sections 2–3, kneesea design)",
                ("The design calculators of kneesea.model.design on the configured hardware.",),
                table=tuple(table),
            )
    return None


def _known_issues() -> ReportSection:
    return ReportSection(
        "Known limitations of this reproduction",
        (),
        (
            "The simulator holds the spring's nonlinear remainder over its fine step, which "
            "couples wheel and output across the backlash like a damper of about k_s h/2 "
            "(0.026 N m s/rad at the default 0.5 ms step); it matters only for the one-pulse "
            "probe of a free output, which therefore runs at a 20 µs step with bearing friction.",
            "The paper's impedance bandwidths come from a human operator's movements, whose "
            "spectrum is unknown; the simulated operator's band-limited random angle sets the "
            "coherence, not the rendered impedance.",
            "Section 5's numbers depend on the simulated person (joint impedance, push torque), "
            "which the paper does not describe; they test the paper's qualitative claims.",
        ),
    )


def report_sections(
    records: Sequence[ResultRecord],
    outcomes: Sequence[TaskOutcome],
    config: ExperimentConfig,
    designs: Mapping[tuple[int, LoopVariant], LoopDesign],
    *,
    spring: ReportSection | None = None,
) -> list[ReportSection]:
    """The text sections between the table and the figures, ending with ``spring``, the
    spring-geometry section (:func:`kneesea.app.report_gaps.spring_geometry_section`), when
    given."""
    out = [_method(config), _synthesis(outcomes, designs), _findings(outcomes)]
    d = _design_table(outcomes)
    if d is not None:
        out.append(d)
    out += [_unpublished(config), _known_issues()]
    from kneesea.app.report_gaps import gaps_sections  # issue 13 item 4

    out += gaps_sections(records, outcomes, config, designs, spring=spring)
    return out
