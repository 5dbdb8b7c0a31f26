"""The control modes: small objects with a pure ``step(state, input) -> (state, output)``.

Every mode but the calibration produces a desired load torque τ_d (N m, flexion positive);
the supervisor limits it and the torque loop of Fig. 9 (the saved H∞ design, or any
:class:`~kneesea.control.torque_loop.TorqueLoop`) turns it into the motor-velocity set-point.

=====================  =========================================================================
mode                   desired torque
=====================  =========================================================================
zero-torque            τ_d = 0: the orthosis follows the leg (section 5.1, "transparent")
torque                 τ_d = a profile of time (constant, or the paper's 6 N m, 0.1 Hz sine)
impedance              eq. (17): τ_d = k_v (θ_d − θ) + b_v (θ̇_d − θ̂̇) along a trajectory
variable-impedance     eq. (17) with (k_v, b_v) scheduled on the detected gait phase
trajectory             eq. (17) with a high stiffness and damping: trajectory tracking through
                       the torque loop (chosen over a dedicated position loop so that the
                       torque limit, the slew limit and the spring's compliance still protect
                       the leg)
=====================  =========================================================================

Examples
--------
>>> import math
>>> from kneesea.control.impedance import ImpedanceLaw
>>> from kneesea.control.trajectory import HoldTrajectory
>>> mode = ImpedanceMode(ImpedanceLaw(stiffness_nm_per_rad=20.0, damping_nm_s_per_rad=0.0),
...                      HoldTrajectory(0.5))
>>> inp = ModeInput(time_s=0.0, dt_s=0.005, knee_angle_rad=0.4, knee_velocity_rad_s=0.0)
>>> _, out = mode.step(mode.initial_state(inp), inp)
>>> round(out.command.value, 6)          # 20 N m/rad × 0.1 rad
2.0
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol

from kneesea.control.gait_phase import FootSwitchPhaseDetector, GaitPhase, KneeAnglePhaseDetector
from kneesea.control.impedance import ImpedanceLaw, impedance_torque
from kneesea.control.trajectory import Trajectory
from kneesea.control.variable_impedance import ImpedanceSchedule
from kneesea.model.signals import ChirpSpec
from kneesea.safety import Command, CommandKind

__all__ = [
    "ChirpTorque",
    "ConstantTorque",
    "IdleMode",
    "ImpedanceMode",
    "Mode",
    "ModeInput",
    "ModeKind",
    "ModeOutput",
    "SineTorque",
    "TorqueMode",
    "TorqueProfile",
    "TrajectoryMode",
    "VariableImpedanceMode",
    "VariableImpedanceState",
    "ZeroTorqueMode",
]


class ModeKind(enum.Enum):
    """The runtime's modes; values are the names on the command line and in the log."""

    IDLE = "idle"
    """Drive enabled, zero velocity set-point, no torque loop (before calibration)."""
    CALIBRATION = "calibration"
    """The backlash-centring procedure (direct, slow motor-velocity requests)."""
    ZERO_TORQUE = "zero-torque"
    TORQUE = "torque"
    IMPEDANCE = "impedance"
    VARIABLE_IMPEDANCE = "variable-impedance"
    TRAJECTORY = "trajectory"
    """Knee trajectory tracking as a stiff impedance (eq. 17 through the torque loop)."""
    WHEEL_POSITION = "wheel-position"
    """The worm-wheel position P loop of section 3.1 (output held): the kernel's position program."""

    @property
    def requires_calibration(self) -> bool:
        """True for every mode that closes the torque loop on the deflection estimate."""
        return self not in (ModeKind.IDLE, ModeKind.CALIBRATION)


class ModeInput(NamedTuple):
    """What a mode sees each cycle (an immutable named record, made every cycle).

    Attributes
    ----------
    time_s
        Runtime time (s, from the start of the run).
    dt_s
        Time since the previous cycle (s).
    knee_angle_rad
        Knee angle θ (rad), calibrated.
    knee_velocity_rad_s
        Filtered knee velocity θ̂̇ (rad/s).
    torque_measured_nm
        Filtered torque estimate of the previous cycle (N m).
    foot_contact
        Foot-switch reading, ``None`` when there is no switch.
    motor_angle_rad
        Motor angle θ_m (rad at the motor), calibrated (NaN where not known).
    """

    time_s: float
    dt_s: float
    knee_angle_rad: float
    knee_velocity_rad_s: float
    torque_measured_nm: float = 0.0
    foot_contact: bool | None = None
    motor_angle_rad: float = math.nan


