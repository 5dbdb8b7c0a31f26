"""Parameters and plant interface of the simulated EPOS node.

:class:`SimulatedEposConfig` (node ID, timing mode, steps, optional set-point timeout) and the
protocols the node drives: :class:`EposPlant`, the simulated orthosis (``OrthosisPlant``
of :mod:`kneesea.sim.plant` has these methods), and :class:`PlantReadoutLike`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Protocol

from kneesea.model.params import si
from kneesea.model.validation import IntRange, NonNegative, Positive, Validated

__all__ = ["EposPlant", "PlantReadoutLike", "SimulatedEposConfig", "TimingMode"]


class TimingMode(enum.Enum):
    """How the plant's time advances."""

    REAL_TIME = "real-time"
    """A background thread advances the plant to the monotonic clock every ``tick_s``."""
    LOCK_STEP = "lock-step"
    """Each SYNC advances the plant by ``sync_period_s``; nothing moves between SYNCs."""


class PlantReadoutLike(Protocol):
    """What the node reads from the plant (``kneesea.sim.plant.PlantReadout`` has it all)."""

    @property
    def time_s(self) -> float: ...
    @property
    def motor_position_counts(self) -> int: ...
    @property
    def output_position_counts(self) -> int: ...
    @property
    def motor_velocity_rad_s(self) -> float: ...
    @property
    def current_a(self) -> float: ...
    @property
    def motor_angle_rad(self) -> float: ...
    @property
    def output_angle_rad(self) -> float: ...
    @property
    def spring_torque_nm(self) -> float: ...


class EposPlant(Protocol):
    """The simulated orthosis as the node drives it (``kneesea.sim.plant.OrthosisPlant``)."""

    @property
    def time_s(self) -> float: ...

    def set_velocity_setpoint(self, motor_velocity_rad_s: float) -> None: ...

    def set_power_enabled(self, enabled: bool) -> None: ...

    def set_external_torque(self, torque_nm: float) -> None: ...

    def advance(self, duration_s: float) -> None: ...

    def readout(self) -> PlantReadoutLike: ...

    def warm_up(self) -> None:
        """Do any one-off work (e.g. compiling) now, so none happens inside a CAN answer."""
        ...


@dataclass(frozen=True, kw_only=True)
class SimulatedEposConfig(Validated):
    """Parameters of the simulated node (SI units).

    Attributes
    ----------
    node_id
        CANopen node ID (1–127).
    timing
        :class:`TimingMode`.
    sync_period_s
        Lock-step: plant time per SYNC (the host's loop period; the EPOS has no 0x1006).
    max_step_s
        Longest single plant step (s); the EPOS velocity loop runs at 1 kHz.
    tick_s
        Real-time: period of the thread that advances the plant (s).
    max_sync_age_s
        Real-time: a SYNC is answered with the plant as it was when the frame arrived (its
        reception stamp, the kernel's), however late the node's thread gets to it — at most
        this long before now (s) [0.05]. The bound only guards against a stamp of another
        clock; it is a time, not a period: capped at one period (1 ms at 1 kHz) a node kept
        off the CPU for 10 ms answered a backlog of SYNCs with samples up to 9 ms younger
        than their SYNCs, which the host dates by the SYNC — a false `motor-encoder-spike`
        ("+0.476 rad in 2.2 ms") at 1 kHz. 50 ms is beyond the longest stall of the node's
        process seen on the shared machine (≈ 27 ms) and beyond the 15 ms after which the
        host's supervisor stops on stale feedback anyway.
    host_silence_s
        Real-time: once no SYNC has advanced the plant for this long (and at least a SYNC
        period and a tick), the node's own thread advances it (node time, heartbeats and
        time-outs go on while the host is stalled or dead) [0.01: the former two periods at
        200 Hz]. A time, not a period: at 1 kHz one period and a tick (2 ms) let the thread,
        waking first after the node's process was starved, run the plant up to now before the
        backlog of SYNCs was answered, so their samples were all taken late.
    setpoint_timeout_s
        Optional: fault (EMCY 0x8250) when no velocity set-point arrives for this long while
        enabled. Not an EPOS 24/5 feature; None (default) = off.
    motor_encoder_pulses_per_rev
        Lines of the plant's motor encoder; when given, enabling with a different 0x2210:01
        faults with EMCY 0xFF03 (encoder resolution error). None = not checked.
    """

    node_id: int = field(default=1, metadata={"rule": IntRange(1, 127), "doc": "node ID"})
    timing: TimingMode = field(
        default=TimingMode.REAL_TIME, metadata={"enum": TimingMode, "doc": "timing mode"}
    )
    sync_period_s: float = si("plant time per SYNC in lock-step (s)", Positive(), default=0.005)
    max_step_s: float = si("longest plant step (s)", Positive(), default=0.001)
    tick_s: float = si("real-time thread period (s)", Positive(), default=0.001)
    max_sync_age_s: float = si(
        "longest back-dating of a SYNC's sample (s)", NonNegative(), default=0.05
    )
    host_silence_s: float = si(
        "SYNC silence after which the node advances itself (s)", Positive(), default=0.01
    )
    setpoint_timeout_s: float | None = None
    motor_encoder_pulses_per_rev: int | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.setpoint_timeout_s is not None:
            Positive().check(type(self).__name__, "setpoint_timeout_s", self.setpoint_timeout_s)
        if self.motor_encoder_pulses_per_rev is not None:
            IntRange(16, 7500).check(
                type(self).__name__,
                "motor_encoder_pulses_per_rev",
                self.motor_encoder_pulses_per_rev,
            )
