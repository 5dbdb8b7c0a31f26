"""The runs shipped with kneesea (the report's sensitivity and calibrations) were made by this
code's commands with recorded settings, on today's table of unpublished parameters."""

from __future__ import annotations

import json
import tomllib

import pytest

from kneesea.app.report_calibration import shipped
from kneesea.experiments.calibration import Half, ids_of, load_calibration
from kneesea.experiments.config import ExperimentConfig, apply_overrides
from kneesea.experiments.presets import PRESETS, preset_file, preset_overrides
from kneesea.experiments.registry import LoopVariant
from kneesea.experiments.sensitivity import load_result, section_45_specs
from kneesea.experiments.unpublished import UNPUBLISHED, unpublished


def test_shipped_sensitivity_is_of_the_current_table() -> None:
    path = shipped("sensitivity.json")
    if not path.is_file():
        pytest.skip("no shipped screening")
    res = load_result(path)
    data = json.loads(path.read_text())
    assert res.parameters == tuple(p.name for p in UNPUBLISHED)
    for p, q in zip(data["parameters"], UNPUBLISHED, strict=True):
        assert (p["path"], p["low"], p["high"]) == (q.path, q.low, q.high)
    assert {o.id for o in res.outputs} == {s.id for s in section_45_specs(res.settings.variants)}
    assert res.n_points == res.settings.trajectories * (len(UNPUBLISHED) + 1) + 1
    assert data["provenance"]["command"].split()[:2] == ["kneesea", "sensitivity"]
    assert "--sobol" not in data["provenance"]["command"]  # the screening, not a Sobol run


@pytest.mark.parametrize("name", [n for n in PRESETS if n != "default"])
def test_shipped_presets_match_their_calibration_runs(name: str) -> None:
    variant = LoopVariant(name.removeprefix("calibrated-").replace("-", "_"))
    result = shipped(f"calibration.{variant.value}.json")
    if not preset_file(name).is_file() or not result.is_file():
        pytest.skip(f"{name} not shipped")
    cal = load_calibration(result)
    assert cal.variant is variant
    # the fit saw the training half only, and reports the held-out half
    assert cal.settings["training"] == list(ids_of(Half.TRAINING, variant))
    assert cal.settings["held_out"] == list(ids_of(Half.HELD_OUT, variant))
    overrides = preset_overrides(name)
    assert overrides == {unpublished(k).path: pytest.approx(v) for k, v in cal.values.items()}
    cfg = apply_overrides(ExperimentConfig(), tomllib.loads(preset_file(name).read_text()))
    assert cfg.sea.gear.efficiency == pytest.approx(cal.values["gear_efficiency"])


def test_reproduce_refuses_an_unknown_preset_in_one_line() -> None:
    from typer.testing import CliRunner

    from kneesea.app.cli import build_app

    result = CliRunner().invoke(build_app(), ["reproduce", "--quick", "--preset", "tuned"])
    assert result.exit_code == 2
    assert result.stderr.startswith("error: --preset = 'tuned' is not allowed: must be one of")
    assert result.stderr.count("\n") == 1
