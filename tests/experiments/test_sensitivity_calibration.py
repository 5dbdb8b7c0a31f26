"""Morris screening and the joint calibration, on stand-in models with known answers, and the
section-4-5 model itself on its cheapest task."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import pytest

from kneesea.experiments.calibration import (
    TRAINING_PARAMETERS,
    Half,
    calibrate,
    half_of,
    ids_of,
    load_calibration,
    preset_toml,
)
from kneesea.experiments.config import ExperimentConfig, apply_overrides
from kneesea.experiments.registry import ExperimentId, LoopVariant, Task, result_spec
from kneesea.experiments.sensitivity import (
    MorrisSettings,
    evaluate,
    load_result,
    run_morris,
    section_45_specs,
)
from kneesea.experiments.unpublished import UNPUBLISHED, unpublished
from kneesea.model.validation import InputError

V = LoopVariant.AS_BUILT


def test_every_section_45_paper_number_is_in_exactly_one_half() -> None:
    with_paper = [s for s in section_45_specs() if s.paper is not None]
    assert len(with_paper) == 55  # the count: 55 numbers of sections 4-5
    halves = {s.id: half_of(s.id) for s in with_paper}
    assert all(h is not None for h in halves.values())
    train = ids_of(Half.TRAINING, V)
    held = ids_of(Half.HELD_OUT, V)
    assert not set(train) & set(held)
    assert len(train) == 15 and len(held) == 13
    # the split is by experiment (figure/table), never by value
    for rid in train:
        assert result_spec(rid).experiment in (
            ExperimentId.TORQUE_BANDWIDTH,
            ExperimentId.DAMPING_CONTROL,
        )


def _linear_model(values: Mapping[str, float]) -> dict[str, float | None]:
    """y = 1 + 2 u(gear_friction); z = 5 (nothing moves it); w undetermined at high delay."""
    u = unpublished("gear_friction").to_unit(values["gear_friction"])
    return {
        "y": 1.0 + 2.0 * u,
        "z": 5.0,
        "w": None if values["delay"] > 1 else 1.0 + values["delay"],
    }


def test_morris_ranks_the_parameter_that_moves_a_number_and_finds_fixed_ones(
    tmp_path: Path,
) -> None:
    ps = (unpublished("gear_friction"), unpublished("delay"), unpublished("arm_damping"))
    res = run_morris(_linear_model, MorrisSettings(trajectories=6, seed=3), parameters=ps)
    y = res.output("y")
    assert y.mu_star[0] == pytest.approx(2.0)  # per full range of the parameter
    assert y.mu_star[1] == pytest.approx(0.0) and y.mu_star[2] == pytest.approx(0.0)
    assert y.moved_by == ("gear_friction",) and not y.fixed
    assert res.fixed == ("z",)
    w = res.output("w")
    assert w.n_missing > 0 and not w.mu_star and not w.fixed
    back = load_result(res.save(tmp_path / "s.json"))
    assert back.output("y").mu_star == y.mu_star and back.settings == res.settings
    with pytest.raises(InputError, match="not a kneesea sensitivity result"):
        load_result(tmp_path.joinpath("bad.json").write_text("{}") and tmp_path / "bad.json")


def test_morris_settings_refuse_bad_input() -> None:
    with pytest.raises(InputError, match="--samples = 1"):
        MorrisSettings(trajectories=1)
    with pytest.raises(InputError, match="--levels = 5"):
        MorrisSettings(levels=5)


# A stand-in for the simulator whose training numbers reach the paper at a known point.
HIDDEN = {"gear_efficiency": 0.66, "peak_current": 7.5}


def _stand_in(values: Mapping[str, float]) -> dict[str, float | None]:
    e = values["gear_efficiency"] / HIDDEN["gear_efficiency"]
    c = values["peak_current"] / HIDDEN["peak_current"]
    out: dict[str, float | None] = {}
    for i, rid in enumerate(ids_of(Half.TRAINING, V)):
        paper = result_spec(rid).paper
        assert paper is not None
        out[rid] = paper * e ** (1 + i % 3) * c ** (0.5 + (i % 2))
    for rid in ids_of(Half.HELD_OUT, V):
        paper = result_spec(rid).paper
        assert paper is not None
        # held-out numbers depend on a parameter the training numbers never see
        out[rid] = paper * (1.0 + values.get("knee_resisting_stiffness", 250.0) / 1000.0)
    return out


def test_calibration_recovers_a_hidden_point_from_the_training_half_only(tmp_path: Path) -> None:
    seen: list[Mapping[str, float]] = []

    def model(values: Mapping[str, float]) -> dict[str, float | None]:
        seen.append(dict(values))
        out = _stand_in(values)
        for rid in ids_of(Half.HELD_OUT, V):  # never used by the fit: garbage during it
            out[rid] = math.nan
        return out

    res = calibrate(model, V, delays=None, max_iterations=30, full_model=_stand_in)
    assert res.values["gear_efficiency"] == pytest.approx(0.66, abs=0.01)
    assert res.values["peak_current"] == pytest.approx(7.5, abs=0.15)
    # parameters the training numbers do not see stay at their defaults (the prior)
    for name in set(TRAINING_PARAMETERS) - set(HIDDEN):
        assert res.values[name] == pytest.approx(unpublished(name).default(), rel=1e-6)
    assert "knee_resisting_stiffness" not in res.values
    assert all(
        r.calibrated_relative == pytest.approx(0.0, abs=0.02) for r in res.half(Half.TRAINING)
    )
    held = res.half(Half.HELD_OUT)
    assert held and all(r.calibrated == pytest.approx(r.paper * 1.25) for r in held)
    back = load_calibration(res.save(tmp_path / "c.json"))
    assert back.values == res.values and back.rows == res.rows
    assert set(seen[0]) == set(TRAINING_PARAMETERS)


def test_preset_toml_is_read_by_reproduce_overrides() -> None:
    import tomllib

    values = {"gear_efficiency": 0.7, "delay": 2.0, "arm_stiffness": 100.0}
    text = preset_toml(values, header="calibrated on the training half")
    assert text.startswith("# calibrated")
    cfg = apply_overrides(ExperimentConfig(), tomllib.loads(text))
    assert cfg.sea.gear.efficiency == 0.7 and cfg.loop.delay_samples == 2
    assert cfg.operator.arm.stiffness_nm_per_rad == 100.0
    with pytest.raises(InputError, match=r"gear_efficiency = 0\.9"):
        preset_toml({"gear_efficiency": 0.9})


def test_evaluate_runs_the_section_45_experiments_on_the_kernel() -> None:
    # the cheapest task (two 0.1 Hz sine periods): the wearer's stiffness moves the error
    task = Task(ExperimentId.TORQUE_TRACKING, 3, V)
    base = apply_overrides(ExperimentConfig.quick(), {"gait.tracking_periods": 1})
    lo = evaluate({"knee_compliant_stiffness": 1.0}, base, tasks=[task])
    hi = evaluate({"knee_compliant_stiffness": 30.0}, base, tasks=[task])
    rid = "torque_tracking.compliant.rms_error.as_built"
    assert lo[rid] is not None and hi[rid] is not None
    assert lo[rid] != hi[rid]
    assert lo["torque_tracking.resisting.rms_error.as_built"] == pytest.approx(
        hi["torque_tracking.resisting.rms_error.as_built"]
    )
    assert len(UNPUBLISHED) == 16


def test_the_search_starts_the_fit_from_its_best_point() -> None:
    res = calibrate(_stand_in, V, delays=None, search=16, max_iterations=3)
    (s,) = res.settings["search_costs"]
    assert s["n"] == 16
    assert res.cost <= min(s["best"], s["start"]) + 1e-12
    assert res.n_evaluations >= 17
