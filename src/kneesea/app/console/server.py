"""The console's web server: a Starlette application served by uvicorn, in its own process.

It runs in a child process (:mod:`kneesea.app.console.process` starts it) so that neither
its interpreter lock nor its garbage nor a burst of browser traffic can delay a control
cycle. It reads the telemetry feed (:mod:`kneesea.app.console.feed`) into a ring of recent
cycles, pushes new cycles to each browser over a websocket at :data:`PUSH_HZ` (each browser
from its own position in the ring: a slow one falls behind and skips ahead, alone), and
forwards authorised commands to the control process's command bridge, answering when the
loop has acted on them.

HTTP API (``docs/console.md``): ``GET /api/state``, ``GET /api/info``, ``POST /api/estop``,
``POST /api/mode``, ``POST /api/calibrate``, ``POST /api/restart``; the page at ``/`` and the
websocket ``/ws``. Security: :mod:`kneesea.app.console.security`.
"""

from __future__ import annotations

import argparse
import asyncio
import collections
import contextlib
import itertools
import json
import math
import os
import signal
import socket
import sys
from pathlib import Path
from typing import Any

from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocket, WebSocketDisconnect

from kneesea.app.console.feed import (
    NUMERIC_FIELDS,
    PHASE_CODES,
    PLOT_FIELDS,
    TEXT_FIELDS,
    VERDICT_CODES,
    FeedDecoder,
    json_number,
)
from kneesea.app.console.options import NICE
from kneesea.app.console.security import Security

__all__ = ["PUSH_HZ", "STATIC_DIR", "Hub", "create_app", "main"]

STATIC_DIR = Path(__file__).with_name("static")
"""The page, its script and style, and the vendored chart library (uPlot, MIT)."""

PUSH_HZ = 15.0
"""Rate at which each browser is sent the cycles it has not seen (Hz)."""

HISTORY_S = 30.0
"""Seconds of cycles the server keeps (a new browser gets them at once)."""

COMMAND_TIMEOUT_S = 5.0
"""Longest wait for the control process to answer and the loop to take a command (s)."""

MAX_IN_FLIGHT = 8
"""Commands forwarded and not yet answered, at most (more are refused with 503)."""

MAX_BODY = 4096
"""Largest accepted command body (bytes)."""


_TEXT_AT = {name: len(NUMERIC_FIELDS) + i for i, name in enumerate(TEXT_FIELDS)}


def _text(v: Any) -> str:
    return "" if v is None else str(v)


