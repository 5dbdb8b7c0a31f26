"""Baseline torque controller: a PI on the same velocity-source plant, same sampled margins.

K(s) = k_p (1 + ω_i/s) from torque error (N m) to motor-velocity command (rad/s), run as its
Tustin discretisation at the loop rate. Tuning rule (stated once, applied everywhere):

* ω_i = ω_c/5, with ω_c = g·k_p·G_mid the gain crossover of the integrator-like plant,
  G_mid = N k_s k_t k_p,v / (B_eq + k_t k_p,v N²) ≈ k_s/N its mid-frequency gain (N m per rad
  of motor angle) and g the drive's velocity-unit gain: the integral corner sits a factor 5
  below the crossover (≈ 11° of phase);
* k_p is the largest value, found by bisection on a log scale, for which the sampled loop
  (delay, drive unit, ZOH plant, 50 Hz filter) is stable and meets the
  :class:`~kneesea.synthesis.analysis.MarginTargets` — the same targets the sampled H∞
  procedure meets.

Examples
--------
>>> d = tune_pi(spring=3)
>>> d.kind.value, d.order, d.gamma is None
('pi', 1, True)
"""

from __future__ import annotations

import math

from kneesea.model.params import ControlLoopParams, SEALinearParams, paper_control_loop
from kneesea.synthesis.analysis import MarginTargets, analyse_sampled_controller
from kneesea.synthesis.design import plant_parameters
from kneesea.synthesis.discretise import DiscretisationMethod, discretise
from kneesea.synthesis.hinf import SynthesisError
from kneesea.synthesis.results import ControllerDesign, DesignKind, PIGains, pi_state_space

__all__ = ["INTEGRAL_CORNER_RATIO", "pi_gains", "plant_midband_gain", "tune_pi"]

INTEGRAL_CORNER_RATIO: float = 5.0
"""ω_c/ω_i of the tuning rule."""


def plant_midband_gain(params: SEALinearParams) -> float:
    """G_mid = N k_s k_t k_p / (B_eq + k_t k_p N²): eq. (14) ≈ G_mid/s between its poles."""
    p = params
    n, kt, kp = p.gear_ratio, p.torque_constant_nm_per_a, p.kp_a_s_per_rad
    return (
        n
        * p.spring_stiffness_nm_per_rad
        * kt
        * kp
        / (p.equivalent_damping_nm_s_per_rad + kt * kp * n**2)
    )


def pi_gains(kp: float, params: SEALinearParams, drive_gain: float = 1.0) -> PIGains:
    """The rule's gains for a proportional gain ``kp`` (rad/s per N m)."""
    wc = drive_gain * kp * plant_midband_gain(params)
    return PIGains(
        proportional_rad_s_per_nm=kp,
        integral_rad_s2_per_nm=kp * wc / INTEGRAL_CORNER_RATIO,
        rule=f"omega_i = omega_c/{INTEGRAL_CORNER_RATIO:g}; largest k_p meeting the sampled margins",
    )


def tune_pi(
    spring: int | None = 3,
    *,
    loop: ControlLoopParams | None = None,
    params: SEALinearParams | None = None,
    targets: MarginTargets | None = None,
    kp_range: tuple[float, float] = (1e-3, 1e5),
    iterations: int = 24,
    name: str | None = None,
) -> ControllerDesign:
    """The PI baseline for one spring and loop (see the module docstring for the rule).

    Raises
    ------
    kneesea.synthesis.hinf.SynthesisError
        If even the smallest k_p of ``kp_range`` misses the targets.
    """
    p = plant_parameters(spring, params)
    lp = loop if loop is not None else paper_control_loop()
    tg = targets if targets is not None else MarginTargets()
    g = lp.velocity_unit.loop_gain
    label = name or (
        f"PI baseline, {'custom plant' if params is not None else f'spring {spring}'}, "
        f"{lp.rate_hz:g} Hz"
    )

    def meets(kp: float) -> bool:
        k = discretise(pi_state_space(pi_gains(kp, p, g)), lp.sample_time_s)
        return tg.met_by(analyse_sampled_controller(k, p, lp))

    lo, hi = kp_range
    if not meets(lo):
        raise SynthesisError(f"PI: even k_p = {lo:g} misses {tg} at {lp.rate_hz:g} Hz")
    if meets(hi):
        lo = hi
    else:
        for _ in range(iterations):
            mid = math.sqrt(lo * hi)
            if meets(mid):
                lo = mid
            else:
                hi = mid
    gains = pi_gains(lo, p, g)
    k = discretise(pi_state_space(gains), lp.sample_time_s, DiscretisationMethod.TUSTIN)
    return ControllerDesign(
        name=label,
        kind=DesignKind.PI,
        spring=spring,
        plant_params=p,
        controller=k,
        pi=gains,
        loop=lp,
    )
