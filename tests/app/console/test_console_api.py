"""The console's HTTP API and security model, end to end: the server in its own process, the
feed and the command bridge, over a runtime on simulated time (every check is on logged
cycles and acknowledgements)."""

from __future__ import annotations

import contextlib
import json
import socket

import httpx
import pytest
import websockets.sync.client
from console_rig import console_rig, wait_for

from kneesea.app.console import ConsoleError, ConsoleOptions
from kneesea.app.console.process import start_console
from kneesea.app.console.security import Security
from kneesea.app.run_backend import MODE_PARAMETERS


def _changed_nothing(cr, n_before: int) -> None:
    """No operator event, no e-stop, no mode change in the cycles since ``n_before``."""
    wait_for(lambda: len(cr.rows.rows) > n_before + 20, "more cycles")
    since = cr.rows.rows[n_before:]
    assert not any(r["events"] for r in since), [r["events"] for r in since if r["events"]]
    assert not any(r["estop"] for r in since)
    assert len({r["mode"] for r in since}) == 1


def test_refused_commands_change_nothing_and_say_why(tmp_path):
    with contextlib.ExitStack() as stack, console_rig(tmp_path, calibrate=False, walk=False) as cr:
        c = stack.enter_context(httpx.Client(base_url=cr.console.url, timeout=30))
        wait_for(lambda: c.get("/api/info").json()["modes"], "the bridge's info")
        n = len(cr.rows.rows)
        refused = [
            (c.post("/api/estop"), 401, "token"),
            (c.post("/api/estop", headers={"Authorization": "Bearer wrong"}), 401, "token"),
            (c.post("/api/estop", headers={"Authorization": cr.console.token}), 401, "Bearer"),
            (
                c.post("/api/estop", headers={**cr.headers(), "Origin": "http://evil.example"}),
                403,
                "cross-origin",
            ),
            (
                c.post(
                    "/api/estop",
                    headers={**cr.headers(), "Origin": f"http://127.0.0.1:{cr.console.port + 1}"},
                ),
                403,
                "cross-origin",
            ),
            (
                c.post("/api/estop", headers={**cr.headers(), "Sec-Fetch-Site": "cross-site"}),
                403,
                "cross-origin",
            ),
            (c.post("/api/estop", headers={**cr.headers(), "Host": "evil.example"}), 400, "host"),
            (
                c.post(
                    "/api/estop",
                    headers=cr.headers(),
                    content=b"pressed=1",
                ),
                415,
                "application/json",
            ),
            (
                c.post(
                    "/api/estop",
                    headers={**cr.headers(), "Content-Type": "application/json"},
                    content=b"{oops",
                ),
                400,
                "not JSON",
            ),
            (
                c.post("/api/estop", headers=cr.headers(), json={"pressed": "yes"}),
                400,
                "pressed = 'yes'",
            ),
            (
                c.post("/api/estop", headers=cr.headers(), json={"presed": True}),
                400,
                "unknown field 'presed'",
            ),
            (c.post("/api/estop", headers=cr.headers(), json=[1]), 400, "JSON object"),
            (
                c.post("/api/mode", headers=cr.headers(), json={"mode": "warp"}),
                400,
                "mode = 'warp' is not allowed",
            ),
            (
                c.post(
                    "/api/mode", headers=cr.headers(), json={"mode": "impedance", "stiffness": -3}
                ),
                400,
                "stiffness_nm_per_rad = -3.0",
            ),
            (
                c.post("/api/mode", headers=cr.headers(), json={"mode": "impedance", "torque": 3}),
                400,
                "does not apply",
            ),
            (
                c.post("/api/mode", headers=cr.headers(), json={"mode": "torque", "torque": "3"}),
                400,
                "must be a number",
            ),
            # Valid values, but not now: no calibration yet, nothing latched.
            (
                c.post("/api/mode", headers=cr.headers(), json={"mode": "impedance"}),
                409,
                "calibration",
            ),
            (
                c.post("/api/restart", headers=cr.headers(), json={"confirm": True}),
                409,
                "no safe stop is latched",
            ),
            (c.post("/api/restart", headers=cr.headers(), json={}), 400, '"confirm": true'),
            (c.post("/api/warp", headers=cr.headers()), 404, ""),
        ]
        for response, status, words in refused:
            assert response.status_code == status, (response.request.url, response.text)
            if status != 404:
                body = (
                    response.json()
                    if status != 400 or "host" not in words
                    else {"error": response.text}
                )
                assert words.lower() in body["error"].lower(), body
        assert refused[0][0].headers["www-authenticate"].startswith("Bearer")
        _changed_nothing(cr, n)
        assert len(cr.runtime.requests) == 0
        # Viewing is open on loopback; the state says who is connected and what is running.
        state = c.get("/api/state").json()
        assert state["running"] and state["cycle"]["mode"] == "idle"
        info = c.get("/api/info").json()
        assert set(info["modes"]) == {m.value for m in MODE_PARAMETERS}
        assert [p["name"] for p in info["modes"]["variable-impedance"]] == list(
            MODE_PARAMETERS[next(m for m in MODE_PARAMETERS if m.value == "variable-impedance")]
        )
        # A websocket from another site's page is refused; the console's own is served.
        url = f"ws://127.0.0.1:{cr.console.port}/ws"
        with pytest.raises(websockets.exceptions.InvalidStatus):
            websockets.sync.client.connect(url, origin="http://evil.example", open_timeout=10)
        with websockets.sync.client.connect(url, origin=cr.console.url.rstrip("/")) as ws:
            assert json.loads(ws.recv(timeout=10))["type"] == "hello"
        # The calibration started from the console (the leg hangs still): idle and
        # calibrated after it, then a torque mode is accepted.
        auth = cr.headers()
        r = c.post("/api/calibrate", headers=auth)
        assert r.status_code == 200 and "calibration start" in r.json()["row"]["events"]
        assert c.post("/api/calibrate", headers=auth).status_code == 409  # it is running
        n = len(cr.rows.rows)
        wait_for(lambda: cr.runtime.calibrated, "the calibration")
        assert any("calibration done" in r["events"] for r in cr.rows.rows[n:])
        wait_for(lambda: cr.rows.rows[-1]["mode"] == "idle", "idle after it")
        r = c.post("/api/mode", headers=auth, json={"mode": "torque", "torque": 1.5})
        assert r.status_code == 200, r.text
        wait_for(lambda: cr.rows.rows[-1]["torque_request_nm"] == 1.5, "the torque mode")


