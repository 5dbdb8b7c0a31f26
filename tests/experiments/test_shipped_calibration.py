"""The calibration, reach and Sobol runs shipped with kneesea are what their code says: the
global fit records its convergence, every missed held-out number has a reason consistent
with its numbers, the docs' table is the one made from the runs, the Sobol run has its N."""

from __future__ import annotations

from pathlib import Path

import pytest

from kneesea.app.report_calibration import reach_markdown, shipped
from kneesea.experiments.calibration import Half, ids_of, load_calibration, stall
from kneesea.experiments.reach import PROFILE_POINTS, TOLERANCE, Why, load_reach
from kneesea.experiments.registry import LoopVariant
from kneesea.experiments.sensitivity import SobolOutput

DOC = Path(__file__).resolve().parents[2] / "docs" / "calibration.md"
VARIANTS = [v for v in LoopVariant if shipped(f"reach.{v.value}.json").is_file()]


@pytest.mark.parametrize("v", list(LoopVariant), ids=lambda v: v.value)
def test_the_shipped_global_fit_records_its_trace_and_criterion(v: LoopVariant) -> None:
    # (that each preset is its calibration's values: test_shipped_results.py)
    cal = load_calibration(shipped(f"calibration.{v.value}.json"))
    s = cal.settings
    if "differential evolution" in s.get("method", ""):
        trace = s["trace"]
        assert len(trace) == s["generations_run"] >= 1
        assert trace[-1]["best"] == pytest.approx(cal.cost)
        assert s["converged"] == (trace[-1]["spread"] <= s["tol"])
        assert cal.provenance["commit"] not in ("", "unknown")
        # made by the real command from a commit, in resumable segments that add up
        assert s["checkpoint"] is False and s["stall"] == stall(trace)
        segments = cal.provenance["segments"]
        assert sum(g["generations_run"] for g in segments) == s["generations_run"]
        for g in segments:
            assert g["command"].startswith(
                f"kneesea calibrate --paper --variant {v.value}".replace("_", "-")
            )
            assert g["source"] == "the commit's, unmodified" and g["commit"] not in ("", "unknown")
        assert "snapshot" not in shipped(f"calibration.{v.value}.json").read_text(encoding="utf-8")


@pytest.mark.parametrize("v", VARIANTS, ids=lambda v: v.value)
def test_every_missed_held_out_number_has_a_reason_consistent_with_its_numbers(
    v: LoopVariant,
) -> None:
    cal = load_calibration(shipped(f"calibration.{v.value}.json"))
    reports, _ = load_reach(shipped(f"reach.{v.value}.json"))
    missed = {
        r.id
        for r in cal.half(Half.HELD_OUT)
        if r.calibrated_relative is None or abs(r.calibrated_relative) > TOLERANCE
    }
    assert {r.reach.id for r in reports} == missed
    for r in reports:
        box, unseen = r.reach, r.unseen
        # the search's first run, at the calibrated set, gives the calibration's number
        if r.calibrated is not None and box.start_value is not None:
            assert box.start_value == pytest.approx(r.calibrated, rel=1e-6)
        if r.why is Why.UNREACHABLE:
            assert not box.reachable and not (unseen is not None and unseen.reachable)
            assert box.bound_relative is None or abs(box.bound_relative) > TOLERANCE
        elif r.why is Why.TRADE_OFF:
            assert box.reachable and r.broken
            assert not (unseen is not None and unseen.reachable)
            assert all(b is None or abs(b) > TOLERANCE for b in r.broken.values())
        elif r.why is Why.UNSEEN:
            assert unseen is not None and unseen.reachable
        else:
            assert r.why is Why.COMPATIBLE
            assert box.reachable and not r.broken
            assert not (unseen is not None and unseen.reachable)
        assert r.mechanism
        # an unseen number says what value of its one unseen parameter it needs
        if r.why is Why.UNSEEN and unseen is not None and len(unseen.parameters) == 1:
            assert len(r.profile) == PROFILE_POINTS
    _, meta = load_reach(shipped(f"reach.{v.value}.json"))
    assert "snapshot" not in str(meta) and "reclassified" not in meta
    assert meta["provenance"]["source"] == "the commit's, unmodified"
    assert meta["provenance"]["command"].startswith("kneesea calibrate --paper")
    assert meta["calibration_commit"] == cal.provenance["commit"]


def test_the_docs_reach_table_is_the_one_made_from_the_shipped_runs() -> None:
    if not VARIANTS:
        pytest.skip("no reach run shipped")
    table = reach_markdown(
        [(v.value, load_reach(shipped(f"reach.{v.value}.json"))[0]) for v in VARIANTS]
    )
    assert table in DOC.read_text(encoding="utf-8")


def test_the_sobol_run_records_its_sample_size_and_intervals() -> None:
    import json

    path = shipped("sobol.json")
    if not path.is_file():
        pytest.skip("no Sobol run shipped")
    doc = json.loads(path.read_text(encoding="utf-8"))
    by_exp = {e["experiment"]: e for e in doc["experiments"]}
    outs = [SobolOutput.from_dict(o) for o in doc["outputs"]]
    assert outs
    for o in outs:
        k = len(o.names)
        n = next(e["N"] for e in by_exp.values() if list(o.names) == e["parameters"])
        assert o.n_runs == n * (k + 2)
        if o.st:
            assert len(o.st) == len(o.st_conf) == len(o.s1) == k
            assert all(c >= 0 for c in o.st_conf)
        else:
            assert o.n_missing > 0 or o.low == o.high


def test_the_independent_start_check_is_reported_beside_the_fit() -> None:
    from kneesea.app.report_calibration import calibration_report

    checks = [v for v in LoopVariant if shipped(f"calibration.{v.value}.check.json").is_file()]
    if not checks:
        pytest.skip("no convergence check shipped")
    cal = next(s for s in calibration_report(None).sections if s.title.startswith("Joint"))
    for v in checks:
        other = load_calibration(shipped(f"calibration.{v.value}.check.json"))
        cal_v = load_calibration(shipped(f"calibration.{v.value}.json"))
        assert other.variant is v
        assert other.settings["training"] == list(ids_of(Half.TRAINING, v))
        # a start of its own: another seed or another point in the first population
        assert (other.settings["seed"], other.settings["start"]) != (
            cal_v.settings["seed"],
            cal_v.settings["start"],
        )
        # the preset is the better of the two fits
        assert cal_v.cost <= other.cost
        assert any(p.startswith(f"{v.value}, convergence check") for p in cal.paragraphs)
