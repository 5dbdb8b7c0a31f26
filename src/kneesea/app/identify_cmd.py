"""``kneesea identify``: H1, H2, coherence and bandwidth from any recording (CSV, Parquet, or a
``kneesea run`` telemetry log directory).

The same estimators *and the same defaults* the reproduction uses, on a lab's own logs::

    kneesea identify run.csv --input tau_ref_nm --output tau_l_nm
    kneesea identify out/data/torque_bandwidth.spring3.as_built.parquet \
        --input torque_reference_nm --output torque_measured_nm
    kneesea identify run.parquet --input theta_l_rad --output tau_l_nm --fs 200 --json \
        --preset stiffness
    kneesea identify run.csv --input x --output y --plot frf.png --frf-csv frf.csv

Without options the settings are those ``kneesea reproduce`` identifies the torque chirp with
(``--preset torque``: :func:`kneesea.experiments.common.torque_identification` of the default
configuration); ``--preset stiffness`` / ``damping`` take those of the impedance experiments;
every option overrides one field. Without ``--preset``, a recording named after a reproduce
run (``stiffness_control.spring3.kv30.as_built``, the file's stem or its log's ``_run.json``)
takes that experiment's preset; raw data inside a reproduction's output (``OUT/data/``) is
identified with that run's configuration (``OUT/config.json``: e.g. ``--quick``'s shorter
impedance segments), so the defaults are the settings ``results.json`` was made with. The printed record — settings, value, confidence interval,
coherence at the crossing, or why the bandwidth is not determined — is the ``identification``
record of ``results.json``.

The sampling rate comes from ``--fs`` or from a time column (``--time``, or the first of
``time_s``, ``t_s``, ``time``, ``t``, ``time_ns``… present) of any common type — float seconds,
integers with their unit in the name, datetimes, ISO 8601 text
(:func:`kneesea.identification.recording.time_seconds`); a time column that is not uniformly
spaced is refused with the step where it breaks, and jitter within the tolerance is said.
Bad input (a file, a column, an option) ends in one line and exit code 2
(:mod:`kneesea.app.errors`).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from kneesea.app import options as K
from kneesea.app.options import SAMPLING_RATE_HZ, choose
from kneesea.model.validation import NO_VALUE, InputError, one_line

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from kneesea.experiments.config import ExperimentConfig
    from kneesea.identification import (
        BandwidthResult,
        EstimateRecord,
        FRFEstimate,
        IdentificationSettings,
    )

__all__ = [
    "IdentifyPreset",
    "IdentifyReport",
    "identify_file",
    "load_columns",
    "register",
    "run_configuration",
]

TIME_COLUMN_CANDIDATES: tuple[str, ...] = (
    "time_s",
    "t_s",
    "time",
    "t",
    "time_ns",
    "t_ns",
    "time_us",
    "time_ms",
    "timestamp",
)
"""Names tried, in order, for the time column when ``--time`` is not given (the column may be
float seconds, integers with their unit in the name, datetimes or ISO 8601 text:
:func:`kneesea.identification.recording.time_seconds`)."""


class IdentifyPreset(enum.Enum):
    """Which experiment's identification settings ``kneesea identify`` starts from."""

    TORQUE = "torque"
    """τ_l/τ_l^d of the torque chirp (Fig. 14): −3 dB drop."""
    STIFFNESS = "stiffness"
    """T_k = τ_l/θ_l of the stiffness loop (Fig. 17): ±3 dB departure."""
    DAMPING = "damping"
    """T_b = τ_l/θ̇_l from θ_l of the damping loop (Fig. 16): ±3 dB departure."""

    def settings(self, config: ExperimentConfig | None = None) -> IdentificationSettings:
        """The settings ``kneesea reproduce`` uses for this experiment, with ``config`` (the
        default configuration if ``None``)."""
        from kneesea.experiments.common import impedance_identification, torque_identification
        from kneesea.experiments.config import ExperimentConfig

        config = config if config is not None else ExperimentConfig()
        if self is IdentifyPreset.TORQUE:
            return torque_identification(config)
        return impedance_identification(config, damping=self is IdentifyPreset.DAMPING)


