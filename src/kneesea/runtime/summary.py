"""What a telemetry log says happened: the pure core of ``kneesea log summary``.

:func:`summarize_frame` reads the columns of :data:`kneesea.runtime.telemetry.COLUMNS` from a
DataFrame and returns a :class:`LogSummary` (duration, modes with their times, verdict counts,
clamp reasons, safe stops, drive faults and events with their times, timing statistics);
:func:`summarize_log` does the same from a log directory.

Examples
--------
>>> import pandas as pd
>>> df = pd.DataFrame({
...     "t_s": [0.0, 0.005, 0.010, 0.015], "cycle": [0, 1, 2, 3],
...     "mode": ["zero-torque"] * 4, "verdict": ["ok", "clamp", "ok", "safe-stop"],
...     "reasons": ["ok", "slew-limit", "ok", "estop"], "faults": ["", "", "", ""],
...     "fault_code": [0, 0, 0, 0], "events": ["", "", "", "estop pressed"],
...     "lateness_s": [1e-4] * 4, "compute_s": [2e-4] * 4, "skipped_before": [0, 0, 1, 0]})
>>> s = summarize_frame(df, rate_hz=200.0)
>>> s.verdicts, s.stops[0].reasons, s.timing.overruns
({'ok': 2, 'clamp': 1, 'safe-stop': 1}, 'estop', 1)
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from kneesea.model.validation import NO_VALUE
from kneesea.runtime.timing import TimingSummary, summarize

__all__ = [
    "SUMMARY_COLUMNS",
    "LogSummary",
    "ModeSpan",
    "StopEvent",
    "summarize_frame",
    "summarize_log",
]


@dataclass(frozen=True)
class ModeSpan:
    """A mode and the time span it was active (s)."""

    mode: str
    start_s: float
    end_s: float


@dataclass(frozen=True)
class StopEvent:
    """A safe stop: when, why, and the drive's fault code (0 when none)."""

    time_s: float
    reasons: str
    fault_code: int


@dataclass(frozen=True)
class LogSummary:
    """Everything :func:`summarize_frame` found (times in s from the start of the run)."""

    duration_s: float
    cycles: int
    modes: tuple[ModeSpan, ...]
    verdicts: dict[str, int]
    clamp_reasons: dict[str, int]
    stops: tuple[StopEvent, ...]
    faults: tuple[tuple[float, str], ...]
    events: tuple[tuple[float, str], ...]
    timing: TimingSummary
    version: str = ""
    config_hash: str = ""

    def lines(self) -> list[str]:
        """Human-readable report."""
        out = [
            f"kneesea {self.version}  config {self.config_hash}",
            f"duration {self.duration_s:.3f} s, {self.cycles} cycles logged",
            "modes:",
        ]
        out += [f"  {m.start_s:9.3f} – {m.end_s:9.3f} s  {m.mode}" for m in self.modes]
        out.append("verdicts: " + ", ".join(f"{k} {v}" for k, v in self.verdicts.items()))
        if self.clamp_reasons:
            out.append(
                "clamped by: " + ", ".join(f"{k} {v}" for k, v in self.clamp_reasons.items())
            )
        if self.stops:
            out.append("safe stops:")
            out += [
                f"  {s.time_s:9.3f} s  {s.reasons}"
                + (f"  (fault code 0x{s.fault_code:04X})" if s.fault_code else "")
                for s in self.stops
            ]
        if self.faults:
            out.append("drive faults (first report):")
            out += [f"  {t:9.3f} s  {f}" for t, f in self.faults]
        if self.events:
            out.append("events:")
            out += [f"  {t:9.3f} s  {e}" for t, e in self.events]
        out.append("timing:")
        out += ["  " + line for line in self.timing.lines()]
        return out


def _first_str(df: Any, col: str) -> str:
    return str(df[col].iloc[0]) if col in df.columns and len(df) else ""


SUMMARY_COLUMNS: tuple[str, ...] = (
    "t_s",
    "mode",
    "verdict",
    "reasons",
    "fault_code",
    "faults",
    "events",
    "lateness_s",
    "skipped_before",
    "compute_s",
)
"""Columns of the log that :func:`summarize_frame` reads."""


