"""The EPOS 24/5 driver: :class:`EposDrive` implements :class:`kneesea.hal.Drive` over CANopen.

Connection (:meth:`EposDrive.connect`) puts the drive in NMT Pre-Operational, writes its
configuration by SDO (heartbeats, motor, encoders, master-encoder input, velocity mode, PDO
mapping of :mod:`kneesea.hardware.pdo`) and starts it (NMT Operational). Then every control
cycle is:

1. :meth:`~EposDrive.read_feedback` — send SYNC; send the SDO upload request of 0x2300:01
   (output encoder) without waiting for it; wait, bounded by the feedback timeout, for the two
   TPDOs the SYNC triggers (statusword, motor position, current; velocity); take the newest
   answered 0x2300:01 and report how much older than the TPDO sample it is;
2. the controller computes;
3. :meth:`~EposDrive.send_velocity` — one RPDO with the set-point in rpm, applied by the drive
   at the next SYNC.

That is :attr:`~kneesea.hardware.config.CycleMode.WAIT_FOR_FEEDBACK`, the default. With
:attr:`~kneesea.hardware.config.CycleMode.PIPELINED` step 3 also sends the SYNC and the
0x2300:01 request of the next cycle, right after the RPDO, and step 1 only collects what they
brought (waiting at most for what is left of the feedback timeout counted from that SYNC).
The frames on the bus are the same, in the same order; see ``docs/canopen.md``.

Time comes from the injected ``clock`` (seconds, monotonic); waiting for frames uses bounded
thread waits. Heartbeats: the drive produces one (0x1017) that the driver watches; the host
produces one (:class:`~kneesea.hardware.config.HeartbeatMode`) that the drive watches (0x1016).
A lost drive heartbeat makes :meth:`~EposDrive.read_feedback` raise
:class:`~kneesea.hal.DriveUnavailableError`.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from contextlib import suppress
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import can
import canopen

from kneesea.hal.drive import (
    DriveCommandError,
    DriveFault,
    DriveFeedback,
    DriveUnavailableError,
)
from kneesea.hal.epos import eds_path, parsed_once
from kneesea.hal.epos.emcy import EmcyMessage
from kneesea.hal.epos.od import (
    CONSUMER_HEARTBEAT_TIME_1,
    CONTROLWORD,
    CURRENT_ACTUAL,
    DIGITAL_POSITION_VALUE,
    EMCY_COB_BASE,
    HEARTBEAT_COB_BASE,
    MODES_OF_OPERATION,
    MODES_OF_OPERATION_DISPLAY,
    POSITION_ACTUAL,
    SDO_RESPONSE_COB_BASE,
    STATUSWORD,
    SYNC_COB_ID,
    VELOCITY_ACTUAL,
    VELOCITY_MODE_SETTING,
    NmtCommand,
    NmtState,
    OdEntry,
    OperationMode,
    cob_id,
)
from kneesea.hal.epos.state_machine import (
    STATUSWORD_REMOTE,
    ControlCommand,
    DeviceState,
    decode_statusword,
    to_drive_state,
)
from kneesea.hardware.config import CanBusConfig, CycleMode, EposConfig, HeartbeatMode
from kneesea.hardware.configure import write_configuration, write_pdo_mapping
from kneesea.hardware.faults import (
    DRIVE_NOT_OPERATIONAL,
    DRIVE_REBOOTED,
    FEEDBACK_LATE,
    OUTPUT_POSITION_TIMEOUT,
    SETPOINT_CLAMPED,
    output_position_abort,
)
from kneesea.hardware.link import DriveLink
from kneesea.hardware.pdo import (
    CONTROLWORD_RPDO,
    SETPOINT_RPDO,
    STATUS_TPDO,
    VELOCITY_TPDO,
    PdoLayout,
)
from kneesea.hardware.sdo_channel import SdoChannel
from kneesea.hardware.sdo_pipeline import PipelinedUpload
from kneesea.hardware.setpoint import VelocityConverter

__all__ = ["Clock", "DriveStatistics", "EposDrive"]

logger = logging.getLogger(__name__)

Clock = Callable[[], float]
"""A monotonic clock in seconds (``time.monotonic`` or a simulated clock)."""

_wall_clock: Clock = time.monotonic
"""Wall time (s) for the bounds of thread waits, which are wall time whatever ``clock`` is."""

_MAX_STATE_POLLS = 2000
_NOTIFIER_CYCLE_S = 0.1
"""Receive-thread wake-up period of an owned network; bounds how long close() waits for it."""


@dataclass(frozen=True)
class DriveStatistics:
    """Counters since :meth:`EposDrive.connect`."""

    cycles: int
    """SYNCs sent, one per cycle (by :meth:`EposDrive.read_feedback`, or in
    ``CycleMode.PIPELINED`` by :meth:`EposDrive.send_velocity`)."""
    late_feedback: int
    """Cycles whose TPDOs did not arrive within the feedback timeout."""
    output_position_timeouts: int
    """0x2300:01 requests abandoned without an answer."""
    output_position_aborts: int
    """0x2300:01 requests the drive aborted."""
    clamped_setpoints: int
    """Velocity set-points limited to the motor's maximum speed."""
    emcy_received: int
    """EMCY frames received (including code 0, errors cleared)."""
    host_heartbeats_sent: int
    """Host heartbeat frames sent from the cycle (``HeartbeatMode.CYCLE`` only)."""


