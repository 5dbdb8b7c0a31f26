"""``kneesea sensitivity``: which unpublished parameter moves which section-4–5 number (Morris).

::

    kneesea sensitivity [--samples R] [--levels P] [--seed S] [--full]
                        [--workers N | --scheduler ADDRESS] [--json] [--out DIR]
    kneesea sensitivity --sobol N [--seed S] [--full] [--workers N | --scheduler ADDRESS]
                        [--json] [--out DIR]

runs :func:`kneesea.experiments.sensitivity.run_morris` on the compiled kernel over Dask
(:func:`kneesea.cluster.dask_client`: local worker processes by default, a running
scheduler with ``--scheduler``) and writes ``DIR/sensitivity.json`` (default
``out/sensitivity``), which ``kneesea reproduce --out out`` puts in its report without
rerunning. ``R`` trajectories of 17 points each (16 parameters); ``--full`` uses the full
records of ``reproduce`` instead of ``--quick``'s (about 3 × slower).

``--sobol N`` instead computes first-order and total Sobol indices of the as-built
section-4–5 numbers (:func:`kneesea.experiments.sensitivity.sobol_by_experiment`: one
Saltelli analysis per experiment, base sample N — a power of two — over the parameters the
shipped Morris screening says enter it) and writes ``DIR/sobol.json``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from kneesea.app import options as K

__all__ = ["register", "run_sensitivity"]


def _provenance(workers: int | None, scheduler: str | None) -> dict[str, Any]:
    import subprocess

    from kneesea import __version__

    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            cwd=Path(__file__).resolve().parent,
            check=False,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return {
        "kneesea": __version__,
        "commit": commit or "unknown",
        "engine": "kernel",
        "workers": workers,
        "scheduler": scheduler or "local",
        "command": "kneesea sensitivity",
    }


def run_sensitivity(
    settings: Any, *, workers: int | None = None, scheduler: str | None = None
) -> Any:
    """Run the screening of ``settings`` on a Dask client; the :class:`SensitivityResult`."""
    from kneesea.cluster import dask_client
    from kneesea.experiments.sensitivity import bound_model, run_morris

    with dask_client(workers=workers, scheduler=scheduler) as client:
        n = len(client.scheduler_info().get("workers", {}))
        return run_morris(
            bound_model(settings),
            settings,
            client=client,
            provenance=_provenance(n, scheduler),
        )


def register(app: typer.Typer) -> None:
    """Add ``sensitivity`` to the application."""

    @app.command("sensitivity")
    def sensitivity(
        samples: Annotated[
            int, typer.Option("--samples", help="Morris trajectories r (each k + 1 points).")
        ] = 4,
        levels: Annotated[int, typer.Option("--levels", help="Morris grid levels (4-10).")] = 4,
        seed: Annotated[int, typer.Option("--seed", help="Seed of the Morris design.")] = 2015,
        full: Annotated[
            bool, typer.Option("--full", help="Full records instead of --quick's.")
        ] = False,
        workers: Annotated[
            int | None,
            typer.Option("--workers", help="Local worker processes.", callback=K.WORKERS.callback),
        ] = None,
        scheduler: Annotated[
            str | None,
            typer.Option(
                "--scheduler",
                help="Dask scheduler address (default: a local cluster).",
                callback=K.SCHEDULER.callback,
            ),
        ] = None,
        json_out: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
        out: Annotated[
            Path,
            typer.Option("--out", help="Output directory.", callback=K.OUTPUT_DIR.callback),
        ] = Path("out/sensitivity"),
        sobol: Annotated[
            int | None,
            typer.Option("--sobol", help="Sobol indices with base sample N (a power of two)."),
        ] = None,
    ) -> None:
        """Morris screening of every section-4-5 number against every unpublished parameter."""
        from kneesea.experiments.sensitivity import MorrisSettings
        from kneesea.model.files import dumps_json

        if sobol is not None:
            _sobol(sobol, seed, full, workers, scheduler, json_out, out)
            return

        settings = MorrisSettings(trajectories=samples, levels=levels, seed=seed, quick=not full)
        result = run_sensitivity(settings, workers=workers, scheduler=scheduler)
        out.mkdir(parents=True, exist_ok=True)
        path = result.save(out / "sensitivity.json")
        if json_out:
            typer.echo(dumps_json(result.to_dict(), indent=1))
            return
        _print(result)
        typer.echo(f"wrote {path} ({result.n_points} points in {result.elapsed_s:.0f} s)")


def _sobol(
    n: int,
    seed: int,
    full: bool,
    workers: int | None,
    scheduler: str | None,
    json_out: bool,
    out: Path,
) -> None:
    from kneesea.app.report_calibration import shipped
    from kneesea.cluster import dask_client
    from kneesea.experiments.sensitivity import SobolSettings, load_result, sobol_by_experiment
    from kneesea.model.files import dumps_json, write_text_atomic

    settings = SobolSettings(base_samples=n, seed=seed, quick=not full)
    screening = load_result(shipped("sensitivity.json"))
    with dask_client(workers=workers, scheduler=scheduler) as client:
        k = len(client.scheduler_info().get("workers", {}))
        doc = sobol_by_experiment(screening, settings, client=client)
    doc["provenance"] = _provenance(k, scheduler) | {"command": "kneesea sensitivity --sobol"}
    doc["screening_commit"] = screening.provenance.get("commit")
    out.mkdir(parents=True, exist_ok=True)
    path = write_text_atomic(out / "sobol.json", dumps_json(doc, indent=1), what="Sobol result")
    if json_out:
        typer.echo(dumps_json(doc, indent=1))
        return
    for e in doc["experiments"]:
        typer.echo(
            f"{e['experiment']}: N = {e['N']}, {len(e['parameters'])} parameters, {e['runs']} runs"
        )
    typer.echo(f"wrote {path} ({doc['elapsed_s']:.0f} s)")


def _print(result: Any) -> None:
    from rich.table import Table

    from kneesea.app.terminal import output_console

    table = Table(title="Morris μ*/|value| (≥ 5 %: the parameter moves the number)")
    for col in ("number", "default", "paper", "sampled range", "moved by"):
        table.add_column(col)
    for o in result.outputs:
        rng = "n.d." if o.low is None else f"{o.low:.3g} – {o.high:.3g}"
        if o.n_missing:
            moved = f"not determined at {o.n_missing} points"
        elif o.fixed:
            moved = "nothing (fixed)"
        else:
            rel = dict(zip(o.names, o.relative_mu_star, strict=True))
            moved = ", ".join(f"{n} {100 * rel[n]:.0f} %" for n in o.moved_by[:3]) or "—"
        table.add_row(
            o.id,
            "n.d." if o.default is None else f"{o.default:.3g}",
            "—" if o.paper is None else f"{o.paper:g}",
            rng,
            moved,
        )
    output_console().print(table)
