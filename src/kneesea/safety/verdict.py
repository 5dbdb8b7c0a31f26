"""What the supervisor says each cycle: a verdict, the reasons, and the admissible command.

The values of :class:`Verdict` and :class:`Reason` are the strings written to the telemetry
log, so a log read by pandas names them without kneesea installed.

Examples
--------
>>> Verdict.SAFE_STOP.allows_motion, Verdict.CLAMP.allows_motion
(False, True)
>>> Reason.HARD_RANGE.value
'hard-range'
"""

from __future__ import annotations

import enum
from typing import NamedTuple

__all__ = ["Command", "CommandKind", "Decision", "Reason", "Verdict"]


class Verdict(enum.Enum):
    """The supervisor's verdict on one cycle."""

    OK = "ok"
    """The command is sent as requested."""
    CLAMP = "clamp"
    """The command is sent after limiting (magnitude, slew or soft range)."""
    SAFE_STOP = "safe-stop"
    """Nothing but a stop is sent; latched until an explicit restart."""

    @property
    def allows_motion(self) -> bool:
        """True when a motion command may be sent this cycle."""
        return self is not Verdict.SAFE_STOP


class Reason(enum.Enum):
    """Why the verdict is what it is (one cycle may have several reasons)."""

    OK = "ok"
    TORQUE_LIMIT = "torque-limit"
    """|τ_d| above the limit: clamped."""
    SLEW_LIMIT = "slew-limit"
    """|Δτ_d| per cycle above the slew limit: clamped."""
    SOFT_RANGE = "soft-range"
    """Outside the soft range, torque pushing further out was removed."""
    VELOCITY_LIMIT = "velocity-limit"
    """Motor-velocity command beyond the motor's range: clamped."""
    SETPOINT_NOT_FINITE = "setpoint-not-finite"
    """NaN or Inf set-point: rejected, stop."""
    SETPOINT_IMPLAUSIBLE = "setpoint-implausible"
    """A torque request beyond anything a working mode asks (a defect upstream): stop."""
    COMMAND_NOT_UNDERSTOOD = "command-not-understood"
    """A command kind or value the supervisor does not know: stop (fail closed)."""
    SENSOR_NOT_FINITE = "sensor-not-finite"
    """A non-finite or non-numeric sensor value: stop."""
    HARD_RANGE = "hard-range"
    """Knee outside the hard range: stop."""
    OVERSPEED = "overspeed"
    """Knee speed above the limit: stop."""
    LINK_LOST = "link-lost"
    """No feedback could be read (bus down, node silent, heartbeat lost): stop."""
    FEEDBACK_STALE = "feedback-stale"
    """More than the tolerated cycles without fresh feedback: stop."""
    LOOP_STALL = "loop-stall"
    """The control loop missed cycles in one stall (or the host watchdog tripped): stop."""
    OVERRUNS = "overruns"
    """Too many overruns in the counting window: stop."""
    ENCODER_DISAGREEMENT = "encoder-disagreement"
    """Motor and output angles imply an impossible deflection: stop."""
    MOTOR_ENCODER_FROZEN = "motor-encoder-frozen"
    """Motor encoder still while the drive drives it: stop."""
    OUTPUT_ENCODER_FROZEN = "output-encoder-frozen"
    """Output encoder stopped more abruptly than a knee can: stop."""
    MOTOR_ENCODER_SPIKE = "motor-encoder-spike"
    """Motor encoder jumped by more than the motor can move in a sample: stop."""
    OUTPUT_ENCODER_SPIKE = "output-encoder-spike"
    """Output encoder jumped by more than a knee can move in a sample: stop."""
    CURRENT_TORQUE_MISMATCH = "current-torque-mismatch"
    """The motor current implies more spring torque than the encoders show, sustained: stop."""
    MEASURED_TORQUE = "measured-torque"
    """The spring torque the encoders show is beyond the hard torque limit: stop."""
    DRIVE_NOT_FOLLOWING = "drive-not-following"
    """The motor's measured velocity moves away from (or stays off) the commanded one: stop."""
    HOST_FAILURE = "host-failure"
    """The host failed (telemetry not written, exception in the loop, SIGTERM/SIGHUP): stop."""
    DRIVE_FAULT = "drive-fault"
    """The drive reported a fault (EMCY) or is in its fault state: stop, no automatic reset."""
    DRIVE_STATE = "drive-state"
    """The drive left operation-enabled on its own (or its state is unknown): stop."""
    ESTOP = "estop"
    """Emergency stop pressed: latched."""
    OPERATOR_STOP = "operator-stop"
    """The operator ended the run (Ctrl-C, end of duration)."""


class CommandKind(enum.Enum):
    """What a command's value means."""

    IDLE = "idle"
    """No motion requested (value ignored; a zero velocity is sent)."""
    TORQUE = "torque"
    """Desired load torque τ_d (N m), flexion positive; the torque loop makes it a velocity."""
    MOTOR_VELOCITY = "motor-velocity"
    """A direct motor-velocity request (rad/s at the motor): the calibration procedure only."""


class Command(NamedTuple):
    """A request to the supervisor, or the admissible version it returns.

    An immutable named record (made every cycle, so a :class:`~typing.NamedTuple`: cheap to
    build, compared by value).

    Attributes
    ----------
    kind
        What ``value`` means.
    value
        N m for :attr:`CommandKind.TORQUE`, rad/s at the motor for
        :attr:`CommandKind.MOTOR_VELOCITY`, ignored for :attr:`CommandKind.IDLE`.
    """

    kind: CommandKind
    value: float = 0.0


class Decision(NamedTuple):
    """The supervisor's answer for one cycle (an immutable named record, like :class:`Command`).

    Attributes
    ----------
    verdict
        OK, CLAMP or SAFE_STOP.
    reasons
        Every rule that acted this cycle (``(Reason.OK,)`` when none).
    command
        The admissible command: what may be sent (an IDLE command on SAFE_STOP).
    torque_lower_nm, torque_upper_nm
        The torque bounds that were active this cycle (N m).
    newly_latched
        True in the cycle the safe stop was decided (the runtime stops the drive then).
    fault_code
        The drive's fault (EMCY) code behind a DRIVE_FAULT stop, 0 otherwise.
    detail
        Human-readable detail (the numbers that tripped the rule).
    """

    verdict: Verdict
    reasons: tuple[Reason, ...]
    command: Command
    torque_lower_nm: float = 0.0
    torque_upper_nm: float = 0.0
    newly_latched: bool = False
    fault_code: int = 0
    detail: str = ""

    @property
    def reason(self) -> Reason:
        """The first (most important) reason."""
        return self.reasons[0]
