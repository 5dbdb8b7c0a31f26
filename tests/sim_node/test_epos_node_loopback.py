"""The unchanged driver against the simulated node over the virtual bus (lock-step and real time)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest
from node_support import PERIOD_S, lock_step_drive_config, lock_step_rig, unique_channel

from kneesea.hal import Drive, DriveState
from kneesea.hal.epos.state_machine import DeviceState
from kneesea.hardware import CanBusConfig, CycleMode, EposConfig, EposDrive
from kneesea.model.params import paper_sea
from kneesea.sim.epos_loopback_plant import LoopbackPlant
from kneesea.sim.epos_node import SimulatedEpos, SimulatedEposConfig
from kneesea.sim.loads import FixedOutput
from kneesea.sim.plant import OrthosisPlant
from kneesea.units import VelocityUnitReading, rad_s_to_rpm, rpm_to_rad_s


def _expected_after_sync(twin: LoopbackPlant, active_rad_s: float) -> None:
    twin.set_power_enabled(True)
    twin.set_velocity_setpoint(active_rad_s)
    twin.advance(PERIOD_S)


def test_driver_is_a_hal_drive() -> None:
    drive = EposDrive(CanBusConfig(channel=unique_channel()))
    assert isinstance(drive, Drive)
    assert not drive.connected  # the constructor does no I/O


@pytest.mark.parametrize("mode", list(CycleMode))
def test_enable_setpoints_feedback_disable_exact(mode: CycleMode) -> None:
    """Both encoders, velocity and current follow the plant exactly, one sample late.

    The same in both cycle modes: the frames reach the node in the same order.
    """
    with lock_step_rig(drive_config=lock_step_drive_config(cycle_mode=mode)) as rig:
        assert rig.node.device_state is DeviceState.SWITCH_ON_DISABLED
        rig.drive.enable()
        assert rig.node.device_state is DeviceState.OPERATION_ENABLE
        twin = LoopbackPlant()
        rig.plant.set_external_torque(2.0)
        twin.set_external_torque(2.0)
        commands = [20.0 * math.sin(0.1 * k) for k in range(60)]
        active = 0.0  # set-point active in the node (applied at the SYNC after it is sent)
        pending = 0.0
        for command in commands:
            feedback = rig.cycle(command)
            _expected_after_sync(twin, rpm_to_rad_s(round(rad_s_to_rpm(active))))
            active = pending
            pending = command
            expected = twin.readout()
            assert feedback.state is DriveState.ENABLED
            assert feedback.motor_position_counts == expected.motor_position_counts
            assert feedback.output_position_counts == expected.output_position_counts
            assert feedback.output_position_age_s == 0.0
            assert feedback.motor_velocity_rad_s == pytest.approx(
                rpm_to_rad_s(round(rad_s_to_rpm(expected.motor_velocity_rad_s))), abs=1e-9
            )
            assert feedback.current_a == pytest.approx(
                round(expected.current_a * 1000) / 1000, abs=1e-9
            )
            assert feedback.faults == ()
        rig.drive.disable()
        feedback = rig.cycle()
        if mode is CycleMode.PIPELINED:
            # Sampled at the SYNC sent with the last set-point, before the (asynchronous)
            # Disable Voltage: seen one cycle later than with WAIT_FOR_FEEDBACK.
            assert feedback.state is DriveState.ENABLED
            feedback = rig.cycle()
        assert feedback.state is DriveState.DISABLED
        assert rig.node.device_state is DeviceState.SWITCH_ON_DISABLED


@pytest.mark.parametrize("mode", list(CycleMode))
def test_setpoint_acts_one_sample_after_it_is_sent(mode: CycleMode) -> None:
    """Synchronous RPDO: a command sent after SYNC k moves the motor from SYNC k+1 on.

    In both cycle modes: ``ControlLoopParams.delay_samples = 1`` describes either.
    """
    with lock_step_rig(drive_config=lock_step_drive_config(cycle_mode=mode)) as rig:
        rig.drive.enable()
        rig.run(3, 0.0)
        fb_sent = rig.cycle(50.0)  # sent after this SYNC
        fb_applied = rig.cycle(50.0)  # applied at this SYNC, after sampling
        fb_moving = rig.cycle(50.0)
        assert fb_sent.motor_position_counts == fb_applied.motor_position_counts == 0
        assert fb_moving.motor_velocity_rad_s > 10.0


def _closed_loop(mode: CycleMode, n: int) -> list[tuple[object, ...]]:
    """A feedback-dependent command sequence; what each cycle's feedback said."""
    out = []
    with lock_step_rig(drive_config=lock_step_drive_config(cycle_mode=mode)) as rig:
        rig.drive.enable()
        rig.plant.set_external_torque(1.5)
        command = 0.0
        for k in range(n):
            rig.clock.advance(PERIOD_S)
            fb = rig.drive.read_feedback()
            command = 40.0 * math.sin(0.2 * k) - 0.3 * fb.motor_velocity_rad_s
            rig.drive.send_velocity(command)
            out.append(
                (
                    fb.motor_position_counts,
                    fb.output_position_counts,
                    fb.motor_velocity_rad_s,
                    fb.current_a,
                    fb.statusword,
                    fb.faults,
                    fb.output_position_age_s,
                    fb.sample_age_s,
                )
            )
    return out


