"""Scripted CAN frames: the driver's NMT/SDO/PDO/SYNC/heartbeat traffic, byte for byte.

The expected frames are written by hand from CiA 301 and ``shared/data/epos/README.md``:
SDO expedited download command bytes 0x2F/0x2B/0x23 for 1/2/4 bytes, upload request 0x40,
little-endian data, COB-IDs 0x000 NMT, 0x080 SYNC, 0x201/0x301 RPDO1/2, 0x601 SDO request,
0x77F host heartbeat (node 127).
"""

from __future__ import annotations

import itertools
import math
import struct
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import pytest
from scripted_epos import NODE, FrameRecorder, ScriptedEpos, unique_channel

from kneesea.hal import DriveState, DriveUnavailableError, FaultSeverity
from kneesea.hardware import CanBusConfig, CycleMode, EposConfig, EposDrive, HeartbeatMode
from kneesea.hardware.faults import FEEDBACK_LATE
from kneesea.hardware.link import RESYNC_READS
from kneesea.units import VelocityUnitReading


class ManualClock:
    def __init__(self) -> None:
        self.t_s = 50.0

    def __call__(self) -> float:
        return self.t_s


@dataclass
class Bench:
    epos: ScriptedEpos
    recorder: FrameRecorder
    drive: EposDrive
    clock: ManualClock

    def host_frames(self) -> list[tuple[int, bytes]]:
        """Frames the driver sent since the last call (drive answers left out)."""
        return [
            (c, d)
            for c, d in self.recorder.take()
            if c in (0x000, 0x080, 0x201, 0x301, 0x601, 0x77F)
        ]

    def cycle(self) -> object:
        self.clock.t_s += 0.005
        self.epos.heartbeat()
        return self.drive.read_feedback()


@contextmanager
def bench(
    reading: VelocityUnitReading = VelocityUnitReading.AS_DESIGNED, **overrides: object
) -> Iterator[Bench]:
    channel = unique_channel()
    epos = ScriptedEpos(channel)
    recorder = FrameRecorder(channel)
    clock = ManualClock()
    settings: dict[str, object] = {
        "heartbeat_mode": HeartbeatMode.CYCLE,
        "velocity_unit": reading,
        "feedback_timeout_s": 5.0,
        "output_position_wait_s": 5.0,
        "sdo_timeout_s": 5.0,
    }
    settings.update(overrides)
    config = EposConfig(**settings)  # type: ignore[arg-type]
    drive = EposDrive(CanBusConfig(channel=channel), config, clock=clock)
    try:
        yield Bench(epos, recorder, drive, clock)
    finally:
        drive.close()
        epos.close()
        recorder.close()


def sdo(*data: int) -> tuple[int, bytes]:
    return (0x600 + NODE, bytes(data).ljust(8, b"\0"))


HEARTBEAT = (0x77F, bytes([0x05]))

