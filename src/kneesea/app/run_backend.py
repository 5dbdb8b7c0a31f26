"""One run of ``kneesea run``, end to end: :func:`execute_run` and its options.

This is the only place where the runtime meets :mod:`kneesea.sim`, :mod:`kneesea.hardware`
and :mod:`kneesea.synthesis`; the runtime itself knows only the :class:`kneesea.hal.Drive`
protocol. The pieces live beside it: :mod:`kneesea.app.run_sessions` (a real EPOS and the
torque loop), :mod:`kneesea.app.run_faults` (the injectable faults),
:mod:`kneesea.app.run_options` (the options and the mode they build, shared with the
operator console); the simulated orthosis is
in :mod:`kneesea.rig` (:mod:`~kneesea.rig.session` in this process, :mod:`~kneesea.rig.process`
in its own) and the simulated person in :mod:`kneesea.sim.walk`.
Their public names are re-exported here.
"""

from __future__ import annotations

import dataclasses
import gc
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kneesea.app.errors import ExitCode
from kneesea.app.run_faults import (
    FAULTS,
    AppFault,
    FaultSpec,
    fault_named,
    inject,
    parse_injection,
)
from kneesea.app.run_options import (
    MODE_PARAMETERS,
    OPTION_FIELDS,
    Backend,
    ModeChoice,
    PhaseSource,
    RunOptions,
    build_mode,
    mode_options,
)
from kneesea.app.run_sessions import make_torque_loop, open_canopen_drive
from kneesea.model.params import paper_control_loop
from kneesea.model.validation import one_line
from kneesea.rig.session import (
    SETTLE_LIMIT_S,
    SimSession,
    drive_config,
    open_sim_session,
    wearer_leg,
)
from kneesea.runtime import Runtime, StopCause
from kneesea.safety import Reason
from kneesea.sim.walk import Walk

__all__ = [
    "FAULTS",
    "MODE_PARAMETERS",
    "OPTION_FIELDS",
    "AppFault",
    "Backend",
    "FaultSpec",
    "ModeChoice",
    "PhaseSource",
    "RunOptions",
    "RunReport",
    "SimSession",
    "StopToken",
    "Walk",
    "build_mode",
    "drive_config",
    "execute_run",
    "inject",
    "make_torque_loop",
    "mode_options",
    "open_canopen_drive",
    "open_sim_session",
    "parse_injection",
    "run_exit_code",
    "unapplied_overrides",
]


@dataclass(frozen=True)
class RunReport:
    """What :func:`execute_run` did."""

    result: Any
    design_name: str
    log: Path | None
    notes: tuple[str, ...]

    @property
    def exit_code(self) -> ExitCode:
        """The exit code of ``kneesea run`` (contract 2, :class:`~kneesea.app.errors.ExitCode`)."""
        return run_exit_code(self.result)

    def final_line(self) -> str:
        """The last console line: how the run ended — the stop, its reason and its time."""
        r = self.result
        code = int(self.exit_code)
        if r.stopped_by is StopCause.HOST_FAILURE:
            at = f" at t = {r.latched_time_s:.3f} s" if math.isfinite(r.latched_time_s) else ""
            return (
                f"host failure{at}: {r.host_failure}; zero set-point, quick stop and disable "
                f"sent (exit {code})"
            )
        if r.latched:
            reasons = ", ".join(x.value for x in r.latched)
            fault = f", fault code 0x{r.fault_code:04X}" if r.fault_code else ""
            detail = f": {r.latch_detail}" if r.latch_detail else ""
            return (
                f"safe stop ({reasons}{fault}) at t = {r.latched_time_s:.3f} s{detail}; "
                f"run ended by {r.stopped_by.value} (exit {code})"
            )
        if r.stopped_by is StopCause.CALIBRATION:
            return f"stopped: the calibration failed (exit {code})"
        what = "end of duration" if r.stopped_by is StopCause.DURATION else "operator stop"
        return f"stopped: {what}, clean stop (exit {code})"


def run_exit_code(result: Any) -> ExitCode:
    """Contract 2: 0 ended by its duration or by the operator after a clean stop; 3 a latched
    safe stop (or a failed calibration); 4 a host failure. (2, refused input, never gets here:
    nothing moved.)"""
    if result.stopped_by is StopCause.HOST_FAILURE or Reason.HOST_FAILURE in result.latched:
        return ExitCode.HOST_FAILURE
    if result.latched or result.stopped_by is StopCause.CALIBRATION:
        return ExitCode.SAFE_STOP
    return ExitCode.OK


