"""``kneesea synth``: synthesise or tune a torque controller and analyse its loops.

Examples (shell)::

    kneesea synth --spring 3 --variant as-built      # the paper's H∞ design, as built
    kneesea synth --spring 3 --design paper          # the paper's design, rad/s converted
    kneesea synth --spring 1 --variant as-built --json
    kneesea synth --spring 2 --design sampled --out k2.json --plots figs/
    kneesea synth --spring 3 --design dob --rate 1000 --out dob.json   # four-input (DOB)
"""

from __future__ import annotations

import enum
import math
from pathlib import Path
from typing import Annotated, Any

import typer

from kneesea.app import options as K
from kneesea.model.validation import one_line

__all__ = ["DesignChoice", "VariantChoice", "register", "synth_report"]


class DesignChoice(enum.StrEnum):
    """``--design``: which procedure."""

    VARIANT = "variant"
    """The controller of ``--variant`` (:func:`kneesea.synthesis.variant_design`): the
    published design as built, the sampled-data design as designed."""
    PAPER = "paper"
    SAMPLED = "sampled"
    PI = "pi"
    DOB = "dob"
    CASCADE = "cascade"


FOUR_INPUT_DESIGNS = frozenset({DesignChoice.DOB, DesignChoice.CASCADE})
"""``--design`` values that make a four-input controller (contract 1), saved as version 2."""


class VariantChoice(enum.StrEnum):
    """``--variant``: how the drive reads the velocity command."""

    AS_DESIGNED = "as-designed"
    AS_BUILT = "as-built"