CONNECT = [
    (0x000, bytes([0x80, 0x01])),  # NMT enter pre-operational, node 1
    sdo(0x2B, 0x40, 0x60, 0x00, 0x00, 0x00),  # controlword := disable voltage
    HEARTBEAT,
    sdo(0x2B, 0x17, 0x10, 0x00, 50, 0x00),  # 0x1017 producer heartbeat 50 ms
    sdo(0x23, 0x16, 0x10, 0x01, 150, 0x00, 0x7F, 0x00),  # 0x1016:01 node 127, 150 ms
    HEARTBEAT,  # arms the drive's consumer at once
    sdo(0x2B, 0x02, 0x64, 0x00, 0x01, 0x00),  # 0x6402 motor type 1, brushed DC
    sdo(0x2B, 0x10, 0x64, 0x01, 0x88, 0x13),  # 0x6410:01 5000 mA
    sdo(0x2B, 0x10, 0x64, 0x02, 0x10, 0x27),  # 0x6410:02 10000 mA
    sdo(0x2B, 0x10, 0x64, 0x04, 0x08, 0x20),  # 0x6410:04 8200 rpm
    sdo(0x2B, 0x10, 0x22, 0x01, 0x00, 0x04),  # 0x2210:01 1024 pulses
    sdo(0x2B, 0x10, 0x22, 0x02, 0x01, 0x00),  # 0x2210:02 incremental with index
    sdo(0x2B, 0x10, 0x22, 0x04, 0x00, 0x00),  # 0x2210:04 polarity normal
    sdo(0x2B, 0x00, 0x23, 0x02, 0x01, 0x00),  # 0x2300:02 numerator 1
    sdo(0x2B, 0x00, 0x23, 0x03, 0x01, 0x00),  # 0x2300:03 denominator 1
    sdo(0x2F, 0x00, 0x23, 0x04, 0x00),  # 0x2300:04 polarity normal
    sdo(0x23, 0x7F, 0x60, 0x00, 0x08, 0x20, 0x00, 0x00),  # 0x607F 8200 rpm
    sdo(0x23, 0x85, 0x60, 0x00, 0xA0, 0x86, 0x01, 0x00),  # 0x6085 100 000 rpm/s
    sdo(0x2F, 0x60, 0x60, 0x00, 0xFE),  # 0x6060 modes of operation = -2 (velocity)
    sdo(0x23, 0x6B, 0x20, 0x00, 0x00, 0x00, 0x00, 0x00),  # 0x206B set-point 0
    # RPDO1 0x201: 0x206B, synchronous
    sdo(0x23, 0x00, 0x14, 0x01, 0x01, 0x02, 0x00, 0x80),
    sdo(0x2F, 0x00, 0x14, 0x02, 0x01),
    sdo(0x2F, 0x00, 0x16, 0x00, 0x00),
    sdo(0x23, 0x00, 0x16, 0x01, 0x20, 0x00, 0x6B, 0x20),
    sdo(0x2F, 0x00, 0x16, 0x00, 0x01),
    sdo(0x23, 0x00, 0x14, 0x01, 0x01, 0x02, 0x00, 0x00),
    # RPDO2 0x301: 0x6040, asynchronous
    sdo(0x23, 0x01, 0x14, 0x01, 0x01, 0x03, 0x00, 0x80),
    sdo(0x2F, 0x01, 0x14, 0x02, 0xFF),
    sdo(0x2F, 0x01, 0x16, 0x00, 0x00),
    sdo(0x23, 0x01, 0x16, 0x01, 0x10, 0x00, 0x40, 0x60),
    sdo(0x2F, 0x01, 0x16, 0x00, 0x01),
    sdo(0x23, 0x01, 0x14, 0x01, 0x01, 0x03, 0x00, 0x00),
    # RPDO3, RPDO4 disabled (bit 31)
    sdo(0x23, 0x02, 0x14, 0x01, 0x01, 0x04, 0x00, 0x80),
    sdo(0x23, 0x03, 0x14, 0x01, 0x01, 0x05, 0x00, 0x80),
    # TPDO1 0x181: 0x6041, 0x6064, 0x6078, synchronous, no RTR (bit 30)
    sdo(0x23, 0x00, 0x18, 0x01, 0x81, 0x01, 0x00, 0xC0),
    sdo(0x2F, 0x00, 0x18, 0x02, 0x01),
    sdo(0x2F, 0x00, 0x1A, 0x00, 0x00),
    sdo(0x23, 0x00, 0x1A, 0x01, 0x10, 0x00, 0x41, 0x60),
    sdo(0x23, 0x00, 0x1A, 0x02, 0x20, 0x00, 0x64, 0x60),
    sdo(0x23, 0x00, 0x1A, 0x03, 0x10, 0x00, 0x78, 0x60),
    sdo(0x2F, 0x00, 0x1A, 0x00, 0x03),
    sdo(0x23, 0x00, 0x18, 0x01, 0x81, 0x01, 0x00, 0x40),
    # TPDO2 0x281: 0x606C, synchronous
    sdo(0x23, 0x01, 0x18, 0x01, 0x81, 0x02, 0x00, 0xC0),
    sdo(0x2F, 0x01, 0x18, 0x02, 0x01),
    sdo(0x2F, 0x01, 0x1A, 0x00, 0x00),
    sdo(0x23, 0x01, 0x1A, 0x01, 0x20, 0x00, 0x6C, 0x60),
    sdo(0x2F, 0x01, 0x1A, 0x00, 0x01),
    sdo(0x23, 0x01, 0x18, 0x01, 0x81, 0x02, 0x00, 0x40),
    # TPDO3, TPDO4 disabled
    sdo(0x23, 0x02, 0x18, 0x01, 0x81, 0x03, 0x00, 0xC0),
    sdo(0x23, 0x03, 0x18, 0x01, 0x81, 0x04, 0x00, 0xC0),
    (0x000, bytes([0x01, 0x01])),  # NMT start node 1
    sdo(0x40, 0x41, 0x60, 0x00),  # upload statusword (bit 9 must be set)
    sdo(0x40, 0x00, 0x23, 0x01),  # upload 0x2300:01, the first output position
    sdo(0x40, 0x64, 0x60, 0x00),
    sdo(0x40, 0x78, 0x60, 0x00),
    sdo(0x40, 0x6C, 0x60, 0x00),
    HEARTBEAT,
]


