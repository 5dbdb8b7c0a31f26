"""Fixtures shared across test directories: a Dask scheduler and worker as separate processes."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

SRC = str(Path(__file__).resolve().parents[1] / "src")
DASK = str(Path(sys.executable).with_name("dask"))


def free_port() -> int:
    """A TCP port free on loopback now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="session")
def remote_scheduler() -> Iterator[str]:
    """``dask scheduler`` and one ``dask worker`` (one thread) as separate processes on loopback."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ)
    env["PYTHONPATH"] = SRC  # the worker imports this checkout of kneesea
    common: dict[str, Any] = {
        "env": env,
        "stdout": subprocess.DEVNULL,
        "stderr": subprocess.DEVNULL,
    }
    scheduler = subprocess.Popen(
        [DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
        **common,
    )
    worker = subprocess.Popen(
        [DASK, "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard"],
        **common,
    )
    try:
        yield address
    finally:
        for p in (worker, scheduler):
            p.terminate()
        for p in (worker, scheduler):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:  # pragma: no cover
                p.kill()


@pytest.fixture(scope="session")
def remote_client(remote_scheduler: str) -> Iterator[Any]:
    """``kneesea.cluster.dask_client(scheduler=…)`` of :func:`remote_scheduler`, once the
    scheduler listens and the separate worker has joined."""
    from kneesea.cluster import dask_client
    from kneesea.model.validation import InputError

    address, timeout_s = remote_scheduler, 60.0
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            cm = dask_client(scheduler=address)
            client = cm.__enter__()
            break
        except InputError:  # not listening yet
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)
    try:
        client.wait_for_workers(1, timeout=timeout_s)
        yield client
    finally:
        cm.__exit__(None, None, None)


def pytest_configure(config: pytest.Config) -> None:
    """Under ``pytest -n N``, compile the simulator's numba kernels once, in the controlling
    process, before the workers start: with a cold cache (a fresh clone) each worker and each
    Dask worker a test starts would otherwise compile the same kernels at the same time."""
    if not hasattr(config, "workerinput") and config.getoption("numprocesses", None):
        from kneesea.sim.warm import compile_kernels

        compile_kernels()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Run the modules that hold a test marked ``slow`` first (stable order otherwise).

    ``pytest -n 2`` deals the first tests round robin to its two workers and feeds the rest as
    they finish: with the long end-to-end tests at the front they run beside each other and
    the short ones fill the gaps, instead of one of them starting last and running alone
    while the other worker idles. Whole modules move, so a module's tests stay together and
    its module-scoped fixtures are set up once per worker, as before.
    """
    heavy = {item.path for item in items if item.get_closest_marker("slow") is not None}
    items.sort(key=lambda item: item.path not in heavy)
