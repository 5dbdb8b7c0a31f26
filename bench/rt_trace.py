"""Where a real-time session's time went: vCPU gaps and SCHED_FIFO waits in a scheduler trace.

Record a session's scheduler events (the whole machine, on the monotonic clock, so that the
times compare with the telemetry log's), then analyse them::

    perf sched record -k CLOCK_MONOTONIC -a -o /tmp/rt.perf -- sleep 22 &
    kneesea run --backend sim --mode variable-impedance --duration 20 --log /tmp/rt
    python bench/rt_trace.py /tmp/rt.perf

It prints the stretches in which a CPU (or both) recorded no event at all, i.e. the virtual
CPU did not run (:func:`kneesea.runtime.host.vcpu_gaps`), and every wait of a real-time
thread beyond the threshold with the part of it the guest did not account on the CPU the
thread was queued on, i.e. the hypervisor's steal (:func:`kneesea.runtime.host.fifo_waits`).
A file ending in ``.txt`` is read as ``perf script -F time,cpu,event,trace`` output.
Indicative only, like every real-time figure: note the load beside it.

Usage: ``python bench/rt_trace.py TRACE [--threshold-ms 2] [--gap-ms 5]``
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from kneesea.runtime.host import fifo_waits, parse_perf_script, vcpu_gaps

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("trace", type=Path, help="perf.data of `perf sched record`, or its .txt")
    parser.add_argument("--threshold-ms", type=float, default=2.0, help="report longer waits")
    parser.add_argument("--gap-ms", type=float, default=5.0, help="report longer vCPU gaps")
    args = parser.parse_args(argv)
    if args.trace.suffix == ".txt":
        text = args.trace.read_text()
    else:
        text = subprocess.run(
            ["perf", "script", "-i", str(args.trace), "-F", "time,cpu,event,trace"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    events = parse_perf_script(text.splitlines())
    if not events:
        print(f"{args.trace}: no scheduler events", file=sys.stderr)
        return 1
    span = events[-1].time_s - events[0].time_s
    gaps = vcpu_gaps(events, args.gap_ms * 1e-3)
    for cpu in [*sorted({g.cpu for g in gaps if g.cpu is not None}), None]:
        mine = [g for g in gaps if g.cpu == cpu]
        where = f"cpu{cpu}" if cpu is not None else "all CPUs"
        longest = max((g.duration_s for g in mine), default=0.0)
        print(
            f"{where}: {len(mine)} gaps > {args.gap_ms:g} ms without any event, "
            f"{sum(g.duration_s for g in mine) * 1e3:.1f} ms in all, longest "
            f"{longest * 1e3:.1f} ms (of {span:.1f} s)"
        )
    waits = fifo_waits(events, args.threshold_ms * 1e-3)
    for w in waits:
        print(
            f"{w.start_s:.6f} tid {w.tid} on cpu{w.cpu}: waited {w.wait_s * 1e3:6.2f} ms, "
            f"stolen {w.stolen_s * 1e3:6.2f} ms"
        )
    waited = sum(w.wait_s for w in waits)
    stolen = sum(w.stolen_s for w in waits)
    mostly = sum(w.stolen_s > 0.5 * w.wait_s for w in waits)
    print(
        f"{len(waits)} real-time waits > {args.threshold_ms:g} ms: {waited * 1e3:.1f} ms, of it "
        f"{stolen * 1e3:.1f} ms stolen ({stolen / max(waited, 1e-12):.0%}); "
        f"{mostly} mostly stolen"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
