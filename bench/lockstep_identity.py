"""Are the logged numbers of lock-step sessions unchanged? A before/after check for speed work.

A lock-step session (``execute_run(opts, lock_step=True)``: the runtime on simulated time, the
simulated EPOS advancing one loop period per SYNC) is deterministic, so a change that only
makes the path cheaper (the virtual bus, the object dictionaries, the walk) must leave every
logged number bit for bit as it was. This script runs a few such sessions — variable impedance,
a torque sine, variable impedance with an encoder spike the node injects into its frames — and
either saves their logs (``--save DIR``, on the old tree) or compares them with saved ones
(``--compare DIR``, on the new tree) column by column, the wall-clock columns
(:data:`WALL_CLOCK_COLUMNS`) excepted. Floats are compared as IEEE bit patterns (NaN equals
NaN). The one known race of such a session is told apart (:data:`RACE_ROWS`). Exit code 0:
identical; 1: a difference (the first row of each differing column is
printed).

Usage: ``python bench/lockstep_identity.py --save /tmp/ref [--duration 10]``, then on the
changed tree ``python bench/lockstep_identity.py --compare /tmp/ref``. It prints the CPU time
of each session as well (indicative: note the load).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from kneesea.app.run_backend import ModeChoice, RunOptions, execute_run
from kneesea.runtime.telemetry import read_log

__all__ = [
    "CASES",
    "RACE_COLUMNS",
    "RACE_ROWS",
    "WALL_CLOCK_COLUMNS",
    "compare",
    "main",
    "run_case",
]

WALL_CLOCK_COLUMNS = frozenset({"lateness_s", "compute_s", "config_hash"})
"""Columns measured on the wall clock (different in every run), and the hash of the run's
configuration (which holds the log's path)."""

RACE_COLUMNS = frozenset({"sample_time_s", "knee_speed_rad_s"})
RACE_ROWS = 10
"""The one known race of a lock-step session: the driver stamps a TPDO with its clock when it
arrives (``kneesea.hardware.link``); the SYNC's answer normally arrives after the runtime has
moved the simulated clock on to the next cycle, but a thread switch just after the SYNC
(the OS preempting the loop's thread) lets it arrive one period earlier. That cycle's
``sample_time_s`` is then one period less, and the supervisor's windowed knee speed differs
for the few cycles after it. Differences in these columns only, within ``RACE_ROWS`` rows
after a ``sample_time_s`` difference, are reported as that race, not as a change."""

CASES: dict[str, dict[str, object]] = {
    "variable-impedance": {"mode": ModeChoice.VARIABLE_IMPEDANCE},
    "torque": {"mode": ModeChoice.TORQUE, "torque_amplitude_nm": 4.0, "torque_frequency_hz": 1.0},
    "spike": {
        "mode": ModeChoice.VARIABLE_IMPEDANCE,
        "injections": (("spike-output-encoder", 4.0),),
    },
}
"""The sessions: their :class:`RunOptions` besides the duration and the log."""


def run_case(name: str, duration_s: float, log: Path) -> float:
    """Run case ``name`` lock-step for ``duration_s`` (s) into ``log``; its CPU time (s)."""
    opts = RunOptions(duration_s=duration_s, log=log, **CASES[name])  # type: ignore[arg-type]
    cpu = time.process_time()
    execute_run(opts, lock_step=True, echo=lambda _: None)
    return time.process_time() - cpu


def _bits(s: pd.Series) -> np.ndarray:
    a = s.to_numpy()
    if a.dtype.kind == "f":
        a = np.where(np.isnan(a), np.nan, a).astype(np.float64).view(np.uint64)
    return np.asarray(a)


def compare(ref: pd.DataFrame, new: pd.DataFrame) -> tuple[list[str], list[str]]:
    """The differences of two logs, and those explained by the arrival race (one line each)."""
    out: list[str] = []
    race: list[str] = []
    if len(ref) != len(new):
        out.append(f"rows: {len(ref)} before, {len(new)} after")
    if list(ref.columns) != list(new.columns):
        out.append(f"columns differ: {list(ref.columns)} / {list(new.columns)}")
    n = min(len(ref), len(new))
    raced = np.zeros(n, dtype=bool)
    if "sample_time_s" in new.columns:
        for i in np.flatnonzero(
            _bits(ref["sample_time_s"].iloc[:n]) != _bits(new["sample_time_s"].iloc[:n])
        ):
            raced[i : i + RACE_ROWS] = True
    for c in ref.columns:
        if c in WALL_CLOCK_COLUMNS or c not in new.columns:
            continue
        a, b = _bits(ref[c].iloc[:n]), _bits(new[c].iloc[:n])
        diff = np.flatnonzero(a != b)
        if diff.size:
            i = int(diff[0])
            where = race if c in RACE_COLUMNS and raced[diff].all() else out
            where.append(
                f"{c}: {diff.size} rows differ, first at row {i} (cycle {ref['cycle'].iloc[i]}): "
                f"{ref[c].iloc[i]!r} before, {new[c].iloc[i]!r} after"
            )
    return out, race


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--save", type=Path, help="write the reference logs here")
    g.add_argument("--compare", type=Path, help="compare with the reference logs here")
    p.add_argument("--duration", type=float, default=10.0, help="session length (s)")
    p.add_argument("--only", nargs="*", choices=sorted(CASES), help="these cases only")
    args = p.parse_args(argv)
    names = args.only or list(CASES)
    bad = False
    print(f"load {os.getloadavg()[0]:.2f}")
    for name in names:
        if args.save is not None:
            log = args.save / name
            cpu = run_case(name, args.duration, log)
            print(f"{name}: saved {len(read_log(log))} rows, CPU {cpu:.2f} s")
            continue
        with tempfile.TemporaryDirectory() as tmp:
            cpu = run_case(name, args.duration, Path(tmp) / "log")
            new = read_log(Path(tmp) / "log")
        lines, race = compare(read_log(args.compare / name), new)
        bad = bad or bool(lines)
        verdict = (
            "DIFFERENT" if lines else "identical but the arrival race" if race else "identical"
        )
        print(f"{name}: {len(new)} rows {verdict}, CPU {cpu:.2f} s")
        for line in lines:
            print("  " + line)
        for line in race:
            print("  race: " + line)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
