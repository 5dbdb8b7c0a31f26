"""The named gaps between the paper and kneesea (issue 13), each computed from the model.

Each function takes what a reproduction has (records, loop designs, configuration, outcomes)
and returns a named result that states the mechanism in numbers:

* :func:`torque_trend` — how the torque bandwidth can scale with the spring's stiffness. Every
  regime of the loop gives f ∝ k_s^p with p ≤ 1: the current limit against the reflected
  inertia p = ½ (f = √(k_s (T_max/τ + 1)/J_eq)/2π), the motor speed limit p = 1
  (2π f τ/k_s · N ≤ ω_max), the linear loop (an integrating plant k_s/N per unit velocity, its
  gain ∝ k_s) p ≤ 1, less where each spring's H∞ design re-normalises the loop. The paper's
  6.8 → 9.6 Hz over 84 → 105 N m/rad is p ≈ 1.5.
* :func:`stiffness_gaps` — why the stiffness loop's bandwidths of the linear loop and the
  simulation exceed Table 5 while |k_v + jω b_int| matches it: T_k = k_v T(jω) + Z(jω), T the
  torque loop (τ_l per τ_d) and Z the loop's output impedance (≈ jω b_int). A lag φ of T turns
  k_v into k_v cos φ − j k_v sin φ, a *negative* damping k_v sin φ/ω that cancels part of
  b_int; the departure moves up to k_v/(2π (b_int − Δb)). The paper's numbers leave room
  for a lag of at most :attr:`StiffnessGap.allowed_lag_deg` at its bandwidth.
* :func:`gamma_readings` — γ of the published synthesis under every reading of Table 4 and
  both choices of exogenous inputs.
* :func:`stance_oscillation` — Fig. 21: the wearer's shank on K1 in stance is a mass–spring
  whose damping is what the torque loop's lag leaves of b_int plus the wearer's own.

Examples
--------
>>> round(log_slope(84.0, 105.0, 6.8, 9.6), 2)  # the paper's torque bandwidth vs k_s
1.55
>>> round(allowed_lag_deg(60.0, 3.0, 3.18), 1)  # at the one-line departure: no lag allowed
0.0
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kneesea.experiments.common import loop_params
from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.loops import (
    LoopDesign,
    linear_impedance_response,
    predicted_stiffness_departure_hz,
)
from kneesea.experiments.outcome import TaskOutcome
from kneesea.experiments.records import ResultRecord
from kneesea.experiments.registry import (
    SPRINGS,
    VIRTUAL_STIFFNESS_NM_PER_RAD,
    ExperimentId,
    LoopVariant,
)
from kneesea.identification import BandwidthDefinition, BandwidthStatus, bandwidth

__all__ = [
    "GammaReading",
    "StanceOscillation",
    "StiffnessGap",
    "TorqueTrend",
    "allowed_lag_deg",
    "gamma_readings",
    "log_slope",
    "stance_oscillation",
    "stiffness_gaps",
    "torque_trend",
]

_THRESHOLD = 10 ** (3.0 / 20.0)
"""|T|/k_v at the 3 dB departure."""


def log_slope(x1: float, x2: float, y1: float, y2: float) -> float:
    """d ln y / d ln x between two points: the exponent p of y ∝ x^p (NaN if undefined)."""
    if min(x1, x2, y1, y2) <= 0 or not all(map(math.isfinite, (x1, x2, y1, y2))) or x1 == x2:
        return math.nan
    return math.log(y2 / y1) / math.log(x2 / x1)


# --- torque bandwidth vs stiffness -----------------------------------------------------------


@dataclass(frozen=True)
class TorqueTrend:
    """Torque bandwidth against spring stiffness: the paper's, and each regime of the model.

    Attributes
    ----------
    stiffness_nm_per_rad
        k_s of springs 1–3 (the model's).
    paper_hz, simulated_hz, linear_hz, current_cap_hz
        Per spring: the paper's bandwidth; the as-built simulation's (5 N m chirp, NaN if not
        determined); the as-built linear sampled loop's; the current limit's cap on 5 N m
        against the reflected inertia.
    """

    stiffness_nm_per_rad: tuple[float, ...]
    paper_hz: tuple[float, ...]
    simulated_hz: tuple[float, ...]
    linear_hz: tuple[float, ...]
    current_cap_hz: tuple[float, ...]

    def exponent(self, values: Sequence[float]) -> float:
        """p of f ∝ k_s^p from spring 1 to spring 3."""
        k = self.stiffness_nm_per_rad
        return log_slope(k[0], k[-1], values[0], values[-1])

    @property
    def exponents(self) -> dict[str, float]:
        """p for the paper, the simulation, the linear loop and the current cap."""
        return {
            "paper": self.exponent(self.paper_hz),
            "simulation (as built)": self.exponent(self.simulated_hz),
            "linear loop (as built)": self.exponent(self.linear_hz),
            "current limit cap": self.exponent(self.current_cap_hz),
        }


MAX_REGIME_EXPONENT = 1.0
"""The largest p of any regime of the loop: the motor-speed cap (f ∝ k_s) and the linear loop
of an integrating plant whose gain ∝ k_s."""


def torque_trend(
    records: Sequence[ResultRecord],
    designs: Mapping[tuple[int, LoopVariant], LoopDesign],
    outcomes: Sequence[TaskOutcome],
    config: ExperimentConfig,
) -> TorqueTrend:
    """The :class:`TorqueTrend` of a reproduction (as-built variant)."""
    by_id = {r.id: r for r in records}
    cap: dict[int, float] = {}
    for o in outcomes:
        if o.task.experiment is ExperimentId.TORQUE_BANDWIDTH and o.task.spring is not None:
            cap[o.task.spring] = float(o.data.get("large_torque_limit_hz", math.nan))
    paper, sim, lin, caps, ks = [], [], [], [], []
    for n in SPRINGS:
        rec = by_id.get(f"torque_bandwidth.spring{n}.as_built")
        ks.append(config.spring(n).model_stiffness_nm_per_rad)
        paper.append(math.nan if rec is None or rec.paper is None else rec.paper)
        sim.append(math.nan if rec is None or rec.kneesea is None else rec.kneesea)
        d = designs.get((n, LoopVariant.AS_BUILT))
        lin.append(math.nan if d is None else d.predicted_bandwidth_hz)
        caps.append(cap.get(n, math.nan))
    return TorqueTrend(tuple(ks), tuple(paper), tuple(sim), tuple(lin), tuple(caps))


# --- stiffness control vs k_v + jω b_int -------------------------------------------------------


def allowed_lag_deg(stiffness_nm_per_rad: float, damping_nm_s_per_rad: float, f_hz: float) -> float:
    """The torque-loop lag φ (deg) for which |k_v e^{−jφ} + jω b| = √2 k_v at ``f_hz``.

    From k_v² + (ωb)² − 2 k_v ω b sin φ = 2 k_v²: sin φ = ((ωb)² − k_v²)/(2 k_v ω b).
    Negative: the departure at ``f_hz`` needs phase *lead* (more damping than b). NaN where
    no φ gives it.
    """
    wb = 2 * math.pi * f_hz * damping_nm_s_per_rad
    k = stiffness_nm_per_rad
    if wb <= 0:
        return math.nan
    s = (wb**2 - k**2) / (2 * k * wb)
    return math.degrees(math.asin(s)) if abs(s) <= 1 else math.nan


@dataclass(frozen=True)
class StiffnessGap:
    """One Table 5 number beside the models that explain the simulation's.

    Attributes
    ----------
    spring, stiffness_nm_per_rad
        Which entry.
    paper_hz, simulated_hz
        Table 5's bandwidth and the as-built simulation's (NaN if not determined).
    intrinsic_damping_nm_s_per_rad
        b_int measured by the as-built damping experiment of the same spring.
    one_line_hz
        Departure of |k_v + jω b_int|.
    ideal_torque_loop_hz
        Departure of the linear loop with an ideal torque loop (T = 1): k_v + Z(jω).
    linear_hz
        Departure of the whole linear loop.
    lag_deg
        The linear torque loop's phase lag at :attr:`one_line_hz` (deg).
    lag_damping_nm_s_per_rad
        k_v sin φ / ω there: the damping the lag takes away.
    lag_model_hz
        Departure of |k_v + jω (b_int − Δb)|: the one-line model with the lag's damping loss.
    allowed_lag_deg
        The lag (deg) the paper's bandwidth allows with this b_int (negative: lead needed).
    """

    spring: int
    stiffness_nm_per_rad: float
    paper_hz: float
    simulated_hz: float
    intrinsic_damping_nm_s_per_rad: float
    one_line_hz: float
    ideal_torque_loop_hz: float
    linear_hz: float
    lag_deg: float
    lag_damping_nm_s_per_rad: float
    lag_model_hz: float
    allowed_lag_deg: float


def _departure_hz(
    f: NDArray[np.float64], h: NDArray[np.complex128], band: tuple[float, float]
) -> float:
    bw = bandwidth(f, h, definition=BandwidthDefinition.DEPARTURE, reference_band_hz=band)
    return bw.frequency_hz if bw.status is BandwidthStatus.DETERMINED else math.nan


def stiffness_gaps(
    records: Sequence[ResultRecord],
    designs: Mapping[tuple[int, LoopVariant], LoopDesign],
    config: ExperimentConfig,
    *,
    max_frequency_hz: float = 20.0,
) -> list[StiffnessGap]:
    """A :class:`StiffnessGap` for each Table 5 entry (as-built loop)."""
    by_id = {r.id: r for r in records}
    f = np.geomspace(0.01, max_frequency_hz, 1500)
    band = config.impedance_reference_band_hz
    out: list[StiffnessGap] = []
    for n in SPRINGS:
        design = designs.get((n, LoopVariant.AS_BUILT))
        b_rec = by_id.get(f"intrinsic_damping.spring{n}.as_built")
        if design is None or b_rec is None or b_rec.kneesea is None:
            continue
        b = b_rec.kneesea
        params = config.sea_with(n).linear()
        lp = loop_params(config, LoopVariant.AS_BUILT)
        z = -linear_impedance_response(design, params, lp, f)  # the loop's own impedance
        for kv in VIRTUAL_STIFFNESS_NM_PER_RAD:
            full = -linear_impedance_response(design, params, lp, f, stiffness_nm_per_rad=kv)
            t = (full - z) / kv  # the torque loop τ_l/τ_d (→ 1 at low frequency)
            rec = by_id.get(f"stiffness_bandwidth.spring{n}.kv{kv:g}.as_built")
            one = predicted_stiffness_departure_hz(kv, b)
            w1 = 2 * math.pi * one
            t1 = complex(np.interp(one, f, t.real) + 1j * np.interp(one, f, t.imag))
            lag = -math.degrees(math.atan2(t1.imag, t1.real))
            db = kv * abs(t1) * math.sin(math.radians(lag)) / w1
            paper = math.nan if rec is None or rec.paper is None else rec.paper
            out.append(
                StiffnessGap(
                    spring=n,
                    stiffness_nm_per_rad=kv,
                    paper_hz=paper,
                    simulated_hz=math.nan if rec is None or rec.kneesea is None else rec.kneesea,
                    intrinsic_damping_nm_s_per_rad=b,
                    one_line_hz=one,
                    ideal_torque_loop_hz=_departure_hz(f, z + kv, band),
                    linear_hz=_departure_hz(f, full, band),
                    lag_deg=lag,
                    lag_damping_nm_s_per_rad=db,
                    lag_model_hz=predicted_stiffness_departure_hz(kv, b - db),
                    allowed_lag_deg=allowed_lag_deg(kv, b, paper),
                )
            )
    return out


# --- γ ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GammaReading:
    """γ of the published synthesis for one reading of Table 4 and one choice of inputs."""

    reading: str
    inputs: str
    gamma: float


def gamma_readings(spring: int = 1) -> list[GammaReading]:
    """γ for every :class:`~kneesea.synthesis.weights.Table4Reading` × exogenous inputs.

    The integrator shift of eq. (14)'s pole at the origin (the one unpublished number of the
    synthesis) does not move γ: the tests check it over four decades.
    """
    from kneesea.synthesis.design import synthesize
    from kneesea.synthesis.hinf import SynthesisError
    from kneesea.synthesis.mixsens import ExogenousInputs
    from kneesea.synthesis.weights import EpsilonAssignment, GainReading, Table4Reading

    out = []
    for g in GainReading:
        for e in EpsilonAssignment:
            reading = Table4Reading(gains=g, epsilons=e)
            for inp in ExogenousInputs:
                try:
                    g_opt = synthesize(spring, reading=reading, inputs=inp).gamma
                except SynthesisError:  # pragma: no cover - every reading is feasible today
                    g_opt = None
                gamma = math.nan if g_opt is None else float(g_opt)
                out.append(GammaReading(reading.label, inp.value, gamma))
    return out


# --- Fig. 21 -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class StanceOscillation:
    """The shank on K1 in stance as a mass–spring–damper (Fig. 21).

    Attributes
    ----------
    stiffness_nm_per_rad
        K1 + the wearer's joint stiffness (the preset of the run) + gravity's m g l.
    inertia_kg_m2
        Shank and foot about the knee.
    natural_frequency_hz
        √(k/I)/2π.
    rendered_damping_nm_s_per_rad
        Im T_k(jω_n)/ω_n of the as-built linear loop at K1: b_int less the lag's share.
    wearer_damping_nm_s_per_rad
        The wearer's joint damping (the preset of the run) and the leg's own.
    damping_ratio
        ζ = b_total/(2√(k I)).
    """

    stiffness_nm_per_rad: float
    inertia_kg_m2: float
    natural_frequency_hz: float
    rendered_damping_nm_s_per_rad: float
    wearer_damping_nm_s_per_rad: float
    damping_ratio: float


def stance_oscillation(
    design: LoopDesign,
    config: ExperimentConfig,
    *,
    wearer_stiffness_nm_per_rad: float,
    wearer_damping_nm_s_per_rad: float,
    spring: int = 3,
) -> StanceOscillation:
    """:class:`StanceOscillation` for the K1 of ``config.gait`` and a wearer's joint impedance."""
    leg = config.people.leg
    k1 = config.gait.stance_stiffness_nm_per_rad
    k = k1 + wearer_stiffness_nm_per_rad + leg.joint_stiffness_nm_per_rad
    k += leg.mass_kg * 9.81 * leg.com_distance_m
    inertia = leg.inertia_about_knee_kg_m2
    fn = math.sqrt(k / inertia) / (2 * math.pi)
    h = -linear_impedance_response(
        design,
        config.sea_with(spring).linear(),
        loop_params(config, design.variant),
        np.array([fn]),
        stiffness_nm_per_rad=k1,
    )
    b_rendered = float(h[0].imag) / (2 * math.pi * fn)
    b_wearer = wearer_damping_nm_s_per_rad + leg.joint_damping_nm_s_per_rad
    zeta = (b_rendered + b_wearer) / (2 * math.sqrt(k * inertia))
    return StanceOscillation(k, inertia, fn, b_rendered, b_wearer, zeta)