def test_estop_latches_in_the_next_cycle_and_restart_needs_its_release(tmp_path):
    with contextlib.ExitStack() as stack, console_rig(tmp_path, walk=False, pace=0.25) as cr:
        c = stack.enter_context(
            httpx.Client(base_url=cr.console.url, timeout=30, headers=cr.headers())
        )
        wait_for(
            lambda: cr.runtime.calibrated and cr.rows.rows[-1]["mode"] == "zero-torque",
            "zero torque",
        )
        r = c.post("/api/estop", json={"pressed": True})
        assert r.status_code == 200, r.text
        ack = r.json()
        assert ack["on_time"] and ack["kind"] == "estop"
        took = cr.row_at(ack["cycle"])
        assert took["verdict"] == "safe-stop" and took["reasons"] == "estop"
        assert "estop pressed" in took["events"] and took["estop"]
        later = [r for r in cr.rows.rows if r["cycle"] > ack["received_after_cycle"]]
        assert later[0]["cycle"] == ack["cycle"]
        assert ack["row"]["verdict"] == "safe-stop"
        # While latched: no mode, no calibration; restart refused while the e-stop is pressed.
        assert c.post("/api/mode", json={"mode": "impedance"}).status_code == 409
        assert c.post("/api/calibrate").status_code == 409
        r = c.post("/api/restart", json={"confirm": True})
        assert r.status_code == 409 and "emergency stop still pressed" in r.json()["error"]
        wait_for(lambda: c.get("/api/state").json()["totals"]["restart"], "the pre-check")
        assert c.get("/api/state").json()["totals"]["restart"] == "emergency stop still pressed"
        assert c.post("/api/estop", json={"pressed": False}).status_code == 200
        wait_for(lambda: c.get("/api/state").json()["totals"]["restart"] == "", "the release")
        r = c.post("/api/restart", json={"confirm": True})
        assert r.status_code == 200, r.text
        assert r.json()["after"]["verdict"] == "ok"
        wait_for(lambda: cr.rows.rows[-1]["mode"] == "zero-torque", "zero torque again")
        assert c.post("/api/mode", json={"mode": "impedance", "stiffness": 12}).status_code == 200
        wait_for(lambda: cr.rows.rows[-1]["stiffness_nm_per_rad"] == 12.0, "the new mode")


