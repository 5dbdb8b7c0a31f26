"""python-can's in-process virtual bus with cheaper frame copies: the simulated session's bus.

python-can's :class:`~can.interfaces.virtual.VirtualBus` hands every receiver its own copy of
each frame through :func:`copy.deepcopy` (a memo dictionary, ``Message.__deepcopy__``, then a
``Message.__init__`` of twelve keyword arguments), and each receiver's queue is a
:class:`queue.Queue` (a lock and two condition variables in Python). A lock-step session sends
a dozen frames per 5 ms cycle to two receivers; that bookkeeping was a fifth of its CPU.
:class:`FastVirtualBus` builds the copy directly (the same fields; its own ``bytearray`` of the
data, so a receiver — the simulated node's fault injector, say — may change its frame without
changing anyone else's) and gives an unbounded receive queue as a :class:`queue.SimpleQueue`
(in C).

It is registered with python-can as the interface ``kneesea_virtual`` (the
``can.interface`` entry point in ``pyproject.toml``), so ``can.Bus(interface="kneesea_virtual",
channel=...)`` and every python-can or python-canopen call that takes an interface name opens
it. It shares python-can's channel registry: on one channel it exchanges frames with plain
``virtual`` buses (a test or an intruder on the simulated session's channel), which deliver
to its queue with the same ``put(msg, block, timeout)`` calls.

**Frames in flight.** A lock-step session's simulated clock must not move on while the
simulated node or the driver is still handling a frame sent at the current simulated time
(the driver dates what it receives by that clock). So every frame put in a
:class:`FastVirtualBus`'s queue, by any sender, counts as *in flight* on its channel until its
receiver has taken it and asked for the next one (python-can's notifier thread asks once its
callbacks have returned), or has shut down; a frame sent while handling another is counted
before that one is done. :func:`wait_until_settled` waits until nothing is in flight on a
channel: everything sent has been handled, including the answers to it. Plain ``virtual``
buses' queues are not counted (a test's intruder that nobody reads does not hold it up).

Examples
--------
>>> import can
>>> with can.Bus(interface="kneesea_virtual", channel="docs-vc") as a, can.Bus(
...     interface="virtual", channel="docs-vc"
... ) as b:
...     a.send(can.Message(arbitration_id=0x181, data=[1, 2], is_extended_id=False))
...     got = b.recv(1.0)
>>> hex(got.arbitration_id), bytes(got.data), got.is_rx
('0x181', b'\\x01\\x02', True)
"""

from __future__ import annotations

import queue
import threading
import time
from typing import Any

import can.interfaces
from can import CanOperationError, Message
from can.bus import LOG as BUS_LOG
from can.bus import BusABC, CanProtocol
from can.interfaces.virtual import VirtualBus, channels, channels_lock

__all__ = ["INTERFACE", "FastVirtualBus", "wait_until_settled"]

INTERFACE = "kneesea_virtual"
"""The python-can interface name of :class:`FastVirtualBus` (``pyproject.toml``)."""

_new_message = Message.__new__


class _Traffic:
    """The frames in flight on one channel (:func:`wait_until_settled`), under one lock."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.cond = threading.Condition(self.lock)
        self.in_flight = 0
        self.waiting = 0
        """Threads in :func:`wait_until_settled` (notified when nothing is in flight)."""
        self.buses = 0
        """FastVirtualBus instances on the channel (the entry goes with the last)."""


_traffic: dict[Any, _Traffic] = {}
"""By channel, while a :class:`FastVirtualBus` is on it (guarded by python-can's
``channels_lock``)."""


class _Counted:
    """A receive queue whose frames count as in flight on their channel until handled."""

    _traffic: _Traffic
    _base_put: Any
    """The queue class's own ``put``."""
    pending = 0
    """Frames put here and not yet handled (including the one its reader holds)."""
    closed = False

    def put(self, item: Any, block: bool = True, timeout: float | None = None) -> None:
        traffic = self._traffic
        with traffic.lock:  # before the frame can be taken: never a moment "settled" early
            if not self.closed:
                self.pending += 1
                traffic.in_flight += 1
        try:
            self._base_put(item, block, timeout)
        except BaseException:
            self.handled()
            raise

    def handled(self, frames: int = 1) -> None:
        """``frames`` of the frames put here are done with (taken and handled, or dropped)."""
        traffic = self._traffic
        with traffic.lock:
            frames = min(frames, self.pending)
            self.pending -= frames
            traffic.in_flight -= frames
            if traffic.in_flight == 0 and traffic.waiting:
                traffic.cond.notify_all()

    def close(self) -> None:
        """The bus is shut down: what is left here will never be handled."""
        self.handled(self.pending)
        self.closed = True


class _CountedSimpleQueue(_Counted, queue.SimpleQueue[Message]):
    _base_put = queue.SimpleQueue.put

    def __init__(self, traffic: _Traffic) -> None:
        self._traffic = traffic


class _CountedQueue(_Counted, queue.Queue[Message]):
    _base_put = queue.Queue.put

    def __init__(self, traffic: _Traffic, maxsize: int) -> None:
        queue.Queue.__init__(self, maxsize)
        self._traffic = traffic


def wait_until_settled(channel: Any, timeout_s: float) -> bool:
    """Wait (wall time, at most ``timeout_s``) until no frame is in flight on ``channel``.

    In flight: put in a :class:`FastVirtualBus`'s queue and not yet handled — its receiver
    has not yet asked for the next frame (module docstring). True once settled (at once on a
    channel with no such bus); False if ``timeout_s`` passed first.
    """
    with channels_lock:
        traffic = _traffic.get(channel)
    if traffic is None or traffic.in_flight <= 0:  # one read of an int (under the GIL)
        return True
    with traffic.cond:
        traffic.waiting += 1
        try:
            return traffic.cond.wait_for(lambda: traffic.in_flight <= 0, timeout=timeout_s)
        finally:
            traffic.waiting -= 1