def test_connect_sequence_exactly() -> None:
    with bench() as b:
        b.drive.connect()
        assert b.host_frames() == CONNECT


def test_enable_sequence_follows_the_application_note() -> None:
    with bench() as b:
        b.drive.connect()
        b.host_frames()
        b.drive.enable()
        assert b.host_frames() == [
            sdo(0x40, 0x41, 0x60, 0x00),  # state?
            sdo(0x2F, 0x60, 0x60, 0x00, 0xFE),  # 0x6060 = -2
            sdo(0x40, 0x61, 0x60, 0x00),  # read back 0x6061
            sdo(0x23, 0x6B, 0x20, 0x00, 0, 0, 0, 0),  # 0x206B = 0
            sdo(0x2B, 0x40, 0x60, 0x00, 0x06, 0x00),  # shutdown
            sdo(0x40, 0x41, 0x60, 0x00),  # ready to switch on?
            sdo(0x2B, 0x40, 0x60, 0x00, 0x0F, 0x00),  # switch on + enable operation
            sdo(0x40, 0x41, 0x60, 0x00),  # operation enable?
        ]


@pytest.mark.parametrize(
    ("reading", "command", "payload"),
    [
        (VelocityUnitReading.AS_DESIGNED, 10.0, (95).to_bytes(4, "little", signed=True)),
        (VelocityUnitReading.AS_DESIGNED, -1000 * math.pi / 30, (-1000).to_bytes(4, "little", signed=True)),
        (VelocityUnitReading.AS_BUILT, 10.0, (10).to_bytes(4, "little", signed=True)),
        (VelocityUnitReading.AS_BUILT, -2.6, (-3).to_bytes(4, "little", signed=True)),
        (VelocityUnitReading.AS_DESIGNED, 1e6, (8200).to_bytes(4, "little", signed=True)),
    ],
)  # fmt: skip
def test_cycle_frames(reading: VelocityUnitReading, command: float, payload: bytes) -> None:
    """SYNC (no data), SDO upload of 0x2300:01, RPDO1 with the rpm as little-endian int32."""
    with bench(reading) as b:
        b.drive.connect()
        b.host_frames()
        b.cycle()
        b.drive.send_velocity(command)
        assert b.host_frames() == [
            (0x080, b""),
            sdo(0x40, 0x00, 0x23, 0x01),
            (0x201, payload),
        ]


OUTPUT_REQUEST = sdo(0x40, 0x00, 0x23, 0x01)
RPM_95 = (0x201, (95).to_bytes(4, "little", signed=True))  # 10 rad/s


def test_pipelined_cycle_sends_sync_after_the_setpoint() -> None:
    """PIPELINED: RPDO, then the next cycle's SYNC and 0x2300:01 request; the read sends nothing."""
    with bench(cycle_mode=CycleMode.PIPELINED) as b:
        b.drive.connect()
        b.host_frames()
        b.cycle()  # nothing outstanding: the first read primes the pipeline
        assert b.host_frames() == [(0x080, b""), OUTPUT_REQUEST]
        for _ in range(3):
            b.drive.send_velocity(10.0)
            assert b.host_frames() == [RPM_95, (0x080, b""), OUTPUT_REQUEST]
            feedback = b.cycle()
            assert b.host_frames() == []
            # Sampled at the SYNC of the previous send_velocity, one clock period before.
            assert feedback.sample_age_s == pytest.approx(0.005)
            assert feedback.output_position_age_s == 0.0
            assert feedback.faults == ()
        assert b.drive.statistics.cycles == 4
        assert b.drive.statistics.late_feedback == 0


def test_pipelined_one_sync_per_cycle_and_a_read_without_setpoint_syncs_itself() -> None:
    with bench(cycle_mode=CycleMode.PIPELINED) as b:
        b.drive.connect()
        b.cycle()
        b.host_frames()
        b.drive.send_velocity(10.0)
        b.drive.send_velocity(10.0)  # a second set-point in one cycle: no second SYNC
        assert b.host_frames() == [RPM_95, (0x080, b""), OUTPUT_REQUEST, RPM_95]
        b.cycle()
        b.host_frames()
        fresh = b.cycle()  # no set-point sent in between: this read sends its own SYNC
        assert b.host_frames() == [(0x080, b""), OUTPUT_REQUEST]
        assert fresh.sample_age_s == 0.0


