"""Failures of the host are stops too (issue 11, item 4), and every run says how it ended
(item 5): on the fake drive and the simulated clock, deterministic.

A host failure — the log cannot be written, an exception in the loop, SIGTERM/SIGHUP (a stop
request with cause ``HOST_FAILURE``) — latches a ``host-failure`` stop; the zero set-point
and the quick stop go to the drive before anything else, the caller's ``stop()`` disables it
once at rest, and the log's last rows record each step.
"""

from __future__ import annotations

import pytest
from fake_rig import ListSink, make_rig

from kneesea.app.errors import ExitCode
from kneesea.app.run_backend import RunReport, run_exit_code
from kneesea.model.validation import InputError
from kneesea.runtime import StopCause, Zeros, ZeroTorqueMode
from kneesea.safety import Reason


class FailingSink(ListSink):
    """A log that fails (disk full) at its ``fail_at``-th row."""

    def __init__(self, fail_at: int) -> None:
        super().__init__()
        self.fail_at = fail_at

    def append(self, row: dict) -> None:
        if len(self.rows) >= self.fail_at:
            raise RuntimeError("telemetry writer failed: OSError(28, 'No space left on device')")
        super().append(row)


def _stop_calls(rig, after_s: float) -> list[str]:
    return [what for t, what in rig.drive.calls if t >= after_s - 1e-9 and what != "read_feedback"]


def test_a_log_that_cannot_be_written_stops_the_drive_first():
    rig = make_rig(walk=False, zeros=Zeros(referenced=True))
    rig.runtime.telemetry = sink = FailingSink(fail_at=100)
    result = rig.runtime.run(2.0, mode=ZeroTorqueMode())
    t_fail = result.latched_time_s
    assert result.stopped_by is StopCause.HOST_FAILURE
    assert result.latched == (Reason.HOST_FAILURE,)
    assert "No space left on device" in result.host_failure
    assert result.cycles == 100 and t_fail == pytest.approx(100 * 0.005, abs=0.006)
    # First the zero set-point and the quick stop, at once; the disable follows in stop().
    assert _stop_calls(rig, t_fail)[-2:] == ["send_velocity", "quick_stop"]
    assert rig.drive.cmd == 0.0
    rig.runtime.stop()
    assert _stop_calls(rig, t_fail)[-1] == "disable"
    assert len(sink.rows) == 100  # the log is what failed: nothing more could be recorded
    assert any("stop rows not logged" in text for _, text in rig.runtime._events)
    assert run_exit_code(result) is ExitCode.HOST_FAILURE


def test_an_exception_in_the_loop_stops_the_drive_and_the_log_records_the_stop():
    rig = make_rig(walk=False, zeros=Zeros(referenced=True))

    def boom(rt):
        raise ZeroDivisionError("a defect in a mode")

    rig.runtime.at(0.5, boom)
    result = rig.runtime.run(2.0, mode=ZeroTorqueMode())
    assert result.stopped_by is StopCause.HOST_FAILURE
    assert result.host_failure == "ZeroDivisionError: a defect in a mode"
    assert _stop_calls(rig, 0.5)[-2:] == ["send_velocity", "quick_stop"]
    rig.runtime.stop()
    df = rig.sink.frame()
    stop_rows = df.iloc[result.cycles :]
    assert len(stop_rows) >= 2
    assert "host failure: ZeroDivisionError: a defect in a mode" in stop_rows.events.iloc[0]
    assert "stop: zero set-point and quick stop sent" in stop_rows.events.iloc[0]
    assert (
        "stop: disable sent" in "|".join(df.events)
        and "stop: drive reports disabled" in df.events.iloc[-1]
    )
    assert (stop_rows.verdict == "safe-stop").all() and (stop_rows.reasons == "host-failure").all()
    assert df.drive_state.iloc[-1] == "disabled"
    assert (stop_rows.motor_velocity_cmd_rad_s == 0.0).all()
    assert list(df.cycle) == list(range(len(df)))  # the stop rows continue the numbering


