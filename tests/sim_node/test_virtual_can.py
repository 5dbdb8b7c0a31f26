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

from kneesea.sim.virtual_can import INTERFACE, FastVirtualBus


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
