"""``kneesea run --foxglove``: the run streamed live to Foxglove, out of the loop's way.

The same mechanism as the console (:mod:`kneesea.app.console.process`): a server in a child
process of its own (:mod:`kneesea.app.console.foxglove_server`, the maintained
``foxglove-sdk``'s WebSocket server), fed through one non-blocking pipe
(:class:`~kneesea.app.console.feed.FeedWriter`): the loop's sink (:class:`FoxgloveSink`)
writes each cycle's row after the log, one atomic write that is dropped and counted when the
pipe is full, so a slow, frozen or absent Foxglove client, or a frozen server, never delays
a cycle. The server publishes the channels of :mod:`kneesea.app.channels` — the same topics,
schemas and message bodies as ``kneesea log export --format mcap``.

The stream is view-only: the server advertises no capability (no client publishing, no
services, no parameters), so nothing enters the loop through it. The Foxglove WebSocket
protocol has no authentication, so the server listens on 127.0.0.1 only; watch from another
machine through an SSH tunnel (``docs/console.md``).

This module never imports ``foxglove`` (a 50 MB extension): only the child does.
"""

from __future__ import annotations

import json
import operator
import os
import socket
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from kneesea.app.channels import CYCLE_FIELDS
from kneesea.app.console.feed import FeedWriter
from kneesea.app.console.options import ConsoleError
from kneesea.app.console.process import end_child, wait_ready
from kneesea.runtime.config import TelemetrySink

__all__ = [
    "DEFAULT_FOXGLOVE_PORT",
    "FOXGLOVE_HOST",
    "FoxgloveOptions",
    "FoxgloveSink",
    "FoxgloveStream",
    "start_foxglove",
]

FOXGLOVE_HOST = "127.0.0.1"
"""The only address the Foxglove server listens on (its protocol has no authentication)."""

DEFAULT_FOXGLOVE_PORT = 8766
"""Port unless ``--foxglove-port`` says otherwise (Foxglove's own default, 8765, is the
console's); 0 takes any free port (printed)."""

_VALUES = operator.itemgetter(*CYCLE_FIELDS)


@dataclass(frozen=True)
class FoxgloveOptions:
    """Where the Foxglove stream listens.

    Attributes
    ----------
    port
        TCP port on 127.0.0.1 [8766]; 0 picks a free one.

    Examples
    --------
    >>> FoxgloveOptions(port=70000)
    Traceback (most recent call last):
    ...
    kneesea.app.console.options.ConsoleError: --foxglove-port 70000 is not allowed: must lie in [0, 65535]
    """

    port: int = DEFAULT_FOXGLOVE_PORT

    def __post_init__(self) -> None:
        if isinstance(self.port, bool) or not isinstance(self.port, int):
            raise ConsoleError(f"--foxglove-port {self.port!r} is not allowed: must be an integer")
        if not 0 <= self.port <= 65535:
            raise ConsoleError(
                f"--foxglove-port {self.port} is not allowed: must lie in [0, 65535]"
            )


class FoxgloveSink:
    """The loop's side: a telemetry sink that writes each row to the log, then to the feed.

    The log's errors are the loop's (as without the stream); an exception of the stream's
    own switches the stream off, never the loop. Each cycle costs one ``itemgetter``, one
    pickle and one non-blocking write (``bench/bench_console.py``).

    Parameters
    ----------
    feed
        The loop's end of the Foxglove feed.
    log
        The next sink (the telemetry log, or ``None``).
    """

    def __init__(self, feed: FeedWriter, log: TelemetrySink | None = None) -> None:
        self.feed = feed
        self.log = log
        self.failed: BaseException | None = None

    def append(self, row: dict[str, Any]) -> None:
        """Record one cycle (the log first), then stream it (never raises for the stream)."""
        if self.log is not None:
            self.log.append(row)
        if self.failed is not None:
            return
        try:
            try:
                values = _VALUES(row)
            except KeyError:  # a row without every column (tests, other sinks' rows)
                values = tuple(row.get(name) for name in CYCLE_FIELDS)
            self.feed.send("cycle", values)
        except Exception as exc:  # the stream goes dark; the loop does not notice
            self.failed = exc
            self.feed.close()


class FoxgloveStream:
    """A running Foxglove server process and the loop's end of its feed."""

    def __init__(self, proc: subprocess.Popen[bytes], feed: FeedWriter, port: int) -> None:
        self.proc = proc
        self.feed = feed
        self.port = port

    @property
    def url(self) -> str:
        """The WebSocket address to open in Foxglove (Open connection → Foxglove WebSocket)."""
        return f"ws://{FOXGLOVE_HOST}:{self.port}"

    def sink(self, log: TelemetrySink | None) -> FoxgloveSink:
        """The runtime's telemetry sink: ``log`` first, then the stream."""
        return FoxgloveSink(self.feed, log)

    def close(self) -> None:
        """End the stream: close the feed (the server ends with it) and wait for the child."""
        self.feed.close()
        end_child(self.proc)


def start_foxglove(opts: FoxgloveOptions, *, echo: Callable[[str], None] = print) -> FoxgloveStream:
    """Start the Foxglove server process, wait until it listens, print its address.

    Raises
    ------
    ConsoleError
        The port cannot be used, or the server did not start (nothing has moved).
    """
    feed_r, feed_w = os.pipe()
    ours, theirs = socket.socketpair()
    cmd = [
        sys.executable,
        "-m",
        "kneesea.app.console.foxglove_server",
        "--feed-fd",
        str(feed_r),
        "--status-fd",
        str(theirs.fileno()),
        "--port",
        str(opts.port),
    ]
    try:
        proc = subprocess.Popen(
            cmd,
            pass_fds=(feed_r, theirs.fileno()),
            stdin=subprocess.DEVNULL,
            start_new_session=True,  # the terminal's Ctrl-C is the run's to handle
        )
    finally:
        os.close(feed_r)
        theirs.close()
    feed = FeedWriter(feed_w)
    try:
        ready = wait_ready(ours, proc)
    except (OSError, ConsoleError, json.JSONDecodeError) as exc:
        proc.kill()
        proc.wait()
        feed.close()
        raise ConsoleError(f"--foxglove: the Foxglove server did not start: {exc}") from None
    finally:
        ours.close()
    stream = FoxgloveStream(proc, feed, int(ready["port"]))
    echo(f"foxglove: {stream.url} (Foxglove: Open connection → Foxglove WebSocket; view only)")
    return stream
