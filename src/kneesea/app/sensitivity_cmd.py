"""``kneesea sensitivity``: which unpublished parameter moves which section-4–5 number (Morris).

::

    kneesea sensitivity [--samples R] [--levels P] [--seed S] [--full]
                        [--workers N | --scheduler ADDRESS] [--json] [--out DIR]
    kneesea sensitivity --sobol N [--sobol-n EXPERIMENT=N ...] [--variant V]
                        [--experiments E1,E2,...] [--resume] [--seed S] [--full]
                        [--workers N | --scheduler ADDRESS] [--json] [--out DIR]

runs :func:`kneesea.experiments.sensitivity.run_morris` on the compiled kernel over Dask
(:func:`kneesea.cluster.dask_client`: local worker processes by default, a running
scheduler with ``--scheduler``) and writes ``DIR/sensitivity.json`` (default
``out/sensitivity``), which ``kneesea reproduce --out out`` puts in its report without
rerunning. ``R`` trajectories of 17 points each (16 parameters); ``--full`` uses the full
records of ``reproduce`` instead of ``--quick``'s (about 3 × slower).

``--sobol N`` instead computes first-order and total Sobol indices of the section-4–5
numbers (:func:`kneesea.experiments.sensitivity.sobol_by_experiment`: one Saltelli analysis
per experiment and loop variant, base sample N — a power of two — over the parameters the
shipped Morris screening says enter it; γ, which nothing enters, is listed with
S1 = ST = 0 by construction). ``--sobol-n EXPERIMENT=N`` (repeatable) gives one experiment
its own N, ``--variant as-built|as-designed|both`` (default both) and ``--experiments``
(comma-separated, default all) choose what runs. Each analysis is merged into
``DIR/sobol.json`` as soon as it ends (an analysis of the same experiment and variant
replaces the one in the file, the others stay), with its provenance: the command as given,
the commit (and whether the package's source was the commit's: :mod:`kneesea.app.provenance`),
workers, wall time and the load average; so a
run can be made in pieces and an interrupted one loses only the analysis under way.
``--resume`` skips the analyses the file already holds at the same N, seed and records.
Delete the file to start afresh.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any

import typer

from kneesea.app import options as K

__all__ = ["register", "run_sensitivity"]


def run_sensitivity(
    settings: Any,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    argv: Sequence[str] = ("sensitivity",),
) -> Any:
    """Run the screening of ``settings`` on a Dask client; the :class:`SensitivityResult`
    (its provenance records ``argv``, the command line after ``kneesea``)."""
    from kneesea.app.provenance import kernel_run_provenance
    from kneesea.cluster import dask_client
    from kneesea.experiments.sensitivity import bound_model, run_morris

    with dask_client(workers=workers, scheduler=scheduler) as client:
        n = len(client.scheduler_info().get("workers", {}))
        return run_morris(
            bound_model(settings),
            settings,
            client=client,
            provenance=kernel_run_provenance(n, scheduler, argv),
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
        sobol_n: Annotated[
            list[str] | None,
            typer.Option(
                "--sobol-n", help="--sobol: EXPERIMENT=N, that experiment's own N (repeatable)."
            ),
        ] = None,
        variant: Annotated[
            str,
            typer.Option("--variant", help="--sobol: as-built, as-designed or both."),
        ] = "both",
        experiments: Annotated[
            str | None,
            typer.Option("--experiments", help="--sobol: comma-separated experiments (all)."),
        ] = None,
        resume: Annotated[
            bool,
            typer.Option("--resume", help="--sobol: skip analyses DIR/sobol.json holds at N."),
        ] = False,
    ) -> None:
        """Morris screening of every section-4-5 number against every unpublished parameter."""
        import sys

        from kneesea.experiments.sensitivity import MorrisSettings
        from kneesea.model.files import dumps_json

        if sobol is not None:
            _sobol(
                sobol,
                per_experiment=sobol_n,
                variant=variant,
                experiments=experiments,
                resume=resume,
                seed=seed,
                full=full,
                workers=workers,
                scheduler=scheduler,
                json_out=json_out,
                out=out,
                argv=sys.argv[1:],
            )
            return

        settings = MorrisSettings(trajectories=samples, levels=levels, seed=seed, quick=not full)
        result = run_sensitivity(settings, workers=workers, scheduler=scheduler, argv=sys.argv[1:])
        out.mkdir(parents=True, exist_ok=True)
        path = result.save(out / "sensitivity.json")
        if json_out:
            typer.echo(dumps_json(result.to_dict(), indent=1))
            return
        _print(result)
        typer.echo(f"wrote {path} ({result.n_points} points in {result.elapsed_s:.0f} s)")


def _sobol_n(items: list[str] | None) -> dict[Any, int]:
    """``--sobol-n EXPERIMENT=N`` items → {experiment: N}."""
    from kneesea.experiments.registry import ExperimentId
    from kneesea.experiments.sensitivity import SECTION_45, check_base_samples
    from kneesea.model.validation import InputError

    allowed = ", ".join(e.value for e in SECTION_45)
    out: dict[Any, int] = {}
    for item in items or ():
        name, _, n = item.partition("=")
        try:
            exp = ExperimentId(name.strip())
            if exp not in SECTION_45:
                raise ValueError
            out[exp] = check_base_samples("--sobol-n", int(n))
        except ValueError:
            raise InputError(
                "--sobol-n",
                item,
                f"must be EXPERIMENT=N, EXPERIMENT one of {allowed}, N a power of two",
            ) from None
    return out


def _experiments(text: str | None) -> tuple[Any, ...]:
    from kneesea.experiments.registry import ExperimentId
    from kneesea.experiments.sensitivity import SECTION_45
    from kneesea.model.validation import InputError

    if text is None:
        return SECTION_45
    allowed = ", ".join(e.value for e in SECTION_45)
    out = []
    for name in (x.strip() for x in text.split(",") if x.strip()):
        try:
            exp = ExperimentId(name)
        except ValueError:
            exp = None
        if exp not in SECTION_45:
            raise InputError("--experiments", name, f"must be among {allowed}")
        out.append(exp)
    if not out:
        raise InputError("--experiments", text, f"must name at least one of {allowed}")
    return tuple(out)


def _variants(text: str) -> tuple[Any, ...]:
    from kneesea.experiments.registry import LoopVariant

    if text.replace("_", "-") == "both":
        return tuple(LoopVariant)
    return (K.choose(LoopVariant, "--variant", text.replace("-", "_")),)


def _sobol(
    n: int,
    *,
    per_experiment: list[str] | None,
    variant: str,
    experiments: str | None,
    resume: bool,
    seed: int,
    full: bool,
    workers: int | None,
    scheduler: str | None,
    json_out: bool,
    out: Path,
    argv: list[str],
) -> None:
    import datetime
    import json
    import os

    from kneesea.app.provenance import kernel_run_provenance
    from kneesea.app.report_calibration import shipped
    from kneesea.cluster import dask_client
    from kneesea.experiments.registry import ExperimentId
    from kneesea.experiments.sensitivity import (
        SobolSettings,
        load_result,
        merge_sobol,
        sobol_by_experiment,
        sobol_key,
    )
    from kneesea.model.files import dumps_json, read_text, write_text_atomic

    settings = SobolSettings(base_samples=n, seed=seed, quick=not full, variants=_variants(variant))
    base_n = _sobol_n(per_experiment)
    exps = _experiments(experiments)
    screening = load_result(shipped("sensitivity.json"))
    path = out / "sobol.json"
    doc: dict[str, Any] | None = None
    if path.exists():
        doc = json.loads(read_text(path, what="Sobol result (JSON)"))
    skip: set[Any] = set()
    if resume and doc is not None:
        for e in doc["experiments"]:
            exp_n = base_n.get(ExperimentId(e["experiment"]), n)
            if (
                (e["N"] == exp_n or not e.get("runs"))
                and e.get("seed") == seed
                and bool(e.get("quick")) == (not full)
            ):
                skip.add(sobol_key(e))
    out.mkdir(parents=True, exist_ok=True)
    prov = kernel_run_provenance(None, scheduler, argv) | {
        "screening_commit": screening.provenance.get("commit"),
    }

    def save(one: dict[str, Any]) -> None:
        nonlocal doc
        for e in one["experiments"]:
            e["provenance"] = prov | {
                "finished_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
                "load_average_1_5_15min": [round(x, 2) for x in os.getloadavg()],
            }
        doc = merge_sobol(doc, one)
        doc["provenance"] = _merged_provenance(doc)
        write_text_atomic(path, dumps_json(doc, indent=1), what="Sobol result")

    with dask_client(workers=workers, scheduler=scheduler) as client:
        prov["workers"] = len(client.scheduler_info().get("workers", {}))
        ran = sobol_by_experiment(
            screening,
            settings,
            base_samples=base_n,
            experiments=exps,
            skip=skip,
            client=client,
            on_entry=save,
            progress=None if json_out else typer.echo,
        )
    if doc is None:  # nothing ran and there was no file
        doc = merge_sobol(None, ran)
        doc["provenance"] = _merged_provenance(doc)
        write_text_atomic(path, dumps_json(doc, indent=1), what="Sobol result")
    if json_out:
        typer.echo(dumps_json(doc, indent=1))
        return
    typer.echo(
        f"wrote {path} ({len(ran['experiments'])} analyses in {ran['elapsed_s']:.0f} s; "
        f"{len(doc['experiments'])} in the file)"
    )


def _merged_provenance(doc: dict[str, Any]) -> dict[str, Any]:
    """What made a merged Sobol document: every analysis's commit and command, and whether
    every one ran on its commit's source (:func:`kneesea.app.provenance.source_is_clean`)."""
    from kneesea.app.provenance import source_is_clean

    provs = [e.get("provenance", {}) for e in doc["experiments"]]
    return {
        "commits": sorted({str(p["commit"]) for p in provs if "commit" in p}),
        "commands": list(dict.fromkeys(str(p["command"]) for p in provs if "command" in p)),
        "source_clean": all(source_is_clean(p) is True for p in provs),
        "engine": "kernel",
        "note": "per analysis: experiments[i].provenance",
    }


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
