"""The identification of the shipped experiments on the simulator (issue 13).

* The bandwidth is stable across Welch segment lengths: each one lies within the others'
  95 % intervals, for the torque chirp (Fig. 14), a stiffness run (Table 5) and a damping
  run (Fig. 16).
* ``kneesea identify`` on the raw data a reproduction writes, with its default options, gives
  the record of ``results.json`` — from ``out/data`` Parquet and from a telemetry log.

One chirp experiment (five chirps, ~1 s) and one operator run are shared by the module.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from kneesea.app.cli import build_app
from kneesea.control.impedance import ImpedanceLaw
from kneesea.experiments.common import (
    impedance_identification,
    measured_output_angle,
    torque_identification,
)
from kneesea.experiments.config import ExperimentConfig, apply_overrides
from kneesea.experiments.designs import make_design
from kneesea.experiments.impedance_control import operator_run
from kneesea.experiments.outcome import TaskOutcome
from kneesea.experiments.records import load_records, write_records
from kneesea.experiments.registry import LoopVariant
from kneesea.experiments.runner import records_from_outcomes
from kneesea.experiments.torque_bandwidth import run_torque_bandwidth
from kneesea.identification import BandwidthResult, IdentificationSettings, identify
from kneesea.sim.scenario import SimulationResult

RID = "torque_bandwidth.spring1.as_built"


@pytest.fixture(scope="module")
def config() -> ExperimentConfig:
    # identification checks on the kernel's records (the runtime engine: test_engine.py)
    return apply_overrides(ExperimentConfig(), {"engine": "kernel"})


@pytest.fixture(scope="module")
def torque(config: ExperimentConfig) -> TaskOutcome:
    """Fig. 14's experiment for spring 1, as built — the one whose 2048-sample FRF has a
    single bin past −3 dB at 5.5 Hz, which the old first-bin rule took for the bandwidth."""
    design = make_design(config, 1, LoopVariant.AS_BUILT)
    return run_torque_bandwidth(config, 1, LoopVariant.AS_BUILT, design)


@pytest.fixture(scope="module")
def stiffness(config: ExperimentConfig) -> SimulationResult:
    """Table 5's k_v = 30 N m/rad run, spring 3, as built (160 s operator record)."""
    design = make_design(config, 3, LoopVariant.AS_BUILT)
    law = ImpedanceLaw(stiffness_nm_per_rad=30.0, damping_nm_s_per_rad=0.0)
    return operator_run(config, 3, design, law, 1).result


def _with_segment(settings: IdentificationSettings, segment: int) -> IdentificationSettings:
    return dataclasses.replace(
        settings, frf=dataclasses.replace(settings.frf, segment_length=segment)
    )


def _assert_mutually_within(results: dict[int, BandwidthResult], default: int) -> None:
    ref = results[default]
    assert ref.determined, ref.reason
    for segment, bw in results.items():
        assert bw.determined, (segment, bw.reason)
        lo, hi = ref.interval_hz
        assert lo <= bw.frequency_hz <= hi, (segment, bw.frequency_hz, ref.interval_hz)
        lo, hi = bw.interval_hz
        assert lo <= ref.frequency_hz <= hi, (segment, ref.frequency_hz, bw.interval_hz)


def test_torque_bandwidth_is_stable_across_segment_lengths(
    config: ExperimentConfig, torque: TaskOutcome
) -> None:
    """512–2048 samples (2.6–10 s, 61–14 averages). Longer segments span more than one 10 s
    sweep: up- and down-sweep mix, distortion products of one land on the excited bins of the
    other, and 6 averages leave the coherence biased — not a setting for this chirp."""
    run = torque.runs[0]
    x, y = run.columns["torque_reference_nm"], run.columns["torque_measured_nm"]
    default = torque_identification(config)
    assert default.frf.segment_length == 1024
    results = {
        seg: identify(x, y, run.rate_hz, _with_segment(default, seg)).bandwidth
        for seg in (512, 1024, 2048)
    }
    _assert_mutually_within(results, 1024)
    assert results[1024].frequency_hz == torque.values[RID]
    assert torque.estimates[RID] == results[1024].record((RID,))
    # the interval is a real one: narrower than ±10 %, and wider with fewer averages
    width = {s: b.interval_hz[1] - b.interval_hz[0] for s, b in results.items()}
    assert width[1024] < 0.2 * results[1024].frequency_hz
    assert width[512] < width[2048]


