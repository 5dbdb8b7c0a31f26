"""``kneesea robustness``: Monte Carlo of the torque controllers under uncertainty, on Dask.

Examples (shell)::

    kneesea robustness --samples 2000 --json
    kneesea robustness --controller dob --controller cascade --samples 500 --out out/robust
    kneesea robustness --scheduler tcp://10.0.0.5:8786 --samples 10000

The ranges and the measures are in :mod:`kneesea.experiments.robustness` and
``docs/robustness.md``. The JSON (printed and ``robustness.json``) carries the run's
provenance (:func:`kneesea.app.provenance.kernel_run_provenance`: the command line, the
commit, whether the package's source was the commit's, the workers and the scheduler).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from kneesea.app import options as K

__all__ = ["register"]


def register(app: typer.Typer) -> None:
    """Add ``robustness`` to ``app``."""

    @app.command("robustness")
    def robustness_cmd(
        controllers: Annotated[
            list[str] | None,
            typer.Option(
                "--controller",
                help="paper, sampled, pi, dob or cascade (repeatable; default all).",
            ),
        ] = None,
        samples: int = typer.Option(
            200,
            "--samples",
            help="Samples per controller.",
            callback=K.MONTE_CARLO_SAMPLES.callback,
        ),
        spring: int = typer.Option(3, "--spring", callback=K.PAPER_SPRING.callback),
        rate: float = typer.Option(
            200.0, "--rate", help="Loop rate (Hz).", callback=K.LOOP_RATE_HZ.callback
        ),
        seed: int = typer.Option(0, "--seed", help="Seed of the draws."),
        workers: int | None = typer.Option(
            None, "--workers", help="Local worker processes.", callback=K.WORKERS.callback
        ),
        scheduler: str | None = typer.Option(
            None,
            "--scheduler",
            help="Dask scheduler address, e.g. tcp://host:8786.",
            callback=K.SCHEDULER.callback,
        ),
        out: Annotated[
            Path | None,
            typer.Option(
                "--out",
                help="Write robustness.json and the worst cases (replayable) here.",
                callback=K.OUTPUT_DIR.callback,
            ),
        ] = None,
        as_json: bool = typer.Option(False, "--json", help="Print JSON."),
    ) -> None:
        """P(stable), bandwidth and Z-width distributions per controller; linear margins beside."""
        from kneesea.app.provenance import kernel_run_provenance
        from kneesea.cluster import dask_client
        from kneesea.experiments.config import ExperimentConfig
        from kneesea.experiments.controller_comparison import controller_set
        from kneesea.experiments.robustness import run_robustness
        from kneesea.synthesis.controllers import ControllerKind

        kinds = tuple(
            K.choose(ControllerKind, "--controller", c) for c in controllers or []
        ) or tuple(ControllerKind)
        cfg = ExperimentConfig()
        tcs = [tc for tc, _ in controller_set(cfg, spring, rate, kinds)]
        with dask_client(workers=workers, scheduler=scheduler) as client:
            n = len(client.scheduler_info().get("workers", {}))
            provenance = kernel_run_provenance(n, scheduler)  # the source as the run began
            result = run_robustness(
                client, tcs, config=cfg, spring=spring, samples=samples, seed=seed, out_dir=out
            )
        _emit(result, provenance, as_json, out)


def _emit(result: Any, provenance: dict[str, Any], as_json: bool, out: Path | None) -> None:
    from kneesea.model.files import dumps_json

    text = dumps_json({"provenance": provenance, **result.to_dict()}, indent=1)
    if out is not None:
        from kneesea.model.files import output_dir, write_text_atomic

        write_text_atomic(output_dir(out) / "robustness.json", text + "\n")
    if as_json:
        typer.echo(text)
        return
    from rich.table import Table

    from kneesea.app.terminal import output_console

    table = Table(title=f"robustness, {result.elapsed_s:.0f} s on {result.workers} worker(s)")
    for col in (
        "controller", "samples", "P(stable)", "P(chatter)", "P(linear)", "linear optimistic",
        "BW p05/p50 (Hz)", "Z-width p05/p50", "1/‖T‖∞", "μ upper/lower", "linear vs MC",
    ):  # fmt: skip
        table.add_column(col)
    for c in result.controllers:
        table.add_row(
            c.kind.value,
            str(c.samples),
            f"{c.p_stable:.3f}",
            f"{c.p_current_chatter:.3f}",
            f"{c.p_linear_stable:.3f}",
            f"{c.p_linear_optimistic:.3f}",
            f"{c.bandwidth_hz.p05:.1f} / {c.bandwidth_hz.p50:.1f}",
            f"{c.z_width_nm_per_rad.p05:.0f} / {c.z_width_nm_per_rad.p50:.0f}",
            f"{c.margins.multiplicative_radius:.2f}",
            "-" if c.mu is None else f"{c.mu.peak_upper:.2f} / {c.mu.peak_lower:.2f}",
            "-" if c.linear_vs_monte_carlo is None else c.linear_vs_monte_carlo.value,
        )
    output_console().print(table)
