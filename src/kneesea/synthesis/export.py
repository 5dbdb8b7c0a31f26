"""From a design to the objects the runtime and the simulator run.

* :func:`controller_state_space` — K(z) as a :class:`~kneesea.control.lti.DiscreteStateSpace`
  from torque error (N m) to the commanded motor velocity (rad/s) at the loop rate.
* :func:`build_torque_loop` — the :class:`~kneesea.control.torque_loop.TorqueLoop` of Fig. 9
  (estimator, 50 Hz Butterworth, the controller, a clamp at the motor's maximum speed). By
  default it refuses a design whose sampled loop is unstable for the loop's drive variant
  (:func:`~kneesea.synthesis.analysis.require_stable_sampled`). A four-input controller
  (:class:`~kneesea.synthesis.controllers.TorqueController`: DOB, cascade) runs as it is, at its
  own rate, gated by its sampled loop in the runtime's loop
  (:func:`~kneesea.synthesis.controllers.require_stable`).

The controller is the same for both drive variants: "as built" is how the drive *reads*
the rad/s command (as rpm), a property of the drive path (``loop.velocity_unit``, applied by
the hardware layer), never folded into the controller matrices.

Examples
--------
>>> from kneesea.synthesis.design import synthesize_sampled
>>> loop = build_torque_loop(synthesize_sampled(spring=3))
>>> round(loop.dt, 4), loop.controller.n_inputs, round(loop.max_motor_velocity_rad_s, 1)
(0.005, 4, 858.7)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from kneesea.control.filters import butterworth_lowpass
from kneesea.control.lti import DiscreteStateSpace
from kneesea.control.torque_estimation import (
    BacklashCompensatedSpring,
    LinearSpring,
    TorqueEstimator,
)
from kneesea.control.torque_loop import TorqueLoop
from kneesea.model.params import (
    ControlLoopParams,
    SEALinearParams,
    SEAParams,
    maxon_re40,
    paper_sea,
)
from kneesea.model.validation import InputError
from kneesea.synthesis.analysis import UnstableDesignError, require_stable_sampled
from kneesea.synthesis.controllers import TorqueController
from kneesea.synthesis.discretise import DiscretisationMethod
from kneesea.synthesis.results import ControllerDesign

__all__ = ["build_torque_loop", "controller_state_space", "paper_torque_estimator"]


def controller_state_space(
    design: ControllerDesign,
    loop: ControlLoopParams | None = None,
    *,
    method: DiscretisationMethod = DiscretisationMethod.TUSTIN,
    prewarp_hz: float | None = None,
) -> DiscreteStateSpace:
    """K(z): torque error (N m) → motor-velocity command (rad/s), at ``loop``'s rate.

    A continuous design is discretised with ``method``; a discrete design must already be
    at the loop rate.
    """
    lp = design.default_loop() if loop is None else loop
    k = design.discrete_controller(lp.sample_time_s, method, prewarp_hz)
    return DiscreteStateSpace(
        np.asarray(k.A, dtype=float),
        np.asarray(k.B, dtype=float),
        np.asarray(k.C, dtype=float),
        np.asarray(k.D, dtype=float),
        lp.sample_time_s,
    )


def paper_torque_estimator(
    spring: int, *, compensated: bool = True
) -> LinearSpring | BacklashCompensatedSpring:
    """The paper's torque estimate for spring 1–3: backlash-compensated (Fig. 7d) or linear."""
    sea = paper_sea(spring)
    if not compensated:
        return LinearSpring(stiffness_nm_per_rad=sea.spring.model_stiffness_nm_per_rad)
    return BacklashCompensatedSpring.from_stiffness(
        sea.spring.stiffness_extension_nm_per_rad,
        sea.spring.stiffness_compression_nm_per_rad,
        backlash_rad=sea.gear.backlash_rad,
    )