class StopToken:
    """A stop request that may come before or after the runtime exists (e.g. Ctrl-C)."""

    def __init__(self) -> None:
        self._requested = False
        self._runtime: Runtime | None = None
        self._cause = StopCause.OPERATOR
        self._detail = ""

    def bind(self, runtime: Runtime) -> None:
        """Attach the runtime (a pending request is passed on at once)."""
        self._runtime = runtime
        if self._requested:
            runtime.request_stop(cause=self._cause, detail=self._detail)

    def request(self, cause: StopCause = StopCause.OPERATOR, detail: str = "") -> None:
        """Ask the run to stop safely at its next cycle (``cause`` HOST_FAILURE: a SIGTERM or
        SIGHUP, named in ``detail``)."""
        if cause is StopCause.HOST_FAILURE or not self._requested:
            self._cause, self._detail = cause, detail
        self._requested = True
        if self._runtime is not None:
            self._runtime.request_stop(cause=cause, detail=detail)

    @property
    def requested(self) -> bool:
        """True once requested."""
        return self._requested


@dataclass(frozen=True)
class _SimFootSwitch:
    session: SimSession

    def read_contact(self) -> bool:
        return self.session.walk.contact(self.session.plant_time_s)


def _console_summary(result: Any) -> dict[str, Any]:
    """The end of a run as the console shows it (issue 12)."""
    latched = ", ".join(r.value for r in result.latched)
    return {
        "stopped_by": result.stopped_by.value
        + (f"; safe stop latched: {latched}" if latched else ""),
        "cycles": result.cycles,
        "latched": [r.value for r in result.latched],
    }


def unapplied_overrides(config: Any) -> list[str]:
    """What of an experiment configuration ``kneesea run --config`` cannot apply, one line each.

    The run takes the simulated actuator (``sea``: drive limits, gear, spring) from the file.
    The sample-to-actuation delay of the EPOS node (and of a real drive) is one period
    whatever ``loop.delay_samples`` says, and the runtime differentiates the knee angle with
    its own filter (:class:`kneesea.runtime.sensors.SensorModel`), not the impedance
    experiments' ``impedance_velocity_filter_hz``.
    """
    from kneesea.experiments.config import ExperimentConfig

    default = ExperimentConfig()
    lines = []
    if config.loop.delay_samples != 1:
        lines.append(
            f"loop.delay_samples = {config.loop.delay_samples} is not applied: the drive acts "
            "one period after the set-point"
        )
    if config.impedance_velocity_filter_hz != default.impedance_velocity_filter_hz:
        lines.append(
            f"impedance_velocity_filter_hz = {config.impedance_velocity_filter_hz:g} is not "
            "applied: the runtime filters the knee velocity at its own corner"
        )
    return lines


