"""The issue's check, through ``execute_run`` (what ``kneesea run --console`` calls): the page is
served on localhost, commands without the token are refused, and an e-stop posted with the
token ends the run in a safe stop whose reason names it; the same run also streams to
Foxglove (``--foxglove``), whose client sees the stop. The sim backend runs in lock-step
on simulated time; and the command line refuses a console it must not open."""

from __future__ import annotations

import tempfile
import threading
from pathlib import Path

import httpx
import pytest
from console_rig import wait_for
from foxglove_client import FoxgloveClient
from typer.testing import CliRunner

from kneesea.app.channels import CYCLE_TOPIC, LOG_TOPIC
from kneesea.app.cli import build_app
from kneesea.app.console import ConsoleOptions
from kneesea.app.console.foxglove import FoxgloveOptions
from kneesea.app.errors import ExitCode
from kneesea.app.run_backend import ModeChoice, RunOptions, StopToken, execute_run
from kneesea.runtime import read_log
from kneesea.safety import Reason


@pytest.mark.slow
def test_a_run_with_the_console_ends_in_the_safe_stop_its_estop_asked_for(tmp_path):
    from kneesea.synthesis import save_design, synthesize_sampled

    design = save_design(synthesize_sampled(3), Path(tempfile.mkdtemp(dir=tmp_path)) / "k3.json")
    lines: list[str] = []
    stop = StopToken()
    opts = RunOptions(
        mode=ModeChoice.ZERO_TORQUE, duration_s=600.0, log=tmp_path / "log", design=design
    )
    report: dict = {}
    run = threading.Thread(
        target=lambda: report.update(
            r=execute_run(
                opts,
                stop=stop,
                lock_step=True,
                echo=lines.append,
                console=ConsoleOptions(port=0),
                foxglove=FoxgloveOptions(port=0),
            )
        )
    )
    run.start()
    fox = None
    try:
        fox_line = wait_for(
            lambda: next((x for x in lines if x.startswith("foxglove: ")), None), "Foxglove", 120
        )
        fox = FoxgloveClient(fox_line.split()[1])
        url_line = wait_for(
            lambda: next((x for x in lines if x.startswith("console: ")), None), "the console", 120
        )
        token = wait_for(
            lambda: next((x for x in lines if x.startswith("console token")), None), "the token"
        )
        token = token.rsplit(" ", 1)[-1]
        url = url_line.split(" ", 1)[1].split("#", 1)[0]
        assert url.startswith("http://127.0.0.1:")
        with httpx.Client(base_url=url, timeout=60) as c:
            page = c.get("/")
            assert page.status_code == 200 and "kneesea" in page.text
            assert c.get("/static/vendor/uplot/uPlot.iife.min.js").status_code == 200
            wait_for(lambda: c.get("/api/state").json()["cycle"], "the first cycles", 120)
            assert c.post("/api/estop").status_code == 401
            assert c.post("/api/estop", headers={"Authorization": "Bearer x"}).status_code == 401
            r = c.post("/api/estop", headers={"Authorization": f"Bearer {token}"})
            assert r.status_code == 200, r.text
            ack = r.json()
        assert ack["on_time"] and ack["row"]["reasons"] == "estop"
        # Foxglove's client sees the cycles up to the one that latched the stop.
        wait_for(
            lambda: any(m.body["cycle"] > ack["cycle"] for m in fox.topic(CYCLE_TOPIC)),
            "the stop on Foxglove",
        )
    finally:
        stop.request()
        run.join(timeout=120)
        if fox is not None:
            fox.close()
    result = report["r"].result
    assert result.latched == (Reason.ESTOP,) and result.stopped_by == "operator"
    # Contract 2: a latched safe stop is exit code 3, and the last line names the e-stop.
    assert report["r"].exit_code is ExitCode.SAFE_STOP
    assert (
        "safe stop (estop)" in report["r"].final_line() and "(exit 3)" in report["r"].final_line()
    )
    df = read_log(tmp_path / "log")
    refused = df[df["cycle"] <= ack["received_after_cycle"]]
    assert not refused["estop"].any() and (refused["verdict"] != "safe-stop").all()
    took = df[df["cycle"] == ack["cycle"]].iloc[0]
    assert took["verdict"] == "safe-stop" and took["reasons"] == "estop"
    live = {m.body["cycle"]: m.body for m in fox.topic(CYCLE_TOPIC)}
    # The feed drops cycles when its client falls behind (by design: the loop never waits for
    # it), so how many arrive depends on the machine's load; what arrives is the log's rows.
    assert live.keys() <= set(df["cycle"]) and max(live) > ack["cycle"]
    logged = df.drop_duplicates("cycle").set_index("cycle")
    assert all(body["t_s"] == pytest.approx(logged.t_s[c]) for c, body in live.items())
    if ack["cycle"] in live:  # unless the feed was full just then (dropped and counted)
        assert live[ack["cycle"]]["verdict"] == "safe-stop"
        assert "safe stop: estop" in [m.body["message"] for m in fox.topic(LOG_TOPIC)]


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--console", "--host", "0.0.0.0"], "--allow-remote"),
        (["--console", "--port", "70000"], "[0, 65535]"),
        (["--port", "9000"], "need --console"),
    ],
)
def test_the_command_line_refuses_a_console_it_must_not_open(args, words):
    result = CliRunner().invoke(build_app(), ["run", "--duration", "1", *args])
    assert result.exit_code == 2 and words in result.output
