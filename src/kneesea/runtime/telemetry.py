"""Crash-safe per-cycle telemetry: a directory of rolling Parquet parts.

Every cycle appends one row (the columns of :data:`COLUMNS`). Rows are buffered in memory
and handed, at least once per ``flush_interval_s`` of loop time (0.1 s by default), to a
writer thread that writes them as one Parquet file ``part-NNNNNN.parquet``: first under a
name starting with a dot, then renamed (``os.replace``, atomic on POSIX). A reader therefore
only ever sees complete parts — readers of Parquet datasets (pyarrow, pandas) skip names
starting with ``.`` or ``_`` — so a crash, even ``kill -9``, loses at most the rows of the
last 0.1 s (plus the part being written, a few milliseconds of work) and leaves the log
readable by ``pandas.read_parquet(dir)``. :meth:`TelemetryWriter.close` compacts the parts
into one (written, renamed, then the small parts removed; a crash in between leaves
duplicate rows, which :func:`read_log` drops).
The run's configuration, its hash and the software version are in ``_run.json`` and, per
row, in the ``config_hash`` and ``version`` columns.

Examples
--------
>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp()) / "log"
>>> w = TelemetryWriter(d, config={"rate_hz": 200.0}, flush_interval_s=0.01)
>>> w.open()
>>> for k in range(5):
...     w.append({"t_s": k * 0.005, "cycle": k, "mode": "zero-torque"})
>>> w.close()
>>> df = read_log(d)
>>> len(df), list(df["cycle"]), df["version"].iloc[0] == __version__
(5, [0, 1, 2, 3, 4], True)
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import math
import os
import queue
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from kneesea import __version__
from kneesea.model.files import existing_dir, read_text
from kneesea.model.validation import NO_VALUE, InputError, one_line

__all__ = [
    "COLUMNS",
    "FRAME_MODES",
    "LOCK_FILE",
    "PART_GLOB",
    "RUN_FILE",
    "Column",
    "LogError",
    "TelemetryWriter",
    "config_hash",
    "holds_log",
    "read_log",
    "read_run_info",
    "session_rows",
    "write_compact_parquet",
    "write_log",
]

LOCK_FILE = ".lock"
"""Name of the lock file a writer holds (``flock``) while its run lasts."""
RUN_FILE = "_run.json"
"""Name of the run-information file inside a log directory."""
PART_GLOB = "part-*.parquet"
"""Names of the Parquet parts of a log."""


@dataclass(frozen=True)
class Column:
    """One telemetry column: name, Arrow type, unit and meaning."""

    name: str
    type: pa.DataType
    unit: str
    doc: str


def _f(name: str, unit: str, doc: str) -> Column:
    return Column(name, pa.float64(), unit, doc)


def _s(name: str, doc: str) -> Column:
    return Column(name, pa.string(), "", doc)


def _i(name: str, unit: str, doc: str) -> Column:
    return Column(name, pa.int64(), unit, doc)


def _b(name: str, doc: str) -> Column:
    return Column(name, pa.bool_(), "", doc)


COLUMNS: tuple[Column, ...] = (
    _f("t_s", "s", "cycle due time from the start of the run"),
    _i("cycle", "", "cycle index (skipped deadlines counted)"),
    _s("mode", "active mode (the incoming one during a blend)"),
    _f("blend_weight", "", "weight of the incoming mode during a switch (1 outside)"),
    _s("phase", "detected gait phase (variable impedance), else empty"),
    _b("calibrated", "backlash-centring calibration done"),
    _s("calibration_phase", "phase of the calibration procedure, else empty"),
    _f("torque_request_nm", "N m", "torque the mode requested (NaN if not a torque mode)"),
    _f("torque_setpoint_nm", "N m", "torque set-point after the supervisor"),
    _f("torque_measured_nm", "N m", "torque estimate from the deflection"),
    _f("torque_filtered_nm", "N m", "after the torque loop's low-pass"),
    _f("motor_velocity_cmd_rad_s", "rad/s", "motor-velocity set-point sent (NaN: none sent)"),
    _f("desired_angle_rad", "rad", "θ_d of impedance/trajectory modes"),
    _f("desired_velocity_rad_s", "rad/s", "θ̇_d"),
    _f("stiffness_nm_per_rad", "N m/rad", "k_v in use"),
    _f("damping_nm_s_per_rad", "N m s/rad", "b_v in use"),
    _i("motor_counts", "counts", "raw motor encoder"),
    _i("output_counts", "counts", "raw output encoder"),
    _f("motor_velocity_rad_s", "rad/s", "motor velocity measured by the drive"),
    _f("current_a", "A", "motor current"),
    _i("statusword", "", "raw drive status word"),
    _s("drive_state", "drive power state"),
    _f("sample_time_s", "s", "when the drive's sample was complete (the drive's clock)"),
    _b("link_ok", "feedback could be read this cycle"),
    _f("motor_angle_rad", "rad", "θ_m (calibrated)"),
    _f("knee_angle_rad", "rad", "θ_l (calibrated)"),
    _f("knee_velocity_rad_s", "rad/s", "filtered knee velocity"),
    _f("knee_speed_rad_s", "rad/s", "supervisor's windowed knee speed"),
    _f("deflection_rad", "rad", "θ_m/N − θ_l"),
    _f("torque_lower_nm", "N m", "active lower torque bound"),
    _f("torque_upper_nm", "N m", "active upper torque bound"),
    _s("verdict", "supervisor verdict: ok, clamp, safe-stop"),
    _s("reasons", "supervisor reasons, '|'-separated"),
    _i("fault_code", "", "drive fault (EMCY) code behind a drive-fault stop"),
    _s("faults", "drive faults reported this cycle, 'name(0xCODE)|…'"),
    _s("events", "operator actions and injections this cycle, '|'-separated"),
    _b("estop", "emergency-stop input level"),
    _f("lateness_s", "s", "cycle start − due"),
    _f("compute_s", "s", "cycle work time"),
    _i("skipped_before", "", "deadlines skipped just before this cycle"),
    _s("config_hash", "hash of the run configuration"),
    _s("version", "kneesea version"),
)
"""Every column of the log, in order."""

_SCHEMA = pa.schema([pa.field(c.name, c.type) for c in COLUMNS])
_DEFAULTS: dict[str, Any] = {
    c.name: (
        float("nan")
        if pa.types.is_floating(c.type)
        else 0
        if pa.types.is_integer(c.type)
        else False
        if pa.types.is_boolean(c.type)
        else ""
    )
    for c in COLUMNS
}


def config_hash(config: Mapping[str, Any]) -> str:
    """First 16 hex digits of the SHA-256 of the configuration as canonical JSON."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class TelemetryWriter:
    """Writes rows to a log directory (see the module docstring).

    Parameters
    ----------
    path
        Log directory (created; must not hold an earlier log).
    config
        The run configuration (JSON-serialisable), stored and hashed.
    flush_interval_s
        Longest loop time between two parts (s) [0.1]; the loss bound on a crash.
    """

    def __init__(
        self, path: str | os.PathLike[str], config: Mapping[str, Any], flush_interval_s: float = 0.1
    ) -> None:
        if not flush_interval_s > 0:
            raise ValueError(f"TelemetryWriter.flush_interval_s = {flush_interval_s!r} must be > 0")
        self.path = Path(path)
        self.config = dict(config)
        self.config_hash = config_hash(self.config)
        self.flush_interval_s = float(flush_interval_s)
        self._buffer: list[Mapping[str, Any]] = []
        self._first_t: float | None = None
        self._parts = 0
        self._rows = 0
        self._queue: queue.Queue[list[Mapping[str, Any]] | None] = queue.Queue()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._lock_fd: int | None = None

    def _columns_of(self, rows: list[Mapping[str, Any]]) -> dict[str, list[Any]]:
        """The rows as columns (missing values filled, the run's hash and version added)."""
        columns = {n: [row.get(n, d) for row in rows] for n, d in _DEFAULTS.items()}
        columns["config_hash"] = [self.config_hash] * len(rows)
        columns["version"] = [__version__] * len(rows)
        return columns

    @property
    def rows_written(self) -> int:
        """Rows handed to the writer so far."""
        return self._rows

    def open(self) -> None:
        """Create the directory, take its lock, write ``_run.json``, start the writer thread.

        Raises
        ------
        LogError
            The directory cannot be created or written, holds a log already, or another run
            holds its lock (``.lock``, released when this writer closes or its process dies).
        """
        where = str(self.path)
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            lock = os.open(self.path / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise LogError(where, NO_VALUE, f"cannot be written ({exc.strerror or exc})") from None
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(lock)
            raise LogError(
                where, NO_VALUE, "is in use by another run (its lock is held); choose another --log"
            ) from None
        self._lock_fd = lock
        try:
            if holds_log(self.path):
                raise LogError(where, NO_VALUE, "holds a log already; choose a new --log path")
            os.ftruncate(lock, 0)
            os.write(lock, f"{os.getpid()}\n".encode())
            info = {"config": self.config, "config_hash": self.config_hash, "version": __version__}
            tmp = self.path / ".run.json.tmp"
            try:
                tmp.write_text(json.dumps(info, indent=2, sort_keys=True, default=str))
                os.replace(tmp, self.path / RUN_FILE)
            except OSError as exc:
                raise LogError(
                    where, NO_VALUE, f"cannot be written ({exc.strerror or exc})"
                ) from None
        except BaseException:
            self._release_lock()
            raise
        # Warm up Arrow's conversion and the Parquet writer here: their first use takes a few
        # hundred milliseconds, which must not fall into a control cycle.
        warm = pa.Table.from_pydict({n: [v] for n, v in _DEFAULTS.items()}, schema=_SCHEMA)
        pq.write_table(warm, pa.BufferOutputStream())
        self._thread = threading.Thread(target=self._writer, name="kneesea-telemetry", daemon=True)
        self._thread.start()

    def append(self, row: Mapping[str, Any]) -> None:
        """Add one cycle's row (missing columns get NaN/0/False/empty).

        The row itself is kept until its part is written (turned into columns by the writer
        thread, off the control loop): do not change it afterwards.
        """
        if self._thread is None:
            raise RuntimeError("TelemetryWriter.append before open()")
        if self._error is not None:
            raise RuntimeError(f"telemetry writer failed: {self._error!r}")
        self._buffer.append(row)
        t = float(row.get("t_s", 0.0))
        if self._first_t is None:
            self._first_t = t
        if t - self._first_t >= self.flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Hand the buffered rows to the writer thread as one part."""
        rows = self._buffer  # columns and Arrow's conversion: in the writer thread, not here
        if not rows:
            return
        self._buffer = []
        self._first_t = None
        self._rows += len(rows)
        self._queue.put(rows)

    def close(self) -> None:
        """Flush the rest and wait for the writer thread."""
        if self._thread is None:
            return
        self.flush()
        self._queue.put(None)
        self._thread.join()
        self._thread = None
        try:
            if self._error is None:
                self._compact()
        finally:
            self._release_lock()
        if self._error is not None:
            raise RuntimeError(f"telemetry writer failed: {self._error!r}")

    def _compact(self) -> None:
        """Merge the parts of this run into one part (see the module docstring)."""
        parts = sorted(self.path.glob(PART_GLOB))
        if len(parts) < 2:
            return
        table = pa.concat_tables([pq.read_table(f, schema=_SCHEMA) for f in parts])
        name = f"part-{self._parts:06d}.parquet"
        tmp = self.path / f".{name}.tmp"
        pq.write_table(table, tmp)
        os.replace(tmp, self.path / name)
        self._parts += 1
        for f in parts:
            f.unlink()

    def _release_lock(self) -> None:
        fd, self._lock_fd = self._lock_fd, None
        if fd is not None:
            os.close(fd)  # closing releases the flock

    def _writer(self) -> None:
        while True:
            rows = self._queue.get()
            if rows is None:
                return
            try:
                table = pa.Table.from_pydict(self._columns_of(rows), schema=_SCHEMA)
                name = f"part-{self._parts:06d}.parquet"
                tmp = self.path / f".{name}.tmp"
                pq.write_table(table, tmp)
                os.replace(tmp, self.path / name)
                self._parts += 1
            except BaseException as exc:  # reported to the loop on its next append
                self._error = exc
                return


COMPACT_MANTISSA_BITS = 11
"""Mantissa bits a compact log keeps of a float that is not an angle or a time: relative
error ≤ 2⁻¹² ≈ 2.4e-4 (0.004 N m at 15 N m, 2.4 mA at 10 A)."""
COMPACT_ANGLE_MANTISSA_BITS = 16
"""Mantissa bits a compact log keeps of an angle (rad): relative error ≤ 2⁻¹⁷ ≈ 7.6e-6, 2 µrad
at the knee's 0.3 rad against its encoder's 3.1 mrad count."""
FULL_FLOAT32_COLUMNS: frozenset[str] = frozenset({"motor_angle_rad"})
"""Angles a compact log keeps at float32's full precision: the motor angle reaches hundreds of
rad, where 16 bits would be coarser than the motor encoder's 1.5 mrad count."""


def _round_mantissa(a: Any, bits: int) -> Any:
    """float32 ``a`` rounded to ``bits`` mantissa bits (to nearest; NaN and infinities
    unchanged), so that the dropped bits are zero and compress away."""
    import numpy as np

    out = np.array(a, dtype=np.float32)
    drop = 23 - bits
    if drop <= 0:
        return out
    u = out.view(np.uint32)
    finite = np.isfinite(out)
    half = np.uint32(1 << (drop - 1))
    mask = np.uint32((0xFFFFFFFF >> drop) << drop)
    u[finite] = (u[finite] + half) & mask
    return out


def _compact_float(name: str, angle: bool, a: Any) -> Any:
    """The float32 stored for column ``name`` in a compact log."""
    if name in FULL_FLOAT32_COLUMNS:
        return a
    return _round_mantissa(a, COMPACT_ANGLE_MANTISSA_BITS if angle else COMPACT_MANTISSA_BITS)


EXACT_FLOAT_COLUMNS: frozenset[str] = frozenset({"t_s", "sample_time_s", "time_s"})
"""Float columns a compact log keeps in float64 (times: float32 would blur 5 ms steps after
a few hours)."""


def write_log(
    path: str | os.PathLike[str],
    columns: Mapping[str, Any],
    config: Mapping[str, Any],
    *,
    extra: Mapping[str, Any] | None = None,
    compact: bool = False,
) -> Path:
    """Write a whole log at once (a recording made offline, e.g. by ``kneesea reproduce``).

    The same directory layout as :class:`TelemetryWriter` — ``_run.json`` and one part
    ``part-000000.parquet`` of :data:`COLUMNS` (missing ones filled with their defaults) — so
    :func:`read_log`, ``kneesea log summary`` and ``kneesea identify`` read it as a session.

    Parameters
    ----------
    path
        Log directory (created; must not hold a log).
    columns
        Column name → values (one per cycle), names of :data:`COLUMNS`.
    config
        The run configuration (JSON-serialisable), stored and hashed.
    extra
        Further numeric columns (e.g. a simulator's true state), appended after
        :data:`COLUMNS`.
    compact
        The compact storage of ``kneesea reproduce`` (``docs/experiments.md``): float columns
        other than :data:`EXACT_FLOAT_COLUMNS` as float32, rounded to
        :data:`COMPACT_ANGLE_MANTISSA_BITS` mantissa bits for angles (unit rad; the motor
        angle, :data:`FULL_FLOAT32_COLUMNS`, unrounded) and :data:`COMPACT_MANTISSA_BITS`
        for every other float (far below the encoders' torque resolution, 0.33 N m);
        byte-stream-split floats, delta-coded integers, zstd. Counts are exact.
    """
    import numpy as np

    p = Path(path)
    p.mkdir(parents=True, exist_ok=True)
    if holds_log(p):
        raise FileExistsError(f"{p} already holds a log")
    n = len(next(iter(columns.values())))
    h = config_hash(config)
    arrays: dict[str, Any] = {}
    fields = []
    for c in COLUMNS:
        if c.name == "config_hash":
            values: Any = [h] * n
        elif c.name == "version":
            values = [__version__] * n
        else:
            values = columns.get(c.name)
            if values is None:
                values = [_DEFAULTS[c.name]] * n
        if pa.types.is_floating(c.type) and not isinstance(values, np.ndarray):
            values = [math.nan if v is None else v for v in values]
        arrays[c.name] = pa.array(values, type=c.type)
        fields.append(pa.field(c.name, c.type))
    for name, values in (extra or {}).items():
        arrays[name] = pa.array(np.asarray(values))
        fields.append(pa.field(name, arrays[name].type))
    table = pa.Table.from_pydict(arrays, schema=pa.schema(fields))
    info = {"config": dict(config), "config_hash": h, "version": __version__}
    (p / RUN_FILE).write_text(json.dumps(info, indent=2, sort_keys=True, default=str))
    part = p / "part-000000.parquet"
    tmp = p / ".part-000000.parquet.tmp"
    if compact:
        write_compact_parquet(table, tmp)
    else:
        pq.write_table(table, tmp)
    os.replace(tmp, part)
    return p


def write_compact_parquet(table: pa.Table, path: str | os.PathLike[str]) -> None:
    """Write ``table`` as the compact Parquet of ``kneesea reproduce`` (``docs/experiments.md``).

    Float columns other than the times (:data:`EXACT_FLOAT_COLUMNS`) become float32, rounded
    to :data:`COMPACT_ANGLE_MANTISSA_BITS` mantissa bits for angles (names ending in
    ``_rad``; :data:`FULL_FLOAT32_COLUMNS` unrounded) and :data:`COMPACT_MANTISSA_BITS` for
    the others; integers stay exact (delta-coded); floats byte-stream-split; zstd.
    """
    import numpy as np

    arrays = []
    for name, col in zip(table.column_names, table.columns, strict=True):
        if pa.types.is_floating(col.type) and name not in EXACT_FLOAT_COLUMNS:
            a = np.asarray(col.to_numpy(zero_copy_only=False), dtype=np.float32)
            arrays.append(pa.array(_compact_float(name, name.endswith("_rad"), a)))
        else:
            arrays.append(col)
    compact = pa.Table.from_arrays(arrays, names=table.column_names).replace_schema_metadata(
        table.schema.metadata
    )
    floats = [f.name for f in compact.schema if pa.types.is_floating(f.type)]
    ints = [f.name for f in compact.schema if pa.types.is_integer(f.type)]
    pq.write_table(
        compact,
        path,
        compression="zstd",
        compression_level=6,
        use_dictionary=[n for n in compact.column_names if n not in floats and n not in ints],
        use_byte_stream_split=floats,
        column_encoding=dict.fromkeys(ints, "DELTA_BINARY_PACKED"),
    )


def holds_log(path: str | os.PathLike[str]) -> bool:
    """Whether the directory ``path`` holds (a part of) a log already."""
    p = Path(path)
    return p.is_dir() and any(p.glob(PART_GLOB))


class LogError(InputError):
    """A path is not a readable kneesea telemetry log (one line: the file and why)."""


def read_log(path: str | os.PathLike[str]) -> Any:
    """Read a log directory into a pandas DataFrame, sorted by cycle.

    Equivalent to ``pandas.read_parquet(path)`` (which works as well), with the rows in order.

    Raises
    ------
    LogError
        ``path`` is not a directory, or a part of it is not a readable Parquet file of the
        log's columns.
    """
    import pandas as pd

    p = Path(path)
    try:
        existing_dir(p, what="telemetry log directory")
    except InputError as exc:
        raise LogError(exc.where, NO_VALUE, exc.allowed) from None
    parts = sorted(p.glob(PART_GLOB))
    if not parts:
        return pd.DataFrame({c.name: pd.Series(dtype=c.type.to_pandas_dtype()) for c in COLUMNS})
    frames = []
    for f in parts:
        try:
            frames.append(pd.read_parquet(f))
        except (OSError, ValueError) as exc:  # pyarrow's errors derive from these
            raise LogError(
                str(f), NO_VALUE, f"is not a readable Parquet part of a log ({one_line(str(exc))})"
            ) from None
    df = pd.concat(frames, ignore_index=True)
    if "cycle" not in df.columns:
        raise LogError(str(p), NO_VALUE, "is not a kneesea telemetry log (no 'cycle' column)")
    if len(frames) > 1:  # a crash during the compaction at close leaves rows twice
        df = df.drop_duplicates(subset=["cycle", "t_s", "events"], keep="last")
    return df.sort_values("cycle", kind="stable").reset_index(drop=True)


FRAME_MODES = frozenset({"calibration", "idle"})
"""Modes around a run's session in its log: the calibration before it, the stop sequence
(zero set-point, quick stop, disable) after it."""


def session_rows(frame: Any) -> tuple[str, slice] | None:
    """The session of a log read by :func:`read_log`: its mode and the slice of its rows.

    A log of ``kneesea run`` (and a run of ``kneesea reproduce``) holds the calibration, then
    the session's one mode, then the stop sequence's ``idle`` rows, whose times may repeat.
    ``None`` when the log holds no mode outside :data:`FRAME_MODES`, more than one, or the
    one in more than one stretch of rows (a console switched modes): then the log is not one
    session.

    Examples
    --------
    >>> import pandas as pd
    >>> session_rows(pd.DataFrame({"mode": ["calibration", "torque", "torque", "idle"]}))
    ('torque', slice(1, 3, None))
    >>> session_rows(pd.DataFrame({"mode": ["torque", "idle", "torque"]})) is None
    True
    """
    import numpy as np

    modes = [str(m) for m in frame["mode"].unique() if str(m) not in FRAME_MODES]
    if len(modes) != 1:
        return None
    rows = np.flatnonzero(np.asarray(frame["mode"] == modes[0]))
    if rows[-1] - rows[0] + 1 != rows.size:
        return None
    return modes[0], slice(int(rows[0]), int(rows[-1]) + 1)


def read_run_info(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The contents of ``_run.json`` (configuration, hash, version).

    Raises
    ------
    LogError
        The file is missing, not UTF-8 text, or not a JSON object.
    """
    f = Path(path) / RUN_FILE
    try:
        info = json.loads(read_text(f, what="run information, JSON"))
    except InputError as exc:
        raise LogError(exc.where, NO_VALUE, exc.allowed) from None
    except (json.JSONDecodeError, RecursionError) as exc:
        raise LogError(str(f), NO_VALUE, f"is not valid JSON ({one_line(str(exc))})") from None
    if not isinstance(info, dict):
        raise LogError(str(f), NO_VALUE, "is not a JSON object")
    return info