def test_pipelined_cycle_is_the_same_sampled_loop_in_lock_step() -> None:
    """Closed loop in lock-step: both modes give the same samples, cycle by cycle.

    Only where the host's sleep falls differs: the pipelined sample is one (driver-clock)
    period old at the read (the SYNC went out with the previous set-point), the waiting one
    is fresh; the first pipelined read has no SYNC outstanding and sends its own.
    """
    n = 80
    waiting = _closed_loop(CycleMode.WAIT_FOR_FEEDBACK, n)
    pipelined = _closed_loop(CycleMode.PIPELINED, n)
    assert [w[:-1] for w in waiting] == [p[:-1] for p in pipelined]
    assert {w[-1] for w in waiting} == {0.0}
    assert pipelined[0][-1] == 0.0
    assert all(p[-1] == pytest.approx(PERIOD_S) for p in pipelined[1:])
    assert len({w[0] for w in waiting}) > n // 2  # the motor really moved


@pytest.mark.parametrize("reading", list(VelocityUnitReading))
def test_velocity_reading_reaches_the_motor(reading: VelocityUnitReading) -> None:
    """AS_DESIGNED: the motor turns at the commanded rad/s; AS_BUILT: 2π/60 of it."""
    import dataclasses

    from node_support import lock_step_drive_config

    config = dataclasses.replace(lock_step_drive_config(), velocity_unit=reading)
    with lock_step_rig(drive_config=config) as rig:
        rig.drive.enable()
        feedback = rig.run(60, 100.0)[-1]  # 0.3 s = 30 τ: settled
        expected = 100.0 * reading.loop_gain
        assert feedback.motor_velocity_rad_s == pytest.approx(expected, abs=rpm_to_rad_s(1.0))


def test_quick_stop_ramps_then_disables() -> None:
    with lock_step_rig() as rig:
        rig.drive.enable()
        rig.run(40, 200.0)
        rig.drive.quick_stop()
        states = [rig.cycle().state for _ in range(60)]
        assert states[0] is DriveState.QUICK_STOP
        assert states[-1] is DriveState.DISABLED
        # 0x6085 = 100 000 rpm/s from about 1910 rpm: the ramp lasts 19 ms (4 cycles); the
        # loopback plant's first-order velocity loop (τ = 10 ms) trails it by τ × 100 000
        # rpm/s = 1000 rpm, which decays to the driver's 5 rpm of standstill in τ ln(200) =
        # 53 ms: about 15 cycles in all (the drive's default 10 000 rpm/s took 38).
        n_quick = sum(s is DriveState.QUICK_STOP for s in states)
        assert 4 <= n_quick <= 20
        assert rig.node.device_state is DeviceState.SWITCH_ON_DISABLED


