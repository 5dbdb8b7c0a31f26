"""Property-based fuzzing of every reader of user input: bad input ends in one line, exit 2.

The rule (issue 15): bad input ends with ONE line naming the input, the value and what is
allowed, and exit code 2 — never a traceback; input that is accepted gives output that JSON
can hold (no NaN, no infinity). Generated here: broken TOML, wrong types, missing and extra
keys, extreme floats (in and out of each field's range), odd encodings, directories for files,
mutated design files, recordings with time columns of every type, and option values of every
kind for the command-line parsers (invoked in-process with typer's ``CliRunner``).

The examples are derandomised (the same on every run, so the suite cannot flake on another
engineer's branch) and bounded; ``KNEESEA_FUZZ_EXAMPLES=500`` and ``KNEESEA_FUZZ_RANDOM=1``
explore further. Nothing here depends on timing (``deadline=None``).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import tomli_w
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from kneesea.app.cli import build_app
from kneesea.app.identify_cmd import identify_file
from kneesea.model.config import (
    ConfigError,
    KneeseaConfig,
    config_from_toml,
    default_config,
    load_config,
    to_toml_dict,
)
from kneesea.model.design import design_summary
from kneesea.model.files import dumps_json
from kneesea.model.validation import InputError, Range
from kneesea.synthesis.io import (
    DesignFileError,
    controller_to_dict,
    design_file_from_dict,
    design_from_dict,
    design_to_dict,
    load_design,
    read_design_file,
)

FUZZ = settings(
    max_examples=int(os.environ.get("KNEESEA_FUZZ_EXAMPLES", "25")),
    deadline=None,
    derandomize=not os.environ.get("KNEESEA_FUZZ_RANDOM"),
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


def _strict_json(text: str) -> Any:
    """Parse JSON that must not contain NaN or infinity."""

    def refuse(name: str) -> Any:
        raise AssertionError(f"JSON output holds {name}")

    return json.loads(text, parse_constant=refuse)


def _one_line(err: InputError) -> None:
    line = str(err)
    assert line and "\n" not in line and "Traceback" not in line
    assert "np.float64(" not in line and "np.int64(" not in line


# -- values of every kind ------------------------------------------------------------------

EXTREME_FLOATS = st.sampled_from(
    [0.0, -0.0, 5e-324, -5e-324, 1e-300, 1e308, -1e308, math.inf, -math.inf, math.nan, 1e12]
)
ANY_VALUE = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    EXTREME_FLOATS,
    st.integers(min_value=-(2**70), max_value=2**70),
    st.text(max_size=8),
    st.booleans(),
    st.lists(st.floats(allow_nan=False, allow_infinity=False, width=32), max_size=3),
    st.dictionaries(st.text(min_size=1, max_size=4), st.integers(), max_size=2),
)


def _leaves(d: dict[str, Any], prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    out: list[tuple[str, ...]] = []
    for k, v in d.items():
        if isinstance(v, dict):
            out.extend(_leaves(v, (*prefix, k)))
        else:
            out.append((*prefix, k))
    return out


def _rule_of(path: tuple[str, ...]) -> Any:
    obj: Any = default_config()
    for name in path[:-1]:
        obj = getattr(obj, name)
    for f in dataclasses.fields(obj):
        if f.name == path[-1]:
            return f.metadata.get("rule")
    return None


DEFAULT_TOML = to_toml_dict(default_config())
LEAVES = _leaves(DEFAULT_TOML)
RANGED = [p for p in LEAVES if isinstance(_rule_of(p), Range)]


@st.composite
def config_mutations(draw: st.DrawFn) -> dict[str, Any]:
    """The default configuration with 1-3 keys set, removed, added or pushed to a range's edge."""
    data = json.loads(json.dumps(DEFAULT_TOML))
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["set", "delete", "extra", "edge", "edge"]))
        path = draw(st.sampled_from(RANGED if op == "edge" else LEAVES))
        table = data
        for name in path[:-1]:
            table = table.setdefault(name, {}) if isinstance(table, dict) else {}
        if not isinstance(table, dict):
            continue
        if op == "delete":
            table.pop(path[-1], None)
        elif op == "extra":
            table[draw(st.text(min_size=1, max_size=6))] = draw(ANY_VALUE)
        elif op == "edge":  # finite values at and inside the admissible range
            rule = _rule_of(path)
            low, high = rule.low, rule.high
            table[path[-1]] = draw(
                st.one_of(
                    st.sampled_from([low, high, np.nextafter(low, high), np.nextafter(high, low)]),
                    st.floats(low, high, allow_nan=False),
                ).map(float)
            )
        else:
            table[path[-1]] = draw(ANY_VALUE)
    return data


