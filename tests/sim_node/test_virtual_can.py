"""kneesea's virtual CAN bus (kneesea.sim.virtual_can): python-can's, with cheaper copies.

Two buses of the new kind and a plain python-can ``virtual`` bus on one channel: each frame
reaches every other bus once, with its fields, the sender's channel, ``is_rx`` and a data
buffer of its own (a receiver that changes its frame changes no one else's).
"""

from __future__ import annotations

import queue

import can
import pytest
from node_support import unique_channel

from kneesea.sim.virtual_can import INTERFACE, FastVirtualBus, wait_until_settled


def _frame(can_id: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=False)


def test_registered_as_a_python_can_interface() -> None:
    assert INTERFACE in can.interfaces.VALID_INTERFACES
    with can.Bus(interface=INTERFACE, channel=unique_channel()) as bus:
        assert type(bus) is FastVirtualBus


def test_exchanges_independent_frames_with_plain_virtual_buses() -> None:
    channel = unique_channel()
    with (
        can.Bus(interface=INTERFACE, channel=channel) as a,
        can.Bus(interface=INTERFACE, channel=channel) as b,
        can.Bus(interface="virtual", channel=channel) as plain,
    ):
        buses = {"a": a, "b": b, "plain": plain}
        for k, (name, sender) in enumerate(buses.items()):
            sent = _frame(0x181 + k, bytes([k, 2, 3]))
            sender.send(sent)
            got = {n: bus.recv(1.0) for n, bus in buses.items() if n != name}
            for n, msg in got.items():
                assert msg is not None, n
                assert (msg.arbitration_id, bytes(msg.data), msg.dlc) == (0x181 + k, sent.data, 3)
                assert not msg.is_extended_id and not msg.is_remote_frame and not msg.is_fd
                assert msg.is_rx and msg.channel == channel
            first, second = got.values()
            first.data[0] = 0xFF
            assert second.data[0] == k and sent.data[0] == k
            assert all(bus.recv(0.0) is None for bus in buses.values())  # once each


def test_own_messages_and_a_bounded_queue_as_python_can_does() -> None:
    channel = unique_channel()
    with (
        FastVirtualBus(channel, receive_own_messages=True) as own,
        FastVirtualBus(channel, rx_queue_size=1) as bounded,
    ):
        assert isinstance(own.queue, queue.SimpleQueue)
        assert isinstance(bounded.queue, queue.Queue)
        own.send(_frame(0x80, b""))
        echo = own.recv(1.0)
        assert echo is not None and not echo.is_rx and echo.channel == channel
        with pytest.raises(can.CanOperationError):
            own.send(_frame(0x80, b""), timeout=0.0)  # bounded's queue holds one frame
    with pytest.raises(can.CanOperationError):
        own.send(_frame(0x80, b""))


def test_software_filters_as_python_can_does() -> None:
    channel = unique_channel()
    only = [{"can_id": 0x181, "can_mask": 0x7FF, "extended": False}]
    with FastVirtualBus(channel) as sender, FastVirtualBus(channel, can_filters=only) as rx:
        for can_id in (0x281, 0x181, 0x381):
            sender.send(_frame(can_id, b"\x01"))
        got = rx.recv(1.0)
        assert got is not None and got.arbitration_id == 0x181
        assert rx.recv(0.05) is None


def test_a_frame_is_in_flight_until_its_receiver_asks_for_the_next() -> None:
    """wait_until_settled: every frame put in a FastVirtualBus's queue, by any sender, is in
    flight until its receiver has asked for the next frame or shut down; an answer sent while
    handling a frame is in flight before that frame is done; plain queues do not count."""
    channel = unique_channel()

    def settled() -> bool:
        return wait_until_settled(channel, 0.0)

    only = [{"can_id": 0x181, "can_mask": 0x7FF, "extended": False}]
    with (
        FastVirtualBus(channel) as a,
        FastVirtualBus(channel) as b,
        can.Bus(interface="virtual", channel=channel) as plain,  # never read
    ):
        assert settled()
        a.send(_frame(0x80, b""))
        assert not settled()  # in b's queue
        assert b.recv(1.0) is not None
        assert not settled()  # b handles it
        b.send(_frame(0x181, b"\x01"))  # its answer, to a (and plain)
        assert b.recv(0.0) is None
        assert not settled()  # b is done; its answer is not
        assert a.recv(1.0) is not None and not settled()
        assert a.recv(0.0) is None and settled()
        plain.send(_frame(0x80, b""))  # a plain sender's frames count too
        assert not settled()
        assert a.recv(1.0) is not None and b.recv(1.0) is not None
        assert a.recv(0.0) is None and b.recv(0.0) is None and settled()
        with FastVirtualBus(channel, can_filters=only) as filtered:
            plain.send(_frame(0x281, b"\x01"))  # filtered out: handled as it is skipped
            plain.send(_frame(0x181, b"\x02"))
            got = filtered.recv(1.0)
            assert got is not None and got.arbitration_id == 0x181
            for bus in (a, b, a, b):
                assert bus.recv(1.0) is not None
            assert not settled()  # filtered holds its 0x181
            assert filtered.recv(0.0) is None
            assert a.recv(0.0) is None and b.recv(0.0) is None and settled()
            plain.send(_frame(0x80, b""))
        assert not settled()  # a and b have it; filtered left with its copy
        b.shutdown()  # frames left in a closed bus are no longer in flight
        assert a.recv(1.0) is not None and a.recv(0.0) is None and settled()
    assert wait_until_settled(channel, 0.0)  # no bus on the channel any more
