"""``kneesea compare``: the torque controllers side by side (issue 14).

Examples (shell)::

    kneesea compare --json                       # springs 1-3, 200 Hz and 1 kHz
    kneesea compare --spring 3 --rate 200 --out out/compare    # + index.html, figures, JSON
    kneesea compare --quick --json               # spring 3, 200 Hz, fewer sine frequencies

What is computed, and how, is in :mod:`kneesea.experiments.controller_comparison` and
``docs/comparison.md``. The JSON (printed and ``comparison.json``) and the report's section
carry the run's provenance (:mod:`kneesea.app.provenance`: the command line, the commit and
whether the package's source was the commit's).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from kneesea.app import options as K

__all__ = ["register"]


def register(app: typer.Typer) -> None:
    """Add ``compare`` to ``app``."""

    @app.command("compare")
    def compare_cmd(
        as_json: bool = typer.Option(False, "--json", help="Print the comparison as JSON."),
        out: Annotated[
            Path | None,
            typer.Option(
                "--out",
                help="Write comparison.json, index.html and the figures here.",
                callback=K.OUTPUT_DIR.callback,
            ),
        ] = None,
        springs: Annotated[
            list[int] | None,
            typer.Option(
                "--spring", help="Paper spring (repeatable).", callback=K.PAPER_SPRING.callback
            ),
        ] = None,
        rates: Annotated[
            list[float] | None,
            typer.Option(
                "--rate", help="Loop rate in Hz (repeatable).", callback=K.LOOP_RATE_HZ.callback
            ),
        ] = None,
        quick: bool = typer.Option(
            False, "--quick", help="Spring 3 at 200 Hz, 8 sine frequencies, no walking tests."
        ),
    ) -> None:
        """Torque bandwidth against amplitude, Z-width, damping, margins and walking tests of
        the paper, sampled, PI, DOB and cascade controllers."""
        import dataclasses

        from kneesea.app.provenance import current_provenance
        from kneesea.experiments.controller_comparison import (
            ComparisonSettings,
            compare_controllers,
        )

        st = ComparisonSettings()
        if quick:
            st = dataclasses.replace(
                st, springs=(3,), rates_hz=(200.0,), sine_points=8, walking=False, z_check_s=2.0
            )
        if springs:
            st = dataclasses.replace(st, springs=tuple(springs))
        if rates:
            st = dataclasses.replace(st, rates_hz=tuple(rates))
        provenance = current_provenance().as_dict()  # the source as it was when the run began
        result = compare_controllers(settings=st)
        _emit(result, provenance, as_json, out)


def _emit(result: Any, provenance: dict[str, Any], as_json: bool, out: Path | None) -> None:
    from kneesea.model.files import dumps_json

    text = dumps_json({"provenance": provenance, **result.to_dict()}, indent=1)
    if out is not None:
        from kneesea.app.report import write_report
        from kneesea.app.report_comparison import comparison_figures, comparison_section
        from kneesea.model.files import output_dir, write_text_atomic

        d = output_dir(out, what="output directory")
        write_text_atomic(d / "comparison.json", text + "\n")
        write_report(
            d / "index.html",
            [],
            comparison_figures(result),
            [comparison_section(result, provenance)],
            title="kneesea — torque controllers compared",
        )
    if as_json:
        typer.echo(text)
        return
    from rich.table import Table

    from kneesea.app.terminal import output_console

    amps = result.settings.amplitudes_nm
    table = Table(title="torque controllers compared")
    for col in ("controller", "spring", "rate", "stable", *(f"{a:g} N m" for a in amps), "Z-width"):
        table.add_column(col)
    for e in result.entries:
        table.add_row(
            f"{e.kind.value} ({e.variant.value})",
            str(e.spring),
            f"{e.rate_hz:g}",
            "yes" if e.stable else "no",
            *(_hz(e.bandwidth_at(a)) for a in amps),
            f"{e.z_width.with_wearer_nm_per_rad:.0f}",
        )
    output_console().print(table)


def _hz(x: float | None) -> str:
    return "—" if x is None else f"{x:.1f}"
