"""A test double of the orthosis: ``FakeDrive`` implements ``kneesea.hal.Drive`` on a small
deterministic plant, integrated lazily up to the injected clock's time.

Plant (SI, output side): an ideal velocity-controlled motor (first-order lag 2 ms), the worm
gear N with a dead zone ±b, a linear spring k_s, and a leg (inertia, damping, gravity about
the hanging pose) that is either free or driven by a person who follows a prescribed knee
trajectory through an impedance (K_h, B_h). The drive stops itself when the host's messages
stop for the heartbeat-consumer time-out (3 × 50 ms). Faults are injected by the SimFault
names of the simulated EPOS node (``kneesea.sim.epos_faults``), so the end-to-end tests
written against this double carry over to the simulated node unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from kneesea.control.filters import butterworth_lowpass
from kneesea.control.lti import DiscreteStateSpace
from kneesea.control.torque_estimation import LinearSpring
from kneesea.control.torque_loop import TorqueLoop
from kneesea.hal import DriveFault, DriveFeedback, DriveState, DriveUnavailableError
from kneesea.runtime.clock import SimulatedClock

__all__ = ["FakeDrive", "ListSink", "PlantParams", "Rig", "make_rig", "simple_torque_loop"]

EMCY = {
    "emcy-overcurrent": (0x2310, "over_current"),
    "emcy-overtemperature": (0x4210, "over_temperature"),
    "emcy-undervoltage": (0x3220, "under_voltage"),
    "supply-loss": (0x3220, "under_voltage"),
}


@dataclass
class PlantParams:
    gear_ratio: float = 150.0
    backlash_rad: float = 0.0044
    spring_nm_per_rad: float = 105.0
    leg_inertia_kg_m2: float = 0.43
    leg_damping_nm_s_per_rad: float = 0.5
    leg_gravity_nm: float = 10.9  # m g r: torque with the shank horizontal
    motor_lag_s: float = 0.002
    motor_inertia_kg_m2: float = 0.47 / 150.0**2
    torque_constant_nm_per_a: float = 0.03
    friction_current_a: float = 0.14
    motor_cpr: int = 4096
    output_cpr: int = 2000
    heartbeat_timeout_s: float = 0.15
    human: Callable[[float], tuple[float, float]] | None = None
    """θ_h(t), θ̇_h(t) the person intends; they add the leg's inverse dynamics as active torque."""
    human_stiffness_nm_per_rad: float = 60.0
    human_damping_nm_s_per_rad: float = 3.0
    human_engaged_s: float = 0.0
    """Before this time the person is relaxed (2 N m/rad), e.g. during the calibration."""
    initial_motor_rad: float = 0.3
    initial_output_rad: float = 0.0


def simple_torque_loop(rate_hz: float = 200.0, kp: float = 50.0) -> TorqueLoop:
    """A proportional torque controller (rad/s per N m) with the paper's 50 Hz filter."""
    dt = 1.0 / rate_hz
    ctrl = DiscreteStateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[kp]], dt)
    return TorqueLoop.from_error_controller(
        controller=ctrl,
        estimator=LinearSpring(stiffness_nm_per_rad=105.0),
        gear_ratio=150.0,
        max_motor_velocity_rad_s=8200 * 2 * math.pi / 60,
        torque_filter=butterworth_lowpass(min(50.0, 0.4 * rate_hz), rate_hz, 2),
    )


@dataclass
class _State:
    t: float
    motor: float
    motor_vel: float
    out: float
    out_vel: float
    current: float = 0.0