class Hub:
    """The server's state: the ring of recent cycles, the command channel, the browsers."""

    def __init__(self, security: Security, rate_hz: float = 200.0) -> None:
        self.security = security
        self.info: dict[str, Any] = {"rate_hz": rate_hz, "modes": {}, "mode": ""}
        self.rows: collections.deque[tuple[int, tuple[Any, ...]]] = collections.deque(
            maxlen=int(HISTORY_S * rate_hz)
        )
        self.seq = 0
        self.totals: dict[str, Any] = {
            "rows": 0,
            "skipped": 0,
            "overruns": 0,
            "dropped": 0,
            "restart": None,
        }
        self.ended: dict[str, Any] | None = None
        self.clients = 0
        self.changed = asyncio.Event()
        self._ids = itertools.count(1)
        self._replies: dict[int, asyncio.Future[dict[str, Any]]] = {}
        self._acks: dict[int, asyncio.Future[dict[str, Any]]] = {}
        self._writer: asyncio.StreamWriter | None = None
        self._decoder = FeedDecoder()
        self.events: collections.deque[tuple[float, str]] = collections.deque(maxlen=200)

    # --------------------------------------------------------------------------- the feed

    def on_feed(self, data: bytes) -> None:
        """Bytes from the feed pipe (``b""``: the control process has closed it)."""
        if not data:
            self.end({"stopped_by": "the control process closed the feed"})
            return
        for kind, payload in self._decoder.feed(data):
            if kind == "row":
                values, totals = payload
                self.seq += 1
                self.rows.append((self.seq, values))
                rows, skipped, overruns, dropped, restart = totals
                self.totals.update(
                    rows=rows, skipped=skipped, overruns=overruns, dropped=dropped, restart=restart
                )
                ev = values[_TEXT_AT["events"]]
                if ev:
                    t = values[0]
                    for text in str(ev).split("|"):
                        self.events.append((t, text))
            elif kind == "ack":
                fut = self._acks.pop(int(payload["id"]), None)
                if fut is not None and not fut.done():
                    fut.set_result(payload)
            elif kind == "end":
                self.end(payload)
        self.changed.set()

    def end(self, summary: dict[str, Any]) -> None:
        """The run is over: fail what waits, tell the browsers."""
        if self.ended is None:
            self.ended = dict(summary)
        for futs in (self._replies, self._acks):
            for fut in futs.values():
                if not fut.done():
                    fut.set_exception(RuntimeError("the run has ended"))
            futs.clear()
        self.changed.set()

    def state(self) -> dict[str, Any]:
        """The newest cycle, by column name, with the running totals."""
        latest: dict[str, Any] = {}
        if self.rows:
            _, values = self.rows[-1]
            latest = {n: json_number(v) for n, v in zip(NUMERIC_FIELDS, values, strict=False)}
            latest.update({n: _text(values[i]) for n, i in _TEXT_AT.items()})
            for name in ("calibrated", "link_ok", "estop"):
                latest[name] = bool(latest[name])
        return {
            "running": self.ended is None,
            "ended": self.ended,
            "cycle": latest,
            "totals": dict(self.totals),
            "events": [list(e) for e in list(self.events)[-20:]],
            "clients": self.clients,
        }

    def batch(self, after: int, limit: int | None = None) -> tuple[int, dict[str, Any] | None]:
        """Cycles newer than sequence number ``after`` as columns (``None`` if none)."""
        if not self.rows or self.rows[-1][0] <= after:
            return after, None
        first = self.rows[0][0]
        start = max(0, after + 1 - first)
        rows = [v for _, v in itertools.islice(self.rows, start, None)]
        if limit is not None and len(rows) > limit:
            step = math.ceil(len(rows) / limit)
            rows = rows[::step]
        cols: dict[str, list[Any]] = {}
        for i, name in enumerate(NUMERIC_FIELDS):
            cols[name] = [json_number(r[i]) for r in rows]
        v_at, p_at = _TEXT_AT["verdict"], _TEXT_AT["phase"]
        cols["verdict_code"] = [VERDICT_CODES.get(r[v_at]) for r in rows]
        cols["phase_code"] = [PHASE_CODES.get(r[p_at]) for r in rows]
        return self.rows[-1][0], {"type": "rows", "cols": cols, **self.state()}

    # ------------------------------------------------------------------ the command channel

    async def run_commands(self, sock: socket.socket) -> None:
        """Read the bridge's lines (info, replies) until the control process goes."""
        reader, writer = await asyncio.open_unix_connection(sock=sock)
        self._writer = writer
        try:
            while line := await reader.readline():
                msg = json.loads(line)
                if msg.get("type") == "info":
                    self.info.update({k: v for k, v in msg.items() if k != "type"})
                    self.changed.set()
                elif msg.get("type") == "reply":
                    fut = self._replies.pop(int(msg.get("id") or 0), None)
                    if fut is not None and not fut.done():
                        fut.set_result(msg)
        finally:
            self.end(self.ended or {"stopped_by": "the control process went away"})

    async def command(self, name: str, body: Any) -> tuple[int, dict[str, Any]]:
        """Forward a command and wait until the loop acted on it: (HTTP status, answer)."""
        if self.ended is not None:
            return 503, {"error": f"the run has ended ({self.ended.get('stopped_by', '?')})"}
        if self._writer is None or "modes" not in self.info or not self.info["modes"]:
            return 503, {"error": "the control loop is not connected yet"}
        if len(self._acks) >= MAX_IN_FLIGHT:
            return 503, {"error": f"{MAX_IN_FLIGHT} commands are already in flight; retry"}
        cid = next(self._ids)
        loop = asyncio.get_running_loop()
        reply_f: asyncio.Future[dict[str, Any]] = loop.create_future()
        ack_f: asyncio.Future[dict[str, Any]] = loop.create_future()
        self._replies[cid] = reply_f
        self._acks[cid] = ack_f
        line = json.dumps({"id": cid, "cmd": name, "body": body}) + "\n"
        try:
            self._writer.write(line.encode())
            await self._writer.drain()
            reply = await asyncio.wait_for(reply_f, COMMAND_TIMEOUT_S)
            if not reply.get("ok"):
                self._acks.pop(cid, None)
                return int(reply.get("status", 400)), {"error": reply.get("error", "refused")}
            ack = await asyncio.wait_for(ack_f, COMMAND_TIMEOUT_S)
        except TimeoutError:
            return 504, {"error": f"{name}: no answer from the control loop within 5 s"}
        except (RuntimeError, ConnectionError) as exc:
            return 503, {"error": f"{name}: {exc}"}
        finally:
            self._replies.pop(cid, None)
            self._acks.pop(cid, None)
        return _judge(name, ack)


