"""The simulated orthosis of ``kneesea run`` on a virtual CAN bus, and the driver's settings.

* :func:`open_sim_session` — an :class:`~kneesea.sim.plant.OrthosisPlant` with a
  :class:`~kneesea.sim.loads.HumanLeg` walking (:class:`~kneesea.sim.walk.Walk`), driven
  by the simulated EPOS (:class:`~kneesea.sim.epos_node.SimulatedEpos`) on python-can's
  virtual bus (with cheaper copies: :mod:`kneesea.sim.virtual_can`), and the unchanged
  :class:`~kneesea.hardware.EposDrive` talking to it. Real time, or lock-step (each SYNC
  advances the plant one loop period) for deterministic tests; lock-step, the runtime's
  :class:`~kneesea.runtime.SimulatedClock` waits for :meth:`SimSession.settle` before time
  moves on. The real-time command line puts the node in its own process instead
  (:mod:`kneesea.rig.process`).
* :func:`build_sim_orthosis` — the plant, the walking person and the node's settings, the
  one recipe of both (this process's session and the node's own process).
* :func:`drive_config` — the driver's settings for the runtime (also those of a real EPOS).
"""

from __future__ import annotations

import dataclasses
import logging
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from kneesea.hardware.config import CycleMode
from kneesea.model.params import ControlLoopParams, LegParams, SEAParams
from kneesea.sim.walk import Walk

if TYPE_CHECKING:
    from kneesea.sim.epos_config import SimulatedEposConfig
    from kneesea.sim.plant import OrthosisPlant

__all__ = [
    "SETTLE_LIMIT_S",
    "SettledBus",
    "SimOrthosis",
    "SimSession",
    "build_sim_orthosis",
    "drive_config",
    "open_sim_session",
    "wearer_leg",
]


logger = logging.getLogger(__name__)

SETTLE_LIMIT_S = 2.0
"""Wall time :meth:`SimSession.settle` waits for the bus at most. Settling takes a thread
hand-over or two (well under a millisecond); this bound is only reached if a thread is starved
for that long (the session is then no longer deterministic: said in the log) or a receiver
stopped reading."""


def wearer_leg() -> LegParams:
    """The simulated wearer's leg: 70 kg, 1.75 m (anthropometric tables)."""
    return LegParams.from_anthropometry(70.0, 1.75)


@dataclass(frozen=True)
class SimOrthosis:
    """What the simulated EPOS drives: the plant, the person walking in it, the node's settings."""

    plant: OrthosisPlant
    walk: Walk
    node_config: SimulatedEposConfig


def build_sim_orthosis(
    *,
    sea: SEAParams,
    rate_hz: float,
    lock_step: bool = False,
    human_stiffness_nm_per_rad: float = 10.0,
    human_damping_nm_s_per_rad: float = 1.0,
    cycle_s: float = 2.2,
) -> SimOrthosis:
    """The plant (``sea`` with the wearer's leg, walking the gait of ``cycle_s``) and the
    settings of a node answering SYNCs at ``rate_hz`` (Hz), lock-step or real time.

    ``human_stiffness_nm_per_rad``, ``human_damping_nm_s_per_rad``: the person's joint
    impedance about their intended trajectory (a relaxed subject; the inverse-dynamics torque
    carries the leg).
    """
    from kneesea.sim.epos_node import SimulatedEposConfig, TimingMode
    from kneesea.sim.loads import HumanLeg, HumanParams
    from kneesea.sim.plant import OrthosisPlant

    leg = wearer_leg()
    walk = Walk(leg, cycle_s)
    load = HumanLeg(
        leg=leg,
        human=HumanParams(
            stiffness_nm_per_rad=human_stiffness_nm_per_rad,
            damping_nm_s_per_rad=human_damping_nm_s_per_rad,
        ),
        trajectory=walk.angle,
        active_torque=walk.torque,
    )
    plant = OrthosisPlant(sea, load)
    walk.on_change(plant.invalidate_load)  # the plant samples the load's signals ahead
    period = 1.0 / rate_hz
    node_config = SimulatedEposConfig(
        timing=TimingMode.LOCK_STEP if lock_step else TimingMode.REAL_TIME,
        sync_period_s=period,
        # Each SYNC brings the plant up to date; the tick only serves heartbeats and
        # time-outs between SYNCs, so one per loop period is enough (fewer wake-ups).
        tick_s=period,
        motor_encoder_pulses_per_rev=sea.motor_encoder.counts_per_rev // 4,
    )
    return SimOrthosis(plant, walk, node_config)