def execute_run(
    opts: RunOptions,
    *,
    stop: StopToken | None = None,
    lock_step: bool = False,
    echo: Callable[[str], None] = print,
    console: Any = None,
    foxglove: Any = None,
) -> RunReport:
    """Run the orthosis as ``opts`` says, end to end, and leave everything stopped and closed.

    Sequence: torque loop (design) → backend (simulated orthosis or EPOS) → runtime with the
    host watchdog and the telemetry log → backlash-centring calibration (the person stands
    relaxed) → the mode (the person walks, on the sim backend) → injections at their times →
    at the end (duration, Ctrl-C or a stop) zero set-point, quick stop, disable.

    Parameters
    ----------
    opts
        The options.
    stop
        A stop token (the CLI's Ctrl-C handler requests it).
    lock_step
        Sim backend on simulated time (deterministic tests); the default is real time.
    echo
        Where progress lines go.
    console
        :class:`kneesea.app.console.ConsoleOptions` to serve the operator console, or
        ``None``.
    foxglove
        :class:`kneesea.app.console.foxglove.FoxgloveOptions` to stream the run live to
        Foxglove, or ``None``.

    Raises
    ------
    kneesea.app.console.ConsoleError
        The console or the Foxglove stream cannot listen where asked (before the drive is
        enabled).
    """
    from kneesea.runtime import (
        HostWatchdog,
        MonotonicClock,
        RuntimeConfig,
        SimulatedClock,
        TelemetryWriter,
        WatchdogThread,
    )
    from kneesea.runtime.clock import Clock
    from kneesea.runtime.realtime import DEFAULT_PRIORITY, NODE_PRIORITY, realtime

    sea_spring = opts.spring
    from kneesea.model.params import paper_sea

    sea = paper_sea(sea_spring)
    lp = dataclasses.replace(paper_control_loop(opts.variant), rate_hz=opts.rate_hz)
    if opts.config is not None:  # a TOML of overrides, e.g. from `kneesea calibrate --out`
        from kneesea.experiments.config import ExperimentConfig, apply_overrides
        from kneesea.experiments.presets import overrides_file

        overridden = apply_overrides(ExperimentConfig(), overrides_file(opts.config))
        sea = overridden.sea_with(sea_spring)
        lp = dataclasses.replace(overridden.loop, velocity_unit=opts.variant, rate_hz=opts.rate_hz)
        for line in unapplied_overrides(overridden):
            echo(f"note: {opts.config}: {line}")
    torque_loop, design_name = make_torque_loop(
        spring=sea_spring, rate_hz=opts.rate_hz, variant=opts.variant, design_file=opts.design
    )
    echo(f"torque loop: {design_name} ({opts.variant.value})")
    # Before any heartbeat runs: loading the compiled torque-loop cycle (numba's cache) holds
    # the GIL 0.5–0.8 s on a loaded machine, longer than the drive's 150 ms heartbeat consumer
    # (the node faulted with heartbeat_lost before the enable); the Runtime's own runner then
    # finds it loaded. A full collection holds the GIL for a while too.
    from kneesea.control.compiled import TorqueLoopRunner

    TorqueLoopRunner(torque_loop)
    gc.collect()
    sim_clock = SimulatedClock() if lock_step else None
    clock: Clock = sim_clock if sim_clock is not None else MonotonicClock()
    clock_s: Callable[[], float] = (
        (lambda: sim_clock.now_ns() * 1e-9) if sim_clock is not None else time.monotonic
    )
    session: SimSession | None = None
    drive: Any
    if opts.backend is Backend.SIM:
        if not lock_step and opts.sim_process:
            from kneesea.rig.process import open_sim_process_session

            session = open_sim_process_session(
                spring=sea_spring,
                sea=sea,
                loop=lp,
                human_stiffness_nm_per_rad=opts.human_stiffness_nm_per_rad,
                cycle_s=opts.cycle_s,
                cycle_mode=opts.cycle_mode,
                realtime_priority=NODE_PRIORITY,
            )
        else:
            session = open_sim_session(
                sea=sea,
                loop=lp,
                clock_s=clock_s,
                lock_step=lock_step,
                human_stiffness_nm_per_rad=opts.human_stiffness_nm_per_rad,
                cycle_s=opts.cycle_s,
                cycle_mode=opts.cycle_mode,
            )
        if sim_clock is not None:  # nothing the bus does races the simulated time
            sim_clock.add_barrier(session.settle)
        drive = session.drive
        walk = session.walk
        where = "UDP-multicast CAN (own process)" if session.network is not None else "virtual CAN"
        echo(f"simulated EPOS 24/5 on {where} {session.channel!r}")
    else:  # Backend.CANOPEN (RunOptions refuses the node's faults there)
        drive = open_canopen_drive(
            interface=opts.interface, channel=opts.channel, loop=lp, cycle_mode=opts.cycle_mode
        )
        walk = Walk(wearer_leg(), opts.cycle_s)
        echo(f"EPOS on {opts.interface}:{opts.channel}; calibrating: the shank must hang still")
    notes: list[str] = []
    runtime: Runtime | None = None
    writer: TelemetryWriter | None = None
    wd_thread: WatchdogThread | None = None
    host_killed = False
    served = None
    streamed = None
    try:
        if foxglove is not None:  # live to Foxglove (issue 12): before the drive is enabled
            from kneesea.app.console.foxglove import start_foxglove

            streamed = start_foxglove(foxglove, echo=echo)
        if console is not None:  # operator console (issue 12): before the drive is enabled
            from kneesea.app.console.process import start_console

            served = start_console(console, rate_hz=opts.rate_hz, echo=echo)
        from kneesea.runtime.sensors import SensorModel
        from kneesea.safety import SafetyLimits

        cfg = RuntimeConfig(
            rate_hz=opts.rate_hz,
            sensors=SensorModel.from_sea(sea),
            limits=SafetyLimits(max_stall_s=opts.max_stall_s).for_command_gain(
                opts.variant.loop_gain
            ),
        )
        config = {"options": opts.as_dict(), "runtime": cfg.as_dict(), "design": design_name}
        if opts.log is not None:  # refused (exit 2) before the drive is enabled
            writer = TelemetryWriter(opts.log, config=config)
            writer.open()
        watchdog = HostWatchdog.for_limits(cfg.period_ns, cfg.limits, on_trip=drive.quick_stop)
        foot = _SimFootSwitch(session) if session is not None else None
        # The log first, then the Foxglove stream and the console (issue 12): neither waits.
        sink: Any = writer if streamed is None else streamed.sink(writer)
        sink = sink if served is None else served.sink(sink)
        runtime = Runtime(
            drive, clock, torque_loop, cfg, telemetry=sink, watchdog=watchdog, foot_switch=foot
        )
        if sim_clock is not None:
            sim_clock.call_every(max(cfg.period_ns // 4, 1), watchdog.poll)
        else:
            wd_thread = WatchdogThread(watchdog, clock)
            wd_thread.start()
        if stop is not None:
            stop.bind(runtime)

        def begin_walk(rt: Runtime, result: Any) -> None:
            plant_t = session.plant_time_s if session is not None else rt.time_s
            walk.begin(plant_t, rt.time_s)
            echo(
                f"calibrated in {result.duration_s:.2f} s: backlash ±{result.backlash_half_width_rad:.5f} rad; "
                f"walking from t = {rt.time_s + walk.ramp_s:.2f} s"
            )

        runtime.on_calibrated(begin_walk)
        for fault_at, t in [(fault_named(n), t) for n, t in opts.injections]:

            def act(rt: Runtime, fault: Any = fault_at) -> None:
                nonlocal host_killed
                what = inject(fault, rt, session)
                rt.note_event(f"inject {fault.value}: {what}")
                echo(f"t = {rt.time_s:7.3f} s: inject {what}")
                host_killed = host_killed or fault is AppFault.HOST_KILL

            runtime.at(t, act)
        mode = build_mode(opts, walk.orthosis_trajectory())
        if served is not None:  # console (issue 12): commands from here on
            served.attach(runtime, opts, walk.orthosis_trajectory())
        # The set-up (H∞ synthesis, CANopen object dictionaries) leaves a large heap; a full
        # garbage collection of it inside the loop stalls the process for ~100 ms (and the
        # host heartbeat with it). It was collected before the bus was opened; now the
        # survivors are moved out of the collector's sight.
        gc.freeze()
        # A thread that wants the interpreter lock waits up to the switch interval (5 ms by
        # default) for the thread holding it: far too long for a 5 ms loop whose feedback
        # arrives on another thread. 0.5 ms keeps the hand-overs short.
        switch = sys.getswitchinterval()
        sys.setswitchinterval(5e-4)
        try:
            # SCHED_FIFO where permitted (kneesea.runtime.realtime), for the loop and every
            # thread that serves it; said on the console either way.
            with realtime(None if lock_step else DEFAULT_PRIORITY) as rt_status:
                if not lock_step:
                    echo(rt_status.line())
                result = runtime.run(
                    opts.duration_s, mode=mode, calibrate=True, fault_reset=opts.fault_reset
                )
        finally:
            sys.setswitchinterval(switch)
            gc.unfreeze()
        if host_killed and session is not None:
            t_kill = session.plant_time_s
            if lock_step:
                notes.append("host-kill on a lock-step node: node time stops with the SYNCs")
            else:
                time.sleep(0.3)
                state = session.node.device_state
                emcy = [(t, c) for t, c in session.node.emcy_log if t >= t_kill]
                after = f"{(emcy[0][0] - t_kill) * 1e3:.0f} ms" if emcy else "no EMCY"
                notes.append(
                    f"host killed at node time {t_kill:.3f} s: drive now {state.name}, "
                    f"EMCY {', '.join(f'0x{c:04X}' for _, c in emcy) or '-'} after {after}"
                )
        else:
            runtime.stop()
        if served is not None:  # console (issue 12): how the run ended, for the page
            served.close(_console_summary(result))
            served = None
        if session is not None and session.unsettled:
            notes.append(
                f"lock-step: the bus did not settle within {SETTLE_LIMIT_S:g} s (wall) "
                f"{session.unsettled} times (a starved thread): this run is not deterministic"
            )
        report = RunReport(result, design_name, opts.log, tuple(notes))
    finally:
        if runtime is not None and not host_killed:
            runtime.stop()  # first, whatever happened (idempotent; never raises)
        if served is not None:
            served.close({"stopped_by": "host failure"})
        if streamed is not None:
            streamed.close()
        if wd_thread is not None:
            wd_thread.stop()
        close_error = ""
        if writer is not None:
            try:
                writer.close()
            except Exception as exc:  # the log's last parts could not be written
                close_error = one_line(f"{type(exc).__name__}: {exc}")
        if session is not None:
            session.close()
        else:
            drive.close()
    r = report.result
    if close_error and r.stopped_by is not StopCause.HOST_FAILURE:
        failure = f"the log could not be completed ({close_error})"
        report = dataclasses.replace(
            report,
            result=dataclasses.replace(r, stopped_by=StopCause.HOST_FAILURE, host_failure=failure),
        )
    return report
