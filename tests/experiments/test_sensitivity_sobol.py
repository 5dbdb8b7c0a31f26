"""Sobol indices (SALib) on models whose indices are known in closed form, and which
parameters a screening says enter a number."""

from __future__ import annotations

from collections.abc import Mapping

import pytest

from kneesea.experiments.sensitivity import (
    MorrisSettings,
    SobolOutput,
    SobolSettings,
    entering_parameters,
    run_morris,
    run_sobol,
)
from kneesea.experiments.unpublished import unpublished
from kneesea.model.validation import InputError

A, B, C = unpublished("gear_efficiency"), unpublished("gear_friction"), unpublished("delay")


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