def test_stiffness_bandwidth_is_stable_across_segment_lengths(
    config: ExperimentConfig, stiffness: SimulationResult
) -> None:
    theta = measured_output_angle(stiffness, config.sea.output_encoder.counts_per_rev)
    tau = stiffness.column("torque_measured_nm")
    default = impedance_identification(config, damping=False)
    assert default.frf.segment_length == 4096
    results = {
        seg: identify(theta, tau, stiffness.rate_hz, _with_segment(default, seg)).bandwidth
        for seg in (2048, 4096, 8192)
    }
    _assert_mutually_within(results, 4096)


def test_damping_bandwidth_is_stable_across_segment_lengths(config: ExperimentConfig) -> None:
    """Fig. 16's b_v = 10 N m s/rad run, spring 3, as built: T_b = τ_l/θ̇_l per derivative of
    the measured angle, over 2048–8192 samples."""
    design = make_design(config, 3, LoopVariant.AS_BUILT)
    law = ImpedanceLaw(stiffness_nm_per_rad=0.0, damping_nm_s_per_rad=10.0)
    run = operator_run(config, 3, design, law, 1).result
    theta = measured_output_angle(run, config.sea.output_encoder.counts_per_rev)
    tau = run.column("torque_measured_nm")
    default = impedance_identification(config, damping=True)
    assert default.input_derivative and default.frf.segment_length == 4096
    results = {
        seg: identify(theta, tau, run.rate_hz, _with_segment(default, seg)).bandwidth
        for seg in (2048, 4096, 8192)
    }
    _assert_mutually_within(results, 4096)


def _identify_json(*args: str) -> dict[str, Any]:
    r = CliRunner().invoke(build_app(), ["identify", *args, "--json"])
    assert r.exit_code == 0, r.output
    out: dict[str, Any] = json.loads(r.stdout)
    return out


def _without_sources(d: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in d.items() if k != "sources"}


def _assert_same_record(got: dict[str, Any], want: dict[str, Any], rel: float) -> None:
    """The same settings exactly, the same numbers to ``rel``."""
    got, want = _without_sources(got), _without_sources(want)
    assert got.keys() == want.keys()
    for key, w in want.items():
        g = got[key]
        if isinstance(w, float) or (isinstance(w, list) and w and isinstance(w[0], float)):
            assert g == pytest.approx(w, rel=rel), key
        else:
            assert g == w, key


def test_identify_with_default_options_agrees_with_results_json(
    torque: TaskOutcome, tmp_path: Path
) -> None:
    """The check of issue 13: reproduce's raw data (``out/data/*.parquet``) through
    ``kneesea identify`` with default options gives the number of ``results.json``, inside
    its interval, with the same settings."""
    data = tmp_path / "data"
    data.mkdir()
    path = torque.runs[0].write(data)  # exactly as ``kneesea reproduce`` writes it
    write_records(records_from_outcomes([torque]), tmp_path / "results.json")
    rec = {r.id: r for r in load_records(tmp_path / "results.json")}[RID]
    assert rec.identification is not None and rec.kneesea is not None
    assert rec.identification.sources == (path.stem,)
    got = _identify_json(
        str(path), "--input", "torque_reference_nm", "--output", "torque_measured_nm"
    )
    lo, hi = rec.identification.interval
    assert lo <= got["bandwidth_hz"] <= hi
    assert got["interval_hz"][0] <= rec.kneesea <= got["interval_hz"][1]
    # reproduce stores its raw data compact (float32, torques rounded to 11 mantissa bits:
    # docs/experiments.md), so the file's estimate differs from the in-memory one by that
    # rounding (about 1e-5 relative here); the settings are the same exactly.
    _assert_same_record(got["record"], rec.identification.to_dict(), rel=1e-4)
    # ... and the human-readable record names the settings, value, interval and coherence.
    r = CliRunner().invoke(
        build_app(),
        ["identify", str(path), "--input", "torque_reference_nm", "--output", "torque_measured_nm"],
    )
    assert r.exit_code == 0
    for text in ("H1, hann 1024 samples, 50 % overlap", "95 % interval", "coherence at the"):
        assert text in r.stdout, text


