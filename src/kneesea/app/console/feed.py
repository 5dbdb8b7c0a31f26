"""The telemetry feed from the control loop to the console's server process.

One writer (the loop thread), one reader (the server), one operating-system pipe (one feed
per server: the console's and, with ``--foxglove``, the Foxglove stream's). The writer
never waits: the pipe is non-blocking, and every message is one ``os.write`` of at most
``PIPE_BUF`` bytes, which POSIX makes atomic — it is written whole, or not at all when the
pipe is full, and then it is dropped and counted. A reader that is slow, frozen or gone
therefore costs the loop one failed system call per cycle, never a wait; a reader that has
exited makes the write fail with ``EPIPE``, and the writer stops writing.

A message is a 4-byte big-endian length and a pickled tuple ``(kind, payload)``:

``("row", (values, totals))``
    One logged cycle: ``values`` in the order of :data:`FEED_FIELDS`; ``totals`` the running
    counts since the start (:class:`FeedTotals` as a tuple) and the restart pre-check.
``("ack", dict)``
    The loop has taken an operator command (:mod:`kneesea.app.console.bridge`).
``("cycle", values)``
    One logged cycle with every column of the log, in the order of
    :data:`kneesea.app.channels.CYCLE_FIELDS` (the Foxglove stream,
    :mod:`kneesea.app.console.foxglove`).
``("end", dict)``
    The run is over (how it ended).

Pickle is safe here: both ends are this program (the server is a child process started by
the loop's process), and nothing from the network ever travels this way.

Examples
--------
>>> import os
>>> r, w = os.pipe()
>>> feed = FeedWriter(w)
>>> feed.send("end", {"stopped_by": "duration"})
True
>>> reader = FeedDecoder()
>>> reader.feed(os.read(r, 65536))
[('end', {'stopped_by': 'duration'})]
>>> os.close(r); feed.close()
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import math
import os
import pickle
import select
import struct
from dataclasses import dataclass
from typing import Any

__all__ = [
    "FEED_FIELDS",
    "NUMERIC_FIELDS",
    "PHASE_CODES",
    "PLOT_FIELDS",
    "TEXT_FIELDS",
    "VERDICT_CODES",
    "FeedDecoder",
    "FeedTotals",
    "FeedWriter",
    "json_number",
]

NUMERIC_FIELDS: tuple[str, ...] = (
    "t_s",
    "cycle",
    "torque_request_nm",
    "torque_setpoint_nm",
    "torque_measured_nm",
    "torque_filtered_nm",
    "knee_angle_rad",
    "desired_angle_rad",
    "knee_velocity_rad_s",
    "stiffness_nm_per_rad",
    "damping_nm_s_per_rad",
    "current_a",
    "motor_velocity_cmd_rad_s",
    "blend_weight",
    "lateness_s",
    "compute_s",
    "skipped_before",
    "fault_code",
    "calibrated",
    "link_ok",
    "estop",
)
"""Telemetry columns (names of :data:`kneesea.runtime.telemetry.COLUMNS`) the console plots;
booleans travel as numbers."""

TEXT_FIELDS: tuple[str, ...] = (
    "mode",
    "phase",
    "calibration_phase",
    "verdict",
    "reasons",
    "drive_state",
    "faults",
    "events",
)
"""Telemetry columns the console shows as text (the state panel and the event list)."""

FEED_FIELDS: tuple[str, ...] = NUMERIC_FIELDS + TEXT_FIELDS
"""The order of the values of a ``row`` message."""

VERDICT_CODES = {"ok": 0.0, "clamp": 1.0, "safe-stop": 2.0}
"""The supervisor's verdict as the number the page plots (``verdict_code``)."""

PHASE_CODES = {"stance": 0.0, "swing": 1.0}
"""The gait phase as the number the page plots (``phase_code``; none: a gap)."""

PLOT_FIELDS = (*NUMERIC_FIELDS, "verdict_code", "phase_code")
"""Columns the page plots: the numeric feed and the two coded text fields."""


