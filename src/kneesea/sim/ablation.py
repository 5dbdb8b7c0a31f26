"""Ablation: what each nonlinearity does to the closed-loop torque bandwidth.

The experiment is the paper's (section 4.3.1): a 5 N m chirp 0 → 20 → 0 Hz in 20 s, four
times, as τ_d into a torque loop with the output on the torque sensor; the bandwidth is the
first frequency at which the H1 estimate of τ_l/τ_d (:func:`kneesea.sim.frf.h1_response`,
4 s Welch segments) falls 3 dB below 0 dB — the PI's DC gain. The
torque loop is the baseline PI of :mod:`kneesea.sim.baseline` (the H∞ designs plug in the
same way). The reference row is the linear plant (eq. 13) under the PI with neither delay nor
filter; every other row switches *one* thing on, and the last rows switch everything on.

Examples
--------
>>> table = ablation_table(duration_s=20.0, rows=("linear", "current limit (peak)"))
>>> [row.name for row in table.rows]
['linear', 'current limit (peak)']
>>> table.row("current limit (peak)").bandwidth_hz < table.row("linear").bandwidth_hz
True
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from kneesea.control.torque_estimation import BacklashCompensatedSpring
from kneesea.model.params import ControlLoopParams, SEAParams, paper_control_loop, paper_sea
from kneesea.model.signals import ChirpSpec
from kneesea.sim.baseline import bandwidth_from_response, linear_closed_loop, pi_torque_loop
from kneesea.sim.frf import h1_response
from kneesea.sim.loads import FixedOutput
from kneesea.sim.options import CurrentLimitModel, DampingModel, SimOptions
from kneesea.sim.programs import TorqueControl
from kneesea.sim.scenario import Scenario, simulate

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

__all__ = [
    "ABLATION_ROWS",
    "AblationRow",
    "AblationTable",
    "ablation_table",
    "current_limited_frequency_hz",
]


@dataclass(frozen=True)
class _Variant:
    description: str
    options: Callable[[SimOptions], SimOptions]
    delay: bool = False
    filter: bool = False
    compensated: bool = False


def _only(*names: str, **changes: object) -> Callable[[SimOptions], SimOptions]:
    def f(lin: SimOptions) -> SimOptions:
        return dataclasses.replace(lin.with_only(*names), **changes)  # type: ignore[arg-type]

    return f


def _device(**changes: object) -> Callable[[SimOptions], SimOptions]:
    def f(lin: SimOptions) -> SimOptions:
        return dataclasses.replace(SimOptions(), **changes)  # type: ignore[arg-type]

    return f


_PEAK = {"current_limit_model": CurrentLimitModel.PEAK}
_VARIANTS: dict[str, _Variant] = {
    "linear": _Variant("eq. (13), PI without delay or filter", _only()),
    "backlash": _Variant("±0.0044 rad dead zone, linear estimator", _only("backlash")),
    "backlash + compensation": _Variant(
        "dead zone, Fig. 7d estimator", _only("backlash"), compensated=True
    ),
    "friction": _Variant("Coulomb friction of motor and gear", _only("friction")),
    "efficiency": _Variant("worm-gear efficiency η, back-drive 2 − 1/η", _only("efficiency")),
    "current limit (peak)": _Variant(
        "10 A clamp, B_eq = 60 N m s/rad viscous", _only("current_limit", **_PEAK)
    ),
    "current limit (peak), datasheet damping": _Variant(
        "10 A clamp, B_m N² ≈ 0.011 N m s/rad",
        _only("current_limit", damping=DampingModel.MOTOR_DATASHEET, **_PEAK),
    ),
    "current limit (I2t), datasheet damping": _Variant(
        "10 A peak, 5 A after I²t (τ = 41.6 s)",
        _only("current_limit", damping=DampingModel.MOTOR_DATASHEET),
    ),
    "voltage limit": _Variant("21.6 V against R i + k_e ω", _only("voltage_limit")),
    "quantisation": _Variant("4096 / 2000 counts per rev", _only("quantisation")),
    "asymmetric spring": _Variant("103 / 106 N m/rad (Table 2)", _only("asymmetric_spring")),
    "delay": _Variant("one 5 ms sample PC → drive", _only(), delay=True),
    "filter": _Variant("50 Hz 2nd-order Butterworth", _only(), filter=True),
    "damping: motor datasheet": _Variant(
        "B_m N² ≈ 0.011 instead of B_eq = 60 N m s/rad", _only(damping=DampingModel.MOTOR_DATASHEET)
    ),
    "paper loop": _Variant(
        "linear plant, PI with the delay and the filter (the device's loop)",
        _only(),
        delay=True,
        filter=True,
    ),
    "paper loop + current limit (peak)": _Variant(
        "10 A clamp, datasheet damping, delay and filter",
        _only("current_limit", damping=DampingModel.MOTOR_DATASHEET, **_PEAK),
        delay=True,
        filter=True,
    ),
    "paper loop + current limit (I2t)": _Variant(
        "10 A peak, 5 A after I²t, datasheet damping, delay and filter",
        _only("current_limit", damping=DampingModel.MOTOR_DATASHEET),
        delay=True,
        filter=True,
    ),
    "all but current limit": _Variant(
        "the device without its current limit",
        _device(current_limit=False),
        delay=True,
        filter=True,
        compensated=True,
    ),
    "all (device)": _Variant(
        "everything on, Fig. 7d estimator, datasheet damping",
        _device(),
        delay=True,
        filter=True,
        compensated=True,
    ),
    "all, B_eq damping": _Variant(
        "everything on with B_eq = 60 N m s/rad as a viscous torque",
        _device(damping=DampingModel.EQ11),
        delay=True,
        filter=True,
        compensated=True,
    ),
}
ABLATION_ROWS: tuple[str, ...] = tuple(_VARIANTS)
"""Names of the rows :func:`ablation_table` computes by default, in order."""


@dataclass(frozen=True)
class AblationRow:
    """One row of the ablation.

    Attributes
    ----------
    name, description
        What was switched on.
    bandwidth_hz
        −3 dB frequency of τ_l/τ_d from the chirp (Hz), NaN if |H| never falls 3 dB.
    linear_bandwidth_hz
        The same loop's linear sampled-data prediction (Hz) — what it would be without the
        plant nonlinearities.
    rms_error_nm
        RMS of τ_l − τ_d over the record (N m).
    current_limited_fraction
        Fraction of the time at a current limit (-).
    """

    name: str
    description: str
    bandwidth_hz: float
    linear_bandwidth_hz: float
    rms_error_nm: float
    current_limited_fraction: float


@dataclass(frozen=True)
class AblationTable:
    """The ablation's rows and its conditions."""

    rows: tuple[AblationRow, ...]
    spring: str
    amplitude_nm: float
    duration_s: float

    def row(self, name: str) -> AblationRow:
        """The row called ``name``."""
        for r in self.rows:
            if r.name == name:
                return r
        raise KeyError(f"no row {name!r}; rows are {[r.name for r in self.rows]}")

    def to_frame(self) -> pd.DataFrame:
        """As a pandas DataFrame (one row per variant)."""
        import pandas as pd

        return pd.DataFrame([dataclasses.asdict(r) for r in self.rows]).set_index("name")

    def to_markdown(self) -> str:
        """A Markdown table (for docs and reports)."""
        head = (
            "| switched on | what | bandwidth (Hz) | linear prediction (Hz) | rms error (N m) "
            "| time at current limit |\n|---|---|---|---|---|---|\n"
        )
        lines = [
            f"| {r.name} | {r.description} | {r.bandwidth_hz:.2f} | "
            f"{r.linear_bandwidth_hz:.2f} | {r.rms_error_nm:.3f} | "
            f"{100 * r.current_limited_fraction:.0f} % |"
            for r in self.rows
        ]
        return head + "\n".join(lines) + "\n"