def test_pipelined_missing_tpdos_are_late_and_the_old_sample_is_kept() -> None:
    with bench(cycle_mode=CycleMode.PIPELINED, feedback_timeout_s=0.05) as b:
        b.drive.connect()
        b.epos.tpdos = {0x181: struct.pack("<HiH", 0x0337, 77, 0), 0x281: bytes(4)}
        b.cycle()
        b.drive.send_velocity(10.0)
        good = b.cycle()
        b.epos.tpdos = {}  # the drive stops answering SYNC
        b.drive.send_velocity(10.0)
        late = b.cycle()
        assert late.faults == (FEEDBACK_LATE,)
        assert late.timestamp_s == good.timestamp_s
        assert late.motor_position_counts == 77
        assert late.sample_age_s > 0.005  # honest: older than a period
        assert b.drive.statistics.late_feedback == 1
        # Pipelining goes on after a late read. The lost answer's SYNC is still outstanding:
        # each next pair is taken for the SYNC before its own (dated a period early) until
        # RESYNC_READS reads in a row have been so; then the newest pair is the newest SYNC's.
        b.host_frames()
        b.epos.tpdos = {0x181: struct.pack("<HiH", 0x0337, 88, 0), 0x281: bytes(4)}
        for _ in range(RESYNC_READS - 1):
            b.drive.send_velocity(10.0)
            assert b.host_frames() == [RPM_95, (0x080, b""), OUTPUT_REQUEST]
            early = b.cycle()
            assert b.host_frames() == []
            assert (early.motor_position_counts, early.faults) == (88, (FEEDBACK_LATE,))
            assert early.sample_age_s == pytest.approx(0.010)
        b.drive.send_velocity(10.0)
        assert b.host_frames() == [RPM_95, (0x080, b""), OUTPUT_REQUEST]
        again = b.cycle()
        assert (again.motor_position_counts, again.faults) == (88, ())
        assert again.sample_age_s == pytest.approx(0.005)  # dated by its own SYNC again


def test_disable_quick_stop_fault_reset_frames() -> None:
    with bench() as b:
        b.drive.connect()
        b.host_frames()
        b.drive.quick_stop()
        assert b.host_frames() == [(0x301, bytes([0x0B, 0x00]))]
        b.drive.disable()
        assert b.host_frames() == [(0x301, bytes([0x00, 0x00])), (0x201, bytes(4))]
        b.drive.fault_reset()
        frames = b.host_frames()
        assert frames[1:4] == [
            sdo(0x2B, 0x40, 0x60, 0x00, 0x00, 0x00),
            sdo(0x2B, 0x40, 0x60, 0x00, 0x80, 0x00),  # bit 7 rises
            sdo(0x40, 0x41, 0x60, 0x00),
        ]


def test_nan_command_sends_zero_and_raises() -> None:
    with bench() as b:
        b.drive.connect()
        b.host_frames()
        with pytest.raises(ValueError, match="finite"):
            b.drive.send_velocity(float("nan"))
        assert b.host_frames() == [(0x201, bytes(4))]


def test_host_heartbeat_every_50_ms_of_the_injected_clock() -> None:
    with bench() as b:
        b.drive.connect()
        b.host_frames()
        cycles_with_heartbeat = []
        for k in range(40):
            b.cycle()
            if HEARTBEAT in b.host_frames():
                cycles_with_heartbeat.append(k)
        assert [j - i for i, j in itertools.pairwise(cycles_with_heartbeat)] == [10, 10, 10]


def test_feedback_decodes_hand_written_tpdos() -> None:
    with bench() as b:
        b.drive.connect()
        b.epos.tpdos = {
            0x181: struct.pack("<HiH", 0x0337, -123456, 0x10000 - 1500),  # statusword, qc, mA
            0x281: struct.pack("<i", -300),  # rpm
        }
        b.epos.values[(0x2300, 1)] = (98765, 4, True)
        feedback = b.cycle()
        assert feedback.statusword == 0x0337
        assert feedback.state is DriveState.ENABLED
        assert feedback.motor_position_counts == -123456
        assert feedback.output_position_counts == 98765
        assert feedback.current_a == pytest.approx(-1.5)
        assert feedback.motor_velocity_rad_s == pytest.approx(-300 * 2 * math.pi / 60)
        assert feedback.output_position_age_s == 0.0
        assert feedback.timestamp_s == b.clock.t_s


