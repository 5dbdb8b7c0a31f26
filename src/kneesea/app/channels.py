"""The channels of kneesea's telemetry for the field's tools: one definition, two transports.

``kneesea log export --format mcap`` (:mod:`kneesea.app.log_export`) writes these channels to
an MCAP file; ``kneesea run --foxglove`` (:mod:`kneesea.app.console.foxglove`) streams the
same channels live to Foxglove. Both build every message here, so a recorded and a live
session carry the same topics, schemas and message bodies.

JSON-schema channels with JSON messages. Why this encoding: it is self-describing (each
channel carries its JSON Schema, with every column's unit and meaning), Foxglove opens it
without any plug-in or generated code and PlotJuggler reads it, it needs no schema compiler
on our side or the reader's, and a person can read a message. Protobuf would be about three
times smaller but needs compiled descriptors on both sides for the same information; at
200 Hz and about 1 kB a cycle, size is not the constraint.

================== ================= =========================================================
topic              schema            messages
================== ================= =========================================================
``/kneesea/cycle`` ``kneesea.Cycle`` one per logged cycle: every column of the log (NaN → null)
``/kneesea/log``   ``foxglove.Log``  one per event (operator action, injection, safe stop, …),
                                     so Foxglove's Log panel lists them
================== ================= =========================================================

A message's log time is the cycle's due time ``t_s`` from the start of the run (ns).

Examples
--------
>>> row = dict.fromkeys(CYCLE_FIELDS, 0.0) | {"t_s": 1.5, "events": "estop pressed"}
>>> msg = cycle_message(tuple(row[n] for n in CYCLE_FIELDS))
>>> log_time_ns(msg)
1500000000
>>> [(e["level"], e["message"]) for e in log_entries(msg)]
[(3, 'estop pressed')]
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import pyarrow as pa

from kneesea.app.console.feed import json_number
from kneesea.runtime.telemetry import COLUMNS

__all__ = [
    "CYCLE_FIELDS",
    "CYCLE_SCHEMA",
    "CYCLE_SCHEMA_NAME",
    "CYCLE_TOPIC",
    "LOG_SCHEMA",
    "LOG_SCHEMA_NAME",
    "LOG_TOPIC",
    "MESSAGE_ENCODING",
    "PER_RUN_FIELDS",
    "SCHEMA_ENCODING",
    "cycle_message",
    "encode",
    "event_level",
    "log_entries",
    "log_time_ns",
    "schema_bytes",
]

CYCLE_TOPIC = "/kneesea/cycle"
LOG_TOPIC = "/kneesea/log"
CYCLE_SCHEMA_NAME = "kneesea.Cycle"
LOG_SCHEMA_NAME = "foxglove.Log"
SCHEMA_ENCODING = "jsonschema"
"""Encoding of both schemas (MCAP's and Foxglove's name for JSON Schema)."""
MESSAGE_ENCODING = "json"
"""Encoding of every message."""

PER_RUN_FIELDS = ("config_hash", "version")
"""Log columns constant over a run: in the MCAP metadata record, not in each message."""

CYCLE_FIELDS: tuple[str, ...] = tuple(c.name for c in COLUMNS if c.name not in PER_RUN_FIELDS)
"""The fields of a ``/kneesea/cycle`` message, in the order :func:`cycle_message` takes."""


def _json_type(t: pa.DataType) -> Any:
    if pa.types.is_floating(t):
        return ["number", "null"]
    if pa.types.is_integer(t):
        return "integer"
    if pa.types.is_boolean(t):
        return "boolean"
    return "string"


CYCLE_SCHEMA: dict[str, Any] = {
    "title": CYCLE_SCHEMA_NAME,
    "description": "One cycle of the kneesea runtime (docs/runtime.md); NaN is written as null.",
    "type": "object",
    "properties": {
        c.name: {
            "type": _json_type(c.type),
            "description": c.doc + (f" ({c.unit})" if c.unit else ""),
        }
        for c in COLUMNS
        if c.name not in PER_RUN_FIELDS
    },
}
"""JSON Schema of a ``/kneesea/cycle`` message."""

LOG_SCHEMA: dict[str, Any] = {
    "title": LOG_SCHEMA_NAME,
    "description": "A log message",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "title": "time",
            "properties": {
                "sec": {"type": "integer", "minimum": 0},
                "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
            },
        },
        "level": {"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error"},
        "message": {"type": "string"},
        "name": {"type": "string"},
        "file": {"type": "string"},
        "line": {"type": "integer", "minimum": 0},
    },
}
"""Foxglove's well-known ``foxglove.Log`` schema (JSON encoding), for the events."""


def schema_bytes(schema: dict[str, Any]) -> bytes:
    """A schema as the bytes both transports register (the same bytes in MCAP and live)."""
    return json.dumps(schema).encode()


def event_level(text: str) -> int:
    """Foxglove log level of an event: 3 (warning) for stops and failures, else 2 (info)."""
    bad = ("safe stop", "failed", "refused", "lost", "abandoned", "estop pressed")
    return 3 if any(b in text for b in bad) else 2


def _clean(v: Any) -> Any:
    """A column value for a JSON message (NaN → null; booleans stay booleans)."""
    return v if isinstance(v, bool) else json_number(v)


def cycle_message(values: Sequence[Any]) -> dict[str, Any]:
    """The ``/kneesea/cycle`` message of one cycle, from its values in :data:`CYCLE_FIELDS`
    order (a log row, or a row of the loop)."""
    return {n: _clean(v) for n, v in zip(CYCLE_FIELDS, values, strict=True)}


def encode(message: dict[str, Any]) -> bytes:
    """A message's bytes (compact JSON; NaN was made null by :func:`cycle_message`)."""
    return json.dumps(message, allow_nan=False, separators=(",", ":")).encode()


def log_time_ns(message: dict[str, Any]) -> int:
    """Log (and publish) time of a cycle message: its ``t_s`` in ns (never negative)."""
    return max(0, round(float(message["t_s"]) * 1e9))


def log_entries(message: dict[str, Any]) -> list[dict[str, Any]]:
    """The ``/kneesea/log`` messages of a cycle message: one per event of its ``events``."""
    t_ns = log_time_ns(message)
    return [
        {
            "timestamp": {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000},
            "level": event_level(text),
            "message": text,
            "name": "kneesea.runtime",
            "file": "",
            "line": 0,
        }
        for text in filter(None, str(message.get("events") or "").split("|"))
    ]