@dataclass
class SettledBus:
    """A lock-step session's virtual bus, waited for until nothing is in flight on it."""

    channel: str
    unsettled: int = 0
    """Times :meth:`settle` gave up after :data:`SETTLE_LIMIT_S`."""

    def settle(self) -> bool:
        """Wait (wall, at most :data:`SETTLE_LIMIT_S`) until every frame sent on the channel
        has been handled, answers included (:func:`kneesea.sim.virtual_can.wait_until_settled`);
        True if so. The lock-step node sends nothing more until the host's next frame, so the
        clock may move on and the driver's read need not wait any longer
        (``EposDrive(settle=...)``)."""
        from kneesea.sim.virtual_can import wait_until_settled

        if wait_until_settled(self.channel, SETTLE_LIMIT_S):
            return True
        self.unsettled += 1
        logger.warning(
            "lock-step bus %r not settled after %g s (wall): frames may be dated late",
            self.channel,
            SETTLE_LIMIT_S,
        )
        return False


@dataclass
class SimSession:
    """The simulated orthosis on a virtual CAN bus (close it when done)."""

    plant: Any
    node: Any
    drive: Any
    walk: Walk
    channel: str
    lock_step: bool
    network: Any = None
    """A bus the session opened itself (the multi-process session), closed last."""
    bus: SettledBus | None = None
    """The virtual bus waited for by :meth:`settle` (one on the session's channel if None)."""

    def __post_init__(self) -> None:
        if self.bus is None:
            self.bus = SettledBus(self.channel)

    @property
    def plant_time_s(self) -> float:
        """The node's (plant's) time (s)."""
        return float(self.node.time_s)

    @property
    def unsettled(self) -> int:
        """Times :meth:`settle` (here or in the driver) gave up after :data:`SETTLE_LIMIT_S`."""
        assert self.bus is not None
        return self.bus.unsettled

    def settle(self) -> bool:
        """Return once every frame sent on the session's bus has been handled, the answers
        to it included (:meth:`SettledBus.settle`); True if so.

        The barrier of a lock-step session's simulated clock
        (:meth:`~kneesea.runtime.SimulatedClock.add_barrier`): the node answers a frame at
        the simulated time it was sent at, and the driver dates what it receives (a TPDO
        pair, a heartbeat, an EMCY, an SDO answer) by that time, whatever the threads'
        scheduling. On hardware and in real time there is no such barrier: the driver dates
        a frame by the host clock when it arrives.
        """
        assert self.bus is not None
        return self.bus.settle()

    def close(self) -> None:
        """Disconnect the driver (and its bus), stop the node."""
        try:
            self.drive.close()
            if self.network is not None:
                self.network.disconnect()
        finally:
            self.node.stop()


