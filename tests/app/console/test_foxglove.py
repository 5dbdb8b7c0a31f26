"""``kneesea run --foxglove``: the run streamed live to a Foxglove client, out of the loop's way.

The runtime runs the fake orthosis on simulated time. A client speaking the Foxglove
WebSocket protocol (``foxglove_client.py``) receives the channels of the MCAP export — the
same topics, schemas and message bodies as ``kneesea log export`` writes for the same log —
and a frozen Foxglove server changes nothing in the loop: the logged cycles are those of a
run without it (a behavioural check on simulated time, never a timing one).
"""

from __future__ import annotations

import fcntl
import json
import os
import signal
import socket

import pytest
from console_rig import PacedClock, wait_for
from fake_rig import ListSink, make_rig
from foxglove_client import FoxgloveClient
from mcap.reader import make_reader
from typer.testing import CliRunner

from kneesea.app.channels import (
    CYCLE_SCHEMA,
    CYCLE_SCHEMA_NAME,
    CYCLE_TOPIC,
    LOG_TOPIC,
    schema_bytes,
)
from kneesea.app.cli import build_app
from kneesea.app.console import ConsoleError
from kneesea.app.console.foxglove import FoxgloveOptions, start_foxglove
from kneesea.app.log_export import export_mcap
from kneesea.runtime import TelemetryWriter, ZeroTorqueMode, read_log


def _mcap(path):
    """Channels (topic → encodings and schema) and messages (topic → [(log time, body)])."""
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = {
            c.topic: (
                c.message_encoding,
                summary.schemas[c.schema_id].name,
                summary.schemas[c.schema_id].encoding,
                summary.schemas[c.schema_id].data.decode(),
            )
            for c in summary.channels.values()
        }
        messages: dict[str, list] = {topic: [] for topic in channels}
        for _, channel, message in reader.iter_messages():
            messages[channel.topic].append((message.log_time, json.loads(message.data)))
    return channels, messages


def test_a_client_receives_the_mcap_channels_live(tmp_path):
    rig = make_rig(walk=False)
    log = tmp_path / "log"
    writer = TelemetryWriter(log, config={"test": "foxglove"}, flush_interval_s=0.2)
    writer.open()
    lines: list[str] = []
    stream = start_foxglove(FoxgloveOptions(port=0), echo=lines.append)
    client = None
    try:
        assert stream.url.startswith("ws://127.0.0.1:") and stream.url in lines[0]
        client = FoxgloveClient(stream.url)
        sink = stream.sink(writer)
        rt = rig.runtime
        rt.clock = PacedClock(rig.clock, 1.0)  # paced only so that the server keeps up
        rt.telemetry = sink
        # The loop waits (on simulated time) until the client has subscribed, so that the
        # e-stop's events are certainly published to it.
        rt.at(0.3, lambda rt: wait_for(lambda: client.topic(CYCLE_TOPIC), "the first message"))
        rt.at(1.0, lambda rt: rt.set_estop(True))
        rt.run(1.5, mode=ZeroTorqueMode(), calibrate=True)
        writer.close()
        last = int(read_log(log)["cycle"].iloc[-1])
        if sink.feed.dropped == 0:  # else the last row may be one of those dropped (counted)
            wait_for(lambda: client.topic(CYCLE_TOPIC)[-1].body["cycle"] == last, "the last")
        assert client.server_info["capabilities"] == []  # view only: nothing comes back in
    finally:
        if client is not None:
            client.close()
        stream.close()
    assert stream.proc.returncode == 0

    # The same channels as the export of the same log: topics, encodings, schemas (bytes).
    channels, exported = _mcap(export_mcap(log, tmp_path / "run.mcap").path)
    live = {
        c["topic"]: (c["encoding"], c["schemaName"], c["schemaEncoding"], c["schema"])
        for c in client.channels.values()
    }
    assert live == channels
    assert live[CYCLE_TOPIC][1:] == (
        CYCLE_SCHEMA_NAME,
        "jsonschema",
        schema_bytes(CYCLE_SCHEMA).decode(),
    )

    # Every live cycle is the exported message of that cycle, at the same log time.
    by_cycle = {body["cycle"]: (t, body) for t, body in exported[CYCLE_TOPIC]}
    got = client.topic(CYCLE_TOPIC)
    cycles = [m.body["cycle"] for m in got]
    assert cycles == sorted(set(cycles)) and len(got) > 100
    for m in got:
        assert (m.log_time_ns, m.body) == by_cycle[m.body["cycle"]]
    missing = (cycles[-1] - cycles[0] + 1) - len(cycles)
    assert missing <= sink.feed.dropped  # a gap only where the feed was full (counted)

    # The events of the cycles received live, as the export's Log messages.
    times = {m.log_time_ns for m in got}
    events = [(t, b) for t, b in exported[LOG_TOPIC] if t in times]
    assert [(m.log_time_ns, m.body) for m in client.topic(LOG_TOPIC)] == events
    if sink.feed.dropped == 0:
        assert "safe stop: estop" in [b["message"] for _, b in events]


def _run(telemetry) -> list[dict]:
    """Calibration, zero torque, the person walks from 3.5 s, an e-stop at 4.5 s."""
    rig = make_rig(walk=True)
    rows = ListSink()
    rig.runtime.telemetry = telemetry(rows)
    rig.runtime.at(4.5, lambda rt: rt.set_estop(True))
    rig.runtime.run(5.0, mode=ZeroTorqueMode(), calibrate=True)
    return rows.rows


def test_a_frozen_foxglove_server_costs_the_loop_no_cycle(tmp_path):
    alone = _run(lambda rows: rows)
    stream = start_foxglove(FoxgloveOptions(port=0), echo=lambda s: None)
    client = FoxgloveClient(stream.url)
    wait_for(lambda: client.channels, "the advertisement")
    os.kill(stream.proc.pid, signal.SIGSTOP)  # the server and its client are frozen
    try:
        fcntl.fcntl(stream.feed.fd, fcntl.F_SETPIPE_SZ, 4096)  # full after a few cycles
        sinks = []

        def streamed(rows):
            sinks.append(stream.sink(rows))
            return sinks[0]

        with_frozen = _run(streamed)
    finally:
        os.kill(stream.proc.pid, signal.SIGCONT)
        client.close()
        stream.close()
    assert sinks[0].feed.dropped > len(with_frozen) // 2  # the pipe was full: dropped, counted
    assert sinks[0].failed is None
    # Cycle for cycle the same run: the loop never waited on the stream.
    assert len(with_frozen) == len(alone) == 1000
    assert all(r["skipped_before"] == 0 for r in with_frozen)
    for a, b in zip(alone, with_frozen, strict=True):
        assert a.keys() == b.keys()
        assert all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in a), a["cycle"]


def test_a_port_in_use_is_refused_before_anything_moves():
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(ConsoleError, match=f"port {port}: .*in use"):
            start_foxglove(FoxgloveOptions(port=port), echo=lambda s: None)


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--foxglove", "--foxglove-port", "70000"], "[0, 65535]"),
        (["--foxglove-port", "9000"], "needs --foxglove"),
    ],
)
def test_the_command_line_refuses_a_stream_it_must_not_open(args, words):
    result = CliRunner().invoke(build_app(), ["run", "--duration", "1", *args])
    assert result.exit_code == 2 and words in result.output
