"""The named gaps to the paper (issue 13 item 4): each mechanism checked on the model."""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable, Mapping
from typing import Any

import pytest

from kneesea.experiments.config import ExperimentConfig, apply_overrides
from kneesea.experiments.gaps import (
    MAX_REGIME_EXPONENT,
    TorqueTrend,
    allowed_lag_deg,
    gamma_readings,
    stance_oscillation,
    stiffness_gaps,
)
from kneesea.experiments.impedance_control import run_damping_control, run_stiffness_control
from kneesea.experiments.loops import LoopDesign
from kneesea.experiments.records import ResultRecord
from kneesea.experiments.registry import RESULTS, LoopVariant
from kneesea.experiments.walking import run_variable_impedance
from kneesea.synthesis.design import synthesize
from kneesea.synthesis.weights import PAPER_GAMMA

Designs = Mapping[tuple[int, LoopVariant], LoopDesign]


@pytest.fixture(scope="module")
def quick() -> ExperimentConfig:
    # the operator's record halved: the bandwidths below 1 Hz need no more here; the
    # mechanisms of the simulated orthosis, on the kernel (no supervisor in the way)
    return apply_overrides(
        ExperimentConfig.quick(), {"operator.duration_s": 30.0, "engine": "kernel"}
    )


@pytest.fixture(scope="module")
def designs(
    quick: ExperimentConfig, designs_on_demand: Callable[[ExperimentConfig], Any]
) -> Designs:
    return designs_on_demand(quick)  # make_designs' loops, each made when first used


def _paper_records(intrinsic_damping: float) -> list[ResultRecord]:
    """The paper's numbers as records, with the paper's b_int for every spring."""
    return [
        ResultRecord.from_spec(s, intrinsic_damping if "intrinsic" in s.id else s.paper, "")
        for s in RESULTS
    ]


def test_no_regime_of_the_loop_scales_the_torque_bandwidth_like_the_paper(
    designs: Designs, quick: ExperimentConfig
) -> None:
    ks = tuple(quick.spring(n).model_stiffness_nm_per_rad for n in (1, 2, 3))
    linear = tuple(designs[(n, LoopVariant.AS_BUILT)].predicted_bandwidth_hz for n in (1, 2, 3))
    cap = tuple(math.sqrt(k) for k in ks)  # the current cap's law, any constant
    trend = TorqueTrend(ks, (6.8, 8.5, 9.6), (math.nan,) * 3, linear, cap)
    p = trend.exponents
    assert p["current limit cap"] == pytest.approx(0.5)
    assert 0.0 < p["linear loop (as built)"] < MAX_REGIME_EXPONENT
    assert p["paper"] > 1.4 * MAX_REGIME_EXPONENT  # 6.8 → 9.6 Hz over 84 → 105 N m/rad


def test_table5_is_what_a_lag_free_torque_loop_renders(
    designs: Designs, quick: ExperimentConfig
) -> None:
    gaps = stiffness_gaps(_paper_records(3.0), designs, quick)
    assert len(gaps) == 9
    ideal = [abs(g.ideal_torque_loop_hz / g.paper_hz - 1) for g in gaps]
    one_line = [abs(g.one_line_hz / g.paper_hz - 1) for g in gaps]
    linear = [g.linear_hz / g.paper_hz for g in gaps if math.isfinite(g.linear_hz)]
    assert statistics.median(ideal) < 0.2 and statistics.median(one_line) < 0.2
    assert statistics.median(linear) > 1.2  # the whole loop departs later
    for g in gaps:
        assert g.lag_deg > 0 and g.lag_damping_nm_s_per_rad > 0
        assert g.linear_hz > g.ideal_torque_loop_hz  # the lag is what moves the departure up
    # with b_int = 3, the paper's numbers leave less lag than the loop has (8 of 9), and at
    # the median entry they ask for phase lead
    assert sum(g.allowed_lag_deg < g.lag_deg for g in gaps) >= 8
    assert statistics.median(g.allowed_lag_deg for g in gaps) < 0