@dataclass(frozen=True)
class IdentifyReport:
    """What ``kneesea identify`` computed.

    Attributes
    ----------
    path, input_column, output_column
        What was analysed.
    rate_hz, n_samples
        Sampling rate (Hz) and record length.
    frf
        The estimate.
    bandwidth
        The bandwidth by the chosen definition.
    preset, settings
        The preset started from and the settings used (after the options).
    """

    path: Path
    input_column: str
    output_column: str
    rate_hz: float
    n_samples: int
    frf: FRFEstimate
    bandwidth: BandwidthResult
    preset: IdentifyPreset = IdentifyPreset.TORQUE
    settings: IdentificationSettings | None = None
    notes: tuple[str, ...] = ()
    """What the user should know about the record (sampling jitter, --fs against the time,
    rows left out at the ends)."""

    @property
    def record(self) -> EstimateRecord:
        """The record of the bandwidth, as in ``results.json``'s ``identification``."""
        return self.bandwidth.record(
            sources=(self.path.stem if self.path.is_file() else self.path.name,)
        )

    def to_dict(self, *, include_frf: bool = True) -> dict[str, Any]:
        """Plain-JSON form (NaN as null)."""

        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        out: dict[str, Any] = {
            "file": str(self.path),
            "input": self.input_column,
            "output": self.output_column,
            "rate_hz": self.rate_hz,
            "n_samples": self.n_samples,
            "duration_s": self.n_samples / self.rate_hz,
            "n_averages": self.frf.n_averages,
            "resolution_hz": self.frf.resolution_hz,
            "settings": self.frf.settings.to_dict(),
            "bandwidth_hz": num(self.bandwidth.value_hz or math.nan),
            "bandwidth_definition": self.bandwidth.definition.value,
            "reference_gain": num(self.bandwidth.reference_gain),
            "reference_gain_db": num(self.bandwidth.reference_gain_db),
            "coherence_at_bandwidth": num(self.bandwidth.coherence_at_crossing),
            "preset": self.preset.value,
            "interval_hz": self.record.to_dict()["interval"],
            "status": self.bandwidth.status.value,
            "reason": self.bandwidth.reason,
            "record": self.record.to_dict(),
            "notes": list(self.notes),
        }
        if include_frf:
            out["frf"] = {
                k: [num(float(v)) for v in col] for k, col in self.frf.to_columns().items()
            }
        return out


def load_columns(
    path: Path, names: list[str], *, raw: Collection[str] = (), notes: list[str] | None = None
) -> tuple[dict[str, NDArray[Any]], list[str]]:
    """Read the named columns of a CSV or Parquet file (or a telemetry log) as float arrays.

    Returns the columns found and the list of every column in the file. Missing requested
    columns are simply absent from the dict (the caller names them in its error). Columns in
    ``raw`` (time columns) keep their type (datetimes as UTC ``datetime64``, text as text).
    Of a telemetry log only its session's rows are read (the calibration before it and the
    stop sequence after it left out, :func:`kneesea.runtime.telemetry.session_rows`); what
    was left out is appended to ``notes``.
    """
    import numpy as np
    import pandas as pd

    from kneesea.identification.recording import RecordingError
    from kneesea.model.files import check_text_file

    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    suffix = path.suffix.lower()
    try:
        if path.is_dir():
            frame, session_note = _session_of_log(_read_log_dir(path))
            if session_note is not None and notes is not None:
                notes.append(session_note)
        elif suffix in (".parquet", ".pq"):
            frame = pd.read_parquet(path)
        elif suffix in (".csv", ".txt"):
            check_text_file(path, what="CSV recording")
            frame = pd.read_csv(path, comment="#")
        else:
            raise RecordingError(
                f"{path}: unknown file type {suffix!r}; use .csv or .parquet (.pq)"
            )
    except (ValueError, OSError) as exc:
        if isinstance(exc, InputError):
            raise
        raise RecordingError(f"{path}: cannot be read ({exc})") from exc
    columns = [str(c) for c in frame.columns]
    found: dict[str, NDArray[Any]] = {}
    for name in names:
        if name in frame.columns and name in raw:
            found[name] = _raw_column(frame[name])
        elif name in frame.columns:
            try:
                found[name] = np.asarray(frame[name].to_numpy(dtype=float), dtype=float)
            except (TypeError, ValueError) as exc:
                raise RecordingError(f"{path}: column {name!r} is not numeric ({exc})") from exc
    return found, columns


