"""Every SimFault, injected through the simulated node, as the driver sees it (lock-step)."""

from __future__ import annotations

import pytest
from node_support import PERIOD_S, LockStepRig, lock_step_drive_config, lock_step_rig

from kneesea.hal import DriveCommandError, DriveState, DriveUnavailableError, FaultSeverity
from kneesea.hal.epos.state_machine import DeviceState
from kneesea.hardware.faults import FEEDBACK_LATE, OUTPUT_POSITION_TIMEOUT
from kneesea.hardware.link import RESYNC_READS
from kneesea.sim.epos_faults import FAULT_PARAMETERS, FrameKind, SimFault

# Faults that lose frames must not make every cycle wait long: short, bounded waits. A frame
# that is merely slow on a loaded machine can then be taken for lost, so the assertions
# below never count on a non-faulty cycle being on time unless its wait is long.
LOSSY = lock_step_drive_config(feedback_timeout_s=0.05, output_position_wait_s=0.05)


def _until_fresh(rig: LockStepRig, velocity: float | None = None) -> object:
    for _ in range(20):
        feedback = rig.cycle(velocity)
        if FEEDBACK_LATE not in feedback.faults:
            return feedback
    raise AssertionError("no fresh feedback in 20 cycles")


def _names(feedback: object) -> set[str]:
    return {f.name for f in feedback.faults}  # type: ignore[attr-defined]


def _moving(rig: LockStepRig, n: int = 20, velocity: float = 100.0) -> None:
    rig.drive.enable()
    rig.plant.set_external_torque(1.0)
    rig.run(n, velocity)


def test_every_fault_has_a_test_here() -> None:
    tested = {
        SimFault.DROP_FRAMES, SimFault.LATE_FRAMES, SimFault.SILENT_NODE,
        SimFault.EMCY_OVERCURRENT, SimFault.EMCY_OVERTEMPERATURE, SimFault.EMCY_UNDERVOLTAGE,
        SimFault.FROZEN_MOTOR_ENCODER, SimFault.FROZEN_OUTPUT_ENCODER,
        SimFault.SPIKE_MOTOR_ENCODER, SimFault.SPIKE_OUTPUT_ENCODER,
        SimFault.ENCODER_DISAGREEMENT, SimFault.SUPPLY_LOSS,
    }  # fmt: skip
    assert tested == set(SimFault) == set(FAULT_PARAMETERS)
    assert {f.value for f in SimFault} >= {"drop-frames", "supply-loss", "encoder-disagreement"}


def test_drop_all_tpdos_every_cycle_is_late_and_stale() -> None:
    with lock_step_rig(drive_config=LOSSY) as rig:
        _moving(rig)
        before = rig.cycle(100.0)
        rig.node.inject(SimFault.DROP_FRAMES, probability=1.0, kinds=frozenset({FrameKind.TPDO}))
        stale = rig.run(10, 100.0)
        assert all(FEEDBACK_LATE in f.faults for f in stale)
        assert all(f.motor_position_counts == before.motor_position_counts for f in stale)
        assert all(f.timestamp_s == before.timestamp_s for f in stale)
        assert rig.node.frames_dropped >= 20  # two TPDOs per cycle
        rig.node.clear(SimFault.DROP_FRAMES)
        fresh = _until_fresh(rig, 100.0)
        assert fresh.motor_position_counts > before.motor_position_counts  # type: ignore[attr-defined]
        assert rig.drive.statistics.late_feedback >= 10


def test_drop_half_of_the_sdo_answers_ages_the_output_position() -> None:
    config = lock_step_drive_config(feedback_timeout_s=10.0, output_position_wait_s=0.02)
    with lock_step_rig(drive_config=config, seed=3) as rig:
        _moving(rig)
        rig.node.inject(SimFault.DROP_FRAMES, probability=0.5, kinds=frozenset({FrameKind.SDO}))
        feedbacks = rig.run(60, 100.0)
        ages = [f.output_position_age_s for f in feedbacks]
        assert max(ages) >= PERIOD_S  # some cycles use an older 0x2300:01
        assert min(ages) == 0.0  # others got this cycle's answer
        assert any(OUTPUT_POSITION_TIMEOUT in f.faults for f in feedbacks)
        assert all(FEEDBACK_LATE not in f.faults for f in feedbacks)  # TPDOs unaffected


