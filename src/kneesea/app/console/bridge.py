"""The command bridge: the console's commands into the runtime, validated, through its one queue.

The server process forwards each authorised HTTP command as one JSON line over a local
socket; :class:`CommandBridge` (a thread of the control process, asleep in ``recv`` until a
command comes, so it takes no interpreter time from the loop otherwise) validates it and
calls the runtime's thread-safe request methods, which put it on the runtime's bounded
request queue (:mod:`kneesea.runtime.requests`). It answers every command at once on the
socket: *queued*, or refused with an HTTP status and a one-line reason (nothing changed).
When the loop has taken a queued command, the loop's sink acknowledges it on the feed with
the cycle that acted on it (:mod:`kneesea.app.console.sink`).

Validation uses the rules of the command line and of the supervisor, never a copy:

* a mode and its parameters go through :func:`kneesea.app.run_options.mode_options` (the
  :class:`~kneesea.app.run_options.RunOptions` checks of ``kneesea run``) and
  :func:`~kneesea.app.run_options.build_mode`; the runtime refuses a torque mode before the
  calibration (:class:`~kneesea.runtime.CalibrationRequiredError`);
* a restart needs ``"confirm": true`` and is refused while the pure
  :func:`kneesea.safety.restart` would refuse it for the present stop (asked without
  committing, see :func:`restart_precheck`).

Commands (the ``body`` of each; see ``docs/console.md``):

========== ======================================== ==========================================
command    body                                     refused (409) when
========== ======================================== ==========================================
estop      ``{"pressed": true|false}`` [true]       never (a press); a release never either
mode       ``{"mode": M, <parameters of M>}``       a safe stop is latched; not calibrated
calibrate  ``{}``                                   latched; a calibration is running
restart    ``{"confirm": true}``                    nothing latched; the supervisor would refuse
========== ======================================== ==========================================
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import socket
import threading
from collections.abc import Mapping
from typing import Any

from kneesea.app.console.sink import ConsoleSink, PendingCommand
from kneesea.app.run_options import (
    MODE_PARAMETERS,
    OPTION_FIELDS,
    ModeChoice,
    PhaseSource,
    RunOptions,
    build_mode,
    mode_options,
)
from kneesea.hal import DriveState
from kneesea.runtime import CalibrationRequiredError, Runtime
from kneesea.runtime.requests import RequestQueueFull, Ticket
from kneesea.safety import SafetyFeedback, restart

__all__ = ["COMMANDS", "CommandBridge", "CommandError", "mode_catalogue", "restart_precheck"]

COMMANDS = ("estop", "mode", "calibrate", "restart")
"""The commands the console accepts."""


class CommandError(Exception):
    """A refused command: the HTTP status to answer and a one-line reason."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


def _unit(field: str) -> str:
    for suffix, unit in (
        ("_nm_s_per_rad", "N m s/rad"),
        ("_nm_per_rad", "N m/rad"),
        ("_nm", "N m"),
        ("_hz", "Hz"),
    ):
        if field.endswith(suffix):
            return unit
    return ""


def mode_catalogue(current: RunOptions) -> dict[str, Any]:
    """Each mode's parameters by their ``kneesea run`` names, with defaults and units.

    ``value`` is what ``current`` has when it runs that mode, else the command's default.
    """
    defaults = {f.name: f.default for f in dataclasses.fields(RunOptions)}
    out: dict[str, Any] = {}
    for mode in ModeChoice:
        params = []
        for name in MODE_PARAMETERS[mode]:
            field = OPTION_FIELDS[name]
            default = defaults[field]
            value = getattr(current, field) if current.mode is mode else default
            spec: dict[str, Any] = {
                "name": name,
                "unit": _unit(field),
                "default": default.value if isinstance(default, PhaseSource) else default,
                "value": value.value if isinstance(value, PhaseSource) else value,
            }
            if name == "phase-source":
                spec["choices"] = [p.value for p in PhaseSource]
            params.append(spec)
        out[mode.value] = params
    return out


def restart_precheck(runtime: Runtime, row: Mapping[str, Any]) -> str:
    """``""`` if a restart would be tried now, else why the supervisor would refuse it.

    Asks the pure :func:`kneesea.safety.restart` on the last logged cycle without keeping its
    new state. The runtime resets the drive's fault and enables it before it asks the
    supervisor, so the drive is taken as enabled and fault-free here: what this can refuse
    is what a reset cannot change (the e-stop still pressed, no link to the drive); a drive
    that does not come back is refused by the runtime itself after the reset.
    """
    state = runtime.supervisor_state
    if not state.is_latched:
        return "nothing to restart: no safe stop is latched"

    def num(name: str) -> float:
        v = row.get(name)
        return float(v) if isinstance(v, int | float) else 0.0

    fb = SafetyFeedback(
        time_s=num("t_s"),
        sample_time_s=num("sample_time_s"),
        period_s=runtime.config.period_ns * 1e-9,
        drive_state=DriveState.ENABLED,
        motor_angle_rad=num("motor_angle_rad"),
        knee_angle_rad=num("knee_angle_rad"),
        deflection_rad=num("deflection_rad"),
        current_a=num("current_a"),
        link_ok=bool(row.get("link_ok", True)),
        estop_pressed=bool(row.get("estop", False)),
    )
    result, _ = restart(fb, state, runtime.config.limits)
    return "" if result.accepted else result.detail