def test_sigterm_is_a_host_failure_and_sigint_a_clean_stop():
    for cause, detail, code in (
        (StopCause.HOST_FAILURE, "SIGTERM received", ExitCode.HOST_FAILURE),
        (StopCause.OPERATOR, "", ExitCode.OK),
    ):
        rig = make_rig(walk=False, zeros=Zeros(referenced=True))
        rig.runtime.at(0.3, lambda rt, c=cause, d=detail: rt.request_stop(cause=c, detail=d))
        result = rig.runtime.run(2.0, mode=ZeroTorqueMode())
        rig.runtime.stop()
        df = rig.sink.frame()
        assert result.stopped_by is cause and run_exit_code(result) is code
        assert (
            df.drive_state.iloc[-1] == "disabled"
            and "stop: disable sent" in "|".join(df.events)
            and "stop: drive reports disabled" in df.events.iloc[-1]
        )
        report = RunReport(result, "pi", None, ())
        line = report.final_line()
        if cause is StopCause.HOST_FAILURE:
            assert result.latched == (Reason.HOST_FAILURE,)
            assert line.startswith("host failure at t = 0.3") and "SIGTERM received" in line
            assert line.endswith("(exit 4)")
        else:
            assert result.latched == () and line == "stopped: operator stop, clean stop (exit 0)"
            assert (df.reasons.iloc[result.cycles :] == "operator-stop").all()
            assert (df.verdict.iloc[result.cycles :] == "ok").all()


@pytest.mark.parametrize(("late_reads", "confirmed"), [(2, True), (1000, False)])
def test_the_stop_reads_the_drive_until_it_reports_disabled(late_reads, confirmed):
    """A sample taken before the drive acted on the disable still shows the quick stop (over
    CANopen on a loaded host): the stop reads on, once per period, until the drive reports
    disabled — or records, after 0.1 s, that it did not."""
    from kneesea.hal import DriveState

    rig = make_rig(walk=False, zeros=Zeros(referenced=True))
    result = rig.runtime.run(0.5, mode=ZeroTorqueMode())
    drive = rig.drive
    real_read, real_disable = drive.read_feedback, drive.disable
    stale = {"left": 0}

    def disable():
        real_disable()
        stale["left"] = late_reads

    def read_feedback():
        fb = real_read()
        if stale["left"] > 0:
            stale["left"] -= 1
            return fb._replace(state=DriveState.QUICK_STOP)
        return fb

    drive.disable, drive.read_feedback = disable, read_feedback
    t_disable = rig.clock.now_ns()
    rig.runtime.stop()
    df = rig.sink.frame().iloc[result.cycles :]
    sent = next(i for i, e in enumerate(df.events) if "stop: disable sent" in e)
    after = df.iloc[sent:]
    if confirmed:
        assert list(after.drive_state) == ["quick-stop", "quick-stop", "disabled"]
        assert "stop: drive reports disabled" in after.events.iloc[-1]
    else:
        assert (after.drive_state == "quick-stop").all()
        assert (
            "stop: drive still reports quick-stop 0.1 s after the disable" in after.events.iloc[-1]
        )
        assert len(after) == 21  # one read per 5 ms period over 0.1 s, and the last one
        assert rig.clock.now_ns() - t_disable <= 0.4e9


def test_refused_input_inside_the_loop_still_raises_after_the_stop():
    rig = make_rig(walk=False, zeros=Zeros(referenced=True))

    def refuse(rt):
        raise InputError("--stiffness", 1e9, "must lie in [0, 1000]")

    rig.runtime.at(0.2, refuse)
    with pytest.raises(InputError):
        rig.runtime.run(1.0, mode=ZeroTorqueMode())
    assert _stop_calls(rig, 0.2)[-2:] == ["send_velocity", "quick_stop"]
    assert rig.runtime.supervisor_state.latched == (Reason.HOST_FAILURE,)


def test_exit_codes_of_the_ways_a_run_ends():
    rig = make_rig(walk=False, zeros=Zeros(referenced=True))
    result = rig.runtime.run(0.2, mode=ZeroTorqueMode())
    assert run_exit_code(result) is ExitCode.OK
    rig.runtime.set_estop(True)
    result = rig.runtime.run(0.2)
    assert run_exit_code(result) is ExitCode.SAFE_STOP
    line = RunReport(result, "pi", None, ()).final_line()
    assert line.startswith("safe stop (estop) at t = 0.2") and line.endswith("(exit 3)")
    assert [int(c) for c in ExitCode] == [0, 1, 2, 3, 4]


