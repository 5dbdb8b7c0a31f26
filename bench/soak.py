"""Soak test of the real-time runtime: repeated ``kneesea run`` sessions over the simulated EPOS.

Issue 11 asks that a 60 s variable-impedance session at 200 Hz over the simulated EPOS in its
own process end without a safe stop in 10 of 10 consecutive runs on an idle 2-core machine,
with at most 0.1 % of the deadlines skipped, and in at least 9 of 10 while one bounded CPU
burner occupies a core. That is a property of the machine as much as of the code, so it is
measured here, not asserted by a test: each run is the command a user types, in its own
process, with a telemetry log; its counts come from the log (``kneesea log summary``'s
figures): cycles, skipped deadlines, overruns, late cycles, lateness p99 and the stops; a
run counts as good when it ends by its duration (exit 0; 3 is a latched safe stop) with at
most 0.1 % of its deadlines skipped. With ``--burner`` a plain Python loop spins on one core for the run's duration (it
ends by itself; it is killed after the run in any case).

The records go into a results JSON in the format of ``bench/run.py`` (merged by name):
``bench/results.local.json`` by default (untracked), ``bench/results.json`` with ``--update``.
The load average at the start of each run is recorded beside it, and the fraction of the
machine's CPU time the hypervisor took (steal, ``/proc/stat``) during it: numbers taken on a
loaded machine are indicative only, and SCHED_FIFO does not protect the loop from the host
(``docs/runtime.md``, "What the runtime needs from the machine").

Usage: ``python bench/soak.py [--runs 10] [--duration 60] [--burner] [--rate 200] [--update]``
(``make soak`` runs the full ten 60 s sessions without, then with, the burner).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from run import LOCAL_RESULTS, merge_results, record

from kneesea.runtime.host import CpuTimes, parse_proc_stat, steal_fraction

__all__ = ["SoakRun", "main", "soak"]

HERE = Path(__file__).parent
SKIPPED_BOUND = 1e-3
"""Issue 11: at most 0.1 % of the deadlines skipped."""

_BURNER = "import sys, time\nend = time.monotonic() + float(sys.argv[1])\nwhile time.monotonic() < end:\n    pass\n"


@dataclass(frozen=True)
class SoakRun:
    """One session's outcome, from its telemetry log."""

    exit_code: int
    load_1min: float
    cycles: int
    skipped: int
    overruns: int
    late_cycles: int
    lateness_p99_s: float
    compute_p99_s: float
    stops: tuple[str, ...]
    """The stops the log records other than the end's own (time and reasons)."""
    steal: float = float("nan")
    """Fraction of the machine's CPU time the hypervisor took during the run (``/proc/stat``;
    nan where there is none): SCHED_FIFO does not protect against it (docs/runtime.md)."""
    error: str = ""
    """The last line of the run's output when it exited neither 0 nor 3."""

    @property
    def skipped_fraction(self) -> float:
        """Skipped deadlines / deadlines (cycles run + skipped)."""
        return self.skipped / max(self.cycles + self.skipped, 1)

    @property
    def safe_stop(self) -> bool:
        """The run latched a safe stop (exit code 3 of ``kneesea run``)."""
        return self.exit_code == 3

    @property
    def ok(self) -> bool:
        """Ended by its duration (exit 0) with at most 0.1 % of the deadlines skipped."""
        return self.exit_code == 0 and self.skipped_fraction <= SKIPPED_BOUND


def _cpu_times() -> CpuTimes | None:
    try:
        return parse_proc_stat(Path("/proc/stat").read_text())
    except (OSError, ValueError):  # not Linux
        return None