def test_allowed_lag_closed_form() -> None:
    # at the one-line departure ωb = k_v: no lag; departure later than that: lag allowed
    assert allowed_lag_deg(60.0, 3.0, 60.0 / (2 * math.pi * 3.0)) == pytest.approx(0.0, abs=1e-9)
    assert allowed_lag_deg(60.0, 3.0, 4.0) > 0 > allowed_lag_deg(60.0, 3.0, 2.5)


def test_stiffness_bandwidths_are_linear_not_saturation(
    designs: Designs, quick: ExperimentConfig
) -> None:
    design = designs[(3, LoopVariant.AS_BUILT)]
    base = run_stiffness_control(quick, 3, LoopVariant.AS_BUILT, design).values
    changed = apply_overrides(quick, {"sim.current_limit": False, "loop.delay_samples": 0})
    other = run_stiffness_control(changed, 3, LoopVariant.AS_BUILT, design).values
    for kv in (10, 30):
        rid = f"stiffness_bandwidth.spring3.kv{kv}.as_built"
        a, b = base[rid], other[rid]
        assert a is not None and b is not None
        assert b == pytest.approx(a, rel=0.05)


def test_negative_intrinsic_damping_as_designed_is_the_current_limit(
    designs: Designs, quick: ExperimentConfig
) -> None:
    design = designs[(3, LoopVariant.AS_DESIGNED)]
    rid = "intrinsic_damping.spring3.as_designed"
    limited = run_damping_control(quick, 3, LoopVariant.AS_DESIGNED, design)
    free = run_damping_control(
        apply_overrides(quick, {"sim.current_limit": False}), 3, LoopVariant.AS_DESIGNED, design
    )
    b_limited, b_free = limited.values[rid], free.values[rid]
    assert b_limited is not None and b_free is not None
    assert b_limited < 0 < b_free
    assert b_free == pytest.approx(design.intrinsic_damping_nm_s_per_rad, rel=0.25)


def test_gamma_of_no_reading_is_the_papers_and_the_shift_does_not_move_it() -> None:
    gammas = [g.gamma for g in gamma_readings(1)]
    assert len(gammas) == 8 and min(abs(g / PAPER_GAMMA - 1) for g in gammas) > 0.15
    shifts = [synthesize(1, integrator_shift_rad_s=s).gamma for s in (1e-3, 1e-1, 1.0)]
    assert max(shifts) == pytest.approx(min(shifts), rel=1e-3)


def test_fig21_stance_oscillation_and_swing_are_the_passive_wearer(
    designs: Designs, quick: ExperimentConfig
) -> None:
    design = designs[(3, LoopVariant.AS_BUILT)]
    c = quick.people.compliant
    w = quick.people.walking
    passive = stance_oscillation(
        design,
        quick,
        wearer_stiffness_nm_per_rad=c.stiffness_nm_per_rad,
        wearer_damping_nm_s_per_rad=c.damping_nm_s_per_rad,
    )
    walking = stance_oscillation(
        design,
        quick,
        wearer_stiffness_nm_per_rad=w.stiffness_nm_per_rad,
        wearer_damping_nm_s_per_rad=w.damping_nm_s_per_rad,
    )
    assert 2.0 < passive.natural_frequency_hz < 3.5 and passive.damping_ratio < 0.15
    assert passive.rendered_damping_nm_s_per_rad < 3.0  # the lag takes most of b_int at K1
    assert walking.damping_ratio > 2 * passive.damping_ratio
    overrides = {
        "people.compliant.stiffness_nm_per_rad": w.stiffness_nm_per_rad,
        "people.compliant.damping_nm_s_per_rad": w.damping_nm_s_per_rad,
    }
    a = run_variable_impedance(quick, LoopVariant.AS_BUILT, design).values
    b = run_variable_impedance(apply_overrides(quick, overrides), LoopVariant.AS_BUILT, design)
    for phase in ("stance", "swing"):
        rid = f"variable_impedance.free.{phase}.rms_error.as_built"
        va, vb = a[rid], b.values[rid]
        assert va is not None and vb is not None and vb < 0.5 * va