def test_console_listens_on_loopback_only_unless_told(tmp_path):
    with pytest.raises(ConsoleError, match="--allow-remote"):
        ConsoleOptions(host="0.0.0.0")
    with pytest.raises(ConsoleError, match=r"\[0, 65535\]"):
        ConsoleOptions(port=70000)
    assert ConsoleOptions(host="::1").loopback and ConsoleOptions(host="127.0.0.2").loopback
    assert not ConsoleOptions(host="0.0.0.0", allow_remote=True).loopback
    # Bound to every address, the console answers any Host, but only its own origin.
    wild = Security(token="t", hosts=("*",), port=8765, reads_need_token=True)
    assert wild.origin_ok("http://10.1.2.3:8765", "10.1.2.3:8765")
    assert not wild.origin_ok("http://evil.example:8765", "10.1.2.3:8765")
    assert not wild.origin_ok("null", "10.1.2.3:8765")
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen(1)
    try:
        with pytest.raises(ConsoleError, match="cannot listen"):
            start_console(ConsoleOptions(port=busy.getsockname()[1]), rate_hz=200.0)
    finally:
        busy.close()


def test_the_server_ends_when_its_control_process_is_gone():
    """As after ``kill -9`` of the control process: its ends of the feed and of the command
    socket close without a word (the kernel closes them), and the server exits by itself."""
    served = start_console(ConsoleOptions(port=0), rate_hz=200.0, echo=lambda s: None)
    served.feed.close()
    served.commands.close()
    assert served.proc.wait(timeout=60) == 0


def test_off_loopback_viewing_needs_the_token_too():
    lines: list[str] = []
    opts = ConsoleOptions(host="0.0.0.0", port=0, allow_remote=True)
    served = start_console(opts, rate_hz=200.0, echo=lines.append)
    try:
        assert lines[0].startswith("WARNING: the console listens on 0.0.0.0")
        url = f"http://127.0.0.1:{served.port}"
        with httpx.Client(base_url=url, timeout=30) as c:
            assert c.get("/api/state").status_code == 401
            auth = {"Authorization": f"Bearer {served.token}"}
            assert c.get("/api/state", headers=auth).status_code == 200
            assert c.get("/").status_code == 200  # the page itself holds no data
        with websockets.sync.client.connect(f"ws://127.0.0.1:{served.port}/ws") as ws:
            ws.send(json.dumps({"type": "auth", "token": "wrong"}))
            with pytest.raises(websockets.exceptions.ConnectionClosed):
                ws.recv(timeout=10)
        with websockets.sync.client.connect(f"ws://127.0.0.1:{served.port}/ws") as ws:
            ws.send(json.dumps({"type": "auth", "token": served.token}))
            assert json.loads(ws.recv(timeout=10))["type"] == "hello"
    finally:
        served.close()


def test_a_refused_restart_is_answered_with_the_runtimes_reason():
    """The console's answer to a restart the runtime refused after the drive's reset quotes
    the refusal the runtime logged in the next row (e.g. a drive state it does not know)."""
    from kneesea.app.console.server import _judge

    refused = "restart refused: drive state 39 is no known state"
    after = {"verdict": "safe-stop", "events": f"x|{refused}", "drive_state": "enabled"}
    code, answer = _judge("restart", {"row": {"events": "restart requested"}, "after": after})
    assert code == 409 and not answer["ok"]
    assert answer["error"] == "restart: refused: drive state 39 is no known state"
    code, answer = _judge("restart", {"row": {}, "after": {**after, "events": ""}})
    assert code == 409 and answer["error"].startswith("restart: refused by the supervisor")