def _raw_column(series: Any) -> NDArray[Any]:
    """A time column as numpy: datetimes as UTC ``datetime64[ns]``, anything else as is."""
    import numpy as np
    import pandas as pd

    if isinstance(series.dtype, pd.DatetimeTZDtype):
        series = series.dt.tz_convert("UTC").dt.tz_localize(None)
    return np.asarray(series.to_numpy())


def _read_log_dir(path: Path) -> Any:
    """A ``kneesea run`` telemetry log directory (Parquet parts) as one frame."""
    from kneesea.identification.recording import RecordingError
    from kneesea.runtime.telemetry import read_log

    if not any(path.glob("part-*.parquet")):
        raise RecordingError(
            f"{path}: a directory without telemetry parts (part-*.parquet); give a CSV or "
            "Parquet file or a kneesea run log directory"
        )
    return read_log(path)


def _session_of_log(frame: Any) -> tuple[Any, str | None]:
    """A log's session rows (:func:`kneesea.runtime.telemetry.session_rows`) and the note
    saying what was left out; the whole log if it is not one session."""
    from kneesea.runtime.telemetry import session_rows

    found = session_rows(frame) if "mode" in frame.columns else None
    if found is None or (found[1].start == 0 and found[1].stop == len(frame)):
        return frame, None
    mode, rows = found
    left = ", ".join(
        sorted(
            {str(m) for m in frame["mode"].iloc[: rows.start]}
            | {str(m) for m in frame["mode"].iloc[rows.stop :]}
        )
    )
    note = (
        f"the {mode!r} session, rows {rows.start}-{rows.stop - 1}, is analysed; the log's "
        f"{left} rows around it are left out"
    )
    return frame.iloc[rows].reset_index(drop=True), note


_PRESET_OF_EXPERIMENT = {
    "torque_bandwidth": IdentifyPreset.TORQUE,
    "stiffness_control": IdentifyPreset.STIFFNESS,
    "damping_control": IdentifyPreset.DAMPING,
}
"""The preset of each FRF experiment of ``kneesea reproduce``, by the first part of its run's
name (``stiffness_control.spring3.kv30.as_built``)."""


def _run_name(path: Path) -> str:
    """The name of the reproduce run a recording holds: its log's ``_run.json`` ``run``, or the
    file's stem ("" when there is none)."""
    from kneesea.runtime.telemetry import RUN_FILE, read_run_info

    if path.is_dir():
        if not (path / RUN_FILE).is_file():
            return ""
        info = read_run_info(path).get("config", {})
        return str(info.get("run", "")) if isinstance(info, dict) else ""
    return path.stem


