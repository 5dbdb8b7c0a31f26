"""kneesea.cluster: a local cluster, or a scheduler started as a separate process."""

from __future__ import annotations

import math
import os
import socket

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from kneesea.app import options as K
from kneesea.app.cli import build_app
from kneesea.cluster import (
    SchedulerAddress,
    balanced_chunks,
    check_scheduler_address,
    dask_client,
)
from kneesea.model.validation import InputError


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize(
    ("given", "address"),
    [
        ("tcp://127.0.0.1:8786", "tcp://127.0.0.1:8786"),
        ("127.0.0.1:8786", "tcp://127.0.0.1:8786"),
        ("tls://sched.lab:1", "tls://sched.lab:1"),
        (" tcp://[::1]:65535 ", "tcp://[::1]:65535"),
    ],
)
def test_scheduler_addresses_are_normalised(given, address):
    assert check_scheduler_address(given) == address
    assert K.SCHEDULER.check("--scheduler", given) == address


@pytest.mark.parametrize(
    "bad", ["", "localhost", "tcp://host", "tcp://host:0", "tcp://host:65536", "http://h:1", 8786]
)
def test_malformed_scheduler_address_is_one_line(bad):
    with pytest.raises(InputError) as err:
        K.SCHEDULER.check("--scheduler", bad)
    line = str(err.value)
    assert line.startswith("--scheduler = ") and "\n" not in line
    assert SchedulerAddress().describe() in line


@pytest.mark.parametrize("bad", [0, -1, 257, 1.5, True])
def test_worker_count_outside_the_range_is_refused(bad):
    with pytest.raises(InputError, match="--workers"):
        K.WORKERS.check("--workers", bad)
    with pytest.raises(InputError, match="--workers"), dask_client(workers=bad):
        pass  # pragma: no cover


def test_cli_refuses_a_bad_scheduler_with_exit_2(tmp_path):
    result = CliRunner().invoke(
        build_app(), ["spring", "sweep", "--out", str(tmp_path), "--scheduler", "nowhere"]
    )
    assert result.exit_code == 2
    assert "--scheduler = 'nowhere' is not allowed" in result.output


def test_unreachable_scheduler_is_refused_input(monkeypatch):
    monkeypatch.setattr("kneesea.cluster.SCHEDULER_TIMEOUT_S", 0.5)
    with (
        pytest.raises(InputError, match="cannot be reached"),
        dask_client(scheduler=f"127.0.0.1:{_free_port()}"),
    ):
        pass  # pragma: no cover


def test_local_thread_cluster_computes():
    with dask_client(workers=2, processes=False) as client:
        assert sorted(client.gather(client.map(math.factorial, range(4)))) == [1, 1, 2, 6]
        assert len(client.scheduler_info()["workers"]) == 2


def test_a_scheduler_in_a_separate_process_runs_tasks(remote_client):
    client = remote_client
    assert client.gather(client.map(math.factorial, [3, 4])) == [6, 24]
    pids = client.run(os.getpid)
    assert os.getpid() not in pids.values()


@settings(max_examples=200, deadline=None)
@given(
    n=st.integers(0, 2000),
    workers=st.integers(1, 16),
    max_size=st.integers(1, 300),
    per_worker=st.integers(1, 8),
)
def test_balanced_chunks_cover_the_items_in_order_evenly(n, workers, max_size, per_worker):
    chunks = balanced_chunks(list(range(n)), workers, max_size=max_size, per_worker=per_worker)
    assert [x for c in chunks for x in c] == list(range(n))  # all, once, in order
    sizes = [len(c) for c in chunks]
    assert all(s >= 1 for s in sizes) and (not sizes or max(sizes) - min(sizes) <= 1)
    assert len(chunks) == min(n, max(-(-n // max_size), per_worker * workers))
    assert all(s <= max_size for s in sizes)


def test_local_workers_run_without_the_statistical_profiler():
    """It would cost each worker ≈ 1.5 % of a core (kneesea.cluster._LOCAL_CONFIG)."""
    import dask

    with dask_client(workers=1, processes=False) as client:
        enabled = client.run(lambda: dask.config.get("distributed.worker.profile.enabled"))
        assert list(enabled.values()) == [False]
        (worker,) = client.cluster.workers.values()
        assert worker.profile_recent["count"] == 0  # nothing sampled
