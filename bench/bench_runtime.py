"""Benchmark of the runtime: compute per cycle.

1. ``runtime.cycle_compute_s`` — median wall time of one control cycle's own work (sensor
   conversion, the mode, the supervisor, the H∞ torque loop, the output guard, the telemetry
   row and the loop's bookkeeping): the runtime on the simulated orthosis
   (:class:`~kneesea.sim.plant_drive.PlantDrive`, lock-step) in variable impedance along a
   gait — every part does real work, no safe stop is latched — is recorded, then played back
   five times, each to a fresh runtime, by a drive that costs nothing (the 5 × 2000
   iterations pooled; ``_mean_s``: the mean). What is counted:
   one whole iteration of :meth:`Runtime.run`'s loop (from one wake-up to the next, the
   simulated clock's sleep included), with the telemetry row handed to a real
   :class:`~kneesea.runtime.telemetry.TelemetryWriter`; what is not: the drive's own work
   (``runtime.cycle_drive_calls_s``, the plant's integration here, CAN frames on a real
   drive) and the writer thread's (it turns a part's rows into columns and Parquet off the
   loop's thread: ``runtime.telemetry_writer_per_row_s``, columns and Arrow conversion of one
   row, without the file write).
   ``runtime.cycle_part_<part>_s`` is the median of each part on the recording run (each call
   timed by a thin wrapper), ``runtime.cycle_compute_timed_parts_s`` that run's whole cycle
   without the drive's calls (wrappers included), ``…_without_supervisor_s`` the same less
   the supervisor's rules and guard. The anchor is the 200 Hz period, so ``ratio`` is how many
   such cycles fit in one period.

2. ``runtime.cycle_python_bytecodes`` and ``runtime.cycle_python_calls`` — the Python
   bytecodes executed and the Python functions called per cycle of the same replayed run
   (``sys.settrace``): the cycle's interpreted work, a count that machine load does not
   change (the times above are medians on a shared machine; compare counts across commits).

The rate achieved over the simulated bus is in ``bench/bench_rate.py``.
"""

from __future__ import annotations

import gc
import time

import numpy as np
from run import record

from kneesea.hal import DriveFeedback, DriveState
from kneesea.model.params import paper_control_loop, paper_sea
from kneesea.runtime import (
    Runtime,
    RuntimeConfig,
    SimulatedClock,
    TelemetryWriter,
    Zeros,
)
from kneesea.runtime.sensors import SensorModel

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