class EposDrive:
    """A maxon EPOS 24/5 in velocity mode, as a :class:`kneesea.hal.Drive`.

    Parameters
    ----------
    bus
        Either a :class:`~kneesea.hardware.config.CanBusConfig` (the driver opens and closes
        its own bus) or a connected :class:`canopen.Network` to share (left open on close).
    config
        What to write to the drive and how to supervise it.
    clock
        Monotonic clock (s) for timestamps, heartbeats and timeouts. Use ``time.monotonic``
        against hardware or a real-time simulated node; a simulated clock advanced by one
        loop period per cycle against a lock-step node (with ``HeartbeatMode.CYCLE``).
    eds
        Object dictionary file; the shipped EPOS 24/5 EDS by default.
    settle
        Against a lock-step simulated drive only: ``settle()`` returns once every frame sent
        on the bus has been handled, the answers included (True; False if it gave up), and
        such a drive sends nothing more until the host's next frame. A read of the feedback
        then ends as soon as the bus has settled, whether the answers came or not, instead
        of waiting for them up to its time-outs. ``None`` (hardware, a real-time node): the
        reads wait for the frames, bounded by ``config``'s time-outs.

    Notes
    -----
    The constructor does no I/O; :meth:`connect` (or ``with EposDrive(...) as drive``) does.
    Methods must be called from one thread (the control loop); CAN callbacks run on the
    network's notifier thread and share state with it under a lock.
    """

    def __init__(
        self,
        bus: CanBusConfig | canopen.Network,
        config: EposConfig | None = None,
        *,
        clock: Clock = time.monotonic,
        eds: str | Path | None = None,
        settle: Callable[[], bool] | None = None,
    ) -> None:
        if not isinstance(bus, CanBusConfig | canopen.Network):
            raise TypeError(
                f"EposDrive.bus = {bus!r} is not allowed: must be a CanBusConfig or a "
                "canopen.Network"
            )
        self._bus_config = bus if isinstance(bus, CanBusConfig) else None
        self._shared_network = bus if isinstance(bus, canopen.Network) else None
        self._config = config if config is not None else EposConfig()
        self._clock = clock
        self._settle = settle
        self._eds = Path(eds) if eds is not None else eds_path()
        self._converter = VelocityConverter(
            self._config.velocity_unit, self._config.motor.max_speed_rpm
        )
        self._network: canopen.Network | None = None
        self._node: canopen.RemoteNode | None = None
        self._output: PipelinedUpload | None = None
        self._connected = False
        self._sdo_channel: SdoChannel | None = None
        self._subscriptions: list[tuple[int, Callable[[int, Any, float], None]]] = []
        self._heartbeat_task: Any = None
        self._heartbeat_paused = False
        self._last_heartbeat_sent_s = -float("inf")
        self._heartbeats_sent = 0
        self._link = self._new_link()
        # The control loop's own state (one thread; the lock makes statistics safe to read).
        self._lock = threading.Lock()
        self._controlword = 0
        self._quick_stop_pending = False
        self._pending_warnings: list[DriveFault] = []
        self._cycles = 0
        self._late_feedback = 0
        self._clamped = 0
        self._seen_output_timeouts = 0
        self._seen_output_aborts = 0
        self._pending_sync: tuple[int, float, float] | None = None
        """PIPELINED: (number, clock s, wall s) of the SYNC sent by send_velocity, not yet
        collected."""

    # ------------------------------------------------------------------ properties

    @property
    def config(self) -> EposConfig:
        """The configuration written at :meth:`connect`."""
        return self._config

    @property
    def converter(self) -> VelocityConverter:
        """The rad/s ↔ rpm conversion in use."""
        return self._converter

    @property
    def network(self) -> canopen.Network:
        """The CANopen network (after :meth:`connect`)."""
        if self._network is None:
            raise DriveUnavailableError("EposDrive is not connected")
        return self._network

    @property
    def connected(self) -> bool:
        """True between :meth:`connect` and :meth:`close`."""
        return self._connected

    @property
    def statistics(self) -> DriveStatistics:
        """Counters since :meth:`connect`."""
        out = self._output
        with self._lock:
            return DriveStatistics(
                cycles=self._cycles,
                late_feedback=self._late_feedback,
                output_position_timeouts=out.timeouts if out else 0,
                output_position_aborts=out.aborts if out else 0,
                clamped_setpoints=self._clamped,
                emcy_received=self._link.emcy_count,
                host_heartbeats_sent=self._heartbeats_sent,
            )

    @property
    def emcy_log(self) -> tuple[tuple[float, EmcyMessage], ...]:
        """The last EMCY frames received, as (host time s, message), oldest first."""
        return self._link.emcy_log

    # ------------------------------------------------------------------ lifecycle

    def __enter__(self) -> EposDrive:
        self.connect()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def connect(self) -> None:
        """Open the bus if needed, configure the drive and bring it to NMT Operational.

        Leaves the drive disabled (Switch On Disabled) in velocity mode with a zero set-point.
        May be called again after a drive reboot or a lost connection.

        Raises
        ------
        DriveUnavailableError
            If the drive does not answer.
        DriveCommandError
            If it refuses part of the configuration.
        """
        if self._connected or self._network is not None:
            self._teardown(orderly=False)
        cfg = self._config
        self._reset_runtime_state()
        if self._shared_network is not None:
            network = self._shared_network
        else:
            assert self._bus_config is not None
            network = canopen.Network()
            network.NOTIFIER_CYCLE = _NOTIFIER_CYCLE_S
            try:
                network.connect(
                    interface=self._bus_config.interface,
                    channel=self._bus_config.channel,
                    bitrate=self._bus_config.bitrate,
                )
            except (can.CanError, OSError, ValueError) as exc:
                raise DriveUnavailableError(
                    f"cannot open CAN bus {self._bus_config}: {exc}"
                ) from exc
        self._network = network
        od = parsed_once(self._eds, cfg.node_id, canopen.import_od)  # a copy of one parse
        node = canopen.RemoteNode(cfg.node_id, od)
        node.sdo.RESPONSE_TIMEOUT = cfg.sdo_timeout_s
        network.add_node(node)
        self._node = node
        self._output = PipelinedUpload(
            self._send, cfg.node_id, DIGITAL_POSITION_VALUE, self._clock, cfg.output_sdo_timeout_s
        )
        self._sdo_channel = SdoChannel(node, self._output, cfg.output_sdo_timeout_s)
        sdo_cob = cob_id(SDO_RESPONSE_COB_BASE, cfg.node_id)
        network.unsubscribe(sdo_cob, node.sdo.on_response)
        self._subscribe(sdo_cob, self._sdo_channel.on_response)
        link = self._link
        self._subscribe(cob_id(HEARTBEAT_COB_BASE, cfg.node_id), link.on_heartbeat)
        self._subscribe(cob_id(EMCY_COB_BASE, cfg.node_id), link.on_emcy)
        self._subscribe(STATUS_TPDO.cob_id(cfg.node_id), link.on_status_tpdo)
        self._subscribe(VELOCITY_TPDO.cob_id(cfg.node_id), link.on_velocity_tpdo)
        try:
            self._configure()
        except BaseException:
            self._teardown(orderly=False)
            raise
        self._connected = True

    def close(self) -> None:
        """Disable the drive, stop supervising each other, leave Operational, release the bus.

        Safe to call at any time; each step that needs the drive is skipped if it is not
        answering (bounded by the SDO timeout).
        """
        self._teardown(orderly=True)

    def stop_heartbeat(self) -> None:
        """Stop producing the host heartbeat, as if the host had died (for fault tests).

        The drive faults once its consumer timeout (0x1016) expires.
        """
        self._heartbeat_paused = True
        if self._heartbeat_task is not None:
            self._heartbeat_task.stop()
            self._heartbeat_task = None

    def resume_heartbeat(self) -> None:
        """Resume the host heartbeat after :meth:`stop_heartbeat`."""
        self._heartbeat_paused = False
        self._start_heartbeat()

    # ------------------------------------------------------------------ Drive protocol

    def enable(self) -> None:
        """Velocity mode, zero set-point, then Shutdown → Switch On + Enable Operation.

        Follows the maxon application note: write 0x6060 = −2 and read back 0x6061, write
        0x206B = 0, controlword 0x0006 and wait for Ready to Switch On, controlword 0x000F and
        wait for Operation Enable (passing Switched On, Refresh and Measure Init). Blocks at
        most ``config.command_timeout_s`` per state.

        Raises
        ------
        DriveCommandError
            If a fault is latched (call :meth:`fault_reset` first) or a state is not reached.
        DriveUnavailableError
            If the drive does not answer.
        """
        self._require_connected()
        state = self._read_state()
        if state is not None and state.is_fault:
            raise DriveCommandError(
                f"cannot enable: the drive is in {state.name} ({self._fault_names()})"
            )
        self._sdo_write(MODES_OF_OPERATION, int(OperationMode.VELOCITY))
        mode = self._sdo_read(MODES_OF_OPERATION_DISPLAY)
        if mode != OperationMode.VELOCITY:
            raise DriveCommandError(
                f"modes of operation display 0x6061 = {mode}, expected {int(OperationMode.VELOCITY)}"
            )
        self._sdo_write(VELOCITY_MODE_SETTING, 0)
        with self._lock:
            self._quick_stop_pending = False
        if state is DeviceState.OPERATION_ENABLE:
            self._controlword = ControlCommand.ENABLE_OPERATION.controlword
            return
        if state not in (DeviceState.QUICK_STOP_ACTIVE, DeviceState.READY_TO_SWITCH_ON):
            self._write_controlword(ControlCommand.SHUTDOWN)
            self._wait_state(DeviceState.READY_TO_SWITCH_ON)
        self._write_controlword(ControlCommand.ENABLE_OPERATION)
        self._wait_state(DeviceState.OPERATION_ENABLE)

    def disable(self) -> None:
        """Disable Voltage (controlword 0x0000) and a zero set-point, one frame each, no wait.

        Never blocks; a bus error is logged, not raised (the drive's own heartbeat consumer
        is the back-up).
        """
        if self._network is None:
            return
        with self._lock:
            self._quick_stop_pending = False
            self._controlword = ControlCommand.DISABLE_VOLTAGE.controlword
        self._send_quietly(CONTROLWORD_RPDO, ControlCommand.DISABLE_VOLTAGE.controlword)
        self._send_quietly(SETPOINT_RPDO, 0)

    def quick_stop(self) -> None:
        """Quick Stop (controlword 0x000B): the drive ramps to standstill on 0x6085.

        Does not block. Once a later :meth:`read_feedback` sees Quick Stop Active with
        |velocity| ≤ ``config.standstill_rpm``, the driver sends Disable Voltage, so the drive
        ends disabled.
        """
        if self._network is None:
            return
        with self._lock:
            self._quick_stop_pending = True
            self._controlword = ControlCommand.QUICK_STOP.controlword
        self._send_quietly(CONTROLWORD_RPDO, ControlCommand.QUICK_STOP.controlword)

    def fault_reset(self) -> None:
        """Rising edge of controlword bit 7 (0x0000 then 0x0080); ends in Switch On Disabled.

        If the fault reaction (quick-stop ramp) is still running, waits for it to end first,
        within ``config.command_timeout_s``.

        Raises
        ------
        DriveCommandError
            If the drive stays in Fault (the cause is still present).
        """
        self._require_connected()
        state = self._read_state()
        if state in (
            DeviceState.FAULT_REACTION_ACTIVE_ENABLED,
            DeviceState.FAULT_REACTION_ACTIVE_DISABLED,
        ):  # a reset edge during the fault reaction would be ignored
            self._wait_state(DeviceState.FAULT, what="fault reaction", stop_on_fault=False)
        self._write_controlword(ControlCommand.DISABLE_VOLTAGE)
        self._write_controlword(ControlCommand.FAULT_RESET)
        self._wait_state(DeviceState.SWITCH_ON_DISABLED, what="fault reset", stop_on_fault=False)
        self._write_controlword(ControlCommand.DISABLE_VOLTAGE)
        self._link.clear_emcy()

    def send_velocity(self, motor_velocity_rad_s: float) -> None:
        """Send the motor-velocity set-point (rad/s at the motor) in the set-point RPDO.

        Converted to rpm by :attr:`converter` (rounded, clamped to the motor's maximum speed;
        a clamp is reported as a ``setpoint_clamped`` warning in the next feedback). In
        ``CycleMode.PIPELINED`` the next cycle's SYNC and 0x2300:01 request follow the RPDO
        (one SYNC per cycle: not if one is already outstanding).

        Raises
        ------
        ValueError
            If the command is NaN or infinite; a zero set-point is sent instead.
        DriveUnavailableError
            If the frame cannot be sent.
        """
        self._require_connected()
        try:
            setpoint = self._converter.setpoint(motor_velocity_rad_s)
        except ValueError:
            self._send_quietly(SETPOINT_RPDO, 0)
            self._pipeline_sync()
            raise
        if setpoint.clamped:
            with self._lock:
                self._clamped += 1
                self._pending_warnings.append(SETPOINT_CLAMPED)
        self._send(SETPOINT_RPDO.cob_id(self._config.node_id), SETPOINT_RPDO.pack(setpoint.rpm))
        self._pipeline_sync()

    def read_feedback(self) -> DriveFeedback:
        """Run the cycle's SYNC and return the sample it produced.

        In ``CycleMode.PIPELINED`` the SYNC was sent by the previous :meth:`send_velocity`;
        this call then returns the sample it produced if complete, waiting at most for what is
        left of the feedback timeout counted from that SYNC (``sample_age_s`` says how old it
        is). With no SYNC outstanding it sends one and waits, as in ``WAIT_FOR_FEEDBACK``.

        The SYNC is sent whatever the state of the link (a SYNC producer does not wait for
        its consumers); the heartbeat is checked after the wait.

        Raises
        ------
        DriveUnavailableError
            If the drive's heartbeat has been missing for longer than its timeout, or the
            SYNC cannot be sent.
        """
        self._require_connected()
        cfg = self._config
        output = self._output
        assert output is not None
        if cfg.heartbeat_mode is HeartbeatMode.CYCLE:
            self._heartbeat_if_due(self._clock())
        link = self._link
        call_s = self._clock()
        pending, self._pending_sync = self._pending_sync, None
        if pending is None:
            number, sync_s, sync_wall_s = self._sync()
        else:
            number, sync_s, sync_wall_s = pending
        # A settled lock-step bus has brought all there is: no wait (the constructor's settle).
        settled = self._settle is not None and self._settle()
        left_s = 0.0 if settled else sync_wall_s + cfg.effective_feedback_timeout_s - _wall_clock()
        complete = link.wait_sample(number, max(0.0, left_s))
        silent_s = link.heartbeat_silence_s()
        heard = link.snapshot()
        if silent_s > cfg.drive_heartbeat_timeout_s:
            hint = "; it sent a boot-up message: reconnect" if heard.rebooted else ""
            raise DriveUnavailableError(
                f"no heartbeat from node {cfg.node_id} for {silent_s:.3f} s "
                f"(timeout {cfg.drive_heartbeat_timeout_s:.3f} s){hint}"
            )
        if complete and cfg.output_position_wait_s > 0.0:
            output.wait_answer_after(sync_s, 0.0 if settled else cfg.output_position_wait_s)
        sample = output.latest()
        assert sample is not None
        faults: list[DriveFault] = list(heard.active_emcy)
        if heard.rebooted:
            faults.append(DRIVE_REBOOTED)
        if heard.nmt_state not in (NmtState.OPERATIONAL, None):
            faults.append(DRIVE_NOT_OPERATIONAL)
        with self._lock:
            faults.extend(self._pending_warnings)
            self._pending_warnings.clear()
            if not complete:
                self._late_feedback += 1
                faults.append(FEEDBACK_LATE)
            if output.timeouts > self._seen_output_timeouts:
                self._seen_output_timeouts = output.timeouts
                faults.append(OUTPUT_POSITION_TIMEOUT)
            if output.aborts > self._seen_output_aborts:
                self._seen_output_aborts = output.aborts
                faults.append(output_position_abort(output.last_abort_code or 0))
            quick_stop_pending = self._quick_stop_pending
        state = decode_statusword(heard.statusword)
        if quick_stop_pending:
            standstill = abs(heard.velocity_rpm) <= cfg.standstill_rpm
            if state is DeviceState.QUICK_STOP_ACTIVE and standstill:
                self.disable()
            elif state not in (DeviceState.QUICK_STOP_ACTIVE, DeviceState.OPERATION_ENABLE):
                with self._lock:
                    self._quick_stop_pending = False
        return DriveFeedback(
            timestamp_s=heard.sample_s,
            motor_position_counts=heard.motor_counts,
            output_position_counts=sample.value,
            motor_velocity_rad_s=self._converter.measured_rad_s(heard.velocity_rpm),
            current_a=heard.current_ma / 1000.0,
            state=to_drive_state(state),
            faults=tuple(dict.fromkeys(faults)),
            output_position_age_s=max(0.0, heard.sample_sync_s - sample.requested_at_s),
            statusword=heard.statusword,
            sample_age_s=max(0.0, call_s - heard.sample_sync_s),
        )

    def _sync(self) -> tuple[int, float, float]:
        """Send the cycle's SYNC and 0x2300:01 request; (number, clock s, wall s) of the SYNC."""
        output = self._output
        assert output is not None
        with self._lock:
            self._cycles += 1
        sync_s = self._clock()
        sync_wall_s = _wall_clock()
        number = self._link.arm(sync_s)
        self._send(SYNC_COB_ID, b"")
        output.request()
        return number, sync_s, sync_wall_s

    def _pipeline_sync(self) -> None:
        """PIPELINED: after the set-point, the next cycle's SYNC (once per cycle).

        Also after a late read: the link gives each TPDO pair to its own SYNC, in order
        (:mod:`kneesea.hardware.link`), so late TPDOs are never taken for the next SYNC's.
        """
        if self._config.cycle_mode is CycleMode.PIPELINED and self._pending_sync is None:
            self._pending_sync = self._sync()

    # ------------------------------------------------------------------ configuration

    def _configure(self) -> None:
        cfg = self._config
        node = self._node
        assert node is not None
        node.nmt.send_command(NmtCommand.ENTER_PRE_OPERATIONAL)
        self._write_controlword(ControlCommand.DISABLE_VOLTAGE)
        self._start_heartbeat()
        # The drive's consumer starts monitoring at the first heartbeat it receives: send one
        # right after 0x1016, so that a host dying before its next periodic one is caught.
        write_configuration(self._sdo(), cfg, after_consumer=self._send_heartbeat_frame)
        write_pdo_mapping(self._sdo(), cfg.node_id)
        node.nmt.send_command(NmtCommand.START)
        statusword = self._sdo_read(STATUSWORD)
        if not statusword & STATUSWORD_REMOTE:
            raise DriveCommandError(
                f"statusword 0x{statusword:04X} after NMT start has bit 9 (remote) clear: "
                "the drive did not enter Operational"
            )
        output = self._output
        assert output is not None
        output.seed(self._sdo_read(DIGITAL_POSITION_VALUE), self._clock())
        self._link.start(
            statusword,
            self._sdo_read(POSITION_ACTUAL),
            self._sdo_read(CURRENT_ACTUAL),
            self._sdo_read(VELOCITY_ACTUAL),
        )
        self._heartbeat_if_due(self._clock(), force=True)

    # ------------------------------------------------------------------ teardown

    def _teardown(self, *, orderly: bool) -> None:
        network = self._network
        if network is None:
            return
        self._link.stop()
        if orderly and self._connected:
            self.disable()
            alive = self._link.heartbeat_silence_s() <= self._config.drive_heartbeat_timeout_s
            if alive:
                try:
                    self._sdo_write(CONSUMER_HEARTBEAT_TIME_1, 0)
                except (DriveCommandError, DriveUnavailableError) as exc:
                    logger.warning("could not disarm the drive's heartbeat consumer: %s", exc)
            try:
                if self._node is not None:
                    self._node.nmt.send_command(NmtCommand.ENTER_PRE_OPERATIONAL)
            except (can.CanError, RuntimeError) as exc:
                logger.warning("could not send NMT pre-operational: %s", exc)
        self._connected = False
        if self._heartbeat_task is not None:
            self._heartbeat_task.stop()
            self._heartbeat_task = None
        for can_id, callback in self._subscriptions:
            with suppress(KeyError, ValueError):
                network.unsubscribe(can_id, callback)
        self._subscriptions.clear()
        node = self._node
        if node is not None and node.id is not None and node.id in network:
            network.subscribe(node.sdo.tx_cobid, node.sdo.on_response)
            del network[node.id]
        self._node = None
        self._sdo_channel = None
        if self._shared_network is None:
            network.disconnect()
        self._network = None

    # ------------------------------------------------------------------ heartbeat

    def _start_heartbeat(self) -> None:
        if self._heartbeat_paused or self._network is None:
            return
        cfg = self._config
        if cfg.heartbeat_mode is HeartbeatMode.BACKGROUND and self._heartbeat_task is None:
            self._heartbeat_task = self._network.send_periodic(
                cob_id(HEARTBEAT_COB_BASE, cfg.host_node_id),
                bytes([NmtState.OPERATIONAL]),
                cfg.host_heartbeat_period_s,
            )
        elif cfg.heartbeat_mode is HeartbeatMode.CYCLE:
            self._heartbeat_if_due(self._clock(), force=True)

    def _send_heartbeat_frame(self) -> None:
        node_id = self._config.host_node_id
        self._send(cob_id(HEARTBEAT_COB_BASE, node_id), bytes([NmtState.OPERATIONAL]))

    def _heartbeat_if_due(self, now: float, *, force: bool = False) -> None:
        cfg = self._config
        if cfg.heartbeat_mode is not HeartbeatMode.CYCLE or self._heartbeat_paused:
            return
        if force or now - self._last_heartbeat_sent_s >= cfg.host_heartbeat_period_s - 1e-9:
            self._last_heartbeat_sent_s = now
            self._heartbeats_sent += 1
            self._send(cob_id(HEARTBEAT_COB_BASE, cfg.host_node_id), bytes([NmtState.OPERATIONAL]))

    # ------------------------------------------------------------------ CAN callbacks

    def _subscribe(self, can_id: int, callback: Callable[[int, Any, float], None]) -> None:
        assert self._network is not None
        self._network.subscribe(can_id, callback)
        self._subscriptions.append((can_id, callback))

    # ------------------------------------------------------------------ SDO and frames

    def _sdo(self) -> SdoChannel:
        if self._sdo_channel is None:
            raise DriveUnavailableError("EposDrive is not connected")
        return self._sdo_channel

    def _sdo_write(self, entry: OdEntry, value: int) -> None:
        self._sdo().write(entry, value)

    def _sdo_read(self, entry: OdEntry) -> int:
        return self._sdo().read(entry)

    def _write_controlword(self, command: ControlCommand) -> None:
        self._sdo_write(CONTROLWORD, command.controlword)
        with self._lock:
            self._controlword = command.controlword

    def _read_state(self) -> DeviceState | None:
        statusword = self._sdo_read(STATUSWORD)
        return decode_statusword(statusword)

    def _wait_state(
        self, target: DeviceState, *, what: str = "enable", stop_on_fault: bool = True
    ) -> None:
        deadline = self._clock() + self._config.command_timeout_s
        state: DeviceState | None = None
        for _ in range(_MAX_STATE_POLLS):
            state = self._read_state()
            if state is target:
                return
            if stop_on_fault and state is not None and state.is_fault:
                break
            if self._clock() > deadline:
                break
        raise DriveCommandError(
            f"{what}: the drive is in {state.name if state else 'an undocumented state'}, "
            f"expected {target.name} ({self._fault_names()})"
        )

    def _fault_names(self) -> str:
        names = [f.name for f in self._link.snapshot().active_emcy]
        return "active EMCY: " + (", ".join(names) if names else "none")

    def _send(self, can_id: int, data: bytes) -> None:
        network = self._network
        if network is None:
            raise DriveUnavailableError("EposDrive is not connected")
        try:
            network.send_message(can_id, data)
        except (can.CanError, RuntimeError) as exc:
            raise DriveUnavailableError(f"cannot send frame 0x{can_id:03X}: {exc}") from exc

    def _send_quietly(self, layout: PdoLayout, value: int) -> None:
        try:
            self._send(layout.cob_id(self._config.node_id), layout.pack(value))
        except DriveUnavailableError as exc:
            logger.warning("%s", exc)

    def _require_connected(self) -> None:
        if not self._connected:
            raise DriveUnavailableError("EposDrive is not connected (call connect())")

    def _reset_runtime_state(self) -> None:
        self._link = self._new_link()
        with self._lock:
            self._controlword = 0
            self._quick_stop_pending = False
            self._pending_warnings = []
            self._cycles = 0
            self._late_feedback = 0
            self._clamped = 0
            self._seen_output_timeouts = 0
            self._seen_output_aborts = 0
        self._pending_sync = None

    def _new_link(self) -> DriveLink:
        return DriveLink(self._clock)
