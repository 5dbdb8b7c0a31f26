"""``kneesea reproduce --quick`` end to end: every registry id, the report, the raw data."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from kneesea.app.cli import build_app
from kneesea.app.reproduce_cmd import parse_set
from kneesea.experiments.registry import RESULTS

# The ids that ``reproduce --quick --engine kernel`` (the run below) legitimately leaves without
# a number, with the reason the report gives (any one of the listed phrases). The quick records
# are short, so:
_INCOHERENT = (  # the 3 dB crossing lies in bins of low coherence
    "whose coherence is below",
    "where the median coherence of the nearest bins is",
)
_BAND_EDGE = (  # k_v = 60 departs near or above the operator's 8 Hz band edge
    "up to the operator's 8 Hz band edge",
    "within the 95 % random error of |H| up to the last usable bin",
)
NOT_DETERMINED_QUICK: dict[str, tuple[str, ...]] = {
    # The as-designed loop (the sampled H-infinity design, rad/s converted to rpm) drives the
    # current into its limit around the crossing: the response there is not linear.
    **{f"torque_bandwidth.spring{n}.as_designed": _INCOHERENT for n in (1, 2, 3)},
    **{
        f"damping_bandwidth.spring{n}.bv{bv}.as_designed": _INCOHERENT
        for n in (1, 2, 3)
        for bv in (10, 15)
    },
    **{
        f"stiffness_bandwidth.spring{n}.kv60.{v}": _BAND_EDGE
        for n in (1, 2, 3)
        for v in ("as_designed", "as_built")
    },
    # b_v = 15 as built, spring 2: the current limit is reached in 22 % of the samples and two
    # bins at the crossing fall below the coherence limit.
    "damping_bandwidth.spring2.bv15.as_built": _INCOHERENT,
}


SETTINGS = (
    *("kind", "estimator", "window", "segment_length", "overlap_fraction", "detrend"),
    *("rate_hz", "reference_band_hz", "definition", "max_frequency_hz", "min_coherence"),
)
"""The identification settings of a record (what must be equal, not merely close)."""
QUICK_ARGV = ("reproduce", "--quick", "--workers", "2", "--out")
TORQUE_COLUMNS = ("--input", "torque_setpoint_nm", "--output", "torque_measured_nm")


def test_the_not_determined_list_names_registry_ids() -> None:
    assert set(NOT_DETERMINED_QUICK) <= {s.id for s in RESULTS}
    assert len(NOT_DETERMINED_QUICK) == 16


@pytest.mark.slow
def test_reproduce_quick_writes_every_id_the_report_and_the_data(tmp_path: Path) -> None:
    out = tmp_path / "out"
    r = CliRunner().invoke(
        build_app(),
        [*QUICK_ARGV, str(out), "--no-table", "--engine", "kernel"],
    )
    assert r.exit_code == 0, r.output
    records = json.loads((out / "results.json").read_text(encoding="utf-8"))
    by_id = {d["id"]: d for d in records}
    assert set(by_id) == {s.id for s in RESULTS}
    for d in records:
        assert set(d) >= {"id", "quantity", "unit", "paper", "kneesea", "explanation"}
        assert set(d) >= {"interval", "identification"}
        v = d["kneesea"]
        assert (v is None and d["explanation"].strip()) or math.isfinite(v), d
    # Every id has its number, except the listed ones, each for its stated reason; a value
    # that is not determined still has its identification record.
    missing = {d["id"] for d in records if d["kneesea"] is None}
    assert missing == set(NOT_DETERMINED_QUICK)
    for rid, reasons in NOT_DETERMINED_QUICK.items():
        text = by_id[rid]["explanation"]
        assert any(reason in text for reason in reasons), (rid, text)
        assert by_id[rid]["identification"], rid
    assert not any("The experiment failed" in d["explanation"] for d in records)
    html = (out / "index.html").read_text(encoding="utf-8")
    assert html.count('src="data:image/png;base64,') >= 15
    for fig in (
        "fig7",
        "fig13",
        "fig14_as_built",
        "fig16_as_designed",
        "fig17b_as_built",
        "fig18_as_built",
        "fig19_as_designed",
        "fig20_as_built",
        "fig21_as_designed",
    ):
        assert f'id="{fig}"' in html, fig
    assert "torque_bandwidth.spring3" in html and "paper" in html
    assert "The spring&#x27;s unpublished geometry" in html or "The spring's unpublished" in html
    files = sorted((out / "data").glob("*.parquet"))
    assert len(files) >= 40
    table = pq.read_table(files[0])
    assert {"time_s", "torque_measured_nm", "output_angle_rad"} <= set(table.column_names)
    # Issue 13's check: `kneesea identify` with default options on the raw data agrees with
    # results.json within the interval, with the same settings (every torque bandwidth).
    checked = 0
    for rid, d in by_id.items():
        if not rid.startswith("torque_bandwidth.") or d["identification"] is None:
            continue
        ident = d["identification"]
        (source,) = ident["sources"]
        r = CliRunner().invoke(
            build_app(),
            [
                "identify",
                str(out / "data" / f"{source}.parquet"),
                "--input",
                "torque_reference_nm",
                "--output",
                "torque_measured_nm",
                "--json",
            ],
        )
        assert r.exit_code == 0, r.output
        got = json.loads(r.stdout)["record"]
        # the same settings; the raw data are stored compact (docs/experiments.md), so the
        # value agrees within the reported interval, not to the last bit
        assert {k: got[k] for k in SETTINGS} == {k: ident[k] for k in SETTINGS}
        assert got["status"] == ident["status"]
        if d["kneesea"] is not None:
            lo, hi = ident["interval"]
            assert lo <= got["value"] <= (math.inf if hi == "inf" else hi)
            assert got["value"] == pytest.approx(d["kneesea"], rel=1e-3)
        checked += 1
    assert checked == 6
    config = json.loads((out / "config.json").read_text())
    assert config["quick"] is True and config["parameters"]["sea.drive.peak_current_a"] == 10.0
    assert sorted(p.name for p in (out / "designs").glob("*.json"))[:2] == [
        "paper_spring1.json",
        "paper_spring2.json",
    ]


@pytest.mark.slow
def test_a_runtime_reproduction_is_read_like_a_session(tmp_path: Path) -> None:
    """``--engine runtime --only``: the selected experiment runs through the runtime, its raw
    data is a ``kneesea run`` telemetry log that ``kneesea log summary`` reads, and
    ``kneesea identify`` with default options on it agrees with results.json within the
    reported interval (issue 10, item 6)."""
    out = tmp_path / "out"
    app = build_app()
    argv = ["reproduce", "--out", str(out), "--quick", "--workers", "2", "--no-table"]
    r = CliRunner().invoke(app, [*argv, "--only", "torque_bandwidth.spring3.as_built"])
    assert r.exit_code == 0, r.output
    by_id = {d["id"]: d for d in json.loads((out / "results.json").read_text("utf-8"))}
    ran = {i for i in by_id if by_id[i]["explanation"] != "Not run."}
    assert ran == {"torque_bandwidth.spring3.as_built"}  # --only selects by id prefix
    assert all(by_id[i]["explanation"] == "Not run." for i in set(by_id) - ran)
    config = json.loads((out / "config.json").read_text())
    assert config["parameters"]["engine"] == "runtime"
    # the spring-geometry section (four FEM solves) belongs to the spring experiments, not run
    assert "unpublished geometry" not in (out / "index.html").read_text(encoding="utf-8")
    for rid in sorted(ran):
        d = by_id[rid]
        assert d["kneesea"] is not None or d["explanation"].strip()
        log = out / "data" / rid
        assert (log / "_run.json").is_file() and (log / "part-000000.parquet").is_file()
        summary = CliRunner().invoke(app, ["log", "summary", str(log)])
        assert summary.exit_code == 0, summary.output
        assert "16000" in summary.output or "80.0" in summary.output
        ident = d["identification"]
        r = CliRunner().invoke(
            app,
            ["identify", str(log), *TORQUE_COLUMNS, "--json"],
        )
        assert r.exit_code == 0, r.output
        got = json.loads(r.stdout)["record"]
        assert {k: got[k] for k in SETTINGS} == {k: ident[k] for k in SETTINGS}
        if d["kneesea"] is not None:  # float32 storage: within the interval, not bit-equal
            lo, hi = ident["interval"]
            assert lo <= got["value"] <= (math.inf if hi == "inf" else hi)
            assert got["value"] == pytest.approx(d["kneesea"], rel=1e-3)


def test_bad_override_and_format_are_refused(tmp_path: Path) -> None:
    app = build_app()
    r = CliRunner().invoke(app, ["reproduce", "--out", str(tmp_path), "--set", "sea.nope=1"])
    assert r.exit_code == 2 and "has no field 'nope'" in r.stderr
    r = CliRunner().invoke(app, ["reproduce", "--out", str(tmp_path), "--format", "xlsx"])
    assert r.exit_code == 2 and r.stderr == (
        "error: --format = 'xlsx' is not allowed: must be parquet or csv\n"
    )
    latin = tmp_path / "latin.toml"
    latin.write_bytes("[gait]\ncycles = 3 # caf\xe9\n".encode("latin-1"))
    r = CliRunner().invoke(app, ["reproduce", "--out", str(tmp_path), "--config", str(latin)])
    assert r.exit_code == 2 and "latin.toml: is not UTF-8 text (byte 0xe9" in r.stderr
    for setting, line in [
        ("sea.drive.peak_current_a=1e12", "sea.drive.peak_current_a = 1000000000000.0 is not"),
        ("sea=1", "sea = 1 is not allowed: is a table of motor, gear"),
        ("nokey", "--set = 'nokey' is not allowed: expected PATH=VALUE"),
    ]:
        r = CliRunner().invoke(app, ["reproduce", "--out", str(tmp_path), "--set", setting])
        assert r.exit_code == 2 and r.stderr.startswith(f"error: {line}"), r.stderr
        assert r.stderr.count("\n") == 1
    for argv, line in [
        (["--only", "torque_bandwidth", "--only", "fig14"], "--only = 'fig14' is not allowed"),
        (["--engine", "numba"], "--engine = 'numba' is not allowed: must be runtime or kernel"),
    ]:
        r = CliRunner().invoke(app, ["reproduce", "--out", str(tmp_path), *argv])
        assert r.exit_code == 2 and r.stderr.startswith(f"error: {line}"), r.stderr
        assert r.stderr.count("\n") == 1
    assert not any(tmp_path.glob("*.json"))  # refused before anything was written
    assert parse_set(["a.b=1.5", "c=as-built", "d=true", "e=3"]) == {
        "a.b": 1.5,
        "c": "as-built",
        "d": True,
        "e": 3,
    }
