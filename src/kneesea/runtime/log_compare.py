"""Are two telemetry logs the same, bit for bit?

A lock-step session (the runtime on a :class:`~kneesea.runtime.SimulatedClock`, the simulated
EPOS advancing one loop period per SYNC) is deterministic, so two runs of one tree — or a run
before and after a change that only makes the path cheaper — must log the same numbers.
:func:`compare_logs` compares two logs (:func:`~kneesea.runtime.read_log`) column by column,
floats as IEEE bit patterns (NaN equals NaN), except the columns measured on the wall clock
(:data:`WALL_CLOCK_COLUMNS`). ``bench/lockstep_identity.py`` (before/after) and the tests
(run twice) use it.

Examples
--------
>>> import pandas as pd
>>> a = pd.DataFrame({"cycle": [0, 1], "t_s": [0.0, 0.005], "compute_s": [1e-4, 2e-4]})
>>> compare_logs(a, a.assign(compute_s=[3e-4, 1e-4])).identical
True
>>> print(compare_logs(a, a.assign(t_s=[0.0, 0.005000000000000001])))
t_s: 1 rows differ, first at row 1 (cycle 1): 0.005 before, 0.005000000000000001 after
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

__all__ = ["WALL_CLOCK_COLUMNS", "LogComparison", "compare_logs"]

WALL_CLOCK_COLUMNS = frozenset({"lateness_s", "compute_s", "config_hash"})
"""Columns measured on the wall clock (different in every run), and the hash of the run's
configuration (which holds the log's path)."""


@dataclass(frozen=True)
class LogComparison:
    """The differences of two logs, one line each (row counts, columns, then each column that
    differs: how many rows, and the first with both values)."""

    differences: tuple[str, ...]

    @property
    def identical(self) -> bool:
        """No difference outside the ignored columns."""
        return not self.differences

    def __str__(self) -> str:
        return "\n".join(self.differences)


def _bits(s: pd.Series) -> np.ndarray:
    a = s.to_numpy()
    if a.dtype.kind == "f":
        a = np.where(np.isnan(a), np.nan, a).astype(np.float64).view(np.uint64)
    return np.asarray(a)


def _plain(x: object) -> object:
    """A numpy scalar as the Python number it holds (for the message)."""
    item = getattr(x, "item", None)
    return item() if callable(item) else x


def compare_logs(
    ref: pd.DataFrame, new: pd.DataFrame, *, ignore: frozenset[str] = WALL_CLOCK_COLUMNS
) -> LogComparison:
    """Compare ``new`` with ``ref`` column by column, bit for bit, but the ``ignore`` columns.

    Rows are compared up to the shorter log's length (a different length is a difference).
    """
    out: list[str] = []
    if len(ref) != len(new):
        out.append(f"rows: {len(ref)} before, {len(new)} after")
    if list(ref.columns) != list(new.columns):
        out.append(f"columns differ: {list(ref.columns)} / {list(new.columns)}")
    n = min(len(ref), len(new))
    for c in ref.columns:
        if c in ignore or c not in new.columns:
            continue
        a, b = _bits(ref[c].iloc[:n]), _bits(new[c].iloc[:n])
        diff = np.flatnonzero(a != b)
        if diff.size:
            i = int(diff[0])
            cycle = f" (cycle {_plain(ref['cycle'].iloc[i])})" if "cycle" in ref.columns else ""
            out.append(
                f"{c}: {diff.size} rows differ, first at row {i}{cycle}: "
                f"{_plain(ref[c].iloc[i])!r} before, {_plain(new[c].iloc[i])!r} after"
            )
    return LogComparison(tuple(out))
