"""``kneesea reproduce``: every experiment of the paper on the simulator, and the full report.

::

    kneesea reproduce [--out DIR] [--quick] [--workers N] [--set PATH=VALUE ...]
                      [--config FILE.toml] [--preset NAME] [--format parquet|csv]
                      [--engine runtime|kernel] [--only PREFIX ...]

writes

* ``DIR/results.json`` — one record per registry id (``docs/experiments.md``):
  ``{"id", "quantity", "unit", "paper", "kneesea", "explanation", ...}``;
* ``DIR/index.html`` — the self-contained report (figures inline);
* ``DIR/data/`` — the raw time series of every run (Parquet or CSV, columns named with units);
* ``DIR/config.json`` — every parameter the run used, as dotted paths;
* ``DIR/designs/`` — the torque-controller designs the experiments ran.

``--engine runtime`` (the default) runs every experiment through the runtime of ``kneesea run``
on the simulated orthosis (:mod:`kneesea.experiments.engine`); ``--engine kernel`` on the
compiled kernel. ``--only torque_bandwidth.spring3`` (repeatable) runs only the experiments
whose result ids start with the prefix; the other ids are "Not run." in ``results.json``.

``--set sea.drive.peak_current_a=20`` (repeatable) or ``--config FILE.toml`` (nested tables of
the same paths) change any parameter of :class:`~kneesea.experiments.config.ExperimentConfig`.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from kneesea.app import options as K
from kneesea.model.validation import InputError

if TYPE_CHECKING:
    from kneesea.app.report import ReportSection
    from kneesea.experiments.config import ExperimentConfig
    from kneesea.experiments.outcome import TaskOutcome
    from kneesea.experiments.records import ResultRecord

__all__ = ["ReproduceSummary", "parse_set", "register", "reproduce", "write_run_configuration"]


def parse_set(items: list[str]) -> dict[str, Any]:
    """``["a.b=1.5", "c=as-built", "d=true"]`` → ``{"a.b": 1.5, "c": "as-built", "d": True}``."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise InputError("--set", item, "expected PATH=VALUE, e.g. sea.drive.peak_current_a=20")
        text = raw.strip()
        value: Any
        if text.lower() in ("true", "false"):
            value = text.lower() == "true"
        else:
            try:
                value = int(text)
            except ValueError:
                try:
                    value = float(text)
                except ValueError:
                    value = text
        out[key.strip()] = value
    return out


class ReproduceSummary:
    """What a reproduction produced (for callers and tests)."""

    def __init__(
        self,
        out_dir: Path,
        records: list[ResultRecord],
        outcomes: list[TaskOutcome],
        seconds: float,
    ) -> None:
        self.out_dir = out_dir
        self.records = records
        self.outcomes = outcomes
        self.seconds = seconds


def _json_default(obj: object) -> object:
    import enum

    if isinstance(obj, enum.Enum):
        return obj.value
    return repr(obj)


def write_run_configuration(
    out_dir: Path,
    config: ExperimentConfig,
    *,
    quick: bool = False,
    overrides: dict[str, Any] | None = None,
) -> Path:
    """Write ``OUT/config.json``: every parameter of the run as dotted paths (``parameters``),
    the ``--set``/``--config`` overrides and ``quick``. ``kneesea identify`` reads it back
    for the raw data in ``OUT/data/`` (:func:`kneesea.app.identify_cmd.run_configuration`)."""
    from kneesea.experiments.config import flatten
    from kneesea.model.files import write_text_atomic

    cfg = {
        k: (None if isinstance(v, float) and not math.isfinite(v) else v)
        for k, v in flatten(config).items()
    }
    path = out_dir / "config.json"
    write_text_atomic(
        path,
        json.dumps(
            {"quick": quick, "overrides": overrides or {}, "parameters": cfg},
            indent=1,
            default=_json_default,
        ),
    )
    return path