def _keys(command: str, body: Mapping[str, Any], allowed: tuple[str, ...]) -> None:
    extra = sorted(set(body) - set(allowed))
    if extra:
        ok = ", ".join(repr(a) for a in allowed) or "none"
        raise CommandError(400, f"{command}: unknown field {extra[0]!r}; allowed: {ok}")


class CommandBridge:
    """Validates console commands and hands them to the runtime (module docstring).

    Parameters
    ----------
    runtime
        The running runtime.
    sink
        Its console sink (acknowledgements, the last row).
    options
        The run's options: the base of every mode switch.
    trajectory
        The desired trajectory the modes follow (runtime time).
    """

    def __init__(
        self, runtime: Runtime, sink: ConsoleSink, options: RunOptions, trajectory: Any
    ) -> None:
        self.runtime = runtime
        self.sink = sink
        self.options = options
        self.trajectory = trajectory
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._sock: socket.socket | None = None

    # ------------------------------------------------------------------ the commands (pure)

    def handle(self, command_id: int, command: str, body: Any) -> Ticket:
        """Validate ``command`` and queue it; its acknowledgement follows on the feed.

        Raises
        ------
        CommandError
            Refused (400 bad values, 404 unknown command, 409 not now, 503 queue full);
            nothing was queued.
        """
        if not isinstance(body, dict):
            raise CommandError(400, f"{command}: the body must be a JSON object, not {body!r}")
        with self._lock:
            try:
                ticket, extra = self._queue(command, body)
            except RequestQueueFull as exc:
                raise CommandError(503, str(exc)) from None
        self.sink.inbox.append(PendingCommand(command_id, ticket, extra_rows=extra))
        return ticket

    def _latched(self) -> bool:
        return bool(self.runtime.supervisor_state.is_latched)

    def _queue(self, command: str, body: dict[str, Any]) -> tuple[Ticket, int]:
        rt = self.runtime
        if command == "estop":
            _keys(command, body, ("pressed",))
            pressed = body.get("pressed", True)
            if not isinstance(pressed, bool):
                raise CommandError(400, f"estop: pressed = {pressed!r} must be true or false")
            return rt.set_estop(pressed), 0
        if command == "mode":
            mode = body.get("mode")
            if not isinstance(mode, str):
                raise CommandError(400, f"mode: the field 'mode' must name a mode, not {mode!r}")
            params = {k: v for k, v in body.items() if k != "mode"}
            try:
                opts = mode_options(self.options, mode, params)
            except ValueError as exc:
                raise CommandError(400, f"mode: {exc}") from None
            if self._latched():
                raise CommandError(409, "mode: a safe stop is latched; restart first")
            try:
                ticket = rt.request_mode(build_mode(opts, self.trajectory))
            except CalibrationRequiredError as exc:
                raise CommandError(409, f"mode: {exc}") from None
            self.options = opts
            return ticket, 0
        if command == "calibrate":
            _keys(command, body, ())
            if self._latched():
                raise CommandError(409, "calibrate: a safe stop is latched; restart first")
            row = self.sink.last_row or {}
            if row.get("mode") == "calibration":
                raise CommandError(409, "calibrate: the calibration is already running")
            return rt.request_calibration(), 0
        if command == "restart":
            _keys(command, body, ("confirm",))
            if body.get("confirm") is not True:
                raise CommandError(
                    400, 'restart: needs "confirm": true (the cause of the stop is removed)'
                )
            why = restart_precheck(rt, self.sink.last_row or {})
            if why:
                raise CommandError(409, f"restart refused: {why}")
            return rt.request_restart(), 1
        raise CommandError(404, f"unknown command {command!r}: allowed {', '.join(COMMANDS)}")

    def info(self) -> dict[str, Any]:
        """What the page needs to know of this run (sent to the server at the start)."""
        return {
            "rate_hz": self.runtime.config.rate_hz,
            "modes": mode_catalogue(self.options),
            "mode": self.options.mode.value,
            "options": self.options.as_dict(),
        }

    # ------------------------------------------------------------------------ the thread

    def start(self, sock: socket.socket, info: Mapping[str, Any] | None = None) -> None:
        """Serve commands from ``sock`` (one JSON line each way) in a daemon thread."""
        self._sock = sock
        hello = {"type": "info", **self.info(), **(info or {})}
        sock.sendall((json.dumps(hello) + "\n").encode())
        self._thread = threading.Thread(target=self._serve, name="kneesea-console", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop serving (closes the socket; the thread ends at its next read)."""
        if self._sock is not None:
            with contextlib.suppress(OSError):
                self._sock.shutdown(socket.SHUT_RDWR)
            self._sock.close()
            self._sock = None
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def _serve(self) -> None:
        sock = self._sock
        assert sock is not None
        try:
            reader = sock.makefile("rb")
            for line in reader:
                reply = self._reply(line)
                sock.sendall((json.dumps(reply) + "\n").encode())
        except OSError:  # the server went away, or stop() closed the socket
            return

    def _reply(self, line: bytes) -> dict[str, Any]:
        try:
            msg = json.loads(line)
            command_id = int(msg["id"])
            command = str(msg["cmd"])
            body = msg.get("body", {})
        except (ValueError, KeyError, TypeError) as exc:
            return {"type": "reply", "id": None, "ok": False, "status": 400, "error": str(exc)}
        try:
            ticket = self.handle(command_id, command, body)
        except CommandError as exc:
            return {
                "type": "reply",
                "id": command_id,
                "ok": False,
                "status": exc.status,
                "error": exc.message,
            }
        return {
            "type": "reply",
            "id": command_id,
            "ok": True,
            "received_pass": ticket.received_pass,
        }
