"""The runtime's configuration, its result, and the two small protocols it is wired with.

Examples
--------
>>> cfg = RuntimeConfig(rate_hz=500.0)
>>> cfg.period_ns, cfg.limits.torque_limit_nm
(2000000, 15.0)
>>> RuntimeConfig(rate_hz=0.0)
Traceback (most recent call last):
...
kneesea.model.validation.ParameterError: RuntimeConfig.rate_hz = 0.0 is not allowed: must lie in [1, 20000]
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass, field
from typing import Any, Protocol

from kneesea.model.params import si
from kneesea.model.validation import NonNegative, Range, Validated
from kneesea.runtime.calibration import CalibrationParams, CalibrationResult
from kneesea.runtime.sensors import SensorModel
from kneesea.runtime.timing import TimingSummary
from kneesea.safety import Reason, SafetyLimits

__all__ = ["FootSwitch", "RunResult", "RuntimeConfig", "StopCause", "TelemetrySink"]


class StopCause(enum.StrEnum):
    """Why :meth:`~kneesea.runtime.Runtime.run` ended (the value is the log's and console's word)."""

    DURATION = "duration"
    """The run time asked for has passed."""
    OPERATOR = "operator"
    """The operator asked to stop (Ctrl-C, the console, :meth:`Runtime.request_stop`)."""
    CALIBRATION = "calibration"
    """The backlash-centring calibration failed."""
    HOST_FAILURE = "host-failure"
    """The host failed: the log could not be written, an exception in the loop, SIGTERM or
    SIGHUP. The drive was stopped first (zero set-point, quick stop, disable)."""


class TelemetrySink(Protocol):
    """Where cycle rows go (:class:`~kneesea.runtime.telemetry.TelemetryWriter`)."""

    def append(self, row: dict[str, Any]) -> None:
        """Record one cycle."""
        ...


class FootSwitch(Protocol):
    """A foot (heel) contact input for the gait-phase detector."""

    def read_contact(self) -> bool:
        """True while the foot is loaded."""
        ...


def _default_limits() -> SafetyLimits:
    return SafetyLimits()


def _default_sensors() -> SensorModel:
    return SensorModel()


def _default_calibration() -> CalibrationParams:
    return CalibrationParams()


@dataclass(frozen=True, kw_only=True)
class RuntimeConfig(Validated):
    """How the runtime runs.

    Attributes
    ----------
    rate_hz
        Loop rate (Hz) [200, the paper's].
    limits
        Safety limits.
    sensors
        Encoders, gear, knee-velocity filter.
    calibration
        Backlash-centring procedure parameters.
    blend_s
        Duration of the bumpless blend at a mode switch (s) [0.5].
    knee_angle_at_calibration_rad
        Knee angle of the calibration pose (rad) [0: shank vertical].
    stall_injection_s, spike_injection_nm, spike_injection_s, overrun_injection_s,
    estop_injection_hold_s
        Sizes of the runtime's fault injections (see :class:`RuntimeFault`).
    """

    rate_hz: float = si("loop rate (Hz)", Range(1.0, 20_000.0), default=200.0)
    limits: SafetyLimits = field(default_factory=_default_limits)
    sensors: SensorModel = field(default_factory=_default_sensors)
    calibration: CalibrationParams = field(default_factory=_default_calibration)
    blend_s: float = si("mode-switch blend (s)", NonNegative(), default=0.5)
    knee_angle_at_calibration_rad: float = si(
        "knee angle of the calibration pose (rad)", Range(-1.0, 2.5), default=0.0
    )
    stall_injection_s: float = si("injected stall length (s)", default=0.2)
    spike_injection_nm: float = si("injected torque spike (N m)", default=100.0)
    spike_injection_s: float = si("injected torque spike length (s)", default=0.1)
    overrun_injection_s: float = si("injected overrun episode length (s)", default=1.0)
    estop_injection_hold_s: float = si("injected e-stop hold (s)", default=1.0)

    @property
    def period_ns(self) -> int:
        """Loop period (ns)."""
        return round(1e9 / self.rate_hz)

    def as_dict(self) -> dict[str, Any]:
        """A JSON-serialisable view (for the log and its hash)."""

        def conv(v: Any) -> Any:
            if dataclasses.is_dataclass(v) and not isinstance(v, type):
                return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
            return v

        return dict(conv(self))


@dataclass(frozen=True)
class RunResult:
    """What a :meth:`Runtime.run` did.

    Attributes
    ----------
    cycles
        Cycles run.
    timing
        Timing statistics.
    latched
        Reasons of the safe stop in force at the end (empty when none).
    stopped_by
        Why the run ended, a :class:`StopCause`.
    calibration
        The calibration result, if one was done.
    fault_code
        EMCY code behind a drive-fault stop, 0 otherwise.
    events
        (time, text) of every operator action, injection and verdict change.
    latched_time_s
        When the safe stop in force at the end was decided (s of runtime time; NaN if none).
    latch_detail
        The numbers behind it (empty if none).
    host_failure
        What failed on the host (one line), when ``stopped_by`` is ``HOST_FAILURE``.
    """

    cycles: int
    timing: TimingSummary
    latched: tuple[Reason, ...]
    stopped_by: StopCause
    calibration: CalibrationResult | None
    fault_code: int
    events: tuple[tuple[float, str], ...]
    latched_time_s: float = math.nan
    latch_detail: str = ""
    host_failure: str = ""
