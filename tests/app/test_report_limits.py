"""What limits each number: measures computed from the run, and their place in the report."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kneesea.app.report import format_value, render_report
from kneesea.app.report_limits import Limit, LimitKind, limiting_factors
from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.outcome import RunRecord, TaskOutcome
from kneesea.experiments.records import ResultRecord
from kneesea.experiments.registry import ExperimentId, LoopVariant, Task, result_spec
from kneesea.identification import EstimateKind, EstimateRecord, FRFSettings


def _estimate(value: float, coherence: float) -> EstimateRecord:
    return EstimateRecord(
        kind=EstimateKind.BANDWIDTH,
        value=value,
        interval=(value - 0.3, value + 0.3),
        frf=FRFSettings(segment_length=1024),
        rate_hz=200.0,
        n_averages=30,
        effective_averages=28.0,
        coherence=coherence,
        min_coherence=0.5,
    )


def test_limits_are_computed_from_the_run_and_the_identification() -> None:
    config = ExperimentConfig.quick()
    task = Task(ExperimentId.TORQUE_BANDWIDTH, 3, LoopVariant.AS_BUILT)
    rid = "torque_bandwidth.spring3.as_built"
    limited = np.zeros(1000)
    limited[:250] = 1.0  # a quarter of the record at the current limit
    run = RunRecord(
        rid, {"time_s": np.arange(1000) / 200.0, "current_limited_fraction": limited}, 200.0
    )
    outcome = TaskOutcome(task, {rid: 6.6}, runs=(run,))
    rec = ResultRecord.from_spec(result_spec(rid), 6.6, "", _estimate(6.6, 0.62))
    model_rec = ResultRecord.from_spec(result_spec("hinf_gamma.spring1"), 0.105, "")
    got = limiting_factors([outcome], [rec, model_rec], config)
    by_kind = {f.kind: f for f in got[rid]}
    assert by_kind[LimitKind.CURRENT].value == pytest.approx(0.25)
    assert by_kind[LimitKind.CURRENT].binding
    assert by_kind[LimitKind.COHERENCE].value == 0.62 and by_kind[LimitKind.COHERENCE].binding
    assert by_kind[LimitKind.RESOLUTION].value == pytest.approx(200.0 / 1024 / 6.6)
    assert by_kind[LimitKind.SAMPLING].value == pytest.approx(6.6 / 100.0)
    assert by_kind[LimitKind.EXCITATION].value == pytest.approx(6.6 / 20.0)  # the chirp's top
    assert not by_kind[LimitKind.EXCITATION].binding
    assert [f.kind for f in got["hinf_gamma.spring1"]] == [LimitKind.MODEL]
    html = render_report([rec, model_rec], [], [], limits=got)
    assert "<b " in html and "current 25 %</b>" in html and "coherence 0.62</b>" in html
    assert "computed (no measurement)" in html


def test_limit_thresholds() -> None:
    assert Limit(LimitKind.SAMPLING, 0.2).binding and not Limit(LimitKind.SAMPLING, 0.05).binding
    assert not Limit(LimitKind.MODEL, math.nan).binding


def test_numbers_print_to_the_papers_precision() -> None:
    assert format_value(6.6084, 9.6) == "6.6"
    assert format_value(0.00521, 0.0044) == "0.0052"
    assert format_value(0.1052, 0.137) == "0.105"
    assert format_value(103.4, 82.0) == "103"


def test_a_value_never_prints_outside_its_printed_interval() -> None:
    """The interval may print finer than the paper (its ends would print alike); the value is
    then printed as finely — 2.686 in [2.526, 2.847] against the paper's 3 once read
    '3 [2.5, 2.8]'."""
    from kneesea.app.report import format_interval, interval_precision

    def num(text: str) -> float:
        return float(text.replace("−", "-"))

    assert format_interval(2.526, 2.847, 3.0) == "[2.5, 2.8]"
    assert format_value(2.686, interval_precision(2.526, 2.847, 3.0)) == "2.7"
    rng = np.random.default_rng(1)
    for paper in (3.0, 0.137, 82.0, 9.6, 0.0044, 1.5):
        for _ in range(300):
            lo = paper * rng.uniform(-1.5, 2.0)
            hi = lo + abs(paper) * rng.uniform(1e-3, 0.8)
            x = rng.uniform(lo, hi)
            ends = format_interval(lo, hi, paper)[1:-1].split(", ")
            shown = num(format_value(x, interval_precision(lo, hi, paper)))
            assert num(ends[0]) <= shown <= num(ends[1]), (paper, lo, x, hi, ends, shown)


def test_the_report_cell_prints_the_value_as_finely_as_its_interval() -> None:
    import dataclasses

    from kneesea.app.report import _interval, _value

    spec = result_spec("intrinsic_damping.spring2.as_built")
    assert spec.paper == 3.0
    est = dataclasses.replace(
        _estimate(2.686, 0.9), kind=EstimateKind.INTRINSIC_DAMPING, interval=(2.526, 2.847)
    )
    rec = ResultRecord.from_spec(spec, 2.686, "", est)
    assert ">2.7</span>" in _value(rec) and "[2.5, 2.8]" in _interval(rec)
