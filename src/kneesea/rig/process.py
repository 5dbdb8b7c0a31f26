"""The simulated orthosis in its own process, on a UDP-multicast CAN bus, for real-time runs.

In one Python process the simulated EPOS (its plant, its CANopen stack) and the control loop
share one interpreter lock: on a loaded two-core machine the loop's compute time then
carries the node's. :func:`open_sim_process_session` starts the plant and the node in a child
process (``multiprocessing`` spawn) on python-can's ``udp_multicast`` interface — a
CAN bus between processes of one host — with a random group and port per session, so that
concurrent sessions never hear each other. The driver in the parent talks to it exactly as
to the in-process node or to a real EPOS. The returned :class:`SimSession` is the same as
the in-process one; its ``node`` and ``walk`` forward the few calls the application makes
(fault injection, the person's walk, the drive's state) over a pipe.
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import multiprocessing.connection
import os
import random
import threading
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

from kneesea.hardware.config import CycleMode
from kneesea.model.params import ControlLoopParams, LegParams, SEAParams
from kneesea.rig.session import SimSession, build_sim_orthosis, drive_config, wearer_leg
from kneesea.sim.walk import Walk

__all__ = ["NodeProcessSpec", "open_sim_process_session"]


@dataclass(frozen=True)
class NodeProcessSpec:
    """What the child process builds."""

    spring: int
    rate_hz: float
    human_stiffness_nm_per_rad: float
    human_damping_nm_s_per_rad: float
    cycle_s: float
    group: str
    port: int
    seed: int | None
    realtime_priority: int | None = None
    """``SCHED_FIFO`` priority of the node's threads (None: ordinary scheduling)."""
    sea: SEAParams | None = None
    """The simulated actuator (None: the paper's with ``spring``), e.g. from ``--config``."""


def _exit_with_parent() -> None:  # pragma: no cover - child
    """End this process as soon as the parent's does (however it ends, even ``kill -9``).

    The pipe to the parent would tell too, but only to a ``recv`` that is waiting; the
    parent's sentinel (readable once it is gone) is watched from the first moment of the
    child, through the start-up, on a thread of its own. There is nothing to save: the
    node's state is simulated and its bus is the parent's.
    """
    parent = multiprocessing.parent_process()
    if parent is None:
        return

    def watch() -> None:
        multiprocessing.connection.wait([parent.sentinel])
        os._exit(0)

    threading.Thread(target=watch, name="kneesea-sim-parent-watch", daemon=True).start()


def _child(conn: Connection, spec: NodeProcessSpec) -> None:  # pragma: no cover - child
    _exit_with_parent()
    os.environ["CAN_CONFIG"] = json.dumps({"port": spec.port})
    from kneesea.model.params import paper_sea
    from kneesea.runtime.realtime import realtime
    from kneesea.sim.epos_node import SimulatedEpos

    orthosis = build_sim_orthosis(
        sea=spec.sea if spec.sea is not None else paper_sea(spec.spring),
        rate_hz=spec.rate_hz,
        human_stiffness_nm_per_rad=spec.human_stiffness_nm_per_rad,
        human_damping_nm_s_per_rad=spec.human_damping_nm_s_per_rad,
        cycle_s=spec.cycle_s,
    )
    node = SimulatedEpos(
        orthosis.plant,
        orthosis.node_config,
        interface="udp_multicast",
        channel=spec.group,
        seed=spec.seed,
    )
    node.start()
    with realtime(spec.realtime_priority):  # after the start-up (compiling, building) work
        conn.send(("ready", time.monotonic() - node.time_s))
        _serve(conn, node, orthosis.walk)


def _serve(conn: Connection, node: Any, walk: Walk) -> None:  # pragma: no cover - child
    from kneesea.sim.epos_faults import SimFault

    while True:
        try:
            cmd, args, kwargs = conn.recv()
        except EOFError:
            node.stop()
            return
        try:
            if cmd == "stop":
                node.stop()
                conn.send(("ok", None))
                return
            if cmd == "inject":
                node.inject(SimFault(args[0]), **kwargs)
                result: Any = None
            elif cmd == "clear":
                node.clear(SimFault(args[0]))
                result = None
            elif cmd == "begin":
                walk.begin(*args)
                result = None
            elif cmd == "perturb":
                walk.perturb(*args)
                result = None
            elif cmd == "state":
                result = {
                    "device_state": node.device_state.name,
                    "emcy_log": list(node.emcy_log),
                    "time_s": node.time_s,
                    "setpoint_rpm": node.velocity_setpoint_rpm,
                    "faults": sorted(f.value for f in node.active_faults),
                }
            else:
                raise ValueError(f"unknown command {cmd!r}")
            conn.send(("ok", result))
        except Exception as exc:
            conn.send(("error", repr(exc)))


