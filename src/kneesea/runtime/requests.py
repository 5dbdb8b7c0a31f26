"""The one way into the loop from outside it: a bounded, validated queue of operator requests.

Operator requests (:meth:`Runtime.request_mode`, :meth:`Runtime.set_estop`,
:meth:`Runtime.request_restart`, :meth:`Runtime.request_calibration`, fault injections) may
come from any thread — a SIGINT handler, the operator console's command bridge — and are
acted on by the loop, which drains this queue at the start of every cycle
(``get_nowait`` until :class:`queue.Empty`). The queue never blocks a caller and never lets a
flood of requests grow without bound:

* operator requests (mode, calibration, restart, e-stop release) are refused with
  :class:`RequestQueueFull` once ``capacity`` of them wait;
* an e-stop *press* is always admitted (when one is already waiting, its ticket is
  returned instead of queuing a second), and so are fault injections (they come from the
  program's own schedule, which is finite);
* every request is checked here (its kind, and the type of its value) before it is queued,
  so nothing malformed reaches the cycle.

Each admitted request gets a :class:`Ticket`: the loop stamps it with the drain *pass* (one
per cycle) that took it, so a caller can check that a request was acted on in the first
cycle after it arrived (``ticket.on_time``) and, by matching passes to logged cycles, in
which one.

Examples
--------
>>> q = RequestQueue(capacity=1)
>>> t = q.put(("estop", True))
>>> q.get_nowait(), t.applied, t.on_time
(('estop', True), True, True)
>>> q.put(("estop", "yes"))
Traceback (most recent call last):
...
ValueError: estop request: the value must be True or False, not 'yes'
"""

from __future__ import annotations

import queue
import threading
from collections import deque
from dataclasses import dataclass
from typing import Any

from kneesea.runtime.injection import RuntimeFault

__all__ = ["REQUEST_KINDS", "RequestQueue", "RequestQueueFull", "Ticket"]

REQUEST_KINDS = ("mode", "calibrate", "estop", "restart", "inject")
"""The kinds of request the loop's drain understands."""


class RequestQueueFull(queue.Full):
    """Too many operator requests wait for the loop; this one was not queued."""


@dataclass
class Ticket:
    """Receipt of one admitted request.

    Attributes
    ----------
    kind
        The request's kind (one of :data:`REQUEST_KINDS`).
    received_pass
        Drain passes the loop had completed when the request was queued.
    applied_pass
        Index of the pass that took it (``None`` until then); written once, by the loop.
    """

    kind: str
    received_pass: int
    applied_pass: int | None = None

    @property
    def applied(self) -> bool:
        """True once the loop has taken the request."""
        return self.applied_pass is not None

    @property
    def on_time(self) -> bool:
        """True when the loop took it in the first pass (cycle) after it arrived."""
        return self.applied_pass == self.received_pass


def _check(kind: str, value: Any) -> None:
    if kind not in REQUEST_KINDS:
        raise ValueError(f"request kind {kind!r} is not allowed: must be one of {REQUEST_KINDS}")
    if kind == "estop" and not isinstance(value, bool):
        raise ValueError(f"estop request: the value must be True or False, not {value!r}")
    if kind == "inject" and not isinstance(value, RuntimeFault):
        raise ValueError(f"inject request: {value!r} is not a RuntimeFault")
    if kind == "mode" and not hasattr(value, "kind"):
        raise ValueError(f"mode request: {value!r} is not a runtime mode")
    if kind == "restart" and value is not None and not hasattr(value, "kind"):
        raise ValueError(f"restart request: {value!r} is neither None nor a runtime mode")


class RequestQueue:
    """Bounded FIFO of ``(kind, value)`` requests, drained by the loop (module docstring).

    A drop-in for the ``queue.SimpleQueue`` the loop drains: :meth:`put` and
    :meth:`get_nowait` (which raises :class:`queue.Empty` at the end of each drain pass).

    Parameters
    ----------
    capacity
        Operator requests that may wait at once [16]; e-stop presses and injections are
        admitted beyond it.
    """

    def __init__(self, capacity: int = 16) -> None:
        if not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"RequestQueue.capacity = {capacity!r}: must be an integer >= 1")
        self.capacity = capacity
        self._items: deque[tuple[str, Any, Ticket]] = deque()
        self._lock = threading.Lock()
        self._passes = 0
        self._bounded = 0

    @property
    def passes(self) -> int:
        """Drain passes completed (one per cycle)."""
        return self._passes

    def __len__(self) -> int:
        return len(self._items)

    def put(self, item: tuple[str, Any]) -> Ticket:
        """Queue ``(kind, value)`` for the next cycle and return its ticket.

        Raises
        ------
        ValueError
            Unknown kind, or a value of the wrong type (nothing is queued).
        RequestQueueFull
            ``capacity`` operator requests already wait (nothing is queued).
        """
        kind, value = item
        _check(kind, value)
        always = (kind == "estop" and value is True) or kind == "inject"
        with self._lock:
            if kind == "estop" and value is True:
                for k, v, ticket in self._items:
                    if k == "estop" and v is True:
                        return ticket
            if not always and self._bounded >= self.capacity:
                raise RequestQueueFull(
                    f"{self._bounded} operator requests already wait for the control loop "
                    f"(at most {self.capacity}); {kind!r} was not queued"
                )
            ticket = Ticket(kind, self._passes)
            self._items.append((kind, value, ticket))
            if not always:
                self._bounded += 1
            return ticket

    def get_nowait(self) -> tuple[str, Any]:
        """The oldest request (the loop's drain); :class:`queue.Empty` ends a pass."""
        item = self.take()
        if item is None:
            raise queue.Empty
        return item

    def take(self) -> tuple[str, Any] | None:
        """The oldest request, or ``None``, which ends a pass (:meth:`get_nowait` without the
        exception: the loop's drain, every cycle)."""
        with self._lock:
            if not self._items:
                self._passes += 1
                return None
            kind, value, ticket = self._items.popleft()
            if not ((kind == "estop" and value is True) or kind == "inject"):
                self._bounded -= 1
            ticket.applied_pass = self._passes
            return kind, value