@dataclass
class FakeDrive:
    clock: SimulatedClock
    params: PlantParams = field(default_factory=PlantParams)
    substep_s: float = 0.0005

    def __post_init__(self) -> None:
        p = self.params
        self.state = DriveState.DISABLED
        self.cmd = 0.0
        self.faults: list[DriveFault] = []
        self.active: set[str] = set()
        self.x = _State(self._now(), p.initial_motor_rad, 0.0, p.initial_output_rad, 0.0)
        self.heartbeat_lost_at_s: float | None = None
        self.last_fb: DriveFeedback | None = None
        self.frozen_motor: int | None = None
        self.frozen_output: int | None = None
        self.disagreement_counts = 0
        self.spike_pending: str | None = None
        self.sent: list[tuple[float, float]] = []
        self.history: list[tuple[float, float, float]] = []  # (t, θ_l, θ̇_l) per substep
        self.calls: list[tuple[float, str]] = []
        self.drop_every = 0
        self._reads = 0
        self.bus_unplugged = False
        self.stopped_at_s: float | None = None

    # --------------------------------------------------------------------------- helpers
    def _now(self) -> float:
        return self.clock.now_ns() * 1e-9

    def inject(self, name: str) -> None:
        """Inject a SimFault by its command-line name."""
        self.advance()
        if name in EMCY:
            code, fname = EMCY[name]
            self.faults.append(DriveFault(code, fname, name))
            self._power_off(DriveState.FAULT)
        elif name == "frozen-motor-encoder":
            self.frozen_motor = self._counts()[0]
        elif name == "frozen-output-encoder":
            self.frozen_output = self._counts()[1]
        elif name in ("spike-motor-encoder", "spike-output-encoder"):
            self.spike_pending = name
        elif name == "encoder-disagreement":
            self.disagreement_counts = 400  # 1.26 rad at the output
        elif name == "drop-frames":
            self.drop_every = 5
        elif name == "silent-node":
            self.active.add(name)
            self._power_off(DriveState.DISABLED)
        elif name == "bus-unplug":
            self.bus_unplugged = True
            self.heartbeat_lost_at_s = self._now()
        elif name in ("overspeed", "hyperextension"):
            # The person jerks the knee: a fast flexion, or a push into hyper-extension.
            t0 = self._now()
            inner = self.params.human
            assert inner is not None, "needs a person"
            amp, dur = (0.8, 0.12) if name == "overspeed" else (-0.6, 0.5)

            def perturbed(t: float, inner=inner) -> tuple[float, float]:
                th, w = inner(t)
                x = min(max((t - t0) / dur, 0.0), 1.0)
                bump = amp * 0.5 * (1 - math.cos(math.pi * x))
                dbump = amp * 0.5 * math.pi * math.sin(math.pi * x) / dur if 0 < x < 1 else 0.0
                return th + bump, w + dbump

            self.params.human = perturbed
            self.params.human_stiffness_nm_per_rad = 400.0
        elif name == "host-kill":
            # The host process dies: its heartbeat (a thread of the CANopen stack) stops too.
            self.heartbeat_lost_at_s = self._now()
        else:
            raise ValueError(f"FakeDrive cannot inject {name!r}")
        self.active.add(name)

    def _power_off(self, state: DriveState, at_s: float | None = None) -> None:
        self.state = state
        self.cmd = 0.0
        if self.stopped_at_s is None:
            self.stopped_at_s = self._now() if at_s is None else at_s

    def _counts(self) -> tuple[int, int]:
        p = self.params
        mc = math.floor(self.x.motor * p.motor_cpr / (2 * math.pi))
        oc = math.floor(self.x.out * p.output_cpr / (2 * math.pi))
        return mc, oc

    def advance(self) -> None:
        """Integrate the plant to the clock's time."""
        p = self.params
        t_end = self._now()
        x = self.x
        while x.t < t_end - 1e-12:
            h = min(self.substep_s, t_end - x.t)
            if (
                self.state is DriveState.ENABLED
                and self.heartbeat_lost_at_s is not None
                and x.t - self.heartbeat_lost_at_s > p.heartbeat_timeout_s
            ):
                self.faults.append(DriveFault(0x8130, "heartbeat_lost", "host heartbeat lost"))
                self._power_off(DriveState.FAULT, x.t)
            target = self.cmd if self.state is DriveState.ENABLED else 0.0
            acc_m = (target - x.motor_vel) / p.motor_lag_s
            x.motor_vel += acc_m * h
            x.motor += x.motor_vel * h
            d = x.motor / p.gear_ratio - x.out
            b = p.backlash_rad
            dz = d - b if d > b else (d + b if d < -b else 0.0)
            tau = p.spring_nm_per_rad * dz
            tl = tau - p.leg_damping_nm_s_per_rad * x.out_vel - p.leg_gravity_nm * math.sin(x.out)
            if p.human is not None:
                th, wh = p.human(x.t)
                _, wh2 = p.human(x.t + 1e-4)
                k_h = p.human_stiffness_nm_per_rad if x.t >= p.human_engaged_s else 2.0
                tl += k_h * (th - x.out) + p.human_damping_nm_s_per_rad * (wh - x.out_vel)
                # Active torque: the leg's own inverse dynamics along θ_h.
                tl += (
                    p.leg_inertia_kg_m2 * (wh2 - wh) / 1e-4
                    + p.leg_damping_nm_s_per_rad * wh
                    + p.leg_gravity_nm * math.sin(th)
                )
            x.out_vel += tl / p.leg_inertia_kg_m2 * h
            x.out += x.out_vel * h
            self.history.append((x.t, x.out, x.out_vel))
            x.current = (
                (p.motor_inertia_kg_m2 * acc_m + tau / p.gear_ratio) / p.torque_constant_nm_per_a
                + math.copysign(p.friction_current_a, x.motor_vel)
                if abs(x.motor_vel) > 1e-3
                else tau / p.gear_ratio / p.torque_constant_nm_per_a
            )
            x.t += h

    # ---------------------------------------------------------------------- Drive protocol
    def _host(self, what: str) -> None:
        if self.bus_unplugged or "silent-node" in self.active:
            raise DriveUnavailableError(f"{what}: no answer from the drive")
        self.calls.append((self._now(), what))

    def enable(self) -> None:
        self.advance()
        self._host("enable")
        if self.state is DriveState.FAULT:
            raise DriveUnavailableError("enable: drive in fault; reset it first")
        self.state = DriveState.ENABLED
        self.cmd = 0.0
        self.stopped_at_s = None

    def disable(self) -> None:
        self.advance()
        self._host("disable")
        if self.state is not DriveState.FAULT:
            self._power_off(DriveState.DISABLED)

    def quick_stop(self) -> None:
        self.advance()
        self._host("quick_stop")
        if self.state is not DriveState.FAULT:
            self._power_off(DriveState.DISABLED)

    def fault_reset(self) -> None:
        self.advance()
        self._host("fault_reset")
        if "supply-loss" in self.active:
            return  # the cause is still there
        self.faults.clear()
        for name in [n for n in self.active if n.startswith("emcy-")]:
            self.active.discard(name)
        if self.state is DriveState.FAULT:
            self.state = DriveState.DISABLED

    def send_velocity(self, motor_velocity_rad_s: float) -> None:
        self.advance()
        self._host("send_velocity")
        if not math.isfinite(motor_velocity_rad_s):
            raise AssertionError("a non-finite set-point reached the drive")
        self.sent.append((self._now(), motor_velocity_rad_s))
        if self.state is DriveState.ENABLED:
            self.cmd = motor_velocity_rad_s

    def read_feedback(self) -> DriveFeedback:
        self.advance()
        self._host("read_feedback")
        self._reads += 1
        if self.drop_every and self._reads % self.drop_every == 0 and self.last_fb is not None:
            return self.last_fb
        mc, oc = self._counts()
        if self.frozen_motor is not None:
            mc = self.frozen_motor
        if self.frozen_output is not None:
            oc = self.frozen_output
        oc += self.disagreement_counts
        if self.spike_pending == "spike-motor-encoder":
            mc += 30000
            self.spike_pending = None
        elif self.spike_pending == "spike-output-encoder":
            oc += 300
            self.spike_pending = None
        fb = DriveFeedback(
            timestamp_s=self._now(),
            motor_position_counts=mc,
            output_position_counts=oc,
            # As the simulated node: a lost motor encoder also zeroes the measured velocity.
            motor_velocity_rad_s=0.0 if self.frozen_motor is not None else self.x.motor_vel,
            current_a=self.x.current,
            state=self.state,
            faults=tuple(self.faults),
        )
        self.last_fb = fb
        return fb

    def close(self) -> None:
        pass


