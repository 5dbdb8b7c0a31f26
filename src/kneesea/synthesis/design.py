"""Named torque-controller designs and the two H∞ procedures: "paper" and "sampled".

* :func:`synthesize` — the paper's procedure (section 4.3): continuous mixed-sensitivity H∞
  on eq. (14) with the Table 4 weights. Its loop crosses over near 60 Hz, which a 200 Hz
  loop with one sample of delay and the 50 Hz filter cannot carry: discretised, it is unstable
  unless the drive reads rad/s as rpm (see :mod:`kneesea.synthesis.analysis`).
* :func:`synthesize_sampled` — the sampled-safe procedure: the same weights structure, but
  the H∞ problem is posed on the *sampled* loop (one-sample delay, drive-unit gain, eq. (14)
  behind a zero-order hold, the 50 Hz Butterworth) and solved exactly in the bilinear w-plane
  (the map preserves H∞ norms), then mapped back with Tustin. Rule for the bandwidth: ω_b and
  ω_bc are scaled together by the largest α on a tenth-of-a-decade grid from 1 down to 0.01
  for which the sampled loop is stable with the :class:`~kneesea.synthesis.analysis.
  MarginTargets` (6 dB, 45° by default). Balanced truncation then removes states whose error
  bound 2Σσ_i stays below 1 % of ‖K‖∞, as long as the targets still hold.

Every design is a :class:`~kneesea.synthesis.results.ControllerDesign`: the controller from torque error (N m) to the
commanded motor velocity (rad/s), the plant parameters, the synthesis data and the library
versions. The drive's velocity-unit reading is *not* part of the controller: the same K runs
"as designed" and "as built"; the analysis puts the conversion in the drive path.

Examples
--------
>>> d = synthesize(spring=3)
>>> d.name, d.order, round(d.mixed_sensitivity.gamma_optimal, 4)
('paper H-infinity, spring 3', 5, 0.0975)
"""

from __future__ import annotations

from collections.abc import Sequence

import control
from kneesea.model.params import ControlLoopParams, SEALinearParams, paper_control_loop, table3
from kneesea.model.sea import sea_model
from kneesea.synthesis.analysis import MarginTargets, analyse_sampled_controller
from kneesea.synthesis.hinf import (
    HinfOptions,
    SynthesisError,
    hinf_synthesis,
)
from kneesea.synthesis.loop import sampled_plant_blocks
from kneesea.synthesis.mixsens import ExogenousInputs, mixed_sensitivity_plant, shift_origin_poles
from kneesea.synthesis.norms import bilinear_to_continuous, bilinear_to_discrete
from kneesea.synthesis.reduction import reduce_design
from kneesea.synthesis.results import ControllerDesign, DesignKind, MixedSensitivityResult
from kneesea.synthesis.weights import PAPER_READING, MixedSensitivityWeights, Table4, Table4Reading
from kneesea.units import VelocityUnitReading

__all__ = [
    "DEFAULT_INTEGRATOR_SHIFT_RAD_S",
    "SAMPLED_BANDWIDTH_SCALES",
    "plant_parameters",
    "sampled_synthesis_plant",
    "synthesize",
    "synthesize_sampled",
    "variant_design",
]

DEFAULT_INTEGRATOR_SHIFT_RAD_S: float = 1e-3
"""Eq. (14)'s pole at s = 0 is moved here for synthesis: two decades below its slow
pole (−0.11 rad/s) and zero (−0.10 rad/s); γ is the same for any shift in [1e-4, 1e-1]."""

SAMPLED_BANDWIDTH_SCALES: tuple[float, ...] = tuple(10.0 ** (-k / 10.0) for k in range(21))
"""The α grid of the sampled procedure: 1, 10^-0.1, …, 0.01."""


def _weights(
    table: Table4, reading: Table4Reading, weights: MixedSensitivityWeights | None
) -> tuple[MixedSensitivityWeights, Table4Reading | None]:
    return (table.weights(reading), reading) if weights is None else (weights, None)


def _plant_label(spring: int | None, params: SEALinearParams | None) -> str:
    return f"spring {spring}" if params is None else "custom plant"


def plant_parameters(spring: int | None, params: SEALinearParams | None) -> SEALinearParams:
    """``params`` if given, else Table 3 for the paper spring ``spring``."""
    if params is not None:
        return params
    if spring is None:
        raise ValueError("give a paper spring (1, 2, 3) or the plant parameters")
    return table3(spring)