def run_configuration(path: Path) -> tuple[ExperimentConfig | None, str | None]:
    """The configuration of the ``kneesea reproduce`` run whose raw data ``path`` is, and the
    note that says so.

    A reproduction writes its raw data to ``OUT/data/`` and every parameter it used to
    ``OUT/config.json`` (its ``quick``, ``overrides`` and ``parameters``, as dotted paths); a
    recording there is identified by that run's settings (``--quick`` ones: 2048-sample
    impedance FRFs). ``(None, None)`` for a recording elsewhere; ``(None, note)`` when a
    ``config.json`` beside ``data/`` is not a reproduction's (the defaults are used, and said).

    Raises
    ------
    RecordingError
        ``OUT/config.json`` is a reproduction's but its parameters are refused.
    """
    import json

    from kneesea.experiments.config import ExperimentConfig, apply_overrides
    from kneesea.identification.recording import RecordingError
    from kneesea.model.files import read_text

    data = path.resolve().parent
    cfg = data.parent / "config.json"
    if data.name != "data" or not cfg.is_file():
        return None, None
    try:
        doc = json.loads(read_text(cfg, what="reproduce configuration, JSON"))
    except (ValueError, RecursionError):
        doc = None
    if not (isinstance(doc, dict) and {"quick", "parameters"} <= doc.keys()):
        return None, f"{cfg} is not a kneesea reproduce configuration: the defaults are used"
    try:
        return apply_overrides(ExperimentConfig(), doc["parameters"]), (
            f"settings of the reproduce run of {cfg}"
        )
    except (ValueError, KeyError, TypeError) as exc:
        raise RecordingError(
            f"{cfg}: not the configuration of a kneesea reproduce run ({one_line(str(exc))}); "
            "move the recording out of its data/ directory to identify it with the defaults"
        ) from None