def build_torque_loop(
    design: ControllerDesign | TorqueController,
    loop: ControlLoopParams | None = None,
    *,
    sea: SEAParams | None = None,
    estimator: TorqueEstimator | None = None,
    method: DiscretisationMethod = DiscretisationMethod.TUSTIN,
    prewarp_hz: float | None = None,
    require_stable: bool = True,
) -> TorqueLoop:
    """The PC torque loop running ``design``.

    Parameters
    ----------
    design
        The controller design: an error-form design (H∞, PI), or a four-input controller,
        which runs only at its own rate.
    loop
        Rate, filter and drive variant; default the design's loop (else the paper's).
    sea
        The actuator (gear ratio, motor speed limit); default the paper's SEA for the
        design's spring, else the RE 40 limit and the design's gear ratio.
    estimator
        Deflection → torque; default a linear spring of the design's k_s.
    method, prewarp_hz
        Discretisation of a continuous design (a four-input controller is discrete).
    require_stable
        Refuse (:class:`~kneesea.synthesis.analysis.UnstableDesignError`) a design whose
        sampled loop is unstable with ``loop.velocity_unit``. Only analyses of instability
        itself should turn this off.

    Raises
    ------
    UnstableDesignError
        See ``require_stable``.
    InputError
        A four-input controller, or a discrete error-form design (sampled H∞), asked to run
        at a rate other than its own.
    """
    if isinstance(design, TorqueController):
        return _four_input_loop(design, loop, sea, estimator, require_stable)
    lp = design.default_loop() if loop is None else loop
    dt = design.sample_time_s
    if dt is not None and not np.isclose(dt, lp.sample_time_s):
        raise InputError(
            "--rate",
            lp.rate_hz,
            f"{design.name} is discrete at {1.0 / dt:g} Hz and runs at that rate only "
            f"(design it for this rate: kneesea synth --design {design.kind.value} "
            f"--rate {lp.rate_hz:g})",
        )
    if require_stable:
        require_stable_sampled(design, lp, method=method, prewarp_hz=prewarp_hz)
    return TorqueLoop.from_error_controller(
        controller=controller_state_space(design, lp, method=method, prewarp_hz=prewarp_hz),
        **_loop_parts(design.spring, design.plant_params, lp, sea, estimator),
    )


def _loop_parts(
    spring: int | None,
    plant: SEALinearParams,
    lp: ControlLoopParams,
    sea: SEAParams | None,
    estimator: TorqueEstimator | None,
) -> dict[str, Any]:
    """What a torque loop takes besides its controller, for either form: the estimate (a
    linear spring of the design's stiffness unless given), the gear ratio and motor speed
    limit (of ``sea``, else of the paper's spring ``spring``, else of the design's plant and
    the RE 40) and the loop's torque filter."""
    if sea is None and spring is not None:
        sea = paper_sea(spring)
    return {
        "estimator": estimator
        if estimator is not None
        else LinearSpring(stiffness_nm_per_rad=plant.spring_stiffness_nm_per_rad),
        "gear_ratio": sea.gear.ratio if sea is not None else plant.gear_ratio,
        "max_motor_velocity_rad_s": sea.motor.max_speed_rad_s
        if sea is not None
        else maxon_re40().max_speed_rad_s,
        "torque_filter": butterworth_lowpass(
            lp.torque_filter_cutoff_hz, lp.rate_hz, lp.torque_filter_order
        ),
    }


def _four_input_loop(
    tc: TorqueController,
    loop: ControlLoopParams | None,
    sea: SEAParams | None,
    estimator: TorqueEstimator | None,
    require_stable: bool,
) -> TorqueLoop:
    """:func:`build_torque_loop` of a four-input controller (same clamp, filter, estimate)."""
    from kneesea.synthesis.general_loop import analyse_general

    lp = tc.loop if loop is None else loop
    if lp.rate_hz != tc.loop.rate_hz:
        raise InputError(
            "--rate",
            lp.rate_hz,
            f"{tc.name} runs at {tc.loop.rate_hz:g} Hz only (tune it for this rate: "
            f"kneesea synth --design {tc.kind.value} --rate {lp.rate_hz:g})",
        )
    if require_stable:
        res = analyse_general(tc.controller, tc.plant_params, lp, name=tc.name)
        if not res.stable:
            raise UnstableDesignError(
                tc.name, res.variant, lp.rate_hz, float(res.max_pole_magnitude or np.inf)
            )
    return TorqueLoop(
        controller=tc.controller, **_loop_parts(tc.spring, tc.plant_params, lp, sea, estimator)
    )
