"""``kneesea run``, ``kneesea faults`` and ``kneesea log summary``: the command shell and the
app-layer wiring (sim backend over CANopen, lock-step for determinism)."""

from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from kneesea.app.cli import build_app
from kneesea.app.run_backend import (
    FAULTS,
    ModeChoice,
    RunOptions,
    StopToken,
    execute_run,
    parse_injection,
)
from kneesea.runtime import RuntimeFault, read_log
from kneesea.runtime.log_compare import compare_logs
from kneesea.sim.epos_faults import SimFault

SRC = Path(__file__).resolve().parents[2] / "src"


@functools.cache
def design_file(tmp: str = "/tmp") -> Path:
    """The sampled H∞ design of spring 3 saved once (so each run loads it instead)."""
    import tempfile

    from kneesea.synthesis import save_design, synthesize_sampled

    path = Path(tempfile.mkdtemp(dir=tmp)) / "k3.json"
    save_design(synthesize_sampled(3), path)
    return path


def test_faults_lists_every_injectable_name():
    result = CliRunner().invoke(build_app(), ["faults"])
    assert result.exit_code == 0
    names = {line.split()[0] for line in result.output.splitlines() if line.strip()}
    expected = {f.value for f in SimFault} | {f.value for f in RuntimeFault}
    expected |= {"host-kill", "bus-unplug", "overspeed", "hyperextension"}
    assert names == expected == set(FAULTS)
    assert all(FAULTS[n].description for n in names)


def test_injection_parsing_names_what_is_wrong():
    assert parse_injection("estop@10") == ("estop", 10.0)
    for bad, why in [
        ("estop", "NAME@SECONDS"),
        ("warp@3", "unknown fault"),
        ("estop@x", "seconds"),
    ]:
        with pytest.raises(ValueError, match=why):
            parse_injection(bad)
    result = CliRunner().invoke(build_app(), ["run", "--inject", "warp@3"])
    assert result.exit_code != 0 and "unknown fault" in result.output


def test_execute_run_on_the_sim_backend_calibrates_walks_and_logs(tmp_path):
    """Lock-step sim over CANopen: calibration, variable impedance while walking, an e-stop."""
    log = tmp_path / "log"
    opts = RunOptions(
        mode=ModeChoice.VARIABLE_IMPEDANCE,
        duration_s=6.0,
        log=log,
        design=design_file(),
        injections=(("estop", 5.5),),
    )
    lines: list[str] = []
    report = execute_run(opts, lock_step=True, echo=lines.append)
    r = report.result
    assert r.calibration is not None and r.stopped_by == "duration"
    assert [x.value for x in r.latched] == ["estop"]
    df = read_log(log)
    assert r.cycles == 1200
    stop_rows = df.iloc[r.cycles :]  # the stop sequence: zero set-point, quick stop, disable
    assert len(stop_rows) >= 2 and (stop_rows.motor_velocity_cmd_rad_s == 0.0).all()
    assert "stop: zero set-point and quick stop sent" in stop_rows.events.iloc[0]
    assert (
        "stop: disable sent" in "|".join(df.events)
        and "stop: drive reports disabled" in df.events.iloc[-1]
        and df.drive_state.iloc[-1] == "disabled"
    )
    assert report.exit_code == 3 and "safe stop (estop) at t = 5.500 s" in report.final_line()
    assert {"calibration", "variable-impedance"} <= set(df["mode"])
    assert {"stance", "swing"} <= set(df.phase)
    assert any("inject" in x for x in lines) and any("calibrated" in x for x in lines)
    summary = CliRunner().invoke(build_app(), ["log", "summary", str(log)])
    assert summary.exit_code == 0
    assert "variable-impedance" in summary.output and "estop" in summary.output
    assert "lateness" in summary.output


def test_two_lock_step_runs_log_the_same_numbers_bit_for_bit(tmp_path):
    """Lock-step is deterministic: the same options twice give the same log (but the wall-clock
    columns), sample times included (the simulated clock waits for the bus to settle)."""
    logs = [tmp_path / "a", tmp_path / "b"]
    for log in logs:
        opts = RunOptions(
            mode=ModeChoice.ZERO_TORQUE, duration_s=0.3, log=log, design=design_file()
        )
        execute_run(opts, lock_step=True, echo=lambda _: None)
    first, second = (read_log(log) for log in logs)
    assert len(first) > 60
    found = compare_logs(first, second)
    assert found.identical, str(found)
    cycles = first[first["mode"] == "calibration"]
    period = 1.0 / RunOptions().rate_hz
    # Pipelined (the default cycle mode): each sample is dated at its SYNC, sent at the end of
    # the cycle before (at its start, in simulated time); the first cycle sends its own.
    assert cycles.sample_time_s.iloc[0] == cycles.t_s.iloc[0]
    late = cycles.iloc[1:]
    assert np.allclose(late.t_s - late.sample_time_s, period, rtol=0.0, atol=1e-9)


