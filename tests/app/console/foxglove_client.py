"""A minimal client of the Foxglove WebSocket protocol, for the tests of ``--foxglove``.

It speaks the protocol as the Foxglove app does (subprotocol ``foxglove.sdk.v1``, the one
``foxglove-sdk`` serves): it reads ``serverInfo`` and ``advertise``, subscribes to every
advertised channel, and decodes the binary message frames (opcode 1, subscription id u32,
log time u64, little-endian, then the payload). It reads in a thread of its own until closed.
"""

from __future__ import annotations

import json
import struct
import threading
from dataclasses import dataclass, field
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

__all__ = ["FoxgloveClient", "Received"]

SUBPROTOCOL = "foxglove.sdk.v1"
_FRAME = struct.Struct("<BIQ")
MESSAGE_DATA = 1


@dataclass
class Received:
    """One message: its channel's topic, log time (ns) and the decoded JSON body."""

    topic: str
    log_time_ns: int
    body: Any


@dataclass
class FoxgloveClient:
    """Connect to ``url`` and collect what the server sends (see the module docstring)."""

    url: str
    server_info: dict[str, Any] | None = None
    channels: dict[int, dict[str, Any]] = field(default_factory=dict)
    messages: list[Received] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._ws: Any = None
        self._error: BaseException | None = None
        self._subs: dict[int, str] = {}
        self._lock = threading.Lock()
        self._open = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()
        if not self._open.wait(60) or self._error is not None:
            raise AssertionError(f"cannot connect to {self.url}: {self._error!r}")

    def topic(self, topic: str) -> list[Received]:
        """The messages received so far on ``topic``."""
        with self._lock:
            return [m for m in self.messages if m.topic == topic]

    def close(self) -> None:
        self._ws.close()
        self._thread.join(timeout=10)

    def _read(self) -> None:
        try:
            with connect(self.url, subprotocols=[SUBPROTOCOL], open_timeout=30) as ws:
                self._ws = ws
                self._open.set()
                for frame in ws:
                    if isinstance(frame, str):
                        self._control(json.loads(frame))
                    elif frame[0] == MESSAGE_DATA:
                        _, sub, t_ns = _FRAME.unpack_from(frame)
                        body = json.loads(bytes(frame[_FRAME.size :]))
                        with self._lock:
                            self.messages.append(Received(self._subs[sub], t_ns, body))
        except ConnectionClosed:
            return
        except Exception as exc:  # reported by the constructor
            self._error = exc
            self._open.set()

    def _control(self, msg: dict[str, Any]) -> None:
        if msg["op"] == "serverInfo":
            self.server_info = msg
        elif msg["op"] == "advertise":
            subs = []
            for ch in msg["channels"]:
                self.channels[ch["id"]] = ch
                sub = len(self._subs) + 1
                self._subs[sub] = ch["topic"]
                subs.append({"id": sub, "channelId": ch["id"]})
            self._ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