def test_identify_reads_a_telemetry_log_directory(torque: TaskOutcome, tmp_path: Path) -> None:
    """The run-log format of ``kneesea run`` (Parquet parts): the same record."""
    import pyarrow.parquet as pq

    from kneesea.runtime.telemetry import TelemetryWriter

    run = torque.runs[0]
    log = tmp_path / "log"
    w = TelemetryWriter(log, config={"rate_hz": run.rate_hz}, flush_interval_s=20.0)
    w.open()
    for k, (t, ref, meas) in enumerate(
        zip(
            run.columns["time_s"],
            run.columns["torque_reference_nm"],
            run.columns["torque_measured_nm"],
            strict=True,
        )
    ):
        w.append({"t_s": t, "cycle": k, "torque_setpoint_nm": ref, "torque_measured_nm": meas})
    w.close()
    # close() compacts the run into one part; a run killed before its close leaves many. Split
    # the part in two, as such a crash would, so the reader's merging of parts is exercised.
    (part,) = log.glob("part-*.parquet")
    table = pq.read_table(part)
    half = table.num_rows // 2
    part.unlink()
    pq.write_table(table.slice(0, half), log / "part-000000.parquet")
    pq.write_table(table.slice(half), log / "part-000001.parquet")
    got = _identify_json(
        str(log), "--input", "torque_setpoint_nm", "--output", "torque_measured_nm"
    )
    want = torque.estimates[RID].to_dict()
    assert _without_sources(got["record"]) == _without_sources(want)
    r = CliRunner().invoke(
        build_app(), ["identify", str(tmp_path), "--input", "a", "--output", "b"]
    )
    assert r.exit_code == 2 and "without telemetry parts" in r.stderr


def test_identify_takes_its_defaults_from_the_run_that_wrote_the_data(
    config: ExperimentConfig, torque: TaskOutcome, tmp_path: Path
) -> None:
    """Raw data inside a reproduction's output (``OUT/data``) is identified with that run's
    ``OUT/config.json`` — here 512-sample segments, as a ``--set torque_frf.segment_length``
    run would have them — and the preset comes from the run's name; the same file elsewhere
    gets the default configuration's 1024."""
    from kneesea.app.reproduce_cmd import write_run_configuration

    run = torque.runs[0]
    short = apply_overrides(config, {"torque_frf.segment_length": 512})
    out = tmp_path / "out"
    (out / "data").mkdir(parents=True)
    write_run_configuration(out, short)
    path = run.write(out / "data")
    x, y = run.columns["torque_reference_nm"], run.columns["torque_measured_nm"]
    want = identify(x, y, run.rate_hz, torque_identification(short)).bandwidth.record((RID,))
    assert want.frf.segment_length == 512
    args = ["--input", "torque_reference_nm", "--output", "torque_measured_nm"]
    got = _identify_json(str(path), *args)
    _assert_same_record(got["record"], want.to_dict(), rel=1e-4)
    assert got["preset"] == "torque"
    assert f"settings of the reproduce run of {(out / 'config.json').resolve()}" in got["notes"]
    elsewhere = tmp_path / path.name
    elsewhere.write_bytes(path.read_bytes())
    assert _identify_json(str(elsewhere), *args)["record"]["segment_length"] == 1024
    # a reproduction's config.json whose parameters are refused: one line, exit 2
    bad = {"quick": False, "parameters": {"torque_frf.segment_length": "long"}}
    (out / "config.json").write_text(json.dumps(bad))
    r = CliRunner().invoke(build_app(), ["identify", str(path), *args])
    assert r.exit_code == 2 and r.stderr.count("\n") == 1, r.output
    assert "config.json: not the configuration of a kneesea reproduce run" in r.stderr
    # another tool's config.json beside a data/ directory: the defaults, and said
    (out / "config.json").write_text('{"theme": "dark"}')
    got = _identify_json(str(path), *args)
    assert got["record"]["segment_length"] == 1024
    assert any("is not a kneesea reproduce configuration" in n for n in got["notes"])


