"""The report's figures, one of each kind the paper shows, from the experiments' outcomes.

Each function takes the :class:`~kneesea.experiments.outcome.TaskOutcome` objects it needs
and returns :class:`~kneesea.app.report.ReportFigure` objects (PNG, inline). Figures for the
two loop variants are drawn separately, so each can be set beside the paper's.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence

import numpy as np

from kneesea.app.figures import (
    TimeSeriesPanel,
    figure_legend,
    frf_figure,
    math_label,
    new_figure,
    png_base64,
    time_series_figure,
)
from kneesea.app.report import ReportFigure
from kneesea.control.torque_estimation import BacklashCompensatedSpring
from kneesea.experiments.outcome import FRFCurve, TaskOutcome
from kneesea.experiments.registry import ExperimentId, LoopVariant

__all__ = ["build_figures"]

Outcomes = Sequence[TaskOutcome]


def _find(
    outcomes: Outcomes,
    e: ExperimentId,
    spring: int | None = None,
    variant: LoopVariant | None = None,
) -> TaskOutcome | None:
    for o in outcomes:
        t = o.task
        if (
            t.experiment is e
            and (spring is None or t.spring == spring)
            and (variant is None or t.variant is variant)
        ):
            return o
    return None


def _frf_fig(
    key: str, title: str, caption: str, curves: Sequence[FRFCurve], max_f: float, ylabel: str
) -> ReportFigure:
    fig = frf_figure(
        [(c.label, c.frf) for c in curves],
        max_frequency_hz=max_f,
        bandwidths=[
            (c.bandwidth.value_hz or np.nan) if c.bandwidth else np.nan for c in curves
        ],  # determined bandwidths only (issue 13)
        magnitude_label=ylabel,
        models=[
            (f"{c.label} (linear)", c.model_frequency_hz, c.model_response)
            for c in curves
            if c.model_frequency_hz.size
        ],
        model_of=[i for i, c in enumerate(curves) if c.model_frequency_hz.size],
    )
    return ReportFigure(key, title, caption, png_base64(fig))


def fig7(outcomes: Outcomes) -> list[ReportFigure]:
    """Torque vs deflection with the regression lines (a–c) and the compensation (d)."""
    fig = new_figure(9.0, 7.0)
    axes = fig.subplots(2, 2).ravel()
    drawn = False
    for n, ax in zip((1, 2, 3), axes[:3], strict=True):
        o = _find(outcomes, ExperimentId.SPRING_CHARACTERISATION, n)
        if o is None or "points" not in o.series:
            continue
        drawn = True
        p = o.series["points"]
        d, tau, load = p["deflection_rad"], p["torque_nm"], p["loading"] > 0
        ax.plot(d[load], tau[load], "o", ms=3, label="loading")
        ax.plot(d[~load], tau[~load], "s", ms=3, mfc="none", label="unloading")
        for which in ("compression_fit", "extension_fit"):
            f = o.data.get(which)
            if f:
                xs = (
                    np.linspace(0.0, d.max(), 10)
                    if which == "compression_fit"
                    else np.linspace(d.min(), 0.0, 10)
                )
                ax.plot(
                    xs,
                    f["slope"] * xs + f["intercept"],
                    "k-",
                    lw=0.8,
                    label="regression outside ±0.01 rad",
                )
        ext = o.values.get(f"spring_stiffness.spring{n}.extension")
        comp = o.values.get(f"spring_stiffness.spring{n}.compression")
        ax.set_title(
            f"({'abc'[n - 1]}) spring {n}: {ext or float('nan'):.1f} / {comp or float('nan'):.1f} N m/rad"
        )
        ax.set_xlabel(math_label("deflection θ_m/N − θ_l (rad)"))
        ax.set_ylabel("torque sensor (N m)")
        ax.grid(True, lw=0.3)
    o1 = _find(outcomes, ExperimentId.SPRING_CHARACTERISATION, 1)
    ax = axes[3]
    if o1 is not None and "compensation" in o1.data and "points" in o1.series:
        est = BacklashCompensatedSpring(**o1.data["compensation"])
        p = o1.series["points"]
        sel = np.abs(p["deflection_rad"]) < 0.03
        d, tau, load = p["deflection_rad"][sel], p["torque_nm"][sel], p["loading"][sel] > 0
        ax.plot(d[load], tau[load], "o", ms=3, label="loading")
        ax.plot(d[~load], tau[~load], "s", ms=3, mfc="none", label="unloading")
        xs = np.linspace(-0.03, 0.03, 601)
        ax.plot(xs, est.torque(xs), "C3-", lw=1.2, label="compensated estimate (d)")
        ax.axvspan(-est.knee_rad, est.knee_rad, color="0.92", lw=0)
        ax.set_title("(d) spring 1: backlash compensation\n(lines to the regression at ±0.01 rad)")
        ax.set_xlabel("deflection (rad)")
        ax.set_ylabel("torque (N m)")
        ax.grid(True, lw=0.3)
    if not drawn:
        return []
    figure_legend(fig, loc="outside lower center", ncols=4)
    return [
        ReportFigure(
            "fig7",
            "Fig. 7 — spring characterisation",
            "Steady-state sensor torque against the encoders' deflection for 0.14° position "
            "steps, loading and unloading; regression lines in compression and extension "
            "outside ±0.01 rad. (d) The paper's compensation: lines from the origin to the "
            "regression at ±0.01 rad.",
            png_base64(fig),
        )
    ]


def fig13(outcomes: Outcomes) -> list[ReportFigure]:
    """σ(S) vs γ/|W_e| and σ(KS) vs γ/|W_u| for the published design of each spring."""
    fig = new_figure(8.0, 4.0)
    ax_s, ax_k = fig.subplots(1, 2)
    drawn = False
    for n in (1, 2, 3):
        o = _find(outcomes, ExperimentId.HINF_SYNTHESIS, n)
        if o is None or "fig13" not in o.series:
            continue
        drawn = True
        s = o.series["fig13"]
        w = s["frequency_rad_s"]
        c = f"C{n - 1}"
        ax_s.loglog(w, s["sensitivity"], color=c, label=f"spring {n}")
        ax_s.loglog(w, s["sensitivity_bound"], color=c, ls="--", lw=0.8)
        ax_k.loglog(w, s["control_sensitivity"], color=c, label=f"spring {n}")
        ax_k.loglog(w, s["control_sensitivity_bound"], color=c, ls="--", lw=0.8)
    if not drawn:
        return []
    for ax, t, ylabel in (
        (ax_s, "S vs γ/|W_e| (dashed)", "σ(S), γ/|W_e| (−)"),
        (ax_k, "KS vs γ/|W_u| (dashed)", "σ(KS), γ/|W_u| ((rad/s)/(N m))"),
    ):
        ax.set_xlabel("frequency ω (rad/s)")
        ax.set_ylabel(math_label(ylabel))
        ax.set_title(math_label(t))
        ax.grid(True, which="both", lw=0.3)
    (bound,) = ax_k.plot([], [], color="0.3", ls="--", lw=0.8)
    figure_legend(
        fig,
        extra=[(bound, math_label("bound: γ/|W_e| (left), γ/|W_u| (right)"))],
        loc="outside lower center",
        ncols=4,
    )
    return [
        ReportFigure(
            "fig13",
            "Fig. 13 — mixed-sensitivity design",
            "Largest singular values of S and KS of the continuous H∞ design on eq. (14), "
            "under their bounds γ/|W_e| and γ/|W_u| (Table 4 weights, the reading of "
            "docs/synthesis.md).",
            png_base64(fig),
        )
    ]


def _per_variant(
    make: Callable[[LoopVariant], ReportFigure | None],
) -> list[ReportFigure]:
    out = []
    for v in LoopVariant:
        f = make(v)
        if f is not None:
            out.append(f)
    return out


def fig14(outcomes: Outcomes) -> list[ReportFigure]:
    """Torque FRF for springs 1–3, per variant."""

    def make(v: LoopVariant) -> ReportFigure | None:
        curves = []
        for n in (1, 2, 3):
            o = _find(outcomes, ExperimentId.TORQUE_BANDWIDTH, n, v)
            if o is not None and "chirp" in o.frfs:
                c = o.frfs["chirp"]
                curves.append(
                    FRFCurve(
                        f"spring {n}", c.frf, c.bandwidth, c.model_frequency_hz, c.model_response
                    )
                )
        if not curves:
            return None
        return _frf_fig(
            f"fig14_{v.value}",
            f"Fig. 14 — torque-control frequency response, {v.label}",
            "τ_l/τ_l^d from the paper's chirp (5 N m, 0–20–0 Hz in 20 s), H1 solid, H2 dashed, "
            "coherence below; dotted verticals: −3 dB bandwidths.",
            curves,
            20.0,
            "|τ_l/τ_l^d| (dB)",
        )

    return _per_variant(make)


def fig16(outcomes: Outcomes) -> list[ReportFigure]:
    """Damping control T_b, spring 3, per variant."""

    def make(v: LoopVariant) -> ReportFigure | None:
        o = _find(outcomes, ExperimentId.DAMPING_CONTROL, 3, v)
        if o is None or not o.frfs:
            return None
        return _frf_fig(
            f"fig16_{v.value}",
            f"Fig. 16 — damping control T_b, spring 3, {v.label}",
            "|τ_l/θ̇_l| for b_v = 5, 10, 15 N m s/rad, the output moved by the simulated "
            "operator; dotted verticals: 3 dB departure from the low-frequency value.",
            list(o.frfs.values()),
            8.0,
            "|T_b| (dB re 1 N m s/rad)",
        )

    return _per_variant(make)


def fig17(outcomes: Outcomes) -> list[ReportFigure]:
    """Stiffness control T_k: (a) spring 3, k_v = 10/30/60; (b) k_v = 60, springs 1–3."""

    def make_a(v: LoopVariant) -> ReportFigure | None:
        o = _find(outcomes, ExperimentId.STIFFNESS_CONTROL, 3, v)
        if o is None or not o.frfs:
            return None
        return _frf_fig(
            f"fig17a_{v.value}",
            f"Fig. 17(a) — stiffness control T_k, spring 3, {v.label}",
            "|τ_l/θ_l| for k_v = 10, 30, 60 N m/rad; dotted verticals: 3 dB departure from k_v.",
            list(o.frfs.values()),
            8.0,
            "|T_k| (dB re 1 N m/rad)",
        )

    def make_b(v: LoopVariant) -> ReportFigure | None:
        curves = []
        for n in (1, 2, 3):
            o = _find(outcomes, ExperimentId.STIFFNESS_CONTROL, n, v)
            if o is not None and "kv60" in o.frfs:
                c = o.frfs["kv60"]
                curves.append(FRFCurve(f"spring {n}", c.frf, c.bandwidth))
        if not curves:
            return None
        return _frf_fig(
            f"fig17b_{v.value}",
            f"Fig. 17(b) — stiffness control T_k, k_v = 60 N m/rad, {v.label}",
            "|τ_l/θ_l| for springs 1–3.",
            curves,
            8.0,
            "|T_k| (dB re 1 N m/rad)",
        )

    return _per_variant(make_a) + _per_variant(make_b)


def fig18(outcomes: Outcomes) -> list[ReportFigure]:
    """Zero-torque walking: angle, velocity, torque; torque vs velocity."""

    def make(v: LoopVariant) -> ReportFigure | None:
        o = _find(outcomes, ExperimentId.ZERO_TORQUE_WALKING, 3, v)
        if o is None or "walk" not in o.series:
            return None
        s = o.series["walk"]
        t = s["time_s"]
        fig = new_figure(9.0, 5.5)
        gs = fig.add_gridspec(3, 2, width_ratios=(2.0, 1.0))
        a1 = fig.add_subplot(gs[0, 0])
        a2 = fig.add_subplot(gs[1, 0], sharex=a1)
        a3 = fig.add_subplot(gs[2, 0], sharex=a1)
        a4 = fig.add_subplot(gs[:, 1])
        a1.plot(t, np.degrees(s["knee_angle_rad"]), lw=1)
        a1.set_ylabel("knee (deg)")
        a2.plot(t, s["knee_velocity_rad_s"], lw=1)
        a2.set_ylabel("velocity (rad/s)")
        a3.plot(t, s["interaction_torque_nm"], lw=1)
        a3.set_ylabel("torque (N m)")
        a3.set_xlabel("time (s)")
        fit = o.data.get("fit", {})
        a4.plot(s["knee_velocity_rad_s"], s["interaction_torque_nm"], ".", ms=1.5)
        if fit:
            xs = np.linspace(s["knee_velocity_rad_s"].min(), s["knee_velocity_rad_s"].max(), 5)
            a4.plot(
                xs,
                fit["slope"] * xs + fit["intercept"],
                "k-",
                lw=1,
                label=f"fitted line: slope {fit['slope']:.2f} N m s/rad",
            )
            figure_legend(fig, loc="outside upper right")
        a4.set_xlabel("knee velocity (rad/s)")
        a4.set_ylabel("interaction torque (N m)")
        for a in (a1, a2, a3, a4):
            a.grid(True, lw=0.3)
        return ReportFigure(
            f"fig18_{v.value}",
            f"Fig. 18 — zero-torque walking (3 s gait cycle), {v.label}",
            "Knee angle and velocity from the output encoder, interaction torque from the "
            "encoders; right: torque against velocity and the fitted line (first cycle left out).",
            png_base64(fig),
        )

    return _per_variant(make)


def fig19(outcomes: Outcomes) -> list[ReportFigure]:
    """Torque tracking, subject resisting (a) and compliant (b)."""

    def make(v: LoopVariant) -> ReportFigure | None:
        o = _find(outcomes, ExperimentId.TORQUE_TRACKING, 3, v)
        if o is None or not o.series:
            return None
        fig = new_figure(10.0, 6.0)
        axes = fig.subplots(3, 2, sharex=True)
        for j, case in enumerate(("resisting", "compliant")):
            s = o.series.get(case)
            if s is None:
                continue
            t = s["time_s"]
            axes[0, j].plot(t, np.degrees(s["knee_angle_rad"]), lw=1)
            axes[0, j].set_title(f"({'ab'[j]}) subject {case}")
            axes[1, j].plot(t, s["torque_reference_nm"], lw=1, label="reference")
            axes[1, j].plot(t, s["torque_nm"], lw=1, label="actual")
            axes[2, j].plot(t, np.abs(s["torque_error_nm"]), lw=1)
            axes[2, j].set_xlabel("time (s)")
        axes[0, 0].set_ylabel("knee (deg)")
        axes[1, 0].set_ylabel("torque (N m)")
        axes[2, 0].set_ylabel("|error| (N m)")
        for a in axes.ravel():
            a.grid(True, lw=0.3)
        figure_legend(fig, loc="outside upper center", ncols=2)
        return ReportFigure(
            f"fig19_{v.value}",
            f"Fig. 19 — torque tracking of a 6 N m, 0.1 Hz sine, {v.label}",
            "(a) the subject resists (holds the knee near 0); (b) the subject is compliant.",
            png_base64(fig),
        )

    return _per_variant(make)


def _gait_panels(s: dict[str, np.ndarray], title: str) -> list[TimeSeriesPanel]:
    t = s["time_s"]
    return [
        TimeSeriesPanel(
            f"{title}\nknee (deg)",
            [
                ("reference", t, np.degrees(s["angle_reference_rad"])),
                ("actual", t, np.degrees(s["knee_angle_rad"])),
            ],
        ),
        TimeSeriesPanel("torque (N m)", [("orthosis", t, s["torque_nm"])]),
    ]


def fig20(outcomes: Outcomes) -> list[ReportFigure]:
    """Impedance control on the gait trajectory, k_v = 20 and 100."""

    def make(v: LoopVariant) -> ReportFigure | None:
        o = _find(outcomes, ExperimentId.IMPEDANCE_GAIT, 3, v)
        if o is None or not o.series:
            return None
        panels: list[TimeSeriesPanel] = []
        for key, s in o.series.items():
            panels += _gait_panels(s, f"k_v = {key[2:]}")
        fig = time_series_figure(panels)
        return ReportFigure(
            f"fig20_{v.value}",
            f"Fig. 20 — impedance control on a normal gait (2.2 s cycle), {v.label}",
            "Reference and actual knee angle with low (20) and high (100 N m/rad) stiffness.",
            png_base64(fig),
        )

    return _per_variant(make)


def fig21(outcomes: Outcomes) -> list[ReportFigure]:
    """Variable impedance, without (a) and with (b) the subject pushing."""

    def make(v: LoopVariant) -> ReportFigure | None:
        o = _find(outcomes, ExperimentId.VARIABLE_IMPEDANCE, 3, v)
        if o is None or not o.series:
            return None
        panels: list[TimeSeriesPanel] = []
        for j, case in enumerate(("free", "pushing")):
            s = o.series.get(case)
            if s is None:
                continue
            t = s["time_s"]
            k = s["stiffness_nm_per_rad"]
            edges = np.flatnonzero(np.diff(k) != 0)
            bounds = np.concatenate([[0], edges + 1, [t.size]])
            shade = [
                (float(t[a]), float(t[min(b, t.size - 1)]))
                for a, b in itertools.pairwise(bounds)
                if k[a] == k.max()
            ]
            panels.append(
                TimeSeriesPanel(
                    f"({'ab'[j]}) {case}\nknee (deg)",
                    [
                        ("reference", t, np.degrees(s["angle_reference_rad"])),
                        ("actual", t, np.degrees(s["knee_angle_rad"])),
                    ],
                    shade=shade,
                )
            )
            panels.append(
                TimeSeriesPanel(
                    "torque (N m)",
                    [("orthosis", t, s["torque_nm"]), ("subject", t, s["human_torque_nm"])],
                    shade=shade,
                )
            )
        fig = time_series_figure(panels)
        return ReportFigure(
            f"fig21_{v.value}",
            f"Fig. 21 — variable impedance (K1 = 100 in stance, shaded; K2 = 25 N m/rad in "
            f"swing), {v.label}",
            "(a) without external torque; (b) the subject pushes towards extension.",
            png_base64(fig),
        )

    return _per_variant(make)


def build_figures(outcomes: Outcomes) -> list[ReportFigure]:
    """Every figure the outcomes allow, in the paper's order."""
    out: list[ReportFigure] = []
    for make in (fig7, fig13, fig14, fig16, fig17, fig18, fig19, fig20, fig21):
        out.extend(make(outcomes))
    return out