class _Timed:
    """Wraps a callable; keeps the wall time of each call of the current cycle."""

    def __init__(self, fn, sink: list[float]) -> None:
        self.fn = fn
        self.sink = sink

    def __call__(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.sink[-1] += time.perf_counter() - t0


class _TimedLoop:
    """The runtime's torque-loop runner with its ``step`` timed (everything else is its own)."""

    def __init__(self, runner, sink: list[float]) -> None:
        self._runner = runner
        self.step = _Timed(runner.step, sink)

    def __getattr__(self, name):
        return getattr(self._runner, name)


class _TimedSupervisor:
    """The run's supervisor with its ``check`` (the rules) and ``check_output`` (the output
    guard) timed; everything else, the state included, is the supervisor's own."""

    def __init__(self, sup, rules: list[float], guard: list[float]) -> None:
        object.__setattr__(self, "_sup", sup)
        object.__setattr__(self, "check", _Timed(sup.check, rules))
        object.__setattr__(self, "check_output", _Timed(sup.check_output, guard))

    def __getattr__(self, name):
        return getattr(self._sup, name)

    def __setattr__(self, name, value) -> None:
        setattr(self._sup, name, value)


PARTS = ("drive", "sensors", "mode", "supervisor", "guard", "torque_loop", "telemetry")


def _walking_runtime(telemetry):
    """The runtime on the simulated orthosis (PlantDrive, lock-step) in variable impedance
    along a person's gait: every part of a cycle does real work."""
    from kneesea.control.gait_phase import KneeAnglePhaseDetector
    from kneesea.control.trajectory import normal_gait
    from kneesea.control.variable_impedance import ImpedanceSchedule
    from kneesea.experiments.config import ExperimentConfig
    from kneesea.model.gait import gait_trajectory
    from kneesea.runtime.modes import VariableImpedanceMode
    from kneesea.sim.loads import HumanLeg
    from kneesea.sim.plant_drive import PlantDrive
    from kneesea.sim.signals import SampledSignal

    cfg_e = ExperimentConfig()
    rate = 200.0
    t = np.arange(int(60 * rate)) / rate
    gait = gait_trajectory(cycle_duration_s=2.2, body_mass_kg=cfg_e.people.body_mass_kg)
    load = HumanLeg(
        leg=cfg_e.people.leg,
        human=cfg_e.people.walking,
        trajectory=SampledSignal(np.asarray(gait.angle_rad(t)), rate),
    )
    clk = SimulatedClock()
    sea = paper_sea(3)
    drive = PlantDrive.build(sea, load, paper_control_loop(), clk, seed=1)
    loop = _hinf_loop(rate)
    cfg = RuntimeConfig(sensors=SensorModel.from_sea(sea), blend_s=0.0)
    rt = Runtime(drive, clk, loop, cfg, telemetry=telemetry, zeros=Zeros(referenced=True))
    mode = VariableImpedanceMode(ImpedanceSchedule(), normal_gait(), KneeAnglePhaseDetector())
    return rt, clk, mode


def _cycle_parts(cycles: int = 2000) -> dict[str, float]:
    """Median time (s) per cycle of each part of the runtime's cycle, and of the whole loop
    iteration without the drive's calls (the plant's integration is the drive's work)."""
    import tempfile
    from pathlib import Path

    import kneesea.runtime.runtime as rtmod

    times: dict[str, list[float]] = {p: [] for p in PARTS}
    marks: list[float] = []
    writer = TelemetryWriter(Path(tempfile.mkdtemp()) / "log", config={})
    writer.open()
    rt, clk, mode = _walking_runtime(writer)
    rt.run(1.0, mode=mode)  # warm up; the torque loop runs, no stop is latched
    assert not rt.supervisor_state.is_latched, rt._events
    saved = rtmod.step
    rt._supervisor = _TimedSupervisor(rt._supervisor, times["supervisor"], times["guard"])
    drive = rt.drive
    timed_drive = type("TimedDrive", (), {})()
    for name in ("enable", "disable", "quick_stop", "fault_reset", "close"):
        setattr(timed_drive, name, getattr(drive, name))
    timed_drive.read_feedback = _Timed(drive.read_feedback, times["drive"])
    timed_drive.send_velocity = _Timed(drive.send_velocity, times["drive"])
    rt.drive = timed_drive
    rt._estimator.step = _Timed(rt._estimator.step, times["sensors"])
    rt._loop_runner = _TimedLoop(rt._loop_runner, times["torque_loop"])
    sink = type("TimedSink", (), {})()
    sink.append = _Timed(writer.append, times["telemetry"])
    rt.telemetry = sink
    sleep = clk.sleep_until_ns

    def mark(t_ns: int) -> None:  # one call per loop iteration: the cycle boundary
        marks.append(time.perf_counter())
        for p in PARTS:
            times[p].append(0.0)
        sleep(t_ns)

    clk.sleep_until_ns = mark
    rtmod.step = _Timed(saved, times["mode"])
    try:
        gc.collect()
        rt.run(cycles * PERIOD_200)
    finally:
        rtmod.step = saved
        clk.sleep_until_ns = sleep
        writer.close()
    assert not rt.supervisor_state.is_latched, rt._events
    k = len(marks) - 1  # full iterations between marks
    it = np.diff(np.asarray(marks))
    own = it - np.asarray(times["drive"][:k])
    sup = np.asarray(times["supervisor"][:k]) + np.asarray(times["guard"][:k])
    out = {p: float(np.median(times[p][:k])) for p in PARTS}
    out["own"] = float(np.median(own))
    out["own_without_supervisor"] = float(np.median(own - sup))
    return out


class _ReplayDrive:
    """Plays back the feedback a PlantDrive gave, call for call: the runtime, deterministic,
    sees the same inputs and does the same work, and the drive costs nothing."""

    def __init__(self, feedback) -> None:
        self._feedback = iter(feedback)
        self.sent: list[float] = []

    def enable(self) -> None: ...
    def disable(self) -> None: ...
    def quick_stop(self) -> None: ...
    def fault_reset(self) -> None: ...
    def close(self) -> None: ...

    def send_velocity(self, motor_velocity_rad_s: float) -> None:
        self.sent.append(motor_velocity_rad_s)

    def read_feedback(self) -> DriveFeedback:
        return next(self._feedback)


def _replayed_cycle(cycles: int = 2000, repeats: int = 5) -> tuple[float, float]:
    """(median, mean) wall time (s) of one loop iteration of the runtime alone: the walking
    run of :func:`_walking_runtime` recorded on PlantDrive, then played back ``repeats``
    times, each to a fresh runtime through :class:`_ReplayDrive` (its commands checked equal
    to the recorded ones); the iterations of all the replays pooled."""
    import tempfile
    from pathlib import Path

    def session(drive_of):
        writer = TelemetryWriter(Path(tempfile.mkdtemp()) / "log", config={})
        writer.open()
        rt, clk, mode = _walking_runtime(writer)
        rt.drive = drive_of(rt.drive)
        return rt, clk, mode, writer

    feedback: list[DriveFeedback] = []
    sent: list[float] = []

    def recording(drive):
        class Recording:
            def __getattr__(self, name):
                return getattr(drive, name)

            def read_feedback(self):
                fb = drive.read_feedback()
                feedback.append(fb)
                return fb

            def send_velocity(self, v):
                sent.append(v)
                drive.send_velocity(v)

        return Recording()

    rt, clk, mode, writer = session(recording)
    rt.run(1.0, mode=mode)
    rt.run(cycles * PERIOD_200)
    writer.close()
    intervals: list[float] = []
    total = 0.0
    for _ in range(repeats):  # pooled: one burst of load on the shared machine weighs less
        replay = _ReplayDrive(feedback)
        rt, clk, mode, writer = session(lambda _d, r=replay: r)
        rt.run(1.0, mode=mode)
        marks: list[float] = []
        sleep = clk.sleep_until_ns

        def mark(t_ns: int, marks=marks, sleep=sleep) -> None:
            marks.append(time.perf_counter())
            sleep(t_ns)

        clk.sleep_until_ns = mark
        gc.collect()
        t0 = time.perf_counter()
        rt.run(cycles * PERIOD_200)
        total += time.perf_counter() - t0
        clk.sleep_until_ns = sleep
        writer.close()
        assert replay.sent == sent[: len(replay.sent)] and len(replay.sent) >= cycles
        assert not rt.supervisor_state.is_latched, rt._events
        intervals.extend(np.diff(np.asarray(marks)))
    return float(np.median(intervals)), total / (cycles * repeats)


def _writer_per_row(cycles: int = 400) -> float:
    """Median time (s) per row of what the telemetry writer's thread does with a part before
    writing it: the rows of a walking run turned into columns and into an Arrow table."""
    import pyarrow as pa

    from kneesea.runtime.telemetry import _SCHEMA

    rows: list[dict] = []  # a list is a telemetry sink: append(row)
    rt, _, mode = _walking_runtime(rows)
    rt.run(cycles * PERIOD_200, mode=mode)
    writer = TelemetryWriter("unused", config={})
    part = list(rows[-20:])  # one 0.1 s part at 200 Hz

    def convert() -> None:
        pa.Table.from_pydict(writer._columns_of(part), schema=_SCHEMA)

    return _median_per_call(convert, 50) / len(part)


def _bytecodes_per_cycle(cycles: int = 200) -> tuple[float, float]:
    """(Python bytecodes, Python function calls) per cycle of the replayed walking run: a
    measure of the cycle's interpreted work that no machine load changes (``sys.settrace``
    with opcode events on the loop's thread; C functions count as the call that enters them)."""
    import sys
    import tempfile
    from pathlib import Path

    feedback: list[DriveFeedback] = []
    rt, _, mode = _walking_runtime(None)
    drive = rt.drive

    class Recording:
        def __getattr__(self, name):
            return getattr(drive, name)

        def read_feedback(self) -> DriveFeedback:
            fb = drive.read_feedback()
            feedback.append(fb)
            return fb

    rt.drive = Recording()
    rt.run(1.0, mode=mode)
    rt.run(cycles * PERIOD_200)
    writer = TelemetryWriter(Path(tempfile.mkdtemp()) / "log", config={})
    writer.open()
    rt, _, mode = _walking_runtime(writer)
    rt.drive = _ReplayDrive(feedback)
    rt.run(1.0, mode=mode)
    counts = [0, 0]

    def tracer(frame, event, arg):
        if event == "opcode":
            counts[0] += 1
        elif event == "call":
            counts[1] += 1
            frame.f_trace_opcodes = True
        return tracer

    sys.settrace(tracer)
    try:
        rt.run(cycles * PERIOD_200)
    finally:
        sys.settrace(None)
        writer.close()
    return counts[0] / cycles, counts[1] / cycles


def _compute_records() -> list[dict]:
    """The runtime's own work per cycle, by part (see the module docstring)."""
    parts = _cycle_parts()
    median, mean = _replayed_cycle()
    recs = [
        record("runtime.cycle_compute_s", median, "s", anchor_value=PERIOD_200),
        record("runtime.cycle_compute_mean_s", mean, "s", anchor_value=PERIOD_200),
        record("runtime.cycle_compute_timed_parts_s", parts["own"], "s", anchor_value=PERIOD_200),
        record(
            "runtime.cycle_compute_without_supervisor_s",
            parts["own_without_supervisor"],
            "s",
            anchor_value=PERIOD_200,
        ),
    ]
    for p in ("sensors", "mode", "supervisor", "guard", "torque_loop", "telemetry"):
        recs.append(record(f"runtime.cycle_part_{p}_s", parts[p], "s", anchor_value=PERIOD_200))
    recs.append(record("runtime.cycle_drive_calls_s", parts["drive"], "s"))
    recs.append(record("runtime.telemetry_writer_per_row_s", _writer_per_row(), "s"))
    ops, calls = _bytecodes_per_cycle()
    recs.append(record("runtime.cycle_python_bytecodes", ops, "1"))
    recs.append(record("runtime.cycle_python_calls", calls, "1"))
    return recs


def run() -> list[dict]:
    """The records of this module."""
    return _compute_records()


if __name__ == "__main__":
    for r in run():
        print(r)
