"""One way to get a Dask client: a local process cluster by default, or a running scheduler.

Every parallel computation of kneesea (the spring sweep, the robustness Monte Carlo, the
twin's sensitivity study) takes an injected ``distributed.Client`` and gets it here, from
:func:`dask_client`:

* without an address, a :class:`distributed.LocalCluster` of ``workers`` worker *processes*
  with one thread each (gmsh and the compiled kernel run one task per process; processes
  sidestep the GIL), on a free dashboard port so that two clusters never clash, without the
  workers' statistical profiler (:data:`_LOCAL_CONFIG`);
* with ``scheduler="tcp://host:8786"``, a client of that scheduler (its workers need kneesea
  installed). An unreachable or malformed address is refused input
  (:class:`~kneesea.model.validation.InputError`, one line, exit code 2 on the command line).

:class:`SchedulerAddress` is the rule of a scheduler address (``--scheduler``): it checks
the form only (scheme, host, port), without importing Dask, so ``--help`` stays fast.

This module imports only :mod:`kneesea.model.validation`; Dask is imported when a client is
made.

Examples
--------
>>> check_scheduler_address("tcp://127.0.0.1:8786"), check_scheduler_address("10.0.0.5:8786")
('tcp://127.0.0.1:8786', 'tcp://10.0.0.5:8786')
>>> check_scheduler_address("tcp://host:99999")
Traceback (most recent call last):
...
kneesea.model.validation.InputError: --scheduler = 'tcp://host:99999' is not allowed: must be a Dask scheduler address [tcp|tls://]HOST:PORT (port 1-65535), e.g. tcp://127.0.0.1:8786
"""

from __future__ import annotations

import contextlib
import itertools
import os
import re
from collections.abc import Iterable, Iterator, Sequence
from typing import Any, TypeVar

from kneesea.model.validation import InputError, ParameterError, Rule, one_line

__all__ = [
    "CHUNKS_PER_WORKER",
    "MAX_WORKERS",
    "SCHEDULER_TIMEOUT_S",
    "SchedulerAddress",
    "as_completed",
    "balanced_chunks",
    "check_scheduler_address",
    "dask_client",
    "default_workers",
]

SCHEDULER_TIMEOUT_S = 10.0
"""How long (s) :func:`dask_client` tries to reach a scheduler before it gives up."""
MAX_WORKERS = 256
"""Most local worker processes :func:`dask_client` starts."""
CHUNKS_PER_WORKER = 8
"""Fewest tasks per worker :func:`balanced_chunks` makes: the idle tail at the end is then at
most an eighth of a worker's share, while the scheduler's cost per task (≈ 1 ms) stays
negligible (with 4, 600 robustness samples on 2 workers left them idle 3.4 % of the time)."""

_T = TypeVar("_T")

_ADDRESS = re.compile(
    r"^(?:(?P<scheme>tcp|tls)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[^\s:/\[\]]+):(?P<port>\d{1,5})$"
)


class SchedulerAddress(Rule):
    """A Dask scheduler address ``[tcp|tls://]HOST:PORT``; a bare ``HOST:PORT`` means TCP.

    The value is returned with its scheme (``tcp://`` added when missing). Only the form is
    checked; whether a scheduler answers there is checked by :func:`dask_client`.
    """

    def check(self, owner: str, field: str, value: object) -> str:
        m = _ADDRESS.match(value.strip()) if isinstance(value, str) else None
        if m is None or not 1 <= int(m["port"]) <= 65535:
            raise ParameterError(owner, field, value, f"must be {self.describe()}")
        return f"{m['scheme'] or 'tcp'}://{m['host']}:{int(m['port'])}"

    def describe(self) -> str:
        return "[tcp|tls://]HOST:PORT (port 1-65535), e.g. tcp://127.0.0.1:8786"


def check_scheduler_address(value: object, option: str = "--scheduler") -> str:
    """``value`` as a scheduler address with its scheme, or :class:`InputError` naming ``option``."""
    try:
        return SchedulerAddress().check(option, "address", value)
    except ParameterError:
        raise InputError(
            option, value, "must be a Dask scheduler address " + SchedulerAddress().describe()
        ) from None