def reproduce(
    out_dir: Path,
    config: ExperimentConfig,
    *,
    workers: int = 1,
    data_format: str = "parquet",
    quick: bool = False,
    overrides: dict[str, Any] | None = None,
    progress: bool = True,
    only: Sequence[str] = (),
) -> ReproduceSummary:
    """Run every registry task and write results.json, index.html, data/, config.json, designs/."""
    import concurrent.futures as cf
    import contextlib

    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from kneesea.app.report import write_report
    from kneesea.app.report_calibration import calibration_report
    from kneesea.app.report_comparison import comparison_report
    from kneesea.app.report_figures import build_figures
    from kneesea.app.report_gaps import spring_geometry_section
    from kneesea.app.report_limits import limiting_factors
    from kneesea.app.report_text import report_preamble, report_sections
    from kneesea.experiments.designs import make_designs
    from kneesea.experiments.records import check_complete, write_records
    from kneesea.experiments.registry import ExperimentId, tasks, tasks_for_prefixes
    from kneesea.experiments.runner import records_from_outcomes, run_tasks

    t0 = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    data_dir = out_dir / "data"
    design_dir = out_dir / "designs"
    design_dir.mkdir(exist_ok=True)
    all_tasks = list(tasks_for_prefixes(only) if only else tasks())
    with (
        contextlib.ExitStack() as stack,
        Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("{task.completed}/{task.total}"),
            TimeElapsedColumn(),
            disable=not progress,
            transient=False,
        ) as bar,
    ):
        # the spring-geometry section (four FEM solves) belongs to the spring experiments; it
        # depends on no run, so with workers it is computed beside the syntheses and experiments
        spring_section: Callable[[], ReportSection] | None = None
        if any(t.experiment is ExperimentId.SPRING_CHARACTERISATION for t in all_tasks):
            spring_section = spring_geometry_section
            if workers > 1:
                side = stack.enter_context(cf.ProcessPoolExecutor(max_workers=1))
                spring_section = side.submit(spring_geometry_section).result
        syn = bar.add_task("synthesising torque controllers", total=1)
        designs, synthesis = make_designs(config, save_dir=design_dir)
        bar.update(syn, completed=1)
        job = bar.add_task("running experiments", total=len(all_tasks))

        def done(o: TaskOutcome) -> None:
            bar.update(job, advance=1, description=f"running experiments ({o.task.key})")

        outcomes = run_tasks(
            all_tasks, config, designs, workers=workers, extra=synthesis, on_done=done
        )
        bar.update(job, description="running experiments")
        rep = bar.add_task("writing the report", total=3)
        _write_data_atomically(outcomes, data_dir, data_format)
        bar.update(rep, advance=1)
        records = records_from_outcomes(outcomes)
        check_complete(records)
        write_records(records, out_dir / "results.json")
        write_run_configuration(out_dir, config, quick=quick, overrides=overrides)
        bar.update(rep, advance=1)
        figures = build_figures(outcomes)
        # issue 13: ranges, sensitivity and calibration of the unpublished parameters
        calib = calibration_report(out_dir)
        cmp = comparison_report(out_dir)  # issue 14: the controllers side by side
        elapsed = time.perf_counter() - t0
        write_report(
            out_dir / "index.html",
            records,
            figures + list(calib.figures) + list(cmp.figures),
            report_sections(
                records,
                outcomes,
                config,
                designs,
                spring=spring_section() if spring_section else None,
            )
            + list(calib.sections)
            + list(cmp.sections),
            preamble=report_preamble(records, quick=quick),
            footer=_footer(quick, overrides or {}, elapsed, workers, config.engine.value),
            limits=limiting_factors(outcomes, records, config),
        )
        bar.update(rep, advance=1)
    return ReproduceSummary(out_dir, records, outcomes, time.perf_counter() - t0)


def _footer(
    quick: bool, overrides: dict[str, Any], seconds: float, workers: int, engine: str
) -> str:
    import platform

    import numpy
    import scipy

    from kneesea import __version__

    try:
        import control

        ctl = control.__version__
    except ImportError:  # pragma: no cover
        ctl = "?"
    mode = "--quick" if quick else "full records"
    ov = ", ".join(f"{k}={v}" for k, v in overrides.items()) or "none"
    return (
        f"kneesea {__version__} reproduce ({mode}; engine {engine}; overrides: {ov}); "
        f"{seconds:.0f} s on "
        f"{workers} worker(s); Python {platform.python_version()}, numpy {numpy.__version__}, "
        f"scipy {scipy.__version__}, python-control {ctl}."
    )


def _print_table(records: list[ResultRecord]) -> None:
    from rich.table import Table

    from kneesea.app.report import format_value, table_rows
    from kneesea.app.terminal import output_console
    from kneesea.experiments.compare import score_variants, verdict
    from kneesea.experiments.registry import LoopVariant

    table = Table(title="paper vs kneesea")
    for col in ("id", "unit", "paper", "as designed", "as built"):
        table.add_column(col, justify="right" if col != "id" else "left")

    def f(x: float | None, paper: float | None) -> str:
        return format_value(x, paper)

    for row in table_rows(records):
        if row.single is not None:
            table.add_row(
                row.base_id, row.unit, f(row.paper, row.paper), f(row.single.kneesea, row.paper), ""
            )
        else:
            a = row.by_variant.get(LoopVariant.AS_DESIGNED)
            b = row.by_variant.get(LoopVariant.AS_BUILT)
            table.add_row(
                row.base_id,
                row.unit,
                f(row.paper, row.paper),
                f(a.kneesea if a else None, row.paper),
                f(b.kneesea if b else None, row.paper),
            )
    console = output_console()
    console.print(table)
    console.print(verdict(score_variants(records)))


