"""``kneesea reproduce`` on both engines: wall time, out/ size, and the engines' agreement.

By default (a minute or two): ``--quick --only torque_bandwidth.spring3`` on the runtime engine
and on the kernel — the times, and the ratio of the two engines' spring-3 torque bandwidths
(issue 10's check, 1 ± 0.01). With ``--full`` also the whole ``--quick`` and the full
reproduction on both engines (issue 10's targets: full ≤ 3 min, quick ≤ 2 min on 2 cores),
with the size of out/ (issue 15: ≤ 50 MB). The load average at the end of each run is recorded
beside it: times under load are indicative only.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

from run import record

from kneesea.app.reproduce_cmd import reproduce
from kneesea.experiments.config import ExperimentConfig, apply_overrides


def _size_mb(path: Path) -> float:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) / 1e6


def _one(name: str, quick: bool, engine: str, only: tuple[str, ...] = ()) -> list[dict]:
    base = ExperimentConfig.quick() if quick else ExperimentConfig()
    cfg = apply_overrides(base, {"engine": engine})
    out = Path(tempfile.mkdtemp(prefix="kneesea-bench-reproduce-"))
    try:
        t0 = time.perf_counter()
        summary = reproduce(out, cfg, workers=2, quick=quick, progress=False, only=only)
        seconds = time.perf_counter() - t0
        size = _size_mb(out)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    load = os.getloadavg()[0]
    values = {r.id: r.kneesea for r in summary.records}
    return [
        record(f"reproduce.{name}.{engine}.wall_s", seconds, "s"),
        record(f"reproduce.{name}.{engine}.out_mb", size, "MB"),
        record(f"reproduce.{name}.{engine}.load_1min", load, "-"),
        {"name": f"reproduce.{name}.{engine}.values", "value": 0.0, "unit": "", "ids": values},
    ]


def run(full: bool = False) -> list[dict]:
    """The records (see the module docstring)."""
    out: list[dict] = []
    only = ("torque_bandwidth.spring3",)
    bw: dict[str, float | None] = {}
    for engine in ("runtime", "kernel"):
        recs = _one("quick_torque_spring3", True, engine, only)
        ids = recs.pop()["ids"]
        bw[engine] = ids.get("torque_bandwidth.spring3.as_built")
        out.extend(recs)
    if bw["runtime"] is not None and bw["kernel"]:
        out.append(
            record(
                "reproduce.torque_bandwidth.spring3.as_built.runtime_over_kernel",
                bw["runtime"] / bw["kernel"],
                "-",
            )
        )
    if full:
        for name, quick in (("quick", True), ("full", False)):
            for engine in ("runtime", "kernel"):
                recs = _one(name, quick, engine)
                recs.pop()
                out.extend(recs)
    return out