def test_a_lost_link_is_logged_when_lost_and_when_restored_not_every_cycle():
    rig = make_rig(walk=False, zeros=Zeros(referenced=True))
    rig.runtime.at(0.2, lambda rt: setattr(rig.drive, "bus_unplugged", True))
    rig.runtime.at(0.4, lambda rt: setattr(rig.drive, "bus_unplugged", False))
    rig.runtime.run(0.6, mode=ZeroTorqueMode())
    events = [e for e in rig.sink.frame().events if e]
    lost = [e for e in events if "link lost" in e]
    assert len(lost) == 1 and sum("link restored" in e for e in events) == 1


def test_an_application_injection_is_an_event_of_the_log():
    rig = make_rig(walk=False, zeros=Zeros(referenced=True))
    rig.runtime.at(0.1, lambda rt: rt.note_event("inject overspeed: overspeed"))
    rig.runtime.run(0.2, mode=ZeroTorqueMode())
    df = rig.sink.frame()
    row = df[df.events.str.contains("inject overspeed")]
    assert len(row) == 1 and float(row.t_s.iloc[0]) == pytest.approx(0.1)


def test_log_summary_reports_the_timing_figures_the_run_printed():
    from kneesea.runtime import RuntimeFault
    from kneesea.runtime.summary import summarize_frame

    rig = make_rig(walk=False, zeros=Zeros(referenced=True))
    rig.runtime.at(0.5, lambda rt: rt.inject(RuntimeFault.OVERRUNS))  # 1.2 periods per cycle
    result = rig.runtime.run(2.0, mode=ZeroTorqueMode())
    rig.runtime.stop()
    summary = summarize_frame(rig.sink.frame(), 200.0)
    assert result.timing.skipped > 0 and result.timing.compute_s.max > 0
    assert summary.timing.lines() == result.timing.lines()
    assert summary.timing.cycles == result.cycles < len(rig.sink.rows)


def test_a_full_disk_under_kneesea_run_stops_the_drive_and_exits_4(tmp_path, monkeypatch):
    """The real writer on the lock-step simulated node: its 4th part fails with ENOSPC; the
    loop sees it at its next row, stops the drive (it ends disabled) and the run says so."""
    import errno
    import os

    from test_run_cli import design_file

    import kneesea.runtime.telemetry as telemetry
    from kneesea.app.run_backend import ModeChoice, RunOptions, execute_run

    real = telemetry.pq.write_table
    parts: list[str] = []

    def write_table(table, where, *args, **kw):
        if isinstance(where, os.PathLike) and ".part-" in os.fspath(where):
            parts.append(os.fspath(where))
            if len(parts) >= 4:
                raise OSError(errno.ENOSPC, "No space left on device")
        return real(table, where, *args, **kw)

    monkeypatch.setattr(telemetry.pq, "write_table", write_table)
    import kneesea.rig.session as sessions

    states: list[str] = []
    close = sessions.SimSession.close

    def close_and_look(self):
        states.append(self.node.device_state.name)  # the drive as the run leaves it
        close(self)

    monkeypatch.setattr(sessions.SimSession, "close", close_and_look)
    opts = RunOptions(mode=ModeChoice.ZERO_TORQUE, duration_s=3.0, log=tmp_path / "log")
    opts = RunOptions(**{**opts.__dict__, "design": design_file()})
    report = execute_run(opts, lock_step=True, echo=lambda _: None)
    r = report.result
    assert r.stopped_by is StopCause.HOST_FAILURE and r.latched == (Reason.HOST_FAILURE,)
    assert "No space left on device" in r.host_failure
    assert report.exit_code is ExitCode.HOST_FAILURE
    line = report.final_line()
    assert line.startswith("host failure at t = 0.") and line.endswith("(exit 4)")
    assert any(text.startswith("safe stop: host-failure") for _, text in r.events)
    assert states == ["SWITCH_ON_DISABLED"]  # stopped and disabled before the bus closed
    assert r.cycles < 3.0 * 200