def identify_file(
    path: Path,
    input_column: str,
    output_column: str,
    *,
    rate_hz: float | None = None,
    time_column: str | None = None,
    segment_length: int | None = None,
    overlap: float | None = None,
    window: str | None = None,
    definition: str | None = None,
    max_frequency_hz: float | None = None,
    min_coherence: float | None = None,
    reference_gain: float | None = None,
    preset: str | None = None,
    estimator: str | None = None,
    reference_band_hz: tuple[float, float] | None = None,
    confidence: float | None = None,
) -> IdentifyReport:
    """Load a recording and identify input → output (the core of ``kneesea identify``).

    The settings are those of ``preset`` (:class:`IdentifyPreset`, the reproduction's), each
    argument that is not ``None`` replacing one field. Without ``preset``, the one of the
    reproduce experiment the recording's run name says (``stiffness_control.…``), else
    torque. For raw data of a reproduction (``OUT/data/``), the configuration is that run's
    (:func:`run_configuration`), else the default one.

    Raises
    ------
    RecordingError
        For a missing file or column, a time column that is not uniform, or too few samples;
        the message says what is wrong and what is available.
    """
    import numpy as np

    from kneesea.identification import (
        BandwidthDefinition,
        RecordingError,
        Window,
        check_signal,
        identify,
        sampling,
        sampling_rate,
        time_seconds,
    )

    if window is not None:
        choose(Window, "--window", window)
    if definition is not None:
        choose(BandwidthDefinition, "--definition", definition)
    wanted = [input_column, output_column]
    if time_column is not None:
        wanted.append(time_column)
    else:
        wanted.extend(TIME_COLUMN_CANDIDATES)
    notes: list[str] = []
    cols, available = load_columns(path, wanted, raw=wanted[2:], notes=notes)
    for role, name in (("input", input_column), ("output", output_column)):
        if name not in cols:
            raise RecordingError(
                f"{path}: no {role} column {name!r}; the file has: {', '.join(available)}"
            )
    if time_column is not None and time_column not in cols:
        raise RecordingError(
            f"{path}: no time column {time_column!r}; the file has: {', '.join(available)}"
        )
    time_name = time_column or next((c for c in TIME_COLUMN_CANDIDATES if c in cols), None)
    x, y = cols[input_column], cols[output_column]
    # Rows where the signals are not defined yet (a log's calibration, a filter's warm-up) or
    # any more, at the two ends of the record, are left out and said; a gap inside is refused.
    both = np.isfinite(x) & np.isfinite(y)
    if both.any() and not both.all():
        first, last = int(np.argmax(both)), int(both.size - np.argmax(both[::-1]))
        if both[first:last].all():
            notes.append(
                f"rows 0-{first - 1} and {last}-{both.size - 1} (where {input_column!r} or "
                f"{output_column!r} is not a number) are left out"
                if first and last < both.size
                else f"rows {0 if first else last}-{first - 1 if first else both.size - 1} "
                f"(where {input_column!r} or {output_column!r} is not a number) are left out"
            )
            x, y = x[first:last], y[first:last]
            cols = {k: v[first:last] for k, v in cols.items()}
    try:
        x, y = check_signal(x, input_column), check_signal(y, output_column)
    except InputError as exc:
        raise exc.within(str(path)) from None
    try:
        timing = None
        if time_name is not None:
            try:
                t = time_seconds(cols[time_name], time_name)
                timing = sampling(t, name=f"time column {time_name!r}")
                notes.extend(n for n in [timing.note()] if n)
            except InputError as exc:
                if rate_hz is None:  # with --fs, an unreadable time column is only said
                    raise
                notes.append(f"{exc.line()} (ignored: --fs is given)")
        if rate_hz is not None:
            rate = float(SAMPLING_RATE_HZ.check("--fs", rate_hz))
            if timing is not None and abs(timing.rate_hz - rate) > 0.01 * rate:
                notes.append(
                    f"--fs {rate:g} Hz is used; the time column {time_name!r} says "
                    f"{timing.rate_hz:g} Hz"
                )
        elif time_name is not None:
            rate = sampling_rate(t, name=f"time column {time_name!r}")
        else:
            raise RecordingError(
                f"{path}: no time column ({', '.join(TIME_COLUMN_CANDIDATES)}) and no --fs; "
                "give the sampling rate with --fs HZ or name the time column with --time"
            )
        config, config_note = run_configuration(path)
        if config_note is not None:
            notes.append(config_note)
        if preset is None:
            preset = _PRESET_OF_EXPERIMENT.get(
                _run_name(path).split(".")[0], IdentifyPreset.TORQUE
            ).value
        chosen = _settings(
            preset,
            config,
            segment_length=segment_length,
            overlap=overlap,
            window=window,
            definition=definition,
            estimator=estimator,
            max_frequency_hz=max_frequency_hz,
            min_coherence=min_coherence,
            reference_band_hz=reference_band_hz,
            confidence=confidence,
        )
        result = identify(x, y, rate, chosen, reference_gain=reference_gain)
    except InputError as exc:  # a RecordingError, or a setting refused by its rule
        raise exc.within(str(path)) from None
    except ValueError as exc:
        raise RecordingError("", NO_VALUE, one_line(str(exc)), source=str(path)) from exc
    return IdentifyReport(
        path,
        input_column,
        output_column,
        rate,
        int(x.size),
        result.frf,
        result.bandwidth,
        IdentifyPreset(preset),
        chosen,
        notes=tuple(notes),
    )


def _settings(
    preset: str,
    config: ExperimentConfig | None,
    *,
    segment_length: int | None,
    overlap: float | None,
    window: str | None,
    definition: str | None,
    estimator: str | None,
    max_frequency_hz: float | None,
    min_coherence: float | None,
    reference_band_hz: tuple[float, float] | None,
    confidence: float | None,
) -> IdentificationSettings:
    """The preset's settings with each given option replacing its field (issue 13: one
    definition of the defaults, the reproduction's)."""
    import dataclasses

    from kneesea.identification import BandwidthDefinition, Estimator, Window

    choose(IdentifyPreset, "--preset", preset)
    if estimator is not None and estimator.lower() not in ("h1", "h2"):
        raise InputError("--estimator", estimator, "must be h1 or h2")
    base = IdentifyPreset(preset).settings(config)
    frf: dict[str, Any] = {
        "segment_length": segment_length,
        "overlap_fraction": overlap,
        "window": None if window is None else Window(window),
    }
    bw: dict[str, Any] = {
        "definition": None if definition is None else BandwidthDefinition(definition),
        "estimator": None if estimator is None else Estimator(estimator.lower()),
        "max_frequency_hz": max_frequency_hz,
        "min_coherence": min_coherence,
        "reference_band_hz": reference_band_hz,
        "confidence": confidence,
    }
    return dataclasses.replace(
        base,
        frf=dataclasses.replace(base.frf, **{k: v for k, v in frf.items() if v is not None}),
        bandwidth=dataclasses.replace(
            base.bandwidth, **{k: v for k, v in bw.items() if v is not None}
        ),
    )


