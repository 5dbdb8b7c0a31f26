"""The :class:`Drive` protocol: what the runtime needs of an actuator, in SI units.

Positions are reported as raw encoder counts (the runtime converts them with the encoder's
counts per revolution, so quantisation stays visible); velocities in rad/s at the motor;
current in A. The unit the drive itself uses (rpm on an EPOS) is the implementation's business.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import NamedTuple, Protocol, runtime_checkable

__all__ = [
    "Drive",
    "DriveCommandError",
    "DriveEnableError",
    "DriveFault",
    "DriveFeedback",
    "DriveState",
    "DriveUnavailableError",
    "FaultSeverity",
]


class DriveState(enum.Enum):
    """The drive's power state as the runtime needs it (coarser than CiA 402's states)."""

    DISABLED = "disabled"
    """Power stage off; no torque."""
    ENABLED = "enabled"
    """Operation enabled; the motor follows the velocity set-point."""
    QUICK_STOP = "quick-stop"
    """Decelerating to standstill on the drive's quick-stop ramp."""
    FAULT = "fault"
    """Faulted; power stage off until an explicit fault reset."""
    UNKNOWN = "unknown"
    """Not known (no feedback yet, or a state the implementation cannot map)."""


class FaultSeverity(enum.Enum):
    """How a fault must be handled by the supervisor."""

    WARNING = "warning"
    """Logged; operation may continue."""
    FAULT = "fault"
    """The drive or the host must go to a safe state; no automatic reset."""


@dataclass(frozen=True)
class DriveFault:
    """A fault reported by, or about, the drive.

    Attributes
    ----------
    code
        Numeric code (an EMCY error code on CANopen drives, 0 where there is none).
    name
        Short machine-readable name, e.g. ``"over_current"`` or ``"heartbeat_lost"``.
    description
        Human-readable text.
    severity
        How it must be handled.
    """

    code: int
    name: str
    description: str = ""
    severity: FaultSeverity = FaultSeverity.FAULT


class DriveFeedback(NamedTuple):
    """One sample of the drive's state, as received by the host (an immutable named record,
    made every cycle; ``fb._replace(...)`` gives a changed copy).

    Attributes
    ----------
    timestamp_s
        Host time at which the sample was complete (s, from the injected clock): on hardware
        when its last frame arrived; in a lock-step simulation the simulated time of the SYNC
        that made the drive sample (the clock waits for the bus to settle).
    motor_position_counts
        Motor encoder position (quadcounts).
    output_position_counts
        Output (second) encoder position (quadcounts).
    motor_velocity_rad_s
        Motor velocity measured by the drive (rad/s).
    current_a
        Motor current (A).
    state
        Power state.
    faults
        Faults active or newly reported since the previous sample.
    output_position_age_s
        Age of the output position at ``timestamp_s`` (s): on an EPOS the second encoder is
        read by SDO and can be older than the PDO data.
    statusword
        Raw device status word, 0 where the drive has none.
    sample_age_s
        How old the PDO data were when ``read_feedback()`` was called (s): the time since
        the drive sampled them. 0 when the call itself triggered the sampling (the EPOS
        driver's ``WAIT_FOR_FEEDBACK`` cycle); about one period less the compute time when
        the sampling was triggered at the end of the previous cycle (its ``PIPELINED``
        cycle).
    """

    timestamp_s: float
    motor_position_counts: int
    output_position_counts: int
    motor_velocity_rad_s: float
    current_a: float
    state: DriveState
    faults: tuple[DriveFault, ...] = ()
    output_position_age_s: float = 0.0
    statusword: int = 0
    sample_age_s: float = 0.0


class DriveUnavailableError(RuntimeError):
    """The drive does not answer (bus down, node silent, heartbeat lost)."""


class DriveCommandError(RuntimeError):
    """The drive answers but refused a command or did not complete it within its timeout.

    For example :meth:`Drive.enable` while a fault is latched, or :meth:`Drive.fault_reset`
    while the cause of the fault is still present.
    """


class DriveEnableError(DriveCommandError):
    """The drive did not come to operation enabled at the start of a run.

    Raised by the runtime (``Runtime.start``) after it has sent the disable: nothing but the
    enable was commanded. ``kneesea run`` reports it in one line with exit code 4 (a host or
    drive failure, ``kneesea.app.errors.ExitCode.HOST_FAILURE``).

    Parameters
    ----------
    reason
        What failed: the drive's own refusal, or the time-out of the wait for a clean sample.
    state
        The drive's state as read after the disable (:attr:`DriveState.UNKNOWN` when it
        could not be read).
    faults
        The faults (not warnings) it reported then, e.g. the active EMCY ``heartbeat_lost``.
    """

    def __init__(self, reason: str, state: DriveState, faults: tuple[DriveFault, ...] = ()) -> None:
        self.reason = reason
        self.state = state
        self.faults = faults
        names = ", ".join(f.name for f in faults) or "none"
        super().__init__(
            f"the drive did not enable: {reason} (drive state {state.value}, faults: {names})"
        )

    def line(self) -> str:
        """The one line ``kneesea run`` prints (without the ``error: `` prefix)."""
        return f"drive failure at start: {self}; disable sent, no motion commanded"


@runtime_checkable
class Drive(Protocol):
    """An actuator the runtime can command with motor-velocity set-points.

    Implementations must be safe to call :meth:`disable` on at any time, including after a
    fault or a lost connection, and must never block longer than their documented timeout.
    """

    def enable(self) -> None:
        """Bring the drive to operation enabled in velocity mode with a zero set-point."""
        ...

    def disable(self) -> None:
        """Switch the power stage off (no torque)."""
        ...

    def quick_stop(self) -> None:
        """Decelerate to standstill on the drive's own ramp, then hold disabled."""
        ...

    def fault_reset(self) -> None:
        """Clear a latched fault (only when the cause is gone); the drive ends disabled."""
        ...

    def send_velocity(self, motor_velocity_rad_s: float) -> None:
        """Write a motor-velocity set-point (rad/s at the motor)."""
        ...

    def read_feedback(self) -> DriveFeedback:
        """Return the newest complete feedback sample."""
        ...

    def close(self) -> None:
        """Release the connection; leaves the drive disabled where possible."""
        ...
