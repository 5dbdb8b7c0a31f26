"""The calibration, reach and Sobol runs shipped with kneesea are what their code says: the
global fit records its convergence, every missed held-out number has a reason consistent
with its numbers, the docs' tables are the ones made from the runs, the Sobol run covers every
section-4–5 number with its N and provenance."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from kneesea.app.provenance import source_is_clean
from kneesea.app.report_calibration import reach_markdown, shipped, sobol_markdown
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


def test_the_docs_convergence_and_held_out_tables_are_the_ones_made_from_the_shipped_runs() -> None:
    from kneesea.app.report_calibration import convergence_markdown, held_out_markdown

    cals = [load_calibration(shipped(f"calibration.{v.value}.json")) for v in LoopVariant]
    text = DOC.read_text(encoding="utf-8")
    assert convergence_markdown(cals) in text
    assert held_out_markdown(cals) in text


def test_the_docs_reach_table_is_the_one_made_from_the_shipped_runs() -> None:
    if not VARIANTS:
        pytest.skip("no reach run shipped")
    table = reach_markdown(
        [(v.value, load_reach(shipped(f"reach.{v.value}.json"))[0]) for v in VARIANTS]
    )
    assert table in DOC.read_text(encoding="utf-8")


def test_the_sobol_run_covers_every_section_4_5_number_with_its_provenance() -> None:
    """Every section-4–5 number of both variants is in the shipped Sobol run: with indices of
    its analysis's N, or with the reason it has none; each analysis made by the command at a
    clean commit, its runs recorded."""
    import json

    import numpy as np

    from kneesea.experiments.sensitivity import (
        MAX_DROPPED,
        SobolBasis,
        SobolSettings,
        entering_parameters,
        load_result,
        section_45_specs,
        sobol_groups,
        sobol_key,
        sobol_output,
    )

    path = shipped("sobol.json")
    doc = json.loads(path.read_text(encoding="utf-8"))
    screening = load_result(shipped("sensitivity.json"))
    entries = {sobol_key(e): e for e in doc["experiments"]}
    outs = {o["id"]: SobolOutput.from_dict(o) for o in doc["outputs"]}
    assert set(outs) == {s.id for s in section_45_specs()}
    assert set(entries) == set(sobol_groups())
    for key, ids in sobol_groups().items():
        e = entries[key]
        p = e["provenance"]
        assert p["command"].startswith("kneesea sensitivity --sobol ")
        assert source_is_clean(p) is True and p["commit"] not in ("", "unknown")
        names = entering_parameters(screening, ids)
        assert tuple(e["parameters"]) == names
        for rid in ids:
            o = outs[rid]
            if not names:  # γ: nothing enters
                assert o.basis is SobolBasis.NOTHING_ENTERS and e["runs"] == 0
                assert o.st == o.s1 == (0.0,) * len(screening.parameters)
                continue
            k = len(names)
            assert o.names == names and o.n_runs == e["runs"] == e["N"] * (k + 2)
            y = np.array([np.nan if v is None else v for v in e["values"][rid]])
            assert o.n_missing == int(np.isnan(y).sum())
            settings = SobolSettings(base_samples=e["N"], seed=e["seed"], resamples=e["resamples"])
            assert sobol_output(rid, y, names, settings) == o  # the indices are the runs'
            if o.basis is SobolBasis.ESTIMATED:
                assert len(o.st) == len(o.st_conf) == len(o.s1) == k
                assert all(c >= 0 for c in o.st_conf) and o.n_dropped <= MAX_DROPPED * e["N"]
            elif o.basis is SobolBasis.NOT_DETERMINED:
                assert o.n_missing > 0 and o.st == ()
            else:
                assert o.basis is SobolBasis.CONSTANT and o.low == o.high
    # the docs' table is the one made from this run, and they show every command of it
    text = DOC.read_text(encoding="utf-8")
    assert sobol_markdown(doc) in text
    out = re.compile(r"--out \S+")
    for command in doc["provenance"]["commands"]:
        assert out.sub("--out DIR", command) in out.sub("--out DIR", text), command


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


@pytest.mark.parametrize("v", list(LoopVariant), ids=lambda v: v.value)
def test_the_report_names_the_recorded_start_not_the_path_that_now_holds_the_result(
    v: LoopVariant,
) -> None:
    from kneesea.app.report_calibration import _start_text

    cal = load_calibration(shipped(f"calibration.{v.value}.json"))
    text = _start_text(cal.settings, cal.provenance)
    assert "experiments/data" not in text
    start = cal.settings.get("start")
    if start:
        assert all(f"{k} {float(x):.3g}" in text for k, x in start.items())
        commit = cal.settings.get("start_commit") or cal.provenance["segments"][0]["commit"]
        assert f"commit {commit}" in text