def _judge(name: str, ack: dict[str, Any]) -> tuple[int, dict[str, Any]]:
    """The answer to a command the loop has taken (409 when the loop ignored it)."""
    row = ack.get("row") or {}
    events = [e for e in str(row.get("events", "")).split("|") if e]
    answer = {"ok": True, "command": name, **{k: v for k, v in ack.items() if k != "id"}}
    ignored = [e for e in events if " ignored" in e]
    if ignored:
        return 409, {"error": f"{name}: {ignored[0]}", **answer, "ok": False}
    after = ack.get("after")
    if name == "restart" and after is not None and after.get("verdict") == "safe-stop":
        later = [e for e in str(after.get("events", "")).split("|") if e]
        again = [e for e in later if e.startswith("safe stop")]
        refused = [e for e in later if e.startswith("restart refused: ")]
        if refused:  # the runtime's own word: the supervisor's reasons, or the drive's
            why = refused[0].removeprefix("restart ")
        elif again:  # accepted, and the supervisor stopped again in the next cycle
            why = f"the supervisor stopped again at once ({again[0]})"
        else:
            why = (
                f"refused by the supervisor after the drive's reset (drive "
                f"{after.get('drive_state')}, faults: {after.get('faults') or 'none'}, "
                f"link {'ok' if after.get('link_ok') else 'lost'})"
            )
        return 409, {"error": f"restart: {why}", **answer, "ok": False}
    return 200, answer


# ------------------------------------------------------------------------------ application


def _refuse(status: int, message: str, **headers: str) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status, headers=headers or None)


def create_app(hub: Hub) -> Starlette:
    """The Starlette application of the console (page, API, websocket) on ``hub``."""
    sec = hub.security

    def read_allowed(request: Request) -> JSONResponse | None:
        if sec.reads_need_token and not sec.token_ok(request.headers.get("authorization")):
            return _refuse(401, "this console needs the session token to view", **_AUTH)
        return None

    async def index(request: Request) -> Response:
        return FileResponse(STATIC_DIR / "index.html", headers=_NO_STORE)

    async def state(request: Request) -> Response:
        return read_allowed(request) or JSONResponse(hub.state(), headers=_NO_STORE)

    async def info(request: Request) -> Response:
        return read_allowed(request) or JSONResponse(hub.info, headers=_NO_STORE)

    async def command(request: Request) -> Response:
        name = request.url.path.rsplit("/", 1)[-1]
        origin = request.headers.get("origin")
        host = request.headers.get("host")
        if not sec.origin_ok(origin, host) or request.headers.get("sec-fetch-site") == "cross-site":
            return _refuse(403, f"{name}: cross-origin command refused (Origin {origin!r})")
        if not sec.token_ok(request.headers.get("authorization")):
            return _refuse(
                401,
                f"{name}: missing or wrong token: send 'Authorization: Bearer <token>' with "
                "the token printed when the run started",
                **_AUTH,
            )
        raw = b""
        async for chunk in request.stream():  # read no more than the limit
            raw += chunk
            if len(raw) > MAX_BODY:
                return _refuse(413, f"{name}: body over {MAX_BODY} bytes")
        body: Any = {}
        if raw.strip():
            ctype = request.headers.get("content-type", "").split(";")[0].strip()
            if ctype != "application/json":
                return _refuse(415, f"{name}: Content-Type {ctype!r}; must be application/json")
            try:
                body = json.loads(raw)
            except ValueError as exc:
                return _refuse(400, f"{name}: the body is not JSON ({exc})")
        status, answer = await hub.command(name, body)
        return JSONResponse(answer, status_code=status, headers=_NO_STORE)

    async def ws(websocket: WebSocket) -> None:
        if not sec.origin_ok(websocket.headers.get("origin"), websocket.headers.get("host")):
            await websocket.close(code=1008)
            return
        await websocket.accept()
        if sec.reads_need_token:
            try:
                first = await asyncio.wait_for(websocket.receive_json(), 5.0)
            except (TimeoutError, WebSocketDisconnect, ValueError):
                await websocket.close(code=1008)
                return
            if not sec.token_ok(f"Bearer {first.get('token', '')}"):
                await websocket.close(code=1008)
                return
        hub.clients += 1
        try:
            await _push(hub, websocket)
        except (WebSocketDisconnect, ConnectionError, TimeoutError, RuntimeError):
            pass
        finally:
            hub.clients -= 1

    routes = [
        Route("/", index),
        Route("/api/state", state, methods=["GET"]),
        Route("/api/info", info, methods=["GET"]),
        *(Route(f"/api/{n}", command, methods=["POST"]) for n in _COMMANDS),
        WebSocketRoute("/ws", ws),
        Mount("/static", StaticFiles(directory=STATIC_DIR), name="static"),
    ]
    hosts = ["*"] if sec.hosts == ("*",) else [h.strip("[]") for h in sec.hosts]
    return Starlette(
        routes=routes, middleware=[Middleware(TrustedHostMiddleware, allowed_hosts=hosts)]
    )