def test_a_drive_in_fault_at_start_is_disabled_logged_and_named():
    """The drive refuses the enable (an EMCY latched before the run): the runtime sends the
    disable and nothing else, logs one row with the drive's word and raises DriveEnableError
    naming the refusal, the state and the fault."""
    from kneesea.hal import DriveEnableError, DriveState

    rig = make_rig(walk=False, zeros=Zeros(referenced=True))
    rig.drive.inject("emcy-overcurrent")
    with pytest.raises(DriveEnableError) as info:
        rig.runtime.run(1.0, mode=ZeroTorqueMode())
    err = info.value
    assert err.state is DriveState.FAULT and [f.name for f in err.faults] == ["over_current"]
    assert "drive in fault" in err.reason and "faults: over_current" in str(err)
    assert [what for _, what in rig.drive.calls] == ["enable", "disable", "read_feedback"]
    assert rig.drive.sent == [] and rig.drive.state is DriveState.FAULT
    (row,) = rig.sink.rows  # the log holds the refusal, nothing else
    assert row["motor_velocity_cmd_rad_s"] == 0.0 and row["drive_state"] == "fault"
    assert (row["verdict"], row["reasons"]) == ("safe-stop", "host-failure")
    assert rig.runtime.supervisor_state.latched == (Reason.HOST_FAILURE,)
    events = row["events"].split("|")
    assert events[0].startswith("start refused: ") and events[1:] == [
        "stop: disable sent",
        "stop: drive reports fault",
    ]
    rig.runtime.stop()  # the caller's stop: nothing more reaches the drive
    assert len(rig.drive.calls) == 3


def test_a_fault_reset_the_drive_refuses_is_a_refused_start():
    """``start(fault_reset=True)`` on a drive whose fault's cause is still there: the reset's
    refusal is the reason, the disable is sent and nothing is enabled."""
    from kneesea.hal import DriveCommandError, DriveEnableError, DriveState

    rig = make_rig(walk=False, zeros=Zeros(referenced=True))
    rig.drive.inject("emcy-overcurrent")

    def stays_in_fault() -> None:
        rig.drive._host("fault_reset")
        raise DriveCommandError("fault reset: the drive stays in FAULT")

    rig.drive.fault_reset = stays_in_fault
    with pytest.raises(DriveEnableError, match=r"fault reset refused: .* stays in FAULT") as info:
        rig.runtime.start(fault_reset=True)
    assert info.value.state is DriveState.FAULT
    assert [what for _, what in rig.drive.calls] == ["fault_reset", "disable", "read_feedback"]


def test_a_drive_that_never_reports_enabled_is_refused_after_the_timeout():
    from kneesea.hal import DriveEnableError, DriveState

    rig = make_rig(walk=False, zeros=Zeros(referenced=True))
    rig.drive.enable = lambda: rig.drive._host("enable")  # answers, stays disabled
    with pytest.raises(DriveEnableError, match=r"no clean enabled state within 1 s") as info:
        rig.runtime.start(timeout_s=1.0)
    assert info.value.state is DriveState.DISABLED and info.value.faults == ()
    assert rig.clock.now_ns() == pytest.approx(1e9, abs=6e6)  # simulated time only
    calls = [what for _, what in rig.drive.calls]
    assert calls[-2:] == ["disable", "read_feedback"] and rig.drive.sent == []
    assert set(calls[1:-2]) == {"read_feedback"} and len(rig.sink.rows) == 1


def test_a_refused_enable_is_one_line_and_exit_code_4():
    from kneesea.app.errors import error_line
    from kneesea.hal import DriveEnableError, DriveFault, DriveState

    lost = DriveFault(0x8130, "heartbeat_lost")
    line, code = error_line(DriveEnableError("cannot enable", DriveState.FAULT, (lost,)))
    assert code == ExitCode.HOST_FAILURE == 4
    assert line == (
        "drive failure at start: the drive did not enable: cannot enable (drive state fault, "
        "faults: heartbeat_lost); disable sent, no motion commanded; remove the fault's cause, "
        "then `kneesea run --fault-reset` resets the drive's fault before the enable (exit 4)"
    )
    # not in FAULT (e.g. no clean sample in time): nothing to reset, no such advice
    line, _ = error_line(DriveEnableError("no clean enabled state", DriveState.DISABLED))
    assert "--fault-reset" not in line and line.endswith("no motion commanded (exit 4)")


def _node_in_fault_at_start(monkeypatch):  # type: ignore[no-untyped-def]
    """``kneesea run``'s simulated EPOS (lock-step) faulted with heartbeat_lost before the
    enable — as when a stall of the host outlasted the node's heartbeat consumer; the
    sessions opened."""
    import functools

    import kneesea.app.run_backend as run_backend

    opened = []
    open_session = run_backend.open_sim_session

    def faulted_session(**kw):
        session = open_session(**kw)
        clock_s, drive = kw["clock_s"], session.drive
        drive.stop_heartbeat()  # the host falls silent for 0.3 s of node time
        for _ in range(60):
            drive.read_feedback()  # each SYNC moves the lock-step node one period on
        drive.resume_heartbeat()
        assert session.node.device_state.name == "FAULT" and clock_s() == 0.0
        opened.append(session)
        return session

    monkeypatch.setattr(run_backend, "open_sim_session", faulted_session)
    monkeypatch.setattr(
        run_backend, "execute_run", functools.partial(run_backend.execute_run, lock_step=True)
    )
    return opened


