"""The experiments on the simulator against closed forms and the linear analysis.

These are the checks that the numbers of the report come out of the physics: each experiment's
identification on the simulator is compared with an independent computation — Table 2's
springs and backlash that the simulator was built with, the linear sampled loop of
:mod:`kneesea.synthesis`, and the linear impedance loop of :mod:`kneesea.experiments.loops`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import pytest

from kneesea.experiments.config import ExperimentConfig, apply_overrides
from kneesea.experiments.impedance_control import run_stiffness_control
from kneesea.experiments.loops import (
    LoopDesign,
    linear_impedance_response,
    predicted_intrinsic_damping,
    predicted_stiffness_departure_hz,
)
from kneesea.experiments.registry import LoopVariant
from kneesea.experiments.spring_characterisation import (
    one_pulse_backlash,
    run_spring_characterisation,
)
from kneesea.experiments.torque_bandwidth import chirp_response, large_torque_limit_hz
from kneesea.experiments.walking import run_zero_torque_walking
from kneesea.sim import SimOptions


@pytest.fixture(scope="module")
def quick() -> ExperimentConfig:
    # the experiments' physics, on the kernel (the runtime engine: tests/experiments/test_engine.py)
    return apply_overrides(ExperimentConfig.quick(), {"engine": "kernel"})


@pytest.fixture(scope="module")
def designs(
    quick: ExperimentConfig, designs_on_demand: Callable[[ExperimentConfig], Any]
) -> Mapping[tuple[int, LoopVariant], LoopDesign]:
    return designs_on_demand(quick)  # make_designs' loops, each made when first used


def test_spring_regression_recovers_table_2_and_the_backlash(quick: ExperimentConfig) -> None:
    o = run_spring_characterisation(quick, 1)
    assert o.values["spring_stiffness.spring1.extension"] == pytest.approx(82.0, rel=2e-3)
    assert o.values["spring_stiffness.spring1.compression"] == pytest.approx(85.0, rel=2e-3)
    assert o.values["backlash.spring1.regression"] == pytest.approx(0.0044, rel=0.03)
    # A different simulated spring is recovered too: the procedure measures, it does not copy.
    cfg = apply_overrides(
        quick, {"spring1.stiffness_extension_nm_per_rad": 70.0, "sea.gear.backlash_rad": 0.002}
    )
    o2 = run_spring_characterisation(cfg, 1)
    assert o2.values["spring_stiffness.spring1.extension"] == pytest.approx(70.0, rel=2e-3)
    assert o2.values["backlash.spring1.regression"] == pytest.approx(0.002, rel=0.05)


def test_one_pulse_probe_measures_the_full_play(quick: ExperimentConfig) -> None:
    full, series = one_pulse_backlash(quick, 3)
    # The estimate includes up to one output count's residual; at the 2000-count encoder and
    # a slow probe it is within 5 % of 2 × 0.0044 rad.
    assert full == pytest.approx(2 * 0.0044, rel=0.05)
    k1, k2 = series["event_index"].astype(int)
    assert k2 > k1


def test_torque_bandwidth_on_the_linear_simulator_matches_the_linear_sampled_loop(
    quick: ExperimentConfig, designs: dict[tuple[int, LoopVariant], LoopDesign]
) -> None:
    """Identification of the simulated chirp test = synthesis' analysis, when both are linear."""
    cfg = dataclasses.replace(
        quick,
        sim=SimOptions.linear(),
        torque_frf=dataclasses.replace(quick.torque_frf, segment_length=1024),
    )
    from kneesea.control.torque_estimation import LinearSpring

    d = designs[(3, LoopVariant.AS_BUILT)]
    linear_loop = dataclasses.replace(
        d.torque_loop, estimator=LinearSpring(stiffness_nm_per_rad=105.0)
    )
    _, _, bw = chirp_response(
        cfg, 3, dataclasses.replace(d, torque_loop=linear_loop), amplitude_scale=0.1
    )
    assert bw.frequency_hz == pytest.approx(d.predicted_bandwidth_hz, rel=0.03)


