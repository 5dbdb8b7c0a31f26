"""The ``kneesea`` command line: one typer application, one sub-command module per concern.

Sub-commands are registered in :func:`build_app`; each lives in its own module of
:mod:`kneesea.app` and keeps its imports inside the command, so ``kneesea --help`` stays fast.
"""

from __future__ import annotations

import typer

from kneesea import __version__
from kneesea.app import (
    calibrate_cmd,
    compare_cmd,
    design_cmd,
    identify_cmd,
    reproduce_cmd,
    robustness_cmd,
    run_cmd,
    sensitivity_cmd,
    spring_cmd,
    synth_cmd,
)
from kneesea.app.errors import KneeseaGroup

__all__ = ["build_app", "main"]


def _version(value: bool) -> None:
    if value:
        typer.echo(f"kneesea {__version__}")
        raise typer.Exit()


def build_app() -> typer.Typer:
    """Create the application with every sub-command registered."""
    app = typer.Typer(
        name="kneesea",
        help="Design, simulate, identify and run an SEA-driven active knee orthosis.",
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
        cls=KneeseaGroup,  # bad input anywhere: one line, exit code 2 (kneesea.app.errors)
    )

    @app.callback()
    def _root(
        version: bool = typer.Option(
            False, "--version", callback=_version, is_eager=True, help="Print the version."
        ),
    ) -> None:
        """kneesea: the software of an active knee orthosis driven by a rotary SEA."""

    # Sub-commands register themselves here, one line each:
    # (the modules below are imported lazily inside their commands)
    design_cmd.register(app)
    identify_cmd.register(app)
    reproduce_cmd.register(app)
    synth_cmd.register(app)
    run_cmd.register(app)
    spring_cmd.register(app)
    sensitivity_cmd.register(app)
    calibrate_cmd.register(app)
    compare_cmd.register(app)
    robustness_cmd.register(app)
    return app


def main() -> None:
    """Entry point of the ``kneesea`` script."""
    build_app()()