class FastVirtualBus(VirtualBus):
    """A :class:`~can.interfaces.virtual.VirtualBus` that copies frames without ``deepcopy``.

    Parameters are those of :class:`~can.interfaces.virtual.VirtualBus`; with
    ``rx_queue_size = 0`` (the default: unbounded) the receive queue is a
    :class:`queue.SimpleQueue`, otherwise a bounded :class:`queue.Queue` as there.
    """

    def __init__(
        self,
        channel: Any = "channel-0",
        receive_own_messages: bool = False,
        rx_queue_size: int = 0,
        preserve_timestamps: bool = False,
        protocol: CanProtocol = CanProtocol.CAN_20,
        **kwargs: Any,
    ) -> None:
        # VirtualBus.__init__ with another queue: it must be in place before the queue joins
        # the channel (other buses' senders take the channel's list without a lock).
        BusABC.__init__(self, channel=channel, receive_own_messages=receive_own_messages, **kwargs)
        self.channel_id = channel
        self._can_protocol = protocol
        self.channel_info = f"Virtual bus channel {self.channel_id}"
        self.receive_own_messages = receive_own_messages
        self.preserve_timestamps = preserve_timestamps
        self._open = True
        self._holding = False
        """recv returned a frame whose handling is done at the next recv (or the shutdown)."""
        with channels_lock:
            traffic = _traffic.setdefault(self.channel_id, _Traffic())
            traffic.buses += 1
            rx: _CountedSimpleQueue | _CountedQueue = (
                _CountedSimpleQueue(traffic)
                if rx_queue_size == 0
                else _CountedQueue(traffic, rx_queue_size)
            )
            self._rx = rx
            self.channel = channels.setdefault(self.channel_id, [])
            self.queue = rx  # type: ignore[assignment]  # python-can's senders only call put
            self.channel.append(self.queue)

    def recv(self, timeout: float | None = None) -> Message | None:
        """The next frame (``None`` after ``timeout`` s; ``None`` waits for ever).

        :meth:`BusABC.recv <can.BusABC.recv>` without its per-frame bookkeeping when no
        software filter is set (its own loop otherwise): the same frames, the same debug log.
        """
        if self._filters is not None:
            return super().recv(timeout)  # through _recv_internal
        msg = self._take(timeout)
        if msg is not None and BUS_LOG.isEnabledFor(self.RECV_LOGGING_LEVEL):
            BUS_LOG.log(self.RECV_LOGGING_LEVEL, "Received: %s", msg)
        return msg

    def _recv_internal(self, timeout: float | None) -> tuple[Message | None, bool]:
        return self._take(timeout), False

    def _take(self, timeout: float | None) -> Message | None:
        """The next frame from the queue; the one taken before is handled by now."""
        if not self._open:
            raise CanOperationError("Cannot operate on a closed bus")
        rx = self._rx
        if self._holding:  # rx.handled(), inline: once per frame
            self._holding = False
            traffic = rx._traffic
            with traffic.lock:
                if rx.pending:
                    rx.pending -= 1
                    traffic.in_flight -= 1
                    if traffic.in_flight == 0 and traffic.waiting:
                        traffic.cond.notify_all()
        try:
            msg: Message = rx.get(True, timeout)
        except queue.Empty:
            return None
        self._holding = True
        return msg

    def shutdown(self) -> None:
        """Leave the channel; the frames left in the queue are no longer in flight."""
        was_open = self._open
        super().shutdown()
        if was_open:
            self._rx.close()
            with channels_lock:
                traffic = _traffic.get(self.channel_id)
                if traffic is not None:
                    traffic.buses -= 1
                    if traffic.buses <= 0:
                        del _traffic[self.channel_id]

    def send(self, msg: Message, timeout: float | None = None) -> None:
        """Put a copy of ``msg`` in every other receiver's queue (and this one's, if asked).

        The same copies as :meth:`VirtualBus.send <can.interfaces.virtual.VirtualBus.send>`:
        every field of ``msg``, its own ``bytearray`` of the data, the time stamp (now, unless
        ``preserve_timestamps``), this bus's channel, and ``is_rx`` false only in a copy
        received by this bus itself.
        """
        if not self._open:
            raise CanOperationError("Cannot operate on a closed bus")
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        own = self.queue
        all_sent = True
        for bus_queue in self.channel:
            if bus_queue is own and not self.receive_own_messages:
                continue
            c = _new_message(Message)
            c.timestamp = timestamp
            c.arbitration_id = msg.arbitration_id
            c.is_extended_id = msg.is_extended_id
            c.is_remote_frame = msg.is_remote_frame
            c.is_error_frame = msg.is_error_frame
            c.channel = self.channel_id
            c.dlc = msg.dlc
            c.data = bytearray(msg.data)
            c.is_fd = msg.is_fd
            c.is_rx = bus_queue is not own
            c.bitrate_switch = msg.bitrate_switch
            c.error_state_indicator = msg.error_state_indicator
            try:
                bus_queue.put(c, True, timeout)
            except queue.Full:
                all_sent = False
        if not all_sent:
            raise CanOperationError("Could not send message to one or more recipients")


# The entry point registers the interface when kneesea is installed; an environment installed
# before it existed (an editable install keeps the metadata of its install) lacks it, so the
# modules that open this bus by name (they import INTERFACE from here) register it as well.
can.interfaces.BACKENDS.setdefault(INTERFACE, (__name__, FastVirtualBus.__name__))