def as_completed(futures: Iterable[Any]) -> Iterator[Any]:
    """The ``futures`` of a :func:`dask_client` client in the order they finish.

    (So that code running tasks on the client need not import Dask itself.)
    """
    from distributed import as_completed as completed

    yield from completed(list(futures))


_LOCAL_CONFIG = {"distributed.worker.profile.enabled": False}
"""Dask settings of a local cluster: no statistical profiler in the workers (it samples each
worker's stack every 10 ms for the dashboard: ≈ 1.5 % of a core per worker, idle or busy,
measured on the 2-core machine — CPU the tasks need)."""


def balanced_chunks(
    items: Sequence[_T], workers: int, *, max_size: int, per_worker: int = CHUNKS_PER_WORKER
) -> list[list[_T]]:
    """``items`` in consecutive chunks of sizes differing by at most one, one task each.

    As few chunks as allowed: at least ``per_worker`` per worker (dynamic scheduling then
    evens out workers of unequal speed; the idle tail at the end is at most one chunk), at
    most ``max_size`` items each, never an empty one.

    Examples
    --------
    >>> [len(c) for c in balanced_chunks(range(10), 2, max_size=100, per_worker=4)]
    [1, 1, 2, 1, 1, 2, 1, 1]
    >>> [len(c) for c in balanced_chunks(range(1000), 1, max_size=80)]
    [77, 77, 77, 77, 77, 77, 76, 77, 77, 77, 77, 77, 77]
    >>> balanced_chunks([1, 2], 4, max_size=100)
    [[1], [2]]
    """
    seq = list(items)
    if not seq:
        return []
    n = max(-(-len(seq) // max(1, max_size)), per_worker * max(1, workers))
    n = min(n, len(seq))
    bounds = [round(i * len(seq) / n) for i in range(n + 1)]
    return [seq[a:b] for a, b in itertools.pairwise(bounds)]


def default_workers() -> int:
    """Local worker processes when none are asked for: the machine's CPU count (≥ 1)."""
    return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def dask_client(
    workers: int | None = None,
    scheduler: str | None = None,
    *,
    processes: bool = True,
    threads_per_worker: int = 1,
) -> Iterator[Any]:
    """A Dask client: connected to ``scheduler`` if given, else on a local cluster.

    Parameters
    ----------
    workers
        Workers of the local cluster (default: :func:`default_workers`); ignored with
        ``scheduler``.
    scheduler
        Address of a running scheduler, e.g. ``tcp://10.0.0.5:8786`` (checked by
        :class:`SchedulerAddress`). Its workers need kneesea installed.
    processes
        Local workers are processes (default) or threads of this process.
    threads_per_worker
        Threads of each local worker (default 1: one task per process at a time).

    Yields
    ------
    distributed.Client
        Closed (and the local cluster shut down) when the ``with`` block ends.

    Raises
    ------
    InputError
        ``--scheduler`` malformed or unreachable, ``--workers`` not a whole number in
        [1, :data:`MAX_WORKERS`].
    """
    import logging

    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        address = check_scheduler_address(scheduler)
        try:
            client = Client(address, timeout=SCHEDULER_TIMEOUT_S)
        except (OSError, ValueError, TimeoutError) as exc:  # nothing answers there
            raise InputError(
                "--scheduler", scheduler, f"cannot be reached ({one_line(str(exc))})"
            ) from None
        with client:
            yield client
        return
    n = workers if workers is not None else default_workers()
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_WORKERS:
        raise InputError("--workers", workers, f"must be a whole number in [1, {MAX_WORKERS}]")
    t = threads_per_worker
    if isinstance(t, bool) or not isinstance(t, int) or t < 1:
        raise InputError("threads_per_worker", threads_per_worker, "must be a whole number >= 1")
    with (
        dask.config.set(_LOCAL_CONFIG),  # read by the workers when they are spawned
        LocalCluster(
            n_workers=n,
            threads_per_worker=threads_per_worker,
            processes=processes,
            dashboard_address=":0",  # any free port: never clash with another cluster
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client
