"""The H∞ torque loops of the two loop variants, from :mod:`kneesea.synthesis`, and γ.

For each spring, on the configuration's plant (eq. (14) from ``config.sea_with(n).linear()``,
Table 3 by default) and Table 4's weights in the synthesis module's reading:

* **as built** — :func:`~kneesea.synthesis.synthesize`, the published continuous design,
  discretised (Tustin) at the loop rate and run with the drive reading its rad/s as rpm;
* **as designed** — :func:`~kneesea.synthesis.synthesize_sampled`, the sampled-data design for
  the 200 Hz loop with its delay and filter, run with the correct rad/s → rpm conversion.

Both are exported with :func:`~kneesea.synthesis.build_torque_loop`, which refuses a design
whose sampled loop is unstable, with the paper's backlash-compensated torque estimate of the
configured spring. The command clamp limits the physical motor speed to the motor's maximum
in both variants by default (``config.command_clamp``, see
:class:`~kneesea.experiments.config.CommandClamp`). The published design in the *as designed* drive is analysed too (it is
unstable: the reason the 'sampled' design exists) and reported.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from kneesea.control.torque_estimation import BacklashCompensatedSpring
from kneesea.experiments.common import agreement, loop_params
from kneesea.experiments.config import CommandClamp, ExperimentConfig
from kneesea.experiments.loops import LoopDesign
from kneesea.experiments.outcome import TaskOutcome
from kneesea.experiments.registry import SPRINGS, ExperimentId, LoopVariant, Task, result_spec
from kneesea.synthesis import (
    ControllerDesign,
    LoopAnalysis,
    analyse_sampled,
    build_torque_loop,
    save_design,
    variant_design,
)
from kneesea.synthesis.plots import sensitivity_bounds

__all__ = ["SynthesisSummary", "make_design", "make_designs", "run_hinf_numbers"]

SynthesisSummary = dict[str, Any]
"""Per spring (``"spring1"`` …): γ of both designs, their orders, the sampled-loop analyses,
and Fig. 13's curves; made in the parent process, passed to the H∞ tasks."""


def _estimator(config: ExperimentConfig, spring: int) -> BacklashCompensatedSpring:
    sea = config.sea_with(spring)
    return BacklashCompensatedSpring.from_stiffness(
        sea.spring.stiffness_extension_nm_per_rad,
        sea.spring.stiffness_compression_nm_per_rad,
        backlash_rad=sea.gear.backlash_rad,
    )


def _num(x: float | None) -> float:
    return math.nan if x is None else float(x)


def _loop_design(
    config: ExperimentConfig, spring: int, variant: LoopVariant, design: ControllerDesign, what: str
) -> tuple[LoopDesign, LoopAnalysis]:
    loop = loop_params(config, variant)
    sea = config.sea_with(spring)
    analysis = analyse_sampled(design, loop)
    torque_loop = build_torque_loop(design, loop, sea=sea, estimator=_estimator(config, spring))
    if config.command_clamp is CommandClamp.PHYSICAL_SPEED:
        torque_loop = dataclasses.replace(
            torque_loop,
            max_motor_velocity_rad_s=sea.motor.max_speed_rad_s / loop.velocity_unit.loop_gain,
        )
    return (
        LoopDesign(
            spring=spring,
            variant=variant,
            torque_loop=torque_loop,
            description=what,
            gamma=_num(design.gamma),
            order=design.order,
            stable=analysis.stable,
            predicted_bandwidth_hz=_num(analysis.bandwidth_hz),
            gain_margin_db=_num(analysis.gain_margin_db),
            phase_margin_deg=_num(analysis.phase_margin_deg),
            velocity_unit_gain=loop.velocity_unit.loop_gain,
        ),
        analysis,
    )


def _analysis_dict(a: LoopAnalysis) -> dict[str, Any]:
    return {
        "stable": a.stable,
        "bandwidth_hz": a.bandwidth_hz,
        "gain_margin_db": a.gain_margin_db,
        "phase_margin_deg": a.phase_margin_deg,
        "max_pole_magnitude": a.max_pole_magnitude,
    }


def _controller(
    config: ExperimentConfig, spring: int, variant: LoopVariant
) -> tuple[ControllerDesign, str]:
    """The controller a variant runs (the published design as built, the sampled-data one as
    designed) and its description."""
    params = config.sea_with(spring).linear()
    design = variant_design(
        spring,
        variant.velocity_unit,
        loop=config.loop,
        params=params,
        name=(
            f"paper H-infinity, spring {spring}"
            if variant is LoopVariant.AS_BUILT
            else f"sampled H-infinity, spring {spring}"
        ),
    )
    if variant is LoopVariant.AS_BUILT:
        return design, "published H∞ design (Tustin), drive reads rad/s as rpm"
    return design, "sampled-data H∞ design, rad/s → rpm"


