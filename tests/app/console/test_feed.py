"""The loop's side of the console: a feed that never waits, and acknowledgements that name the
cycle that acted on each command."""

from __future__ import annotations

import os
import queue
import select

import pytest

from kneesea.app.channels import CYCLE_FIELDS
from kneesea.app.console.feed import FEED_FIELDS, NUMERIC_FIELDS, FeedDecoder, FeedWriter
from kneesea.app.console.sink import ConsoleSink, PendingCommand
from kneesea.runtime.requests import RequestQueue


def _row(k: int, **extra) -> dict:
    row = {name: 0.0 for name in NUMERIC_FIELDS}
    row.update(t_s=k * 0.005, cycle=k, mode="zero-torque", verdict="ok", events="")
    row.update(extra)
    return row


def _read_all(fd: int) -> bytes:
    os.set_blocking(fd, False)
    out = b""
    while True:
        try:
            chunk = os.read(fd, 1 << 16)
        except BlockingIOError:
            return out
        if not chunk:
            return out
        out += chunk


def test_a_reader_that_does_not_read_costs_dropped_messages_never_a_wait():
    r, w = os.pipe()
    feed = FeedWriter(w)
    sent = [feed.send("row", ((k, "x" * 50), None)) for k in range(30_000)]
    assert not all(sent) and feed.dropped == sent.count(False) > 0
    messages = FeedDecoder().feed(_read_all(r))
    # What was written arrived whole and in order (each write is atomic): no torn message.
    assert [m[1][0][0] for m in messages] == [k for k, ok in enumerate(sent) if ok]
    os.close(r)
    assert feed.send("row", ((0, ""), None)) is False  # the reader is gone: EPIPE, no raise
    assert feed.closed


def test_a_long_event_text_is_cut_to_one_atomic_write():
    r, w = os.pipe()
    feed = FeedWriter(w)
    values = tuple(0.0 for _ in NUMERIC_FIELDS) + tuple(
        "e" * 10_000 for _ in FEED_FIELDS[len(NUMERIC_FIELDS) :]
    )
    assert feed.send("row", (values, (1, 0, 0, 0, None)))
    data = _read_all(r)
    assert len(data) <= select.PIPE_BUF
    ((kind, (got, _)),) = FeedDecoder().feed(data)
    assert kind == "row" and got[-1].endswith("...")
    os.close(r)
    feed.close()


def test_a_cycle_with_every_column_is_cut_too_and_other_long_messages_are_dropped():
    r, w = os.pipe()
    feed = FeedWriter(w)
    values = tuple("e" * 10_000 if name == "events" else 0.0 for name in CYCLE_FIELDS)
    assert feed.send("cycle", values)
    assert not feed.send("end", {"why": "x" * 10_000}) and feed.dropped == 1
    data = _read_all(r)
    assert len(data) <= select.PIPE_BUF
    ((kind, got),) = FeedDecoder().feed(data)
    assert kind == "cycle" and len(got) == len(CYCLE_FIELDS)
    i = CYCLE_FIELDS.index("events")
    assert got[i].endswith("...") and got[:i] == values[:i]
    os.close(r)
    feed.close()


class _BrokenLog:
    def append(self, row):
        raise OSError("disk full")


def test_the_log_comes_first_and_its_failure_is_the_loops():
    r, w = os.pipe()
    sink = ConsoleSink(FeedWriter(w), log=_BrokenLog())
    with pytest.raises(OSError, match="disk full"):
        sink.append(_row(0))
    os.close(r)


def test_a_console_failure_never_reaches_the_loop():
    r, w = os.pipe()
    rows: list[dict] = []

    class Log:
        def append(self, row):
            rows.append(row)

    sink = ConsoleSink(FeedWriter(w), log=Log())
    sink.append({"t_s": lambda: 0.0})  # not picklable: the feed fails
    sink.append(_row(1))
    assert isinstance(sink.failed, Exception) and len(rows) == 2
    os.close(r)


def _cycle(q: RequestQueue, sink: ConsoleSink, k: int, **extra) -> None:
    while True:  # the loop's drain
        try:
            q.get_nowait()
        except queue.Empty:
            break
    sink.append(_row(k, **extra))


def test_acknowledgements_name_the_cycle_that_took_each_command():
    r, w = os.pipe()
    q = RequestQueue()
    sink = ConsoleSink(FeedWriter(w), requests=q)
    for k in range(3):
        _cycle(q, sink, k)
    t1 = q.put(("estop", True))  # arrives after cycle 2
    sink.inbox.append(PendingCommand(1, t1))
    _cycle(q, sink, 3, verdict="safe-stop", events="estop pressed")
    t2 = q.put(("estop", False))  # arrives after cycle 3, registered only after cycle 4
    _cycle(q, sink, 4)
    sink.inbox.append(PendingCommand(2, t2))
    t3 = q.put(("restart", None))  # a restart is answered one cycle later, with that cycle
    sink.inbox.append(PendingCommand(3, t3, extra_rows=1))
    _cycle(q, sink, 5)
    _cycle(q, sink, 6, verdict="ok")
    acks = [p for kind, p in FeedDecoder().feed(_read_all(r)) if kind == "ack"]
    by_id = {a["id"]: a for a in acks}
    assert by_id[1]["cycle"] == 3 and by_id[1]["received_after_cycle"] == 2
    assert by_id[1]["row"]["verdict"] == "safe-stop" and by_id[1]["on_time"]
    assert by_id[2]["cycle"] == 4 and by_id[2]["received_after_cycle"] == 3
    assert by_id[3]["cycle"] == 5 and by_id[3]["after"]["cycle"] == 6
    assert [a["id"] for a in acks] == [1, 2, 3]
    os.close(r)