def register(app: typer.Typer) -> None:
    """Add ``reproduce`` to the application."""

    @app.command("reproduce")
    def reproduce_command(
        out: Annotated[
            Path, typer.Option("--out", help="Output directory.", callback=K.OUTPUT_DIR.callback)
        ] = Path("out"),
        quick: Annotated[
            bool, typer.Option("--quick", help="Shorter records (for CI, under two minutes).")
        ] = False,
        workers: Annotated[
            int | None,
            typer.Option(
                "--workers",
                help="Worker processes (default: CPU count).",
                callback=K.WORKERS.callback,
            ),
        ] = None,
        set_: Annotated[
            list[str] | None,
            typer.Option("--set", help="Override a parameter: PATH=VALUE (repeatable)."),
        ] = None,
        config_file: Annotated[
            Path | None, typer.Option("--config", help="TOML file of parameter overrides.")
        ] = None,
        preset: Annotated[
            str,
            typer.Option(
                "--preset",
                help="Unpublished parameters: default, calibrated-as-built, calibrated-as-designed "
                "(fitted on the training half of the paper's numbers; --config and --set apply on top).",
            ),
        ] = "default",
        data_format: Annotated[
            str, typer.Option("--format", help="Raw series format: parquet or csv.")
        ] = "parquet",
        table: Annotated[bool, typer.Option("--table/--no-table", help="Print the table.")] = True,
        engine: Annotated[
            str,
            typer.Option(
                "--engine",
                help="runtime: the runtime of `kneesea run` on the simulated orthosis; "
                "kernel: the compiled kernel (faster).",
            ),
        ] = "runtime",
        only: Annotated[
            list[str] | None,
            typer.Option(
                "--only",
                help="Run only the experiments whose result ids start with PREFIX (repeatable).",
            ),
        ] = None,
    ) -> None:
        """Run every experiment of the paper on the simulator and write the report."""
        import tomllib

        from kneesea.experiments.config import ExperimentConfig, apply_overrides
        from kneesea.model.files import read_text

        # Bad input raises an InputError: one line, exit code 2 (kneesea.app.errors).
        if data_format not in ("parquet", "csv"):
            raise InputError("--format", data_format, "must be parquet or csv")
        from kneesea.experiments.engine import Engine
        from kneesea.experiments.registry import tasks_for_prefixes

        try:
            chosen = Engine(engine)
        except ValueError:
            raise InputError(
                "--engine", engine, "must be " + " or ".join(e.value for e in Engine)
            ) from None
        prefixes = tuple(only or ())
        if prefixes:
            tasks_for_prefixes(prefixes)  # refuses a prefix no id starts with, before anything
        from kneesea.experiments.presets import preset_overrides

        overrides: dict[str, Any] = dict(preset_overrides(preset))  # issue 13: named presets
        if config_file is not None:
            text = read_text(config_file, what="TOML file of overrides")
            try:
                overrides.update(tomllib.loads(text))
            except tomllib.TOMLDecodeError as exc:
                raise InputError(
                    "", allowed=f"not valid TOML: {exc}", source=str(config_file)
                ) from None
        overrides.update(parse_set(set_ or []))
        base = ExperimentConfig.of_records(quick)
        config = apply_overrides(base, {"engine": chosen.value, **overrides})
        n = workers if workers is not None else max(1, min(4, os.cpu_count() or 1))
        summary = reproduce(
            out,
            config,
            workers=n,
            data_format=data_format,
            quick=quick,
            overrides=overrides,
            only=prefixes,
        )
        if table:
            _print_table(summary.records)
        typer.echo(
            f"wrote {out / 'index.html'} and {out / 'results.json'} in {summary.seconds:.0f} s"
        )


def _write_data_atomically(outcomes: Sequence[Any], data_dir: Path, data_format: str) -> None:
    """Write every run's raw data into a new directory beside ``data_dir``, then swap it in.

    A run that fails to write (a full disk, an interrupt) leaves the previous ``data/`` whole:
    the new data replaces it only when all of it is written (two renames in one directory).
    """
    import shutil
    import tempfile

    fresh = Path(tempfile.mkdtemp(prefix=".data-new-", dir=data_dir.parent))
    try:
        for o in outcomes:
            for run in o.runs:
                run.write(fresh, data_format)
    except BaseException:
        shutil.rmtree(fresh, ignore_errors=True)
        raise
    old = None
    if data_dir.exists():
        old = Path(tempfile.mkdtemp(prefix=".data-old-", dir=data_dir.parent))
        data_dir.rename(old / "data")
    fresh.rename(data_dir)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