def make_design(config: ExperimentConfig, spring: int, variant: LoopVariant) -> LoopDesign:
    """The torque loop of one spring and variant, as :func:`make_designs` makes it (for a
    test or a study that needs one loop, not six)."""
    design, what = _controller(config, spring, variant)
    return _loop_design(config, spring, variant, design, what)[0]


def make_designs(
    config: ExperimentConfig, save_dir: Path | None = None
) -> tuple[dict[tuple[int, LoopVariant], LoopDesign], SynthesisSummary]:
    """Synthesise the loops of both variants for springs 1–3 (and save the designs)."""
    from kneesea.units import VelocityUnitReading

    designs: dict[tuple[int, LoopVariant], LoopDesign] = {}
    summary: SynthesisSummary = {}
    for n in SPRINGS:
        paper, what_built = _controller(config, n, LoopVariant.AS_BUILT)
        sampled, what_designed = _controller(config, n, LoopVariant.AS_DESIGNED)
        built, a_built = _loop_design(config, n, LoopVariant.AS_BUILT, paper, what_built)
        designed, a_designed = _loop_design(
            config, n, LoopVariant.AS_DESIGNED, sampled, what_designed
        )
        designs[(n, LoopVariant.AS_BUILT)] = built
        designs[(n, LoopVariant.AS_DESIGNED)] = designed
        paper_in_designed = analyse_sampled(
            paper, dataclasses.replace(config.loop, velocity_unit=VelocityUnitReading.AS_DESIGNED)
        )
        b = sensitivity_bounds(paper)
        summary[f"spring{n}"] = {
            "gamma_paper": paper.gamma,
            "gamma_sampled": sampled.gamma,
            "order_paper": paper.order,
            "order_sampled": sampled.order,
            "bandwidth_scale_sampled": (
                sampled.mixed_sensitivity.bandwidth_scale if sampled.mixed_sensitivity else None
            ),
            "as_built": _analysis_dict(a_built),
            "as_designed": _analysis_dict(a_designed),
            "paper_design_as_designed": _analysis_dict(paper_in_designed),
            "fig13": {
                "frequency_rad_s": np.asarray(b.omega_rad_s, dtype=float),
                "sensitivity": np.asarray(b.sensitivity, dtype=float),
                "sensitivity_bound": np.asarray(b.sensitivity_bound, dtype=float),
                "control_sensitivity": np.asarray(b.control_sensitivity, dtype=float),
                "control_sensitivity_bound": np.asarray(b.control_bound, dtype=float),
            },
            "reading": (
                paper.mixed_sensitivity.reading.label
                if paper.mixed_sensitivity and paper.mixed_sensitivity.reading
                else "custom"
            ),
        }
        if save_dir is not None:
            save_design(paper, save_dir / f"paper_spring{n}.json")
            save_design(sampled, save_dir / f"sampled_spring{n}.json")
    return designs, summary


def run_hinf_numbers(
    config: ExperimentConfig, spring: int, synthesis: Mapping[str, object]
) -> TaskOutcome:
    """γ of the published design for ``spring`` and Fig. 13's curves (from the parent's
    synthesis summary)."""
    task = Task(ExperimentId.HINF_SYNTHESIS, spring)
    rid = f"hinf_gamma.spring{spring}"
    s = synthesis.get(f"spring{spring}")
    if not isinstance(s, Mapping):
        return TaskOutcome(
            task=task,
            values={rid: None},
            explanations={rid: "No synthesis summary was passed to the task."},
        )
    gamma = float(s["gamma_paper"])
    pd = s["paper_design_as_designed"]
    ab = s["as_built"]
    text = (
        f"{agreement(gamma, result_spec(rid).paper)} Table 4 read as '{s['reading']}'; "
        "no straightforward reading gives 0.137 (docs/ambiguities.md). "
        f"Published design at 200 Hz with one sample of delay: "
        + ("stable" if pd["stable"] else f"unstable (gain margin {pd['gain_margin_db']:.1f} dB)")
        + " with the correct rad/s → rpm conversion; "
        + (
            f"stable as built (GM {ab['gain_margin_db']:.1f} dB, PM {ab['phase_margin_deg']:.0f}°)."
            if ab["stable"]
            else "unstable as built."
        )
    )
    return TaskOutcome(
        task=task,
        values={rid: gamma},
        explanations={rid: text},
        series={"fig13": dict(s["fig13"])},
        data={k: v for k, v in s.items() if k != "fig13"},
    )
