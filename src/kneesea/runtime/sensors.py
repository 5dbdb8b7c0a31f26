"""From raw drive feedback to SI angles: encoder scaling, calibration zeros, knee velocity.

:class:`SensorModel` knows the encoders and the gear; :class:`SensorEstimator` adds the
zeros found by the calibration and the filtered differentiator
(:func:`kneesea.control.filters.velocity_filter`) that estimates the knee velocity for the
damping term of eq. (17) and for the gait-phase detector. Its ``step`` is pure.

Examples
--------
>>> from kneesea.hal import DriveFeedback, DriveState
>>> est = SensorEstimator(SensorModel(), rate_hz=200.0)
>>> fb = DriveFeedback(0.0, 4096 * 150 // 4, 500, 0.0, 0.0, DriveState.ENABLED)
>>> st, m = est.step(est.initial_state(fb, Zeros(referenced=True)), fb)
>>> round(m.knee_angle_rad, 4), round(m.deflection_rad, 4)   # a quarter turn on both sides
(1.5708, 0.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from kneesea.control.filters import velocity_filter
from kneesea.control.lti import DiscreteStateSpace, rest_state_gain, step_flat
from kneesea.hal import DriveFeedback
from kneesea.model.params import SEAParams, si
from kneesea.model.validation import Finite, IntRange, Validated

__all__ = ["Measurement", "SensorEstimator", "SensorModel", "Zeros"]


@dataclass(frozen=True, kw_only=True)
class SensorModel(Validated):
    """Encoders and gear as the runtime needs them (defaults: the paper's).

    Attributes
    ----------
    motor_counts_per_rev
        Motor encoder quadcounts per motor revolution [4096].
    output_counts_per_rev
        Output encoder quadcounts per output revolution [2000].
    gear_ratio
        N [150].
    velocity_cutoff_hz
        Corner of the knee-velocity differentiator (Hz) [20].
    """

    motor_counts_per_rev: int = si("motor encoder counts/rev", IntRange(4, 1 << 24), default=4096)
    output_counts_per_rev: int = si("output encoder counts/rev", IntRange(4, 1 << 24), default=2000)
    gear_ratio: float = si("gear ratio N", default=150.0)
    velocity_cutoff_hz: float = si("knee velocity filter corner (Hz)", default=20.0)

    @classmethod
    def from_sea(cls, sea: SEAParams, velocity_cutoff_hz: float = 20.0) -> SensorModel:
        """The model of an SEA's encoders and gear."""
        return cls(
            motor_counts_per_rev=sea.motor_encoder.counts_per_rev,
            output_counts_per_rev=sea.output_encoder.counts_per_rev,
            gear_ratio=sea.gear.ratio,
            velocity_cutoff_hz=velocity_cutoff_hz,
        )


@dataclass(frozen=True, kw_only=True)
class Zeros(Validated):
    """Encoder counts at which the deflection and the knee angle are zero.

    Attributes
    ----------
    motor_counts, output_counts
        The counts at the calibration's backlash centre.
    knee_angle_at_zero_rad
        Knee angle of the calibration pose (rad) [0: shank vertical, full extension].
    referenced
        True once set by a calibration (before, the zeros are the first sample's counts and
        only differences are meaningful).
    """

    motor_counts: int = si("motor zero (counts)", IntRange(-(1 << 62), 1 << 62), default=0)
    output_counts: int = si("output zero (counts)", IntRange(-(1 << 62), 1 << 62), default=0)
    knee_angle_at_zero_rad: float = si(
        "knee angle of the calibration pose (rad)", Finite(), default=0.0
    )
    referenced: bool = False


class Measurement(NamedTuple):
    """One cycle's sensor values in SI units (an immutable named record, made every cycle).

    Attributes
    ----------
    motor_angle_rad
        θ_m at the motor shaft (rad).
    knee_angle_rad
        θ_l, the output (knee) angle (rad).
    knee_velocity_rad_s
        Filtered knee velocity (rad/s).
    deflection_rad
        θ_m/N − θ_l (rad).
    """

    motor_angle_rad: float
    knee_angle_rad: float
    knee_velocity_rad_s: float
    deflection_rad: float


class EstimatorState(NamedTuple):
    """Zeros and the differentiator state."""

    zeros: Zeros
    filter_state: tuple[float, ...]


class SensorEstimator:
    """Counts → :class:`Measurement`, with the knee-velocity filter at ``rate_hz``."""

    def __init__(self, model: SensorModel, rate_hz: float) -> None:
        self.model = model
        self.rate_hz = float(rate_hz)
        self._filter: DiscreteStateSpace = velocity_filter(
            min(model.velocity_cutoff_hz, 0.45 * rate_hz), rate_hz
        )
        self._flat = self._filter.flat()
        f = self._flat
        self._abcd = (f.a, f.b, f.c, f.d)  # the hot path's arguments, looked up once
        self._gear = float(model.gear_ratio)
        self._rest = rest_state_gain(self._filter)
        self._rad_per_count_m = 2.0 * math.pi / model.motor_counts_per_rev
        self._rad_per_count_l = 2.0 * math.pi / model.output_counts_per_rev

    @property
    def velocity_filter(self) -> DiscreteStateSpace:
        """The knee-velocity differentiator (rad → rad/s) at ``rate_hz``."""
        return self._filter

    def angles(self, feedback: DriveFeedback, zeros: Zeros) -> tuple[float, float]:
        """(motor angle, knee angle) in rad for ``feedback`` and ``zeros``."""
        theta_m = (feedback.motor_position_counts - zeros.motor_counts) * self._rad_per_count_m
        theta_l = (
            feedback.output_position_counts - zeros.output_counts
        ) * self._rad_per_count_l + zeros.knee_angle_at_zero_rad
        return theta_m, theta_l

    def initial_state(self, feedback: DriveFeedback, zeros: Zeros | None = None) -> EstimatorState:
        """Filter at rest at the current knee angle; zeros default to the current counts."""
        z = zeros or Zeros(
            motor_counts=feedback.motor_position_counts,
            output_counts=feedback.output_position_counts,
        )
        _, theta_l = self.angles(feedback, z)
        return EstimatorState(z, tuple(g * theta_l for g in self._rest))

    def step(
        self, state: EstimatorState, feedback: DriveFeedback
    ) -> tuple[EstimatorState, Measurement]:
        """One sample. Pure."""
        zeros = state.zeros
        theta_m = (feedback.motor_position_counts - zeros.motor_counts) * self._rad_per_count_m
        theta_l = (
            feedback.output_position_counts - zeros.output_counts
        ) * self._rad_per_count_l + zeros.knee_angle_at_zero_rad
        x = state.filter_state
        xn = [0.0] * len(x)
        w = step_flat(*self._abcd, x, (theta_l,), xn)
        meas = Measurement(theta_m, theta_l, w, theta_m / self._gear - theta_l)
        return EstimatorState(zeros, tuple(xn)), meas
