"""Benchmark of the robustness Monte Carlo (issue 14 item 4): throughput and scaling on Dask.

* ``robustness.samples_per_s.{1,2}_workers`` — closed-loop samples of one controller (the PI,
  spring 3, 200 Hz; each a 3 s simulation on the compiled kernel plus the sample's linear port
  impedance) per second on 1 and 2 local worker processes; the anchor of the 2-worker record
  is twice the 1-worker rate, so its ratio is the parallel efficiency's inverse … reported
  directly as ``robustness.scaling_efficiency`` (target ≥ 0.8).
* ``robustness.worker_cpu_s_per_sample.*`` — the workers' CPU seconds per sample (load
  hardly changes it: the anchor of the 2-worker record is the 1-worker one, ratio ≈ 1 means no
  parallel overhead), and from it ``robustness.10000_samples_s_idle_2_cores``;
* ``robustness.10000_samples_s`` — with ``--full``, 10 000 samples on 2 workers (target
  ≤ 120 s: the anchor, so ratio > 1 meets it); without, extrapolated from the 2-worker rate
  (named ``…_extrapolated``). The efficiency record's ratio is 0.8/efficiency (≤ 1 meets it).

The workers are warmed first (imports, the kernel's compiled cache), so the work is timed,
not the start-up. On a shared machine these numbers are indicative only.
"""

from __future__ import annotations

import time

from run import record

from kneesea.cluster import dask_client
from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.controller_comparison import controller_set
from kneesea.experiments.robustness import run_robustness
from kneesea.synthesis.controllers import ControllerKind

__all__ = ["run"]

TARGET_10K_S = 120.0


def _rate(tc, workers: int, samples: int) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """(samples per wall second, worker CPU seconds per sample)."""
    with dask_client(workers=workers) as client:
        run_robustness(client, [tc], samples=4 * workers, chunk=2)  # warm-up
        cpu0 = sum(client.run(time.process_time).values())
        t0 = time.perf_counter()
        run_robustness(client, [tc], samples=samples, chunk=max(10, samples // (8 * workers)))
        wall = time.perf_counter() - t0
        cpu = sum(client.run(time.process_time).values()) - cpu0
        return samples / wall, cpu / samples


def run(full: bool = False) -> list[dict]:
    """Samples per second on 1 and 2 workers; 10 000 samples with ``full``."""
    cfg = ExperimentConfig()
    tc = controller_set(cfg, 3, 200.0, (ControllerKind.PI,))[0][0]
    n = 400
    r1, cpu1 = _rate(tc, 1, n)
    r2, cpu2 = _rate(tc, 2, n)
    records = [
        record("robustness.samples_per_s.1_worker", r1, "1/s"),
        record("robustness.samples_per_s.2_workers", r2, "1/s"),
        record("robustness.scaling_efficiency", r2 / (2 * r1), "-", 0.8),
        record("robustness.worker_cpu_s_per_sample.1_worker", cpu1, "s"),
        record("robustness.worker_cpu_s_per_sample.2_workers", cpu2, "s", cpu1),
        # what 10 000 samples take on 2 idle cores at the measured CPU cost per sample
        record("robustness.10000_samples_s_idle_2_cores", 10_000 * cpu2 / 2, "s", TARGET_10K_S),
    ]
    if full:
        t0 = time.perf_counter()
        with dask_client(workers=2) as client:
            run_robustness(client, [tc], samples=10_000, chunk=250)
        records.append(
            record("robustness.10000_samples_s", time.perf_counter() - t0, "s", TARGET_10K_S)
        )
    else:
        records.append(
            record("robustness.10000_samples_s_extrapolated", 10_000 / r2, "s", TARGET_10K_S)
        )
    return records
