"""The registry of result ids, the records of results.json, the variant verdict, the report."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from kneesea.app.report import ReportFigure, ReportSection, render_report, table_rows
from kneesea.experiments.compare import score_variants, verdict
from kneesea.experiments.records import (
    MissingResultError,
    ResultRecord,
    check_complete,
    load_records,
    records_to_json,
    write_records,
)
from kneesea.experiments.registry import (
    RESULTS,
    ExperimentId,
    LoopVariant,
    ids_for_task,
    result_spec,
    tasks,
)

DOCS = Path(__file__).resolve().parents[2] / "docs" / "experiments.md"
ID_FORMAT = re.compile(r"^[a-z0-9_]+(\.[a-z0-9_]+)*$")


def test_ids_are_unique_well_formed_and_cover_the_examples_of_the_brief() -> None:
    ids = [r.id for r in RESULTS]
    assert len(ids) == len(set(ids))
    assert all(ID_FORMAT.match(i) or i.startswith("design.") for i in ids), ids
    for example in (
        "torque_bandwidth.spring3.as_built",
        "torque_bandwidth.spring3.as_designed",
        "stiffness_bandwidth.spring1.kv60.as_built",
        "damping_bandwidth.spring3.bv15.as_designed",
        "intrinsic_damping.spring3.as_built",
        "torque_tracking.compliant.rms_error.as_built",
        "spring_stiffness.spring2.compression",
        "backlash.one_pulse",
    ):
        result_spec(example)
    with pytest.raises(KeyError, match="close"):
        result_spec("torque_bandwidth.spring4")


def test_paper_values_of_tables_2_and_5_and_section_4_3_1() -> None:
    table5 = {1: (0.6, 1.5, 3.8), 2: (0.5, 1.4, 2.9), 3: (0.4, 1.3, 2.5)}
    for n, row in table5.items():
        for kv, hz in zip((10, 30, 60), row, strict=True):
            for v in LoopVariant:
                assert result_spec(f"stiffness_bandwidth.spring{n}.kv{kv}.{v.value}").paper == hz
    assert [result_spec(f"torque_bandwidth.spring{n}.as_built").paper for n in (1, 2, 3)] == [
        6.8,
        8.5,
        9.6,
    ]
    assert result_spec("spring_stiffness.spring3.extension").paper == 103.0
    assert result_spec("torque_tracking.resisting.rms_error.as_designed").paper == 0.1


def test_variants_come_in_pairs_for_every_torque_loop_experiment() -> None:
    for r in RESULTS:
        if r.experiment.uses_torque_loop:
            assert r.variant is not None and r.id.endswith("." + r.variant.value)
            other = next(v for v in LoopVariant if v is not r.variant)
            twin = result_spec(r.base_id + "." + other.value)
            assert twin.paper == r.paper and twin.unit == r.unit
        else:
            assert r.variant is None


def test_tasks_partition_the_registry() -> None:
    all_ids = [i for t in tasks() for i in ids_for_task(t)]
    assert sorted(all_ids) == sorted(r.id for r in RESULTS)
    assert {t.experiment for t in tasks()} == set(ExperimentId)


def test_every_id_is_documented() -> None:
    text = DOCS.read_text(encoding="utf-8")
    missing = [r.base_id for r in RESULTS if f"`{r.base_id}`" not in text]
    assert not missing, f"docs/experiments.md lacks {missing[:5]}"


def _records(values: dict[str, float | None]) -> list[ResultRecord]:
    return [
        ResultRecord.from_spec(s, values.get(s.id, 1.0), "" if s.id not in values else "why")
        for s in RESULTS
    ]


def test_records_json_round_trip_and_completeness(tmp_path: Path) -> None:
    recs = _records({"backlash.one_pulse": None})
    check_complete(recs)
    path = write_records(recs, tmp_path / "results.json")
    data = json.loads(path.read_text())
    assert [d["id"] for d in data] == [s.id for s in RESULTS]
    assert set(data[0]) >= {"id", "quantity", "unit", "paper", "kneesea", "explanation"}
    assert load_records(path) == recs
    nulls = [d for d in data if d["kneesea"] is None]
    assert [d["id"] for d in nulls] == ["backlash.one_pulse"] and nulls[0]["explanation"]
    with pytest.raises(MissingResultError, match="no record"):
        check_complete(recs[1:])
    bad = [ResultRecord.from_spec(RESULTS[0], None, ""), *recs[1:]]
    with pytest.raises(MissingResultError, match="without explanation"):
        check_complete(bad)
    assert ResultRecord("x", "", "", 2.0, float("nan"), "").kneesea is None
    assert records_to_json(recs).endswith("\n")


def test_verdict_prefers_the_closer_variant() -> None:
    recs = [
        ResultRecord.from_spec(
            s, (s.paper or 1.0) * (1.1 if s.variant is LoopVariant.AS_BUILT else 3.0), ""
        )
        for s in RESULTS
    ]
    scores = score_variants(recs)
    built, designed = scores[LoopVariant.AS_BUILT], scores[LoopVariant.AS_DESIGNED]
    assert built.within_25pct == built.n_compared and designed.within_50pct == 0
    assert built.median_abs_relative_difference == pytest.approx(0.1)
    text = verdict(scores)
    assert text.startswith("The paper's numbers support the as built") and "strongly" in text


def test_report_table_groups_variants_and_embeds_figures() -> None:
    recs = _records(
        {"torque_bandwidth.spring3.as_built": 9.0, "torque_bandwidth.spring3.as_designed": None}
    )
    rows = {r.base_id: r for r in table_rows(recs)}
    row = rows["torque_bandwidth.spring3"]
    assert set(row.by_variant) == set(LoopVariant) and row.single is None
    assert rows["backlash.one_pulse"].single is not None
    fig = ReportFigure("fig14", "Fig. 14 <x>", "caption & more", "data:image/png;base64,AAAA")
    html = render_report(
        recs, [fig], [ReportSection("S", ("p",), ("i",), (("a", "b"), ("1", "2")))]
    )
    assert html.count('src="data:image/png;base64,') == 1
    assert "Fig. 14 &lt;x&gt;" in html and "caption &amp; more" in html
    assert "−6 %" in html  # 9.0 against 9.6
    assert "<th>a</th>" in html and "<td>2</td>" in html


def test_identified_records_carry_settings_and_interval_to_json_and_the_report(
    tmp_path: Path,
) -> None:
    from kneesea.identification import EstimateKind, EstimateRecord, FRFSettings

    def est(value: float, determined: bool = True) -> EstimateRecord:
        return EstimateRecord(
            kind=EstimateKind.BANDWIDTH,
            value=value,
            interval=(value - 0.3, value + 0.35),
            frf=FRFSettings(segment_length=1024),
            rate_hz=200.0,
            n_averages=30,
            effective_averages=28.47,
            coherence=0.88 if determined else 0.3,
            reference_band_hz=(0.2, 1.0),
            reference_gain=0.98,
            definition="drop",
            threshold_db=3.0,
            max_frequency_hz=20.0,
            min_coherence=0.5,
            determined=determined,
            reason="" if determined else "the coherence is low there",
            sources=("torque_bandwidth.spring3.as_built",),
        )

    recs = [
        ResultRecord.from_spec(s, s.paper, "", est(6.61))
        if s.id == "torque_bandwidth.spring3.as_built"
        else ResultRecord.from_spec(s, None, "n.d.", est(5.7, determined=False))
        if s.id == "torque_bandwidth.spring3.as_designed"
        else ResultRecord.from_spec(s, s.paper, "")
        for s in RESULTS
    ]
    path = write_records(recs, tmp_path / "results.json")
    data = {d["id"]: d for d in json.loads(path.read_text())}
    d = data["torque_bandwidth.spring3.as_built"]
    assert set(d) >= {"id", "quantity", "unit", "paper", "kneesea", "explanation", "source"}
    assert d["interval"] == [pytest.approx(6.31), pytest.approx(6.96)]
    ident = d["identification"]
    assert ident["segment_length"] == 1024 and ident["window"] == "hann"
    assert ident["overlap_fraction"] == 0.5 and ident["n_averages"] == 30
    assert ident["estimator"] == "H1" and ident["reference_band_hz"] == [0.2, 1.0]
    assert ident["coherence"] == 0.88 and ident["status"] == "determined"
    nd = data["torque_bandwidth.spring3.as_designed"]
    assert nd["kneesea"] is None and nd["identification"]["status"] == "not determined"
    assert data["backlash.one_pulse"]["interval"] is None
    assert data["backlash.one_pulse"]["identification"] is None
    assert load_records(path) == recs
    html = render_report(recs, [], [])
    assert "[6.3, 7.0]" in html and ">n.d.</span>" in html  # to the paper's 9.6
