"""Coverage of the digital twin's interval at the current limit, on ``kneesea run`` logs.

docs/calibration.md ("The interval at the current limit") states how often the interval that
``kneesea calibrate --recordings`` reports for the drive's peak current covers the truth on
recordings of a loop held at its current limit. This script makes that measurement again, from
nothing: for each case it records a lock-step ``kneesea run`` torque chirp (20 Hz, the given
amplitude, 12 s; the simulated EPOS in this process, on simulated time, so the recording does
not depend on the machine) with the peak current hidden at the given value
(``[sea.drive] peak_current_a`` of a config), fits the peak current alone with the delay known
(``fit_twin(..., parameters=("peak_current",), delays=(1,))``), and prints the estimate, its σ
(the reported one, and the sandwich, the block jackknife and the resolution at the limit beside
it) and z = (estimate − truth)/σ. A case is covered when |z| ≤ 2.

The cases of :data:`CALIBRATION_CASES` are those the twin's resolution at the limit
(``twin.AT_LIMIT_RESOLUTION``) was measured on (in-sample); :data:`HELD_OUT_CASES` were made
after it was chosen. The counts go into a results JSON in the format of ``bench/run.py``
(``bench/results.local.json`` by default). Each case costs about 5–15 s of CPU (all 17: 2 min on a quiet machine).

Usage: ``python bench/twin_coverage.py [--cases all|calibration|held-out] [--duration 12]``
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from run import LOCAL_RESULTS, merge_results, record

from kneesea.app.run_backend import ModeChoice, RunOptions, execute_run
from kneesea.experiments.twin import fit_twin, read_sessions

__all__ = ["CALIBRATION_CASES", "HELD_OUT_CASES", "Coverage", "main", "measure"]

HERE = Path(__file__).parent

CALIBRATION_CASES: tuple[tuple[float, float], ...] = (
    (8.0, 5.0),
    (7.2, 4.5),
    (7.2, 5.5),
    (7.6, 4.5),
    (7.6, 5.5),
    (8.4, 4.5),
    (8.4, 5.5),
    (8.8, 4.5),
    (8.8, 5.5),
    (9.2, 4.5),
    (9.2, 5.5),
)
"""(hidden peak current A, chirp amplitude N m): the logs the resolution at the limit was
measured on."""

HELD_OUT_CASES: tuple[tuple[float, float], ...] = (
    (7.4, 5.0),
    (7.8, 5.0),
    (8.2, 4.8),
    (8.6, 4.6),
    (9.0, 5.2),
    (9.6, 5.0),
)
"""Logs made after the resolution was chosen, not used for it."""


@dataclass(frozen=True)
class Coverage:
    """One case: the truth, the fit and its interval (A)."""

    peak_current_a: float
    amplitude_nm: float
    estimate_a: float
    std_a: float
    std_sandwich_a: float | None
    std_jackknife_a: float | None
    std_at_limit_a: float | None
    reproducible: float
    """Fraction of the recording's samples its replay reproduces."""

    @property
    def z(self) -> float:
        """(estimate − truth) / σ."""
        return (self.estimate_a - self.peak_current_a) / self.std_a

    @property
    def covered(self) -> bool:
        """The truth lies within 2 σ."""
        return abs(self.z) <= 2.0


def measure(peak_a: float, amplitude_nm: float, duration_s: float, work: Path) -> Coverage:
    """Record one chirp with ``peak_a`` hidden and fit it (see the module docstring)."""
    work.mkdir(parents=True, exist_ok=True)
    hidden = work / "hidden.toml"
    hidden.write_text(f"[sea.drive]\npeak_current_a = {peak_a}\n")
    opts = RunOptions(
        mode=ModeChoice.TORQUE,
        duration_s=duration_s,
        log=work / "rec" / "chirp",
        config=hidden,
        torque_chirp_hz=20.0,
        torque_amplitude_nm=amplitude_nm,
    )
    execute_run(opts, lock_step=True, echo=lambda *_: None)
    fit = fit_twin(read_sessions(work / "rec"), parameters=("peak_current",), delays=(1,))
    name = "peak_current"
    return Coverage(
        peak_a,
        amplitude_nm,
        float(fit.values[name]),
        float(fit.std[name]),
        fit.std_sandwich.get(name),
        fit.std_jackknife.get(name),
        fit.std_at_limit.get(name),
        float(min(fit.reproducible.values())),
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--cases", choices=("all", "calibration", "held-out"), default="all")
    parser.add_argument("--duration", type=float, default=12.0, help="chirp length (s)")
    parser.add_argument("--out", type=Path, default=HERE / LOCAL_RESULTS)
    args = parser.parse_args(argv)
    groups = {
        "calibration": CALIBRATION_CASES,
        "held_out": HELD_OUT_CASES,
    }
    if args.cases != "all":
        groups = {k: v for k, v in groups.items() if k == args.cases.replace("-", "_")}
    records = []
    with tempfile.TemporaryDirectory() as tmp:
        for group, cases in groups.items():
            got = []
            for i, (peak, amp) in enumerate(cases):
                c = measure(peak, amp, args.duration, Path(tmp) / f"{group}{i}")
                got.append(c)
                parts = (c.std_sandwich_a, c.std_jackknife_a, c.std_at_limit_a)
                sw, jk, lim = ("—" if x is None else f"{x:.4f}" for x in parts)
                print(
                    f"{group} {peak:.1f} A, {amp:.1f} N m: {c.estimate_a:.4f} ± {c.std_a:.4f} A "
                    f"(z {c.z:+.2f}; σ of the sandwich {sw}, the jackknife {jk}, the "
                    f"resolution at the limit {lim}; reproducible {c.reproducible:.2f}) "
                    f"{'covered' if c.covered else 'MISSED'}",
                    flush=True,
                )
            n_ok = sum(c.covered for c in got)
            print(f"{group}: {n_ok}/{len(got)} covered at 2 σ", flush=True)
            tag = f"twin.peak_current.{group}"
            records += [
                record(f"{tag}.covered", float(n_ok), "-", anchor_value=float(len(got))),
                record(f"{tag}.abs_z_max", max(abs(c.z) for c in got), "-"),
            ]
    merge_results(args.out, records)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