# -- the configuration loader ----------------------------------------------------------------


@FUZZ
@given(data=config_mutations())
def test_mutated_configurations_load_or_fail_in_one_line(data: dict[str, Any]) -> None:
    try:
        text = tomli_w.dumps(data)
    except (TypeError, ValueError):
        assume(False)
    try:
        cfg = config_from_toml(text, source="fuzz.toml")
    except ConfigError as err:
        _one_line(err)
        assert str(err).startswith("fuzz.toml: ")
        return
    assert isinstance(cfg, KneeseaConfig)
    # accepted: the design report is computed and its JSON holds no NaN or infinity
    out = _strict_json(dumps_json(design_summary(cfg).to_json()))
    for key, why in out.get("null_reasons", {}).items():
        assert why, key


@FUZZ
@given(text=st.text(max_size=200))
def test_broken_toml_text_is_refused_in_one_line(text: str) -> None:
    base = tomli_w.dumps(DEFAULT_TOML)
    for candidate in (text, base + "\n" + text, base[: len(text)] + text):
        try:
            config_from_toml(candidate, source="fuzz.toml")
        except ConfigError as err:
            _one_line(err)


@FUZZ
@given(blob=st.binary(max_size=300), encoding=st.sampled_from(["utf-16", "latin-1", "cp1252"]))
def test_odd_bytes_and_encodings_are_refused_in_one_line(
    tmp_path: Path, blob: bytes, encoding: str
) -> None:
    path = tmp_path / "c.toml"
    for data in (blob, tomli_w.dumps(DEFAULT_TOML).replace("#", "# é ü").encode(encoding)):
        path.write_bytes(data)
        try:
            load_config(path)
        except ConfigError as err:
            _one_line(err)
            assert str(path) in str(err)


def test_directories_and_missing_files_for_every_file_reader(tmp_path: Path) -> None:
    from kneesea.runtime.summary import summarize_log
    from kneesea.spring.sweep import SweepStore

    for bad in (tmp_path, tmp_path / "missing.toml"):
        with pytest.raises(ConfigError) as c:
            load_config(bad)
        with pytest.raises(DesignFileError) as d:
            load_design(bad)
        with pytest.raises(InputError) as r:
            identify_file(bad, "x", "y")
        for err in (c.value, d.value, r.value):
            _one_line(err)
    (tmp_path / "results.jsonl").mkdir()
    with pytest.raises(InputError) as s:
        SweepStore(tmp_path).load()
    with pytest.raises(InputError) as g:
        summarize_log(tmp_path / "missing")
    for err in (s.value, g.value):
        _one_line(err)


# -- the design-file loader ------------------------------------------------------------------


@functools.cache
def _design_dict() -> dict[str, Any]:
    from kneesea.synthesis import tune_pi

    return design_to_dict(tune_pi(3))  # a small design (PI), quick to make


def _paths(value: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix] if prefix else []
    if isinstance(value, dict):
        for k, v in value.items():
            out.extend(_paths(v, (*prefix, k)))
    elif isinstance(value, list):
        for i, v in enumerate(value[:3]):
            out.extend(_paths(v, (*prefix, i)))
    return out


JSON_VALUE = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(min_value=-(2**70), max_value=2**70),
        st.floats(allow_nan=True, allow_infinity=True),
        EXTREME_FLOATS,
        st.text(max_size=6),
    ),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3)
    ),
    max_leaves=6,
)