def _one(duration_s: float, rate_hz: float, burner: bool, workdir: Path, k: int) -> SoakRun:
    from kneesea.runtime.summary import summarize_log

    log = workdir / f"run{k}"
    cmd = [
        sys.executable,
        "-m",
        "kneesea",
        "run",
        "--backend",
        "sim",
        "--mode",
        "variable-impedance",
        "--duration",
        f"{duration_s:g}",
        "--rate",
        f"{rate_hz:g}",
        "--log",
        str(log),
    ]
    load = os.getloadavg()[0]
    cpu_before = _cpu_times()
    spinner = None
    if burner:
        spinner = subprocess.Popen([sys.executable, "-c", _BURNER, f"{duration_s + 60.0:g}"])
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    finally:
        if spinner is not None:
            spinner.kill()
            spinner.wait()
    cpu_after = _cpu_times()
    steal = (
        steal_fraction(cpu_before, cpu_after)
        if cpu_before is not None and cpu_after is not None
        else float("nan")
    )
    tail = (proc.stderr.strip() or proc.stdout.strip()).splitlines()[-1:] or [""]
    error = tail[0] if proc.returncode not in (0, 3) else ""
    if not log.exists():
        nan = float("nan")
        return SoakRun(proc.returncode, load, 0, 0, 0, 0, nan, nan, (), steal, error or "no log")
    s = summarize_log(log)
    t = s.timing
    return SoakRun(
        exit_code=proc.returncode,
        load_1min=load,
        cycles=t.cycles,
        skipped=t.skipped,
        overruns=t.overruns,
        late_cycles=t.late_cycles,
        lateness_p99_s=t.lateness_s.p99,
        compute_p99_s=t.compute_s.p99,
        stops=tuple(
            f"{e.time_s:.3f} s: {e.reasons}" for e in s.stops if e.reasons != "operator-stop"
        ),
        steal=steal,
        error=error,
    )


def soak(
    runs: int,
    duration_s: float,
    rate_hz: float,
    burner: bool,
    echo=print,
    logs: Path | None = None,
) -> tuple[list[SoakRun], list[dict]]:
    """Run the sessions; their outcomes and the result records. ``logs``: keep each run's
    telemetry log there (``run0``, ``run1``, …) instead of in a temporary directory."""
    out: list[SoakRun] = []
    with tempfile.TemporaryDirectory(prefix="kneesea-soak-") as tmp:
        where = Path(tmp) if logs is None else logs
        where.mkdir(parents=True, exist_ok=True)
        for k in range(runs):
            r = _one(duration_s, rate_hz, burner, where, k)
            out.append(r)
            echo(
                f"run {k + 1}/{runs}{' (burner)' if burner else ''}: load {r.load_1min:.2f}, "
                f"steal {r.steal:.2%}, "
                f"{r.cycles} cycles, {r.skipped} skipped ({r.skipped_fraction:.3%}), "
                f"lateness p99 {r.lateness_p99_s * 1e3:.2f} ms, "
                f"{'stop ' + '; '.join(r.stops) if r.stops else 'no stop'}, exit {r.exit_code}"
                + (f" ({r.error})" if r.error else "")
            )
    tag = f"soak.{int(rate_hz)}hz.{int(duration_s)}s" + (".burner" if burner else "")
    n_ok = sum(r.ok for r in out)
    records = [
        record(f"{tag}.runs", float(runs), "-"),
        record(f"{tag}.runs_ok", float(n_ok), "-", anchor_value=float(runs)),
        record(f"{tag}.runs_without_safe_stop", float(sum(not r.safe_stop for r in out)), "-"),
        record(f"{tag}.runs_failed", float(sum(bool(r.error) for r in out)), "-"),
        record(f"{tag}.skipped_fraction_max", max(r.skipped_fraction for r in out), "-"),
        record(f"{tag}.lateness_p99_max", max(r.lateness_p99_s for r in out), "s"),
        record(f"{tag}.load_1min_mean", sum(r.load_1min for r in out) / runs, "-"),
        record(f"{tag}.steal_max", max(r.steal for r in out), "-"),
    ]
    records[0]["runs"] = [asdict(r) for r in out]
    return out, records


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--duration", type=float, default=60.0, help="s per session")
    parser.add_argument("--rate", type=float, default=200.0, help="loop rate (Hz)")
    parser.add_argument("--burner", action="store_true", help="one CPU burner during each run")
    parser.add_argument("--out", type=Path, default=HERE / LOCAL_RESULTS)
    parser.add_argument("--logs", type=Path, default=None, help="keep the runs' logs here")
    parser.add_argument(
        "--update", action="store_true", help="write bench/results.json (the tracked figures)"
    )
    args = parser.parse_args(argv)
    if args.runs < 1 or args.duration <= 0:
        parser.error("--runs must be at least 1 and --duration positive")
    out_path = HERE / "results.json" if args.update else args.out
    t0 = time.monotonic()
    runs, records = soak(args.runs, args.duration, args.rate, args.burner, logs=args.logs)
    merge_results(out_path, records)
    n_ok = sum(r.ok for r in runs)
    print(
        f"{n_ok}/{len(runs)} runs ended by their duration with at most "
        f"{SKIPPED_BOUND:.1%} skipped, in {time.monotonic() - t0:.0f} s; wrote {out_path}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
