"""Why no admissible unpublished parameter brings Table 5 (a held-out half) to the paper.

T_k = k_v T(jω) + Z(jω) (kneesea.experiments.gaps): the torque loop's lag φ at a frequency
turns part of k_v into a negative damping, so the stiffness loop departs from k_v later than
the spring-damper |k_v + jω b_int| the paper's numbers follow. The lag belongs to the
published H∞ design on Table 3's plant; of the unpublished parameters only the PC→drive delay
enters the linear torque loop (the velocity filter does not act with b_v = 0, the operator
and the current limits are not in T), and the lag is least at delay 0. Even there, and with
the paper's own intrinsic damping of 3 N m s/rad, the lag at eight of Table 5's nine
frequencies exceeds what the paper's bandwidth allows (gaps.allowed_lag_deg).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from kneesea.experiments.common import loop_params
from kneesea.experiments.config import ExperimentConfig, apply_overrides
from kneesea.experiments.designs import make_design
from kneesea.experiments.gaps import allowed_lag_deg
from kneesea.experiments.loops import LoopDesign, linear_impedance_response
from kneesea.experiments.registry import LoopVariant, result_spec
from kneesea.experiments.unpublished import unpublished

V = LoopVariant.AS_BUILT
B_PAPER = 3.0  # N m s/rad, section 4.4.1


@functools.cache
def _design(cfg: ExperimentConfig, spring: int) -> LoopDesign:
    return make_design(cfg, spring, V)


def _lag_deg(cfg: ExperimentConfig, spring: int, kv: float, f_hz: float) -> float:
    design = _design(cfg, spring)
    params, lp = cfg.sea_with(spring).linear(), loop_params(cfg, V)
    f = np.array([f_hz])
    z = -linear_impedance_response(design, params, lp, f)
    full = -linear_impedance_response(design, params, lp, f, stiffness_nm_per_rad=kv)
    t = complex(((full - z) / kv)[0])
    return -math.degrees(math.atan2(t.imag, t.real))


def test_the_torque_loop_lag_at_table5_exceeds_what_the_paper_allows_at_any_delay() -> None:
    delay = unpublished("delay")
    cfg = apply_overrides(ExperimentConfig(), {delay.path: int(delay.low)})  # the least lag
    exceeded = []
    for n in (1, 2, 3):
        for kv in (10.0, 30.0, 60.0):
            paper = result_spec(f"stiffness_bandwidth.spring{n}.kv{kv:g}.as_built").paper
            assert paper is not None
            lag = _lag_deg(cfg, n, kv, paper)
            assert lag > 0  # the torque loop lags at every Table 5 frequency
            exceeded.append(lag > allowed_lag_deg(kv, B_PAPER, paper))
    assert sum(exceeded) >= 8, exceeded
    # more delay, more lag: the admissible delays only make it worse
    hi = apply_overrides(ExperimentConfig(), {delay.path: int(delay.high)})
    assert _lag_deg(hi, 1, 60.0, 3.8) > _lag_deg(cfg, 1, 60.0, 3.8)