def current_limited_frequency_hz(
    sea: SEAParams, amplitude_nm: float, *, square_wave: bool = False
) -> float:
    """Frequency (Hz) above which a torque sine of ``amplitude_nm`` needs more than the peak
    current (output fixed, friction neglected).

    With τ_l = k_s θ_w the motor must supply (J_eq ω² − k_s) τ/k_s; it has N k_t I_peak, or
    (4/π) N k_t I_peak as the fundamental of a bang-bang current (``square_wave``). So
    ω² = (k_s + c N k_t I_peak k_s/τ)/J_eq with c = 1 or 4/π. For the −3 dB bandwidth bound,
    pass τ = amplitude/√2.
    """
    torque = sea.gear.ratio * sea.motor.torque_constant_nm_per_a * sea.drive.peak_current_a
    if square_wave:
        torque *= 4.0 / math.pi
    ks = sea.spring.model_stiffness_nm_per_rad
    w = math.sqrt((ks + torque * ks / amplitude_nm) / sea.equivalent_inertia_kg_m2)
    return w / (2.0 * math.pi)


def ablation_table(
    sea: SEAParams | None = None,
    loop: ControlLoopParams | None = None,
    *,
    amplitude_nm: float = 5.0,
    duration_s: float = 80.0,
    rows: Sequence[str] = ABLATION_ROWS,
    crossover_hz: float = 5.0,
    segment_s: float = 4.0,
) -> AblationTable:
    """Compute the ablation (see the module docstring).

    Parameters
    ----------
    sea, loop
        Plant and PC loop; default spring 3 and the paper's 200 Hz loop (its delay and filter
        are used only by the rows that switch them on).
    amplitude_nm
        Chirp amplitude (N m).
    duration_s
        Record length (s); the chirp sweeps 0 → 20 → 0 Hz every 20 s.
    rows
        Names from :data:`ABLATION_ROWS`.
    crossover_hz
        Crossover of the baseline PI.
    segment_s
        Welch segment of the H1 estimate (s).
    """
    sea = sea or paper_sea(3)
    loop = loop or paper_control_loop()
    unknown = [r for r in rows if r not in _VARIANTS]
    if unknown:
        raise ValueError(f"unknown ablation rows {unknown}; allowed: {ABLATION_ROWS}")
    chirp = ChirpSpec(
        amplitude=amplitude_nm,
        peak_frequency_hz=20.0,
        period_s=20.0,
        repeats=max(1, round(duration_s / 20.0)),
    )
    lin = SimOptions.linear()
    out = []
    for name in rows:
        v = _VARIANTS[name]
        lp = dataclasses.replace(loop, delay_samples=loop.delay_samples if v.delay else 0)
        est = (
            BacklashCompensatedSpring.from_stiffness(
                sea.spring.stiffness_extension_nm_per_rad,
                sea.spring.stiffness_compression_nm_per_rad,
                backlash_rad=sea.gear.backlash_rad,
            )
            if v.compensated
            else None
        )
        tl = pi_torque_loop(sea, lp, crossover_hz=crossover_hz, estimator=est, with_filter=v.filter)
        sc = Scenario(
            sea=sea,
            loop=lp,
            load=FixedOutput(),
            program=TorqueControl(torque_loop=tl, torque_reference=chirp),
            duration_s=duration_s,
            options=v.options(lin),
            name=f"ablation: {name}",
        )
        r = simulate(sc)
        f, h, _ = h1_response(
            r.torque_reference_nm, r.torque_spring_nm, lp.rate_hz, segment_s=segment_s
        )
        band = f <= 25.0
        bw = bandwidth_from_response(f[band], np.abs(h[band]), reference=1.0)
        err = r.torque_spring_nm - r.torque_reference_nm
        out.append(
            AblationRow(
                name=name,
                description=v.description,
                bandwidth_hz=bw,
                linear_bandwidth_hz=linear_closed_loop(sea, lp, tl).bandwidth_hz,
                rms_error_nm=float(np.sqrt(np.mean(err**2))),
                current_limited_fraction=float(np.mean(r.current_limited_fraction)),
            )
        )
    return AblationTable(
        rows=tuple(out), spring=sea.spring.name, amplitude_nm=amplitude_nm, duration_s=duration_s
    )
