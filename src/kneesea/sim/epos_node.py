"""A simulated EPOS 24/5 on CANopen, driven by the orthosis plant.

:class:`SimulatedEpos` is a python-canopen :class:`canopen.LocalNode` with the shipped EPOS 24/5
object dictionary, on python-can's virtual bus by default (SocketCAN ``vcan`` also works), so
that the hardware driver :class:`kneesea.hardware.EposDrive` runs the simulated orthosis
unchanged. It implements what the driver relies on:

* NMT (boot-up, Pre-Operational/Operational/Stopped, reset node and communication) and the
  heartbeat producer 0x1017;
* the heartbeat consumer 0x1016:01: on timeout EMCY 0x8130 and the quick-stop fault reaction
  (code chosen, see :mod:`kneesea.hal.epos.emcy`);
* the device state machine of :mod:`kneesea.hal.epos.state_machine` on controlword writes;
* velocity mode −2: 0x206B (rpm) is converted to rad/s and fed to the plant; quick-stop and
  fault-reaction ramps on 0x6085;
* PDOs as configured by the host (:mod:`kneesea.sim.epos_pdo`): TPDOs sent on SYNC — which
  ``LocalNode`` does not do by itself — and RPDOs applied on reception or at the next SYNC;
* SDO for everything, including the output encoder 0x2300:01;
* EMCY with the error register 0x1001 and history 0x1003;
* fault injection (:mod:`kneesea.sim.epos_faults`).

Two timing modes (:class:`TimingMode`): REAL_TIME advances the plant on a background thread
against a monotonic clock (started by :meth:`SimulatedEpos.start`, never by the constructor);
LOCK_STEP advances it by ``sync_period_s`` on every SYNC, so a test is deterministic whatever
the machine's load. The node's own time (heartbeats, timeouts, fault durations) is the plant's
time in both modes.

Beside it: :mod:`kneesea.sim.epos_config` (parameters, plant protocol), :mod:`.epos_bus`
(the gated network), :mod:`.epos_pdo` (PDO engine), :mod:`.epos_od_rules` (refused writes,
hardware-dependent defaults) and :mod:`.epos_faults` (fault injection). See docs/canopen.md.
"""

from __future__ import annotations

import heapq
import itertools
import logging
import math
import threading
import time
from collections.abc import Callable
from types import TracebackType
from typing import Any

import canopen
from canopen.sdo import SdoAbortedError

from kneesea.hal.epos import eds_path, parsed_once
from kneesea.hal.epos.emcy import (
    EMCY_CODES,
    ERRORS_CLEARED,
    HEARTBEAT_CONSUMER_EMCY,
    SETPOINT_TIMEOUT_EMCY,
    ErrorRegister,
    FaultReaction,
)
from kneesea.hal.epos.od import (
    CONSUMER_HEARTBEAT_TIME_1,
    CONTROLWORD,
    CURRENT_ACTUAL,
    CURRENT_ACTUAL_AVERAGED,
    DIGITAL_POSITION_POLARITY,
    DIGITAL_POSITION_VALUE,
    EMCY_COB_BASE,
    ENCODER_PULSE_NUMBER,
    ERROR_HISTORY_COUNT,
    ERROR_HISTORY_LENGTH,
    ERROR_REGISTER,
    HEARTBEAT_COB_BASE,
    MAX_PROFILE_VELOCITY,
    MODES_OF_OPERATION,
    MODES_OF_OPERATION_DISPLAY,
    POSITION_ACTUAL,
    POSITION_SENSOR_POLARITY,
    QUICK_STOP_DECELERATION,
    SDO_REQUEST_COB_BASE,
    SDO_RESPONSE_COB_BASE,
    STATUSWORD,
    SYNC_COB_ID,
    TPDO_COB_BASE,
    VELOCITY_ACTUAL,
    VELOCITY_ACTUAL_AVERAGED,
    VELOCITY_DEMAND,
    VELOCITY_MODE_SETTING,
    NmtCommand,
    NmtState,
    OperationMode,
    SdoAbort,
    cob_id,
    decode_consumer_heartbeat,
)
from kneesea.hal.epos.state_machine import (
    ControlCommand,
    DeviceState,
    InternalEvent,
    decode_controlword,
    statusword,
    transition,
)
from kneesea.model.validation import ParameterError
from kneesea.sim.epos_bus import GatedNetwork, NodeTimedTask
from kneesea.sim.epos_config import EposPlant, PlantReadoutLike, SimulatedEposConfig, TimingMode
from kneesea.sim.epos_faults import FaultInjector, FrameKind, SimFault
from kneesea.sim.epos_od_rules import HARDWARE_DEFAULTS, check_mapping, check_range
from kneesea.sim.epos_pdo import (
    PdoConfig,
    build_payload,
    read_rpdo_configs,
    read_tpdo_configs,
    split_payload,
)
from kneesea.sim.virtual_can import INTERFACE as VIRTUAL_CAN
from kneesea.units import rad_s_to_rpm, rpm_to_rad_s