def _mutated(document: dict[str, Any], data: st.DataObject) -> dict[str, Any]:
    """A copy of a JSON document with one or two drawn keys removed or given a drawn value."""
    doc = json.loads(json.dumps(document))
    for _ in range(data.draw(st.integers(1, 2))):
        path = data.draw(st.sampled_from(_paths(doc) or [("name",)]))
        parent: Any = doc
        for k in path[:-1]:
            parent = parent[k]
        if data.draw(st.booleans()) and isinstance(parent, dict):
            parent.pop(path[-1], None)
        else:
            parent[path[-1]] = data.draw(JSON_VALUE)
    return doc


@FUZZ
@given(data=st.data())
def test_mutated_design_files_load_or_fail_in_one_line(data: st.DataObject) -> None:
    doc = _mutated(_design_dict(), data)
    try:
        design = design_from_dict(doc, "fuzz.json")
    except DesignFileError as err:
        _one_line(err)
        assert str(err).startswith("fuzz.json: ")
        return
    from kneesea.synthesis import UnstableDesignError, require_stable_sampled

    try:  # accepted: the runtime's gate either passes it or refuses it in one line
        require_stable_sampled(design)
    except UnstableDesignError as err:
        _one_line(err)


@FUZZ
@given(blob=st.binary(max_size=200))
def test_design_files_of_random_bytes_are_refused(tmp_path: Path, blob: bytes) -> None:
    path = tmp_path / "d.json"
    path.write_bytes(blob)
    with pytest.raises(DesignFileError) as info:
        load_design(path)
    _one_line(info.value)
    with pytest.raises(DesignFileError) as info:
        read_design_file(path)
    _one_line(info.value)


@functools.cache
def _four_input_dict() -> dict[str, Any]:
    """A cascade controller's version-2 file (gains of its rule at spring 3, not re-tuned)."""
    from kneesea.model.params import paper_control_loop
    from kneesea.synthesis.controllers import ControllerKind, TorqueController, cascade_controller
    from kneesea.synthesis.design import plant_parameters
    from kneesea.synthesis.general_loop import analyse_general

    p, lp = plant_parameters(3, None), paper_control_loop()
    gains = {
        "deflection_gain_rad_s_per_rad": 80.0,
        "integral_gain_rad_s": 16.0,
        "velocity_cutoff_hz": 20.0,
    }
    k = cascade_controller(p, lp, **gains)
    tc = TorqueController(
        name="cascade, spring 3, 200 Hz",
        kind=ControllerKind.CASCADE,
        controller=k,
        plant_params=p,
        loop=lp,
        rule="fixed gains (fuzz seed)",
        gains=gains,
        analysis=analyse_general(k, p, lp),
        spring=3,
    )
    return controller_to_dict(tc)


@FUZZ
@given(data=st.data())
def test_mutated_four_input_design_files_load_or_fail_in_one_line(data: st.DataObject) -> None:
    """Version 2 (DOB, cascade): a mutation is refused in one line, or the file loads and the
    runtime's gate either builds its torque loop or refuses it in one line."""
    doc = _mutated(_four_input_dict(), data)
    try:
        tc = design_file_from_dict(doc, "fuzz.json")
    except DesignFileError as err:
        _one_line(err)
        assert str(err).startswith("fuzz.json: ")
        return
    from kneesea.synthesis import build_torque_loop

    try:
        build_torque_loop(tc)
    except InputError as err:  # UnstableDesignError, or a rate it does not run at
        _one_line(err)


# -- the recording reader --------------------------------------------------------------------

TIME_KINDS = [
    "float",
    "jitter",
    "gap",
    "int_ns",
    "int_plain",
    "datetime",
    "datetime_tz",
    "timedelta",
    "iso_text",
    "junk_text",
    "bool",
    "float32_offset",
    "reversed",
    "nan",
]


