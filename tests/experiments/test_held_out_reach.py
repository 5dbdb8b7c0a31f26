"""The reach of a held-out number over the admissible box and the reason it misses, on
stand-in models whose reach is known in closed form, and end to end through
:func:`held_out_reach` (calibration + screening + classification)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import pytest

from kneesea.experiments.calibration import Half, calibrate_global, ids_of
from kneesea.experiments.reach import (
    TOLERANCE,
    Reach,
    Why,
    classify,
    held_out_reach,
    load_reach,
    reach,
    save_reach,
)
from kneesea.experiments.registry import LoopVariant, result_spec
from kneesea.experiments.sensitivity import MorrisSettings, run_morris
from kneesea.experiments.unpublished import default_values, unpublished

V = LoopVariant.AS_BUILT
EFF, FRIC, KNEE = (
    unpublished("gear_efficiency"),
    unpublished("gear_friction"),
    unpublished("knee_resisting_stiffness"),
)


def test_the_bound_of_a_linear_number_is_its_closed_form_end_and_names_the_parameter() -> None:
    # y = 1 + u_eff + 0.5 u_fric over the unit cube: reach [1, 2.5], both at their top end
    def model(v: Mapping[str, float]) -> dict[str, float | None]:
        return {"y": 1 + EFF.to_unit(v["gear_efficiency"]) + 0.5 * FRIC.to_unit(v["gear_friction"])}

    start = default_values()
    up = reach(model, "y", 4.0, parameters=(EFF, FRIC), start=start, search=8, local_runs=40)
    assert up.bound == pytest.approx(2.5, abs=1e-3)
    assert set(up.at_bound) == {"gear_efficiency", "gear_friction"}
    assert up.bound_relative == pytest.approx(-0.375, abs=1e-3) and not up.reachable
    assert up.sampled_low is not None and up.sampled_low >= 1.0 - 1e-12
    # a paper value inside the range is reached (within the tolerance)
    inside = reach(model, "y", 1.8, parameters=(EFF, FRIC), start=start, search=8, local_runs=40)
    assert inside.reachable and abs(inside.bound_relative or 1.0) < 0.01
    # a number nothing enters: its reach is the one value
    fixed = reach(lambda v: {"g": 0.105}, "g", 0.137, parameters=(), start=start)
    assert fixed.bound == fixed.sampled_high == 0.105 and not fixed.reachable


def test_classification_by_the_bound_the_unseen_reach_and_the_training_numbers() -> None:
    box_far = Reach("h", 2.0, 1.0, 1.2, {}, ("gear_efficiency",), 1.0, 1.2, 9, ("gear_efficiency",))
    box_near = Reach("h", 2.0, 1.0, 1.9, {}, (), 1.0, 1.9, 9, ("gear_efficiency",))
    t_cal, t_paper = {"t": 1.05}, {"t": 1.0}
    assert classify(1.0, 2.0, box_far, None, t_cal, t_cal, t_paper) == (Why.UNREACHABLE, {})
    why, broken = classify(1.0, 2.0, box_near, None, t_cal, {"t": 1.5}, t_paper)
    assert why is Why.TRADE_OFF and broken == {"t": pytest.approx(0.5)}
    seen_only = Reach("h", 2.0, 1.0, 2.0, {}, (), 1.0, 2.0, 9, ("knee_resisting_stiffness",))
    assert classify(1.0, 2.0, box_near, seen_only, t_cal, {"t": 1.5}, t_paper)[0] is Why.UNSEEN
    assert classify(1.9, 2.0, box_far, None, t_cal, t_cal, t_paper)[0] is Why.MET
    # reached, nothing the calibration met breaks: the training half does not decide it
    assert classify(1.0, 2.0, box_near, None, t_cal, {"t": 1.1}, t_paper) == (Why.COMPATIBLE, {})
    assert TOLERANCE == 0.2


_TRAIN = {rid: result_spec(rid).paper for rid in ids_of(Half.TRAINING, V)}
_HELD = ids_of(Half.HELD_OUT, V)
_GAMMA, _KV10, _TRACK = (
    "hinf_gamma.spring1",
    "stiffness_bandwidth.spring1.kv10.as_built",
    "torque_tracking.resisting.rms_error.as_built",
)


def _stand_in(v: Mapping[str, float]) -> dict[str, float | None]:
    """Training = paper × (1 + 0.5 (1 − u_eff)): met at the top efficiency. Held out:
    γ fixed at 0.105 (paper 0.137); Table 5 kv10 = paper × (1.5 − u_eff): reached only at
    u_eff ≈ 0.5, where the training numbers are 25 % off; the tracking error = paper ×
    (1 + u_knee): reached at the soft knee, which no training number sees; the other
    held-out numbers at the paper."""
    ue, uk = EFF.to_unit(v["gear_efficiency"]), KNEE.to_unit(v["knee_resisting_stiffness"])
    out: dict[str, float | None] = {}
    for rid, paper in _TRAIN.items():
        assert paper is not None
        out[rid] = paper * (1 + 0.5 * (1 - ue))
    for rid in _HELD:
        paper = result_spec(rid).paper
        assert paper is not None
        out[rid] = paper
    out[_GAMMA] = 0.105
    out[_KV10] = 0.6 * (1.5 - ue)
    out[_TRACK] = 0.1 * (1 + uk)
    return out


def _model_for(ids: Sequence[str]) -> object:
    return _stand_in


def test_held_out_reach_end_to_end_on_a_stand_in(tmp_path: Path) -> None:
    ps = (EFF, KNEE)
    screening = run_morris(_stand_in, MorrisSettings(trajectories=4, seed=1), parameters=ps)
    cal = calibrate_global(
        _stand_in,
        V,
        parameters=("gear_efficiency", "knee_resisting_stiffness"),
        delays=None,
        population=6,
        generations=30,
    )
    assert cal.within(Half.TRAINING) == len(_TRAIN)  # efficiency at its top
    reports = held_out_reach(cal, screening, search=8, local_runs=40, model_for=_model_for)
    by_id = {r.reach.id: r for r in reports}
    # only the misses are explained, each once
    assert set(by_id) == {_GAMMA, _KV10, _TRACK}
    g = by_id[_GAMMA]
    assert g.why is Why.UNREACHABLE and g.reach.parameters == () and g.reach.bound == 0.105
    k = by_id[_KV10]
    assert k.why is Why.TRADE_OFF and k.reach.reachable
    assert k.reach.parameters == ("gear_efficiency",)
    assert set(k.broken) == set(_TRAIN)  # every training number breaks at its point
    assert all(b is not None and b > TOLERANCE for b in k.broken.values())
    t = by_id[_TRACK]
    assert t.why is Why.UNSEEN and t.unseen is not None and t.unseen.reachable
    assert t.unseen.parameters == ("knee_resisting_stiffness",)
    # what the unseen number needs of the knee: u ≤ 0.2 of its log range, 50 × 10^0.2 = 79
    # N m/rad at most; on the 13-point grid the softest two, 50 and 50 × 10^(1/12)
    assert len(t.profile) == 13 and t.profile[0][0] == pytest.approx(KNEE.low)
    needed = t.needed()
    assert needed is not None
    assert needed[0] == pytest.approx(KNEE.low)
    assert needed[1] == pytest.approx(KNEE.low * 10 ** (2 / 12))
    assert not k.profile and not g.profile  # only an unseen number gets a profile
    back, meta = load_reach(save_reach(reports, tmp_path / "r.json", {"variant": "as_built"}))
    assert back == reports and meta["variant"] == "as_built"