def _num(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def synth_report(
    spring: int,
    rate_hz: float,
    design: DesignChoice,
    variant: VariantChoice,
    loop_params: Any = None,
) -> tuple[dict[str, Any], Any]:
    """The CLI's result as a JSON-ready dict, and the design object."""
    import dataclasses

    from kneesea.model.params import paper_control_loop
    from kneesea.synthesis import (
        analyse_continuous,
        analyse_sampled,
        synthesize,
        synthesize_sampled,
        tune_pi,
        variant_design,
    )
    from kneesea.synthesis.analysis import PAPER_MEASURED_BANDWIDTH_HZ
    from kneesea.units import VelocityUnitReading

    v = VelocityUnitReading(variant.value)
    base = paper_control_loop(v) if loop_params is None else loop_params  # --config (delay)
    loop = dataclasses.replace(base, velocity_unit=v, rate_hz=rate_hz)
    if design in FOUR_INPUT_DESIGNS:
        return _four_input_report(spring, design, loop)
    if design is DesignChoice.VARIANT:
        d = variant_design(spring, v, loop=loop)
    elif design is DesignChoice.PAPER:
        d = synthesize(spring)
    elif design is DesignChoice.SAMPLED:
        d = synthesize_sampled(spring, loop=loop)
    else:
        d = tune_pi(spring, loop=loop)
    cont = analyse_continuous(d, v)
    samp = analyse_sampled(d, loop, v)
    ms = d.mixed_sensitivity
    notes: dict[str, str] = {}
    if ms is None:
        notes["gamma"] = "null: the PI baseline has no weights, so no H-infinity level"
    if cont is None:
        notes["bandwidth_hz_continuous"] = (
            "null: a sampled design exists only in discrete time (no continuous loop)"
        )
    if samp.bandwidth_hz is None:
        notes["bandwidth_hz_sampled"] = (
            "null: the sampled loop is unstable (no steady-state frequency response)"
            if not samp.stable
            else "null: |T| stays above -3 dB up to the Nyquist frequency"
        )
    if samp.gain_margin_db is None:
        notes["gain_margin_db"] = "null: the loop never crosses the negative real axis"
    if not samp.stable:
        notes["stable_sampled"] = (
            "false: the runtime refuses this design with this drive variant and rate "
            f"(largest closed-loop |z| = {samp.max_pole_magnitude:.4f})"
        )
    report: dict[str, Any] = {
        "design": design.value,
        "name": d.name,
        "spring": spring,
        "rate_hz": rate_hz,
        "variant": v.value,
        "designed_for_variant": None if d.loop is None else d.loop.velocity_unit.value,
        "gamma": None if ms is None else ms.gamma,
        "gamma_optimal": None if ms is None else ms.gamma_optimal,
        "reading": None if ms is None or ms.reading is None else ms.reading.label,
        "exogenous_inputs": None if ms is None else ms.inputs.value,
        "bandwidth_scale": None if ms is None else ms.bandwidth_scale,
        "order": d.order,
        "stable_continuous": None if cont is None else cont.stable,
        "stable_sampled": samp.stable,
        "max_pole_magnitude_sampled": samp.max_pole_magnitude,
        "bandwidth_hz_continuous": None if cont is None else _num(cont.bandwidth_hz),
        "bandwidth_hz_sampled": _num(samp.bandwidth_hz),
        "gain_margin_db": _num(samp.gain_margin_db),
        "phase_margin_deg": _num(samp.phase_margin_deg),
        "gain_margin_db_continuous": None if cont is None else _num(cont.gain_margin_db),
        "phase_margin_deg_continuous": None if cont is None else _num(cont.phase_margin_deg),
        "peak_sensitivity_db_sampled": _num(samp.peak_sensitivity_db),
        "paper_measured_bandwidth_hz": PAPER_MEASURED_BANDWIDTH_HZ.get(spring),
        "pi_gains": None
        if d.pi is None
        else {"kp": d.pi.proportional_rad_s_per_nm, "ki": d.pi.integral_rad_s2_per_nm},
        "notes": notes,
    }
    return report, d


def _four_input_report(spring: int, design: DesignChoice, loop: Any) -> tuple[dict[str, Any], Any]:
    """The report of a DOB or cascade controller tuned by its rule for ``loop``.

    Raises
    ------
    kneesea.synthesis.SynthesisError
        If the rule finds no gains whose sampled loop (delay, unit reading) meets the margins.
    """
    from kneesea.synthesis.analysis import PAPER_MEASURED_BANDWIDTH_HZ
    from kneesea.synthesis.controllers import require_stable, tune_cascade, tune_dob

    tune = tune_dob if design is DesignChoice.DOB else tune_cascade
    tc = tune(spring, loop=loop)
    samp = require_stable(tc)  # the tuners accept only stable loops; the gate says so once more
    notes: dict[str, str] = {
        "gamma": "null: a four-input controller tuned by a rule has no H-infinity level",
        "bandwidth_hz_continuous": "null: the controller exists only at its sample time",
    }
    if samp.bandwidth_hz is None:
        notes["bandwidth_hz_sampled"] = "null: |T| stays above -3 dB up to the Nyquist frequency"
    if samp.gain_margin_db is None:
        notes["gain_margin_db"] = "null: the loop never crosses the negative real axis"
    report: dict[str, Any] = {
        "design": design.value,
        "name": tc.name,
        "spring": spring,
        "rate_hz": loop.rate_hz,
        "variant": loop.velocity_unit.value,
        "designed_for_variant": loop.velocity_unit.value,
        "rule": tc.rule,
        "gains": dict(tc.gains),
        "order": tc.controller.n_states,
        "stable_sampled": samp.stable,
        "max_pole_magnitude_sampled": samp.max_pole_magnitude,
        "bandwidth_hz_sampled": _num(samp.bandwidth_hz),
        "gain_margin_db": _num(samp.gain_margin_db),
        "phase_margin_deg": _num(samp.phase_margin_deg),
        "peak_sensitivity_db_sampled": _num(samp.peak_sensitivity_db),
        "paper_measured_bandwidth_hz": PAPER_MEASURED_BANDWIDTH_HZ.get(spring),
        "notes": notes,
    }
    return report, tc


def register(app: typer.Typer) -> None:
    """Add ``synth`` to the application."""

    @app.command("synth")
    def synth(
        spring: Annotated[
            int,
            typer.Option(
                "--spring", help="Paper spring 1, 2 or 3.", callback=K.PAPER_SPRING.callback
            ),
        ] = 3,
        rate: Annotated[
            float,
            typer.Option("--rate", help="PC loop rate (Hz).", callback=K.LOOP_RATE_HZ.callback),
        ] = 200.0,
        design: Annotated[
            DesignChoice,
            typer.Option(
                "--design",
                help="variant: the controller of --variant, as kneesea run and reproduce run "
                "it (as-built: the paper's design; as-designed: the sampled one); paper: "
                "continuous H-infinity of section 4.3; sampled: H-infinity on the sampled loop; "
                "pi: PI baseline with the same sampled margins; dob: disturbance-observer "
                "torque control; cascade: velocity-sourced cascade (dob and cascade are "
                "four-input controllers, tuned by their rules at --rate). sampled, pi, dob and "
                "cascade are designed for the drive of --variant.",
            ),
        ] = DesignChoice.VARIANT,
        variant: Annotated[
            VariantChoice,
            typer.Option(
                "--variant",
                help="as-designed: rad/s converted to rpm; as-built: rad/s read as rpm.",
            ),
        ] = VariantChoice.AS_DESIGNED,
        json_out: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
        plots: Annotated[
            Path | None,
            typer.Option("--plots", help="Write figures into DIR.", callback=K.OUTPUT_DIR.callback),
        ] = None,
        out: Annotated[
            Path | None,
            typer.Option("--out", help="Save the design as JSON.", callback=K.OUTPUT_FILE.callback),
        ] = None,
        config: Annotated[
            Path | None,
            typer.Option(
                "--config",
                help="TOML file of overrides, e.g. from kneesea calibrate --out (its loop's delay "
                "enters the sampled designs).",
            ),
        ] = None,
    ) -> None:
        """Synthesise (or tune) a torque controller and analyse its continuous and sampled loops."""
        from kneesea.model.files import dumps_json
        from kneesea.synthesis import SynthesisError, save_design

        if plots is not None and design in FOUR_INPUT_DESIGNS:
            typer.echo(
                f"error: kneesea synth: --plots: not available for --design {design.value} "
                "(its figures are in kneesea compare)",
                err=True,
            )
            raise typer.Exit(2)
        loop_params = None
        if config is not None:
            from kneesea.experiments.config import ExperimentConfig, apply_overrides
            from kneesea.experiments.presets import overrides_file

            loop_params = apply_overrides(ExperimentConfig(), overrides_file(config)).loop
        try:
            report, d = synth_report(spring, rate, design, variant, loop_params)
        except SynthesisError as exc:  # no controller for this input: refused, exit code 2
            typer.echo(f"error: kneesea synth: {one_line(str(exc))}", err=True)
            raise typer.Exit(2) from exc
        if out is not None:
            save_design(d, out)
            report["saved_to"] = str(out)
        if plots is not None:
            report["plots"] = _write_plots(d, report, plots)
        if json_out:
            typer.echo(dumps_json(report, indent=2))
            return
        _print_table(report)


def _write_plots(design: Any, report: dict[str, Any], folder: Path) -> list[str]:
    import dataclasses

    from kneesea.model.files import output_dir
    from kneesea.model.params import paper_control_loop
    from kneesea.synthesis.plots import plot_sensitivity_bounds, plot_tracking_responses
    from kneesea.units import VelocityUnitReading

    output_dir(folder, what="figure directory")
    stem = f"{report['design']}_spring{report['spring']}"
    written = []
    if design.mixed_sensitivity is not None:
        p = folder / f"fig13_{stem}.png"
        plot_sensitivity_bounds(design, p)
        written.append(str(p))
    v = VelocityUnitReading(report["variant"])
    loop = dataclasses.replace(paper_control_loop(v), rate_hz=report["rate_hz"])
    p = folder / f"tracking_{stem}_{v.value}.png"
    plot_tracking_responses([design], loop, v, p)
    written.append(str(p))
    return written


def _print_table(report: dict[str, Any]) -> None:
    from rich.table import Table

    from kneesea.app.terminal import output_console

    table = Table(title=report["name"], show_header=False)
    for key, value in report.items():
        if key in ("notes", "name"):
            continue
        if isinstance(value, dict):  # a four-input controller's gains
            text = ", ".join(f"{k} = {v:.6g}" for k, v in value.items())
        else:
            text = f"{value:.6g}" if isinstance(value, float) else str(value)
        table.add_row(key, text)
    console = output_console()
    console.print(table)
    for key, note in report["notes"].items():
        console.print(f"[dim]{key}: {note}[/dim]")
