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
