"""Hardware abstraction: the :class:`Drive` protocol and its feedback/command types.

This layer imports nothing from the rest of kneesea (except :mod:`kneesea.units`). A CANopen
EPOS (:mod:`kneesea.hardware`), a simulated EPOS (:mod:`kneesea.sim`) and test doubles all
implement :class:`Drive`; the runtime knows only this protocol.

:mod:`kneesea.hal.epos` holds the EPOS device profile (object dictionary, state machine, EMCY
table, EDS) that the driver and the simulated node must share without importing each other.
"""

from kneesea.hal.drive import (
    Drive,
    DriveCommandError,
    DriveEnableError,
    DriveFault,
    DriveFeedback,
    DriveState,
    DriveUnavailableError,
    FaultSeverity,
)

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
