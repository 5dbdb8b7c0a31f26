"""μ of the SEA loop (synthesis.structured) against the exact sampled loop: the model's loop
gain is the exact one's, and what μ guarantees for one parameter holds in the exact loop."""

from __future__ import annotations

import dataclasses
import functools
import math

import pytest

from kneesea.model.params import paper_control_loop
from kneesea.synthesis.baselines import tune_pi
from kneesea.synthesis.controllers import ControllerKind, TorqueController, from_design
from kneesea.synthesis.general_loop import is_stable
from kneesea.synthesis.structured import UncertaintyRadii, structured_mu


@functools.cache
def _pi() -> TorqueController:
    return from_design(tune_pi(3), ControllerKind.PI, paper_control_loop())


def test_the_model_is_the_exact_sampled_loop_near_crossover():
    r = structured_mu(_pi(), UncertaintyRadii(0.2, 0.2, 0.3, 0.3, 1.0), points=60)
    assert r.nominal_stable and r.model_error < 0.05
    assert 0.0 < r.peak_lower <= r.peak_upper * (1 + 1e-9)
    assert r.guaranteed == (r.peak_upper < 1.0) and r.stability_margin == 1.0 / r.peak_upper


def test_no_uncertainty_no_mu():
    r = structured_mu(_pi(), UncertaintyRadii(0.0, 0.0, 0.0, 0.0, 0.0), points=20)
    assert r.peak_upper == 0.0 and r.guaranteed and math.isinf(r.stability_margin)


def test_what_mu_guarantees_for_the_spring_holds_in_the_exact_loop():
    """k_s alone: stable in the exact sampled loop at 1 ± 0.99 r/μ; μ is not far off either —
    the exact loop is unstable by twice that."""
    pi, r_k = _pi(), 0.9
    mu = structured_mu(pi, UncertaintyRadii(r_k, 0.0, 0.0, 0.0, 0.0), points=80).peak_upper
    p = pi.plant_params

    def stable(factor: float) -> bool:
        k = p.spring_stiffness_nm_per_rad * factor
        return is_stable(
            pi.controller, dataclasses.replace(p, spring_stiffness_nm_per_rad=k), pi.loop
        )

    guaranteed = r_k / mu
    assert stable(1 - 0.99 * guaranteed) and stable(1 + 0.99 * guaranteed)
    assert not stable(1 + 2.0 * guaranteed)


def test_the_delay_alone_is_one_complex_block_and_its_guarantee_holds():
    """The delay alone: μ of a 1 × 1 complex block is exact (lower = upper); the extra delay it
    guarantees, 1/μ samples, keeps the exact loop stable."""
    pi = _pi()
    r = structured_mu(pi, UncertaintyRadii(0.0, 0.0, 0.0, 0.0, 1.0), points=80)
    assert r.peak_lower == pytest.approx(r.peak_upper, rel=1e-6)
    extra = math.floor(1.0 / r.peak_upper)
    assert extra >= 1
    longer = dataclasses.replace(pi.loop, delay_samples=pi.loop.delay_samples + extra)
    assert is_stable(pi.controller, pi.plant_params, longer)
