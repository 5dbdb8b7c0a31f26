"""Starting and stopping the console around a run: the parent's side of the server process.

:func:`start_console` binds the listening socket here, in the control process, so that a
port in use is a refused input before anything moves; then starts the server
(:mod:`kneesea.app.console.server`) as a child process of its own (``python -m``, its own
session: the terminal's Ctrl-C is the run's to handle) and hands it three descriptors: the
listening socket, the read end of the feed pipe, and one end of a local socket pair for
commands. The child ends by itself when the feed or the command socket closes — when the
run ends, or when the control process dies in any way.

:class:`ConsoleServer` wires the console into a run: :meth:`ConsoleServer.sink` is the
runtime's telemetry sink (a tee of the log), :meth:`ConsoleServer.attach` starts the command
bridge once the runtime exists, :meth:`ConsoleServer.close` says how the run ended and waits
for the child.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

from kneesea.app.console.bridge import CommandBridge
from kneesea.app.console.feed import FeedWriter
from kneesea.app.console.options import ConsoleError, ConsoleOptions
from kneesea.app.console.security import LOOPBACK_NAMES, new_token
from kneesea.app.console.sink import ConsoleSink
from kneesea.runtime.config import TelemetrySink

__all__ = ["READY_TIMEOUT_S", "ConsoleServer", "end_child", "start_console", "wait_ready"]

READY_TIMEOUT_S = 60.0
"""Longest wait for the server process to start (its imports, on a loaded machine)."""


def _bind(opts: ConsoleOptions) -> socket.socket:
    host = opts.host.strip("[]")
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, opts.port))
        sock.listen(128)
    except OSError as exc:
        sock.close()
        what = exc.strerror or str(exc)
        raise ConsoleError(
            f"--host {opts.host} --port {opts.port}: cannot listen there ({what}); choose "
            "another --port, or 0 for any free one"
        ) from None
    return sock


class ConsoleServer:
    """A running console server process and the parent's ends of its channels."""

    def __init__(
        self,
        proc: subprocess.Popen[bytes],
        feed: FeedWriter,
        commands: socket.socket,
        opts: ConsoleOptions,
        port: int,
        token: str,
    ) -> None:
        self.proc = proc
        self.feed = feed
        self.commands = commands
        self.options = opts
        self.port = port
        self.token = token
        self.bridge: CommandBridge | None = None
        self._sink: ConsoleSink | None = None

    @property
    def url(self) -> str:
        """The page's address (without the token)."""
        wildcard = self.options.host.strip("[]") in ("0.0.0.0", "::")
        host = "127.0.0.1" if self.options.host == "localhost" or wildcard else self.options.host
        if ":" in host and not host.startswith("["):
            host = f"[{host}]"
        return f"http://{host}:{self.port}/"

    @property
    def page_url(self) -> str:
        """The page's address with the token in the fragment (never sent to a server)."""
        return f"{self.url}#token={self.token}"

    def sink(self, log: TelemetrySink | None) -> ConsoleSink:
        """The runtime's telemetry sink: ``log`` first, then the console feed."""
        self._sink = ConsoleSink(self.feed, log)
        return self._sink

    def attach(self, runtime: Any, options: Any, trajectory: Any) -> CommandBridge:
        """Start taking commands for ``runtime`` (call before its run begins)."""
        from kneesea.app.console.bridge import restart_precheck

        assert self._sink is not None, "sink() first"
        sink = self._sink
        sink.requests = runtime.requests
        sink.restart_check = lambda row: restart_precheck(runtime, row)
        self.bridge = CommandBridge(runtime, sink, options, trajectory)
        self.bridge.start(self.commands)
        return self.bridge

    def close(self, summary: dict[str, Any] | None = None) -> None:
        """Tell the server how the run ended, stop the bridge and wait for the child."""
        if self._sink is not None:
            self._sink.finish(summary or {})
        self.feed.close()
        if self.bridge is not None:
            self.bridge.stop()
        else:
            self.commands.close()
        end_child(self.proc)


