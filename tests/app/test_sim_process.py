"""The simulated node's own process (kneesea.rig.process): it ends with its parent."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

_PARENT = """
import multiprocessing, sys, time
from kneesea.rig.process import open_sim_process_session
from kneesea.model.params import paper_control_loop

if __name__ == "__main__":
    session = open_sim_process_session(spring=3, loop=paper_control_loop())
    print(*[p.pid for p in multiprocessing.active_children() if p.name == "kneesea-sim-node"])
    sys.stdout.flush()
    time.sleep(600)
"""


def _gone(pid: int) -> bool:
    """No such process, or only its zombie (it has ended; its new parent has not reaped it)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return True
    return stat.rsplit(")", 1)[1].split()[0] == "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_the_node_process_ends_within_a_second_of_its_parents_sigkill(tmp_path):
    """``kill -9`` of the process that opened the session: the node's process is gone 1 s
    later (it watches its parent from its first moment, not only from a pipe read)."""
    parent = subprocess.Popen(
        [sys.executable, "-c", _PARENT], stdout=subprocess.PIPE, text=True, cwd=tmp_path
    )
    child = None
    try:
        assert parent.stdout is not None
        line = parent.stdout.readline()  # the start-up (imports, compiling) may take a while
        child = int(line.split()[0])
        assert not _gone(child)
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=30)
        killed = time.monotonic()
        while not _gone(child) and time.monotonic() - killed < 5.0:
            time.sleep(0.02)
        assert _gone(child)
        assert time.monotonic() - killed <= 1.0
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        if parent.stdout is not None:
            parent.stdout.close()
        if child is not None and not _gone(child):
            os.kill(child, signal.SIGKILL)
