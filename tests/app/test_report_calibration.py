"""The report's sections on the unpublished parameters, from results on disk."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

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
    assert [f.key for f in rep.figures] == ["sensitivity"]
    assert "this output directory" in " ".join(rep.sections[1].paragraphs)
    html = render_report([], list(rep.figures), list(rep.sections))
    assert "Joint calibration" in html and "data:image/png;base64," in html


def test_without_results_the_shipped_runs_are_used_or_nothing(tmp_path: Path) -> None:
    rep = calibration_report(tmp_path)
    assert rep.sections[0].title.startswith("The unpublished parameters")
    if shipped("sensitivity.json").is_file():
        assert any("shipped with kneesea" in " ".join(s.paragraphs) for s in rep.sections)