__all__ = [
    "EposPlant",
    "PlantReadoutLike",
    "SimulatedEpos",
    "SimulatedEposConfig",
    "TimingMode",
]

logger = logging.getLogger(__name__)

_NMT_STATE_BY_NAME = {
    "INITIALISING": NmtState.BOOT_UP,
    "PRE-OPERATIONAL": NmtState.PRE_OPERATIONAL,
    "OPERATIONAL": NmtState.OPERATIONAL,
    "STOPPED": NmtState.STOPPED,
}
_UNDER_VOLTAGE = 0x3220
_ENCODER_RESOLUTION_ERROR = 0xFF03
_PDO_LENGTH_ERROR = 0x8210
_INT32 = 1 << 32
_INT16_MAX = (1 << 15) - 1


_INPUT_ENTRIES = frozenset(
    {
        (CONTROLWORD.index, 0),
        (VELOCITY_MODE_SETTING.index, 0),
        (MODES_OF_OPERATION.index, 0),
        (MAX_PROFILE_VELOCITY.index, 0),
        (QUICK_STOP_DECELERATION.index, 0),
    }
)
"""Objects whose write changes what drives the plant."""
_RAMP_STATES = frozenset({DeviceState.QUICK_STOP_ACTIVE, DeviceState.FAULT_REACTION_ACTIVE_ENABLED})
"""Device states in which the node ramps the motor down (in ``max_step_s`` steps)."""


def _wrap_i32(value: int) -> int:
    return ((value + (1 << 31)) % _INT32) - (1 << 31)