def test_enable_twice_and_reenable_after_disable(compiled_plant_kernel: None) -> None:
    with lock_step_rig() as rig:
        rig.drive.enable()
        rig.drive.enable()
        rig.drive.disable()
        rig.cycle()
        rig.drive.enable()
        assert rig.cycle(1.0).state is DriveState.ENABLED


def test_orthosis_plant_against_a_fixed_output(compiled_plant_kernel: None) -> None:
    """The real simulator behind the node: pushing against a fixed output winds the spring."""
    sea = paper_sea(3)
    plant = OrthosisPlant(sea, FixedOutput())
    node_config = SimulatedEposConfig(motor_encoder_pulses_per_rev=1024)
    with lock_step_rig(plant, node_config=node_config) as rig:
        rig.drive.enable()
        feedbacks = rig.run(100, 10.0)
        last = feedbacks[-1]
        truth = plant.readout()
        assert last.motor_position_counts == truth.motor_position_counts
        assert last.output_position_counts == truth.output_position_counts
        assert truth.spring_torque_nm > 1.0  # the spring is wound
        assert last.current_a > 0.5  # against it the motor draws current
        rig.drive.disable()
        assert rig.cycle().state is DriveState.DISABLED


@pytest.mark.parametrize("mode", list(CycleMode))
def test_real_time_loopback(compiled_plant_kernel: None, mode: CycleMode) -> None:
    """Background thread and wall-clock heartbeats: the motor follows the set-point."""
    channel = unique_channel()
    plant = OrthosisPlant(paper_sea(3), FixedOutput())
    config = EposConfig(  # relaxed heartbeats: see test_epos_node_heartbeat.RELAXED_S
        cycle_mode=mode,
        feedback_timeout_s=0.5,
        sdo_timeout_s=2.0,
        host_heartbeat_period_s=0.1,
        drive_heartbeat_period_s=0.1,
    )
    with (
        SimulatedEpos(
            plant, SimulatedEposConfig(motor_encoder_pulses_per_rev=1024), channel=channel
        ) as node,
        EposDrive(CanBusConfig(channel=channel), config) as drive,
    ):
        drive.enable()
        feedback = drive.read_feedback()
        for _ in range(40):  # counted, not timed: a loaded machine only makes it longer
            feedback = drive.read_feedback()
            drive.send_velocity(5.0)
            time.sleep(0.005)
        assert feedback.state is DriveState.ENABLED
        assert feedback.motor_position_counts > 0
        assert node.time_s >= 40 * 0.005  # node time follows the wall clock: 40 sleeps passed
        assert drive.statistics.cycles >= 40
        if mode is CycleMode.PIPELINED:  # the SYNC left with the last set-point, before the sleep
            assert feedback.sample_age_s >= 0.005
        else:
            assert feedback.sample_age_s == 0.0


@pytest.mark.skipif(not Path("/sys/class/net/vcan0").exists(), reason="no SocketCAN vcan0")
def test_socketcan_vcan_loopback() -> None:
    """The same link over SocketCAN vcan0, when the machine has one."""
    plant = LoopbackPlant()
    with (
        SimulatedEpos(plant, SimulatedEposConfig(), interface="socketcan", channel="vcan0") as node,
        EposDrive(CanBusConfig(interface="socketcan", channel="vcan0"), EposConfig()) as drive,
    ):
        drive.enable()
        for _ in range(20):
            feedback = drive.read_feedback()
            drive.send_velocity(10.0)
            time.sleep(0.005)
        assert feedback.state is DriveState.ENABLED
        assert node.device_state is DeviceState.OPERATION_ENABLE
