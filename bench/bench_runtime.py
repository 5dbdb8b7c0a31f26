"""Benchmark of the runtime: compute per cycle, and the rate achievable over the simulated bus.

1. ``runtime.cycle_compute_*`` — wall time of one control cycle's own work (sensor
   conversion, the mode, the supervisor, the H∞ torque loop, the output guard and the
   telemetry row), against a drive whose calls cost nothing; and of its parts. The anchor is
   the 200 Hz period, so ``ratio`` is how many such cycles fit in one period.
2. ``runtime.sim_bus_period_*hz`` — the mean period actually achieved by the real-time loop
   (``MonotonicClock``) driving the simulated EPOS over CAN (its own process, UDP-multicast
   bus) at 200 Hz, 500 Hz and 1 kHz, for a few seconds in zero-torque mode; the anchor is the
   nominal period, so ``ratio`` = nominal/achieved (1 = the rate is kept). The p99 lateness
   and the skipped deadlines are recorded beside it.
"""

from __future__ import annotations

import dataclasses
import gc
import sys
import time

import numpy as np
from run import record

from kneesea.hal import DriveFeedback, DriveState
from kneesea.model.params import paper_control_loop, paper_sea
from kneesea.runtime import (
    HostWatchdog,
    Runtime,
    RuntimeConfig,
    SimulatedClock,
    TelemetryWriter,
    WatchdogThread,
    Zeros,
    ZeroTorqueMode,
)
from kneesea.runtime.clock import MonotonicClock
from kneesea.runtime.sensors import SensorModel
from kneesea.safety import Command, CommandKind, SafetyFeedback, SafetyLimits, Supervisor

__all__ = ["run"]

PERIOD_200 = 0.005


