"""The parameters the paper does not publish, their admissible ranges, and how a set is applied.

Every number of sections 4–5 that kneesea computes depends on values the paper does not give:
the operator's arm in section 4.4, the wearer's knee in section 5, the drive's current limits
and its I²t protection, the worm gear's efficiency and friction, the PC→drive delay, the
velocity filter of the impedance law. :data:`UNPUBLISHED` is the one table of them: where each
enters :class:`~kneesea.experiments.config.ExperimentConfig` (a dotted path, so the parameter
object and field it sets), its admissible range and why. The sensitivity analysis
(:mod:`kneesea.experiments.sensitivity`), the joint calibration on the paper's numbers
(:mod:`kneesea.experiments.calibration`) and the digital twin fitted from recordings
(:mod:`kneesea.experiments.twin`) vary these and nothing else.

A *published* value — anything the paper prints (Tables 1–5, the loop of section 4.1, the
chirp, the gait cycles…) or that is fixed by one (J_wg and B_ww close eqs. (10)–(11) on Table
3's J_eq, B_eq) — is in :data:`PUBLISHED_PATHS` and cannot be put in the table:
:class:`UnpublishedParameter` refuses it when it is built.

Examples
--------
>>> from kneesea.experiments.config import ExperimentConfig
>>> p = unpublished("gear_efficiency")
>>> p.path, p.low, p.high
('sea.gear.efficiency', 0.5525, 0.75)
>>> p.enters()
'GearParams.efficiency (sea.gear)'
>>> cfg = apply_unpublished(ExperimentConfig(), {"gear_efficiency": 0.7})
>>> cfg.sea.gear.efficiency
0.7
>>> apply_unpublished(ExperimentConfig(), {"gear_efficiency": 0.9})
Traceback (most recent call last):
...
kneesea.experiments.unpublished.UnpublishedValueError: gear_efficiency = 0.9 is not allowed: must lie in [0.5525, 0.75] (the paper's 15 N m requirement needs at least 0.5525; a 150:1 single-start worm gives well under 0.75)
>>> UnpublishedParameter("ks", "sea.spring.model_stiffness_nm_per_rad", 50.0, 200.0, "N m/rad",
...                      "no")
Traceback (most recent call last):
...
kneesea.experiments.unpublished.PublishedParameterError: sea.spring.model_stiffness_nm_per_rad: is published by the paper (under sea.spring); only unpublished parameters may be varied
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneesea.experiments.config import ExperimentConfig, apply_overrides, flatten
from kneesea.model.validation import NO_VALUE, InputError, check_range

__all__ = [
    "PUBLISHED_PATHS",
    "UNPUBLISHED",
    "PublishedParameterError",
    "UnpublishedParameter",
    "UnpublishedValueError",
    "apply_unpublished",
    "default_values",
    "from_unit",
    "overrides_of",
    "to_unit",
    "unpublished",
]


class PublishedParameterError(InputError):
    """A published parameter was named where only unpublished ones may be varied."""


class UnpublishedValueError(InputError):
    """A value of an unpublished parameter is outside its admissible range, or no such
    parameter exists."""


PUBLISHED_PATHS: frozenset[str] = frozenset(
    {
        # Table 3 and section 3: motor, gear, encoders, the EPOS's PI gains
        "sea.motor.torque_constant_nm_per_a",
        "sea.motor.max_continuous_torque_nm",
        "sea.motor.max_speed_rad_s",
        "sea.gear.ratio",
        "sea.gear.backlash_rad",
        # fixed by Table 3's J_eq = 0.47 kg m² and B_eq = 60 N m s/rad (eqs. 10-11)
        "sea.motor.rotor_inertia_kg_m2",
        "sea.motor.viscous_damping_nm_s_per_rad",
        "sea.gear.worm_inertia_kg_m2",
        "sea.gear.wheel_inertia_kg_m2",
        "sea.gear.wheel_damping_nm_s_per_rad",
        "sea.motor_encoder",
        "sea.output_encoder",
        "sea.velocity_loop.kp_a_s_per_rad",
        "sea.velocity_loop.ki_a_per_rad",
        # Tables 1-3: the springs
        "sea.spring",
        "spring1",
        "spring2",
        "spring3",
        # section 4.1: the PC loop
        "loop.rate_hz",
        "loop.torque_filter_cutoff_hz",
        "loop.torque_filter_order",
        # section 4.3.1: the chirp
        "torque_chirp",
        # section 5: the gait experiments as described
        "gait.zero_torque_cycle_s",
        "gait.impedance_cycle_s",
        "gait.tracking_amplitude_nm",
        "gait.tracking_frequency_hz",
        "gait.stance_stiffness_nm_per_rad",
        "gait.swing_stiffness_nm_per_rad",
    }
)
"""Dotted paths (or prefixes of tables) of :class:`ExperimentConfig` whose values the paper
publishes or fixes; none may be an :class:`UnpublishedParameter`."""


def _published_prefix(path: str) -> str | None:
    for p in PUBLISHED_PATHS:
        if path == p or path.startswith(p + "."):
            return p
    return None


@dataclass(frozen=True)
class UnpublishedParameter:
    """One parameter the paper does not publish, and what values it may take.

    Attributes
    ----------
    name
        Short identifier (``gear_efficiency``), used in tables, JSON and ``--set``-like input.
    path
        Dotted path of the field it sets in :class:`ExperimentConfig`.
    low, high
        Admissible range (in the field's SI unit); both ends included.
    unit
        Unit of the values.
    why
        Where the range comes from: a citation or an argument.
    log_scale
        Sample and fit it on a logarithmic scale (ranges spanning a decade or more).
    integer
        Whole numbers only (e.g. a delay in samples).

    Raises
    ------
    PublishedParameterError
        When ``path`` is (under) one of :data:`PUBLISHED_PATHS`.
    """

    name: str
    path: str
    low: float
    high: float
    unit: str
    why: str
    log_scale: bool = False
    integer: bool = False

    def __post_init__(self) -> None:
        published = _published_prefix(self.path)
        if published is not None:
            raise PublishedParameterError(
                self.path,
                NO_VALUE,
                f"is published by the paper (under {published}); only unpublished "
                "parameters may be varied",
            )
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low < self.high):
            raise ValueError(f"{self.name}: range [{self.low}, {self.high}] is empty")
        if self.log_scale and self.low <= 0:
            raise ValueError(f"{self.name}: a log-scale range must be positive")

    @property
    def range_text(self) -> str:
        """``[low, high] unit``."""
        return f"[{self.low:g}, {self.high:g}] {self.unit}".rstrip()

    def check(self, value: object) -> float:
        """``value`` as a float if admissible; :class:`UnpublishedValueError` otherwise."""
        try:
            v = check_range("", self.name, value, self.low, self.high, why=self.why)
        except InputError as err:
            raise UnpublishedValueError(self.name, value, err.allowed) from None
        if self.integer:
            if v != round(v):
                raise UnpublishedValueError(
                    self.name, value, f"must be a whole number in {self.range_text}"
                )
            v = float(round(v))
        return v

    def default(self, config: ExperimentConfig | None = None) -> float:
        """The value ``config`` (default: :class:`ExperimentConfig`'s defaults) gives it."""
        value = flatten(config if config is not None else ExperimentConfig())[self.path]
        return float(value)

    def enters(self) -> str:
        """The parameter object and field it sets, e.g. ``GearParams.efficiency (sea.gear)``."""
        owner: Any = ExperimentConfig()
        parts = self.path.split(".")
        for p in parts[:-1]:
            owner = getattr(owner, p)
        where = ".".join(parts[:-1]) or "the top level"
        return f"{type(owner).__name__}.{parts[-1]} ({where})"

    def to_unit(self, value: float) -> float:
        """``value`` mapped to [0, 1] (logarithmically for a log-scale parameter)."""
        if self.log_scale:
            return math.log(value / self.low) / math.log(self.high / self.low)
        return (value - self.low) / (self.high - self.low)

    def from_unit(self, u: float) -> float:
        """The value at ``u`` in [0, 1] (clipped; rounded for an integer parameter)."""
        u = min(1.0, max(0.0, float(u)))
        if self.log_scale:
            v = self.low * (self.high / self.low) ** u
        else:
            v = self.low + u * (self.high - self.low)
        if self.integer:
            v = float(round(v))
        return min(self.high, max(self.low, v))


_HAND = (
    "hand endpoint stiffness 200-1000 N/m (Mussa-Ivaldi, Hogan & Bizzi 1985) on a 0.1-0.5 m "
    "lever, to 2-4 × by co-contraction"
)

UNPUBLISHED: tuple[UnpublishedParameter, ...] = (
    UnpublishedParameter(
        "arm_stiffness",
        "operator.arm.stiffness_nm_per_rad",
        10.0,
        300.0,
        "N m/rad",
        _HAND,
        log_scale=True,
    ),
    UnpublishedParameter(
        "arm_damping",
        "operator.arm.damping_nm_s_per_rad",
        0.1,
        5.0,
        "N m s/rad",
        "hand viscosity 5-20 N s/m (Tsuji et al. 1995) on a 0.1-0.5 m lever",
        log_scale=True,
    ),
    UnpublishedParameter(
        "handle_inertia",
        "operator.handle_inertia_kg_m2",
        0.005,
        0.1,
        "kg m^2",
        "a 0.4-0.6 kg hand (Winter: 0.6 % of body mass) with a handle at 0.1-0.4 m",
        log_scale=True,
    ),
    UnpublishedParameter(
        "excitation_rms",
        "operator.angle_rms_rad",
        0.02,
        0.15,
        "rad",
        "below 0.02 rad the output encoder's 3.1 mrad counts dominate; above 0.15 rad "
        "k_v = 60 N m/rad asks 9 N m rms, the drive's current limit",
    ),
    UnpublishedParameter(
        "excitation_corner",
        "operator.corner_frequency_hz",
        0.5,
        4.0,
        "Hz",
        "a hand moves a shaft deliberately up to 2-4 Hz with large amplitude; tremor "
        "(8-12 Hz) is not a movement",
        log_scale=True,
    ),
    UnpublishedParameter(
        "velocity_filter",
        "impedance_velocity_filter_hz",
        1.5,
        20.0,
        "Hz",
        "above 20 Hz the encoder's quantisation makes b_v θ̇ chatter at the current limit "
        "(ExperimentConfig); below 1.5 Hz the damping term lags in the 0.2-1 Hz band it is read",
        log_scale=True,
    ),
    UnpublishedParameter(
        "peak_current",
        "sea.drive.peak_current_a",
        5.0,
        10.0,
        "A",
        "the EPOS 24/5 gives at most 10 A (hardware reference); the limit a user sets is at "
        "least the continuous current",
    ),
    UnpublishedParameter(
        "continuous_current",
        "sea.drive.continuous_current_a",
        2.5,
        5.0,
        "A",
        "the EPOS 24/5's 5 A continuous at most; half of it for a conservative setting "
        "(the RE 40 allows 6 A, the paper's 0.181 N m)",
    ),
    UnpublishedParameter(
        "thermal_time_constant",
        "sim.thermal_time_constant_s",
        15.0,
        120.0,
        "s",
        "a factor 2.8 about the RE 40's datasheet winding constant 41.6 s: the value a user "
        "enters in the EPOS (0x6410) and the motor's mounting are not published",
        log_scale=True,
    ),
    UnpublishedParameter(
        "gear_efficiency",
        "sea.gear.efficiency",
        0.5525,
        0.75,
        "",
        "the paper's 15 N m requirement needs at least 0.5525; a 150:1 single-start worm "
        "gives well under 0.75",
    ),
    UnpublishedParameter(
        "gear_friction",
        "sea.gear.coulomb_friction_nm",
        0.0,
        3.0,
        "N m",
        "up to 10 % of the drivetrain's 27 N m continuous torque at the output",
    ),
    UnpublishedParameter(
        "delay",
        "loop.delay_samples",
        0.0,
        2.0,
        "samples",
        "PC to drive over CAN with a non-real-time PC at 200 Hz: 0-10 ms",
        integer=True,
    ),
    UnpublishedParameter(
        "knee_resisting_stiffness",
        "people.resisting.stiffness_nm_per_rad",
        50.0,
        500.0,
        "N m/rad",
        "the knee's dynamic stiffness under co-contraction, a few hundred N m/rad "
        "(Zhang et al. 1998)",
        log_scale=True,
    ),
    UnpublishedParameter(
        "knee_compliant_stiffness",
        "people.compliant.stiffness_nm_per_rad",
        1.0,
        30.0,
        "N m/rad",
        "a relaxed knee: a few N m/rad (Zhang et al. 1998)",
        log_scale=True,
    ),
    UnpublishedParameter(
        "knee_walking_damping",
        "people.walking.damping_nm_s_per_rad",
        0.5,
        10.0,
        "N m s/rad",
        "knee damping in gait, about 0.5-10 N m s/rad (Zhang et al. 1998)",
        log_scale=True,
    ),
    UnpublishedParameter(
        "push_torque",
        "gait.push_torque_nm",
        1.0,
        15.0,
        "N m",
        "a subject's push of Fig. 21(b), up to the 15 N m the orthosis is designed for",
    ),
)
"""Every unpublished parameter kneesea varies, in table order (``docs/calibration.md``)."""

_BY_NAME = {p.name: p for p in UNPUBLISHED}


def unpublished(name: str) -> UnpublishedParameter:
    """The parameter called ``name``; :class:`UnpublishedValueError` lists the names if none."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise UnpublishedValueError(
            "unpublished parameter", name, f"must be one of {', '.join(_BY_NAME)}"
        ) from None


def default_values(
    config: ExperimentConfig | None = None,
    parameters: Sequence[UnpublishedParameter] = UNPUBLISHED,
) -> dict[str, float]:
    """``{name: value}`` of each parameter in ``config`` (default: the defaults)."""
    return {p.name: p.default(config) for p in parameters}


def overrides_of(values: Mapping[str, float]) -> dict[str, Any]:
    """``{dotted path: value}`` of a set of values, checked against the ranges."""
    out: dict[str, Any] = {}
    for name, value in values.items():
        p = unpublished(name)
        v = p.check(value)
        out[p.path] = int(v) if p.integer else v
    return out


def apply_unpublished(config: ExperimentConfig, values: Mapping[str, float]) -> ExperimentConfig:
    """``config`` with each named unpublished parameter set to its value.

    Raises
    ------
    UnpublishedValueError
        An unknown name or a value outside its admissible range.
    """
    cfg = apply_overrides(config, overrides_of(values))
    # the peak limit is checked against the continuous one by DriveParams; both ranges keep
    # it satisfied, so any admissible set builds
    assert dataclasses.is_dataclass(cfg)
    return cfg


def to_unit(
    values: Mapping[str, float], parameters: Sequence[UnpublishedParameter] = UNPUBLISHED
) -> NDArray[np.float64]:
    """The values of ``parameters`` (in that order) mapped to the unit cube."""
    return np.array([p.to_unit(float(values[p.name])) for p in parameters])


def from_unit(
    u: Sequence[float] | NDArray[np.float64],
    parameters: Sequence[UnpublishedParameter] = UNPUBLISHED,
) -> dict[str, float]:
    """``{name: value}`` at a point ``u`` of the unit cube (one coordinate per parameter)."""
    if len(u) != len(parameters):
        raise ValueError(f"from_unit: {len(u)} coordinates for {len(parameters)} parameters")
    return {p.name: p.from_unit(float(x)) for p, x in zip(parameters, u, strict=True)}
