"""Run every benchmark module ``bench/bench_*.py`` and write the records to a JSON file.

Each module defines ``run() -> list[dict]`` (or ``run(full: bool)``) returning records
``{"name", "value", "unit", "anchor_value", "ratio"}``: ``anchor_value`` is a reference
measured in the same run (for example the same problem through python-control), and
``ratio = anchor_value / value`` (larger is better for times). Records of modules not run this
time are kept; a record with the same name is replaced.

By default the run takes a few minutes and writes ``bench/results.local.json`` (untracked):
the long measurements — the paper's full 147-design spring sweep (about 5 minutes on 2 cores)
— run only with ``--full``. The tracked figures, ``bench/results.json``, change only when asked
(``--out bench/results.json``, which ``make bench-update`` does after a ``--full`` run).

Usage: ``python bench/run.py [--full] [--out FILE] [--only NAME ...]``
"""

from __future__ import annotations

import argparse
import importlib.util
import inspect
import json
import platform
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path

__all__ = ["LOCAL_RESULTS", "main", "median_time", "merge_results", "record"]

LOCAL_RESULTS = "results.local.json"
"""The default output: untracked (``.gitignore``); ``bench/results.json`` is the tracked one."""


def record(name: str, value: float, unit: str, anchor_value: float | None = None) -> dict:
    """One benchmark record; ``ratio`` is anchor/value when there is an anchor."""
    ratio = None if anchor_value is None or value == 0 else anchor_value / value
    return {
        "name": name,
        "value": value,
        "unit": unit,
        "anchor_value": anchor_value,
        "ratio": ratio,
    }


def merge_results(path: Path, records: Iterable[dict], *, machine: bool = False) -> None:
    """Merge ``records`` into the results JSON at ``path`` by name, atomically (an
    interrupted run leaves the old figures whole); ``machine`` stamps each new record with
    :func:`platform.machine` where it has none."""
    existing: list[dict] = []
    if path.exists():
        try:
            existing = json.loads(path.read_text())
        except json.JSONDecodeError:
            existing = []
    results = {r["name"]: r for r in existing if isinstance(r, dict) and "name" in r}
    for r in records:
        if machine:
            r.setdefault("machine", platform.machine())
        results[r["name"]] = r
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(list(results.values()), indent=2) + "\n")
    tmp.replace(path)


def median_time(fn: Callable[[], object], repeat: int = 15) -> float:
    """Median wall time (s) of ``repeat`` calls of ``fn`` (medians resist the shared machine)."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    times.sort()
    return times[len(times) // 2]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name(LOCAL_RESULTS))
    parser.add_argument("--only", nargs="*", default=None, help="module names, e.g. bench_sim")
    parser.add_argument(
        "--full", action="store_true", help="also the long measurements (the 147-design sweep)"
    )
    args = parser.parse_args(argv)
    here = Path(__file__).parent
    sys.path.insert(0, str(here))
    modules = sorted(here.glob("bench_*.py"))
    if args.only:
        modules = [m for m in modules if m.stem in args.only]
    new: list[dict] = []
    for path in modules:
        spec = importlib.util.spec_from_file_location(path.stem, path)
        assert spec and spec.loader
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        t0 = time.perf_counter()
        takes_full = "full" in inspect.signature(mod.run).parameters
        records = mod.run(full=args.full) if takes_full else mod.run()
        print(f"{path.stem}: {len(records)} records in {time.perf_counter() - t0:.1f} s")
        for r in records:
            anchor = "" if r.get("ratio") is None else f"  (ratio {r['ratio']:.3g})"
            print(f"  {r['name']}: {r['value']:.6g} {r['unit']}{anchor}")
        new += records
    merge_results(args.out, new, machine=True)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
