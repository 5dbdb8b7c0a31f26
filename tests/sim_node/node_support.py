"""Helpers for driving EposDrive against SimulatedEpos in tests: a manual clock and rigs."""

from __future__ import annotations

import dataclasses
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

from kneesea.hal import DriveFeedback
from kneesea.hardware import CanBusConfig, EposConfig, EposDrive, HeartbeatMode
from kneesea.sim.epos_loopback_plant import LoopbackPlant
from kneesea.sim.epos_node import EposPlant, SimulatedEpos, SimulatedEposConfig, TimingMode
from kneesea.sim.virtual_can import INTERFACE, wait_until_settled

PERIOD_S = 0.005


def unique_channel() -> str:
    """A virtual-bus channel no other test uses."""
    return f"kneesea-test-{uuid.uuid4().hex}"


class ManualClock:
    """A clock that moves only when told (s); before it moves, ``barrier()`` (if given) waits
    for what the bus threads do at the current time (as SimulatedClock.add_barrier)."""

    def __init__(self, t_s: float = 100.0, barrier: Callable[[], object] | None = None) -> None:
        self.t_s = t_s
        self.barrier = barrier

    def __call__(self) -> float:
        return self.t_s

    def advance(self, dt_s: float) -> None:
        if self.barrier is not None and dt_s > 0:
            self.barrier()
        self.t_s += dt_s


@dataclass
class LockStepRig:
    """Plant, lock-step node and driver on one virtual bus, with the driver's manual clock."""

    plant: EposPlant
    node: SimulatedEpos
    drive: EposDrive
    clock: ManualClock
    period_s: float
    channel: str

    def cycle(self, velocity_rad_s: float | None = None) -> DriveFeedback:
        """One control cycle: advance the clock, read feedback (SYNC), send a set-point."""
        self.clock.advance(self.period_s)
        feedback = self.drive.read_feedback()
        if velocity_rad_s is not None:
            self.drive.send_velocity(velocity_rad_s)
        return feedback

    def run(self, n: int, velocity_rad_s: float | None = None) -> list[DriveFeedback]:
        """``n`` cycles with a constant set-point."""
        return [self.cycle(velocity_rad_s) for _ in range(n)]


def lock_step_drive_config(**overrides: object) -> EposConfig:
    """Driver settings for lock-step tests: cycle heartbeat, long (event-driven) waits."""
    base = EposConfig(
        loop_rate_hz=1.0 / PERIOD_S,
        heartbeat_mode=HeartbeatMode.CYCLE,
        feedback_timeout_s=10.0,
        output_position_wait_s=10.0,
        sdo_timeout_s=5.0,
    )
    return dataclasses.replace(base, **overrides)  # type: ignore[arg-type]


@contextmanager
def lock_step_rig(
    plant: EposPlant | None = None,
    *,
    node_config: SimulatedEposConfig | None = None,
    drive_config: EposConfig | None = None,
    connect: bool = True,
    seed: int = 0,
) -> Iterator[LockStepRig]:
    """A connected lock-step rig; everything is closed on exit."""
    plant = plant if plant is not None else LoopbackPlant()
    channel = unique_channel()
    cfg = dataclasses.replace(
        node_config or SimulatedEposConfig(), timing=TimingMode.LOCK_STEP, sync_period_s=PERIOD_S
    )

    # Both ends on kneesea's virtual bus, whose frames in flight the clock waits for, and the
    # driver's reads too (a lock-step session's SettledBus, in short).
    def settle() -> bool:
        return wait_until_settled(channel, 5.0)

    clock = ManualClock(barrier=settle)
    node = SimulatedEpos(plant, cfg, channel=channel, seed=seed)
    drive = EposDrive(
        CanBusConfig(interface=INTERFACE, channel=channel),
        drive_config or lock_step_drive_config(),
        clock=clock,
        settle=settle,
    )
    node.start()
    try:
        if connect:
            drive.connect()
        yield LockStepRig(plant, node, drive, clock, PERIOD_S, channel)
    finally:
        drive.close()
        node.stop()