def open_sim_session(
    *,
    sea: SEAParams,
    loop: ControlLoopParams,
    clock_s: Callable[[], float] = time.monotonic,
    lock_step: bool = False,
    human_stiffness_nm_per_rad: float = 10.0,
    human_damping_nm_s_per_rad: float = 1.0,
    cycle_s: float = 2.2,
    channel: str | None = None,
    seed: int | None = 0,
    lock_step_wait_s: float = 0.5,
    cycle_mode: CycleMode = CycleMode.WAIT_FOR_FEEDBACK,
) -> SimSession:
    """Plant + human leg + simulated EPOS + driver, connected (drive disabled).

    Parameters
    ----------
    sea
        The actuator (spring preset).
    loop
        Loop rate and the drive's velocity-unit reading (the "as built" variant).
    clock_s
        The driver's clock (s): ``time.monotonic`` in real time; the runtime's simulated clock
        in lock-step, which must then wait for the session's :meth:`SimSession.settle` before
        it moves on (``clock.add_barrier(session.settle)``).
    lock_step
        Lock-step node (deterministic tests) instead of real time.
    human_stiffness_nm_per_rad, human_damping_nm_s_per_rad
        The person's joint impedance about their intended trajectory (a relaxed subject;
        the inverse-dynamics torque carries the leg).
    cycle_s
        Gait cycle (s).
    channel
        Virtual-bus channel (a fresh one by default).
    seed
        Seed of the node's fault injector.
    lock_step_wait_s
        Lock-step: the driver's time-outs (wall) for the answers to a SYNC and for SDO.
        A read of the feedback does not wait for them: it ends once the bus has settled
        (``EposDrive(settle=...)``, :meth:`SettledBus.settle`), so a frame the node drops or
        delays costs nothing; they bound a read only if the bus did not settle.
    cycle_mode
        Where the driver sends the SYNC (:class:`~kneesea.hardware.config.CycleMode`).
    """
    from kneesea.hardware import CanBusConfig, EposDrive, HeartbeatMode
    from kneesea.sim.epos_node import SimulatedEpos
    from kneesea.sim.virtual_can import INTERFACE as VIRTUAL_CAN

    orthosis = build_sim_orthosis(
        sea=sea,
        rate_hz=loop.rate_hz,
        lock_step=lock_step,
        human_stiffness_nm_per_rad=human_stiffness_nm_per_rad,
        human_damping_nm_s_per_rad=human_damping_nm_s_per_rad,
        cycle_s=cycle_s,
    )
    plant, walk = orthosis.plant, orthosis.walk
    channel = channel or f"kneesea-{uuid.uuid4().hex[:12]}"
    node = SimulatedEpos(plant, orthosis.node_config, channel=channel, seed=seed)
    drive_cfg = drive_config(loop, cycle_mode=cycle_mode)
    if lock_step:
        drive_cfg = dataclasses.replace(
            drive_cfg,
            heartbeat_mode=HeartbeatMode.CYCLE,
            feedback_timeout_s=lock_step_wait_s,
            output_position_wait_s=lock_step_wait_s,
            sdo_timeout_s=max(lock_step_wait_s, 0.2),
        )
    bus = CanBusConfig(interface=VIRTUAL_CAN, channel=channel)  # python-can's, cheaper copies
    settled = SettledBus(channel)
    drive = EposDrive(bus, drive_cfg, clock=clock_s, settle=settled.settle if lock_step else None)
    node.start()
    try:
        drive.connect()
    except BaseException:
        node.stop()
        raise
    return SimSession(plant, node, drive, walk, channel, lock_step, bus=settled)


def drive_config(
    loop: ControlLoopParams,
    feedback_wait_periods: float | None = None,
    cycle_mode: CycleMode = CycleMode.WAIT_FOR_FEEDBACK,
) -> Any:
    """The driver's settings for the runtime.

    A lost answer to the output-encoder SDO is abandoned after two loop periods (the driver's
    default is 50 ms): the supervisor tolerates 15 ms of stale samples (three cycles at
    200 Hz), so a single lost frame must not keep the knee angle stale for 50 ms. ``feedback_wait_periods``: how
    long to wait for the SYNC's answers, in periods (driver default: half a period);
    ``cycle_mode``: where the SYNC is sent (the sample-to-actuation delay is one period in
    both modes, as ``loop.delay_samples = 1`` says).
    """
    from kneesea.hardware import EposConfig

    period = 1.0 / loop.rate_hz
    return EposConfig(
        loop_rate_hz=loop.rate_hz,
        velocity_unit=loop.velocity_unit,
        output_sdo_timeout_s=2.0 * period,
        cycle_mode=cycle_mode,
        feedback_timeout_s=None
        if feedback_wait_periods is None
        else feedback_wait_periods * period,
    )