def test_stop_token_before_and_after_the_runtime_exists():
    class Fake:
        def __init__(self):
            self.stopped = 0
            self.causes: list[str] = []

        def request_stop(self, *, cause=None, detail=""):
            self.stopped += 1
            self.causes.append(detail)

    t = StopToken()
    t.request()
    f = Fake()
    t.bind(f)  # type: ignore[arg-type]
    assert f.stopped == 1
    t.request()
    assert f.stopped == 2
    from kneesea.runtime import StopCause

    t.request(StopCause.HOST_FAILURE, "SIGTERM received")
    assert f.stopped == 3 and f.causes[-1] == "SIGTERM received"


def test_log_summary_of_a_missing_path():
    result = CliRunner().invoke(build_app(), ["log", "summary", "/nonexistent/log"])
    assert result.exit_code != 0


@pytest.mark.slow
def test_sigterm_stops_a_real_time_run_and_the_log_records_the_stop(tmp_path):
    """A real-time ``kneesea run`` in a child process, SIGTERM: a host failure (exit 4); the
    drive is stopped and disabled, and the log's last rows say so. SIGINT and SIGHUP
    (SIGTERM's path) are shown on the simulated clock below, without a child process (each
    child is two interpreters: the run and its simulated node)."""
    log = tmp_path / "log"
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    cmd = [sys.executable, "-m", "kneesea", "run", "--backend", "sim", "--duration", "60"]
    cmd += ["--log", str(log), "--design", str(design_file())]
    with subprocess.Popen(
        cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    ) as p:
        try:
            deadline = time.monotonic() + 60
            while not (log / "part-000000.parquet").exists() and time.monotonic() < deadline:
                time.sleep(0.2)
            time.sleep(1.0)
            p.send_signal(signal.SIGTERM)
            out, _ = p.communicate(timeout=60)
        finally:
            if p.poll() is None:
                p.kill()
    last = out.strip().splitlines()[-1]
    assert p.returncode == 4, out
    assert last.startswith("error: host failure at t = ") and "SIGTERM received" in last
    df = read_log(log)  # closed cleanly: every row up to the stop is there
    assert df.t_s.iloc[-1] < 30.0 and (df.cycle.diff().dropna() >= 1).all()
    assert (
        "stop: disable sent" in "|".join(df.events)
        and "stop: drive reports disabled" in df.events.iloc[-1]
        and df.drive_state.iloc[-1] == "disabled"
    )
    assert df.motor_velocity_cmd_rad_s.iloc[-1] == 0.0
    assert "failed" not in "|".join(df.events)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGHUP])
def test_a_signal_during_a_run_on_the_simulated_clock_stops_the_drive(tmp_path, monkeypatch, sig):
    """``kneesea run`` on the simulated clock, the signal delivered to this process once the
    calibration is done, to the handler ``run`` installs. SIGINT: a clean stop by the operator
    (exit 0). SIGHUP: a host failure (exit 4), the last line names the signal. Either way the
    drive is stopped and disabled first. (The child-process test above shows the real
    delivery to a real-time run, with SIGTERM; SIGHUP takes SIGTERM's path.)"""
    import kneesea.app.run_backend as run_backend

    real = run_backend.execute_run

    def signal_after_calibration(opts, *, echo, **kw):
        sent: list[str] = []

        def echo_then_signal(line: str) -> None:
            echo(line)
            if "calibrated" in line and not sent:
                sent.append(line)
                os.kill(os.getpid(), sig)

        return real(opts, lock_step=True, echo=echo_then_signal, **kw)

    monkeypatch.setattr(run_backend, "execute_run", signal_after_calibration)
    log = tmp_path / "log"
    argv = ["run", "--duration", "30", "--design", str(design_file()), "--log", str(log)]
    result = CliRunner().invoke(build_app(), argv)
    last = result.output.strip().splitlines()[-1]
    df = read_log(log)
    if sig == signal.SIGINT:
        assert result.exit_code == 0, result.output
        assert "Ctrl-C: stopping safely at the next cycle" in result.output
        assert "ended by operator" in result.output and last.endswith("clean stop (exit 0)")
        assert (df.verdict == "ok").all()
    else:
        assert result.exit_code == 4, result.output
        assert "SIGHUP: stopping the drive at the next cycle" in result.output
        assert last.startswith("error: host failure at t = ") and "SIGHUP received" in last
        assert df.reasons.iloc[-1] == "host-failure"
    assert df.t_s.iloc[-1] < 10.0
    assert "stop: disable sent" in "|".join(df.events)
    assert "stop: drive reports disabled" in df.events.iloc[-1]
    assert df.drive_state.iloc[-1] == "disabled" and df.motor_velocity_cmd_rad_s.iloc[-1] == 0.0