def synthesize(
    spring: int | None = 3,
    *,
    params: SEALinearParams | None = None,
    table: Table4 | None = None,
    reading: Table4Reading = PAPER_READING,
    weights: MixedSensitivityWeights | None = None,
    inputs: ExogenousInputs = ExogenousInputs.REFERENCE_AND_DISTURBANCE,
    integrator_shift_rad_s: float = DEFAULT_INTEGRATOR_SHIFT_RAD_S,
    options: HinfOptions | None = None,
    name: str | None = None,
) -> ControllerDesign:
    """The paper's H∞ torque controller: mixed sensitivity on eq. (14) (section 4.3).

    Parameters
    ----------
    spring
        Paper spring 1–3 (Table 3's k_s); ignored for the plant if ``params`` is given.
    params
        Eq. (14)'s parameters, default ``table3(spring)``.
    table, reading
        Table 4's numbers and how to read them; default: as printed, :data:`PAPER_READING`.
    weights
        Explicit weights instead of a Table 4 reading.
    inputs
        Exogenous inputs; default the paper's w = [τ_l^d, d].
    integrator_shift_rad_s
        Where eq. (14)'s pole at the origin is moved for synthesis (rad/s).
    options
        Numerical settings of :func:`~kneesea.synthesis.hinf.hinf_synthesis`.
    name
        Design name; default ``"paper H-infinity, spring N"``.

    Raises
    ------
    kneesea.synthesis.hinf.SynthesisError
        Ill-posed (e.g. a shift too small to be resolved), infeasible or unverifiable.
    """
    p = plant_parameters(spring, params)
    w, rd = _weights(table or Table4(), reading, weights)
    g = shift_origin_poles(sea_model(p).motor_velocity_to_torque, integrator_shift_rad_s)
    sol = hinf_synthesis(mixed_sensitivity_plant(g, w, inputs), options)
    return ControllerDesign(
        name=name or f"paper H-infinity, {_plant_label(spring, params)}",
        kind=DesignKind.PAPER,
        spring=spring,
        plant_params=p,
        controller=sol.controller,
        mixed_sensitivity=MixedSensitivityResult(
            weights=w,
            reading=rd,
            inputs=inputs,
            integrator_shift_rad_s=integrator_shift_rad_s,
            synthesis_plant=g,
            gamma=sol.gamma,
            gamma_optimal=sol.gamma_optimal,
            closed_loop_norm=sol.closed_loop_norm,
            bisections=sol.bisections,
        ),
    )


def sampled_synthesis_plant(
    params: SEALinearParams, loop: ControlLoopParams, integrator_shift_rad_s: float
) -> control.StateSpace:
    """The w-plane image of the sampled measured path z^(−d)·g·G_zoh(z)·F(z) (shifted G)."""
    blocks = sampled_plant_blocks(params, loop, integrator_shift_rad_s=integrator_shift_rad_s)
    return bilinear_to_continuous(blocks.measured_path())


def _sampled_candidate(
    params: SEALinearParams,
    loop: ControlLoopParams,
    plant_w: control.StateSpace,
    weights: MixedSensitivityWeights,
    inputs: ExogenousInputs,
    options: HinfOptions | None,
) -> tuple[control.StateSpace, float, float, float, int]:
    sol = hinf_synthesis(mixed_sensitivity_plant(plant_w, weights, inputs), options)
    kz = bilinear_to_discrete(sol.controller, loop.sample_time_s)
    return kz, sol.gamma, sol.gamma_optimal, sol.closed_loop_norm, sol.bisections


