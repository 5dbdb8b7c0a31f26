"""Configuration of the EPOS 24/5 driver: frozen, validated, SI units unless the name says so.

The defaults are the paper's hardware (section 3): a maxon MR encoder of 1024 lines on the
RE 40 (4096 quadcounts/rev), the HEDS 5540 output encoder on the master-encoder input, the
RE 40's 8200 rpm, the EPOS 24/5's 5 A continuous / 10 A peak (datasheet values, NOT CONFIRMED
by the documents in ``shared/data/epos``), a 200 Hz loop and heartbeats of 50 ms supervised
with a factor of 3. ``tests/hardware`` checks that these agree with :mod:`kneesea.model.params`.

Examples
--------
>>> cfg = EposConfig()
>>> cfg.loop_period_s, cfg.drive_consumer_timeout_ms, cfg.drive_heartbeat_timeout_s
(0.005, 150, 0.15)
>>> EposConfig(node_id=0)
Traceback (most recent call last):
...
ValueError: EposConfig.node_id = 0 is not allowed: must be a whole number in [1, 127]
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from kneesea.hal.epos.od import MotorType, PositionSensorType
from kneesea.units import VelocityUnitReading

__all__ = [
    "CanBusConfig",
    "CycleMode",
    "EncoderSetup",
    "EposConfig",
    "HeartbeatMode",
    "MotorSetup",
    "OutputEncoderSetup",
    "VelocityGains",
]


def _fail(owner: object, name: str, value: object, rule: str) -> None:
    raise ValueError(f"{type(owner).__name__}.{name} = {value!r} is not allowed: {rule}")


def _int_in(owner: object, name: str, low: int, high: int) -> None:
    value = getattr(owner, name)
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        _fail(owner, name, value, f"must be a whole number in [{low}, {high}]")


def _positive(owner: object, name: str, *, allow_zero: bool = False) -> None:
    value = getattr(owner, name)
    ok = (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(value)
        and (value >= 0 if allow_zero else value > 0)
    )
    if not ok:
        _fail(owner, name, value, "must be a finite number " + (">= 0" if allow_zero else "> 0"))


def _enum(owner: object, name: str, enum_type: type[enum.Enum]) -> None:
    value = getattr(owner, name)
    if isinstance(value, enum_type):
        return
    try:
        object.__setattr__(owner, name, enum_type(value))
    except ValueError:
        allowed = tuple(m.value for m in enum_type)
        _fail(owner, name, value, f"must be one of {allowed!r}")


class HeartbeatMode(enum.Enum):
    """Who produces the host's heartbeat frames."""

    BACKGROUND = "background"
    """A python-can cyclic task on wall-clock time: keeps beating through loop overruns, stops
    when the process dies or the bus goes away. The default for hardware and real-time sims."""
    CYCLE = "cycle"
    """Sent from :meth:`EposDrive.read_feedback` when due on the injected clock: deterministic,
    and stops when the loop stalls. Required with a lock-step simulated node."""


class CycleMode(enum.Enum):
    """Where in the control cycle the driver sends the SYNC (docs/canopen.md, "Cycle modes").

    Both modes put the same frames on the bus in the same order (SYNC, SDO request of
    0x2300:01, TPDOs, …, RPDO, SYNC …) and give the same sample-to-actuation delay: a sample
    taken at SYNC k drives the set-point the drive applies at SYNC k+1, one SYNC period
    (``ControlLoopParams.delay_samples = 1``). They differ in where the loop's sleep falls.
    """

    WAIT_FOR_FEEDBACK = "wait-for-feedback"
    """:meth:`EposDrive.read_feedback` sends the SYNC and waits (bounded) for its TPDOs; the
    controller then works on a sample a fraction of a millisecond old. The round trip is
    inside the cycle's compute time. The default."""
    PIPELINED = "pipelined"
    """:meth:`EposDrive.send_velocity` sends the SYNC (and the 0x2300:01 request) right after
    the set-point RPDO, so the TPDOs arrive while the loop sleeps; the next
    :meth:`EposDrive.read_feedback` takes them without waiting. The controller then works on
    a sample almost one period old (reported in ``DriveFeedback.sample_age_s``), and a
    read with no SYNC outstanding (the first one, or after a cycle without a set-point)
    sends its own SYNC and waits, as in ``WAIT_FOR_FEEDBACK``."""


