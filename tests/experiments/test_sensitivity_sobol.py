"""Sobol indices (SALib) on models whose indices are known in closed form (a linear model, a
pure interaction, Ishigami), what a run not determined costs, which parameters a screening
says enter a number, numbers nothing enters, and the merging of analyses made in pieces."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pytest

from kneesea.experiments.registry import ExperimentId, LoopVariant
from kneesea.experiments.sensitivity import (
    MorrisSettings,
    SensitivityResult,
    SobolBasis,
    SobolOutput,
    SobolSettings,
    entering_parameters,
    merge_sobol,
    run_morris,
    run_sobol,
    sobol_by_experiment,
    sobol_groups,
    sobol_key,
)
from kneesea.experiments.unpublished import unpublished
from kneesea.model.validation import InputError

A, B, C = unpublished("gear_efficiency"), unpublished("gear_friction"), unpublished("delay")
D = unpublished("arm_stiffness")  # continuous (the delay is a whole number of samples)


def _model(v: Mapping[str, float]) -> dict[str, float | None]:
    a, b = A.to_unit(v["gear_efficiency"]), B.to_unit(v["gear_friction"])
    return {
        "lin": 3 * a + b,  # uniform inputs: S_a = 9/10, S_b = 1/10, no interaction
        "prod": (a - 0.5) * (b - 0.5),  # pure interaction: S1 = 0, ST = 1 for both
        "const": 2.0,
        "gap": None if a > 0.9 else a,
        "rare": None if a > 0.999 else a,
    }


def test_sobol_indices_match_the_closed_form() -> None:
    outs, run = run_sobol(_model, SobolSettings(base_samples=2048, seed=4), parameters=(A, B))
    by = {o.id: o for o in outs}
    lin = by["lin"]
    assert lin.s1 == pytest.approx((0.9, 0.1), abs=0.03)
    assert lin.st == pytest.approx((0.9, 0.1), abs=0.03)
    assert all(0 < c < 0.05 for c in lin.s1_conf + lin.st_conf)
    assert lin.ranked() == ("gear_efficiency", "gear_friction")
    prod = by["prod"]
    assert prod.s1 == pytest.approx((0.0, 0.0), abs=0.05)
    assert prod.st == pytest.approx((1.0, 1.0), abs=0.1)
    # nothing to apportion: no indices, the range only
    assert by["const"].st == () and by["const"].low == by["const"].high == 2.0
    assert by["gap"].st == () and by["gap"].n_missing > 0
    # a few base samples with a run not determined are left out, not the number
    rare = by["rare"]
    assert 1 <= rare.n_dropped <= 0.1 * 2048 and rare.n_missing >= rare.n_dropped
    assert rare.st == pytest.approx((1.0, 0.0), abs=0.03)
    assert run.unit_points.shape == (2048 * 4, 2) and lin.n_runs == 2048 * 4
    assert SobolOutput.from_dict(lin.to_dict()) == lin


def test_base_samples_must_be_a_power_of_two() -> None:
    with pytest.raises(InputError, match="power of two"):
        SobolSettings(base_samples=48)


def test_entering_parameters_are_those_with_a_nonzero_effect() -> None:
    def model(v: Mapping[str, float]) -> dict[str, float | None]:
        out = _model(v)
        return {
            "torque_bandwidth.spring1.as_built": out["lin"],
            "hinf_gamma.spring1": 0.105,
            # not determined at some points: gets its experiment's parameters
            "damping_bandwidth.spring1.bv5.as_built": None if v["delay"] > 1 else 1.0,
            "intrinsic_damping.spring1.as_built": 1 + A.to_unit(v["gear_efficiency"]),
        }

    scr = run_morris(model, MorrisSettings(trajectories=4, seed=2), parameters=(A, B, C))
    assert entering_parameters(scr, ["torque_bandwidth.spring1.as_built"]) == (
        "gear_efficiency",
        "gear_friction",
    )
    assert entering_parameters(scr, ["hinf_gamma.spring1"]) == ()
    assert entering_parameters(scr, ["damping_bandwidth.spring1.bv5.as_built"]) == (
        "gear_efficiency",
    )


def _ishigami(v: Mapping[str, float]) -> dict[str, float | None]:
    import math

    x1, x2, x3 = (-math.pi + 2 * math.pi * p.to_unit(v[p.name]) for p in (A, B, D))
    return {"y": math.sin(x1) + 7 * math.sin(x2) ** 2 + 0.1 * x3**4 * math.sin(x1)}


def test_sobol_indices_of_the_ishigami_function_match_its_closed_form() -> None:
    import math

    # Ishigami & Homma (a = 7, b = 0.1): V = a²/8 + bπ⁴/5 + b²π⁸/18 + 1/2
    a, b = 7.0, 0.1
    v = a**2 / 8 + b * math.pi**4 / 5 + b**2 * math.pi**8 / 18 + 0.5
    v1 = 0.5 * (1 + b * math.pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * math.pi**8 * (1 / 18 - 1 / 50)
    (out,), _ = run_sobol(_ishigami, SobolSettings(base_samples=4096, seed=3), parameters=(A, B, D))
    assert out.basis is SobolBasis.ESTIMATED
    assert out.s1 == pytest.approx((v1 / v, v2 / v, 0.0), abs=0.04)
    assert out.st == pytest.approx(((v1 + v13) / v, v2 / v, v13 / v), abs=0.04)


def test_a_run_not_determined_costs_only_the_index_it_belongs_to() -> None:
    from kneesea.experiments.sensitivity import saltelli_indices, sobol_points

    settings = SobolSettings(base_samples=1024, seed=5)
    X = sobol_points(settings, (A, B))
    y = 3 * X[:, 0] + X[:, 1]  # S = 0.9, 0.1
    full = saltelli_indices(y, 2, resamples=50, seed=1)
    # runs AB_2 (the third of each block of four) of 50 base samples not determined
    holes = y.copy()
    holes[2 : 4 * 50 : 4] = np.nan
    part = saltelli_indices(holes, 2, resamples=50, seed=1)
    assert full.dropped == (0, 0) and part.dropped == (0, 50)
    # index 1 keeps every base sample (only the standardisation moves, by the holes)
    assert (part.s1[0], part.st[0]) == pytest.approx((full.s1[0], full.st[0]), rel=1e-6)
    assert part.st == pytest.approx((0.9, 0.1), abs=0.03)
    assert part.s1 == pytest.approx((0.9, 0.1), abs=0.03)


def test_where_a_number_is_often_not_determined_the_indices_say_what_decides_it() -> None:
    outs, _ = run_sobol(_model, SobolSettings(base_samples=2048, seed=4), parameters=(A, B))
    gap = next(o for o in outs if o.id == "gap")  # determined iff a ≤ 0.9: a alone decides
    assert gap.basis is SobolBasis.NOT_DETERMINED and gap.st == ()
    assert gap.n_dropped > 0.1 * 2048
    assert gap.determined_share == pytest.approx(0.9, abs=0.02)
    assert gap.determined_st == pytest.approx((1.0, 0.0), abs=0.05)
    assert gap.determined_s1 == pytest.approx((1.0, 0.0), abs=0.1)
    lin = next(o for o in outs if o.id == "lin")
    assert lin.determined_st == () and lin.determined_share == 1.0
    assert SobolOutput.from_dict(gap.to_dict()) == gap
    const = next(o for o in outs if o.id == "const")
    assert const.basis is SobolBasis.CONSTANT


def _gamma_screening() -> SensitivityResult:
    def model(v: Mapping[str, float]) -> dict[str, float | None]:
        return {f"hinf_gamma.spring{n}": 0.1 + 0.001 * n for n in (1, 2, 3)} | {
            "torque_tracking.resisting.rms_error.as_built": v["delay"]
        }

    return run_morris(model, MorrisSettings(trajectories=4, seed=2), parameters=(A, B, C))


def test_numbers_nothing_enters_are_listed_with_indices_zero_by_construction() -> None:
    scr = _gamma_screening()
    saved: list[dict[str, object]] = []
    doc = sobol_by_experiment(
        scr,
        SobolSettings(base_samples=4),
        experiments=(ExperimentId.HINF_SYNTHESIS,),
        on_entry=saved.append,
    )
    (entry,) = doc["experiments"]
    assert entry["experiment"] == "hinf_synthesis" and entry["variant"] is None
    assert entry["runs"] == 0 and "by construction" in entry["note"]
    outs = [SobolOutput.from_dict(o) for o in doc["outputs"]]
    assert [o.id for o in outs] == [f"hinf_gamma.spring{n}" for n in (1, 2, 3)]
    for o in outs:
        assert o.basis is SobolBasis.NOTHING_ENTERS and o.names == scr.parameters
        assert o.s1 == o.st == (0.0, 0.0, 0.0) and o.n_runs == 0
    assert len(saved) == 1 and saved[0]["outputs"] == doc["outputs"]
    assert sobol_groups((LoopVariant.AS_BUILT,), (ExperimentId.HINF_SYNTHESIS,)) == {
        ("hinf_synthesis", None): ("hinf_gamma.spring1", "hinf_gamma.spring2", "hinf_gamma.spring3")
    }


def _doc(entries: list[tuple[str, str | None, int, float]], quick: bool = True) -> dict:
    """A Sobol document: per (experiment, variant, N, value of its numbers' S1) an entry."""
    doc: dict = {"settings": SobolSettings(quick=quick).to_dict(), "experiments": [], "outputs": []}
    for exp, variant, n, s in entries:
        doc["experiments"].append(
            {"experiment": exp, "variant": variant, "N": n, "runs": 3 * n, "elapsed_s": 1.0}
        )
        ids = sobol_groups()[(exp, variant)]
        doc["outputs"] += [{"id": i, "S1": [s]} for i in ids]
    return doc


def test_merging_keeps_every_analysis_and_the_newest_of_each() -> None:
    base = _doc([("torque_tracking", "as_built", 8, 0.1), ("hinf_synthesis", None, 8, 0.0)])
    new = _doc(
        [("torque_tracking", "as_designed", 16, 0.3), ("torque_tracking", "as_built", 32, 0.2)]
    )
    m = merge_sobol(base, new)
    keys = [sobol_key(e) for e in m["experiments"]]
    # registry order: γ first, then the variants of each experiment as the registry has them
    assert sorted(keys, key=list(sobol_groups()).index) == keys
    assert set(keys) == {
        ("hinf_synthesis", None),
        ("torque_tracking", "as_built"),
        ("torque_tracking", "as_designed"),
    }
    by = {sobol_key(e): e for e in m["experiments"]}
    assert by[("torque_tracking", "as_built")]["N"] == 32
    s1 = {o["id"]: o["S1"][0] for o in m["outputs"]}
    assert s1["torque_tracking.resisting.rms_error.as_built"] == 0.2
    assert s1["torque_tracking.resisting.rms_error.as_designed"] == 0.3
    assert s1["hinf_gamma.spring1"] == 0.0
    assert len(m["outputs"]) == len(set(s1)) == 3 + 2 + 2
    assert m["elapsed_s"] == 3.0 and m["settings"]["base_samples"] == [8, 16, 32]
    assert m["settings"]["variants"] == ["as_designed", "as_built"]
    assert merge_sobol(None, new)["experiments"] == merge_sobol(new, new)["experiments"]
    with pytest.raises(InputError, match="--full"):
        merge_sobol(base, _doc([("torque_tracking", "as_built", 8, 0.1)], quick=False))
