"""Fixtures shared across test directories: a Dask scheduler and worker as separate processes,
and mappings whose values are made on first use."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Hashable, Iterator, Mapping
from pathlib import Path
from typing import Any, Generic, TypeVar

import pytest

SRC = str(Path(__file__).resolve().parents[1] / "src")
DASK = str(Path(sys.executable).with_name("dask"))


K = TypeVar("K", bound=Hashable)
V = TypeVar("V")


class OnDemand(Mapping[K, V], Generic[K, V]):
    """A mapping over fixed ``keys`` whose value for a key is ``make(key)``, made on its first
    lookup and kept: a test worker that uses one of several costly designs makes only that
    one. Iterating, ``values()`` or ``items()`` make them all (the mapping is never partial).
    """

    def __init__(self, keys: tuple[K, ...], make: Callable[[K], V]) -> None:
        self._keys = keys
        self._make = make
        self._made: dict[K, V] = {}

    def __getitem__(self, key: K) -> V:
        if key not in self._keys:
            raise KeyError(key)
        if key not in self._made:
            self._made[key] = self._make(key)
        return self._made[key]

    def __iter__(self) -> Iterator[K]:
        return iter(self._keys)

    def __len__(self) -> int:
        return len(self._keys)


@pytest.fixture(scope="session")
def on_demand() -> type[OnDemand[Any, Any]]:
    """:class:`OnDemand`: ``on_demand(keys, make)``."""
    return OnDemand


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
