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
import time
from typing import Any

import can.interfaces
from can import CanOperationError, Message
from can.bus import LOG as BUS_LOG
from can.bus import BusABC, CanProtocol
from can.interfaces.virtual import VirtualBus, channels, channels_lock

__all__ = ["INTERFACE", "FastVirtualBus"]

INTERFACE = "kneesea_virtual"
"""The python-can interface name of :class:`FastVirtualBus` (``pyproject.toml``)."""

_new_message = Message.__new__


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
        rx: Any = queue.SimpleQueue() if rx_queue_size == 0 else queue.Queue(rx_queue_size)
        with channels_lock:
            self.channel = channels.setdefault(self.channel_id, [])
            self.queue = rx
            self.channel.append(self.queue)

    def recv(self, timeout: float | None = None) -> Message | None:
        """The next frame (``None`` after ``timeout`` s; ``None`` waits for ever).

        :meth:`BusABC.recv <can.BusABC.recv>` without its per-frame bookkeeping when no
        software filter is set (its own loop otherwise): the same frames, the same debug log.
        """
        if self._filters is not None:
            return super().recv(timeout)
        if not self._open:
            raise CanOperationError("Cannot operate on a closed bus")
        try:
            msg: Message = self.queue.get(True, timeout)
        except queue.Empty:
            return None
        if BUS_LOG.isEnabledFor(self.RECV_LOGGING_LEVEL):
            BUS_LOG.log(self.RECV_LOGGING_LEVEL, "Received: %s", msg)
        return msg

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