def test_kneesea_run_with_the_node_in_fault_at_start_exits_4_in_one_line(tmp_path, monkeypatch):
    """The node is in FAULT at the enable: ``kneesea run`` leaves the drive disabled, keeps
    the log and says so in one line on stderr — with what the operator can do (not the
    driver's advice to a caller of its API) — exit code 4."""
    from test_run_cli import design_file
    from typer.testing import CliRunner

    from kneesea.app.cli import build_app
    from kneesea.runtime import read_log

    opened = _node_in_fault_at_start(monkeypatch)
    log = tmp_path / "log"
    argv = ["run", "--duration", "3", "--design", str(design_file()), "--log", str(log)]
    result = CliRunner().invoke(build_app(), argv)
    assert result.exit_code == 4, result.output
    (line,) = result.stderr.splitlines()
    assert line.startswith("error: drive failure at start: the drive did not enable: ")
    assert "the drive is in FAULT (active EMCY: heartbeat_lost)" in line
    assert line.endswith(
        "(drive state fault, faults: heartbeat_lost); disable sent, no motion commanded; "
        "remove the fault's cause, then `kneesea run --fault-reset` resets the drive's fault "
        "before the enable (exit 4)"
    )
    assert "fault_reset()" not in line
    assert "Traceback" not in result.output and "internal error" not in result.output
    (session,) = opened
    assert session.node.velocity_setpoint_rpm == 0 and session.node.device_state.name == "FAULT"
    df = read_log(log)  # the log the run opened is complete: one row, the refusal
    assert len(df) == 1 and df.drive_state.iloc[0] == "fault"
    assert (df.verdict.iloc[0], df.reasons.iloc[0]) == ("safe-stop", "host-failure")
    assert df.events.iloc[0].startswith("start refused: cannot enable: the drive is in FAULT")


def test_kneesea_run_fault_reset_resets_the_drives_fault_and_runs(tmp_path, monkeypatch):
    """The same node in FAULT, its cause gone (the heartbeat is back): ``kneesea run
    --fault-reset`` resets the fault, enables and runs to its duration (exit 0); the log's
    first row says the fault was reset."""
    from test_run_cli import design_file
    from typer.testing import CliRunner

    from kneesea.app.cli import build_app
    from kneesea.runtime import read_log

    opened = _node_in_fault_at_start(monkeypatch)
    log = tmp_path / "log"
    argv = ["run", "--duration", "0.5", "--design", str(design_file()), "--log", str(log)]
    result = CliRunner().invoke(build_app(), [*argv, "--fault-reset"])
    assert result.exit_code == 0, result.output
    (session,) = opened
    assert session.node.device_state.name == "SWITCH_ON_DISABLED"  # stopped at the end
    df = read_log(log)
    assert (df.drive_state == "enabled").sum() >= 99  # 0.5 s at 200 Hz, then the stop
    assert df.events.iloc[0].split("|")[0] == "start: drive fault reset"


def test_a_drive_that_does_not_answer_when_connected_is_a_drive_failure(monkeypatch):
    """Connecting fails (the node is silent): one line naming the drive's error, exit 4 — no
    "internal error", no traceback; nothing was enabled."""
    from test_run_cli import design_file
    from typer.testing import CliRunner

    import kneesea.app.run_backend as run_backend
    from kneesea.app.cli import build_app
    from kneesea.hal import DriveUnavailableError

    def silent(**kw):
        raise DriveUnavailableError("SDO upload 0x6041:00: no answer from node 1 within 0.2 s")

    monkeypatch.setattr(run_backend, "open_sim_session", silent)
    argv = ["run", "--duration", "1", "--no-sim-process", "--design", str(design_file())]
    result = CliRunner().invoke(build_app(), argv)
    assert result.exit_code == 4, result.output
    assert result.stderr.splitlines() == [
        "error: drive failure (DriveUnavailableError: SDO upload 0x6041:00: no answer from "
        "node 1 within 0.2 s) (exit 4)"
    ]