def end_child(proc: subprocess.Popen[bytes], grace_s: float = 5.0) -> None:
    """Wait for a server child that was told to end (its feed closed); terminate, then kill
    it if it does not within ``grace_s``."""
    try:
        proc.wait(timeout=grace_s)
    except subprocess.TimeoutExpired:
        proc.terminate()
        try:
            proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def start_console(
    opts: ConsoleOptions, *, rate_hz: float, echo: Callable[[str], None] = print
) -> ConsoleServer:
    """Bind, start the server process, wait until it serves, print its address and token.

    Raises
    ------
    ConsoleError
        The address cannot be used, or the server did not start (nothing has moved).
    """
    listen = _bind(opts)
    port = int(listen.getsockname()[1])
    feed_r, feed_w = os.pipe()
    ours, theirs = socket.socketpair()
    token = new_token()
    if opts.loopback:
        hosts: tuple[str, ...] = LOOPBACK_NAMES
    elif opts.host.strip("[]") in ("0.0.0.0", "::"):  # every address of this machine
        hosts = ("*",)
    else:
        hosts = (*LOOPBACK_NAMES, opts.host)
    cmd = [
        sys.executable,
        "-m",
        "kneesea.app.console.server",
        "--listen-fd",
        str(listen.fileno()),
        "--feed-fd",
        str(feed_r),
        "--command-fd",
        str(theirs.fileno()),
    ]
    try:
        proc = subprocess.Popen(
            cmd,
            pass_fds=(listen.fileno(), feed_r, theirs.fileno()),
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
    finally:
        listen.close()
        os.close(feed_r)
        theirs.close()
    config = {
        "token": token,
        "hosts": list(hosts),
        "port": port,
        "reads_need_token": not opts.loopback,
        "rate_hz": rate_hz,
    }
    feed = FeedWriter(feed_w)
    try:
        ours.sendall((json.dumps(config) + "\n").encode())
        wait_ready(ours, proc)
    except (OSError, ConsoleError) as exc:
        proc.kill()
        proc.wait()
        feed.close()
        ours.close()
        raise ConsoleError(f"the console server did not start: {exc}") from None
    server = ConsoleServer(proc, feed, ours, opts, port, token)
    if not opts.loopback:
        echo(
            f"WARNING: the console listens on {opts.host}:{port}, not only on this machine; "
            "plain HTTP: anyone who can reach it and learns the token can command the orthosis"
        )
    echo(f"console: {server.page_url}")
    echo(f"console token (commands need 'Authorization: Bearer <token>'): {token}")
    return server


def wait_ready(sock: socket.socket, proc: subprocess.Popen[bytes]) -> dict[str, Any]:
    """The first line a server child writes on ``sock``: ``{"type": "ready", …}``.

    Raises
    ------
    ConsoleError
        The child exited, closed the channel, said ``{"type": "error", "error": why}``, or
        did not answer within :data:`READY_TIMEOUT_S`.
    """
    deadline = time.monotonic() + READY_TIMEOUT_S
    line = bytearray()
    sock.settimeout(0.2)
    try:
        while not line.endswith(b"\n"):
            if proc.poll() is not None:
                raise ConsoleError(f"the server process exited with code {proc.returncode}")
            if time.monotonic() > deadline:
                raise ConsoleError(f"no answer within {READY_TIMEOUT_S:g} s")
            try:
                chunk = sock.recv(1)
            except TimeoutError:
                continue
            if not chunk:
                raise ConsoleError("the server process closed its channel")
            line += chunk
    finally:
        sock.settimeout(None)
    message = json.loads(line)
    if message.get("type") == "error":
        raise ConsoleError(str(message.get("error")))
    if message.get("type") != "ready":
        raise ConsoleError(f"unexpected first message {bytes(line)!r}")
    return dict(message)