class SimulatedEpos:
    """A simulated EPOS 24/5 CANopen node driving an :class:`EposPlant`.

    Parameters
    ----------
    plant
        The simulated orthosis (shared: guard other access with :attr:`plant_lock`).
    config
        Node parameters.
    interface, channel, bitrate
        The python-can bus to join: by default ``kneesea_virtual``, python-can's in-process
        virtual bus with cheaper copies (:mod:`kneesea.sim.virtual_can`; it shares the channels
        of plain ``virtual`` buses); ``"socketcan", "vcan0"`` for vcan.
    clock
        Monotonic clock (s) of the real-time mode.
    seed
        Seed of the fault injector's random generator.

    Examples
    --------
    Nothing happens until :meth:`start` (or ``with SimulatedEpos(...) as node``); the
    constructor opens no bus and starts no thread.
    """

    def __init__(
        self,
        plant: EposPlant,
        config: SimulatedEposConfig | None = None,
        *,
        interface: str = VIRTUAL_CAN,
        channel: str = "kneesea",
        bitrate: int = 1_000_000,
        clock: Callable[[], float] = time.monotonic,
        seed: int | None = None,
    ) -> None:
        self._plant = plant
        self._config = config if config is not None else SimulatedEposConfig()
        node_id = self._config.node_id
        self._fixed_kinds = {  # the predefined connection set's frames it sends, by COB-ID
            cob_id(HEARTBEAT_COB_BASE, node_id): FrameKind.HEARTBEAT,
            cob_id(EMCY_COB_BASE, node_id): FrameKind.EMCY,
            cob_id(SDO_RESPONSE_COB_BASE, node_id): FrameKind.SDO,
        }
        self._sdo_request_cob = cob_id(SDO_REQUEST_COB_BASE, node_id)
        self._interface = interface
        self._channel = channel
        self._bitrate = bitrate
        self._clock = clock
        self._lock = threading.RLock()
        self._injector = FaultInjector(seed)
        self._network: GatedNetwork | None = None
        self._node: canopen.LocalNode | None = None
        self._thread: threading.Thread | None = None
        self._stop_event = threading.Event()
        self._clock_offset_s = 0.0
        self._tasks: list[NodeTimedTask] = []
        self._delayed: list[tuple[float, int, int, bytes]] = []
        self._seq = itertools.count()
        self._emcy_log: list[tuple[float, int]] = []
        self._frames_dropped = 0
        self._in_sync = False
        # A plant with a fixed fine step (OrthosisPlant.step_s) is advanced in whole steps.
        step = getattr(plant, "step_s", None)
        self._plant_step_s: float | None = float(step) if step else None
        self._chunk_s = self._config.max_step_s
        if self._plant_step_s is not None:
            self._chunk_s = (
                max(1, math.floor(self._chunk_s / self._plant_step_s + 1e-9)) * self._plant_step_s
            )
            if self._config.timing is TimingMode.LOCK_STEP:
                ratio = self._config.sync_period_s / self._plant_step_s
                if abs(ratio - round(ratio)) > 1e-6:
                    raise ParameterError(
                        "SimulatedEposConfig",
                        "sync_period_s",
                        self._config.sync_period_s,
                        f"must be a whole number of the plant's steps ({self._plant_step_s:g} s)",
                    )
        self._reset_device()

    # ------------------------------------------------------------------ public API

    @property
    def config(self) -> SimulatedEposConfig:
        """Node parameters."""
        return self._config

    @property
    def plant(self) -> EposPlant:
        """The plant the node drives."""
        return self._plant

    @property
    def plant_lock(self) -> threading.RLock:
        """Hold this while touching the plant from another thread (e.g. the leg's torque)."""
        return self._lock

    @property
    def running(self) -> bool:
        """Between :meth:`start` and :meth:`stop`."""
        return self._network is not None

    @property
    def device_state(self) -> DeviceState:
        """The device state."""
        with self._lock:
            return self._state

    @property
    def nmt_state(self) -> NmtState:
        """The NMT state."""
        with self._lock:
            return self._nmt_state()

    @property
    def time_s(self) -> float:
        """Node time = plant time (s)."""
        with self._lock:
            return self._plant.time_s

    @property
    def velocity_setpoint_rpm(self) -> int:
        """The active velocity set-point 0x206B (rpm)."""
        with self._lock:
            return self._setpoint_rpm

    @property
    def emcy_log(self) -> tuple[tuple[float, int], ...]:
        """EMCY codes raised, as (node time s, code); includes ones a fault kept off the bus."""
        with self._lock:
            return tuple(self._emcy_log)

    @property
    def frames_dropped(self) -> int:
        """Transmitted frames lost to faults (drop, silent, supply loss, NMT Stopped)."""
        with self._lock:
            return self._frames_dropped

    @property
    def active_faults(self) -> frozenset[SimFault]:
        """The faults being injected."""
        with self._lock:
            return frozenset(self._injector.active)

    def __enter__(self) -> SimulatedEpos:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    def start(self) -> None:
        """Join the bus, boot (boot-up message, Pre-Operational) and, in real time, start ticking."""
        if self._network is not None:
            raise RuntimeError("SimulatedEpos is already running")
        self._plant.warm_up()  # a compiled plant compiles here, not inside a SYNC or SDO answer
        network = GatedNetwork(self)
        network.connect(interface=self._interface, channel=self._channel, bitrate=self._bitrate)
        od = parsed_once(eds_path(), self._config.node_id, canopen.import_od)  # a copy of one parse
        node = canopen.LocalNode(self._config.node_id, od)
        node.add_read_callback(self._on_read)
        node.add_write_callback(self._on_write)
        with self._lock:
            self._network = network
            self._node = node
            network.add_node(node)
            self._boot(power_on=True)
        if self._config.timing is TimingMode.REAL_TIME:
            self._clock_offset_s = self._clock() - self._plant.time_s
            self._stop_event.clear()
            self._thread = threading.Thread(target=self._run, name="simulated-epos", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        """Stop ticking, power the plant down and leave the bus."""
        self._stop_event.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        with self._lock:
            network = self._network
            self._network = None
            self._tasks.clear()
            self._plant.set_power_enabled(False)
            self._plant.set_velocity_setpoint(0.0)
        if network is not None:
            network.disconnect()
        self._node = None

    def inject(
        self,
        fault: SimFault,
        *,
        duration_s: float | None = None,
        kinds: frozenset[FrameKind] | None = None,
        **params: float,
    ) -> None:
        """Start injecting a fault (see :class:`~kneesea.sim.epos_faults.SimFault`).

        Parameters
        ----------
        fault
            Which fault.
        duration_s
            Node time after which it clears itself; None = until :meth:`clear`.
        kinds
            For drop/late frames: which transmitted frames (default all).
        **params
            The fault's parameters (:data:`~kneesea.sim.epos_faults.FAULT_PARAMETERS`).
        """
        with self._lock:
            now = self._plant.time_s
            self._injector.validate(fault, duration_s=duration_s, kinds=kinds, **params)
            if fault is SimFault.SUPPLY_LOSS:
                # The under-voltage EMCY leaves while the node is still on the bus; then the
                # supply is gone: power stage off, node silent until the fault is cleared.
                self._present.add(_UNDER_VOLTAGE)
                if params.get("emcy_first", 1.0):
                    self._raise_error(_UNDER_VOLTAGE)
                self._supply_lost = True
                self._apply_plant_inputs(0.0)
            self._injector.inject(fault, now_s=now, duration_s=duration_s, kinds=kinds, **params)
            code = fault.emcy_code
            if code is not None:
                self._present.add(code)
                self._raise_error(code)

    def clear(self, fault: SimFault) -> None:
        """Stop injecting a fault; clearing ``supply-loss`` reboots the node."""
        with self._lock:
            if self._injector.clear(fault):
                self._on_fault_cleared(fault)

    # ------------------------------------------------------------------ device reset / boot

    def _reset_device(self) -> None:
        self._state = DeviceState.START
        self._controlword = 0
        self._setpoint_rpm = 0
        self._ramp_rad_s = 0.0
        self._mode = 1
        self._max_profile_velocity_rpm = 25000
        self._quick_stop_decel_rpm_s = 10000
        self._encoder_pulses = 500
        self._motor_inverted = False
        self._output_inverted = False
        self._pending_sync: dict[int, bytes] = {}
        self._tpdos: tuple[PdoConfig, ...] = ()
        self._default_tpdo_cobs = frozenset(cob_id(b, self._config.node_id) for b in TPDO_COB_BASE)
        self._tpdo_cobs: frozenset[int] | set[int] = self._default_tpdo_cobs
        self._rpdo_by_cob: dict[int, PdoConfig] = {}
        self._pdo_dirty = True
        self._sync_counter: dict[int, int] = {}
        self._consumer_cob: int | None = None
        self._consumer_timeout_s = 0.0
        self._consumer_last_s: float | None = None
        self._consumer_timed_out = False
        self._last_setpoint_s = 0.0
        self._setpoint_timed_out = False
        self._present: set[int] = set()
        self._error_register = 0
        self._history: list[int] = []
        self._supply_lost = False
        self._motor_sample = (0, 0, 0)
        self._sampling = False

    def _boot(self, *, power_on: bool) -> None:
        """Power-on (transitions 0, 1) or NMT Reset Node (19, 1): unsaved parameters are lost."""
        node = self._node
        assert node is not None
        self._reset_device()
        node.data_store.clear()
        for (index, sub), value in HARDWARE_DEFAULTS.items():
            var = node.object_dictionary.get_variable(index, sub)
            if var is not None:
                node.data_store.setdefault(index, {})[sub] = var.encode_raw(value)
        self._tasks.clear()
        self._apply(InternalEvent.RESET if power_on else InternalEvent.NMT_RESET_NODE)
        self._apply(InternalEvent.INIT_DONE)
        node.nmt.send_command(NmtCommand.RESET_NODE)  # sends the boot-up message
        node.nmt.send_command(NmtCommand.ENTER_PRE_OPERATIONAL)  # starts the 0x1017 heartbeat
        self._apply_plant_inputs(0.0)

    def _reset_communication(self) -> None:
        node = self._node
        assert node is not None
        for index in [i for i in node.data_store if 0x1000 <= i <= 0x1FFF]:
            del node.data_store[index]
        self._consumer_cob = None
        self._consumer_last_s = None
        self._consumer_timed_out = False
        self._present.discard(HEARTBEAT_CONSUMER_EMCY)
        self._pdo_dirty = True
        self._tasks.clear()
        node.nmt.send_command(NmtCommand.RESET_COMMUNICATION)
        node.nmt.send_command(NmtCommand.ENTER_PRE_OPERATIONAL)

    # ------------------------------------------------------------------ timing

    def _run(self) -> None:
        # While SYNCs come, each SYNC advances the plant to its own arrival (the sample needs
        # it there), so this thread stays out of the way: it advances the plant only once no
        # SYNC has done so for ``host_silence_s`` (and longer than a SYNC period and a tick: a
        # stalled or dead host), so that node time, heartbeats and timeouts go on. Advancing
        # here as well would make a SYNC that arrives meanwhile wait for the lock, then split
        # the work with it, or sample a backlog of SYNCs late.
        cfg = self._config
        idle_s = max(cfg.sync_period_s + cfg.tick_s, cfg.host_silence_s)
        while not self._stop_event.wait(cfg.tick_s):
            with self._lock:
                if self._network is None:
                    return
                now = self._clock() - self._clock_offset_s
                if now - self._plant.time_s > idle_s:
                    self._advance_to(now)

    def _advance_to(self, t_s: float, *, sync: bool = False) -> None:
        remaining = t_s - self._plant.time_s
        if self._plant_step_s is not None:
            remaining = math.floor(remaining / self._plant_step_s + 1e-9) * self._plant_step_s
        if remaining > 0.0:
            self._run_for(remaining, sync=sync)

    def _run_for(self, duration_s: float, *, sync: bool = False) -> None:
        remaining = duration_s
        max_step = self._chunk_s
        if sync and self._config.timing is TimingMode.REAL_TIME and self._state not in _RAMP_STATES:
            # A SYNC's catch-up, no ramp to follow: the plant's inputs are constant since the
            # last SYNC, so one plant call covers up to a SYNC period (its fixed cost, not the
            # integration, dominates the answer time). Events (heartbeats, timeouts) are then
            # checked at its end. Longer catch-ups (a silent host) keep ``max_step_s`` steps,
            # so node-time events keep their resolution however late the thread runs.
            max_step = max(max_step, min(remaining, self._config.sync_period_s))
        while remaining > 1e-12:
            dt = max_step if remaining > max_step * (1.0 + 1e-9) else remaining
            self._step(dt)
            remaining -= dt
            self._on_time(self._plant.time_s)

    def _step(self, dt: float) -> None:
        state = self._state
        if state is DeviceState.OPERATION_ENABLE:
            if self._mode == OperationMode.VELOCITY:
                limit = self._max_profile_velocity_rpm
                rpm = max(-limit, min(limit, self._setpoint_rpm))
                self._ramp_rad_s = rpm_to_rad_s(rpm)
            else:
                self._ramp_rad_s = 0.0  # other modes are not simulated: hold still
        elif state in _RAMP_STATES:
            decel = rpm_to_rad_s(self._quick_stop_decel_rpm_s) * dt
            v = self._ramp_rad_s
            self._ramp_rad_s = 0.0 if abs(v) <= decel else v - decel * (1.0 if v > 0 else -1.0)
        else:
            self._ramp_rad_s = 0.0
        self._apply_plant_inputs(self._ramp_rad_s)
        self._plant.advance(dt)
        if state is DeviceState.FAULT_REACTION_ACTIVE_ENABLED and self._ramp_rad_s == 0.0:
            self._apply(InternalEvent.FAULT_REACTION_DONE)

    def _apply_plant_inputs(self, velocity_rad_s: float) -> None:
        power = self._state.power_enabled and not self._supply_lost
        self._plant.set_power_enabled(power)
        self._plant.set_velocity_setpoint(velocity_rad_s if power else 0.0)

    def _on_time(self, now: float) -> None:
        for fault in self._injector.expire(now):
            self._on_fault_cleared(fault)
        network = self._network
        for task in list(self._tasks):
            if task.due_s <= now + 1e-9:
                self._send(task.can_id, task.data)
                task.due_s += task.period_s
                if task.due_s <= now:
                    task.due_s = now + task.period_s
        while self._delayed and self._delayed[0][0] <= now + 1e-9:
            _, _, can_id, data = heapq.heappop(self._delayed)
            if network is not None and not self._injector.isolated:
                network.raw_send(can_id, data)
            else:
                self._frames_dropped += 1
        if (
            self._consumer_last_s is not None
            and self._consumer_timeout_s > 0.0
            and not self._consumer_timed_out
            and now - self._consumer_last_s > self._consumer_timeout_s
        ):
            self._consumer_timed_out = True
            self._present.add(HEARTBEAT_CONSUMER_EMCY)
            self._raise_error(HEARTBEAT_CONSUMER_EMCY)
        timeout = self._config.setpoint_timeout_s
        if (
            timeout is not None
            and self._state is DeviceState.OPERATION_ENABLE
            and not self._setpoint_timed_out
            and now - self._last_setpoint_s > timeout
        ):
            self._setpoint_timed_out = True
            self._raise_error(SETPOINT_TIMEOUT_EMCY)

    def _add_task(self, can_id: int, data: bytes, period_s: float) -> NodeTimedTask:
        with self._lock:
            task = NodeTimedTask(self, can_id, data, period_s, self._plant.time_s)
            self._tasks.append(task)
            return task

    def _remove_task(self, task: NodeTimedTask) -> None:
        with self._lock:
            if task in self._tasks:
                self._tasks.remove(task)

    # ------------------------------------------------------------------ frames in and out

    def _kind(self, can_id: int) -> FrameKind | None:
        kind = self._fixed_kinds.get(can_id)
        if kind is not None:
            return kind
        if can_id in self._tpdo_cobs:
            return FrameKind.TPDO
        return None

    def _admit_tx(self, can_id: int, data: bytes) -> bool:
        with self._lock:
            kind = self._kind(can_id)
            if kind is None:
                return not self._injector.isolated
            if self._nmt_state() is NmtState.STOPPED and kind is not FrameKind.HEARTBEAT:
                self._frames_dropped += 1
                return False
            decision = self._injector.transmit(kind)
            if decision.drop:
                self._frames_dropped += 1
                return False
            if decision.delay_s > 0.0:
                due = self._plant.time_s + decision.delay_s
                heapq.heappush(self._delayed, (due, next(self._seq), can_id, data))
                return False
            return True

    def _send(self, can_id: int, data: bytes) -> None:
        if self._network is not None:
            self._network.send_message(can_id, data)

    def _admit_rx(self, can_id: int) -> bool:
        with self._lock:
            if self._injector.isolated:
                return False
            sdo_request = can_id == self._sdo_request_cob
            return not (sdo_request and self._nmt_state() is NmtState.STOPPED)

    def _before_dispatch(self, can_id: int, data: bytearray, timestamp: float = 0.0) -> None:
        if can_id == SYNC_COB_ID:
            self._on_sync(timestamp)
        elif can_id == self._consumer_cob:
            with self._lock:
                self._consumer_last_s = self._plant.time_s
                if self._consumer_timed_out:
                    self._consumer_timed_out = False
                    self._present.discard(HEARTBEAT_CONSUMER_EMCY)
        else:
            with self._lock:
                if self._pdo_dirty and self._nmt_state() is NmtState.OPERATIONAL:
                    self._refresh_pdos()
                config = self._rpdo_by_cob.get(can_id)
                if config is not None:
                    self._on_rpdo(config, bytes(data))

    def _after_dispatch(self, can_id: int, data: bytearray) -> None:
        if can_id != 0 or len(data) < 2:
            return
        command, target = data[0], data[1]
        if target not in (0, self._config.node_id):
            return
        with self._lock:
            if command == NmtCommand.RESET_NODE:
                self._boot(power_on=False)
            elif command == NmtCommand.RESET_COMMUNICATION:
                self._reset_communication()
            else:
                self._pdo_dirty = True
                if self._nmt_state() is NmtState.OPERATIONAL:
                    self._refresh_pdos()

    # ------------------------------------------------------------------ SYNC and PDOs

    def _on_sync(self, timestamp: float = 0.0) -> None:
        with self._lock:
            if self._config.timing is TimingMode.LOCK_STEP:
                self._run_for(self._config.sync_period_s)
            elif self._network is not None:
                # The EPOS samples when the SYNC reaches it: the frame's reception time stamp
                # (python-can's, wall clock), not when this thread got to it — a starved node
                # would otherwise sample later than the host dates the sample (by its SYNC).
                # Bounded by a time (SimulatedEposConfig.max_sync_age_s), not a period.
                now = self._clock() - self._clock_offset_s
                age = time.time() - timestamp if timestamp > 0.0 else 0.0
                self._advance_to(now - min(max(age, 0.0), self._config.max_sync_age_s), sync=True)
            if self._nmt_state() is not NmtState.OPERATIONAL:
                return
            self._refresh_pdos()
            node = self._node
            assert node is not None
            self._motor_sample = self._measure_motor()
            self._sampling = True
            try:
                for config in self._tpdos:
                    if not (config.valid and config.synchronous):
                        continue
                    every = max(1, config.transmission)
                    count = self._sync_counter.get(config.number, 0) + 1
                    self._sync_counter[config.number] = count % every
                    if count % every == 0:
                        self._send(config.cob_id, build_payload(node, config))
            finally:
                self._sampling = False
            # The set-points received since the last SYNC act from this SYNC's instant (plant
            # time stays there: no catch-up over the time the answer took).
            pending, self._pending_sync = self._pending_sync, {}
            self._in_sync = True
            try:
                for cob, data in pending.items():
                    rpdo = self._rpdo_by_cob.get(cob)
                    if rpdo is not None:
                        self._write_rpdo(rpdo, data)
            finally:
                self._in_sync = False

    def _on_sync_isolated(self) -> None:
        """Lock-step: SYNC is the simulation's clock, so time goes on while the node is cut off."""
        with self._lock:
            if self._config.timing is TimingMode.LOCK_STEP:
                self._run_for(self._config.sync_period_s)

    def _refresh_pdos(self) -> None:
        if not self._pdo_dirty or self._node is None:
            return
        self._tpdos = read_tpdo_configs(self._node)
        self._tpdo_cobs = self._default_tpdo_cobs | {t.cob_id for t in self._tpdos}
        self._rpdo_by_cob = {c.cob_id: c for c in read_rpdo_configs(self._node) if c.valid}
        self._sync_counter.clear()
        self._pdo_dirty = False

    def _on_rpdo(self, config: PdoConfig, data: bytes) -> None:
        if self._nmt_state() is not NmtState.OPERATIONAL:
            return
        if split_payload(config, data) is None:
            self._raise_error(_PDO_LENGTH_ERROR)
            return
        if config.synchronous:
            self._pending_sync[config.cob_id] = data
        else:
            self._write_rpdo(config, data)

    def _write_rpdo(self, config: PdoConfig, data: bytes) -> None:
        node = self._node
        parts = split_payload(config, data)
        if node is None or parts is None:
            return
        for index, sub, raw in parts:
            try:
                node.set_data(index, sub, raw)
            except SdoAbortedError as exc:
                logger.debug("RPDO write of 0x%04X:%02X refused: %s", index, sub, exc)

    # ------------------------------------------------------------------ measurements

    def _measure_motor(self) -> tuple[int, int, int]:
        r = self._plant.readout()
        counts = self._injector.motor_counts(int(r.motor_position_counts))
        rpm = (
            0
            if self._injector.motor_encoder_frozen
            else round(rad_s_to_rpm(r.motor_velocity_rad_s))
        )
        if self._motor_inverted:
            counts, rpm = -counts, -rpm
        current_ma = max(-_INT16_MAX, min(_INT16_MAX, round(r.current_a * 1000.0)))
        return _wrap_i32(counts), max(-(1 << 31), min((1 << 31) - 1, rpm)), current_ma

    def _measure_output(self) -> int:
        r = self._plant.readout()
        counts = self._injector.output_counts(
            int(r.output_position_counts), now_s=self._plant.time_s
        )
        return _wrap_i32(-counts if self._output_inverted else counts)

    def _catch_up(self, *, sync: bool = False) -> None:
        """Real time: advance the plant to now (before a read, a change of its inputs, or, with
        ``sync``, a SYNC's sample)."""
        if (
            self._config.timing is TimingMode.REAL_TIME
            and self._network is not None
            and not self._in_sync
        ):
            self._advance_to(self._clock() - self._clock_offset_s, sync=sync)

    def _current_motor_sample(self) -> tuple[int, int, int]:
        if not self._sampling:
            self._catch_up()
            self._motor_sample = self._measure_motor()
        return self._motor_sample

    # ------------------------------------------------------------------ object dictionary

    def _on_read(self, index: int, subindex: int, od: Any) -> int | None:
        key = (index, subindex)
        with self._lock:
            if key == (STATUSWORD.index, STATUSWORD.subindex):
                return statusword(self._state, remote=self._nmt_state() is NmtState.OPERATIONAL)
            if key in (
                (POSITION_ACTUAL.index, 0),
                (VELOCITY_ACTUAL.index, 0),
                (CURRENT_ACTUAL.index, 0),
                (VELOCITY_ACTUAL_AVERAGED.index, 0),
                (CURRENT_ACTUAL_AVERAGED.index, 0),
            ):
                counts, rpm, ma = self._current_motor_sample()
                if index == POSITION_ACTUAL.index:
                    return counts
                if index in (VELOCITY_ACTUAL.index, VELOCITY_ACTUAL_AVERAGED.index):
                    return rpm
                return ma
            if key == (DIGITAL_POSITION_VALUE.index, DIGITAL_POSITION_VALUE.subindex):
                self._catch_up()
                return self._measure_output()
            if key == (MODES_OF_OPERATION_DISPLAY.index, 0):
                return self._mode
            if key == (VELOCITY_DEMAND.index, 0):
                return self._setpoint_rpm if self._state is DeviceState.OPERATION_ENABLE else 0
            if key == (ERROR_REGISTER.index, 0):
                return self._error_register
            if index == ERROR_HISTORY_COUNT.index:
                if subindex == 0:
                    return len(self._history)
                return self._history[subindex - 1] if subindex <= len(self._history) else 0
            if key == (CONTROLWORD.index, 0):
                return self._controlword
        return None

    def _on_write(self, index: int, subindex: int, od: Any, data: bytes) -> None:
        with self._lock:
            value = (
                od.decode_raw(data)
                if od.data_type in canopen.objectdictionary.NUMBER_TYPES
                else None
            )
            if isinstance(value, int):
                check_range(od, value)
            if 0x1600 <= index <= 0x1603 or 0x1A00 <= index <= 0x1A03:
                assert self._node is not None
                operational = self._nmt_state() is NmtState.OPERATIONAL
                check_mapping(self._node, index, subindex, data, operational=operational)
            if 0x1400 <= index <= 0x1BFF:
                self._pdo_dirty = True
            entry = (index, subindex)
            if entry in _INPUT_ENTRIES:
                self._catch_up()  # the old input holds until now, the new one from now
            if entry == (CONTROLWORD.index, 0):
                assert isinstance(value, int)
                command = decode_controlword(value, self._controlword)
                self._controlword = value
                if command is not None:
                    self._apply(command)
            elif entry == (VELOCITY_MODE_SETTING.index, 0):
                assert isinstance(value, int)
                self._setpoint_rpm = value
                self._last_setpoint_s = self._plant.time_s
                self._setpoint_timed_out = False
            elif entry == (MODES_OF_OPERATION.index, 0):
                if value not in {int(m) for m in OperationMode}:
                    raise SdoAbortedError(SdoAbort.VALUE_RANGE)
                assert isinstance(value, int)
                self._mode = value
            elif entry == (MAX_PROFILE_VELOCITY.index, 0):
                assert isinstance(value, int)
                self._max_profile_velocity_rpm = value
            elif entry == (QUICK_STOP_DECELERATION.index, 0):
                assert isinstance(value, int)
                self._quick_stop_decel_rpm_s = value
            elif entry == (ENCODER_PULSE_NUMBER.index, ENCODER_PULSE_NUMBER.subindex):
                if self._state.power_enabled:
                    raise SdoAbortedError(SdoAbort.WRONG_DEVICE_STATE)
                assert isinstance(value, int)
                self._encoder_pulses = value
            elif entry == (POSITION_SENSOR_POLARITY.index, POSITION_SENSOR_POLARITY.subindex):
                assert isinstance(value, int)
                self._motor_inverted = bool(value & 1)
            elif entry == (DIGITAL_POSITION_POLARITY.index, DIGITAL_POSITION_POLARITY.subindex):
                self._output_inverted = bool(value)
            elif entry == (CONSUMER_HEARTBEAT_TIME_1.index, CONSUMER_HEARTBEAT_TIME_1.subindex):
                assert isinstance(value, int)
                producer, time_ms = decode_consumer_heartbeat(value)
                self._consumer_cob = cob_id(HEARTBEAT_COB_BASE, producer) if producer else None
                self._consumer_timeout_s = time_ms / 1000.0
                self._consumer_last_s = None  # monitoring starts at the first heartbeat
                self._consumer_timed_out = False
                self._present.discard(HEARTBEAT_CONSUMER_EMCY)
            elif entry == (ERROR_HISTORY_COUNT.index, 0):
                if value != 0:
                    raise SdoAbortedError(SdoAbort.VALUE_RANGE)
                self._history.clear()

    # ------------------------------------------------------------------ state machine, errors

    def _nmt_state(self) -> NmtState:
        node = self._node
        if node is None:
            return NmtState.BOOT_UP
        return _NMT_STATE_BY_NAME.get(node.nmt.state, NmtState.BOOT_UP)

    def _apply(self, event: ControlCommand | InternalEvent) -> None:
        result = transition(self._state, event, fault_present=bool(self._present))
        if not result.changed:
            return
        previous = self._state
        self._state = result.state
        logger.debug(
            "simulated EPOS: %s -> %s via %s (%s)",
            previous.name,
            result.state.name,
            result.numbers,
            getattr(event, "name", event),
        )
        if result.state is DeviceState.REFRESH:
            self._apply(InternalEvent.REFRESH_DONE)
        elif result.state is DeviceState.MEASURE_INIT:
            expected = self._config.motor_encoder_pulses_per_rev
            if expected is not None and expected != self._encoder_pulses:
                self._raise_error(_ENCODER_RESOLUTION_ERROR)
            else:
                self._apply(InternalEvent.MEASURE_INIT_DONE)
        elif result.state is DeviceState.OPERATION_ENABLE:
            self._last_setpoint_s = self._plant.time_s
            self._setpoint_timed_out = False
            if previous is not DeviceState.QUICK_STOP_ACTIVE:
                self._ramp_rad_s = 0.0
        elif (
            result.state
            in (DeviceState.QUICK_STOP_ACTIVE, DeviceState.FAULT_REACTION_ACTIVE_ENABLED)
            and previous is DeviceState.OPERATION_ENABLE
        ):
            # The quick-stop ramp (0x6085) starts from the motor's actual velocity (DSP-402;
            # for mode -2 on the EPOS 24/5 NOT CONFIRMED, see docs/runtime.md), whatever the
            # set-point was; the plant's current limit bounds the deceleration it reaches.
            self._ramp_rad_s = float(self._plant.readout().motor_velocity_rad_s)
        elif result.state is DeviceState.SWITCH_ON_DISABLED and previous is DeviceState.FAULT:
            self._error_register = 0
            self._emit_emcy(ERRORS_CLEARED)
        self._apply_plant_inputs(self._ramp_rad_s if result.state.power_enabled else 0.0)

    def _raise_error(self, code: int) -> None:
        row = EMCY_CODES.get(code)
        register = (
            row.register if row is not None else ErrorRegister.GENERIC
        ) | ErrorRegister.GENERIC
        self._error_register |= int(register)
        self._history.insert(0, code)
        del self._history[ERROR_HISTORY_LENGTH:]
        self._emit_emcy(code)
        reaction = row.reaction if row is not None else FaultReaction.DISABLE
        if reaction is FaultReaction.NONE:
            return
        self._apply(InternalEvent.FAULT)
        if (
            reaction is FaultReaction.DISABLE
            or self._state is DeviceState.FAULT_REACTION_ACTIVE_DISABLED
        ):
            self._ramp_rad_s = 0.0
            self._apply(InternalEvent.FAULT_REACTION_DONE)

    def _emit_emcy(self, code: int) -> None:
        self._emcy_log.append((self._plant.time_s, code))
        payload = code.to_bytes(2, "little") + bytes([self._error_register & 0xFF]) + bytes(5)
        self._send(cob_id(EMCY_COB_BASE, self._config.node_id), payload)

    def _on_fault_cleared(self, fault: SimFault) -> None:
        code = fault.emcy_code
        if code is not None:
            self._present.discard(code)
        elif fault is SimFault.SUPPLY_LOSS:
            self._present.discard(_UNDER_VOLTAGE)
            self._supply_lost = False
            if self._node is not None:
                self._boot(power_on=True)