def test_large_torque_limit_closed_form() -> None:
    # τ_max = τ (J ω²/k − 1) at ω of the limit.
    f = large_torque_limit_hz(5.0, 105.0, 0.47, 24.75)
    w = 2 * np.pi * f
    assert 5.0 / np.sqrt(2) * (0.47 * w**2 / 105.0 - 1.0) == pytest.approx(24.75)


def test_stiffness_control_matches_the_linear_impedance_loop(
    quick: ExperimentConfig, designs: dict[tuple[int, LoopVariant], LoopDesign]
) -> None:
    d = designs[(3, LoopVariant.AS_BUILT)]
    o = run_stiffness_control(quick, 3, LoopVariant.AS_BUILT, d)
    preds = dict(zip((10, 30, 60), o.data["predicted_bandwidth_hz"], strict=True))
    for kv in (10, 30):
        got = o.values[f"stiffness_bandwidth.spring3.kv{kv}.as_built"]
        assert got == pytest.approx(preds[kv], rel=0.2), kv
    # k_v = 60 departs near the operator's 8 Hz band edge: the quick record does not resolve
    # the crossing, and says so (NOT_DETERMINED_QUICK in test_reproduce_cli.py lists it).
    rid = "stiffness_bandwidth.spring3.kv60.as_built"
    assert o.values[rid] is None
    assert "within the 95 % random error of |H| up to the last usable bin" in o.explanations[rid]
    # Larger k_v, larger bandwidth (section 4.4.2).
    assert preds[10] < preds[30] < preds[60]


def test_intrinsic_damping_formula_and_linear_response(
    quick: ExperimentConfig, designs: dict[tuple[int, LoopVariant], LoopDesign]
) -> None:
    d = designs[(3, LoopVariant.AS_BUILT)]
    b = predicted_intrinsic_damping(d.torque_loop, d.velocity_unit_gain)
    # T_k of the linear loop at low frequency: k_v + jω b_int.
    f = np.array([0.05, 0.1, 0.2])
    tk = linear_impedance_response(
        d,
        quick.sea_with(3).linear(),
        dataclasses.replace(quick.loop, velocity_unit=LoopVariant.AS_BUILT.velocity_unit),
        f,
        stiffness_nm_per_rad=30.0,
    )
    # (within 6 %: below 0.2 Hz the published K rolls off — its pole near 0.11 Hz — which adds
    # a little stiffness to k_v)
    np.testing.assert_allclose(np.abs(tk.real), 30.0, rtol=0.06)
    # With k_v = 0 the loop renders the intrinsic damping alone: Im(τ/θ)/ω = b_int.
    t0 = linear_impedance_response(
        d,
        quick.sea_with(3).linear(),
        dataclasses.replace(quick.loop, velocity_unit=LoopVariant.AS_BUILT.velocity_unit),
        np.array([0.5, 1.0]),
    )
    np.testing.assert_allclose(np.abs(t0.imag) / (2 * np.pi * np.array([0.5, 1.0])), b, rtol=0.05)
    assert predicted_stiffness_departure_hz(30.0, b) == pytest.approx(
        30.0 * np.sqrt(10**0.3 - 1) / (2 * np.pi * b)
    )
    # The as-built reading: g_u = 2π/60 raises the damping by 60/2π against the same K.
    assert predicted_intrinsic_damping(d.torque_loop, 1.0) == pytest.approx(
        b * LoopVariant.AS_BUILT.velocity_unit.loop_gain
    )


def test_zero_torque_walk_shows_the_intrinsic_damping(
    quick: ExperimentConfig, designs: dict[tuple[int, LoopVariant], LoopDesign]
) -> None:
    for v in LoopVariant:
        d = designs[(3, v)]
        o = run_zero_torque_walking(quick, v, d)
        slope = o.values[f"zero_torque_walking.damping.{v.value}"]
        assert slope == pytest.approx(d.intrinsic_damping_nm_s_per_rad, rel=0.25), v
