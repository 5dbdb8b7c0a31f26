"""The report's sections on the unpublished parameters, from results on disk."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import pytest

from kneesea.app.report import render_report
from kneesea.app.report_calibration import calibration_report, shipped
from kneesea.experiments.calibration import Half, calibrate, ids_of
from kneesea.experiments.registry import LoopVariant, result_spec
from kneesea.experiments.sensitivity import MorrisSettings, run_morris
from kneesea.experiments.unpublished import UNPUBLISHED, unpublished

V = LoopVariant.AS_BUILT


def _model(values: Mapping[str, float]) -> dict[str, float | None]:
    eff = values.get("gear_efficiency", 0.56)
    out: dict[str, float | None] = {}
    for half in Half:
        for rid in ids_of(half, V):
            paper = result_spec(rid).paper
            assert paper is not None
            out[rid] = paper * (eff / 0.6) if half is Half.TRAINING else paper * 1.5
    return out


def test_sections_and_figure_from_the_output_directory(tmp_path: Path) -> None:
    ps = (unpublished("gear_efficiency"), unpublished("gear_friction"))
    run_morris(_model, MorrisSettings(trajectories=2), parameters=ps).save(
        tmp_path / "sensitivity" / "sensitivity.json"
    )
    (tmp_path / "calibration").mkdir()
    calibrate(_model, V, parameters=("gear_efficiency",), delays=None).save(
        tmp_path / "calibration" / "calibration.as_built.json"
    )
    rep = calibration_report(tmp_path)
    titles = [s.title for s in rep.sections]
    assert titles[0].startswith("The unpublished parameters")
    assert len(rep.sections[0].table) == len(UNPUBLISHED) + 1
    assert any("moves which number" in t for t in titles)
    cal = next(s for s in rep.sections if s.title.startswith("Joint calibration"))
    assert any(
        "held-out: 0/13 within 20 % of the paper at the default, 0/13" in p for p in cal.paragraphs
    )
    assert any("training: " in p and "15/15 calibrated" in p for p in cal.paragraphs)
    # (the other figures come from the shipped runs where the directory has none)
    assert rep.figures[0].key == "sensitivity"
    assert "this output directory" in " ".join(rep.sections[1].paragraphs)
    html = render_report([], list(rep.figures), list(rep.sections))
    assert "Joint calibration" in html and "data:image/png;base64," in html


def test_without_results_the_shipped_runs_are_used_or_nothing(tmp_path: Path) -> None:
    rep = calibration_report(tmp_path)
    assert rep.sections[0].title.startswith("The unpublished parameters")
    if shipped("sensitivity.json").is_file():
        assert any("shipped with kneesea" in " ".join(s.paragraphs) for s in rep.sections)


def test_the_calibration_section_names_the_presets_reproduce_takes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The shipped calibrations' section names each variant's preset as ``--preset`` spells
    it, and reproduce accepts every name it gives (the figures are not rendered)."""
    import re

    from kneesea.app import figures
    from kneesea.experiments.presets import PRESETS, preset_overrides

    monkeypatch.setattr(figures, "png_base64", lambda fig: "")
    rep = calibration_report(tmp_path)
    cal = next(s for s in rep.sections if s.title.startswith("Joint calibration"))
    names = re.findall(r"'(calibrated[^']*)'", cal.paragraphs[0])
    assert sorted(names) == sorted(p for p in PRESETS if p != "default")  # both shipped
    assert all(preset_overrides(n) for n in names)


