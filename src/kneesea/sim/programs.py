"""What the PC runs in a simulated experiment: the controller programs of a scenario.

Each program uses the *same* controller objects as the runtime — a
:class:`~kneesea.control.torque_loop.TorqueLoop` (controller, torque filter, estimator, clamp),
an :class:`~kneesea.control.impedance.ImpedanceLaw` with a
:func:`~kneesea.control.filters.velocity_filter` — and the compiled kernel runs their matrices
and coefficients. References are signals (:mod:`kneesea.sim.signals`) sampled at the
controller rate.

* :class:`TorqueControl` — τ_d(t) into the torque loop (chirp, sine, zero torque);
* :class:`ImpedanceControl` — eq. (17) outside the torque loop, with an optional per-sample
  stiffness schedule (variable impedance: K1 in stance, K2 in swing);
* :class:`MotorPositionControl` — a proportional loop on the worm-wheel angle from the motor
  encoder, ω_m^d = N k_pos (θ_ww^d − θ_m/N); the spring characterisation of section 3.1;
* :class:`VelocityCommand` — an open-loop motor-velocity command (eq. 13 validation);
* :class:`PowerOff` — the power stage off: nothing drives the motor.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from kneesea.control.impedance import ImpedanceLaw
from kneesea.control.lti import DiscreteStateSpace
from kneesea.control.torque_estimation import (
    TorqueEstimator,
)
from kneesea.control.torque_loop import TorqueLoop
from kneesea.model.params import si
from kneesea.model.validation import Positive, Validated
from kneesea.sim.signals import Signal

__all__ = [
    "ImpedanceControl",
    "MotorPositionControl",
    "PowerOff",
    "Program",
    "TorqueControl",
    "VelocityCommand",
]

Estimator = TorqueEstimator


@dataclass(frozen=True, kw_only=True, eq=False)
class TorqueControl:
    """Torque control: τ_d(t) (N m) into ``torque_loop``.

    Attributes
    ----------
    torque_loop
        The PC loop of Fig. 9 (its ``dt`` must be the scenario's loop period).
    torque_reference
        τ_d (N m), a signal; 0 gives the zero-torque mode.
    """

    torque_loop: TorqueLoop
    torque_reference: Signal = 0.0


@dataclass(frozen=True, kw_only=True, eq=False)
class ImpedanceControl:
    """Impedance control, eq. (17), in cascade with ``torque_loop``.

    τ_d = k_v (θ_d − θ_l) + b_v (θ̇_d − θ̇_l), with θ_l from the output encoder and θ̇_l from
    ``velocity_filter`` applied to it.

    Attributes
    ----------
    torque_loop
        Inner torque loop.
    law
        k_v and b_v.
    angle_reference, velocity_reference
        θ_d (rad) and θ̇_d (rad/s), signals.
    stiffness_schedule
        k_v per controller sample (N m/rad), overriding ``law.stiffness_nm_per_rad`` —
        for variable impedance; ``None``: the law's constant stiffness.
    velocity_filter
        Angle → velocity filter at the loop rate; ``None``: ``velocity_filter(20 Hz)``.
    """

    torque_loop: TorqueLoop
    law: ImpedanceLaw
    angle_reference: Signal = 0.0
    velocity_reference: Signal = 0.0
    stiffness_schedule: Signal | None = None
    velocity_filter: DiscreteStateSpace | None = None


@dataclass(frozen=True, kw_only=True, eq=False)
class MotorPositionControl(Validated):
    """Worm-wheel position control: ω_m^d = N k_pos (θ_ww^d − θ_m/N), clamped.

    Attributes
    ----------
    wheel_angle_reference
        θ_ww^d (rad at the output), a signal (e.g. :class:`~kneesea.sim.signals.Steps`).
    gain_per_s
        k_pos (1/s); the closed position loop's time constant is 1/k_pos.
    max_motor_velocity_rad_s
        Clamp on the command (rad/s at the motor).
    estimator
        Deflection → torque map for the ``torque_measured_nm`` column; ``None``: a
        :class:`~kneesea.control.torque_estimation.LinearSpring` of the model stiffness.
    """

    wheel_angle_reference: Signal = field(default=0.0, metadata={"doc": "rad"})
    gain_per_s: float = si("position gain k_pos (1/s)", Positive(), default=20.0)
    max_motor_velocity_rad_s: float = si(
        "command clamp (rad/s at the motor)", Positive(), default=858.7
    )
    estimator: Estimator | None = None


@dataclass(frozen=True, kw_only=True, eq=False)
class VelocityCommand:
    """An open-loop motor-velocity command ω_m^d (rad/s at the motor, as the PC sends it).

    It passes the transport delay and the drive's unit reading like any command.

    Attributes
    ----------
    motor_velocity_reference
        The command (rad/s), a signal.
    estimator
        As for :class:`MotorPositionControl`.
    """

    motor_velocity_reference: Signal = 0.0
    estimator: Estimator | None = None


@dataclass(frozen=True, kw_only=True, eq=False)
class PowerOff:
    """The power stage off for the whole run: the motor coasts (zero current)."""

    estimator: Estimator | None = None


Program = TorqueControl | ImpedanceControl | MotorPositionControl | VelocityCommand | PowerOff
"""Any PC-side program of this module."""