class ListSink:
    """Telemetry sink that keeps the rows in memory."""

    def __init__(self) -> None:
        self.rows: list[dict] = []

    def append(self, row: dict) -> None:
        self.rows.append(dict(row))

    def frame(self):
        import pandas as pd

        return pd.DataFrame(self.rows)


@dataclass
class Rig:
    clock: SimulatedClock
    drive: FakeDrive
    watchdog: object
    runtime: object
    sink: ListSink
    walk_start_s: float


def make_rig(
    *,
    rate_hz: float = 200.0,
    walk: bool = True,
    walk_start_s: float = 3.5,
    cycle_s: float = 2.2,
    config=None,
    plant: PlantParams | None = None,
    zeros=None,
) -> Rig:
    """Fake drive + runtime on simulated time; the person starts walking at ``walk_start_s``."""
    from kneesea.control.trajectory import DelayedTrajectory, normal_gait
    from kneesea.runtime import HostWatchdog, Runtime, RuntimeConfig

    clk = SimulatedClock()
    p = plant or PlantParams()
    if walk and p.human is None:
        traj = DelayedTrajectory(normal_gait(cycle_s), walk_start_s, from_angle_rad=0.0, ramp_s=1.0)

        def human(t: float) -> tuple[float, float]:
            pt = traj.at(t)
            return pt.angle_rad, pt.velocity_rad_s

        p.human = human
        p.human_engaged_s = walk_start_s - 1.0
    drive = FakeDrive(clk, p)
    cfg = config or RuntimeConfig(rate_hz=rate_hz)
    period = cfg.period_ns
    wd = HostWatchdog.for_limits(period, cfg.limits, on_trip=drive.quick_stop)
    clk.call_every(period // 4, wd.poll)
    sink = ListSink()
    rt = Runtime(
        drive, clk, simple_torque_loop(cfg.rate_hz), cfg, telemetry=sink, watchdog=wd, zeros=zeros
    )
    return Rig(clk, drive, wd, rt, sink, walk_start_s)
