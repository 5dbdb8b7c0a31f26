"""Load torque from the spring deflection, with the paper's backlash compensation (Fig. 7).

The deflection the encoders see is δ = θ_m/N − θ_l (rad): the worm wheel position inferred
from the motor encoder minus the output encoder. The worm gear's backlash (±b) puts a dead
zone into the measured torque–deflection curve; the paper fits a line in compression
(δ > 0) and one in extension (δ < 0), then replaces the curve within ±δ_k (0.01 rad) by two
lines from the origin to the regression lines at ±δ_k, so that small torques are estimated.

Examples
--------
>>> est = BacklashCompensatedSpring.from_stiffness(103.0, 106.0, backlash_rad=0.0044)
>>> round(est.torque(0.02), 4)    # compression, on the regression line 106 (δ − b)
1.6536
>>> round(est.torque(-0.005), 4)  # extension, inside the knee: on the line through the origin
-0.2884
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Protocol, overload

import numpy as np
from numpy.typing import NDArray

from kneesea.control.lti import Vector
from kneesea.model.params import si
from kneesea.model.validation import Finite, NonNegative, Positive, Validated

__all__ = [
    "BacklashCompensatedSpring",
    "LinearSpring",
    "PiecewiseLinear",
    "TorqueEstimator",
    "deflection_rad",
    "piecewise_linear",
]


def deflection_rad(motor_angle_rad: float, output_angle_rad: float, gear_ratio: float) -> float:
    """δ = θ_m/N − θ_l (rad): the spring deflection estimate of section 4.1."""
    return motor_angle_rad / gear_ratio - output_angle_rad


def piecewise_linear(lower: Vector, slope: Vector, offset: Vector, x: float) -> float:
    """slope[i] x + offset[i] for the last segment i whose lower bound is ≤ x.

    The one evaluation of every torque estimator: the estimators' :meth:`torque`, the runtime
    and the compiled kernel (which compiles this function) all run it. ``lower`` ascends and
    ``lower[0]`` is −∞.
    """
    i = len(lower) - 1
    while i > 0 and x < lower[i]:
        i -= 1
    return slope[i] * x + offset[i]


@dataclass(frozen=True)
class PiecewiseLinear:
    """A torque estimator as the table both engines run (:func:`piecewise_linear`).

    Attributes
    ----------
    lower
        Lower bound of each segment's deflection (rad), ascending, the first −∞; a segment
        holds from its bound (inclusive) to the next one (exclusive).
    slope, offset
        τ = slope δ + offset on each segment (N m/rad, N m).
    """

    lower: tuple[float, ...]
    slope: tuple[float, ...]
    offset: tuple[float, ...]

    def __post_init__(self) -> None:
        n = len(self.lower)
        if n == 0 or len(self.slope) != n or len(self.offset) != n:
            raise ValueError("PiecewiseLinear: lower, slope and offset need the same length >= 1")
        if self.lower[0] != -math.inf or any(
            b <= a for a, b in zip(self.lower, self.lower[1:], strict=False)
        ):
            raise ValueError("PiecewiseLinear.lower must start at -inf and strictly ascend")

    def torque(self, deflection: float) -> float:
        """Torque (N m) at a deflection (rad)."""
        return piecewise_linear(self.lower, self.slope, self.offset, deflection)

    def torque_array(self, deflection: NDArray[np.float64]) -> NDArray[np.float64]:
        """Vectorised :meth:`torque` (same segments, same arithmetic)."""
        d = np.asarray(deflection, dtype=float)
        i = np.searchsorted(np.asarray(self.lower), d, side="right") - 1
        i = np.where(np.isnan(d), len(self.lower) - 1, np.maximum(i, 0))
        return np.asarray(self.slope)[i] * d + np.asarray(self.offset)[i]


class TorqueEstimator(Protocol):
    """Maps a deflection estimate (rad) to a load-torque estimate (N m).

    Adding an estimator is one edit: a class whose :meth:`table` gives its piecewise-linear
    map; the runtime and the compiled kernel run that table.
    """

    def torque(self, deflection: float) -> float:
        """Load torque (N m) for a deflection (rad)."""
        ...

    def table(self) -> PiecewiseLinear:
        """The map as segments (what both engines run)."""
        ...


def _evaluate(
    table: PiecewiseLinear, deflection: float | NDArray[np.float64]
) -> float | NDArray[np.float64]:
    if isinstance(deflection, np.ndarray) and deflection.ndim > 0:
        return table.torque_array(deflection)
    return table.torque(float(deflection))


@dataclass(frozen=True, kw_only=True)
class LinearSpring(Validated):
    """τ = k_s δ: the model's spring, no backlash compensation."""

    stiffness_nm_per_rad: float = si("spring stiffness (N m/rad)", Positive())

    @functools.cached_property
    def _table(self) -> PiecewiseLinear:
        return PiecewiseLinear((-math.inf,), (self.stiffness_nm_per_rad,), (0.0,))

    def table(self) -> PiecewiseLinear:
        """One segment: τ = k_s δ."""
        return self._table

    @overload
    def torque(self, deflection: float) -> float: ...
    @overload
    def torque(self, deflection: NDArray[np.float64]) -> NDArray[np.float64]: ...
    def torque(self, deflection: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
        """Load torque (N m) for a deflection (rad)."""
        return _evaluate(self._table, deflection)


@dataclass(frozen=True, kw_only=True)
class BacklashCompensatedSpring(Validated):
    """Piecewise-linear torque estimate of Fig. 7(d).

    Beyond ±``knee_rad`` the regression lines τ = k_c δ + c_c (compression) and
    τ = k_e δ + c_e (extension) are used; within, straight lines through the origin that meet
    the regression lines at ±``knee_rad``.

    Attributes
    ----------
    compression_slope_nm_per_rad, compression_offset_nm
        Regression line for δ > 0: slope (N m/rad) and intercept (N m).
    extension_slope_nm_per_rad, extension_offset_nm
        Regression line for δ < 0.
    knee_rad
        Deflection at which the compensation lines meet the regression (paper: 0.01 rad).
    """

    compression_slope_nm_per_rad: float = si("compression regression slope (N m/rad)")
    compression_offset_nm: float = si("compression regression intercept (N m)", Finite())
    extension_slope_nm_per_rad: float = si("extension regression slope (N m/rad)")
    extension_offset_nm: float = si("extension regression intercept (N m)", Finite())
    knee_rad: float = si("compensation knee (rad)", Positive(), default=0.01)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.torque_at_knee_compression <= 0 or self.torque_at_knee_extension >= 0:
            raise ValueError(
                f"{type(self).__name__}: the regression lines must give positive torque at "
                f"+knee_rad and negative torque at -knee_rad (got "
                f"{self.torque_at_knee_compression:.4g} and {self.torque_at_knee_extension:.4g} N m);"
                " is knee_rad larger than the backlash?"
            )

    @classmethod
    def from_stiffness(
        cls,
        extension_nm_per_rad: float,
        compression_nm_per_rad: float,
        *,
        backlash_rad: float,
        knee_rad: float = 0.01,
    ) -> BacklashCompensatedSpring:
        """Regression lines τ = k_c (δ − b) and τ = k_e (δ + b) of an ideal backlash ±b."""
        NonNegative().check(cls.__name__, "backlash_rad", backlash_rad)
        return cls(
            compression_slope_nm_per_rad=compression_nm_per_rad,
            compression_offset_nm=-compression_nm_per_rad * backlash_rad,
            extension_slope_nm_per_rad=extension_nm_per_rad,
            extension_offset_nm=extension_nm_per_rad * backlash_rad,
            knee_rad=knee_rad,
        )

    @property
    def torque_at_knee_compression(self) -> float:
        """Regression torque at +knee (N m)."""
        return self.compression_slope_nm_per_rad * self.knee_rad + self.compression_offset_nm

    @property
    def torque_at_knee_extension(self) -> float:
        """Regression torque at −knee (N m)."""
        return -self.extension_slope_nm_per_rad * self.knee_rad + self.extension_offset_nm

    @property
    def small_signal_stiffness_nm_per_rad(self) -> tuple[float, float]:
        """Slopes of the two compensation lines (extension, compression), N m/rad."""
        return (
            -self.torque_at_knee_extension / self.knee_rad,
            self.torque_at_knee_compression / self.knee_rad,
        )

    @functools.cached_property
    def _table(self) -> PiecewiseLinear:
        k = self.knee_rad
        return PiecewiseLinear(
            lower=(-math.inf, math.nextafter(-k, math.inf), 0.0, k),
            slope=(
                self.extension_slope_nm_per_rad,
                -self.torque_at_knee_extension / k,
                self.torque_at_knee_compression / k,
                self.compression_slope_nm_per_rad,
            ),
            offset=(self.extension_offset_nm, 0.0, 0.0, self.compression_offset_nm),
        )

    def table(self) -> PiecewiseLinear:
        """Four segments: extension line (δ ≤ −knee), the two compensation lines through the
        origin (−knee < δ < 0, 0 ≤ δ < knee), compression line (δ ≥ knee)."""
        return self._table

    @overload
    def torque(self, deflection: float) -> float: ...
    @overload
    def torque(self, deflection: NDArray[np.float64]) -> NDArray[np.float64]: ...
    def torque(self, deflection: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
        """Load torque estimate (N m) for a deflection (rad); vectorised over arrays."""
        return _evaluate(self._table, deflection)
