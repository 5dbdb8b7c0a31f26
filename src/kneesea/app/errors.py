"""The one place where the command line turns bad input into one line and exit code 2.

Every command of ``kneesea`` runs inside :class:`KneeseaGroup` (the root group of the typer
application). Whatever was refused — an option click or typer could not convert, a missing or
unknown option, or an :class:`~kneesea.model.validation.InputError` raised by a validator, a
file reader or a parameter object anywhere below — ends as::

    error: <what was given> = <value> is not allowed: <what is allowed>

on stderr (one line, no traceback) and exit code 2 (contract 2: refused input, nothing moved).
A drive that refused to enable at the start (:class:`~kneesea.hal.DriveEnableError`, raised by
the runtime after it sent the disable) is a host/drive failure: one line naming the reason,
the drive's state and its faults (in FAULT: what the operator can do, ``kneesea run
--fault-reset`` once the cause is removed), exit code 4; so is any other error of the drive's own
(:data:`DRIVE_FAILURES`: it did not answer, or refused its configuration) raised before the
loop. Any other exception is a defect of kneesea: it
is said in one line too, with exit code 1, and ``KNEESEA_TRACEBACK=1`` shows its traceback.

Examples
--------
>>> err = click.NoSuchOption("--frob", possibilities=["--fs"])
>>> usage_line(err)
'--frob: no such option (did you mean --fs?)'
"""

from __future__ import annotations

import enum
import os
import sys
from collections.abc import Sequence
from typing import Any

import typer.core

try:  # typer >= 0.22 vendors its own copy of click; older ones use click itself
    from typer._click import exceptions as click
except ImportError:  # pragma: no cover - depends on the installed typer
    from click import exceptions as click  # type: ignore[no-redef]

from kneesea.hal.drive import (
    DriveCommandError,
    DriveEnableError,
    DriveState,
    DriveUnavailableError,
)
from kneesea.model.validation import NO_VALUE, InputError, one_line

__all__ = [
    "DRIVE_FAILURES",
    "EXIT_HOST_FAILURE",
    "EXIT_INTERNAL_ERROR",
    "EXIT_REFUSED_INPUT",
    "TRACEBACK_ENV",
    "ExitCode",
    "KneeseaGroup",
    "error_line",
    "usage_line",
]


class ExitCode(enum.IntEnum):
    """The exit codes of ``kneesea`` (contract 2; ``kneesea run --help``, docs/runtime.md)."""

    OK = 0
    """Done: ``kneesea run`` ended by its duration or Ctrl-C (SIGINT) after a clean stop."""
    INTERNAL_ERROR = 1
    """An unexpected exception outside the control loop: a defect of kneesea."""
    REFUSED_INPUT = 2
    """Refused input, in one line; nothing moved."""
    SAFE_STOP = 3
    """``kneesea run`` ended in a latched safe stop of the supervisor (or a failed
    calibration)."""
    HOST_FAILURE = 4
    """``kneesea run``: the host or the drive failed — the log could not be written, an
    exception in the loop, SIGTERM or SIGHUP, or the drive refused to enable at the start
    (:class:`~kneesea.hal.DriveEnableError`); the drive was stopped first."""


EXIT_REFUSED_INPUT = int(ExitCode.REFUSED_INPUT)
"""Exit code of refused input (contract 2)."""
EXIT_INTERNAL_ERROR = int(ExitCode.INTERNAL_ERROR)
"""Exit code of an unexpected exception (a defect, not the user's input)."""
EXIT_HOST_FAILURE = int(ExitCode.HOST_FAILURE)
"""Exit code of a host or drive failure (a drive that refused to enable, contract 2)."""
DRIVE_FAILURES = (DriveUnavailableError, DriveCommandError)
"""The drive's own errors (:mod:`kneesea.hal.drive`): the drive did not answer, or refused or
did not complete a command. Raised outside the control loop (connecting, configuring,
enabling: the loop turns its own into a host-failure stop) they are a drive failure, exit
code 4 — not a defect of kneesea."""
TRACEBACK_ENV = "KNEESEA_TRACEBACK"
"""Environment variable: set to 1 to let unexpected exceptions show their traceback."""

_PYDANTIC_RULES = {
    "float_parsing": "must be a number",
    "float_type": "must be a number",
    "int_parsing": "must be a whole number",
    "int_type": "must be a whole number",
    "int_from_float": "must be a whole number",
    "bool_parsing": "must be true or false",
    "finite_number": "must be a finite number",
}


def _is_option(param: Any) -> bool:
    return getattr(param, "param_type_name", "") == "option"