def json_number(v: Any) -> Any:
    """``v`` as JSON can carry it: NaN and infinities → ``None``, booleans → 0.0/1.0.

    The page plots every numeric column, booleans included, and JSON has no NaN.

    >>> json_number(float("nan")), json_number(True), json_number(2)
    (None, 1.0, 2)
    """
    if isinstance(v, bool):
        return 1.0 if v else 0.0
    if hasattr(v, "item"):  # a numpy scalar
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


_HEADER = struct.Struct(">I")
_LIMIT = select.PIPE_BUF
_PIPE_SIZE = 1 << 20  # 1 MiB: seconds of rows at 1 kHz (Linux caps it at pipe-max-size)


@dataclass(frozen=True)
class FeedTotals:
    """Running counts the loop side keeps (they survive dropped messages).

    Attributes
    ----------
    rows
        Cycles seen.
    skipped
        Deadlines skipped in all.
    overruns
        Cycles after which at least one deadline was skipped.
    dropped
        Messages not written because the pipe was full.
    restart
        The restart pre-check while a safe stop is latched: ``""`` when a restart would be
        tried, else why the supervisor would refuse it; ``None`` when nothing is latched.
    """

    rows: int
    skipped: int
    overruns: int
    dropped: int
    restart: str | None


class FeedWriter:
    """The loop's end of the feed (see the module docstring).

    Parameters
    ----------
    fd
        Write end of a pipe; made non-blocking and, where allowed, enlarged to 1 MiB.
    """

    def __init__(self, fd: int) -> None:
        self.fd = fd
        os.set_blocking(fd, False)
        with contextlib.suppress(OSError):  # above pipe-max-size: keep the default 64 KiB
            fcntl.fcntl(fd, fcntl.F_SETPIPE_SZ, _PIPE_SIZE)
        self.dropped = 0
        self.closed = False

    def send(self, kind: str, payload: Any) -> bool:
        """Write one message if it fits now; False when dropped (pipe full, or reader gone)."""
        if self.closed:
            return False
        body = pickle.dumps((kind, payload), protocol=pickle.HIGHEST_PROTOCOL)
        if len(body) + _HEADER.size > _LIMIT:
            body = _shortened(kind, payload)
            if len(body) + _HEADER.size > _LIMIT:  # not a row, or still too long
                self.dropped += 1
                return False
        try:
            os.write(self.fd, _HEADER.pack(len(body)) + body)
        except BlockingIOError:
            self.dropped += 1
            return False
        except OSError as exc:  # EPIPE: the server has gone; the loop goes on without it
            if exc.errno != errno.EPIPE:
                self.dropped += 1
                return False
            self.close()
            return False
        return True

    def close(self) -> None:
        """Close the write end (the reader sees end of file)."""
        if not self.closed:
            self.closed = True
            os.close(self.fd)


def _cut(values: tuple[Any, ...]) -> tuple[Any, ...]:
    """The values with their long texts cut, so that a row fits in one atomic write."""
    texts = sum(isinstance(v, str) for v in values)
    keep = max(16, (_LIMIT - 1024) // max(1, texts))
    return tuple(
        v[: keep - 3] + "..." if isinstance(v, str) and len(v) > keep else v for v in values
    )


def _shortened(kind: str, payload: Any) -> bytes:
    """A row message (``row`` or ``cycle``) with its texts cut; any other message unchanged."""
    if kind == "row":
        values, totals = payload
        payload = (_cut(tuple(values)), totals)
    elif kind == "cycle":
        payload = _cut(tuple(payload))
    return pickle.dumps((kind, payload), protocol=pickle.HIGHEST_PROTOCOL)


class FeedDecoder:
    """Splits the byte stream of the feed into messages (the server's end)."""

    def __init__(self) -> None:
        self._buf = bytearray()

    def feed(self, data: bytes) -> list[tuple[str, Any]]:
        """Add bytes read from the pipe; return the messages now complete."""
        self._buf += data
        out: list[tuple[str, Any]] = []
        pos = 0
        buf = self._buf
        while len(buf) - pos >= _HEADER.size:
            (n,) = _HEADER.unpack_from(buf, pos)
            if len(buf) - pos - _HEADER.size < n:
                break
            start = pos + _HEADER.size
            out.append(pickle.loads(bytes(buf[start : start + n])))
            pos = start + n
        del buf[:pos]
        return out
