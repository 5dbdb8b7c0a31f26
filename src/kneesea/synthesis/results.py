"""What a torque-controller design is: its result types (no procedure lives here).

A :class:`ControllerDesign` is the controller from torque error (N m) to commanded motor
velocity (rad/s), with the plant parameters, the synthesis data (:class:`MixedSensitivityResult`
or :class:`PIGains`), any :class:`ReductionReport` and the library versions. The procedures
that make designs (:mod:`kneesea.synthesis.design`, :mod:`~kneesea.synthesis.baselines`,
:mod:`~kneesea.synthesis.reduction`), the analysis that checks them
(:mod:`~kneesea.synthesis.analysis`) and the file format (:mod:`~kneesea.synthesis.io`) all
import these types from here, so none of them imports another to learn what a design is.

Examples
--------
>>> k = pi_state_space(PIGains(proportional_rad_s_per_nm=2.0, integral_rad_s2_per_nm=5.0, rule="x"))
>>> k.nstates, float(k.D[0, 0])
(1, 2.0)
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

import control
from kneesea.model.params import ControlLoopParams, SEALinearParams, paper_control_loop
from kneesea.synthesis.discretise import DiscretisationMethod, discretise
from kneesea.synthesis.hinf import GeneralizedPlant
from kneesea.synthesis.mixsens import ExogenousInputs, mixed_sensitivity_plant
from kneesea.synthesis.norms import bilinear_to_continuous
from kneesea.synthesis.weights import MixedSensitivityWeights, Table4Reading

__all__ = [
    "ControllerDesign",
    "DesignKind",
    "MixedSensitivityResult",
    "PIGains",
    "ReductionMethod",
    "ReductionReport",
    "library_versions",
    "pi_state_space",
]


class DesignKind(enum.Enum):
    """Which procedure produced a design (the value is its CLI name)."""

    PAPER = "paper"
    """Continuous mixed-sensitivity H∞ on eq. (14), Table 4 weights (section 4.3)."""
    SAMPLED = "sampled"
    """Mixed-sensitivity H∞ on the sampled loop (delay, ZOH, filter), bandwidth by rule."""
    PI = "pi"
    """PI baseline tuned for the same sampled-loop margins."""


def library_versions() -> dict[str, str]:
    """Versions of the numerical libraries a design was computed with."""
    import scipy
    import slycot

    import kneesea

    return {
        "kneesea": kneesea.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "control": control.__version__,
        "slycot": getattr(slycot, "__version__", "unknown"),
    }


@dataclass(frozen=True, eq=False, kw_only=True)
class MixedSensitivityResult:
    """What the H∞ synthesis of a design was, and what it achieved.

    Attributes
    ----------
    weights
        W_e and W_u used (after any bandwidth scaling).
    reading
        The Table 4 reading they came from, ``None`` for user weights.
    inputs
        The exogenous inputs of the generalised plant.
    integrator_shift_rad_s
        Where eq. (14)'s pole at the origin was moved for synthesis (rad/s).
    synthesis_plant
        The SISO continuous plant the weights wrap (command rad/s → measured torque N m):
        shifted eq. (14) for the paper design, the w-plane image of the sampled measured path
        for the sampled design.
    gamma
        The level the controller was built for; ‖T_zw‖∞ ≤ gamma.
    gamma_optimal
        The bisection's estimate of the optimal γ.
    closed_loop_norm
        ‖T_zw‖∞ of the controller, computed independently.
    bandwidth_scale
        α multiplying Table 4's ω_b and ω_bc (1 for the paper design).
    w_plane_sample_time_s
        For a sampled design: the sample time of the bilinear map between the w-plane
        (where the problem was solved) and the z-plane; ``None`` for the paper design.
    bisections
        Feasibility tests of the γ search.
    """

    weights: MixedSensitivityWeights
    reading: Table4Reading | None
    inputs: ExogenousInputs
    integrator_shift_rad_s: float
    synthesis_plant: control.StateSpace = field(repr=False)
    gamma: float
    gamma_optimal: float
    closed_loop_norm: float
    bandwidth_scale: float = 1.0
    w_plane_sample_time_s: float | None = None
    bisections: int = 0

    @property
    def generalized_plant(self) -> GeneralizedPlant:
        """P of Fig. 12 for the synthesis plant and the weights."""
        return mixed_sensitivity_plant(self.synthesis_plant, self.weights, self.inputs)


@dataclass(frozen=True, kw_only=True)
class PIGains:
    """K(s) = k_p + k_i/s from torque error (N m) to motor-velocity command (rad/s).

    Attributes
    ----------
    proportional_rad_s_per_nm
        k_p (rad/s per N m).
    integral_rad_s2_per_nm
        k_i (rad/s² per N m).
    rule
        The tuning rule that produced the gains.
    """

    proportional_rad_s_per_nm: float
    integral_rad_s2_per_nm: float
    rule: str


def pi_state_space(gains: PIGains) -> control.StateSpace:
    """k_p + k_i/s as a one-state continuous system."""
    return control.ss(
        [[0.0]], [[1.0]], [[gains.integral_rad_s2_per_nm]], [[gains.proportional_rad_s_per_nm]]
    )


class ReductionMethod(enum.Enum):
    """Balanced truncation or balanced singular perturbation."""

    TRUNCATE = "truncate"
    """Balanced truncation (exact at infinite frequency)."""
    MATCH_DC = "matchdc"
    """Singular perturbation of the balanced realisation (exact at DC)."""


@dataclass(frozen=True, kw_only=True)
class ReductionReport:
    """Balanced truncation of a controller.

    Attributes
    ----------
    method
        Balanced truncation or singular perturbation (:class:`ReductionMethod`).
    original_order, order
        States before and after.
    hankel_singular_values
        Of the (continuous or w-plane) controller, largest first.
    error_bound
        2 Σ of the discarded Hankel singular values: ‖K − K_r‖∞ ≤ error_bound.
    measured_error
        ‖K − K_r‖∞ computed on the reduced and full controllers.
    full_order_gamma
        γ of the full-order H∞ controller, ``None`` if not an H∞ design.
    """

    method: ReductionMethod
    original_order: int
    order: int
    hankel_singular_values: tuple[float, ...]
    error_bound: float
    measured_error: float
    full_order_gamma: float | None = None


@dataclass(frozen=True, eq=False, kw_only=True)
class ControllerDesign:
    """A torque controller and everything needed to reproduce and check it.

    Attributes
    ----------
    name
        Human-readable name, e.g. ``"paper H-infinity, spring 3"``.
    kind
        The procedure.
    spring
        Paper spring 1–3, or ``None`` for user parameters.
    plant_params
        Eq. (14)'s parameters the design and its analysis use.
    controller
        K from torque error (N m) to commanded motor velocity (rad/s): continuous (``dt`` 0)
        for the paper design, discrete at the loop rate for the sampled and PI designs.
    mixed_sensitivity
        Synthesis data of an H∞ design; ``None`` for the PI.
    pi
        Gains of a PI design; ``None`` otherwise.
    loop
        The PC loop a sampled or PI design was made for; ``None`` for the paper design.
    reduction
        Order reduction applied, if any.
    library_versions
        Versions of kneesea, numpy, scipy, control and slycot.
    """

    name: str
    kind: DesignKind
    spring: int | None
    plant_params: SEALinearParams
    controller: control.StateSpace = field(repr=False)
    mixed_sensitivity: MixedSensitivityResult | None = None
    pi: PIGains | None = None
    loop: ControlLoopParams | None = None
    reduction: ReductionReport | None = None
    library_versions: Mapping[str, str] = field(default_factory=library_versions)

    def __post_init__(self) -> None:
        k = self.controller
        if k.ninputs != 1 or k.noutputs != 1:
            raise ValueError(f"ControllerDesign {self.name!r}: the controller must be SISO")
        if (
            k.isdtime(strict=True)
            and self.loop is not None
            and not np.isclose(float(k.dt), self.loop.sample_time_s)
        ):
            raise ValueError(
                f"ControllerDesign {self.name!r}: controller dt {k.dt} s differs from the "
                f"loop's {self.loop.sample_time_s:g} s"
            )

    @property
    def gamma(self) -> float | None:
        """‖T_zw‖∞ bound of an H∞ design; ``None`` for the PI (it has no weights)."""
        return None if self.mixed_sensitivity is None else self.mixed_sensitivity.gamma

    @property
    def order(self) -> int:
        """Number of controller states."""
        return int(self.controller.nstates)

    @property
    def is_discrete(self) -> bool:
        """True for a controller defined at a sample time."""
        return bool(self.controller.isdtime(strict=True))

    @property
    def sample_time_s(self) -> float | None:
        """The controller's sample time (s), ``None`` if continuous."""
        return float(self.controller.dt) if self.is_discrete else None

    def default_loop(self) -> ControlLoopParams:
        """The loop the design was made for, else the paper's 200 Hz loop (as designed)."""
        return self.loop if self.loop is not None else paper_control_loop()

    def continuous_controller(self) -> control.StateSpace | None:
        """K(s) of the design's own continuous loop.

        The paper design's K, the PI's k_p + k_i/s; ``None`` for a sampled design, which
        exists only in discrete time (its w-plane image is not a continuous-time controller
        for the continuous plant).
        """
        if self.kind is DesignKind.SAMPLED:
            return None
        if self.pi is not None:
            return pi_state_space(self.pi)
        return self.w_plane_controller()

    def w_plane_controller(self) -> control.StateSpace:
        """K(s), or for a discrete controller its bilinear (w-plane) image, α = 2/T."""
        return bilinear_to_continuous(self.controller) if self.is_discrete else self.controller

    def discrete_controller(
        self,
        dt: float,
        method: DiscretisationMethod = DiscretisationMethod.TUSTIN,
        prewarp_hz: float | None = None,
    ) -> control.StateSpace:
        """K(z) at sample time ``dt`` (a discrete design is returned as is).

        Raises
        ------
        ValueError
            If the design is discrete at another sample time.
        """
        if self.is_discrete:
            if not np.isclose(float(self.controller.dt), dt):
                raise ValueError(
                    f"design {self.name!r} is discrete at {self.controller.dt} s; it cannot "
                    f"run at {dt:g} s — redesign it for that rate"
                )
            return self.controller
        return discretise(self.controller, dt, method, prewarp_hz)

    @property
    def closed_loop(self) -> control.StateSpace | None:
        """T_zw (continuous, or w-plane for a sampled design); ``None`` for the PI."""
        ms = self.mixed_sensitivity
        if ms is None:
            return None
        return ms.generalized_plant.closed_loop(self.w_plane_controller())