def test_late_tpdos_make_the_feedback_lag_by_the_delay() -> None:
    """20 ms late: 4 cycles without fresh data; then the late pairs are their own SYNCs' (still
    late, dated 4 periods back); after RESYNC_READS such reads the link takes the older
    answers for lost (kneesea.hardware.link) and the data, 4 cycles old, cannot be told from
    fresh (an EPOS SYNC carries no counter): the supervisor must catch that."""
    config = lock_step_drive_config(feedback_timeout_s=0.3, output_position_wait_s=0.05)
    with lock_step_rig(drive_config=config) as rig:
        _moving(rig)
        rig.node.inject(SimFault.LATE_FRAMES, delay_s=0.02, kinds=frozenset({FrameKind.TPDO}))
        truth, feedbacks = [], []
        for _ in range(14):
            feedbacks.append(rig.cycle(100.0))
            truth.append(rig.plant.readout().motor_position_counts)
        lagging = 4 + RESYNC_READS - 1  # late reads: 4 with nothing, then with old pairs
        assert all(FEEDBACK_LATE in f.faults for f in feedbacks[:lagging])
        for k in range(4, lagging):
            assert feedbacks[k].motor_position_counts == truth[k - 4]
            assert feedbacks[k].sample_age_s == pytest.approx(4 * PERIOD_S)
        for k in range(lagging, 14):
            assert FEEDBACK_LATE not in feedbacks[k].faults
            assert feedbacks[k].motor_position_counts == truth[k - 4]


def test_silent_node_then_back_needs_a_fault_reset() -> None:
    config = lock_step_drive_config(feedback_timeout_s=0.02, output_position_wait_s=0.0)
    with lock_step_rig(drive_config=config) as rig:
        _moving(rig)
        rig.node.inject(SimFault.SILENT_NODE)
        with pytest.raises(DriveUnavailableError):
            for _ in range(60):
                rig.cycle(100.0)
        # Cut off, the drive lost the host's heartbeat too and faulted (its EMCY went nowhere).
        assert rig.node.device_state.is_fault
        rig.node.clear(SimFault.SILENT_NODE)
        feedback = None
        for _ in range(30):  # until the drive's next heartbeat (50 ms) and fresh TPDOs
            try:
                feedback = rig.cycle()
            except DriveUnavailableError:
                continue
            if FEEDBACK_LATE not in feedback.faults:
                break
        assert feedback is not None and feedback.state is DriveState.FAULT
        for _ in range(100):  # let the quick-stop fault reaction end
            if rig.node.device_state is DeviceState.FAULT:
                break
            rig.cycle()
        rig.drive.fault_reset()
        rig.drive.enable()
        assert rig.cycle(1.0).state is DriveState.ENABLED


@pytest.mark.parametrize(
    ("fault", "name"),
    [
        (SimFault.EMCY_OVERCURRENT, "over_current"),
        (SimFault.EMCY_OVERTEMPERATURE, "over_temperature"),
        (SimFault.EMCY_UNDERVOLTAGE, "under_voltage"),
    ],
)
def test_emcy_faults_latch_until_cleared_and_reset(fault: SimFault, name: str) -> None:
    with lock_step_rig() as rig:
        _moving(rig)
        rig.node.inject(fault)
        feedback = rig.cycle(100.0)
        assert feedback.state is DriveState.FAULT
        [emcy] = [f for f in feedback.faults if f.name == name]
        assert emcy.code == fault.emcy_code and emcy.severity is FaultSeverity.FAULT
        assert rig.node.device_state is DeviceState.FAULT  # disabled at once (reaction D)
        assert feedback.current_a == 0.0
        with pytest.raises(DriveCommandError):
            rig.drive.fault_reset()  # the cause is still there
        assert name in _names(rig.cycle())  # reported every cycle until reset
        rig.node.clear(fault)
        rig.drive.fault_reset()
        feedback = rig.cycle()
        assert feedback.state is DriveState.DISABLED and feedback.faults == ()
        assert [code for _, code in rig.node.emcy_log] == [fault.emcy_code, 0x0000]


def test_frozen_motor_encoder_holds_position_and_reads_zero_speed() -> None:
    with lock_step_rig() as rig:
        _moving(rig)
        rig.node.inject(SimFault.FROZEN_MOTOR_ENCODER)
        frozen = rig.run(5, 100.0)
        truth = rig.plant.readout()
        assert len({f.motor_position_counts for f in frozen}) == 1
        assert truth.motor_position_counts > frozen[-1].motor_position_counts + 1000
        assert all(f.motor_velocity_rad_s == 0.0 for f in frozen)
        assert all(f.current_a != 0.0 for f in frozen)  # current flows, encoder still
        rig.node.clear(SimFault.FROZEN_MOTOR_ENCODER)
        assert rig.cycle(100.0).motor_position_counts == rig.plant.readout().motor_position_counts


