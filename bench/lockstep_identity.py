"""Are the logged numbers of lock-step sessions unchanged? A before/after check for speed work.

A lock-step session (``execute_run(opts, lock_step=True)``: the runtime on simulated time, the
simulated EPOS advancing one loop period per SYNC) is deterministic, so a change that only
makes the path cheaper (the virtual bus, the object dictionaries, the walk) must leave every
logged number bit for bit as it was. This script runs a few such sessions — variable impedance,
a torque sine, variable impedance with an encoder spike the node injects into its frames — and
either saves their logs (``--save DIR``, on the old tree) or compares them with saved ones
(``--compare DIR``, on the new tree) column by column
(:func:`kneesea.runtime.log_compare.compare_logs`: floats as IEEE bit patterns, the
wall-clock columns excepted). Two runs of one tree are identical: nothing the bus threads do
races the simulated clock (it waits for the bus to settle before it moves on,
``kneesea.runtime.clock``). Exit code 0: identical; 1: a difference (the first row of each
differing column is printed).

Usage: ``python bench/lockstep_identity.py --save /tmp/ref [--duration 10]``, then on the
changed tree ``python bench/lockstep_identity.py --compare /tmp/ref``. It prints the CPU time
of each session as well (indicative: note the load).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from kneesea.app.run_backend import ModeChoice, RunOptions, execute_run
from kneesea.runtime.log_compare import compare_logs
from kneesea.runtime.telemetry import read_log

__all__ = ["CASES", "main", "run_case"]

CASES: dict[str, dict[str, object]] = {
    "variable-impedance": {"mode": ModeChoice.VARIABLE_IMPEDANCE},
    "torque": {"mode": ModeChoice.TORQUE, "torque_amplitude_nm": 4.0, "torque_frequency_hz": 1.0},
    "spike": {
        "mode": ModeChoice.VARIABLE_IMPEDANCE,
        "injections": (("spike-output-encoder", 4.0),),
    },
}
"""The sessions: their :class:`RunOptions` besides the duration and the log."""


def run_case(name: str, duration_s: float, log: Path) -> float:
    """Run case ``name`` lock-step for ``duration_s`` (s) into ``log``; its CPU time (s)."""
    opts = RunOptions(duration_s=duration_s, log=log, **CASES[name])  # type: ignore[arg-type]
    cpu = time.process_time()
    execute_run(opts, lock_step=True, echo=lambda _: None)
    return time.process_time() - cpu


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--save", type=Path, help="write the reference logs here")
    g.add_argument("--compare", type=Path, help="compare with the reference logs here")
    p.add_argument("--duration", type=float, default=10.0, help="session length (s)")
    p.add_argument("--only", nargs="*", choices=sorted(CASES), help="these cases only")
    args = p.parse_args(argv)
    names = args.only or list(CASES)
    bad = False
    print(f"load {os.getloadavg()[0]:.2f}")
    for name in names:
        if args.save is not None:
            log = args.save / name
            cpu = run_case(name, args.duration, log)
            print(f"{name}: saved {len(read_log(log))} rows, CPU {cpu:.2f} s")
            continue
        with tempfile.TemporaryDirectory() as tmp:
            cpu = run_case(name, args.duration, Path(tmp) / "log")
            new = read_log(Path(tmp) / "log")
        found = compare_logs(read_log(args.compare / name), new)
        bad = bad or not found.identical
        verdict = "identical" if found.identical else "DIFFERENT"
        print(f"{name}: {len(new)} rows {verdict}, CPU {cpu:.2f} s")
        for line in found.differences:
            print("  " + line)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
