"""The simulated node's side of the bus: a gated python-canopen network and node-time tasks.

Every frame the simulated EPOS sends or receives passes :class:`GatedNetwork`, which asks the
node (a :class:`NodeGate`) whether it may pass — that is where fault injection and the NMT
state act — and lets it see SYNC, RPDO and heartbeat frames, which python-canopen's
``LocalNode`` does not handle itself. Periodic frames python-canopen would send from a
wall-clock thread (the heartbeat producer) become :class:`NodeTimedTask` objects that the
node sends on its own (simulated) time.
"""

from __future__ import annotations

import logging
from typing import Any, Protocol

import can
import canopen

from kneesea.hal.epos.od import SYNC_COB_ID

__all__ = ["GatedNetwork", "NodeGate", "NodeTimedTask"]

logger = logging.getLogger(__name__)


class NodeGate(Protocol):
    """What :class:`GatedNetwork` asks of the node (all called on the bus threads)."""

    def _admit_tx(self, can_id: int, data: bytes) -> bool: ...

    def _admit_rx(self, can_id: int) -> bool: ...

    def _before_dispatch(self, can_id: int, data: bytearray, timestamp: float = 0.0) -> None: ...

    def _after_dispatch(self, can_id: int, data: bytearray) -> None: ...

    def _on_sync_isolated(self) -> None: ...

    def _add_task(self, can_id: int, data: bytes, period_s: float) -> NodeTimedTask: ...

    def _remove_task(self, task: NodeTimedTask) -> None: ...


class NodeTimedTask:
    """A periodic frame on the node's own time (python-canopen's heartbeat task goes here)."""

    def __init__(
        self, owner: NodeGate, can_id: int, data: bytes, period_s: float, due_s: float
    ) -> None:
        self.owner = owner
        self.can_id = can_id
        self.data = bytes(data)
        self.period_s = period_s
        self.due_s = due_s

    def update(self, data: Any) -> None:
        self.data = bytes(data)

    def stop(self) -> None:
        self.owner._remove_task(self)


class GatedNetwork(canopen.Network):
    """The node's network: every frame in or out passes the simulated node's gate."""

    NOTIFIER_CYCLE = 0.1  # s; bounds how long stop() waits for the receive thread

    def __init__(self, owner: NodeGate) -> None:
        super().__init__()
        self._owner = owner

    def send_message(self, can_id: int, data: Any, remote: bool = False) -> None:
        if self._owner._admit_tx(can_id, bytes(data)):
            self.raw_send(can_id, bytes(data))

    def raw_send(self, can_id: int, data: bytes) -> None:
        """Send without the gate (frames already decided on)."""
        try:
            super().send_message(can_id, data)
        except (can.CanError, RuntimeError) as exc:  # bus closed while stopping
            logger.debug("simulated EPOS could not send 0x%03X: %s", can_id, exc)

    def send_periodic(self, can_id: int, data: Any, period: float, remote: bool = False) -> Any:
        return self._owner._add_task(can_id, bytes(data or b""), period)

    def notify(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if not self._owner._admit_rx(can_id):
            if can_id == SYNC_COB_ID:
                self._owner._on_sync_isolated()
            return
        self._owner._before_dispatch(can_id, data, timestamp)
        super().notify(can_id, data, timestamp)
        self._owner._after_dispatch(can_id, data)