def test_frozen_output_encoder_holds_the_sdo_value() -> None:
    with lock_step_rig() as rig:
        _moving(rig, n=40)
        rig.node.inject(SimFault.FROZEN_OUTPUT_ENCODER)
        frozen = rig.run(20, 100.0)
        assert len({f.output_position_counts for f in frozen}) == 1
        assert rig.plant.readout().output_position_counts > frozen[-1].output_position_counts


@pytest.mark.parametrize("fault", [SimFault.SPIKE_MOTOR_ENCODER, SimFault.SPIKE_OUTPUT_ENCODER])
def test_spike_is_one_wrong_sample(fault: SimFault) -> None:
    motor = fault is SimFault.SPIKE_MOTOR_ENCODER
    with lock_step_rig() as rig:
        _moving(rig)
        rig.node.inject(fault, amplitude_counts=777, samples=1)
        errors = []
        for _ in range(4):
            feedback = rig.cycle(100.0)
            truth = rig.plant.readout()
            if motor:
                errors.append(feedback.motor_position_counts - truth.motor_position_counts)
            else:
                errors.append(feedback.output_position_counts - truth.output_position_counts)
        assert errors == [777, 0, 0, 0]
        assert fault not in rig.node.active_faults  # a spike clears itself


def test_encoder_disagreement_offsets_the_output_encoder() -> None:
    with lock_step_rig() as rig:
        _moving(rig)
        rig.node.inject(SimFault.ENCODER_DISAGREEMENT, offset_counts=-150, drift_counts_per_s=200.0)
        errors = []
        for _ in range(20):
            feedback = rig.cycle(100.0)
            errors.append(
                feedback.output_position_counts - rig.plant.readout().output_position_counts
            )
        assert errors[0] == -150 + 1  # 5 ms of drift at 200 counts/s is one count
        assert errors[-1] == -150 + int(200.0 * 20 * PERIOD_S)


def test_supply_loss_emcy_then_silence_then_reboot() -> None:
    config = lock_step_drive_config(feedback_timeout_s=0.02, output_position_wait_s=0.0)
    with lock_step_rig(drive_config=config) as rig:
        _moving(rig)
        rig.node.inject(SimFault.SUPPLY_LOSS)
        feedback = rig.cycle(100.0)
        assert "under_voltage" in _names(feedback)  # sent before the node went dark
        assert FEEDBACK_LATE in feedback.faults
        with pytest.raises(DriveUnavailableError):
            for _ in range(60):
                rig.cycle(100.0)
        rig.node.clear(SimFault.SUPPLY_LOSS)  # power back: the node reboots
        assert rig.node.device_state is DeviceState.SWITCH_ON_DISABLED
        feedback = rig.cycle()  # the boot-up message was heard
        assert "drive_rebooted" in _names(feedback)
        assert feedback.state is DriveState.DISABLED
        with pytest.raises(DriveUnavailableError, match="boot-up"):
            for _ in range(40):
                rig.cycle()  # 0x1017 is back to 0: no heartbeat until reconfigured
        rig.drive.connect()
        rig.drive.enable()
        assert rig.cycle(1.0).state is DriveState.ENABLED


def test_fault_with_duration_clears_itself() -> None:
    with lock_step_rig() as rig:
        _moving(rig)
        rig.node.inject(SimFault.FROZEN_OUTPUT_ENCODER, duration_s=0.05)
        rig.run(11, 100.0)
        assert SimFault.FROZEN_OUTPUT_ENCODER not in rig.node.active_faults


def test_bad_injection_arguments_are_named() -> None:
    with lock_step_rig(connect=False) as rig:
        with pytest.raises(ValueError, match="no parameter 'amplitude'"):
            rig.node.inject(SimFault.SPIKE_MOTOR_ENCODER, amplitude=5)
        with pytest.raises(ValueError, match="probability"):
            rig.node.inject(SimFault.DROP_FRAMES, probability=-0.1)
        with pytest.raises(TypeError):
            rig.node.inject("drop-frames")  # type: ignore[arg-type]
        assert rig.node.active_faults == frozenset()
