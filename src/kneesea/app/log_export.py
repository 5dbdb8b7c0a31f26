"""Telemetry logs in the formats the field's tools open: MCAP (Foxglove, PlotJuggler) and CSV.

The log ``kneesea run`` writes (:mod:`kneesea.runtime.telemetry`, Parquet parts) stays the
recording format; these are exports of it.

MCAP (:func:`export_mcap`) — the channels of :mod:`kneesea.app.channels` (JSON-schema
channels with JSON messages: ``/kneesea/cycle``, one message per logged cycle, and
``/kneesea/log``, one per event; the encoding and why are said there), the same channels
``kneesea run --foxglove`` streams live, plus a metadata record ``kneesea.run``
(configuration, its hash, the software version). Log and publish times are the cycle's due
time ``t_s`` from the start of the run (ns): the log does not record the wall-clock time of
its start, and the same log always exports to the same bytes.

CSV (:func:`export_csv`) — one row per cycle, every column of the log, a header of the column
names (their units are in the names, e.g. ``torque_measured_nm``); NaN is an empty field.

Both refuse to overwrite a file and write atomically (a temporary name, then a rename), so a
failed export damages nothing.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kneesea.app.channels import (
    CYCLE_FIELDS,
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
    event_level,
    log_entries,
    log_time_ns,
    schema_bytes,
)
from kneesea.runtime.telemetry import RUN_FILE, read_log, read_run_info

__all__ = [
    "CYCLE_SCHEMA",
    "CYCLE_TOPIC",
    "LOG_SCHEMA",
    "LOG_TOPIC",
    "ExportResult",
    "check_log",
    "event_level",
    "export_csv",
    "export_mcap",
]


@dataclass(frozen=True)
class ExportResult:
    """What an export wrote.

    Attributes
    ----------
    path
        The file written.
    cycles
        Cycles (rows, or ``/kneesea/cycle`` messages).
    events
        ``/kneesea/log`` messages (MCAP; 0 for CSV).
    """

    path: Path
    cycles: int
    events: int


def check_log(log: Path) -> None:
    """Raise ``ValueError`` (one line) unless ``log`` is a telemetry log directory."""
    if not log.is_dir():
        raise ValueError(f"LOG {log}: not a directory (a log written by kneesea run --log)")
    if not any(log.glob("part-*.parquet")) and not (log / RUN_FILE).exists():
        raise ValueError(f"LOG {log}: not a telemetry log (no {RUN_FILE}, no part-*.parquet)")


def _check_out(out: Path) -> None:
    if out.exists():
        raise ValueError(f"--out {out}: exists; choose a new path (nothing was overwritten)")
    if not out.parent.is_dir():
        raise ValueError(f"--out {out}: the folder {out.parent} does not exist")


def _begin(log: Path, out: Path) -> tuple[Any, Path]:
    """Check both paths; the log's rows and the temporary name to write ``out`` under."""
    check_log(log)
    _check_out(out)
    return read_log(log), out.with_name(f".{out.name}.tmp")


def _replace_atomically(tmp: Path, out: Path) -> None:
    if out.exists():  # appeared meanwhile: keep it
        tmp.unlink()
        raise ValueError(f"--out {out}: exists; choose a new path (nothing was overwritten)")
    os.replace(tmp, out)


def export_mcap(log: Path, out: Path) -> ExportResult:
    """Write the log ``log`` as the MCAP file ``out`` (module docstring).

    Raises
    ------
    ValueError
        ``log`` is not a log, or ``out`` exists or has no folder.
    """
    from mcap.writer import CompressionType, Writer

    df, tmp = _begin(log, out)
    info = read_run_info(log) if (log / RUN_FILE).exists() else {}
    events = 0
    with tmp.open("wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library="kneesea")
        cyc_schema = w.register_schema(
            CYCLE_SCHEMA_NAME, SCHEMA_ENCODING, schema_bytes(CYCLE_SCHEMA)
        )
        log_schema = w.register_schema(LOG_SCHEMA_NAME, SCHEMA_ENCODING, schema_bytes(LOG_SCHEMA))
        cyc = w.register_channel(CYCLE_TOPIC, MESSAGE_ENCODING, cyc_schema)
        lch = w.register_channel(LOG_TOPIC, MESSAGE_ENCODING, log_schema)
        columns = [df[n].tolist() for n in CYCLE_FIELDS]
        for i, values in enumerate(zip(*columns, strict=True)):
            msg = cycle_message(values)
            t_ns = log_time_ns(msg)
            w.add_message(cyc, log_time=t_ns, data=encode(msg), publish_time=t_ns, sequence=i)
            for entry in log_entries(msg):
                w.add_message(
                    lch, log_time=t_ns, data=encode(entry), publish_time=t_ns, sequence=events
                )
                events += 1
        w.add_metadata(
            "kneesea.run",
            {
                "config": json.dumps(info.get("config", {}), sort_keys=True, default=str),
                "config_hash": str(info.get("config_hash", "")),
                "version": str(info.get("version", "")),
                "source": log.name,
            },
        )
        w.finish()
    _replace_atomically(tmp, out)
    return ExportResult(out, len(df), events)


def export_csv(log: Path, out: Path) -> ExportResult:
    """Write the log ``log`` as the CSV file ``out`` (module docstring; raises as
    :func:`export_mcap`)."""
    df, tmp = _begin(log, out)
    df.to_csv(tmp, index=False)
    _replace_atomically(tmp, out)
    return ExportResult(out, len(df), 0)
