"""``kneesea calibrate``: fit the unpublished parameters — to a device's logs, or to the paper.

::

    kneesea calibrate --recordings DIR [--parameters a,b,...] [--json] [--out config.toml]
    kneesea calibrate --paper [--variant as-built|as-designed] [--method de|local]
                      [--generations G] [--population P] [--iterations N] [--search M]
                      [--start FILE.json | --resume FILE.json]
                      [--reach [--reach-search M] [--reach-runs N]]
                      [--workers N | --scheduler ADDRESS] [--json]
                      [--out config.toml] [--result FILE.json]

``--recordings DIR``: a digital twin (:mod:`kneesea.experiments.twin`) — the device's
unpublished drive parameters (current limits, I²t, gear efficiency and friction, velocity
filter, delay) fitted by replaying every session of DIR (telemetry logs of ``kneesea run``:
torque and impedance sessions) on the simulator and matching the measured torque's time series
and frequency response, with a standard deviation for each from the Newey–West sandwich
covariance (robust to the residual's correlation in time, which a recording the model did not
make has; the JSON output names the estimator and gives Gauss–Newton's beside it), and, where
the loop sat at its current limit, from a block jackknife and the twin's measured resolution
there.

``--paper``: the joint calibration of :mod:`kneesea.experiments.calibration` on the training
half of the paper's section-4–5 numbers (Figs. 14 and 16), reporting the held-out half (γ,
Table 5, Figs. 18–19). ``--method de`` (the default) minimises the training cost by
differential evolution (``--population P`` × variables per generation, at most
``--generations G``, every generation run at once on the Dask workers) and records the cost
trace and whether the population converged; ``--method local`` is the bounded least-squares
fit from the best of ``--search`` Latin-hypercube points, ``--iterations`` Jacobians.
``--start FILE.json`` puts the values of an earlier result into the first population;
``--resume FILE.json`` continues an earlier differential evolution from its saved final
population, random state and trace for ``--generations`` more (0: only evaluate it again,
e.g. to run ``--reach`` on it); the file must be of the same ``--variant`` and parameters
(otherwise one line, exit code 2) and its population size is kept. While it runs, the
differential evolution writes a resumable checkpoint after every generation beside the
result (``calibration.VARIANT.checkpoint.json``, removed when the run ends): a run stopped
midway is resumed from it. The result records every
segment (commit, command line, generations, runs, time) in ``provenance.segments``.
``--reach`` then bounds every held-out number that misses the paper by more than 20 % over
the admissible box and says why it misses (:mod:`kneesea.experiments.reach`: ``--reach-search``
Latin-hypercube points and ``--reach-runs`` Powell runs a number; written beside the result as
``reach.VARIANT.json``). ``--result`` (default
``out/calibration/calibration.VARIANT.json``) is what ``kneesea reproduce`` puts in its report.

``--out config.toml`` writes the fitted values as a TOML file of overrides of the experiment
configuration (nested tables of dotted paths), which ``kneesea reproduce --config`` reads.
Bad input (a directory without logs, an unknown parameter, a log that cannot be replayed) ends
in one line and exit code 2.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from kneesea.app import options as K
from kneesea.model.validation import NO_VALUE, InputError

__all__ = ["register"]


def _parameters(text: str | None, allowed: tuple[str, ...]) -> tuple[str, ...]:
    if text is None:
        return allowed
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in allowed]
    if bad or not names:
        raise InputError(
            "--parameters", text, f"must be a comma-separated subset of {', '.join(allowed)}"
        )
    return names


def _write_preset(out: Path, values: dict[str, float], header: str) -> Path:
    from kneesea.experiments.calibration import preset_toml
    from kneesea.model.files import write_text_atomic

    return write_text_atomic(out, preset_toml(values, header), what="configuration")


def _twin(recordings: Path, parameters: str | None, json_out: bool, out: Path | None) -> None:
    from kneesea.experiments.twin import TWIN_PARAMETERS, fit_twin, read_sessions
    from kneesea.experiments.unpublished import unpublished
    from kneesea.model.files import dumps_json

    names = _parameters(parameters, TWIN_PARAMETERS)
    sessions = read_sessions(recordings)
    fit = fit_twin(sessions, parameters=names)
    if out is not None:
        _write_preset(
            out,
            fit.values,
            f"kneesea calibrate --recordings {recordings}: {len(sessions)} session(s), "
            f"residual std {fit.residual_std:.3g}",
        )
    if json_out:
        typer.echo(dumps_json(fit.to_dict(), indent=1))
        return
    typer.echo(
        f"{len(sessions)} session(s) replayed {fit.n_evaluations} times in {fit.elapsed_s:.0f} s"
    )
    for n, v in fit.values.items():
        p = unpublished(n)
        sd = fit.std.get(n)
        pm = "" if sd is None else ("  (not determined)" if sd != sd else f" ± {sd:.3g}")
        typer.echo(f"  {n:24s} {v:.4g}{pm} {p.unit}   [{p.path}]")
    typer.echo(
        "  (± one standard deviation: Newey–West sandwich, linearised; at the current limit "
        "the block jackknife's and the twin's resolution there; the sessions' "
        "random-effects interval where they disagree, see the notes)"
    )
    for note in fit.notes:
        typer.echo(f"  note: {note}")
    for s, e in fit.sessions.items():
        typer.echo(f"  {s}: rms torque error {e:.3g} N m")
    if out is not None:
        typer.echo(f"wrote {out}")


def _paper(
    variant: str,
    iterations: int,
    search: int,
    workers: int | None,
    scheduler: str | None,
    json_out: bool,
    out: Path | None,
    result: Path | None,
    method: str = "de",
    generations: int = 10,
    population: int = 2,
    with_reach: bool = False,
    start: Path | None = None,
    resume: Path | None = None,
    reach_search: int = 16,
    reach_runs: int = 60,
) -> None:
    from kneesea.app.options import choose
    from kneesea.app.provenance import kernel_run_provenance
    from kneesea.cluster import dask_client
    from kneesea.experiments.calibration import (
        Half,
        TrainingModel,
        calibrate,
        calibrate_global,
        check_resumable,
        energies_differ,
        load_calibration,
        model_fingerprint,
    )
    from kneesea.experiments.config import ExperimentConfig
    from kneesea.experiments.registry import LoopVariant
    from kneesea.experiments.sensitivity import MorrisSettings, bound_model, section_45_tasks
    from kneesea.model.files import dumps_json

    v = choose(LoopVariant, "--variant", variant.replace("-", "_"))
    # the files are read and checked before any worker starts
    resumed = None if resume is None else load_calibration(resume)
    if resumed is not None:
        check_resumable(resumed, v, source=str(resume))
        differs = energies_differ(resumed, model_fingerprint())
        if differs is not None:
            typer.echo(
                f"note: {resume} was computed by another model ({differs}): its "
                f"{len(resumed.settings['final_population'])} saved energies are not reused, "
                "the population is run again",
                err=True,
            )
    start_values = None
    start_commit = None
    if start is not None:
        started = load_calibration(start)
        start_values = dict(started.values)
        start_commit = started.provenance.get("commit", "unknown")
    settings = MorrisSettings(variants=(v,))
    full = bound_model(settings)
    train = TrainingModel(v, ExperimentConfig.of_records(settings.quick))
    path = result or Path("out/calibration") / f"calibration.{v.value}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    with dask_client(workers=workers, scheduler=scheduler) as client:
        n = len(client.scheduler_info().get("workers", {}))
        extra: dict[str, Any] = {}
        if start is not None:
            # the commit, not only the path: the file may hold another result later
            extra["start_from"] = (
                f"the values of a calibration made at commit {start_commit} ({start}) in the "
                "first population"
            )
            extra["start_commit"] = start_commit
        common: dict[str, Any] = {
            "client": client,
            "full_model": full,
            "settings": {"quick": True, "tasks": [t.key for t in section_45_tasks((v,))]} | extra,
            "provenance": kernel_run_provenance(n, scheduler),
        }
        if method == "de":
            # after every generation a resumable checkpoint: a run stopped midway loses at
            # most one generation (kneesea calibrate --paper --resume CHECKPOINT)
            ckpt = path.with_name(path.name.removesuffix(".json") + ".checkpoint.json")
            res = calibrate_global(
                train,
                v,
                generations=generations,
                population=population,
                start=start_values,
                resume=resumed,
                checkpoint=lambda r: r.save(ckpt),
                **common,
            )
            ckpt.unlink(missing_ok=True)
        else:
            res = calibrate(train, v, max_iterations=iterations, search=search, **common)
        res.save(path)
        if with_reach:
            import time

            from kneesea.app.report_calibration import shipped
            from kneesea.experiments.reach import held_out_reach, save_reach
            from kneesea.experiments.sensitivity import load_result

            t0 = time.perf_counter()
            reports = held_out_reach(
                res,
                load_result(shipped("sensitivity.json")),
                client=client,
                search=reach_search,
                local_runs=reach_runs,
            )
            save_reach(
                reports,
                path.parent / f"reach.{v.value}.json",
                {
                    "variant": v.value,
                    "search": reach_search,
                    "local_runs": reach_runs,
                    "tolerance": 0.2,
                    "calibration_commit": res.provenance.get("commit"),
                    "calibration": str(path),
                    "elapsed_s": time.perf_counter() - t0,
                    "provenance": common["provenance"],
                },
            )
            for r in reports:
                typer.echo(f"  held out {r.reach.id}: {r.why.value}")
    if out is not None:
        _write_preset(
            out,
            res.values,
            f"kneesea calibrate --paper --variant {v.value}: fitted on the training half "
            "(Figs. 14, 16) only\n"
            f"{res.provenance.get('command')} (commit {res.provenance.get('commit')}, "
            f"{res.settings.get('generations_run', '?')} generations, converged: "
            f"{res.settings.get('converged', '?')})",
        )
    if json_out:
        typer.echo(dumps_json(res.to_dict(), indent=1))
        return
    for h in Half:
        rows = res.half(h)
        typer.echo(
            f"{h.value}: {res.within(h, calibrated=False)}/{len(rows)} within 20 % at the "
            f"default, {res.within(h)}/{len(rows)} calibrated"
        )
    typer.echo(f"wrote {path}" + (f" and {out}" if out is not None else ""))


def register(app: typer.Typer) -> None:
    """Add ``calibrate`` to the application."""

    @app.command("calibrate")
    def calibrate_cmd(
        recordings: Annotated[
            Path | None,
            typer.Option(
                "--recordings",
                help="Directory of telemetry logs of kneesea run (torque and impedance sessions).",
            ),
        ] = None,
        paper: Annotated[
            bool, typer.Option("--paper", help="Fit to the training half of the paper's numbers.")
        ] = False,
        parameters: Annotated[
            str | None,
            typer.Option("--parameters", help="Comma-separated subset to fit (--recordings)."),
        ] = None,
        variant: Annotated[
            str, typer.Option("--variant", help="Loop variant (--paper): as-built or as-designed.")
        ] = "as-built",
        method: Annotated[
            str,
            typer.Option("--method", help="--paper: de (differential evolution) or local."),
        ] = "de",
        generations: Annotated[
            int, typer.Option("--generations", help="Most generations (--paper --method de).")
        ] = 10,
        population: Annotated[
            int,
            typer.Option("--population", help="Population per variable (--paper --method de)."),
        ] = 2,
        with_reach: Annotated[
            bool,
            typer.Option("--reach", help="--paper: bound and explain each missed held-out number."),
        ] = False,
        reach_search: Annotated[
            int,
            typer.Option("--reach-search", help="--reach: Latin-hypercube points a number."),
        ] = 16,
        reach_runs: Annotated[
            int, typer.Option("--reach-runs", help="--reach: Powell runs a number.")
        ] = 60,
        start: Annotated[
            Path | None,
            typer.Option(
                "--start",
                help="--paper --method de: a calibration JSON whose values enter the first "
                "population.",
            ),
        ] = None,
        resume: Annotated[
            Path | None,
            typer.Option(
                "--resume",
                help="--paper --method de: continue this calibration JSON's population for "
                "--generations more (0: evaluate it again).",
            ),
        ] = None,
        iterations: Annotated[
            int,
            typer.Option("--iterations", help="Most fit iterations per delay (--method local)."),
        ] = 8,
        search: Annotated[
            int,
            typer.Option("--search", help="Latin-hypercube points first (--method local)."),
        ] = 32,
        workers: Annotated[
            int | None,
            typer.Option("--workers", help="Local worker processes.", callback=K.WORKERS.callback),
        ] = None,
        scheduler: Annotated[
            str | None,
            typer.Option(
                "--scheduler", help="Dask scheduler address.", callback=K.SCHEDULER.callback
            ),
        ] = None,
        json_out: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
        out: Annotated[
            Path | None,
            typer.Option(
                "--out",
                help="Write the fitted values as a TOML configuration.",
                callback=K.OUTPUT_FILE.callback,
            ),
        ] = None,
        result: Annotated[
            Path | None,
            typer.Option(
                "--result", help="Where --paper writes its JSON.", callback=K.OUTPUT_FILE.callback
            ),
        ] = None,
    ) -> None:
        """Fit the unpublished parameters to a device's recordings or to the paper."""
        if (recordings is None) == (not paper):
            raise InputError(
                "--recordings/--paper", NO_VALUE, "give exactly one of --recordings DIR or --paper"
            )
        if recordings is not None:
            _twin(recordings, parameters, json_out, out)
        else:
            if iterations < 1 or iterations > 200:
                raise InputError("--iterations", iterations, "must be a whole number in [1, 200]")
            if search < 0 or search > 10_000:
                raise InputError("--search", search, "must be a whole number in [0, 10000]")
            if method not in ("de", "local"):
                raise InputError("--method", method, "must be de or local")
            if start is not None and resume is not None:
                raise InputError("--start/--resume", NO_VALUE, "give at most one of them")
            if (start is not None or resume is not None) and method != "de":
                raise InputError("--method", method, "must be de with --start or --resume")
            least = 0 if resume is not None else 1
            if generations < least or generations > 1000:
                raise InputError(
                    "--generations",
                    generations,
                    f"must be a whole number in [{least}, 1000]"
                    + ("" if least == 0 else " (0 only with --resume)"),
                )
            if not 0 <= reach_search <= 10_000 or not 1 <= reach_runs <= 10_000:
                raise InputError(
                    "--reach-search/--reach-runs",
                    f"{reach_search}/{reach_runs}",
                    "must be whole numbers in [0, 10000] and [1, 10000]",
                )
            if population < 1 or population > 100:
                raise InputError("--population", population, "must be a whole number in [1, 100]")
            _paper(
                variant,
                iterations,
                search,
                workers,
                scheduler,
                json_out,
                out,
                result,
                method,
                generations,
                population,
                with_reach,
                start,
                resume,
                reach_search,
                reach_runs,
            )