def test_slow_output_encoder_answer_is_used_next_cycle_with_its_age() -> None:
    with bench(output_position_wait_s=0.0) as b:
        b.drive.connect()
        b.epos.tpdos = {0x181: struct.pack("<HiH", 0x0337, 0, 0), 0x281: bytes(4)}
        b.epos.hold_sdo_for = {(0x2300, 1)}  # answered only at the next SYNC
        b.epos.values[(0x2300, 1)] = (11, 4, True)
        first = b.cycle()
        b.epos.values[(0x2300, 1)] = (22, 4, True)
        second = b.cycle()
        assert second.output_position_counts == 11  # the answer to the first cycle's request
        assert second.output_position_age_s == pytest.approx(0.005)
        assert first.output_position_age_s >= 0.005  # still the value read at connect


@pytest.mark.parametrize(
    ("code", "register", "name", "severity"),
    [
        (0x2310, 0x03, "over_current", FaultSeverity.FAULT),
        (0x4210, 0x09, "over_temperature", FaultSeverity.FAULT),
        (0x3220, 0x05, "under_voltage", FaultSeverity.FAULT),
        (0x8150, 0x11, "can_cob_id_collision", FaultSeverity.WARNING),
        (0x1234, 0x01, "emcy_0x1234", FaultSeverity.FAULT),
    ],
)
def test_emcy_frames_become_named_faults(
    code: int, register: int, name: str, severity: FaultSeverity
) -> None:
    with bench() as b:
        b.drive.connect()
        b.epos.tpdos = {0x181: struct.pack("<HiH", 0x0308, 0, 0), 0x281: bytes(4)}
        b.epos.emcy(code, register)
        faults = b.cycle().faults
        assert [(f.code, f.name, f.severity) for f in faults] == [(code, name, severity)]
        assert b.cycle().faults == faults  # active until cleared
        b.epos.emcy(0x0000, 0x00)  # errors cleared
        assert b.cycle().faults == ()
        assert b.drive.emcy_log[-1][1].code == 0


def test_boot_up_and_stopped_heartbeats_are_faults() -> None:
    with bench(feedback_timeout_s=0.05) as b:
        b.drive.connect()
        b.epos.tpdos = {0x181: struct.pack("<HiH", 0x0337, 0, 0), 0x281: bytes(4)}
        b.epos.heartbeat(0x04)  # stopped
        b.clock.t_s += 0.005
        assert "drive_not_operational" in {f.name for f in b.drive.read_feedback().faults}
        b.epos.tpdos = {}  # a rebooted drive is pre-operational: no PDOs
        b.epos.heartbeat(0x00)  # boot-up
        b.clock.t_s += 0.005
        feedback = b.drive.read_feedback()
        assert "drive_rebooted" in {f.name for f in feedback.faults}
        assert feedback.state is DriveState.DISABLED


def test_missing_drive_heartbeat_raises_after_150_ms() -> None:
    with bench() as b:
        b.drive.connect()
        b.epos.tpdos = {0x181: struct.pack("<HiH", 0x0337, 0, 0), 0x281: bytes(4)}
        b.cycle()
        b.clock.t_s += 0.149
        b.drive.read_feedback()
        b.clock.t_s += 0.002
        with pytest.raises(DriveUnavailableError, match="no heartbeat"):
            b.drive.read_feedback()


def test_not_connected_and_bad_bus() -> None:
    drive = EposDrive(CanBusConfig(channel=unique_channel()))
    with pytest.raises(DriveUnavailableError):
        drive.read_feedback()
    with pytest.raises(DriveUnavailableError):
        drive.send_velocity(0.0)
    drive.disable()  # safe at any time
    drive.quick_stop()
    drive.close()
    with pytest.raises(TypeError, match="CanBusConfig"):
        EposDrive("can0")  # type: ignore[arg-type]


def test_stray_sdo_answers_do_not_confuse_a_blocking_transfer() -> None:
    """A late 0x2300:01 answer or another client's abort arriving just before the answer to
    a configuration write is ignored (python-canopen's client would take it for its own)."""
    with bench() as b:
        b.drive.connect()

        def stray(index: int, sub: int, value: int) -> None:
            if (index, sub) == (0x6060, 0):
                b.epos.send(0x581, bytes([0x43, 0x00, 0x23, 0x01, 5, 0, 0, 0]))
                b.epos.send(0x581, bytes([0x80, 0x00, 0x1A, 0x00]) + struct.pack("<I", 0x0F00FFC0))

        b.epos.on_download = stray
        b.drive.enable()  # would raise DriveCommandError (the abort) or SdoCommunicationError
        assert b.epos.values[(0x6040, 0)][0] == 0x000F
        assert b.epos.values[(0x6041, 0)][0] == 0x0337
