"""Benchmark of the operator console: what it costs the control loop.

1. ``console.sink_append_us`` — wall time of the console's telemetry sink per cycle (pickle
   the console's columns, one non-blocking write to the feed pipe), against a drive-free row;
   the anchor is the 200 Hz period, so ``ratio`` is how many such appends fit in a period.
   ``foxglove.sink_append_us``: the same for the Foxglove stream's sink (every column).
2. ``console.lateness_p99_ms_3_browsers`` and ``console.skipped_fraction_3_browsers`` — the
   real-time loop (``execute_run``: the simulated EPOS in its own process over UDP-multicast
   CAN, 200 Hz, zero torque, 20 s) with the console serving **three connected headless
   browsers** (Debian's chromium, each drawing the live page) **and one frozen websocket
   client** (connected, never reads), against the same run without the console, alternated
   A B A B in one process; statistics over 8–20 s of each run (the browsers, started before
   the run, are connected by then: each record says when). The anchor is the run without
   the console, so ``ratio`` = without / with (1: the console costs nothing).
   ``…_frozen_client_only``: the console with the frozen client and no browser, which
   separates what the server costs from what three chromium renderers on the same two cores
   cost. The browsers
   run in a helper process (Playwright), the server in its own: only the sink and the
   sleeping command thread are in the control process.
3. ``foxglove.lateness_p99_ms_2_clients`` and ``foxglove.skipped_fraction_2_clients`` — the
   same run with ``--foxglove`` (no console) and two Foxglove-protocol clients in a helper
   process, one reading everything, one subscribed and never reading again; anchor and
   ratio as in 2.

Timing figures depend on the machine's load, which each record carries (``load``).
"""

from __future__ import annotations

import math
import os
import pickle
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from run import median_time, record

from kneesea.app.console.feed import FeedWriter
from kneesea.app.console.foxglove import FoxgloveSink
from kneesea.app.console.sink import ConsoleSink
from kneesea.runtime import COLUMNS

__all__ = ["run"]

CHROMIUM = "/usr/bin/chromium"
RUN_S = 20.0
WINDOW_S = (8.0, 20.0)  # statistics over this part of each run (the browsers are connected)

_BROWSERS = r"""
import json, socket, sys, tempfile, time, urllib.request
from playwright.sync_api import sync_playwright
url, n, port = sys.argv[1], int(sys.argv[2]), int(sys.argv[4])
flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
with sync_playwright() as p:
    ctxs = [p.chromium.launch_persistent_context(tempfile.mkdtemp(), executable_path=sys.argv[3],
            args=flags, headless=True) for _ in range(n)]
    pages = [c.new_page() for c in ctxs]
    for page in pages:  # launched before the run; each waits for the console to appear
        while True:
            try:
                page.goto(url)
                break
            except Exception:
                time.sleep(0.2)
    for page in pages:
        page.wait_for_function("window.kneesea && window.kneesea.draws > 2", timeout=120000)
    # And one websocket client that never reads what it is sent.
    frozen = socket.create_connection(("127.0.0.1", port))
    frozen.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    frozen.sendall(b"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:%d\r\nUpgrade: websocket\r\n"
                   b"Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                   b"Sec-WebSocket-Version: 13\r\n\r\n" % port)
    state = json.load(urllib.request.urlopen(url + "api/state"))
    print("connected", state["cycle"]["t_s"], flush=True)
    while True:
        time.sleep(0.5)
"""


def _sink_record(name: str, make_sink) -> dict:
    r, w = os.pipe()
    sink = make_sink(FeedWriter(w))
    row = {c.name: (0.1 if c.type.id == 12 else 1) for c in COLUMNS}
    row.update(mode="variable-impedance", verdict="ok", phase="stance", events="")

    def drain() -> None:  # a reader that keeps up (blocking reads until end of file)
        while os.read(r, 1 << 16):
            pass

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    n = 2000
    t = median_time(lambda: [sink.append(row) for _ in range(n)], repeat=9) / n
    pickled = len(pickle.dumps(tuple(row.values())))
    dropped = sink.feed.dropped
    sink.feed.close()
    reader.join()
    os.close(r)
    rec = record(name, t * 1e6, "us", 5000.0)
    rec.update(row_bytes=pickled, dropped=dropped, appended=9 * n, load=os.getloadavg()[0])
    return rec


def _sink_records() -> list[dict]:
    """The console's sink and the Foxglove stream's (``kneesea run --foxglove``) per cycle."""
    return [
        _sink_record("console.sink_append_us", ConsoleSink),
        _sink_record("foxglove.sink_append_us", FoxgloveSink),
    ]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