class ModeOutput(NamedTuple):
    """What a mode requests, with the quantities worth logging (NaN where not applicable); an
    immutable named record, made every cycle.

    Attributes
    ----------
    command
        The request to the supervisor.
    desired_angle_rad, desired_velocity_rad_s
        θ_d, θ̇_d.
    stiffness_nm_per_rad, damping_nm_s_per_rad
        k_v, b_v in use.
    phase
        Detected gait phase (variable impedance), else ``None``.
    """

    command: Command
    desired_angle_rad: float = math.nan
    desired_velocity_rad_s: float = math.nan
    stiffness_nm_per_rad: float = math.nan
    damping_nm_s_per_rad: float = math.nan
    phase: GaitPhase | None = None


class Mode(Protocol):
    """A control mode."""

    @property
    def kind(self) -> ModeKind:
        """Which mode this is."""
        ...

    def initial_state(self, inp: ModeInput) -> Any:
        """State at entry, given the first input."""
        ...

    def step(self, state: Any, inp: ModeInput) -> tuple[Any, ModeOutput]:
        """One cycle. Pure."""
        ...


def _torque(value: float) -> Command:
    return Command(CommandKind.TORQUE, value)


@dataclass(frozen=True)
class IdleMode:
    """No motion: a zero set-point (the drive holds the motor still)."""

    @property
    def kind(self) -> ModeKind:
        """:attr:`ModeKind.IDLE`."""
        return ModeKind.IDLE

    def initial_state(self, inp: ModeInput) -> None:
        """No state."""
        return None

    def step(self, state: None, inp: ModeInput) -> tuple[None, ModeOutput]:
        """An idle request."""
        return None, ModeOutput(Command(CommandKind.IDLE))


@dataclass(frozen=True)
class ZeroTorqueMode:
    """τ_d = 0."""

    @property
    def kind(self) -> ModeKind:
        """:attr:`ModeKind.ZERO_TORQUE`."""
        return ModeKind.ZERO_TORQUE

    def initial_state(self, inp: ModeInput) -> None:
        """No state."""
        return None

    def step(self, state: None, inp: ModeInput) -> tuple[None, ModeOutput]:
        """Zero torque."""
        return None, ModeOutput(_torque(0.0))


class TorqueProfile(Protocol):
    """τ_d as a function of time in the mode."""

    def torque_at(self, time_s: float) -> float:
        """Desired torque (N m) at ``time_s`` (s since the mode began)."""
        ...


@dataclass(frozen=True)
class ConstantTorque:
    """A constant torque (N m)."""

    torque_nm: float

    def torque_at(self, time_s: float) -> float:
        """The constant."""
        return self.torque_nm


@dataclass(frozen=True)
class SineTorque:
    """offset + amplitude · sin(2π f t); the paper's Fig. 19: 6 N m at 0.1 Hz."""

    amplitude_nm: float = 6.0
    frequency_hz: float = 0.1
    offset_nm: float = 0.0

    def torque_at(self, time_s: float) -> float:
        """The sine."""
        return self.offset_nm + self.amplitude_nm * math.sin(
            2.0 * math.pi * self.frequency_hz * time_s
        )


@dataclass(frozen=True)
class ChirpTorque:
    """A torque chirp (:class:`kneesea.model.signals.ChirpSpec`, e.g. section 4.3.1's 0 → 20
    → 0 Hz sweep of 5 N m in 20 s), timed from the mode's entry; 0 N m after its end."""

    spec: ChirpSpec

    def torque_at(self, time_s: float) -> float:
        """The chirp."""
        return float(self.spec(time_s))


@dataclass(frozen=True)
class TorqueMode:
    """τ_d from a :class:`TorqueProfile`, timed from the mode's entry."""

    profile: TorqueProfile

    @property
    def kind(self) -> ModeKind:
        """:attr:`ModeKind.TORQUE`."""
        return ModeKind.TORQUE

    def initial_state(self, inp: ModeInput) -> float:
        """The entry time (s)."""
        return inp.time_s

    def step(self, state: float, inp: ModeInput) -> tuple[float, ModeOutput]:
        """The profile's torque."""
        return state, ModeOutput(_torque(self.profile.torque_at(inp.time_s - state)))