def _print_summary(report: IdentifyReport) -> None:
    from rich.table import Table

    from kneesea.app.terminal import output_console

    d = report.to_dict(include_frf=False)
    rec = report.record
    r = rec.to_dict()
    table = Table(title=f"{report.path.name}: {report.input_column} → {report.output_column}")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    band = r["reference_band_hz"]
    lo, hi = rec.interval
    bw = report.bandwidth
    value = (
        f"{bw.frequency_hz:.3f} Hz"
        if bw.determined
        else f"not {'reached' if not bw.found else 'determined'}"
        + (f" (crossing near {bw.frequency_hz:.3f} Hz)" if bw.found else "")
    )
    rows = [
        ("preset", d["preset"]),
        ("sampling rate", f"{d['rate_hz']:g} Hz"),
        ("samples", f"{d['n_samples']} ({d['duration_s']:.4g} s)"),
        (
            "estimator, window",
            f"{r['estimator']}, {r['window']} {r['segment_length']} samples, "
            f"{100 * r['overlap_fraction']:.0f} % overlap",
        ),
        ("segments averaged", f"{d['n_averages']} ({r['effective_averages']:.1f} independent)"),
        ("resolution", f"{d['resolution_hz']:.4g} Hz"),
        ("reference band", "lowest 5 bins" if band is None else f"{band[0]:g}–{band[1]:g} Hz"),
        ("reference gain", f"{d['reference_gain']:.4g} ({d['reference_gain_db']:.2f} dB)"),
        ("coherence threshold", f"{rec.min_coherence:.2f}"),
        (f"bandwidth ({d['bandwidth_definition']}, {bw.threshold_db:g} dB)", value),
        (
            f"{100 * rec.confidence:.0f} % interval",
            "—"
            if not math.isfinite(lo)
            else f"{lo:.3f} – {'∞' if hi == math.inf else f'{hi:.3f}'} Hz",
        ),
        (
            "coherence at the crossing",
            "—" if not math.isfinite(rec.coherence) else f"{rec.coherence:.2f}",
        ),
    ]
    if bw.reason:
        rows.append(("reason", bw.reason))
    for row in rows:
        table.add_row(*row)
    output_console().print(table)


def _plot(report: IdentifyReport, path: Path, max_frequency_hz: float | None) -> None:
    from kneesea.app.figures import frf_figure, save_png

    fig = frf_figure(
        [(f"{report.input_column} → {report.output_column}", report.frf)],
        title=str(report.path.name),
        bandwidths=[report.bandwidth.value_hz or math.nan],
        max_frequency_hz=max_frequency_hz,
    )
    save_png(fig, path)