def _time_column(kind: str, n: int, rate: float, rng: np.random.Generator) -> tuple[str, Any]:
    t = np.arange(n) / rate
    if kind == "float":
        return "time_s", t
    if kind == "jitter":
        return "t", t + rng.uniform(-0.3, 0.3, n) * (0.02 / rate)
    if kind == "gap":
        return "time", np.delete(np.arange(n + 1) / rate, n // 2)
    if kind == "int_ns":
        return "time_ns", np.round(t * 1e9).astype(np.int64)
    if kind == "int_plain":
        return "time", np.arange(n, dtype=np.int64)
    if kind == "datetime":
        return "time", pd.to_datetime(t, unit="s")
    if kind == "datetime_tz":
        return "timestamp", pd.to_datetime(t, unit="s", utc=True)
    if kind == "timedelta":
        return "t", pd.to_timedelta(t, unit="s")
    if kind == "iso_text":
        return "time", pd.to_datetime(t, unit="s").strftime("%Y-%m-%dT%H:%M:%S.%f")
    if kind == "junk_text":
        return "time", np.array(["x"] * n, dtype=object)
    if kind == "bool":
        return "time", (np.arange(n) % 2).astype(bool)
    if kind == "float32_offset":
        return "time_s", (t + 1e5).astype(np.float32)
    if kind == "reversed":
        return "time_s", t[::-1].copy()
    tt = t.copy()
    if n:
        tt[rng.integers(n)] = np.nan
    return "time_s", tt


@FUZZ
@given(
    n=st.integers(0, 300),
    rate=st.sampled_from([1.0, 200.0, 1e4]),
    kind=st.sampled_from(TIME_KINDS),
    data_kind=st.sampled_from(["ok", "nan", "inf", "huge", "zero", "text"]),
    fmt=st.sampled_from(["csv", "parquet"]),
    seed=st.integers(0, 2**16),
)
def test_recordings_are_identified_or_refused_in_one_line(
    tmp_path: Path, n: int, rate: float, kind: str, data_kind: str, fmt: str, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    name, time = _time_column(kind, n, rate, rng)
    x = rng.standard_normal(n)
    y = 0.5 * (x + np.roll(x, 1))
    if data_kind == "nan" and n:
        y[rng.integers(n)] = np.nan
    elif data_kind == "inf" and n:
        x[rng.integers(n)] = np.inf
    elif data_kind == "huge":
        x = x * 1e300
    elif data_kind == "zero":
        x = np.zeros(n)
    frame = pd.DataFrame({name: time, "x": x, "y": y})
    if data_kind == "text":
        frame["x"] = frame["x"].astype(str).str.replace("0", "o")
    path = tmp_path / f"r.{fmt}"
    if fmt == "csv":
        frame.to_csv(path, index=False)
    else:
        frame.to_parquet(path)
    try:
        report = identify_file(path, "x", "y")
    except InputError as err:
        _one_line(err)
        assert str(err).startswith(f"{path}: ")
        return
    assert math.isfinite(report.rate_hz) and report.rate_hz > 0
    _strict_json(dumps_json(report.to_dict()))


@FUZZ
@given(blob=st.binary(max_size=300), suffix=st.sampled_from([".csv", ".parquet"]))
def test_recordings_of_random_bytes_are_refused(tmp_path: Path, blob: bytes, suffix: str) -> None:
    path = tmp_path / f"r{suffix}"
    path.write_bytes(blob)
    try:
        identify_file(path, "x", "y", rate_hz=100.0)
    except InputError as err:
        _one_line(err)
        return
    raise AssertionError("random bytes were read as a recording with columns x and y")


# -- the command-line option parsers ---------------------------------------------------------

OPTION_TEXT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    EXTREME_FLOATS.map(repr),
    st.integers(min_value=-(10**30), max_value=10**30).map(str),
    st.sampled_from(["", " ", "nan", "-inf", "1e400", "0x10", "1_000", "１２", "1.5.2", "--", "@"]),
    st.text(max_size=10),
)

# (command, option, options that make it fail *after* the fuzzed one, never run)
CLI_OPTIONS = (
    [
        (["run"], opt, ["--duration", "-1"])
        for opt in [
            "--torque",
            "--stiffness",
            "--damping",
            "--stance-stiffness",
            "--torque-amplitude",
            "--torque-frequency",
            "--spring",
            "--rate",
            "--cycle",
            "--human-stiffness",
            "--max-stall",
            "--mode",
            "--variant",
            "--cycle-mode",
            "--inject",
            "--log",
            "--design",
        ]
    ]
    + [(["synth"], opt, ["--rate", "7"]) for opt in ["--spring", "--design", "--variant", "--out"]]
    + [
        (["identify", "missing.csv", "--input", "x", "--output", "y"], opt, ["--overlap", "2"])
        for opt in [
            "--fs",
            "--segment",
            "--overlap",
            "--max-frequency",
            "--min-coherence",
            "--reference",
            "--window",
        ]
    ]
    + [
        (["spring", "select"], opt, ["--tolerance", "0"])
        for opt in ["--stiffness", "--min-safety-factor"]
    ]
    + [(["spring", "analyse"], opt, ["--elements", "0"]) for opt in ["--E", "--R4", "--shape"]]
    + [
        (["reproduce", "--quick"], opt, ["--workers", "0"])
        for opt in ["--set", "--format", "--out"]
    ]
    + [(["design"], "--config", ["--plots", "README.md"])]
    + [
        (["sensitivity"], opt, ["--levels", "5"])
        for opt in ["--samples", "--levels", "--seed", "--workers", "--scheduler", "--out"]
    ]
    + [
        (["sensitivity", "--sobol", "4"], opt, ["--sobol-n", "torque_bandwidth=3"])
        for opt in ["--sobol", "--sobol-n", "--variant", "--experiments"]
    ]
    + [(["run", "--console"], opt, ["--duration", "-1"]) for opt in ["--host", "--port"]]
    + [
        (["log", "export", "missing-log", "--format", "csv"], "--out", ["--format", "xlsx"]),
        (["log", "export", "README.md"], "--format", ["--out", "x.csv"]),
        (["log", "view", "README.md"], "--out", []),
    ]
)


@FUZZ
@given(case=st.sampled_from(CLI_OPTIONS), value=OPTION_TEXT)
def test_command_line_options_are_refused_in_one_line_before_anything_runs(
    tmp_path: Path, case: tuple[list[str], str, list[str]], value: str
) -> None:
    command, option, trailing_bad = case
    cwd = os.getcwd()
    os.chdir(tmp_path)  # any file or directory the value names is created here, if at all
    try:
        (tmp_path / "README.md").write_text("a file, not a directory")
        result = CliRunner().invoke(build_app(), [*command, option, value, *trailing_bad])
    finally:
        os.chdir(cwd)
    assert result.exit_code == 2, (result.output, result.exception)
    assert result.stdout == ""
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert "Traceback" not in result.stderr and "np.float64(" not in result.stderr
    assert not isinstance(result.exception, Exception) or isinstance(result.exception, SystemExit)


@pytest.mark.parametrize(
    ("args", "where"),
    [
        (["run", "--torque", "nan"], "--torque = nan"),
        (["run", "--stiffness", "nan"], "--stiffness = nan"),
        (["run", "--duration", "1.5", "--inject", "estop@99"], "--inject = 'estop@99'"),
        (["synth", "--rate", "abc"], "--rate = 'abc' is not allowed: must be a number"),
        (["identify", "README.md"], "--input: missing option"),
        (["frobnicate"], "No such command 'frobnicate'"),
        (["design", "--confg", "x"], "--confg: no such option (did you mean --config"),
    ],
)
def test_the_issue_examples_end_in_one_line(args: list[str], where: str) -> None:
    result = CliRunner().invoke(build_app(), args)
    assert result.exit_code == 2 and result.stdout == ""
    assert result.stderr.startswith(f"error: {where}") and result.stderr.count("\n") == 1


def test_parsed_toml_floats_out_of_range_name_the_range() -> None:
    text = tomli_w.dumps(DEFAULT_TOML).replace("peak_current_a = 10.0", "peak_current_a = 1e12")
    with pytest.raises(ConfigError) as info:
        config_from_toml(text, source="my.toml")
    assert str(info.value) == (
        "my.toml: sea.drive.peak_current_a = 1000000000000.0 is not allowed: peak output current "
        "(A) must be a number in (0, 100] (10 × the EPOS 24/5's 10 A peak)"
    )
    assert tomllib.loads(text)["sea"]["drive"]["peak_current_a"] == 1e12