def synthesize_sampled(
    spring: int | None = 3,
    *,
    loop: ControlLoopParams | None = None,
    params: SEALinearParams | None = None,
    table: Table4 | None = None,
    reading: Table4Reading = PAPER_READING,
    weights: MixedSensitivityWeights | None = None,
    inputs: ExogenousInputs = ExogenousInputs.REFERENCE_AND_DISTURBANCE,
    integrator_shift_rad_s: float = DEFAULT_INTEGRATOR_SHIFT_RAD_S,
    targets: MarginTargets | None = None,
    scales: Sequence[float] = SAMPLED_BANDWIDTH_SCALES,
    reduce: bool = True,
    reduction_tolerance: float = 0.01,
    options: HinfOptions | None = None,
    name: str | None = None,
) -> ControllerDesign:
    """An H∞ torque controller that is stable, with margins, in the sampled loop.

    The weights keep Table 4's structure; ω_b and ω_bc are scaled by the first α of
    ``scales`` (largest first) whose sampled loop meets ``targets``. The drive's
    velocity-unit reading of ``loop`` is part of the synthesis plant, so a design for the
    as-built drive compensates its 2π/60.

    Parameters
    ----------
    spring, params, table, reading, weights, inputs, integrator_shift_rad_s, options
        As for :func:`synthesize`.
    loop
        The PC loop (rate, delay, filter, drive variant); default the paper's 200 Hz loop.
    targets
        Sampled-loop margins required; default 6 dB and 45°.
    scales
        Candidate α, tried in the given order.
    reduce
        Apply balanced truncation afterwards (see :func:`~kneesea.synthesis.reduction.reduce_design`).
    reduction_tolerance
        Largest error bound 2Σσ_i relative to ‖K‖∞ accepted by the reduction.

    Raises
    ------
    kneesea.synthesis.hinf.SynthesisError
        If no α meets the targets, or a synthesis fails.
    """
    p = plant_parameters(spring, params)
    lp = loop if loop is not None else paper_control_loop()
    tg = targets if targets is not None else MarginTargets()
    w0, rd = _weights(table or Table4(), reading, weights)
    plant_w = sampled_synthesis_plant(p, lp, integrator_shift_rad_s)
    label = name or f"sampled H-infinity, {_plant_label(spring, params)}, {lp.rate_hz:g} Hz"
    tried: list[str] = []
    for alpha in scales:
        w = w0 if alpha == 1.0 else w0.scaled(alpha)
        try:
            kz, gamma, gopt, norm, bis = _sampled_candidate(p, lp, plant_w, w, inputs, options)
        except SynthesisError as exc:
            tried.append(f"alpha={alpha:.3g}: {exc}")
            continue
        res = analyse_sampled_controller(kz, p, lp, name=label)
        if not tg.met_by(res):
            tried.append(
                f"alpha={alpha:.3g}: stable={res.stable}, GM={res.gain_margin_db}, "
                f"PM={res.phase_margin_deg}"
            )
            continue
        design = ControllerDesign(
            name=label,
            kind=DesignKind.SAMPLED,
            spring=spring,
            plant_params=p,
            controller=kz,
            mixed_sensitivity=MixedSensitivityResult(
                weights=w,
                reading=rd,
                inputs=inputs,
                integrator_shift_rad_s=integrator_shift_rad_s,
                synthesis_plant=plant_w,
                gamma=gamma,
                gamma_optimal=gopt,
                closed_loop_norm=norm,
                bandwidth_scale=float(alpha),
                w_plane_sample_time_s=lp.sample_time_s,
                bisections=bis,
            ),
            loop=lp,
        )
        if reduce:
            design = reduce_design(design, reduction_tolerance, targets=tg)
        return design
    raise SynthesisError(
        f"no bandwidth scale meets {tg} in the sampled loop at {lp.rate_hz:g} Hz: "
        + "; ".join(tried[-3:])
    )


def variant_design(
    spring: int | None,
    reading: VelocityUnitReading,
    *,
    loop: ControlLoopParams | None = None,
    params: SEALinearParams | None = None,
    name: str | None = None,
) -> ControllerDesign:
    """The torque controller of a loop variant — the one ``kneesea run``, ``kneesea synth``
    and ``kneesea reproduce`` mean by ``--variant``.

    * ``AS_BUILT``: the published H∞ design (:func:`synthesize`, Tustin at the loop rate),
      whose rad/s output the paper's drive reads as rpm (``docs/ambiguities.md``);
    * ``AS_DESIGNED``: the sampled-data H∞ design (:func:`synthesize_sampled`) for the loop
      with the command converted to rpm.

    Parameters
    ----------
    spring
        Paper spring 1–3 (``None`` with ``params``).
    reading
        The variant.
    loop
        The PC loop (rate, delay, filter); its reading is replaced by ``reading``
        [:func:`~kneesea.model.params.paper_control_loop`].
    params
        Linear plant parameters [Table 3 with ``spring``].
    name
        Name of the design.
    """
    import dataclasses

    lp = dataclasses.replace(loop or paper_control_loop(), velocity_unit=reading)
    if reading is VelocityUnitReading.AS_BUILT:
        return synthesize(spring, params=params, name=name)
    return synthesize_sampled(spring, loop=lp, params=params, name=name)