_FOXGLOVE_CLIENTS = r"""
import json, sys, threading, time
from websockets.sync.client import connect
url = sys.argv[1]

def client(reads):
    while True:  # launched before the run; waits for the server to appear
        try:
            ws = connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=5).__enter__()
            break
        except Exception:
            time.sleep(0.2)
    subs = []
    while not subs:
        msg = json.loads(ws.recv())
        if msg["op"] == "advertise":
            subs = [{"id": i + 1, "channelId": c["id"]} for i, c in enumerate(msg["channels"])]
    ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
    first = ws.recv()
    if reads:
        print("connected", json.loads(bytes(first[13:])).get("t_s"), flush=True)
        while True:
            ws.recv()
    while True:  # subscribed, and never reads again
        time.sleep(0.5)

threading.Thread(target=client, args=(False,), daemon=True).start()
client(True)
"""
"""A Foxglove client that reads everything, and one that subscribes and never reads again."""


def _one_run(design: Path, log: Path, console: bool, browsers: int, foxglove: bool = False) -> dict:
    from kneesea.app.console import ConsoleOptions
    from kneesea.app.console.foxglove import FoxgloveOptions
    from kneesea.app.run_backend import ModeChoice, RunOptions, execute_run
    from kneesea.runtime import read_log

    port = _free_port()
    connected_at: list[float] = []
    helper = None
    if foxglove:
        helper = subprocess.Popen(
            [sys.executable, "-c", _FOXGLOVE_CLIENTS, f"ws://127.0.0.1:{port}"],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
        )
    elif console and os.path.exists(CHROMIUM):
        url = f"http://127.0.0.1:{port}/"
        helper = subprocess.Popen(
            [sys.executable, "-c", _BROWSERS, url, str(browsers), CHROMIUM, str(port)],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
        )

    if helper is not None:

        def wait() -> None:
            assert helper is not None and helper.stdout is not None
            line = helper.stdout.readline().split()
            if line and line[0] == b"connected":
                connected_at.append(float(line[1]))

        threading.Thread(target=wait, daemon=True).start()
        time.sleep(5.0)  # let the clients start before the run does
    opts = RunOptions(mode=ModeChoice.ZERO_TORQUE, duration_s=RUN_S, log=log, design=design)
    try:
        report = execute_run(
            opts,
            echo=lambda line: None,
            console=ConsoleOptions(port=port) if console else None,
            foxglove=FoxgloveOptions(port=port) if foxglove else None,
        )
    finally:
        if helper is not None:
            helper.kill()
            helper.wait()
    df = read_log(log)
    part = df[(df["t_s"] >= WINDOW_S[0]) & (df["t_s"] < WINDOW_S[1])]
    skipped = part["skipped_before"].sum()
    return {
        "p99_ms": float(np.percentile(part["lateness_s"], 99) * 1e3),
        "skipped": float(skipped / max(1, len(part) + skipped)),
        "latched": [r.value for r in report.result.latched],
        "browsers_connected_at_s": connected_at[0] if connected_at else None,
    }


def _run_records() -> list[dict]:
    from kneesea.synthesis import save_design, synthesize_sampled

    tmp = Path(tempfile.mkdtemp(prefix="kneesea-bench-console-"))
    try:
        design = save_design(synthesize_sampled(3), tmp / "k3.json")
        variants = {
            "without": (False, 0, False),
            "frozen": (True, 0, False),
            "with": (True, 3, False),
            "foxglove": (False, 0, True),
        }
        runs: dict[str, list[dict]] = {v: [] for v in variants}
        failed: list[str] = []
        loads = []
        for k, name in enumerate(2 * list(variants)):
            console, browsers, foxglove = variants[name]
            for attempt in range(3):  # a loaded machine can fault the node before the loop
                try:
                    log = tmp / f"log{k}-{attempt}"
                    runs[name].append(_one_run(design, log, console, browsers, foxglove))
                    break
                except Exception as exc:
                    failed.append(f"{name}: {exc}")
            loads.append(os.getloadavg()[0])
        load = float(np.mean(loads))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    def med(name: str, key: str) -> float:
        return float(np.median([r[key] for r in runs[name]])) if runs[name] else math.nan

    recs = []
    for name, label in (
        ("with", "console.{}_3_browsers"),
        ("frozen", "console.{}_frozen_client_only"),
        ("foxglove", "foxglove.{}_2_clients"),
    ):
        recs.append(
            record(
                label.format("lateness_p99_ms"),
                med(name, "p99_ms"),
                "ms",
                med("without", "p99_ms"),
            )
        )
        recs.append(
            record(
                label.format("skipped_fraction"),
                med(name, "skipped"),
                "",
                med("without", "skipped"),
            )
        )
    for rec in recs:
        rec["load"] = load
        rec["runs"] = {**runs, "failed": failed}
    return recs


def run() -> list[dict]:
    return _sink_records() + _run_records()
