"""Benchmark of the real-time rate over the simulated EPOS in its own process (issue 11).

1. ``runtime.sim_node_sync_answer_{p50,p99}_s`` — how long the simulated node (its own
   process, UDP-multicast CAN, the real-time priority ``kneesea run`` gives it) takes to answer
   a SYNC with both TPDOs: a bare python-can bus in this process sends SYNC at 200 Hz and
   times the arrival of the second TPDO. The anchor is the transport's own floor, measured in
   the same run: a bare python-can SYNC → two-frame echo between two processes (a child
   that answers every SYNC with two frames at once), p99. Issue 11 asks ≤ 1 ms p99.
2. ``runtime.sim_bus_*_{200,500,1000}hz`` — ``kneesea run --backend sim --mode
   variable-impedance`` itself (:func:`kneesea.app.run_backend.execute_run`, its defaults:
   pipelined cycle, SCHED_FIFO where permitted), for ``SESSION_S`` seconds at each rate,
   calibration included: the achieved rate (cycles / (cycles + skipped) × nominal), the
   fraction of deadlines skipped, the lateness p99, the compute p50 and whether a safe stop
   latched (1) or not (0). Issue 11 aims at 1 kHz with < 1 % skipped.

The load average is recorded beside them (``runtime.sim_bus_load_1min``), and whether the OS
granted SCHED_FIFO (``runtime.realtime_granted``, 1 or 0): on a shared machine these figures
are indicative only; ``bench/soak.py`` runs the long sessions.
"""

from __future__ import annotations

import os
import random
import subprocess
import sys
import time

import numpy as np
from run import record

__all__ = ["run"]

RATES_HZ = (200.0, 500.0, 1000.0)
SESSION_S = 10.0
SYNCS = 1000


def _group() -> tuple[str, int]:
    rng = random.SystemRandom()
    return f"239.255.{rng.randrange(1, 255)}.{rng.randrange(1, 255)}", rng.randrange(40_000, 60_000)


_ECHO = """
import sys
import can
from kneesea.runtime.realtime import NODE_PRIORITY, realtime

bus = can.Bus(interface="udp_multicast", channel=sys.argv[1], port=int(sys.argv[2]))
tpdo1 = can.Message(arbitration_id=0x181, data=bytes(8), is_extended_id=False)
tpdo2 = can.Message(arbitration_id=0x281, data=bytes(4), is_extended_id=False)
with realtime(NODE_PRIORITY):  # as the simulated node runs
    print("ready", flush=True)
    while True:
        msg = bus.recv(1.0)
        if msg is None:
            continue
        if msg.arbitration_id == 0x080:
            bus.send(tpdo1)
            bus.send(tpdo2)
        elif msg.arbitration_id == 0x7FF:
            break
bus.shutdown()
"""
"""A bare python-can process answering every SYNC with two frames at once (at the node's
priority)."""


def _answer_times(bus, n: int, period_s: float) -> np.ndarray:
    """Send ``n`` SYNCs at ``period_s``; the time (s) from each to its second TPDO."""
    import can

    sync = can.Message(arbitration_id=0x080, data=b"", is_extended_id=False)
    out = []
    due = time.monotonic()
    for _ in range(n):
        due += period_s
        while (left := due - time.monotonic()) > 0:
            time.sleep(left)
        while bus.recv(0.0) is not None:  # anything left from before
            pass
        t0 = time.perf_counter()
        bus.send(sync)
        seen = 0
        while seen != 3:
            msg = bus.recv(0.05)
            if msg is None:
                break
            seen |= {0x181: 1, 0x281: 2}.get(msg.arbitration_id, 0)
        if seen == 3:
            out.append(time.perf_counter() - t0)
    return np.asarray(out)


def _node_records() -> list[dict]:
    import can

    from kneesea.model.params import paper_control_loop
    from kneesea.rig.process import open_sim_process_session
    from kneesea.runtime.realtime import DEFAULT_PRIORITY, NODE_PRIORITY, realtime

    period = 0.005
    # The transport's floor: SYNC → two frames between two bare python-can processes.
    group, port = _group()
    with subprocess.Popen(
        [sys.executable, "-c", _ECHO, group, str(port)], stdout=subprocess.PIPE, text=True
    ) as echo:
        assert echo.stdout is not None
        echo.stdout.readline()
        bus = can.Bus(interface="udp_multicast", channel=group, port=port)
        try:
            with realtime(DEFAULT_PRIORITY):
                floor = _answer_times(bus, SYNCS, period)
            bus.send(can.Message(arbitration_id=0x7FF, data=b"", is_extended_id=False))
            echo.wait(5.0)
        finally:
            bus.shutdown()
            if echo.poll() is None:
                echo.kill()
    # The simulated node, configured and enabled by the driver, answering the same SYNCs.
    session = open_sim_process_session(
        spring=3, loop=paper_control_loop(), realtime_priority=NODE_PRIORITY
    )
    try:
        session.drive.enable()
        group, port = session.channel.split(":")
        raw = can.Bus(interface="udp_multicast", channel=group, port=int(port))
        try:
            with realtime(DEFAULT_PRIORITY) as status:
                node = _answer_times(raw, SYNCS, period)
        finally:
            raw.shutdown()
        session.drive.disable()
    finally:
        session.close()
    floor_p99 = float(np.percentile(floor, 99))
    return [
        record("runtime.sim_node_sync_answer_p50_s", float(np.percentile(node, 50)), "s"),
        record(
            "runtime.sim_node_sync_answer_p99_s",
            float(np.percentile(node, 99)),
            "s",
            anchor_value=floor_p99,
        ),
        record("runtime.sim_node_sync_answer_missing", 1.0 - node.size / SYNCS, "-"),
        record("runtime.udp_multicast_sync_echo_p50_s", float(np.percentile(floor, 50)), "s"),
        record("runtime.udp_multicast_sync_echo_p99_s", floor_p99, "s"),
        record("runtime.realtime_granted", float(status.granted), "-"),
    ]


def _session_records() -> list[dict]:
    from kneesea.app.run_backend import ModeChoice, RunOptions, execute_run

    out = [record("runtime.sim_bus_load_1min", os.getloadavg()[0], "-")]
    for rate in RATES_HZ:
        opts = RunOptions(mode=ModeChoice.VARIABLE_IMPEDANCE, rate_hz=rate, duration_s=SESSION_S)
        report = execute_run(opts, echo=lambda _: None)
        t = report.result.timing
        deadlines = max(t.cycles + t.skipped, 1)
        tag = f"{int(rate)}hz"
        out += [
            record(
                f"runtime.sim_bus_achieved_rate_{tag}",
                rate * t.cycles / deadlines,
                "Hz",
                anchor_value=rate,
            ),
            record(f"runtime.sim_bus_skipped_fraction_{tag}", t.skipped / deadlines, "-"),
            record(f"runtime.sim_bus_lateness_p99_{tag}", t.lateness_s.p99, "s"),
            record(
                f"runtime.sim_bus_compute_p50_{tag}", t.compute_s.p50, "s", anchor_value=1 / rate
            ),
            record(f"runtime.sim_bus_stopped_{tag}", float(bool(report.result.latched)), "-"),
        ]
        out[-1]["latched"] = [r.value for r in report.result.latched]
    return out


def run() -> list[dict]:
    """The records of this module."""
    return _node_records() + _session_records()


if __name__ == "__main__":
    for r in run():
        print(r)