_COMMANDS = ("estop", "mode", "calibrate", "restart")
_AUTH = {"WWW-Authenticate": 'Bearer realm="kneesea console"'}
_NO_STORE = {"Cache-Control": "no-store"}


async def _push(hub: Hub, websocket: WebSocket) -> None:
    """Send one browser the cycles it has not seen, at most :data:`PUSH_HZ` times a second."""
    await websocket.send_json({"type": "hello", "info": hub.info, "fields": list(PLOT_FIELDS)})
    seq, first = hub.batch(0, limit=2000)
    if first is not None:
        await asyncio.wait_for(websocket.send_text(json.dumps(first)), 10.0)
    period = 1.0 / PUSH_HZ
    while True:
        await asyncio.sleep(period)
        seq, msg = hub.batch(seq)
        if msg is not None:
            # A browser that does not take a frame within 10 s is dropped (others go on).
            await asyncio.wait_for(websocket.send_text(json.dumps(msg)), 10.0)
        if hub.ended is not None:
            state = hub.state()
            await websocket.send_json({"type": "end", **state})
            return


# ---------------------------------------------------------------------------- child process


async def _serve(args: argparse.Namespace) -> None:
    import uvicorn

    cmd_sock = socket.socket(fileno=args.command_fd)
    listen = socket.socket(fileno=args.listen_fd)
    line = bytearray()
    while not line.endswith(b"\n"):  # the configuration line, byte by byte: nothing more
        chunk = cmd_sock.recv(1)
        if not chunk:
            return
        line += chunk
    config = json.loads(line)
    security = Security(
        token=config["token"],
        hosts=tuple(config["hosts"]),
        port=int(config["port"]),
        reads_need_token=bool(config["reads_need_token"]),
    )
    hub = Hub(security, rate_hz=float(config.get("rate_hz", 200.0)))
    app = create_app(hub)
    server = uvicorn.Server(
        uvicorn.Config(
            app,
            log_level="warning",
            access_log=False,
            lifespan="off",
            ws_per_message_deflate=False,
        )
    )
    loop = asyncio.get_running_loop()
    feed_fd = args.feed_fd
    os.set_blocking(feed_fd, False)

    def readable() -> None:
        while True:
            try:
                data = os.read(feed_fd, 1 << 16)
            except BlockingIOError:
                return
            hub.on_feed(data)
            if not data:
                loop.remove_reader(feed_fd)
                return

    loop.add_reader(feed_fd, readable)
    commands = asyncio.create_task(hub.run_commands(cmd_sock))

    async def stop_when_ended() -> None:
        while hub.ended is None:
            hub.changed.clear()
            await hub.changed.wait()
        await asyncio.sleep(2.0 / PUSH_HZ + 0.5)  # the browsers get the end message
        server.should_exit = True

    watcher = asyncio.create_task(stop_when_ended())
    ready = asyncio.create_task(_announce_ready(server, hub))
    try:
        await server.serve(sockets=[listen])
    finally:
        for task in (commands, watcher, ready):
            task.cancel()
        with contextlib.suppress(Exception):
            await asyncio.gather(commands, watcher, ready, return_exceptions=True)


async def _announce_ready(server: Any, hub: Hub) -> None:
    while not server.started or hub._writer is None:
        await asyncio.sleep(0.01)
    # The bridge starts only after this line, so nothing else is written before it.
    hub._writer.write(b'{"type": "ready"}\n')
    await hub._writer.drain()


def main(argv: list[str] | None = None) -> int:  # pragma: no cover - runs in the child
    """Entry point of the server process (started by :mod:`kneesea.app.console.process`)."""
    parser = argparse.ArgumentParser(prog="kneesea-console-server")
    parser.add_argument("--listen-fd", type=int, required=True)
    parser.add_argument("--feed-fd", type=int, required=True)
    parser.add_argument("--command-fd", type=int, required=True)
    args = parser.parse_args(argv)
    # Ctrl-C on the terminal is the run's to handle (a safe stop); the server ends with it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Where the CPU is short, the control loop comes first.
    with contextlib.suppress(OSError):
        os.nice(NICE)
    asyncio.run(_serve(args))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