def register(app: typer.Typer) -> None:
    """Add ``identify`` to the application."""

    @app.command("identify")
    def identify(
        file: Annotated[
            Path, typer.Argument(help="CSV or Parquet recording, or a kneesea run log directory.")
        ],
        input: Annotated[str, typer.Option("--input", help="Input column (e.g. tau_ref_nm).")],
        output: Annotated[str, typer.Option("--output", help="Output column (e.g. tau_l_nm).")],
        fs: Annotated[
            float | None,
            typer.Option("--fs", help="Sampling rate (Hz).", callback=K.SAMPLING_RATE_HZ.callback),
        ] = None,
        time: Annotated[str | None, typer.Option("--time", help="Time column (s).")] = None,
        segment: Annotated[
            int | None,
            typer.Option(
                "--segment",
                help="Samples per Welch segment (default: the preset's).",
                callback=K.SEGMENT_LENGTH.callback,
            ),
        ] = None,
        overlap: Annotated[
            float | None,
            typer.Option("--overlap", help="Segment overlap, 0-0.95.", callback=K.OVERLAP.callback),
        ] = None,
        window: Annotated[
            str | None, typer.Option("--window", help="hann, hamming, blackman, flattop or boxcar.")
        ] = None,
        definition: Annotated[
            str | None,
            typer.Option(
                "--definition",
                help="Bandwidth: 'drop' (-3 dB) or 'departure' (±3 dB, impedance loops).",
            ),
        ] = None,
        max_frequency: Annotated[
            float | None,
            typer.Option(
                "--max-frequency",
                help="Search the bandwidth below this (Hz).",
                callback=K.FREQUENCY_HZ.callback,
            ),
        ] = None,
        min_coherence: Annotated[
            float | None,
            typer.Option(
                "--min-coherence",
                help="Coherence threshold of a usable bin (0-1).",
                callback=K.COHERENCE.callback,
            ),
        ] = None,
        reference: Annotated[
            float | None,
            typer.Option(
                "--reference",
                help="Reference gain (default: low-frequency |H|).",
                callback=K.GAIN.callback,
            ),
        ] = None,
        preset: Annotated[
            str | None,
            typer.Option(
                "--preset",
                help="Defaults of which reproduce experiment: torque, stiffness or damping "
                "(default: the one of the recording's run name, else torque).",
            ),
        ] = None,
        estimator: Annotated[
            str | None, typer.Option("--estimator", help="h1 or h2 (default: the preset's).")
        ] = None,
        reference_band: Annotated[
            tuple[float, float] | None,
            typer.Option("--reference-band", help="Band of the reference gain: LOW HIGH (Hz)."),
        ] = None,
        confidence: Annotated[
            float | None, typer.Option("--confidence", help="Level of the interval (0.5-1).")
        ] = None,
        as_json: Annotated[bool, typer.Option("--json", help="Print JSON (with the FRF).")] = False,
        plot: Annotated[
            Path | None,
            typer.Option(
                "--plot", help="Write a Bode/coherence PNG.", callback=K.OUTPUT_FILE.callback
            ),
        ] = None,
        frf_csv: Annotated[
            Path | None,
            typer.Option(
                "--frf-csv", help="Write the FRF as CSV.", callback=K.OUTPUT_FILE.callback
            ),
        ] = None,
    ) -> None:
        """Identify H1, H2, coherence and the bandwidth (with its interval) from a recording."""
        from kneesea.model.files import atomic_output, dumps_json

        # a bad recording or option raises an InputError: one line, exit 2 (kneesea.app.errors)
        report = identify_file(
            file,
            input,
            output,
            rate_hz=fs,
            time_column=time,
            segment_length=segment,
            overlap=overlap,
            window=window,
            definition=definition,
            max_frequency_hz=max_frequency,
            min_coherence=min_coherence,
            reference_gain=reference,
            preset=preset,
            estimator=estimator,
            reference_band_hz=reference_band,
            confidence=confidence,
        )
        if as_json:
            typer.echo(dumps_json(report.to_dict(), indent=1))
        else:
            _print_summary(report)
            for note in report.notes:
                typer.echo(f"note: {note}", err=True)
        if plot is not None:
            _plot(report, plot, max_frequency or report.bandwidth.max_frequency_hz)
        if frf_csv is not None:
            import pandas as pd

            with atomic_output(frf_csv, what="FRF CSV") as tmp:
                pd.DataFrame(report.frf.to_columns()).to_csv(tmp, index=False)