@dataclass(frozen=True, kw_only=True)
class CanBusConfig:
    """Which CAN bus to open (python-can ``interface`` and ``channel``).

    The default is python-can's in-process virtual bus; ``CanBusConfig("socketcan", "vcan0")``
    or ``("socketcan", "can0")`` reach a virtual or real SocketCAN interface.
    """

    interface: str = "virtual"
    channel: str = "kneesea"
    bitrate: int = 1_000_000

    def __post_init__(self) -> None:
        if not isinstance(self.interface, str) or not self.interface:
            _fail(self, "interface", self.interface, "must be a python-can interface name")
        if not isinstance(self.channel, str) or not self.channel:
            _fail(self, "channel", self.channel, "must be a non-empty channel name")
        _int_in(self, "bitrate", 10_000, 1_000_000)


@dataclass(frozen=True, kw_only=True)
class EncoderSetup:
    """Motor encoder set-up, 0x2210 (changed only while the drive is disabled)."""

    pulses_per_rev: int = 1024
    """0x2210:01, encoder lines per revolution (the drive counts 4× as many quadcounts)."""
    sensor_type: PositionSensorType = PositionSensorType.INCREMENTAL_WITH_INDEX
    """0x2210:02."""
    inverted: bool = False
    """0x2210:04 bit 0."""

    def __post_init__(self) -> None:
        _int_in(self, "pulses_per_rev", 16, 7500)
        _enum(self, "sensor_type", PositionSensorType)

    @property
    def counts_per_rev(self) -> int:
        """Quadcounts per motor revolution."""
        return 4 * self.pulses_per_rev


@dataclass(frozen=True, kw_only=True)
class OutputEncoderSetup:
    """The second (output) encoder on the master-encoder input, 0x2300:02–04."""

    inverted: bool = False
    """0x2300:04 polarity."""
    scaling_numerator: int = 1
    """0x2300:02 (affects only the position demand of mode −5, not the count read here)."""
    scaling_denominator: int = 1
    """0x2300:03."""

    def __post_init__(self) -> None:
        _int_in(self, "scaling_numerator", 1, 0xFFFF)
        _int_in(self, "scaling_denominator", 1, 0xFFFF)


@dataclass(frozen=True, kw_only=True)
class MotorSetup:
    """Motor data, 0x6402 and 0x6410."""

    motor_type: MotorType = MotorType.BRUSHED_DC
    """0x6402; the RE 40 is a brushed DC motor (the drive's default, 10, is EC sinusoidal)."""
    continuous_current_limit_a: float = 5.0
    """0x6410:01 (written in mA); the EPOS 24/5's 5 A continuous."""
    output_current_limit_a: float = 10.0
    """0x6410:02 (written in mA); peak, 2 × continuous as [FW] recommends."""
    max_speed_rpm: int = 8200
    """Motor speed limit (rpm): the RE 40's 8200 rpm. Written to 0x6410:04 and 0x607F and used
    by the driver to clamp the velocity set-point."""
    thermal_time_constant_s: float | None = None
    """0x6410:05 (written in 100 ms units); None keeps the drive's value."""

    def __post_init__(self) -> None:
        _enum(self, "motor_type", MotorType)
        _positive(self, "continuous_current_limit_a")
        _positive(self, "output_current_limit_a")
        if not 0 < self.continuous_current_limit_a <= 5.0:
            _fail(
                self,
                "continuous_current_limit_a",
                self.continuous_current_limit_a,
                "must lie in (0, 5] A (EPOS 24/5)",
            )
        if not self.continuous_current_limit_a <= self.output_current_limit_a <= 10.0:
            _fail(
                self,
                "output_current_limit_a",
                self.output_current_limit_a,
                "must lie in [continuous_current_limit_a, 10] A (EPOS 24/5)",
            )
        _int_in(self, "max_speed_rpm", 1, 25000)
        if self.thermal_time_constant_s is not None:
            _positive(self, "thermal_time_constant_s")
            if not 0.1 <= self.thermal_time_constant_s <= 540.0:
                _fail(
                    self,
                    "thermal_time_constant_s",
                    self.thermal_time_constant_s,
                    "must lie in [0.1, 540] s",
                )