class _FreeDrive:
    """A drive whose calls cost nothing: feedback of a slowly moving orthosis."""

    def __init__(self, clock: SimulatedClock) -> None:
        self.clock = clock
        self.k = 0

    def enable(self) -> None: ...
    def disable(self) -> None: ...
    def quick_stop(self) -> None: ...
    def fault_reset(self) -> None: ...
    def close(self) -> None: ...

    def send_velocity(self, motor_velocity_rad_s: float) -> None:
        self.v = motor_velocity_rad_s

    def read_feedback(self) -> DriveFeedback:
        self.k += 1
        return DriveFeedback(
            timestamp_s=self.clock.now_ns() * 1e-9,
            motor_position_counts=(self.k // 3) * 2,
            output_position_counts=self.k // 200,
            motor_velocity_rad_s=1.0,
            current_a=0.2,
            state=DriveState.ENABLED,
        )


def _hinf_loop(rate_hz: float):
    from kneesea.app.run_backend import make_torque_loop
    from kneesea.units import VelocityUnitReading

    loop, _ = make_torque_loop(spring=3, rate_hz=rate_hz, variant=VelocityUnitReading.AS_DESIGNED)
    return loop


def _median_per_call(fn, n: int) -> float:
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        times.append((time.perf_counter() - t0) / n)
    return float(np.median(times))


def _median_of_calls(fn, n: int) -> float:
    """Median wall time of single calls (s): a call preempted by the shared machine is an
    outlier, not the cost of the call."""
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _compute_records() -> list[dict]:
    import tempfile
    from pathlib import Path

    loop = _hinf_loop(200.0)
    clk = SimulatedClock()
    drive = _FreeDrive(clk)
    cfg = RuntimeConfig(sensors=SensorModel.from_sea(paper_sea(3)))
    tmp = Path(tempfile.mkdtemp()) / "log"
    writer = TelemetryWriter(tmp, config=cfg.as_dict())
    writer.open()
    rt = Runtime(drive, clk, loop, cfg, telemetry=writer, zeros=Zeros(referenced=True))
    rt.run(2.0, mode=ZeroTorqueMode())  # warm up: 400 cycles
    n = 2000
    t0 = time.perf_counter()
    rt.run(n * PERIOD_200)
    cycle = (time.perf_counter() - t0) / n
    writer.close()

    state = loop.initial_state()
    t_loop = _median_per_call(lambda: loop.step(state, 1.0, 0.1, 0.0), 2000)
    # The supervisor as the runtime calls it: one Supervisor, in place, on fresh samples of a
    # slowly moving orthosis (every rule evaluated, none tripping).
    lim = SafetyLimits()
    feedbacks = [
        SafetyFeedback(
            time_s=1.0 + k * PERIOD_200,
            sample_time_s=1.0 + k * PERIOD_200,
            period_s=PERIOD_200,
            drive_state=DriveState.ENABLED,
            motor_angle_rad=0.01 * k,
            knee_angle_rad=0.3 + 1e-4 * k,
            deflection_rad=0.001,
            current_a=0.2,
            motor_velocity_rad_s=2.0,
            measured_torque_nm=0.1,
        )
        for k in range(5 * 2000 + 1)
    ]
    supervisor = Supervisor(lim)
    torque = Command(CommandKind.TORQUE, 1.0)
    it = iter(feedbacks)

    def sup() -> None:
        f = next(it)
        supervisor.check(f, torque)
        supervisor.check_output(2.0, f.time_s)

    t_sup = _median_of_calls(sup, 5 * 2000)
    w2 = TelemetryWriter(Path(tempfile.mkdtemp()) / "log", config={}, flush_interval_s=1e9)
    w2.open()
    row = {"t_s": 0.0, "cycle": 0, "mode": "zero-torque", "verdict": "ok", "knee_angle_rad": 0.1}
    t_log = _median_per_call(lambda: w2.append(row), 2000)
    w2.close()
    return [
        record("runtime.cycle_compute_s", cycle, "s", anchor_value=PERIOD_200),
        record("runtime.torque_loop_step_s", t_loop, "s", anchor_value=PERIOD_200),
        record("runtime.supervisor_check_s", t_sup, "s", anchor_value=PERIOD_200),
        record("runtime.telemetry_append_s", t_log, "s", anchor_value=PERIOD_200),
    ]


def _bus_records(duration_s: float = 4.0) -> list[dict]:
    from kneesea.app.sim_process import open_sim_process_session
    from kneesea.sim.baseline import pi_torque_loop

    out: list[dict] = []
    sea = paper_sea(3)
    for rate in (200.0, 500.0, 1000.0):
        lp = dataclasses.replace(paper_control_loop(), rate_hz=rate)
        loop = pi_torque_loop(sea, lp)
        gc.collect()
        session = open_sim_process_session(spring=3, loop=lp)
        try:
            cfg = RuntimeConfig(rate_hz=rate, sensors=SensorModel.from_sea(sea))
            clock = MonotonicClock()
            wd = HostWatchdog(
                cfg.period_ns, cfg.limits.stall_missed_cycles, on_trip=session.drive.quick_stop
            )
            thread = WatchdogThread(wd, clock)
            rt = Runtime(session.drive, clock, loop, cfg, watchdog=wd, zeros=Zeros(referenced=True))
            session.walk.begin(session.plant_time_s, 0.0)
            thread.start()
            gc.freeze()
            switch = sys.getswitchinterval()
            sys.setswitchinterval(5e-4)
            try:
                res = rt.run(duration_s, mode=ZeroTorqueMode())
            finally:
                sys.setswitchinterval(switch)
                gc.unfreeze()
                thread.stop()
            rt.stop()
        finally:
            session.close()
        t = res.timing
        achieved = duration_s / max(res.cycles, 1)
        tag = f"{int(rate)}hz"
        out += [
            record(f"runtime.sim_bus_period_{tag}", achieved, "s", anchor_value=1.0 / rate),
            record(f"runtime.sim_bus_lateness_p99_{tag}", t.lateness_s.p99, "s"),
            record(
                f"runtime.sim_bus_skipped_fraction_{tag}",
                t.skipped / max(t.cycles + t.skipped, 1),
                "-",
            ),
            record(
                f"runtime.sim_bus_compute_p50_{tag}", t.compute_s.p50, "s", anchor_value=1.0 / rate
            ),
        ]
    return out


def run() -> list[dict]:
    """The records of this module."""
    return _compute_records() + _bus_records()


if __name__ == "__main__":
    for r in run():
        print(r)
