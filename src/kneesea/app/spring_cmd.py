"""``kneesea spring``: analyse one torsion-spring design, run the paper's sweep, select a design.

* ``kneesea spring analyse [--E MM] [--R4 MM] [--elements N] [--shape S] [--scaling RULE]
  [--plots DIR] [--json] [--convergence]`` — one design at the design torque (15 N m), beside
  the paper's FEM values when E is 6, 7 or 8 mm.
* ``kneesea spring sweep [--out DIR] [--workers N] [--scheduler ADDR]`` — the 147 designs of
  section 3.1 through Dask; results are appended to ``DIR/results.jsonl`` as they arrive and a
  rerun computes only the missing designs; Fig. 5's two plots are written to ``DIR``.
* ``kneesea spring select --stiffness K [--out DIR]`` — the lowest-stress design within 3 % of
  K with safety factor ≥ 1.8, from ``DIR/results.jsonl``; if the sweep there is absent or
  incomplete it is run (or resumed) first.
* ``kneesea spring inverse [--out FILE] [--cache FILE] [--json]`` — the dimensions Table 1 and
  Fig. 4 do not give, fitted to the paper's FEM stiffness and stress and Table 2's masses
  (:mod:`kneesea.spring.inverse`), and Fig. 5's trends checked on the result.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from kneesea.app import options as K
from kneesea.model.files import dumps_json
from kneesea.model.validation import InputError, ParameterError

__all__ = ["register"]

_DEFAULT_OUT = Path("out/spring-sweep")


def _paper_spring_for(thickness_mm: float, corner_mm: float) -> Any:
    from kneesea.model.params import paper_spring

    for n, e in ((1, 6.0), (2, 7.0), (3, 8.0)):
        if abs(thickness_mm - e) < 1e-9 and abs(corner_mm - 2.8) < 1e-9:
            return paper_spring(n)
    return None


def _run_sweep(out: Path, workers: int | None, scheduler: str | None, quiet: bool) -> Any:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from kneesea.cluster import dask_client
    from kneesea.spring.sweep import SweepStore, paper_sweep_plan, run_sweep

    plan = paper_sweep_plan()
    store = SweepStore(out)
    total = len(plan.designs())
    with (
        Progress(
            "[progress.description]{task.description}",
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            disable=quiet,
        ) as progress,
        dask_client(workers=workers, scheduler=scheduler) as client,
    ):
        task = progress.add_task("spring sweep", total=total)
        progress.update(task, completed=len(set(store.load()) & {p.key for p in plan.designs()}))

        def on_result(result: Any, done: int, n: int) -> None:
            progress.update(task, completed=done, description=f"spring sweep {result.key}")

        return run_sweep(plan, store, client, on_result=on_result)


def register(app: typer.Typer) -> None:
    """Add the ``spring`` command group to ``app``."""
    spring = typer.Typer(
        help="Custom torsion spring: finite elements, the paper's sweep, selection.",
        no_args_is_help=True,
    )

    @spring.command("analyse")
    def analyse_cmd(
        thickness_mm: float = typer.Option(
            8.0, "--E", help="Thickness E (mm).", callback=K.SPRING_THICKNESS_MM.callback
        ),
        corner_mm: float = typer.Option(
            2.8, "--R4", help="Inner corner radius R4 (mm).", callback=K.SPRING_LENGTH_MM.callback
        ),
        elements: int = typer.Option(
            3,
            "--elements",
            help="Number of flexible elements.",
            callback=K.SPRING_ELEMENTS.callback,
        ),
        shape: str = typer.Option("meander", "--shape", help="meander, z or spoke."),
        scaling: str = typer.Option(
            "straight-length",
            "--scaling",
            help="How D1-D3 follow R4: straight-length, proportional or fixed.",
        ),
        plots: Annotated[
            Path | None,
            typer.Option(
                "--plots", help="Write the stress field here.", callback=K.OUTPUT_DIR.callback
            ),
        ] = None,
        as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
        convergence: bool = typer.Option(
            False, "--convergence", help="Also run the mesh-convergence study (slower)."
        ),
    ) -> None:
        """Analyse one design (Table 1 with E and R4 changed) at 15 N m."""
        import dataclasses

        from kneesea.spring.analysis import analyse
        from kneesea.spring.geometry import DimensionScaling, FlexureShape, table1_geometry

        flexure = K.choose(FlexureShape, "--shape", shape)
        rule = K.choose(DimensionScaling, "--scaling", scaling)
        given = {"thickness_m": ("--E", thickness_mm), "corner_radius_m": ("--R4", corner_mm)}
        try:
            base = dataclasses.replace(table1_geometry(), n_elements=elements, shape=flexure)
            geometry = dataclasses.replace(
                base.with_corner_radius(corner_mm * 1e-3, rule), thickness_m=thickness_mm * 1e-3
            )
        except ParameterError as exc:  # a rule across the dimensions: say which option
            option, value = given.get(exc.field, ("geometry", exc.value))
            raise InputError(option, value, f"{exc.rule} (invalid geometry)") from None
        sizes = (2.0e-3, 1.4e-3, 1.0e-3, 0.7e-3, 0.5e-3, 0.35e-3) if convergence else None
        a = analyse(geometry, convergence_sizes_m=sizes)
        paper = _paper_spring_for(thickness_mm, corner_mm)
        out = a.to_dict()
        if paper is not None:
            out["paper"] = {
                "fem_stiffness_nm_per_rad": paper.fem_stiffness_nm_per_rad,
                "fem_peak_stress_pa": paper.fem_peak_stress_pa,
                "measured_stiffness_nm_per_rad": paper.model_stiffness_nm_per_rad,
                "mass_kg": paper.mass_kg,
            }
        if plots is not None:
            from kneesea.spring.plots import plot_stress_field

            out["plot"] = str(plot_stress_field(a, Path(plots) / "stress_field.png"))
        if as_json:
            typer.echo(dumps_json(out, indent=2))
            return
        rows = [
            (
                "stiffness (N m/rad)",
                f"{a.stiffness_nm_per_rad:.1f}",
                "fem_stiffness_nm_per_rad",
                1.0,
            ),
            ("peak von Mises (MPa)", f"{a.peak_von_mises_mpa:.0f}", "fem_peak_stress_pa", 1e-6),
            ("safety factor (-)", f"{a.safety_factor:.2f}", None, 1.0),
            ("mass (kg)", f"{a.mass_kg:.3f}", "mass_kg", 1.0),
        ]
        typer.echo(
            f"E = {thickness_mm:g} mm, R4 = {corner_mm:g} mm, {elements} x {shape}, "
            f"T = {a.torque_nm:g} N m, {a.dofs} dofs, {a.elapsed_s:.2f} s"
        )
        for label, value, key, scale in rows:
            ref = ""
            if paper is not None and key is not None:
                ref = f"   paper: {getattr(paper, key) * scale:g}"
            typer.echo(f"  {label:<22} {value:>8}{ref}")
        p = a.peak
        typer.echo(
            f"  peak at r = {p.radius_m * 1e3:.2f} mm ({p.x_m * 1e3:.2f}, {p.y_m * 1e3:.2f}) mm: "
            f"{p.feature.value}"
        )
        if a.convergence is not None:
            typer.echo(a.convergence.to_text())
        if plots is not None:
            typer.echo(f"wrote {out['plot']}")

    @spring.command("inverse")
    def inverse_cmd(
        out: Annotated[
            Path | None,
            typer.Option(
                "--out", help="Write the record (JSON) here.", callback=K.OUTPUT_FILE.callback
            ),
        ] = None,
        cache: Annotated[
            Path | None,
            typer.Option(
                "--cache",
                help="FEM cache (JSON), reused across runs.",
                callback=K.OUTPUT_FILE.callback,
            ),
        ] = None,
        as_json: bool = typer.Option(False, "--json", help="Print the record as JSON."),
        quiet: bool = typer.Option(False, "--quiet", help="No progress lines."),
    ) -> None:
        """Fit the spring's unpublished dimensions to the paper's FEM numbers and masses."""
        from kneesea.model.files import write_text_atomic
        from kneesea.spring.inverse import FemCache, inverse_record

        fem = FemCache(cache)
        record = inverse_record(fem, progress=None if quiet else lambda s: typer.echo(s, err=True))
        if out is not None:
            write_text_atomic(out, dumps_json(record, indent=1) + "\n", what="inverse record")
        if as_json:
            typer.echo(dumps_json(record, indent=2))
            return
        for name in ("default", "fitted"):
            g, m = record[name]["geometry"], record[name]["converged"]
            f5 = record[name]["fig5"]
            typer.echo(
                f"{name:>8}: {g['n_elements']} elements, connectors at r = "
                f"{g['inner_level_mm']:.2f} / {g['outer_level_mm']:.2f} mm, bore "
                f"{g['bore_radius_mm']:.2f} mm: k(8 mm) = {m['stiffness_at_8mm_nm_per_rad']:.1f} "
                f"N m/rad (paper 200), σ = {m['stress_at_8mm_mpa']:.0f} MPa (paper 541), "
                f"area {m['area_mm2']:.0f} mm² (Table 2: {record['targets']['area_mm2']:.0f}); "
                f"Fig. 5: k rises with R4 {f5['stiffness_rises']}, R² {f5['stiffness_r2']:.3f}, "
                f"σ falls {f5['stress_falls']}"
            )

    @spring.command("sweep")
    def sweep_cmd(
        out: Annotated[
            Path,
            typer.Option("--out", help="Results directory.", callback=K.OUTPUT_DIR.callback),
        ] = _DEFAULT_OUT,
        workers: int | None = typer.Option(
            None,
            "--workers",
            help="Local worker processes (default: CPU count).",
            callback=K.WORKERS.callback,
        ),
        scheduler: str | None = typer.Option(
            None,
            "--scheduler",
            help="Dask scheduler address, e.g. tcp://host:8786.",
            callback=K.SCHEDULER.callback,
        ),
        quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
    ) -> None:
        """Run (or resume) the 147-design sweep of section 3.1 and draw Fig. 5."""
        from kneesea.spring.plots import plot_sweep

        outcome = _run_sweep(out, workers, scheduler, quiet)
        a, b = plot_sweep(outcome.results, out)
        typer.echo(
            f"{len(outcome.results)} designs ({len(outcome.computed)} computed now, "
            f"{outcome.reused} reused) in {out / 'results.jsonl'}; plots {a.name}, {b.name}"
        )

    @spring.command("select")
    def select_cmd(
        stiffness: float = typer.Option(
            ...,
            "--stiffness",
            help="Target stiffness (N m/rad).",
            callback=K.SPRING_STIFFNESS_NM_PER_RAD.callback,
        ),
        out: Annotated[
            Path,
            typer.Option("--out", help="Sweep results directory.", callback=K.OUTPUT_DIR.callback),
        ] = _DEFAULT_OUT,
        min_safety_factor: float = typer.Option(
            1.8, "--min-safety-factor", callback=K.SAFETY_FACTOR.callback
        ),
        tolerance: float = typer.Option(
            0.03, "--tolerance", help="Relative stiffness band.", callback=K.TOLERANCE.callback
        ),
        workers: int | None = typer.Option(None, "--workers", callback=K.WORKERS.callback),
        scheduler: str | None = typer.Option(None, "--scheduler", callback=K.SCHEDULER.callback),
        as_json: bool = typer.Option(False, "--json"),
    ) -> None:
        """Lowest-stress design near a target stiffness (runs the sweep first if needed)."""
        from kneesea.spring.selection import NoFeasibleDesignError, select_design
        from kneesea.spring.sweep import SweepStore, paper_sweep_plan

        plan = paper_sweep_plan()
        store = SweepStore(out)
        have = store.load()
        if store.invalid_lines:
            typer.echo(
                f"note: {store.invalid_lines} lines of {store.results_path} are not valid "
                "results; their designs are computed again",
                err=True,
            )
        if any(p.key not in have for p in plan.designs()):
            typer.echo(f"sweep in {out} absent or incomplete: running it first", err=True)
            results = _run_sweep(out, workers, scheduler, quiet=True).results
        else:
            results = tuple(have[p.key] for p in plan.designs())
        try:
            sel = select_design(
                results,
                stiffness,
                min_safety_factor=min_safety_factor,
                stiffness_tolerance=tolerance,
            )
        except NoFeasibleDesignError as exc:
            typer.echo(f"no design: {exc}", err=True)
            raise typer.Exit(1) from exc
        d = sel.design
        if as_json:
            typer.echo(
                dumps_json({"selected": json.loads(d.to_json()), "candidates": len(sel.candidates)})
            )
            return
        typer.echo(
            f"{d.key}: {d.stiffness_nm_per_rad:.1f} N m/rad, {d.peak_von_mises_mpa:.0f} MPa, "
            f"safety factor {d.safety_factor:.2f}, mass {d.mass_kg:.3f} kg "
            f"({len(sel.candidates)} candidates)"
        )

    app.add_typer(spring, name="spring")