@dataclass(frozen=True, kw_only=True)
class VelocityGains:
    """Velocity PI gains 0x60F9:01/02 in the drive's internal units (scaling NOT CONFIRMED)."""

    p: int
    i: int

    def __post_init__(self) -> None:
        _int_in(self, "p", 0, 32767)
        _int_in(self, "i", 0, 32767)


@dataclass(frozen=True, kw_only=True)
class EposConfig:
    """Everything :class:`~kneesea.hardware.EposDrive` writes to the drive and how it supervises it.

    Attributes
    ----------
    node_id, host_node_id
        CANopen node IDs of the drive and of the host (the host's ID is the one the drive's
        heartbeat consumer 0x1016:01 watches).
    loop_rate_hz
        Control-loop rate = SYNC rate (Hz): one SYNC per :meth:`EposDrive.read_feedback`.
    velocity_unit
        How the controller's rad/s reach the drive's rpm set-point (see
        :class:`~kneesea.hardware.setpoint.VelocityConverter`).
    drive_heartbeat_period_s, host_heartbeat_period_s, heartbeat_timeout_factor
        Heartbeat producer periods (drive: 0x1017; host: its own frames) and the factor both
        consumers allow before declaring the other side lost (3 × 50 ms by default).
    heartbeat_mode
        Who produces the host heartbeat, see :class:`HeartbeatMode`.
    cycle_mode
        Where the SYNC is sent, see :class:`CycleMode`.
    feedback_timeout_s
        How long after its SYNC the TPDOs may come (wall time): ``WAIT_FOR_FEEDBACK``
        waits that long in :meth:`EposDrive.read_feedback`; ``PIPELINED`` waits only for what
        is left of it when the read comes (usually nothing) and then takes what has arrived.
        None means half the loop period.
    output_position_wait_s
        Extra time :meth:`EposDrive.read_feedback` may wait for this cycle's SDO answer of
        0x2300:01 once the TPDOs are in; 0 never waits (the pipelined answer of an earlier
        cycle is used and its age reported).
    output_sdo_timeout_s
        Age after which an unanswered 0x2300:01 request is abandoned and a new one sent.
    sdo_timeout_s
        Response timeout of configuration SDO transfers.
    command_timeout_s
        Bound on :meth:`EposDrive.enable` and :meth:`EposDrive.fault_reset` reaching their state.
    quick_stop_deceleration_rpm_s
        0x6085 (rpm/s), the drive's quick-stop and fault-reaction ramp [100 000: from the
        motor's 8200 rpm to rest in 82 ms, within what the RE 40 can do at the 10 A output
        current limit, ≈ 1.36e5 rpm/s unloaded (README §9 of the EPOS notes); the object
        itself takes any U32 (the EDS gives no upper limit), and the drive's default, 10 000,
        needs 0.82 s for the same stop].
    standstill_rpm
        After :meth:`EposDrive.quick_stop`, the drive is disabled once |0x606C| ≤ this.
    encoder, output_encoder, motor, velocity_gains
        Set-up objects; ``velocity_gains=None`` keeps the drive's (auto-tuned) gains, as the
        paper did.
    """

    node_id: int = 1
    host_node_id: int = 127
    loop_rate_hz: float = 200.0
    velocity_unit: VelocityUnitReading = VelocityUnitReading.AS_DESIGNED
    drive_heartbeat_period_s: float = 0.05
    host_heartbeat_period_s: float = 0.05
    heartbeat_timeout_factor: float = 3.0
    heartbeat_mode: HeartbeatMode = HeartbeatMode.BACKGROUND
    cycle_mode: CycleMode = CycleMode.WAIT_FOR_FEEDBACK
    feedback_timeout_s: float | None = None
    output_position_wait_s: float = 0.0
    output_sdo_timeout_s: float = 0.05
    sdo_timeout_s: float = 0.3
    command_timeout_s: float = 1.0
    quick_stop_deceleration_rpm_s: int = 100_000
    standstill_rpm: int = 5
    encoder: EncoderSetup = field(default_factory=EncoderSetup)
    output_encoder: OutputEncoderSetup = field(default_factory=OutputEncoderSetup)
    motor: MotorSetup = field(default_factory=MotorSetup)
    velocity_gains: VelocityGains | None = None

    def __post_init__(self) -> None:
        _int_in(self, "node_id", 1, 127)
        _int_in(self, "host_node_id", 1, 127)
        if self.host_node_id == self.node_id:
            _fail(self, "host_node_id", self.host_node_id, "must differ from node_id")
        _enum(self, "velocity_unit", VelocityUnitReading)
        _enum(self, "heartbeat_mode", HeartbeatMode)
        _enum(self, "cycle_mode", CycleMode)
        for name in (
            "loop_rate_hz",
            "drive_heartbeat_period_s",
            "host_heartbeat_period_s",
            "output_sdo_timeout_s",
            "sdo_timeout_s",
            "command_timeout_s",
        ):
            _positive(self, name)
        _positive(self, "output_position_wait_s", allow_zero=True)
        if self.feedback_timeout_s is not None:
            _positive(self, "feedback_timeout_s")
        if not 1.0 < self.heartbeat_timeout_factor <= 100.0:
            _fail(
                self,
                "heartbeat_timeout_factor",
                self.heartbeat_timeout_factor,
                "must lie in (1, 100]",
            )
        for name in ("drive_heartbeat_period_s", "host_heartbeat_period_s"):
            ms = getattr(self, name) * 1000.0
            if not 1.0 <= ms <= 0xFFFF / self.heartbeat_timeout_factor:
                _fail(
                    self,
                    name,
                    getattr(self, name),
                    "must be at least 1 ms, with factor × period at most 65.535 s",
                )
        _int_in(self, "quick_stop_deceleration_rpm_s", 1, 0xFFFFFFFF)
        _int_in(self, "standstill_rpm", 0, 1000)
        for name, expected in (
            ("encoder", EncoderSetup),
            ("output_encoder", OutputEncoderSetup),
            ("motor", MotorSetup),
        ):
            if not isinstance(getattr(self, name), expected):
                _fail(self, name, getattr(self, name), f"must be a {expected.__name__}")
        if self.velocity_gains is not None and not isinstance(self.velocity_gains, VelocityGains):
            _fail(self, "velocity_gains", self.velocity_gains, "must be a VelocityGains or None")

    @property
    def loop_period_s(self) -> float:
        """SYNC period (s)."""
        return 1.0 / self.loop_rate_hz

    @property
    def effective_feedback_timeout_s(self) -> float:
        """The TPDO wait actually used (s)."""
        return (
            self.feedback_timeout_s
            if self.feedback_timeout_s is not None
            else 0.5 * self.loop_period_s
        )

    @property
    def drive_heartbeat_period_ms(self) -> int:
        """0x1017 value (ms)."""
        return round(self.drive_heartbeat_period_s * 1000.0)

    @property
    def drive_consumer_timeout_ms(self) -> int:
        """0x1016:01 time (ms): how long the drive tolerates a silent host."""
        return round(self.heartbeat_timeout_factor * self.host_heartbeat_period_s * 1000.0)

    @property
    def drive_heartbeat_timeout_s(self) -> float:
        """How long the host tolerates a silent drive (s)."""
        return self.heartbeat_timeout_factor * self.drive_heartbeat_period_s