def test_identify_leaves_out_a_logs_calibration_and_stop_sequence(
    torque: TaskOutcome, tmp_path: Path
) -> None:
    """A log as ``kneesea run`` and the runtime engine of reproduce write it: calibration
    rows before the session, the stop sequence's idle rows after it (their times repeat,
    which a time column must not). The session alone is identified, the preset taken from
    the run's name in ``_run.json``, and the record is the one of ``results.json``."""
    from kneesea.runtime.telemetry import TelemetryWriter

    run = torque.runs[0]
    log = tmp_path / RID
    w = TelemetryWriter(log, config={"run": RID, "rate_hz": run.rate_hz}, flush_interval_s=20.0)
    w.open()
    ref, meas = run.columns["torque_reference_nm"], run.columns["torque_measured_nm"]
    n, dt = len(ref), 1.0 / run.rate_hz
    for k in range(50):
        w.append({"t_s": k * dt, "cycle": k, "mode": "calibration", "torque_measured_nm": 0.1})
    for k in range(n):
        w.append(
            {
                "t_s": (50 + k) * dt,
                "cycle": 50 + k,
                "mode": "torque",
                "torque_setpoint_nm": ref[k],
                "torque_measured_nm": meas[k],
                "knee_angle_rad": 0.0,
            }
        )
    end = (50 + n) * dt
    for k, t in enumerate((end, end + dt, end + dt)):
        w.append({"t_s": t, "cycle": 50 + n + k, "mode": "idle", "torque_setpoint_nm": 0.0})
    w.close()
    got = _identify_json(
        str(log), "--input", "torque_setpoint_nm", "--output", "torque_measured_nm"
    )
    assert _without_sources(got["record"]) == _without_sources(torque.estimates[RID].to_dict())
    assert got["n_samples"] == n
    assert any("'torque' session, rows 50-" in note for note in got["notes"]), got["notes"]
    # a stiffness run's name in _run.json gives the stiffness preset (±3 dB departure)
    import json as _json

    info = _json.loads((log / "_run.json").read_text())
    info["config"]["run"] = "stiffness_control.spring3.kv30.as_built"
    (log / "_run.json").write_text(_json.dumps(info))
    got = _identify_json(
        str(log), "--input", "torque_setpoint_nm", "--output", "torque_measured_nm"
    )
    assert got["preset"] == "stiffness" and got["record"]["definition"] == "departure"
    assert got["record"]["segment_length"] == 4096


def test_the_counterfactual_bandwidths_say_their_intervals(torque: TaskOutcome) -> None:
    """The explanation's "same chirp with" bandwidths are FRF numbers too: each is printed
    with its 95 % interval, identified like the number itself."""
    bw = torque.frfs["no_current_limit"].bandwidth
    assert bw is not None and bw.determined
    lo, hi = bw.interval_hz
    assert lo < bw.frequency_hz < hi
    text = f"no current limit {bw.frequency_hz:.1f} Hz [{lo:.1f}, {hi:.1f}]"
    assert text in torque.explanations[RID]
    assert bw.frf_settings == torque.estimates[RID].frf
