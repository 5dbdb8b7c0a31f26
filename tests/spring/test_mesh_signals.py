"""gmsh's initialisation resets the process's signal dispositions; a mesh must not.

Each check runs in a child process, so that a regression kills the child (exit by SIGPIPE),
not the test worker.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

SRC = str(Path(__file__).resolve().parents[2] / "src")

_CHILD = textwrap.dedent(
    """
    import os, signal, sys, threading
    sys.path.insert(0, {src!r})
    from kneesea.spring.mesh import MeshSettings, mesh_outline
    from kneesea.spring.outline import Outline

    signal.signal(signal.SIGTERM, lambda *_: None)  # a handler Python installed, as `run` does
    term = signal.getsignal(signal.SIGTERM)

    def mesh():
        mesh_outline(Outline(0.02, 0.01, ()), MeshSettings(size_m=4e-3, coarse_factor=1.0))

    if {in_thread!r}:  # as in a Dask worker: not the main thread
        t = threading.Thread(target=mesh)
        t.start()
        t.join()
    else:
        mesh()
    r, w = os.pipe()
    os.close(r)
    try:
        os.write(w, b"x")  # SIGPIPE still ignored: EPIPE, not death by signal
    except BrokenPipeError:
        pass
    else:
        sys.exit(5)
    os.kill(os.getpid(), signal.SIGTERM)  # Python's handler still installed: no death
    sys.exit(0 if signal.getsignal(signal.SIGTERM) is term else 6)
    """
)


def _run(in_thread: bool) -> subprocess.CompletedProcess[str]:
    code = _CHILD.format(src=SRC, in_thread=in_thread)
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )


def test_a_mesh_leaves_sigpipe_ignored_and_python_handlers_installed() -> None:
    done = _run(in_thread=False)
    assert done.returncode == 0, (done.returncode, done.stderr)


def test_a_mesh_in_a_worker_thread_leaves_the_dispositions_too() -> None:
    done = _run(in_thread=True)
    assert done.returncode == 0, (done.returncode, done.stderr)
