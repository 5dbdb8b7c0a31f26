""":class:`PlantDrive`: a :class:`kneesea.hal.Drive` directly over the simulated orthosis.

The runtime (:class:`kneesea.runtime.Runtime`) commands it exactly as it commands the EPOS
over CAN, but there is no bus, no node and no thread: the drive integrates the plant
(:class:`~kneesea.sim.plant.OrthosisPlant`) up to the injected clock's time whenever it is
called, in whole fine steps, so on a simulated clock the plant moves in lock-step with the
loop and a run is deterministic and as fast as the computer allows.

What the drive does to a command and to a measurement (the same as the compiled kernel,
:func:`kneesea.sim.simulate`, so the two engines can be compared sample by sample):

* **delay**: a set-point sent at time t acts from t + ``delay_samples`` × period
  (:class:`~kneesea.model.params.ControlLoopParams`), held until the next one acts;
* **velocity-unit reading**: the velocity loop's target is the command × the reading's
  :attr:`~kneesea.units.VelocityUnitReading.loop_gain` (``AS_BUILT``: the rad/s number read as
  rpm). The set-point is not rounded to whole rpm (the kernel does not round it either;
  the simulated EPOS node of :mod:`kneesea.sim.epos_node` does);
* **quantisation**: positions are the plant's floor counters (whole quadcounts, with the
  count phases of the plant's seed); the measured motor velocity is rounded to whole rpm,
  as the EPOS reports 0x606C.

Quick stop ramps the target down at ``quick_stop_deceleration_rad_s2`` (the EPOS default
10 000 rpm/s), then switches the power stage off (state DISABLED). The drive reports no
faults of its own: the plant's current and voltage limits act physically, as on the rig.

Examples
--------
>>> from kneesea.model.params import paper_control_loop, paper_sea
>>> from kneesea.sim.loads import FixedOutput
>>> class Clock:
...     ns = 0
...     def now_ns(self):
...         return self.ns
>>> clock = Clock()
>>> drive = PlantDrive.build(paper_sea(3), FixedOutput(), paper_control_loop(), clock)
>>> drive.enable()
>>> drive.send_velocity(30.0)          # rad/s at the motor; acts one period (5 ms) later
>>> clock.ns = 5_000_000
>>> drive.read_feedback().motor_position_counts   # not moved yet: the delay
0
>>> clock.ns = 105_000_000
>>> fb = drive.read_feedback()
>>> 1900 < fb.motor_position_counts < 2000        # ≈ 0.1 s × 30 rad/s × 4096/2π
True
"""

from __future__ import annotations

import heapq
import math
from typing import Protocol

from kneesea.hal import DriveCommandError, DriveFeedback, DriveState
from kneesea.model.params import ControlLoopParams, SEAParams
from kneesea.sim.loads import Load
from kneesea.sim.options import SimOptions
from kneesea.sim.plant import OrthosisPlant, PlantReadout
from kneesea.units import rad_s_to_rpm, rpm_to_rad_s

__all__ = ["NanosecondClock", "PlantDrive"]

DEFAULT_QUICK_STOP_DECELERATION_RAD_S2 = rpm_to_rad_s(10_000.0)
"""The EPOS 24/5's default quick-stop deceleration 0x6085 (10 000 rpm/s), in rad/s²."""


class NanosecondClock(Protocol):
    """What the drive needs of a clock: the time in integer nanoseconds.

    :class:`kneesea.runtime.clock.SimulatedClock` (and any ``Clock`` of the runtime) is one.
    """

    def now_ns(self) -> int:
        """Current time (ns, arbitrary origin, never decreasing)."""
        ...