@pytest.mark.slow
def test_sixty_seconds_at_200_hz_on_the_sim_backend_simulated_clock(tmp_path):
    """The 60 s run at 200 Hz over CANopen to the simulated EPOS, on simulated time (lock-step;
    the real-time run is in docs/runtime.md): calibration, then variable impedance while the
    person walks; no stop; every cycle logged with its timing."""
    from kneesea.runtime.summary import summarize_log

    log = tmp_path / "log"
    opts = RunOptions(
        mode=ModeChoice.VARIABLE_IMPEDANCE, duration_s=60.0, log=log, design=design_file()
    )
    report = execute_run(opts, lock_step=True, echo=lambda _: None)
    assert report.result.latched == () and report.result.cycles == 12_000
    s = summarize_log(log)
    assert s.cycles == 12_000 and s.duration_s == pytest.approx(60.0, abs=0.006)
    rows = len(read_log(log))  # the loop's cycles, then the stop sequence's rows
    assert s.timing.overruns == 0 and s.verdicts == {"ok": rows} and rows > 12_000
    assert [m.mode for m in s.modes] == ["calibration", "variable-impedance", "idle"]


def test_host_side_faults_through_the_simulated_node_on_the_simulated_clock(tmp_path):
    """``torque-spike`` and ``overruns`` injected into a run over CANopen to the simulated EPOS,
    on the simulated clock (lock-step; an injected overrun lengthens the cycle in simulated
    time): the spike never leaves the host above the torque limit or faster than the slew
    limit, and the repeated overruns latch the first stop within their 1 s. On real time the
    same run would depend on the machine's load (issue 11 item 6); its timing is measured by
    ``make bench`` and ``bench/soak.py`` instead."""
    import numpy as np

    from kneesea.safety import SafetyLimits

    lim = SafetyLimits()
    log = tmp_path / "log"
    opts = RunOptions(
        mode=ModeChoice.TORQUE,
        duration_s=6.0,
        log=log,
        design=design_file(),
        injections=(("torque-spike", 3.5), ("overruns", 4.0)),
    )
    report = execute_run(opts, lock_step=True, echo=lambda _: None)
    df = read_log(log)
    stops = df[df.verdict == "safe-stop"]
    spike = df[(df.t_s >= 3.5) & (df.t_s < 3.6)]
    assert len(spike) and (spike.torque_request_nm > 50.0).all()  # the mode asked for 100 N m …
    sent = df.torque_setpoint_nm.to_numpy()
    assert np.nanmax(np.abs(sent)) <= lim.torque_limit_nm + 1e-9  # … never sent above 15 N m
    dt = np.diff(df.t_s.to_numpy())
    slew = np.abs(np.diff(sent)) / np.maximum(dt, 1e-9)
    ok = np.isfinite(slew) & (df.t_s.to_numpy()[1:] < 4.0)
    assert np.max(slew[ok]) <= lim.torque_slew_nm_per_s * 1.0001
    first_t, first = stops.t_s.iloc[0], stops.reasons.iloc[0]
    assert report.result.latched and "overruns" in first, first
    assert 4.0 <= first_t <= 5.0


def test_exit_code_and_last_line_of_a_latched_stop(tmp_path, monkeypatch):
    """``kneesea run`` on the simulated clock: an e-stop → exit 3, and the last line names the
    stop, its reason and its time; ``--help`` documents the codes."""
    import kneesea.app.run_backend as run_backend

    monkeypatch.setattr(
        run_backend, "execute_run", functools.partial(run_backend.execute_run, lock_step=True)
    )
    argv = ["run", "--duration", "3", "--inject", "estop@2.5", "--design", str(design_file())]
    argv += ["--log", str(tmp_path / "log")]
    result = CliRunner().invoke(build_app(), argv)
    assert result.exit_code == 3, result.output
    last = result.output.strip().splitlines()[-1]
    assert last.startswith("safe stop (estop) at t = 2.500 s") and last.endswith("(exit 3)")
    df = read_log(tmp_path / "log")
    assert any("inject estop" in e for e in df.events)
    again = CliRunner().invoke(build_app(), argv)  # the path holds a log now: refused
    assert again.exit_code == 2 and "holds a log already" in again.output
    helptext = CliRunner().invoke(build_app(), ["run", "--help"]).output
    assert all(f" {c} " in " ".join(helptext.split()) for c in ("0", "2", "3", "4"))
    assert "host failure" in " ".join(helptext.split())