def _param_name(param: Any) -> str:
    if param is None:
        return ""
    if _is_option(param) and getattr(param, "opts", None):
        return str(max(param.opts, key=len))
    return str(getattr(param, "human_readable_name", "") or getattr(param, "name", ""))


def _pydantic_detail(exc: BaseException | None) -> tuple[object, str] | None:
    """(value, rule) of a pydantic validation error behind a typer conversion, if any."""
    errors = getattr(exc, "errors", None)
    if exc is None or not callable(errors):
        return None
    try:
        first = errors()[0]
    except (IndexError, TypeError):  # pragma: no cover - not a pydantic error after all
        return None
    kind = str(first.get("type", ""))
    rule = _PYDANTIC_RULES.get(kind)
    if rule is None:
        msg = str(first.get("msg", "")).strip()
        rule = msg[0].lower() + msg[1:] if msg.startswith("Input should") else msg
        rule = rule.replace("input should", "must", 1)
    return first.get("input", NO_VALUE), rule


def usage_line(err: click.ClickException) -> str:
    """One line for an error click raised while parsing the command line."""
    ctx: Any = getattr(err, "ctx", None)
    if isinstance(err, click.NoSuchOption):
        hint = ""
        if err.possibilities:
            hint = f" (did you mean {', '.join(sorted(err.possibilities))}?)"
        return f"{err.option_name}: no such option{hint}"
    if isinstance(err, click.MissingParameter):
        name = _param_name(err.param) or "a parameter"
        helptext = getattr(err.param, "help", None) or ""
        kind = "option" if _is_option(err.param) else "argument"
        return one_line(f"{name}: missing {kind}" + (f" ({helptext})" if helptext else ""))
    if isinstance(err, click.BadParameter):
        name = _param_name(err.param)
        detail = _pydantic_detail(err.__cause__)
        if detail is not None and name:
            value, rule = detail
            return InputError(name, value, rule).line()
        message = one_line(err.message)
        return f"{name}: {message}" if name else message
    if isinstance(err, click.UsageError) and ctx is not None and "No such command" in err.message:
        group = ctx.command
        names = ", ".join(group.list_commands(ctx)) if hasattr(group, "list_commands") else ""
        return one_line(f"{err.message.rstrip('.')} (commands: {names})")
    return one_line(err.format_message())


def error_line(exc: BaseException) -> tuple[str, int]:
    """The line (without the ``error: `` prefix) and exit code for any exception."""
    if isinstance(exc, InputError):
        return exc.line(), EXIT_REFUSED_INPUT
    if isinstance(exc, click.ClickException):
        return usage_line(exc), EXIT_REFUSED_INPUT if exc.exit_code == 2 else exc.exit_code
    if isinstance(exc, DriveEnableError):
        hint = ""
        if exc.state is DriveState.FAULT:  # what the operator can do about it
            hint = (
                "; remove the fault's cause, then `kneesea run --fault-reset` resets the "
                "drive's fault before the enable"
            )
        return f"{one_line(exc.line())}{hint} (exit {EXIT_HOST_FAILURE})", EXIT_HOST_FAILURE
    if isinstance(exc, DRIVE_FAILURES):  # outside the loop: connecting, configuring
        text = one_line(f"{type(exc).__name__}: {exc}")
        return f"drive failure ({text}) (exit {EXIT_HOST_FAILURE})", EXIT_HOST_FAILURE
    text = one_line(f"{type(exc).__name__}: {exc}")
    return (
        f"internal error ({text}); this is a defect of kneesea, please report it "
        f"(set {TRACEBACK_ENV}=1 to see the traceback)",
        EXIT_INTERNAL_ERROR,
    )


class KneeseaGroup(typer.core.TyperGroup):
    """The root group: runs a command and reports any refused input in one line, exit code 2."""

    def main(
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        windows_expand_args: bool = True,
        **extra: Any,
    ) -> Any:
        code: int
        try:
            rv = super().main(
                args,
                prog_name,
                complete_var,
                standalone_mode=False,
                windows_expand_args=windows_expand_args,
                **extra,
            )
            code = rv if isinstance(rv, int) and not isinstance(rv, bool) else 0
        except click.NoArgsIsHelpError as exc:  # the help was printed
            code = exc.exit_code
        except typer.Abort:
            typer.echo("Aborted!", err=True)
            code = 1
        except Exception as exc:
            if not standalone_mode:
                raise
            expected = (InputError, click.ClickException, *DRIVE_FAILURES)
            if not isinstance(exc, expected) and os.environ.get(TRACEBACK_ENV):
                raise
            line, code = error_line(exc)
            typer.echo(f"error: {line}", err=True)
        if not standalone_mode:
            return code
        sys.exit(code)
