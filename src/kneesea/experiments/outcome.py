"""What an experiment returns: its numbers, their explanations, raw series, FRFs and figure data.

A :class:`TaskOutcome` is picklable (arrays, frozen dataclasses and the simulator's
:class:`~kneesea.sim.result.SimulationResult`), so tasks can run in worker processes. Its
``values`` must hold every id the registry assigns to the task (``None`` with an explanation
when a value cannot be obtained, e.g. a bandwidth above the excited band).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneesea.experiments.engine import Supervision
from kneesea.experiments.registry import Task, ids_for_task
from kneesea.identification import BandwidthResult, EstimateRecord, FRFEstimate

__all__ = ["SIM_COLUMNS", "FRFCurve", "RunRecord", "Series", "TaskOutcome"]

Series = dict[str, NDArray[np.float64]]
"""Named columns (names carry units, e.g. ``deflection_rad``), all of one length."""


@dataclass(frozen=True, eq=False)
class FRFCurve:
    """One identified frequency response, for a figure and the numbers read off it.

    Attributes
    ----------
    label
        Legend text (e.g. "spring 3, as built").
    frf
        The estimate.
    bandwidth
        The bandwidth read off it, if any.
    model_frequency_hz, model_response
        A computed response to overlay (e.g. the sampled linear loop), or empty arrays.
    """

    label: str
    frf: FRFEstimate
    bandwidth: BandwidthResult | None = None
    model_frequency_hz: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    model_response: NDArray[np.complex128] = field(
        default_factory=lambda: np.zeros(0, dtype=complex)
    )


SIM_COLUMNS: tuple[str, ...] = ("torque_spring_nm", "human_torque_nm")
"""Columns of the simulator's true state written beside a runtime run's telemetry (as
``sim_<name>``): what a rig's torque sensor would add to a session (the spring characterisation
reads it), and the simulated person's torque on the shank. The rest of the true state (motor
and knee angles and velocities, the drive's set-point) differs from the logged measurements by
an encoder count, an rpm or the delay, and is not written (``docs/experiments.md``)."""


def _to_rows(x: NDArray[np.float64], rows: int) -> NDArray[np.float64]:
    """``x`` (one value per cycle) on ``rows`` telemetry rows: the rows of a stop sequence
    after the last cycle have no simulator sample (NaN); a shorter log keeps its first rows."""
    if x.size >= rows:
        return x[:rows]
    return np.concatenate([x, np.full(rows - x.size, np.nan)])


@dataclass(frozen=True, eq=False)
class RunRecord:
    """The raw time series of one simulated run, as written to ``DIR/data/``.

    Attributes
    ----------
    name
        File stem, unique across the reproduction (e.g. ``torque_bandwidth.spring3.as_built``).
    columns
        Named columns with units in their names.
    rate_hz
        Sampling rate (Hz).
    description
        One line: what was run.
    supervision
        The supervisor's verdicts over the run (runtime engine), else ``None``.
    telemetry
        The runtime's telemetry rows as columns (runtime engine), else ``None``: the run's
        raw data is then written as a ``kneesea run`` log (:meth:`write`).
    """

    name: str
    columns: Series
    rate_hz: float
    description: str = ""
    supervision: Supervision | None = None
    telemetry: dict[str, Any] | None = None

    def write(self, directory: Path, fmt: str = "parquet") -> Path:
        """Write the raw data; returns the path.

        A runtime run (with :attr:`telemetry`) is written as a ``kneesea run`` telemetry log,
        the directory ``directory/<name>/`` (:func:`kneesea.runtime.telemetry.write_log`,
        compact: float32 and zstd), with the simulator's true state beside the runtime's
        columns as ``sim_*`` columns (:data:`SIM_COLUMNS`); ``fmt`` does not apply to it.
        Otherwise ``directory/<name>.parquet`` (compact in the same way) or ``.csv`` of
        :attr:`columns`.
        """
        import pandas as pd

        if self.telemetry is not None:
            from kneesea.runtime.telemetry import write_log

            rows = len(next(iter(self.telemetry.values()), []))
            extra = {
                f"sim_{k}": _to_rows(np.asarray(self.columns[k], dtype=float), rows)
                for k in SIM_COLUMNS
                if k in self.columns
            }
            config = {
                "source": "kneesea reproduce (runtime on the simulated orthosis)",
                "run": self.name,
                "description": self.description,
                "rate_hz": self.rate_hz,
                "supervision": None if self.supervision is None else self.supervision.to_dict(),
            }
            return write_log(
                directory / self.name, self.telemetry, config, extra=extra, compact=True
            )

        frame = pd.DataFrame({k: np.asarray(v) for k, v in self.columns.items()})
        if fmt == "csv":
            path = directory / f"{self.name}.csv"
            with path.open("w", encoding="utf-8") as fh:
                fh.write(f"# {self.description}\n# rate_hz = {self.rate_hz:g}\n")
                frame.to_csv(fh, index=False, float_format="%.9g")
            return path
        if fmt != "parquet":
            raise ValueError(f"RunRecord.write: fmt = {fmt!r} must be 'parquet' or 'csv'")
        import json

        import pyarrow as pa

        table = pa.Table.from_pandas(frame, preserve_index=False)
        meta = {
            b"kneesea.rate_hz": repr(self.rate_hz).encode(),
            b"kneesea.description": self.description.encode(),
            b"kneesea.columns": json.dumps(list(self.columns)).encode(),
        }
        table = table.replace_schema_metadata({**(table.schema.metadata or {}), **meta})
        from kneesea.runtime.telemetry import write_compact_parquet

        path = directory / f"{self.name}.parquet"
        write_compact_parquet(table, path)
        return path


@dataclass(frozen=True, eq=False)
class TaskOutcome:
    """The result of one :class:`~kneesea.experiments.registry.Task`.

    Attributes
    ----------
    task
        What was run.
    values
        Registry id → value (``None`` when not obtained).
    explanations
        Registry id → why the value differs from the paper's (or is missing).
    runs
        Raw series of every simulated run.
    frfs
        Identified responses by name, for figures.
    series
        Derived series by name (e.g. steady-state points of the spring test), for figures.
    notes
        Findings in words (what limits a bandwidth, which parameter is unknown), for the report.
    data
        Further numbers by name (diagnostics shown in the report, not registry entries).
    elapsed_s
        Wall time of the task (s); measured by the runner.
    estimates
        Registry id → estimator settings and confidence interval of each FRF-derived value.
    """

    task: Task
    values: dict[str, float | None]
    explanations: dict[str, str] = field(default_factory=dict)
    runs: tuple[RunRecord, ...] = ()
    frfs: dict[str, FRFCurve] = field(default_factory=dict)
    series: dict[str, Series] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    data: dict[str, Any] = field(default_factory=dict)
    elapsed_s: float = float("nan")
    estimates: dict[str, EstimateRecord] = field(default_factory=dict)

    def __post_init__(self) -> None:
        expected = set(ids_for_task(self.task))
        got = set(self.values)
        if got != expected:
            missing = sorted(expected - got)
            extra = sorted(got - expected)
            raise ValueError(
                f"TaskOutcome for {self.task.key}: missing ids {missing}, unexpected ids {extra}"
            )
        for k, v in list(self.values.items()):
            if v is not None and not math.isfinite(float(v)):
                self.values[k] = None
        for k, v in self.values.items():
            if v is None and not self.explanations.get(k, "").strip():
                raise ValueError(
                    f"TaskOutcome for {self.task.key}: {k} is None without explanation"
                )
