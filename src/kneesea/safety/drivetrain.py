"""What the supervisor knows of the drivetrain: enough to check the motor current against the
spring torque the encoders show (the current/torque consistency rule, ``docs/safety.md``).

The drive's current says how much torque the motor makes. Whatever the power flow, the worm
gear passes at least the forward efficiency η of the motor's net torque to the spring: driving
forwards |τ_s| = η N |τ_m|, back-driven |τ_s| = N |τ_m| / η_b ≥ N |τ_m|, and a self-locking
gear at rest can hold more but never less. So, with the net motor torque
τ_m = k_t i − J_m θ̈_m − B_m θ̇_m − c_m sgn (rotor and worm inertia, viscous and Coulomb friction
at the motor shaft) and the Coulomb friction c_o at the output, the spring torque in the
direction of the current is at least

    τ_low = (1 − u) η N (k_t |i| − J_m |θ̈_m| − B_m |θ̇_m| − c_m) − c_o

(u: the relative uncertainty of k_t and η). The encoders show at most k_max · max(δ sgn i, 0)
of it (δ the deflection, k_max the stiffer side of the spring; the backlash only lowers the
torque). A shortfall beyond ``margin_nm`` in ``min_cycles`` of the last ``window_cycles``
fresh samples means the spring torque the encoders show is not the one acting: stop.

Examples
--------
>>> b = DrivetrainBounds.from_sea(paper_sea(3))
>>> b.gear_ratio, b.efficiency, b.max_spring_stiffness_nm_per_rad
(150.0, 0.56, 106.0)
>>> round(b.margin_nm, 3), b.min_cycles, b.window_cycles
(0.666, 6, 12)
>>> round(b.least_spring_torque_nm(current_a=3.4, motor_speed_rad_s=0.0,
...                                motor_accel_rad_s2=0.0), 2)
6.28
>>> DrivetrainBounds.from_sea(paper_sea(3), min_cycles=13)
Traceback (most recent call last):
...
kneesea.model.validation.ParameterError: DrivetrainBounds.min_cycles = 13 is not allowed: must be at most window_cycles = 12
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from kneesea.model.params import SEAParams, paper_sea, si
from kneesea.model.validation import IntRange, NonNegative, ParameterError, Range, Validated

__all__ = ["DrivetrainBounds", "paper_drivetrain"]


@dataclass(frozen=True, kw_only=True)
class DrivetrainBounds(Validated):
    """Drivetrain parameters and the tolerance of the current/torque consistency rule.

    Attributes
    ----------
    gear_ratio
        N (-).
    torque_constant_nm_per_a
        k_t (N m/A).
    efficiency
        Forward efficiency η of the gear (-), the smallest share of the motor's net torque that
        reaches the spring in either power-flow direction.
    motor_inertia_kg_m2
        Rotor plus worm inertia at the motor shaft, J_eq / N² (kg m²).
    motor_viscous_nm_s_per_rad, motor_coulomb_nm
        Viscous and Coulomb friction at the motor shaft (N m s/rad, N m).
    output_coulomb_nm
        Coulomb friction at the output (N m).
    max_spring_stiffness_nm_per_rad
        The stiffer of the spring's two sides (N m/rad).
    parameter_uncertainty
        Relative uncertainty u of k_t·η (-) [0.2].
    margin_nm
        Shortfall (N m) tolerated per sample [two output-encoder counts of deflection at
        ``max_spring_stiffness_nm_per_rad``: the quantisation of the deflection].
    window_cycles, min_cycles
        The rule trips when ``min_cycles`` of the last ``window_cycles`` fresh samples fall
        short [6 of 12: three times the two samples by which the acceleration estimate, a
        difference of the drive's velocities, may lag a current transient; a sustained
        shortfall stops after exactly ``min_cycles`` samples, one alternating every other
        pair of samples (a stuck, chattering velocity loop) within ``window_cycles``].
    """

    gear_ratio: float = si("reduction ratio N (-)")
    torque_constant_nm_per_a: float = si("torque constant k_t (N m/A)")
    efficiency: float = si("forward gear efficiency (-)", Range(0.0, 1.0, low_open=True))
    motor_inertia_kg_m2: float = si("inertia at the motor shaft (kg m^2)")
    motor_viscous_nm_s_per_rad: float = si(
        "viscous friction at the motor shaft (N m s/rad)", NonNegative()
    )
    motor_coulomb_nm: float = si("Coulomb friction at the motor shaft (N m)", NonNegative())
    output_coulomb_nm: float = si("Coulomb friction at the output (N m)", NonNegative())
    max_spring_stiffness_nm_per_rad: float = si("stiffer spring side (N m/rad)")
    parameter_uncertainty: float = si(
        "relative uncertainty of k_t and efficiency (-)", Range(0.0, 1.0, high_open=True)
    )
    margin_nm: float = si("tolerated torque shortfall per sample (N m)", NonNegative())
    window_cycles: int = si("samples of the counting window", IntRange(1, 10_000), default=12)
    min_cycles: int = si("short samples in the window that stop", IntRange(1, 10_000), default=6)

    @classmethod
    def from_sea(
        cls,
        sea: SEAParams,
        *,
        parameter_uncertainty: float = 0.2,
        margin_counts: float = 2.0,
        window_cycles: int = 12,
        min_cycles: int = 6,
    ) -> DrivetrainBounds:
        """The bounds of ``sea``; the margin is ``margin_counts`` output-encoder counts of
        deflection at the stiffer spring side."""
        n = sea.gear.ratio
        k_max = max(
            sea.spring.stiffness_extension_nm_per_rad, sea.spring.stiffness_compression_nm_per_rad
        )
        count_rad = 2.0 * math.pi / sea.output_encoder.counts_per_rev
        return cls(
            gear_ratio=n,
            torque_constant_nm_per_a=sea.motor.torque_constant_nm_per_a,
            efficiency=sea.gear.efficiency,
            motor_inertia_kg_m2=sea.equivalent_inertia_kg_m2 / n**2,
            motor_viscous_nm_s_per_rad=sea.motor.viscous_damping_nm_s_per_rad,
            motor_coulomb_nm=sea.motor.coulomb_friction_nm,
            output_coulomb_nm=sea.gear.coulomb_friction_nm,
            max_spring_stiffness_nm_per_rad=k_max,
            parameter_uncertainty=parameter_uncertainty,
            margin_nm=margin_counts * count_rad * k_max,
            window_cycles=window_cycles,
            min_cycles=min_cycles,
        )

    def least_spring_torque_nm(
        self, *, current_a: float, motor_speed_rad_s: float, motor_accel_rad_s2: float
    ) -> float:
        """τ_low (N m): the least spring torque, in the direction of the current, that the
        current implies (negative: none is implied)."""
        return self.shortfall_of(current_a, motor_speed_rad_s, motor_accel_rad_s2, 0.0)

    def shortfall_nm(
        self,
        *,
        current_a: float,
        motor_speed_rad_s: float,
        motor_accel_rad_s2: float,
        deflection_rad: float,
    ) -> float:
        """τ_low minus the most spring torque the deflection shows in that direction (N m)."""
        return self.shortfall_of(current_a, motor_speed_rad_s, motor_accel_rad_s2, deflection_rad)

    def shortfall_of(
        self, current_a: float, speed_rad_s: float, accel_rad_s2: float, deflection_rad: float
    ) -> float:
        """:meth:`shortfall_nm` with positional arguments (the supervisor's cycle calls it)."""
        net = (
            self.torque_constant_nm_per_a * abs(current_a)
            - self.motor_inertia_kg_m2 * abs(accel_rad_s2)
            - self.motor_viscous_nm_s_per_rad * abs(speed_rad_s)
            - self.motor_coulomb_nm
        )
        low = (1.0 - self.parameter_uncertainty) * self.efficiency * self.gear_ratio * (
            net if net > 0.0 else 0.0
        ) - self.output_coulomb_nm
        directed = deflection_rad if current_a >= 0.0 else -deflection_rad
        return low - self.max_spring_stiffness_nm_per_rad * (directed if directed > 0.0 else 0.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.min_cycles > self.window_cycles:
            raise ParameterError(
                type(self).__name__,
                "min_cycles",
                self.min_cycles,
                f"must be at most window_cycles = {self.window_cycles}",
            )


def paper_drivetrain() -> DrivetrainBounds:
    """:meth:`DrivetrainBounds.from_sea` of ``paper_sea()`` (spring 3)."""
    return DrivetrainBounds.from_sea(paper_sea())
