"""The Foxglove server process of ``kneesea run --foxglove`` (started by
:func:`kneesea.app.console.foxglove.start_foxglove`; ``python -m`` this module).

It starts the ``foxglove-sdk`` WebSocket server on 127.0.0.1 (no capability: view only),
declares the channels of :mod:`kneesea.app.channels`, says ``{"type": "ready", "port": N}``
(or ``{"type": "error", "error": why}``) on its status socket, then reads the feed
(:mod:`kneesea.app.console.feed`): every ``cycle`` message becomes one ``/kneesea/cycle``
message and one ``/kneesea/log`` message per event, built by the same functions as the MCAP
export. The SDK keeps a bounded backlog per client (the oldest message is dropped for a slow
one). The process ends when the feed closes: at the end of the run, or when the control
process dies in any way.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import socket
import sys
from typing import Any

from kneesea.app.channels import (
    CYCLE_SCHEMA,
    CYCLE_SCHEMA_NAME,
    CYCLE_TOPIC,
    LOG_SCHEMA,
    LOG_SCHEMA_NAME,
    LOG_TOPIC,
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    cycle_message,
    encode,
    log_entries,
    log_time_ns,
    schema_bytes,
)
from kneesea.app.console.feed import FeedDecoder
from kneesea.app.console.foxglove import FOXGLOVE_HOST
from kneesea.app.console.options import NICE

__all__ = ["Publisher", "main"]


class Publisher:
    """The two channels on a ``foxglove`` context, and the feed's messages published on them."""

    def __init__(self, context: Any) -> None:
        import foxglove

        def channel(topic: str, name: str, schema: dict[str, Any]) -> Any:
            return foxglove.Channel(
                topic,
                schema=foxglove.Schema(
                    name=name, encoding=SCHEMA_ENCODING, data=schema_bytes(schema)
                ),
                message_encoding=MESSAGE_ENCODING,
                context=context,
            )

        self.cycle = channel(CYCLE_TOPIC, CYCLE_SCHEMA_NAME, CYCLE_SCHEMA)
        self.log = channel(LOG_TOPIC, LOG_SCHEMA_NAME, LOG_SCHEMA)
        self.published = 0

    def publish(self, kind: str, payload: Any) -> None:
        """One feed message: a ``cycle`` is published; the others carry nothing for Foxglove."""
        if kind != "cycle":
            return
        msg = cycle_message(payload)
        t_ns = log_time_ns(msg)
        self.cycle.log(encode(msg), log_time=t_ns)
        for entry in log_entries(msg):
            self.log.log(encode(entry), log_time=t_ns)
        self.published += 1


def _say(status: socket.socket, message: dict[str, Any]) -> None:
    status.sendall((json.dumps(message) + "\n").encode())


def main(argv: list[str] | None = None) -> int:  # pragma: no cover - runs in the child
    """Entry point of the Foxglove server process."""
    parser = argparse.ArgumentParser(prog="kneesea-foxglove-server")
    parser.add_argument("--feed-fd", type=int, required=True)
    parser.add_argument("--status-fd", type=int, required=True)
    parser.add_argument("--port", type=int, required=True)
    args = parser.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the run's; the feed ends us
    with contextlib.suppress(OSError):
        os.nice(NICE)
    status = socket.socket(fileno=args.status_fd)
    try:
        import foxglove

        context = foxglove.Context()
        publisher = Publisher(context)
        server = foxglove.start_server(
            name="kneesea",
            host=FOXGLOVE_HOST,
            port=args.port,
            capabilities=[],
            context=context,
        )
    except Exception as exc:
        what = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        _say(status, {"type": "error", "error": f"port {args.port}: {what}"})
        return 1
    _say(status, {"type": "ready", "port": server.port})
    status.close()
    decoder = FeedDecoder()
    try:
        while data := os.read(args.feed_fd, 1 << 16):
            for kind, payload in decoder.feed(data):
                publisher.publish(kind, payload)
    finally:
        server.stop()
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