def test_convergence_reach_and_sobol_sections_from_the_output_directory(tmp_path: Path) -> None:
    from kneesea.experiments.calibration import calibrate_global
    from kneesea.experiments.reach import Reach, ReachReport, Why, save_reach
    from kneesea.experiments.sensitivity import SobolSettings, run_sobol
    from kneesea.model.files import dumps_json

    (tmp_path / "calibration").mkdir()
    (tmp_path / "sensitivity").mkdir()
    calibrate_global(
        _model, V, parameters=("gear_efficiency",), delays=None, population=6, generations=20
    ).save(tmp_path / "calibration" / "calibration.as_built.json")
    box = Reach(
        "stiffness_bandwidth.spring1.kv30.as_built",
        1.5,
        2.25,
        1.95,
        {"delay": 0.0},
        ("delay",),
        1.95,
        2.9,
        77,
        ("delay", "gear_friction"),
    )
    knee = Reach(
        "torque_tracking.compliant.rms_error.as_built",
        1.06,
        0.82,
        1.02,
        {"knee_compliant_stiffness": 1.0},
        (),
        0.5,
        1.02,
        40,
        ("knee_compliant_stiffness",),
    )
    profile = ((1.0, 1.02), (1.33, 0.95), (1.76, 0.9), (2.3, 0.84), (30.0, 0.5))
    save_reach(
        [
            ReachReport(box, None, Why.UNREACHABLE, 2.25, {}, "the torque loop's lag"),
            ReachReport(knee, knee, Why.UNSEEN, 0.82, {}, "the wearer", profile=profile),
        ],
        tmp_path / "calibration" / "reach.as_built.json",
        {"variant": "as_built"},
    )
    ps = (unpublished("gear_efficiency"), unpublished("gear_friction"))
    outs, run = run_sobol(
        lambda v: {"torque_bandwidth.spring1.as_built": v["gear_efficiency"] + v["gear_friction"]},
        SobolSettings(base_samples=8),
        parameters=ps,
    )
    doc = {
        "settings": SobolSettings(base_samples=8).to_dict(),
        "experiments": [
            {
                "experiment": "torque_bandwidth",
                "parameters": [p.name for p in ps],
                "N": 8,
                "runs": len(run.values),
            }
        ],
        "outputs": [o.to_dict() for o in outs],
        "elapsed_s": 1.0,
        "provenance": {"workers": 1, "commit": "abc1234"},
    }
    (tmp_path / "sensitivity" / "sobol.json").write_text(dumps_json(doc))
    rep = calibration_report(tmp_path)
    cal = next(s for s in rep.sections if s.title.startswith("Joint calibration"))
    assert any("criterion std(population costs)" in p and "met" in p for p in cal.paragraphs)
    reach = next(s for s in rep.sections if s.title.startswith("Why each missed"))
    row = next(r for r in reach.table if r[1] == box.id)  # (others: shipped runs)
    assert row[0] == "as_built" and row[7] == "unreachable"
    assert row[4] == "1.95 (+30 %)" and row[6] == "delay"
    assert any("torque loop's lag" in p for p in reach.paragraphs)
    # what the unseen number needs of the knee: the profile's values within 20 % (≥ 0.848)
    need = next(p for p in reach.paragraphs if p.startswith("as_built, torque_tracking"))
    assert "only for knee_compliant_stiffness between 1 and 1.76 N m/rad" in need
    assert "cannot test it" in need and "m g d = " in need
    sob = next(s for s in rep.sections if s.title.startswith("Sobol"))
    assert sob.table[1][0] == "torque_bandwidth.spring1.as_built" and "±" in sob.table[1][2]
    assert "this output directory" in sob.paragraphs[0]
    assert "N = 8" in sob.paragraphs[0]
    assert {f.key for f in rep.figures} >= {"calibration_trace", "sobol"}


def test_the_shipped_sobol_section_shows_both_variants_and_why_a_number_has_no_index() -> None:
    import json

    from kneesea.experiments.sensitivity import SobolBasis, SobolOutput, section_45_specs

    doc = json.loads(shipped("sobol.json").read_text(encoding="utf-8"))
    outs = {o["id"]: SobolOutput.from_dict(o) for o in doc["outputs"]}
    rep = calibration_report(None)
    sob = next(s for s in rep.sections if s.title.startswith("Sobol"))
    rows = {r[0]: r for r in sob.table[1:]}
    assert set(rows) == {s.id for s in section_45_specs()}
    for rid, o in outs.items():
        if o.basis is SobolBasis.NOTHING_ENTERS:
            assert "by construction" in rows[rid][2] and rows[rid][1] == "0"
        elif o.basis is SobolBasis.NOT_DETERMINED:
            assert rows[rid][2].startswith(f"no index: determined at {o.n_runs - o.n_missing} ")
        elif o.basis is SobolBasis.ESTIMATED:
            assert "±" in rows[rid][2] and rows[rid][1].startswith(str(o.n_runs))
    for v in LoopVariant:
        assert v.value in sob.paragraphs[0]
    assert "sobol" in {f.key for f in rep.figures}


def test_a_resumed_calibrations_generations_are_told_by_segment_not_as_a_summed_budget() -> None:
    """A run resumed in segments, some stopped by hand, ran its generations in those
    segments: the report says so (the sum of the segments' budgets was no budget of the run),
    and a run of one segment says its budget."""
    from kneesea.app.report_calibration import _convergence_text

    trace = [{"best": 1.0, "spread": 0.1}, {"best": 0.5, "spread": 0.05}]
    settings = {"trace": trace, "generations_run": 49, "generations": 65, "converged": False}
    segs = [
        {"generations": 25, "generations_run": 25},
        {"generations": 40, "generations_run": 24, "reused_energies": False},
        {"generations": 0, "generations_run": 0},
    ]
    text = _convergence_text("as_built", settings, {"segments": segs})
    assert (
        "49 generations in 3 segments (25 + 24† + 0), 1 of them stopped before their budget" in text
    )
    assert "at most" not in text
    one = _convergence_text("as_built", {**settings, "generations_run": 49}, {"segments": segs[:1]})
    assert "49 of at most 65 generations" in one
    # the last segment ending early because it met the criterion was not stopped
    done = {**settings, "converged": True}
    assert "stopped" not in _convergence_text("as_built", done, {"segments": segs[:2]})