class _Remote:
    """The parent's end of the pipe (one call at a time)."""

    def __init__(self, conn: Connection, process: Any, offset_s: float) -> None:
        self._conn = conn
        self._process = process
        self.offset_s = offset_s
        self._lock = threading.Lock()

    def call(self, cmd: str, *args: Any, **kwargs: Any) -> Any:
        with self._lock:
            self._conn.send((cmd, args, kwargs))
            status, value = self._conn.recv()
        if status != "ok":
            raise RuntimeError(f"simulated node process: {cmd} failed: {value}")
        return value

    def stop(self) -> None:
        with contextlib.suppress(OSError, EOFError, RuntimeError):
            self.call("stop")
        self._process.join(timeout=5.0)
        if self._process.is_alive():
            self._process.kill()
            self._process.join()


class RemoteNode:
    """The child's :class:`~kneesea.sim.epos_node.SimulatedEpos`, as the application uses it."""

    def __init__(self, remote: _Remote) -> None:
        self._remote = remote

    @property
    def time_s(self) -> float:
        """Node (plant) time: the child's monotonic clock less its offset (s)."""
        return time.monotonic() - self._remote.offset_s

    def inject(self, fault: Any, **params: float) -> None:
        """Start injecting ``fault`` (a :class:`~kneesea.sim.epos_faults.SimFault`)."""
        self._remote.call("inject", fault.value, **params)

    def clear(self, fault: Any) -> None:
        """Stop injecting ``fault``."""
        self._remote.call("clear", fault.value)

    @property
    def device_state(self) -> Any:
        """The node's device state."""
        from kneesea.hal.epos.state_machine import DeviceState

        return DeviceState[self._remote.call("state")["device_state"]]

    @property
    def emcy_log(self) -> tuple[tuple[float, int], ...]:
        """EMCY codes raised, as (node time s, code)."""
        return tuple(tuple(x) for x in self._remote.call("state")["emcy_log"])

    @property
    def velocity_setpoint_rpm(self) -> int:
        """The active velocity set-point (rpm)."""
        return int(self._remote.call("state")["setpoint_rpm"])

    def stop(self) -> None:
        """Stop the node and its process."""
        self._remote.stop()


class RemoteWalk(Walk):
    """A local replica of the child's :class:`Walk` that forwards ``begin`` and ``perturb``."""

    def __init__(self, leg: LegParams, cycle_s: float, remote: _Remote) -> None:
        super().__init__(leg, cycle_s)
        self._remote = remote

    def begin(self, plant_time_s: float, runtime_time_s: float) -> None:
        """Start walking, here and in the child."""
        super().begin(plant_time_s, runtime_time_s)
        self._remote.call("begin", plant_time_s, runtime_time_s)

    def perturb(self, plant_time_s: float, amplitude_rad: float, duration_s: float) -> None:
        """A jerk of the person, here and in the child."""
        super().perturb(plant_time_s, amplitude_rad, duration_s)
        self._remote.call("perturb", plant_time_s, amplitude_rad, duration_s)


def open_sim_process_session(
    *,
    spring: int,
    loop: ControlLoopParams,
    human_stiffness_nm_per_rad: float = 10.0,
    human_damping_nm_s_per_rad: float = 1.0,
    cycle_s: float = 2.2,
    seed: int | None = 0,
    start_timeout_s: float = 180.0,
    cycle_mode: CycleMode = CycleMode.WAIT_FOR_FEEDBACK,
    realtime_priority: int | None = None,
    sea: SEAParams | None = None,
) -> SimSession:
    """Plant and simulated EPOS in a child process; the driver here, connected (disabled).

    Real time only (the child runs on its monotonic clock). ``realtime_priority``: the
    child's threads ask for ``SCHED_FIFO`` at this priority once started
    (:func:`kneesea.runtime.realtime.realtime`; None: ordinary scheduling). The child ends
    with this process, however this one ends.
    """
    import canopen

    from kneesea.hardware import EposDrive

    rng = random.SystemRandom()
    group = f"239.255.{rng.randrange(1, 255)}.{rng.randrange(1, 255)}"
    port = rng.randrange(40_000, 60_000)
    spec = NodeProcessSpec(
        spring,
        loop.rate_hz,
        human_stiffness_nm_per_rad,
        human_damping_nm_s_per_rad,
        cycle_s,
        group,
        port,
        seed,
        realtime_priority,
        sea,
    )
    ctx = multiprocessing.get_context("spawn")
    parent, child = ctx.Pipe()
    process = ctx.Process(target=_child, args=(child, spec), name="kneesea-sim-node", daemon=True)
    process.start()
    if not parent.poll(start_timeout_s):
        process.kill()
        raise RuntimeError(f"the simulated node process did not start within {start_timeout_s:g} s")
    status, offset = parent.recv()
    if status != "ready":
        process.kill()
        raise RuntimeError(f"the simulated node process failed to start: {offset}")
    remote = _Remote(parent, process, float(offset))
    network = canopen.Network()
    try:
        network.connect(interface="udp_multicast", channel=group, port=port)
        # The node answers from another process: wait up to 0.8 period for it.
        drive = EposDrive(
            network, drive_config(loop, feedback_wait_periods=0.8, cycle_mode=cycle_mode)
        )
        drive.connect()
    except BaseException:
        network.disconnect()
        remote.stop()
        raise
    walk = RemoteWalk(wearer_leg(), cycle_s, remote)
    return SimSession(None, RemoteNode(remote), drive, walk, f"{group}:{port}", False, network)