class PlantDrive:
    """A :class:`~kneesea.hal.Drive` over an :class:`OrthosisPlant` (see the module docstring).

    Parameters
    ----------
    plant
        The simulated orthosis, at rest at its time 0; its fine step must divide the loop
        period (build it with ``period_s = loop.sample_time_s``, as :meth:`build` does).
    clock
        The clock the runtime runs on; the plant's time 0 is the clock's time at construction.
    loop
        The loop's period, delay (samples) and velocity-unit reading.
    quick_stop_deceleration_rad_s2
        Deceleration of the quick-stop ramp (rad/s² at the motor).
    """

    def __init__(
        self,
        plant: OrthosisPlant,
        clock: NanosecondClock,
        loop: ControlLoopParams,
        *,
        quick_stop_deceleration_rad_s2: float = DEFAULT_QUICK_STOP_DECELERATION_RAD_S2,
    ) -> None:
        if plant.time_s != 0.0:
            raise ValueError(f"PlantDrive: the plant must start at time 0, not {plant.time_s} s")
        if not (
            math.isfinite(quick_stop_deceleration_rad_s2) and quick_stop_deceleration_rad_s2 > 0
        ):
            raise ValueError(
                "PlantDrive.quick_stop_deceleration_rad_s2 = "
                f"{quick_stop_deceleration_rad_s2!r} must be > 0"
            )
        h = plant.step_s
        period = loop.sample_time_s
        per_period = round(period / h)
        if per_period < 1 or abs(per_period * h - period) > 1e-9 * period:
            raise ValueError(
                f"PlantDrive: the plant's fine step {h:g} s must divide the loop period "
                f"{period:g} s (build the plant with period_s={period:g})"
            )
        self._plant = plant
        self._clock = clock
        self._loop = loop
        self._t0_ns = int(clock.now_ns())
        self._h = h
        self._h_ns = h * 1e9
        self._delay_steps = loop.delay_samples * per_period
        self._gain = loop.velocity_unit.loop_gain
        self._decel = float(quick_stop_deceleration_rad_s2)
        self._steps = 0
        self._pending: list[tuple[int, int, float]] = []
        self._seq = 0
        self._command = 0.0
        self._state = DriveState.DISABLED
        self._ramp = 0.0
        self._readout = plant.readout()

    @classmethod
    def build(
        cls,
        sea: SEAParams,
        load: Load,
        loop: ControlLoopParams,
        clock: NanosecondClock,
        *,
        options: SimOptions | None = None,
        seed: int | None = None,
    ) -> PlantDrive:
        """A drive over a new plant with the fine step that :func:`kneesea.sim.simulate` uses."""
        plant = OrthosisPlant(sea, load, options=options, seed=seed, period_s=loop.sample_time_s)
        return cls(plant, clock, loop)

    # ---- what the simulation shows beyond the Drive protocol -----------------------------
    @property
    def plant(self) -> OrthosisPlant:
        """The simulated orthosis (true state, for recording; do not advance it directly)."""
        return self._plant

    @property
    def readout(self) -> PlantReadout:
        """The plant's true state at the last :meth:`read_feedback`."""
        return self._readout

    @property
    def setpoint_rad_s(self) -> float:
        """The velocity loop's target at the clock's time (rad/s at the motor, physical)."""
        self.sync()
        return self._target()

    @property
    def state(self) -> DriveState:
        """The power state."""
        return self._state

    # ---- simulated time ------------------------------------------------------------------
    def _target(self) -> float:
        if self._state is DriveState.ENABLED:
            return self._command * self._gain
        if self._state is DriveState.QUICK_STOP:
            return self._ramp
        return 0.0

    def sync(self) -> None:
        """Integrate the plant up to the clock's time (whole fine steps; the drive's calls
        do this themselves)."""
        elapsed_ns = self._clock.now_ns() - self._t0_ns
        target = math.floor(elapsed_ns / self._h_ns + 1e-6)
        if target <= self._steps and not self._pending:
            return
        plant = self._plant
        while self._steps < target:
            pending = self._pending
            while pending and pending[0][0] <= self._steps:
                self._command = heapq.heappop(pending)[2]
            end = target
            if pending and pending[0][0] < end:
                end = pending[0][0]
            if self._state is DriveState.QUICK_STOP:
                end = self._steps + 1
                v = self._ramp
                step = self._decel * self._h
                self._ramp = 0.0 if abs(v) <= step else v - math.copysign(step, v)
            plant.set_velocity_setpoint(self._target())
            plant.advance_steps(end - self._steps)
            self._steps = end
            if self._state is DriveState.QUICK_STOP and self._ramp == 0.0:
                self._power(DriveState.DISABLED)
        while self._pending and self._pending[0][0] <= self._steps:
            self._command = heapq.heappop(self._pending)[2]

    def _power(self, state: DriveState) -> None:
        self._state = state
        self._plant.set_power_enabled(state in (DriveState.ENABLED, DriveState.QUICK_STOP))
        self._plant.set_velocity_setpoint(self._target())

    # ---- the Drive protocol --------------------------------------------------------------
    def enable(self) -> None:
        """Power stage on, velocity mode, zero set-point (pending set-points dropped).

        Raises
        ------
        DriveCommandError
            While a fault is latched (never, as this drive has none of its own).
        """
        self.sync()
        if self._state is DriveState.FAULT:
            raise DriveCommandError("PlantDrive.enable: a fault is latched; reset it first")
        self._pending.clear()
        self._command = 0.0
        self._power(DriveState.ENABLED)

    def disable(self) -> None:
        """Power stage off: the motor coasts."""
        self.sync()
        self._pending.clear()
        self._command = 0.0
        self._power(DriveState.DISABLED)

    def quick_stop(self) -> None:
        """Ramp the target from the present one to zero, then power off."""
        self.sync()
        if self._state is not DriveState.ENABLED:
            self._power(DriveState.DISABLED)
            return
        self._ramp = self._target()
        self._pending.clear()
        self._command = 0.0
        self._power(DriveState.QUICK_STOP)
        if self._ramp == 0.0:
            self._power(DriveState.DISABLED)

    def fault_reset(self) -> None:
        """Clear a latched fault; the drive ends disabled (a no-op when none is latched)."""
        self.sync()
        if self._state is DriveState.FAULT:
            self._power(DriveState.DISABLED)

    def send_velocity(self, motor_velocity_rad_s: float) -> None:
        """Queue a set-point (rad/s at the motor) to act after the delay.

        Ignored unless the drive is enabled (as a CiA 402 drive ignores 0x206B then).

        Raises
        ------
        ValueError
            If the command is NaN or infinite: it must never reach a drive.
        """
        v = float(motor_velocity_rad_s)
        if not math.isfinite(v):
            raise ValueError(f"motor velocity command = {motor_velocity_rad_s!r} must be finite")
        self.sync()
        if self._state is not DriveState.ENABLED:
            return
        if self._delay_steps == 0:
            self._command = v
            self._plant.set_velocity_setpoint(self._target())
            return
        heapq.heappush(self._pending, (self._steps + self._delay_steps, self._seq, v))
        self._seq += 1

    def read_feedback(self) -> DriveFeedback:
        """The plant's encoders, velocity (whole rpm) and current now."""
        self.sync()
        r = self._plant.readout()
        self._readout = r
        return DriveFeedback(
            timestamp_s=(self._clock.now_ns() - self._t0_ns) * 1e-9,
            motor_position_counts=r.motor_position_counts,
            output_position_counts=r.output_position_counts,
            motor_velocity_rad_s=rpm_to_rad_s(round(rad_s_to_rpm(r.motor_velocity_rad_s))),
            current_a=r.current_a,
            state=self._state,
        )

    def close(self) -> None:
        """Leave the drive disabled."""
        self.disable()