def _impedance(
    k: float, b: float, traj: Trajectory, inp: ModeInput, phase: GaitPhase | None = None
) -> ModeOutput:
    """Eq. (17) with stiffness ``k`` (N m/rad) and damping ``b`` (N m s/rad) along ``traj``."""
    p = traj.at(inp.time_s)
    tau = impedance_torque(
        k, b, p.angle_rad, p.velocity_rad_s, inp.knee_angle_rad, inp.knee_velocity_rad_s
    )
    return ModeOutput(Command(CommandKind.TORQUE, tau), p.angle_rad, p.velocity_rad_s, k, b, phase)


@dataclass(frozen=True)
class ImpedanceMode:
    """Eq. (17) along ``trajectory`` (times are runtime times)."""

    law: ImpedanceLaw
    trajectory: Trajectory

    @property
    def kind(self) -> ModeKind:
        """:attr:`ModeKind.IMPEDANCE`."""
        return ModeKind.IMPEDANCE

    def initial_state(self, inp: ModeInput) -> None:
        """No state."""
        return None

    def step(self, state: None, inp: ModeInput) -> tuple[None, ModeOutput]:
        """τ_d = k_v (θ_d − θ) + b_v (θ̇_d − θ̂̇)."""
        law = self.law
        return None, _impedance(
            law.stiffness_nm_per_rad, law.damping_nm_s_per_rad, self.trajectory, inp
        )


def _trajectory_law() -> ImpedanceLaw:
    return ImpedanceLaw(stiffness_nm_per_rad=200.0, damping_nm_s_per_rad=2.0)


@dataclass(frozen=True)
class TrajectoryMode:
    """Trajectory tracking as a stiff impedance [200 N m/rad, 2 N m s/rad] (see module doc).

    With 200 N m/rad the 15 N m torque limit is reached at 4.3° of tracking error.
    """

    trajectory: Trajectory
    law: ImpedanceLaw = field(default_factory=_trajectory_law)

    @property
    def kind(self) -> ModeKind:
        """:attr:`ModeKind.TRAJECTORY`."""
        return ModeKind.TRAJECTORY

    def initial_state(self, inp: ModeInput) -> None:
        """No state."""
        return None

    def step(self, state: None, inp: ModeInput) -> tuple[None, ModeOutput]:
        """Stiff eq. (17)."""
        law = self.law
        return None, _impedance(
            law.stiffness_nm_per_rad, law.damping_nm_s_per_rad, self.trajectory, inp
        )


class VariableImpedanceState(NamedTuple):
    """Detector state and schedule state."""

    detector: Any
    schedule: Any


@dataclass(frozen=True)
class VariableImpedanceMode:
    """Eq. (17) with stance/swing impedance (paper: K1 = 100, K2 = 25 N m/rad).

    The phase comes from ``detector``: a :class:`KneeAnglePhaseDetector` (angle and
    velocity), or a :class:`FootSwitchPhaseDetector` fed by the input's ``foot_contact``
    (a missing reading keeps the current phase).
    """

    schedule: ImpedanceSchedule
    trajectory: Trajectory
    detector: KneeAnglePhaseDetector | FootSwitchPhaseDetector

    @property
    def kind(self) -> ModeKind:
        """:attr:`ModeKind.VARIABLE_IMPEDANCE`."""
        return ModeKind.VARIABLE_IMPEDANCE

    def initial_state(self, inp: ModeInput) -> VariableImpedanceState:
        """Start in stance (standing), on the stance law."""
        return VariableImpedanceState(
            self.detector.initial_state(GaitPhase.STANCE, inp.time_s),
            self.schedule.initial_state(GaitPhase.STANCE),
        )

    def step(
        self, state: VariableImpedanceState, inp: ModeInput
    ) -> tuple[VariableImpedanceState, ModeOutput]:
        """Detect the phase, move the schedule, apply eq. (17)."""
        if isinstance(self.detector, FootSwitchPhaseDetector):
            if inp.foot_contact is None:
                dstate, phase = state.detector, state.detector.phase
            else:
                dstate, phase = self.detector.step(
                    state.detector, time_s=inp.time_s, contact=inp.foot_contact
                )
        else:
            dstate, phase = self.detector.step(
                state.detector,
                time_s=inp.time_s,
                angle_rad=inp.knee_angle_rad,
                velocity_rad_s=inp.knee_velocity_rad_s,
            )
        sstate, k, b = self.schedule.gains(state.schedule, phase, dt_s=inp.dt_s)
        out = _impedance(k, b, self.trajectory, inp, phase)
        if dstate is state.detector and sstate is state.schedule:
            return state, out
        return VariableImpedanceState(dstate, sstate), out
