"""The runtime: a fixed-rate control loop on an injected clock, the modes, the calibration,
bumpless switching, the host watchdog and crash-safe telemetry.

Depends on :mod:`kneesea.control`, :mod:`kneesea.safety` and :mod:`kneesea.hal` (and
:mod:`kneesea.units`) only — never on :mod:`kneesea.sim` or :mod:`kneesea.hardware`: the
application layer wires a drive in. See ``docs/runtime.md``.
"""

from kneesea.runtime.calibration import (
    BacklashCalibration,
    CalibrationFailedError,
    CalibrationParams,
    CalibrationPhase,
    CalibrationRequiredError,
    CalibrationResult,
)
from kneesea.runtime.clock import Clock, MonotonicClock, SimulatedClock
from kneesea.runtime.injection import RuntimeFault
from kneesea.runtime.modes import (
    ChirpTorque,
    ConstantTorque,
    IdleMode,
    ImpedanceMode,
    Mode,
    ModeInput,
    ModeKind,
    ModeOutput,
    SineTorque,
    TorqueMode,
    TrajectoryMode,
    VariableImpedanceMode,
    ZeroTorqueMode,
)
from kneesea.runtime.runtime import (
    FootSwitch,
    RunResult,
    Runtime,
    RuntimeConfig,
    StopCause,
    TelemetrySink,
)
from kneesea.runtime.sensors import Measurement, SensorEstimator, SensorModel, Zeros
from kneesea.runtime.telemetry import COLUMNS, TelemetryWriter, read_log, read_run_info
from kneesea.runtime.timing import CycleTiming, TimingStats, TimingSummary, next_deadline
from kneesea.runtime.watchdog import HostWatchdog, WatchdogThread

__all__ = [
    "COLUMNS",
    "BacklashCalibration",
    "CalibrationFailedError",
    "CalibrationParams",
    "CalibrationPhase",
    "CalibrationRequiredError",
    "CalibrationResult",
    "ChirpTorque",
    "Clock",
    "ConstantTorque",
    "CycleTiming",
    "FootSwitch",
    "HostWatchdog",
    "IdleMode",
    "ImpedanceMode",
    "Measurement",
    "Mode",
    "ModeInput",
    "ModeKind",
    "ModeOutput",
    "MonotonicClock",
    "RunResult",
    "Runtime",
    "RuntimeConfig",
    "RuntimeFault",
    "SensorEstimator",
    "SensorModel",
    "SimulatedClock",
    "SineTorque",
    "StopCause",
    "TelemetrySink",
    "TelemetryWriter",
    "TimingStats",
    "TimingSummary",
    "TorqueMode",
    "TrajectoryMode",
    "VariableImpedanceMode",
    "WatchdogThread",
    "ZeroTorqueMode",
    "Zeros",
    "next_deadline",
    "read_log",
    "read_run_info",
]
