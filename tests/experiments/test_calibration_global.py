"""The global joint calibration (differential evolution) on stand-in models with known
answers: it recovers a hidden point from the training half only, over a piecewise cost a
gradient fit cannot use, records its trace and says whether its criterion was met."""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from pathlib import Path

import pytest

from kneesea.experiments.calibration import (
    Half,
    calibrate_global,
    ids_of,
    load_calibration,
)
from kneesea.experiments.registry import LoopVariant, result_spec
from kneesea.experiments.unpublished import unpublished

V = LoopVariant.AS_BUILT
EFF, PEAK = unpublished("gear_efficiency"), unpublished("peak_current")


_TRAIN = {rid: result_spec(rid).paper for rid in ids_of(Half.TRAINING, V)}
_HELD = {rid: result_spec(rid).paper for rid in ids_of(Half.HELD_OUT, V)}


def _step(u: float) -> float:
    return math.floor(u * 20) / 20


def _stand_in(values: Mapping[str, float]) -> dict[str, float | None]:
    """Training numbers = paper × a staircase (piecewise constant: zero gradient almost
    everywhere): the torque bandwidths in the efficiency, the damping numbers in the peak
    current, both × (1 + 0.05 delay); the paper's on the steps u ∈ [0.55, 0.6) of the
    efficiency and [0.5, 0.55) of the peak current, at delay 0. Held out: paper × 1.3."""
    e = _step(EFF.to_unit(values["gear_efficiency"]))
    p = _step(PEAK.to_unit(values["peak_current"]))
    d = 1 + 0.05 * values.get("delay", 1.0)
    out: dict[str, float | None] = {}
    for rid, paper in _TRAIN.items():
        assert paper is not None
        f = 1 + (e - 0.55) if rid.startswith("torque_bandwidth") else 1 + 0.5 * (p - 0.5)
        out[rid] = paper * f * d
    for rid, paper in _HELD.items():
        assert paper is not None
        out[rid] = paper * 1.3
    return out


def test_differential_evolution_finds_the_hidden_point_of_a_staircase(tmp_path: Path) -> None:
    seen: list[dict[str, float]] = []

    def model(values: Mapping[str, float]) -> dict[str, float | None]:
        seen.append(dict(values))
        out = _stand_in(values)
        for rid in _HELD:  # the fit must never use these
            out[rid] = math.nan
        return out

    res = calibrate_global(
        model,
        V,
        parameters=("gear_efficiency", "peak_current"),
        delays=(0, 2),
        population=6,
        generations=80,
        tol=0.01,
        seed=3,
        full_model=_stand_in,
    )
    # on the step of the staircase that holds the hidden point (1/20 of each range)
    assert _step(EFF.to_unit(res.values["gear_efficiency"])) == pytest.approx(0.55)
    assert _step(PEAK.to_unit(res.values["peak_current"])) == pytest.approx(0.5)
    assert res.values["delay"] == 0.0
    assert res.within(Half.TRAINING) == len(res.half(Half.TRAINING))
    assert all(r.calibrated == pytest.approx(1.3 * r.paper) for r in res.half(Half.HELD_OUT))
    s = res.settings
    assert s["converged"] is True and s["generations_run"] < 80
    trace = s["trace"]
    assert len(trace) == s["generations_run"]
    best = [t["best"] for t in trace]
    assert all(b2 <= b1 + 1e-15 for b1, b2 in itertools.pairwise(best))
    assert trace[-1]["spread"] <= 0.01
    assert res.cost == pytest.approx(best[-1])
    # every run of the fit is an admissible point: delay whole, values within range
    assert all(p["delay"] in (0.0, 1.0, 2.0) for p in seen)
    assert all(EFF.low <= p["gear_efficiency"] <= EFF.high for p in seen)
    back = load_calibration(res.save(tmp_path / "c.json"))
    assert back.settings["trace"] == trace and back.values == res.values


def test_a_start_point_enters_the_population_and_a_short_run_says_not_converged() -> None:
    start = {"gear_efficiency": 0.7, "peak_current": 9.0, "delay": 2.0}
    first: list[dict[str, float]] = []

    def model(values: Mapping[str, float]) -> dict[str, float | None]:
        first.append(dict(values))
        return _stand_in(values)

    res = calibrate_global(
        model,
        V,
        parameters=("gear_efficiency", "peak_current"),
        population=4,
        generations=1,
        tol=1e-12,
        start=start,
    )
    assert first[0] == pytest.approx(start)
    assert res.settings["converged"] is False
    assert res.n_evaluations == 12 + 12 + 2  # initial population, one generation, both halves
