"""The safety limits the supervisor enforces: one frozen, validated dataclass with defaults.

Every number here is configuration (a clinician may tighten it); the defaults are the issue's
(torque 15 N m, slew 500 N m/s, soft knee range −5°…110°, 55 rpm) plus the choices documented
in ``docs/safety.md`` (hard range −10°…120°, plausibility bounds of the encoder checks).

Examples
--------
>>> lim = SafetyLimits()
>>> lim.torque_limit_nm, round(lim.max_knee_speed_rad_s, 3)
(15.0, 5.76)
>>> SafetyLimits(torque_limit_nm=float("nan"))
Traceback (most recent call last):
...
kneesea.model.validation.ParameterError: SafetyLimits.torque_limit_nm = nan is not allowed: must be a finite number > 0
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from kneesea.model.params import si
from kneesea.model.validation import (
    IntRange,
    NonNegative,
    ParameterError,
    Positive,
    Range,
    Validated,
)
from kneesea.safety.drivetrain import DrivetrainBounds, paper_drivetrain
from kneesea.units import rpm_to_rad_s

__all__ = ["TIME_SLACK_S", "SafetyLimits"]

_ANGLE = Range(-math.pi, math.pi)
TIME_SLACK_S = 1e-9
"""Slack (s) of the time limits: a float sum of whole periods at the limit is not beyond it."""


@dataclass(frozen=True, kw_only=True)
class SafetyLimits(Validated):
    """What the supervisor allows. Angles are knee (output) angles, flexion positive.

    Attributes
    ----------
    torque_limit_nm
        |τ_d| above this is clamped (N m) [15].
    torque_slew_nm_per_s
        |dτ_d/dt| above this is clamped (N m/s) [500].
    soft_min_knee_rad, soft_max_knee_rad
        Soft range (rad) [−5°, 110°]: outside it no torque pushing further out is sent.
    hard_min_knee_rad, hard_max_knee_rad
        Hard range (rad) [−10°, 120°]: outside it the supervisor stops in the same cycle.
    max_knee_speed_rad_s
        Knee speed above this stops (rad/s) [55 rpm ≈ 5.76 rad/s].
    knee_speed_window_s
        The knee speed is the finite difference of the output angle over at least this
        window (s) [0.01: two cycles at 200 Hz, so one count is 0.31 rad/s of speed].
    max_stale_s
        Longest time without a fresh sample (motor PDO data, or output encoder) that is
        tolerated (s) [0.015: the loop then acts on data as old as a stall leaves it, the same
        bound for the same reason (``max_stall_s``); 3 cycles at 200 Hz, 15 at 1 kHz].
    max_stall_s
        Longest time the loop may go without a cycle (s) [0.015]: the host watchdog trips once
        this long has passed since the last cycle began, and a cycle that begins more than this
        after the previous one (its skipped deadlines included) latches ``loop-stall``. A time,
        not a count of cycles, so the rule means the same at every rate (3 cycles at 200 Hz,
        7.5 at 500 Hz, 15 at 1 kHz). Meanwhile the drive runs on the last velocity command, at
        most ``max_motor_velocity_rad_s`` (8200 rpm) through the gear: 5.72 rad/s at the worm
        wheel, which crosses the 5° between the soft and the hard knee range in 15.2 ms
        (:meth:`stall_travel_rad`; ``docs/safety.md``).
    max_skipped_fraction, overrun_window_s
        More than this fraction of the deadlines of the last ``overrun_window_s`` skipped is a
        fault: the loop no longer keeps its rate [25 % of 1 s]. Isolated overruns are
        normal on a shared machine and are only counted.
    max_overrun_span_s
        Overrunning cycles in a row that together span at least this long (s) — each counts
        its (skipped + 1) periods — are a fault [0.05: five cycles at 200 Hz each one deadline
        late, as the former "5 in a row" at 200 Hz; 25 such cycles at 1 kHz]. A time, so it
        means the same at every rate: the loop has run at half its rate or less for 50 ms,
        a third of the period of the 6–10 Hz closed torque loop.
    max_deflection_rad
        |θ_m/N − θ_l| beyond this means the encoders disagree (rad) [0.28 = backlash 0.0044
        + 1.5 × 15 N m / 82 N m/rad, the softest paper spring: the deflection of a person
        pushing 50 % beyond a saturated set-point].
    max_plausible_knee_speed_rad_s, max_plausible_motor_speed_rad_s
        A one-sample change implying more than these speeds is an encoder spike
        [20 rad/s at the knee, over the interval plus ``sample_jitter_s`` of dating
        uncertainty (at 1 kHz two output samples were dated 0.1 ms apart: one count would
        have been 31 rad/s); 1.5 × 8200 rpm at the motor].
    motor_velocity_consistency_rad_s, sample_jitter_s
        A motor-encoder change further than (this × the sample interval + ``sample_jitter_s``
        × the speed) outside the drive's measured velocities at the two ends of the sample,
        times the interval, is a spike [50 rad/s; 5 ms: a sample whose answer came late may be
        dated one 200 Hz period wrong].
    frozen_cycles
        Samples without a count change, while motion is expected, that make a frozen
        encoder [2].
    frozen_min_current_a
        The motor encoder counts as frozen only while |current| ≥ this (A) [0.05].
    frozen_min_expected_motor_travel_rad
        Travel of the motor shaft (rad) expected from the commanded velocity over one cycle
        above which a still motor encoder is suspicious [0.01 ≈ 6.5 counts of 4096] — unless
        the drive's measured velocity changed sign over the sample (the motor reversed).
    frozen_min_knee_travel_rad
        Least knee travel since the last output-count change that must have crossed an encoder
        edge (rad) [0.0038 ≈ 1.2 counts of 2000]. The travel is bounded below from the speed
        at that change minus ``knee_speed_uncertainty_rad_s``, decelerating at
        ``max_knee_deceleration_rad_s2``.
    knee_speed_uncertainty_rad_s
        How much the windowed knee speed may exceed the true one (rad/s) [0.8: one count
        over the 10 ms window, 0.31, plus the window's lag at the largest deceleration, 0.5].
    max_knee_deceleration_rad_s2
        Largest deceleration the knee can have (rad/s²) [100; walking at 1.1 s per cycle
        peaks at 77 rad/s² on the normal gait]. Also taken as the bound of its acceleration
        (the windowed speed may under-read the true one by ``knee_speed_uncertainty_rad_s``).
        :meth:`frozen_output_detection_speed_rad_s` is the detection limit these imply; an
        output that moves another load states its own (:meth:`for_deceleration`).
    max_plausible_torque_request_nm
        A torque request beyond this (N m) is a defect of the mode, not a request to clamp:
        stop [10 000: no working mode asks more than k_v ≤ 1000 N m/rad × the 2.27 rad of the
        hard range + b_v ≤ 100 N m s/rad × 2 × 5.76 rad/s ≈ 3.4 kN m].
    max_measured_torque_nm
        |spring torque| the encoders show (the deflection through the spring's stiffness,
        once referenced) beyond this stops (N m) [16.5 = 1.1 × the 15 N m set-point limit:
        the set-point never exceeds 15 N m, the loop's overshoot and the torque estimate's
        quantisation (two output counts, 0.67 N m on the stiffer side of spring 3) stay below
        the extra 1.5 N m in normal use, and the 1.5 N m left to 1.2 × the limit cover the
        rise during the one cycle of detection and the braking (``docs/safety.md``)].
    following_margin_rad_s, following_cycles
        The drive does not follow the command when the motor's measured velocity lies more
        than ``following_margin_rad_s`` outside the range of the last two velocity commands
        sent (physical rad/s, see ``velocity_command_gain``) and is no closer to it than in the
        previous sample, in ``following_cycles`` fresh samples in a row [60 rad/s, 2 samples:
        see ``docs/safety.md`` for the margin, measured in normal use; two samples because a
        sample may be dated one period wrong].
    velocity_command_gain
        Physical motor velocity per unit of commanded velocity (-) [1;
        :attr:`~kneesea.units.VelocityUnitReading.loop_gain` of the as-built reading].
    max_motor_velocity_rad_s
        Largest motor-velocity command sent (rad/s) [8200 rpm]; beyond is clamped.
    max_direct_motor_velocity_rad_s
        Largest direct motor-velocity request (calibration) (rad/s) [10].
    drivetrain
        What the current/torque consistency rule knows of the drivetrain, and its margin and
        persistence [:func:`~kneesea.safety.drivetrain.paper_drivetrain`: ``paper_sea()``].
    """

    torque_limit_nm: float = si("torque set-point limit (N m)", default=15.0)
    torque_slew_nm_per_s: float = si("torque set-point slew limit (N m/s)", default=500.0)
    soft_min_knee_rad: float = si("soft range lower bound (rad)", _ANGLE, default=math.radians(-5))
    soft_max_knee_rad: float = si("soft range upper bound (rad)", _ANGLE, default=math.radians(110))
    hard_min_knee_rad: float = si("hard range lower bound (rad)", _ANGLE, default=math.radians(-10))
    hard_max_knee_rad: float = si("hard range upper bound (rad)", _ANGLE, default=math.radians(120))
    max_knee_speed_rad_s: float = si("knee speed limit (rad/s)", default=rpm_to_rad_s(55.0))
    knee_speed_window_s: float = si("knee speed finite-difference window (s)", default=0.01)
    max_stale_s: float = si(
        "tolerated time without fresh feedback (s)", Range(0.0, 1.0), default=0.015
    )
    max_stall_s: float = si("longest loop stall (s)", Range(0.0, 1.0, low_open=True), default=0.015)
    max_skipped_fraction: float = si(
        "largest fraction of deadlines skipped per window", Range(0.0, 1.0), default=0.25
    )
    overrun_window_s: float = si("overrun counting window (s)", default=1.0)
    max_overrun_span_s: float = si(
        "time spanned by overrunning cycles in a row that is a fault (s)",
        Range(0.0, 10.0, low_open=True),
        default=0.05,
    )
    max_deflection_rad: float = si("largest plausible deflection (rad)", default=0.28)
    max_plausible_knee_speed_rad_s: float = si("encoder spike bound, knee (rad/s)", default=20.0)
    max_plausible_motor_speed_rad_s: float = si(
        "encoder spike bound, motor (rad/s)", default=1.5 * rpm_to_rad_s(8200.0)
    )
    motor_velocity_consistency_rad_s: float = si(
        "motor encoder / velocity consistency margin (rad/s)", default=50.0
    )
    sample_jitter_s: float = si(
        "uncertainty of a sampling instant (s)", NonNegative(), default=0.005
    )
    frozen_cycles: int = si(
        "samples without change for a frozen encoder", IntRange(1, 1000), default=2
    )
    frozen_min_current_a: float = si(
        "current above which the motor must move (A)", NonNegative(), default=0.05
    )
    frozen_min_expected_motor_travel_rad: float = si(
        "expected motor travel per cycle that must show (rad)", default=0.01
    )
    frozen_min_knee_travel_rad: float = si(
        "knee travel that must cross an encoder edge (rad)", default=0.0038
    )
    knee_speed_uncertainty_rad_s: float = si(
        "uncertainty of the windowed knee speed (rad/s)", NonNegative(), default=0.8
    )
    max_knee_deceleration_rad_s2: float = si("largest knee deceleration (rad/s^2)", default=100.0)
    max_plausible_torque_request_nm: float = si(
        "largest plausible torque request (N m)", default=10_000.0
    )
    max_measured_torque_nm: float = si("hard limit of the measured torque (N m)", default=16.5)
    following_margin_rad_s: float = si(
        "velocity-following margin (rad/s at the motor)", default=60.0
    )
    following_cycles: int = si("samples off the command that stop", IntRange(1, 1000), default=2)
    velocity_command_gain: float = si("physical motor velocity per commanded unit (-)", default=1.0)
    max_motor_velocity_rad_s: float = si(
        "largest motor-velocity command (rad/s)", Positive(), default=rpm_to_rad_s(8200.0)
    )
    max_direct_motor_velocity_rad_s: float = si(
        "largest direct motor-velocity request (rad/s)", default=10.0
    )
    drivetrain: DrivetrainBounds = field(
        default_factory=paper_drivetrain, metadata={"doc": "current/torque consistency"}
    )

    def for_command_gain(self, gain: float) -> SafetyLimits:
        """These limits for a drive that turns the motor at ``gain`` × the command (-).

        With the as-built reading (the drive takes the rad/s number as rpm) the motor turns at
        the unit gain × the command. The rules that compare a command with the motor are
        physical: ``velocity_command_gain`` is set to ``gain`` (the drive-not-following rule
        applies it), and the two limits compared with the raw command — the motor-velocity
        limit and the travel a command must make for the frozen-encoder rule — are divided by
        it, so they are physically unchanged. One rule for ``kneesea run`` and ``reproduce``.

        >>> lim = SafetyLimits().for_command_gain(0.5)
        >>> round(lim.max_motor_velocity_rad_s / SafetyLimits().max_motor_velocity_rad_s, 3)
        2.0
        """
        if not (math.isfinite(gain) and gain > 0):
            raise ParameterError(type(self).__name__, "gain", gain, "must be > 0")
        if gain == 1.0:
            return self
        return dataclasses.replace(
            self,
            velocity_command_gain=gain,
            max_motor_velocity_rad_s=self.max_motor_velocity_rad_s / gain,
            frozen_min_expected_motor_travel_rad=self.frozen_min_expected_motor_travel_rad / gain,
        )

    def for_deceleration(
        self, deceleration_rad_s2: float, output_counts_per_rev: int
    ) -> SafetyLimits:
        """These limits for an output whose load decelerates at up to ``deceleration_rad_s2``
        (rad/s²) — another load than a walking leg — with the windowed knee speed's
        uncertainty that goes with it for an output encoder of ``output_counts_per_rev``
        counts: one count over the window plus the window's lag at that deceleration,
        q/w + a w/2 (0.81 rad/s for the defaults' 100 rad/s² and 2000 counts, the 0.8 of
        ``knee_speed_uncertainty_rad_s``). Only the frozen-output rule uses the two.

        >>> lim = SafetyLimits().for_deceleration(250.0, 2000)
        >>> lim.max_knee_deceleration_rad_s2, round(lim.knee_speed_uncertainty_rad_s, 2)
        (250.0, 1.56)
        >>> round(lim.frozen_output_detection_speed_rad_s(0.005), 2)
        4.51
        """
        owner = type(self).__name__
        for name, value in (
            ("deceleration_rad_s2", deceleration_rad_s2),
            ("output_counts_per_rev", output_counts_per_rev),
        ):
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(owner, name, value, "must be > 0")
        w = self.knee_speed_window_s
        return dataclasses.replace(
            self,
            max_knee_deceleration_rad_s2=deceleration_rad_s2,
            knee_speed_uncertainty_rad_s=2 * math.pi / output_counts_per_rev / w
            + 0.5 * deceleration_rad_s2 * w,
        )

    def is_stall(self, interval_s: float) -> bool:
        """Whether ``interval_s`` (s) between two cycle starts (or since the last one) is a
        loop stall: longer than ``max_stall_s``, with 1 ns of slack for the float sum of
        periods (3 × 5 ms at 200 Hz is exactly the limit, not beyond it).

        >>> lim = SafetyLimits()
        >>> lim.is_stall(3 * 0.005), lim.is_stall(4 * 0.005), lim.is_stall(16 * 0.001)
        (False, True, True)
        """
        return interval_s > self.max_stall_s + TIME_SLACK_S

    def is_stale(self, age_s: float) -> bool:
        """Whether ``age_s`` (s) since the last cycle that had a fresh sample is too long:
        beyond ``max_stale_s`` (with the same 1 ns of slack as :meth:`is_stall`).

        >>> SafetyLimits().is_stale(3 * 0.005), SafetyLimits().is_stale(16 * 0.001)
        (False, True)
        """
        return age_s > self.max_stale_s + TIME_SLACK_S

    def stall_travel_rad(self) -> float:
        """How far (rad) the worm wheel turns during the longest tolerated stall when the
        stale command is the largest one sent: ``max_stall_s`` × the physical motor-velocity
        limit (``max_motor_velocity_rad_s`` × ``velocity_command_gain``) / the gear ratio.

        A knee that follows the wheel unresisted moves as far; a held knee winds the spring by
        it. The default stays inside the 5° (0.087 rad) between the soft and the hard range:

        >>> lim = SafetyLimits()
        >>> round(lim.stall_travel_rad(), 4), round(lim.soft_min_knee_rad - lim.hard_min_knee_rad, 4)
        (0.0859, 0.0873)
        """
        motor = self.max_motor_velocity_rad_s * self.velocity_command_gain
        return self.max_stall_s * motor / self.drivetrain.gear_ratio

    def frozen_output_detection_speed_rad_s(self, period_s: float) -> float:
        """Least true knee speed (rad/s) at which a frozen output encoder is sure to stop the
        orthosis within ``frozen_cycles`` samples of ``period_s`` (s).

        The frozen rule counts a still sample only when the knee, leaving the last count change
        at (windowed speed − ``knee_speed_uncertainty_rad_s``) and braking at
        ``max_knee_deceleration_rad_s2`` a, must have travelled ``frozen_min_knee_travel_rad``
        d. That travel grows with the time since the change, so the first still sample, one
        period T after the change, decides: the lower speed bound must reach
        v₁ = d/T + aT/2 (or √(2ad) when the knee could stop within T). The windowed speed
        under-reads the true one by up to the same uncertainty u, hence v₁ + 2u. Below it the
        rule may need more samples, and below √(2ad) + 2u it is not sure to trip at all: a knee
        that slow could, for all the encoder shows, have stopped short of the next edge.

        >>> round(SafetyLimits().frozen_output_detection_speed_rad_s(0.005), 2)
        2.61
        """
        if not (math.isfinite(period_s) and period_s > 0):
            raise ParameterError(type(self).__name__, "period_s", period_s, "must be > 0")
        a, d, t = (
            self.max_knee_deceleration_rad_s2,
            self.frozen_min_knee_travel_rad,
            period_s,
        )
        v1 = d / t + 0.5 * a * t if d > 0.5 * a * t * t else math.sqrt(2.0 * a * d)
        return v1 + 2.0 * self.knee_speed_uncertainty_rad_s

    def __post_init__(self) -> None:
        super().__post_init__()
        owner = type(self).__name__
        order = (
            ("hard_min_knee_rad", "soft_min_knee_rad"),
            ("soft_min_knee_rad", "soft_max_knee_rad"),
            ("soft_max_knee_rad", "hard_max_knee_rad"),
        )
        for lo, hi in order:
            a, b = getattr(self, lo), getattr(self, hi)
            if not a < b:
                raise ParameterError(owner, lo, a, f"must be below {hi} = {b!r}")
        if not self.max_measured_torque_nm >= self.torque_limit_nm:
            raise ParameterError(
                owner,
                "max_measured_torque_nm",
                self.max_measured_torque_nm,
                f"must be at least torque_limit_nm = {self.torque_limit_nm!r}",
            )
        if not isinstance(self.drivetrain, DrivetrainBounds):
            raise ParameterError(owner, "drivetrain", self.drivetrain, "must be DrivetrainBounds")
