"""``kneesea run``, ``kneesea faults`` and ``kneesea log summary``: run the orthosis, list the
injectable faults, and say what a telemetry log recorded.

Examples (shell)::

    kneesea run --backend sim --mode zero-torque --duration 20 --log out/zt
    kneesea run --backend sim --mode variable-impedance --duration 30 --log out/vi \\
        --inject overspeed@12 --inject estop@20
    kneesea run --backend canopen --interface socketcan --channel can0 --mode impedance \\
        --stiffness 20 --duration 60 --log out/imp --design k3.json
    kneesea faults
    kneesea log summary out/zt

The wiring lives in :mod:`kneesea.app.run_backend`; this module is the thin command shell,
and the only place a signal handler is installed (Ctrl-C → a safe stop at the next cycle).
"""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Annotated, Any

import typer

from kneesea.app import log_cmd
from kneesea.app import options as K

__all__ = ["register"]


def _run(
    backend: Annotated[
        str, typer.Option(help="sim (simulated EPOS over virtual CAN) or canopen")
    ] = "sim",
    interface: Annotated[
        str,
        typer.Option(
            help="python-can interface (canopen backend)", callback=K.CAN_INTERFACE.callback
        ),
    ] = "socketcan",
    channel: Annotated[str, typer.Option(help="python-can channel (canopen backend)")] = "can0",
    mode: Annotated[
        str, typer.Option(help="zero-torque, torque, impedance, variable-impedance, trajectory")
    ] = "zero-torque",
    stiffness: Annotated[
        float | None,
        typer.Option(
            help="k_v (N m/rad): impedance [20], trajectory [200]",
            callback=K.STIFFNESS_NM_PER_RAD.callback,
        ),
    ] = None,
    damping: Annotated[
        float,
        typer.Option(
            help="b_v (N m s/rad) [0; trajectory: 2]", callback=K.DAMPING_NM_S_PER_RAD.callback
        ),
    ] = 0.0,
    stance_stiffness: Annotated[
        float, typer.Option(help="K1, stance (N m/rad)", callback=K.STIFFNESS_NM_PER_RAD.callback)
    ] = 100.0,
    swing_stiffness: Annotated[
        float, typer.Option(help="K2, swing (N m/rad)", callback=K.STIFFNESS_NM_PER_RAD.callback)
    ] = 25.0,
    phase_source: Annotated[
        str, typer.Option(help="gait phase from the knee 'angle' or a 'foot-switch'")
    ] = "angle",
    torque: Annotated[
        float | None,
        typer.Option(
            help="constant torque (N m); default the paper's sine", callback=K.TORQUE_NM.callback
        ),
    ] = None,
    torque_amplitude: Annotated[
        float, typer.Option(help="sine amplitude (N m)", callback=K.TORQUE_AMPLITUDE_NM.callback)
    ] = 6.0,
    torque_frequency: Annotated[
        float, typer.Option(help="sine frequency (Hz)", callback=K.TORQUE_FREQUENCY_HZ.callback)
    ] = 0.1,
    torque_chirp: Annotated[
        float | None,
        typer.Option(
            help="instead of the sine: a chirp 0 → HZ → 0 Hz in 20 s periods of "
            "--torque-amplitude (the paper's: 20), e.g. a recording for kneesea identify or "
            "kneesea calibrate --recordings",
            callback=K.TORQUE_FREQUENCY_HZ.callback,
        ),
    ] = None,
    design: Annotated[
        Path | None,
        typer.Option(
            help="saved controller design (kneesea synth --out)", callback=K.DESIGN_FILE.callback
        ),
    ] = None,
    spring: Annotated[
        int, typer.Option(help="paper spring 1, 2 or 3", callback=K.PAPER_SPRING.callback)
    ] = 3,
    config: Annotated[
        Path | None,
        typer.Option(
            help="TOML of overrides (e.g. kneesea calibrate --out): the simulated actuator "
            "(drive limits, gear); a delay other than one period is not applied (said)"
        ),
    ] = None,
    variant: Annotated[
        str, typer.Option(help="as-designed or as-built (rad/s read as rpm)")
    ] = "as-designed",
    duration: Annotated[
        float,
        typer.Option(help="run time (s), calibration included", callback=K.DURATION_S.callback),
    ] = 10.0,
    log: Annotated[
        Path | None,
        typer.Option(
            help="telemetry log directory (Parquet parts)", callback=K.NEW_LOG_DIR.callback
        ),
    ] = None,
    rate: Annotated[
        float, typer.Option(help="loop rate (Hz)", callback=K.LOOP_RATE_HZ.callback)
    ] = (200.0),
    inject: Annotated[
        list[str] | None, typer.Option(help="NAME@SECONDS, repeatable (kneesea faults)")
    ] = None,
    cycle: Annotated[
        float,
        typer.Option(
            help="gait cycle of the simulated person (s)", callback=K.GAIT_CYCLE_S.callback
        ),
    ] = 2.2,
    human_stiffness: Annotated[
        float,
        typer.Option(
            help="the simulated person's knee stiffness (N m/rad)",
            callback=K.HUMAN_STIFFNESS_NM_PER_RAD.callback,
        ),
    ] = 10.0,
    sim_process: Annotated[
        bool, typer.Option(help="run the simulated node in its own process (real time)")
    ] = True,
    max_stall: Annotated[
        float,
        typer.Option(
            help="longest loop stall (s) before the host watchdog stops the drive, the same at "
            "every rate [0.015]",
            callback=K.MAX_STALL_S.callback,
        ),
    ] = 0.015,
    cycle_mode: Annotated[
        str,
        typer.Option(
            help="EPOS cycle: pipelined (SYNC after the set-point, answered while the loop "
            "sleeps) or wait-for-feedback (SYNC at the read) [pipelined]"
        ),
    ] = "pipelined",
    fault_reset: Annotated[
        bool,
        typer.Option(
            "--fault-reset",
            help="reset the drive's latched fault before the enable, once its cause is removed "
            "(without it a drive in FAULT is refused, exit 4)",
        ),
    ] = False,
    # --- operator console (issue 12; docs/console.md)
    console: Annotated[
        bool, typer.Option(help="serve the operator console (a local web page) during the run")
    ] = False,
    host: Annotated[
        str, typer.Option(help="console address [127.0.0.1]; others need --allow-remote")
    ] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="console port (0: any free port)")] = 8765,
    allow_remote: Annotated[
        bool, typer.Option(help="let the console listen on a non-loopback --host (warns)")
    ] = False,
    foxglove: Annotated[
        bool,
        typer.Option(help="stream the run live to Foxglove (WebSocket on 127.0.0.1, view only)"),
    ] = False,
    foxglove_port: Annotated[
        int, typer.Option(help="Foxglove WebSocket port (0: any free port)")
    ] = 8766,
) -> None:
    """Run the orthosis: calibrate, then the mode; on the sim backend the person walks.

    Exit codes (docs/runtime.md):
    0 = ended by --duration or Ctrl-C (SIGINT) after a clean stop;
    2 = refused input (one line; nothing moved);
    3 = a latched safe stop of the supervisor (or a failed calibration);
    4 = a host failure: the log cannot be written, an exception in the loop, SIGTERM, SIGHUP
    (the zero set-point, quick stop and disable are sent first), or the drive failed before
    the run: it did not answer, refused its configuration or refused to enable (e.g. in FAULT
    with an EMCY; the disable is sent, nothing moved).
    The last line says how the run ended: the stop, its reason and its time.
    """
    from kneesea.app.run_backend import (
        Backend,
        ModeChoice,
        PhaseSource,
        RunOptions,
        StopToken,
        execute_run,
        parse_injection,
    )
    from kneesea.hardware.config import CycleMode
    from kneesea.runtime.summary import summarize_log
    from kneesea.units import VelocityUnitReading

    try:
        opts = RunOptions(
            backend=K.choose(Backend, "--backend", backend),
            interface=interface,
            channel=channel,
            mode=K.choose(ModeChoice, "--mode", mode),
            stiffness_nm_per_rad=stiffness,
            damping_nm_s_per_rad=damping,
            stance_stiffness_nm_per_rad=stance_stiffness,
            swing_stiffness_nm_per_rad=swing_stiffness,
            phase_source=K.choose(PhaseSource, "--phase-source", phase_source),
            torque_nm=torque,
            torque_amplitude_nm=torque_amplitude,
            torque_frequency_hz=torque_frequency,
            torque_chirp_hz=torque_chirp,
            design=design,
            spring=spring,
            variant=K.choose(VelocityUnitReading, "--variant", variant),
            duration_s=duration,
            log=log,
            rate_hz=rate,
            injections=tuple(parse_injection(x) for x in inject or ()),
            cycle_s=cycle,
            human_stiffness_nm_per_rad=human_stiffness,
            sim_process=sim_process,
            max_stall_s=max_stall,
            cycle_mode=K.choose(CycleMode, "--cycle-mode", cycle_mode),
            fault_reset=fault_reset,
            config=config,
        )
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from None
    from kneesea.app.console import ConsoleError, ConsoleOptions

    served = None
    try:
        if console:
            served = ConsoleOptions(host=host, port=port, allow_remote=allow_remote)
        elif host != "127.0.0.1" or port != 8765 or allow_remote:
            raise ConsoleError("--host, --port and --allow-remote need --console")
        streamed = None
        if foxglove:
            from kneesea.app.console.foxglove import FoxgloveOptions

            streamed = FoxgloveOptions(port=foxglove_port)
        elif foxglove_port != 8766:
            raise ConsoleError("--foxglove-port needs --foxglove")
    except ConsoleError as exc:
        raise typer.BadParameter(str(exc)) from None
    from kneesea.app.errors import ExitCode
    from kneesea.runtime import StopCause

    stop = StopToken()

    def on_signal(signum: int, frame: Any) -> None:
        if signum == signal.SIGINT:
            typer.echo("Ctrl-C: stopping safely at the next cycle", err=True)
            stop.request()
        else:
            name = signal.Signals(signum).name
            typer.echo(f"{name}: stopping the drive at the next cycle", err=True)
            stop.request(StopCause.HOST_FAILURE, f"{name} received")

    handled = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    previous = {s: signal.signal(s, on_signal) for s in handled}
    try:  # a ConsoleError (the console could not listen) is refused input: kneesea.app.errors
        report = execute_run(opts, stop=stop, echo=typer.echo, console=served, foxglove=streamed)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    r = report.result
    typer.echo(f"ended by {r.stopped_by.value} after {r.cycles} cycles")
    for line in r.timing.lines():
        typer.echo(line)
    for note in report.notes:
        typer.echo(note)
    if report.log is not None:
        typer.echo(f"log: {report.log}")
        try:
            for line in summarize_log(report.log).lines()[:3]:
                typer.echo("  " + line)
        except Exception as exc:  # a log the host could not write: the run's end still counts
            typer.echo(f"  (log not readable: {exc})")
    code = report.exit_code
    typer.echo(
        ("error: " if code is ExitCode.HOST_FAILURE else "") + report.final_line(),
        err=code is ExitCode.HOST_FAILURE,
    )
    if code is not ExitCode.OK:
        raise typer.Exit(int(code))


def _faults() -> None:
    """List every fault ``--inject`` accepts, with what must happen."""
    from kneesea.app.run_backend import FAULTS

    width = max(len(n) for n in FAULTS)
    for spec in FAULTS.values():
        typer.echo(f"{spec.name:<{width}}  [{spec.layer}] {spec.description}")


def _summary(
    path: Annotated[
        Path,
        typer.Argument(help="log directory written by kneesea run", callback=K.LOG_DIR.callback),
    ],
) -> None:
    """Print what a telemetry log recorded: modes, verdicts, faults, events, timing."""
    from kneesea.runtime.summary import summarize_log

    for line in summarize_log(path).lines():
        typer.echo(line)


def register(app: typer.Typer) -> None:
    """Add ``run``, ``faults`` and ``log summary`` to the application."""
    app.command("run")(_run)
    app.command("faults")(_faults)
    log_app = typer.Typer(help="Read telemetry logs.", no_args_is_help=True)
    log_app.command("summary")(_summary)
    log_cmd.register(log_app)  # export, view (issue 12)
    app.add_typer(log_app, name="log")
