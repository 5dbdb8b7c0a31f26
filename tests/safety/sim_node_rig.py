"""The real stack for end-to-end fault tests: OrthosisPlant + HumanLeg walking, the simulated
EPOS 24/5 (lock-step, python-can virtual bus), the unchanged EposDrive, and the Runtime on a
simulated clock with the host watchdog polled by the clock's timers.

Lock-step: every SYNC advances the plant by one loop period, so the runs are deterministic
whatever the machine's load; the wall time of a cycle is the CAN round trip between threads.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

from fake_rig import ListSink

from kneesea.app.run_backend import SimSession, open_sim_session
from kneesea.control.torque_loop import TorqueLoop
from kneesea.model.params import paper_control_loop, paper_sea
from kneesea.runtime import HostWatchdog, Runtime, RuntimeConfig, SimulatedClock, Zeros
from kneesea.runtime.sensors import SensorModel

PERIOD = 0.005
WALK_RAMP = 1.0


@functools.cache
def hinf_loop() -> TorqueLoop:
    """The sampled H∞ design for spring 3 at 200 Hz (synthesised once per session)."""
    from kneesea.app.run_backend import make_torque_loop
    from kneesea.units import VelocityUnitReading

    loop, _ = make_torque_loop(spring=3, rate_hz=200.0, variant=VelocityUnitReading.AS_DESIGNED)
    return loop


@dataclass
class SimRig:
    clock: SimulatedClock
    session: SimSession
    watchdog: HostWatchdog
    runtime: Runtime
    sink: ListSink

    def frame(self) -> Any:
        return self.sink.frame()

    def close(self) -> None:
        self.runtime.stop()
        self.session.close()


def sim_rig(
    *,
    calibrated: bool = True,
    walk: bool = True,
    config: RuntimeConfig | None = None,
    wait_s: float = 0.25,
    cycle_s: float = 2.2,
) -> SimRig:
    """A lock-step rig. ``calibrated``: the zeros of the plant's start (wheel and output at 0,
    the spring relaxed: the backlash centre) instead of running the calibration; ``walk``:
    the person starts walking at once (a 1 s ramp, then the gait of ``cycle_s``, 2.2 s the
    paper's treadmill); ``wait_s``: how long
    (wall time) the driver waits for the node's answers — what each lost frame costs."""
    clk = SimulatedClock()
    sea = paper_sea(3)
    session = open_sim_session(
        sea=sea,
        loop=paper_control_loop(),
        clock_s=lambda: clk.now_ns() * 1e-9,
        lock_step=True,
        lock_step_wait_s=wait_s,
        cycle_s=cycle_s,
    )
    clk.add_barrier(session.settle)
    cfg = config or RuntimeConfig(sensors=SensorModel.from_sea(sea))
    wd = HostWatchdog.for_limits(cfg.period_ns, cfg.limits, on_trip=session.drive.quick_stop)
    clk.call_every(cfg.period_ns // 2, wd.poll)
    sink = ListSink()
    zeros = Zeros(motor_counts=0, output_counts=0, referenced=True) if calibrated else None
    rt = Runtime(session.drive, clk, hinf_loop(), cfg, telemetry=sink, watchdog=wd, zeros=zeros)
    if walk:
        session.walk.begin(0.0, 0.0)
    return SimRig(clk, session, wd, rt, sink)
