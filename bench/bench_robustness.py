"""Benchmark of the robustness Monte Carlo (issue 14 item 4): throughput and scaling on Dask.

The same work (:data:`SAMPLES` closed-loop samples of the PI, spring 3, 200 Hz: each a 3 s
simulation on the compiled kernel plus the sample's linear port impedance) through the same
code path (:func:`~kneesea.experiments.robustness.run_robustness`, its ``elapsed_s``: first
task sent to last outcome back, the workers warmed before) on a local cluster of 1 and of 2
worker processes. Both clusters are up for the whole run and the measurements alternate
1, 2, 1, 2, … (:data:`REPEATS` each, the median kept), so a change of the machine's load
during the run hits both alike.

* ``robustness.samples_per_s.{1_worker,2_workers}`` and ``robustness.scaling_efficiency``
  = rate₂ / (2 rate₁) (anchor 0.8, the issue's target: ratio ≤ 1 meets it).
* Why it is what it is — the efficiency is the product of two ratios, each recorded:
  ``robustness.worker_cpu_s_per_sample.*`` (the workers' CPU seconds per sample; the 2-worker
  record's anchor is the 1-worker one, ratio ≈ 1 means no parallel overhead in the workers)
  and ``robustness.worker_cpu_share.*`` (worker CPU seconds / (workers × wall): the share of
  its core each worker got; below 1 when other processes — the machine's other users, the
  scheduler and client — take CPU). rate = share × workers / (CPU per sample).
* ``robustness.worker_busy_fraction.*`` — the tasks' compute time (Dask's task stream) /
  (workers × wall): the gaps between tasks and the idle tail (1 − it) — and, from it, the
  efficiency a quiet machine would give, ``robustness.scaling_efficiency_at_full_share`` =
  (busy₂/busy₁)·(cpu₁/cpu₂): what remains of the efficiency when every worker has its core
  (derived: the measured rates are what they are).
* ``robustness.10000_samples_s`` — with ``--full``, 10 000 samples on 2 workers (target
  ≤ 120 s: the anchor, so ratio > 1 meets it); without, extrapolated from the 2-worker rate
  (named ``…_extrapolated``); ``robustness.10000_samples_s_idle_2_cores`` from the CPU cost.

Every record carries ``load_1min``, the machine's load average when it was taken: on a
shared machine the rates are indicative only (the CPU per sample much less so).
"""

from __future__ import annotations

import os
import statistics
import time
from contextlib import ExitStack
from typing import Any

from run import record

from kneesea.cluster import dask_client
from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.controller_comparison import controller_set
from kneesea.experiments.robustness import run_robustness
from kneesea.synthesis.controllers import ControllerKind

__all__ = ["run"]

TARGET_10K_S = 120.0
TARGET_EFFICIENCY = 0.8
SAMPLES = 600
REPEATS = 3


def _once(client: Any, tc: Any, workers: int) -> tuple[float, float, float]:
    """(wall s, worker CPU s, tasks' compute s) of one Monte Carlo of :data:`SAMPLES` samples."""
    from distributed import get_task_stream

    cpu0 = sum(client.run(time.process_time).values())
    with get_task_stream(client) as stream:
        res = run_robustness(client, [tc], samples=SAMPLES, structured=False)
    cpu = sum(client.run(time.process_time).values()) - cpu0
    assert res.workers == workers and res.controllers[0].samples == SAMPLES
    busy = sum(
        ss["stop"] - ss["start"]
        for task in stream.data
        for ss in task.get("startstops", ())
        if ss.get("action") == "compute"
    )
    return res.elapsed_s, cpu, busy


def _with_load(r: dict) -> dict:
    r["load_1min"] = round(os.getloadavg()[0], 2)
    return r


def run(full: bool = False) -> list[dict]:
    """Samples per second on 1 and 2 workers, alternated; 10 000 samples with ``full``."""
    cfg = ExperimentConfig()
    tc = controller_set(cfg, 3, 200.0, (ControllerKind.PI,))[0][0]
    wall: dict[int, list[float]] = {1: [], 2: []}
    cpu: dict[int, list[float]] = {1: [], 2: []}
    busy: dict[int, list[float]] = {1: [], 2: []}
    with ExitStack() as stack:
        clients = {w: stack.enter_context(dask_client(workers=w)) for w in (1, 2)}
        for w, client in clients.items():
            client.wait_for_workers(w)
            run_robustness(client, [tc], samples=4 * w, structured=False)  # start-up untimed
        for _ in range(REPEATS):
            for w, client in clients.items():
                t, c, b = _once(client, tc, w)
                wall[w].append(t)
                cpu[w].append(c)
                busy[w].append(b / (w * t))
    t1, t2 = statistics.median(wall[1]), statistics.median(wall[2])
    c1, c2 = (statistics.median(cpu[w]) / SAMPLES for w in (1, 2))
    r1, r2 = SAMPLES / t1, SAMPLES / t2
    u1, u2 = statistics.median(busy[1]), statistics.median(busy[2])
    records = [
        record("robustness.samples_per_s.1_worker", r1, "1/s"),
        record("robustness.samples_per_s.2_workers", r2, "1/s"),
        record("robustness.scaling_efficiency", r2 / (2 * r1), "-", TARGET_EFFICIENCY),
        record("robustness.worker_cpu_s_per_sample.1_worker", c1, "s"),
        record("robustness.worker_cpu_s_per_sample.2_workers", c2, "s", c1),
        record("robustness.worker_cpu_share.1_worker", c1 * SAMPLES / t1, "-"),
        record("robustness.worker_cpu_share.2_workers", c2 * SAMPLES / (2 * t2), "-"),
        record("robustness.worker_busy_fraction.1_worker", u1, "-"),
        record("robustness.worker_busy_fraction.2_workers", u2, "-"),
        # what the efficiency is when each worker has its core (a quiet machine): the tasks
        # keep the workers as busy as measured, and a sample costs the CPU it costs
        record(
            "robustness.scaling_efficiency_at_full_share",
            (u2 / u1) * (c1 / c2),
            "-",
            TARGET_EFFICIENCY,
        ),
        # what 10 000 samples take on 2 idle cores at the measured CPU cost per sample
        record("robustness.10000_samples_s_idle_2_cores", 10_000 * c2 / 2, "s", TARGET_10K_S),
    ]
    # the efficiency's ratio is anchor/value = 0.8/efficiency: ≤ 1 meets the target
    if full:
        t0 = time.perf_counter()
        with dask_client(workers=2) as client:
            run_robustness(client, [tc], samples=10_000, structured=False)
        records.append(
            record("robustness.10000_samples_s", time.perf_counter() - t0, "s", TARGET_10K_S)
        )
    else:
        records.append(
            record("robustness.10000_samples_s_extrapolated", 10_000 / r2, "s", TARGET_10K_S)
        )
    return [_with_load(r) for r in records]