def summarize_frame(df: Any, rate_hz: float) -> LogSummary:
    """Summarise a telemetry DataFrame (columns of the log; rows in cycle order)."""
    n = len(df)
    t = df["t_s"].to_numpy(dtype=float)
    modes: list[ModeSpan] = []
    if n:
        m = df["mode"].astype(str).to_numpy()
        change = np.flatnonzero(m[1:] != m[:-1]) + 1
        starts = np.concatenate([[0], change])
        ends = np.concatenate([change, [n]])
        modes = [
            ModeSpan(str(m[a]), float(t[a]), float(t[b - 1]))
            for a, b in zip(starts, ends, strict=True)
        ]
    verdicts = {str(k): int(v) for k, v in df["verdict"].value_counts(sort=False).items()}
    clamps: dict[str, int] = {}
    for reasons in df.loc[df["verdict"] == "clamp", "reasons"].astype(str):
        for r in reasons.split("|"):
            clamps[r] = clamps.get(r, 0) + 1
    stops: list[StopEvent] = []
    v = df["verdict"].astype(str).to_numpy()
    for k in np.flatnonzero(
        (v == "safe-stop") & (np.roll(v, 1) != "safe-stop")
        | ((v == "safe-stop") & (np.arange(n) == 0))
    ):
        stops.append(
            StopEvent(float(t[k]), str(df["reasons"].iloc[k]), int(df["fault_code"].iloc[k]))
        )
    faults: list[tuple[float, str]] = []
    seen: set[str] = set()
    for tk, fs in zip(t, df["faults"].astype(str), strict=True):
        for f in filter(None, fs.split("|")):
            if f not in seen:
                seen.add(f)
                faults.append((float(tk), f))
    events = [
        (float(tk), e)
        for tk, es in zip(t, df["events"].astype(str), strict=True)
        for e in filter(None, es.split("|"))
    ]
    # The loop's own rows carry their lateness; the stop sequence's rows (after the loop) do
    # not, but the first of them carries the deadlines skipped after the last cycle: the
    # figures are the ones ``kneesea run`` printed (Runtime.stats).
    late_all = df["lateness_s"].to_numpy(dtype=float)
    loop = np.isfinite(late_all)
    late = late_all[loop]
    skipped = df["skipped_before"].to_numpy(dtype=int)
    threshold = 0.25 / rate_hz
    started = (t + np.where(loop, late_all, 0.0))[loop]
    timing = TimingSummary(
        rate_hz=rate_hz,
        cycles=int(loop.sum()),
        skipped=int(skipped.sum()),
        overruns=int((skipped > 0).sum()),
        late_cycles=int((late > threshold).sum()),
        late_threshold_s=threshold,
        lateness_s=summarize(late),
        compute_s=summarize(df["compute_s"].to_numpy(dtype=float)[loop]),
        interval_s=summarize(np.diff(started)) if len(started) > 1 else summarize([]),
    )
    return LogSummary(
        duration_s=float(t[-1] - t[0]) if n else 0.0,
        cycles=int(loop.sum()),
        modes=tuple(modes),
        verdicts=verdicts,
        clamp_reasons=clamps,
        stops=tuple(stops),
        faults=tuple(faults),
        events=tuple(events),
        timing=timing,
        version=_first_str(df, "version"),
        config_hash=_first_str(df, "config_hash"),
    )


def summarize_log(path: str | os.PathLike[str]) -> LogSummary:
    """Summarise the log directory at ``path`` (rate from its ``_run.json``)."""
    from kneesea.runtime.telemetry import RUN_FILE, LogError, read_log, read_run_info

    df = read_log(path)
    missing = [c for c in SUMMARY_COLUMNS if c not in df.columns]
    if missing:
        raise LogError(
            str(path), NO_VALUE, f"is not a kneesea telemetry log (no column {', '.join(missing)})"
        )
    if not len(df) and not (Path(path) / RUN_FILE).is_file():
        raise LogError(
            str(path), NO_VALUE, "holds no telemetry log (no part-*.parquet, no _run.json)"
        )
    try:
        rate = float(read_run_info(path)["config"]["rate_hz"])
    except (LogError, KeyError, TypeError, ValueError):
        if not len(df):  # nothing but a damaged _run.json: not a log to summarise
            read_run_info(path)
        dt = np.median(np.diff(df["t_s"].to_numpy())) if len(df) > 1 else 0.005
        rate = 1.0 / dt
    return summarize_frame(df, rate)
