"""Robustness of the torque controllers under uncertainty: Monte Carlo on the compiled kernel.

Each controller is tuned once, on the nominal plant (:mod:`kneesea.synthesis.controllers`), and
then run unchanged on plants drawn from :class:`UncertaintyRanges` (documented in
``docs/robustness.md``): spring stiffness, inertia, friction, backlash, PC → drive delay, the
drive's velocity-loop gains, the current limit and the wearer's knee impedance. Its torque
estimate keeps the nominal k_s (the controller does not know the plant changed).

One sample is one closed-loop simulation (:func:`run_sample`): the shank worn by a wearer with
the sample's knee impedance, τ_d a 2 N m step for :data:`STEP_S`, then a multisine of
:data:`MULTISINE_HZ` (0.3 N m each). From it:

* **stable** — the simulation did not diverge, and over the last half second of the step the
  torque's standard deviation stays below :data:`OSCILLATION_NM` (a loop unstable in the
  nonlinear plant diverges or oscillates);
* **current chatter** — over the same half second, holding a constant torque, the current
  reaches 90 % of its limit (the loop is stable in torque, but turns encoder counts into
  current spikes: heat and noise a lab would not accept);
* **bandwidth** — |τ_s/τ_d| at the multisine's frequencies by a joint least-squares fit, the
  first crossing of 1/√2 (interpolated; the top component when it is never crossed, so the
  distribution is censored there); small-signal, with the wearer attached;
* **Z-width** — of the sample's linear sampled port (:func:`~kneesea.synthesis.general_loop.
  port_impedance` on the sample's k_s, J_eq, B_eq, velocity gains and delay) with the sample's
  wearer damping as allowance;
* **linearly stable** — the poles of the sample's linear sampled loop (output locked).

The samples run in chunks on a Dask client (:mod:`kneesea.cluster`). The worst samples (the
unstable ones first, then the lowest bandwidths) are kept as :class:`ReplayableScenario`:
the parameters and the controller's matrices in JSON, rebuilt and simulated again by
:func:`replay`.

The linear robust margins beside (:func:`linear_margins`): the multiplicative-uncertainty
radius 1/‖T_i‖∞ at the plant input (any stable multiplicative perturbation of the actuator
smaller than that at every frequency keeps the loop stable), the gain margins (the exact
structured-singular-value bound for one real gain) and the delay margin; compared with the
sampled ranges they say which perturbations the linear analysis guarantees, and the Monte
Carlo says where it is optimistic (linearly stable, unstable in the nonlinear plant). And the
structured singular value μ of the loop against k_s, J_eq, k_p, k_i and the delay together
(:mod:`kneesea.synthesis.structured`, radii from the ranges by :func:`mu_radii`, one Dask task
per controller beside the samples), with :func:`verdict`: agree, optimistic or pessimistic.

Examples
--------
>>> ranges = UncertaintyRanges()
>>> s = draw_samples(ranges, 3, seed=1)
>>> len(s), 0.8 <= s[0].stiffness_factor <= 1.2, s[0].delay_samples in (0, 1, 2)
(3, True, True)
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kneesea.control.lti import DiscreteStateSpace
from kneesea.control.torque_loop import TorqueLoop
from kneesea.experiments.config import ExperimentConfig
from kneesea.model.params import ControlLoopParams, SEALinearParams, SEAParams
from kneesea.model.validation import NO_VALUE, InputError, ParameterError, one_line
from kneesea.sim.baseline import bandwidth_from_response
from kneesea.sim.errors import SimulationDivergedError
from kneesea.sim.frf import sine_fit_response
from kneesea.sim.loads import HumanLeg, HumanParams
from kneesea.sim.programs import TorqueControl
from kneesea.sim.scenario import Scenario, SimulationResult, simulate
from kneesea.sim.signals import SampledSignal
from kneesea.synthesis.controllers import ControllerKind, TorqueController
from kneesea.synthesis.general_loop import port_impedance, z_width
from kneesea.synthesis.structured import StructuredMu, UncertaintyRadii, structured_mu

__all__ = [
    "MULTISINE_HZ",
    "SCENARIO_FORMAT",
    "SCENARIO_VERSION",
    "ControllerRobustness",
    "Distribution",
    "LinearMargins",
    "LinearVerdict",
    "ReplayableScenario",
    "RobustnessResult",
    "SampleOutcome",
    "SavedScenario",
    "ScenarioFileError",
    "UncertainSample",
    "UncertaintyRanges",
    "draw_samples",
    "linear_margins",
    "mu_radii",
    "read_scenario",
    "replay",
    "run_chunk",
    "run_robustness",
    "run_sample",
    "scenario_to_dict",
    "verdict",
    "warm_up",
]

STEP_S = 1.0
"""Duration of the 2 N m step (s)."""
STEP_NM = 2.0
MULTISINE_S = 2.0
"""Duration of the multisine (s); its frequencies are whole multiples of 1/MULTISINE_S."""
MULTISINE_HZ: tuple[float, ...] = (1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 14.0, 20.0, 28.0)
"""Components of the multisine (Hz), Schroeder phases; those below a quarter of the rate."""
MULTISINE_NM = 0.6
"""Amplitude of each component (N m): two counts of the output encoder's torque step
(k_s × 2π/2000 ≈ 0.33 N m), and below the current-limited envelope up to about 25 Hz."""
OSCILLATION_NM = 0.5
"""Largest standard deviation of the torque (N m) over the end of the step of a stable loop."""
Z_POINTS = 200
"""Frequencies of the per-sample port impedance."""
MAX_CHUNK = 100
"""Most samples in one Dask task (≈ 0.6 s of one core): short enough that the last task's
tail is small, long enough that the scheduler's ≈ 1 ms per task does not count."""


@dataclass(frozen=True, kw_only=True)
class UncertaintyRanges:
    """The ranges the Monte Carlo draws from (uniform, or log-uniform where said).

    Attributes
    ----------
    stiffness
        Factor on both spring stiffnesses (the paper's measured springs differ from the FEM by
        about 45 % and from each other by ±4 %; ±20 % is the issue's range).
    inertia
        Factor on the rotor and worm inertias (J_eq is dominated by (J_m + J_wg) N²).
    friction
        Factor on the Coulomb friction of motor and gear (log-uniform): unpublished.
    backlash
        Factor on the backlash half-width (0 to twice the paper's ±0.0044 rad).
    delay_samples
        PC → drive delay, whole samples (uniform over the integers).
    velocity_gains
        Factor on the drive's velocity-loop k_p and k_i (independently).
    current_limit
        Factor on the drive's peak and continuous current (a drive derated or set lower).
    wearer_stiffness_nm_per_rad, wearer_damping_nm_s_per_rad
        The wearer's knee impedance (log-uniform), from the compliant to the resisting preset.
    """

    stiffness: tuple[float, float] = (0.8, 1.2)
    inertia: tuple[float, float] = (0.8, 1.2)
    friction: tuple[float, float] = (0.5, 2.0)
    backlash: tuple[float, float] = (0.0, 2.0)
    delay_samples: tuple[int, int] = (0, 2)
    velocity_gains: tuple[float, float] = (0.7, 1.3)
    current_limit: tuple[float, float] = (0.7, 1.0)
    wearer_stiffness_nm_per_rad: tuple[float, float] = (5.0, 250.0)
    wearer_damping_nm_s_per_rad: tuple[float, float] = (0.5, 5.0)


@dataclass(frozen=True)
class UncertainSample:
    """One draw: factors on the nominal parameters, the delay and the wearer (see the ranges)."""

    index: int
    stiffness_factor: float
    inertia_factor: float
    friction_factor: float
    backlash_factor: float
    delay_samples: int
    kp_factor: float
    ki_factor: float
    current_factor: float
    wearer_stiffness_nm_per_rad: float
    wearer_damping_nm_s_per_rad: float
    seed: int


def draw_samples(ranges: UncertaintyRanges, n: int, *, seed: int = 0) -> list[UncertainSample]:
    """``n`` samples from ``ranges`` (reproducible for a given ``seed``)."""
    rng = np.random.default_rng(seed)

    def u(r: tuple[float, float]) -> float:
        return float(rng.uniform(*r))

    def logu(r: tuple[float, float]) -> float:
        return float(math.exp(rng.uniform(math.log(r[0]), math.log(r[1]))))

    return [
        UncertainSample(
            index=i,
            stiffness_factor=u(ranges.stiffness),
            inertia_factor=u(ranges.inertia),
            friction_factor=logu(ranges.friction),
            backlash_factor=u(ranges.backlash),
            delay_samples=int(rng.integers(ranges.delay_samples[0], ranges.delay_samples[1] + 1)),
            kp_factor=u(ranges.velocity_gains),
            ki_factor=u(ranges.velocity_gains),
            current_factor=u(ranges.current_limit),
            wearer_stiffness_nm_per_rad=logu(ranges.wearer_stiffness_nm_per_rad),
            wearer_damping_nm_s_per_rad=logu(ranges.wearer_damping_nm_s_per_rad),
            seed=int(rng.integers(0, 2**31 - 1)),
        )
        for i in range(n)
    ]


def _scaled(obj: Any, **factors: float) -> Any:
    """``obj`` (a frozen dataclass) with each named field multiplied by its factor."""
    return dataclasses.replace(obj, **{f: getattr(obj, f) * k for f, k in factors.items()})


_SPRING_STIFFNESSES = (
    "model_stiffness_nm_per_rad",
    "stiffness_extension_nm_per_rad",
    "stiffness_compression_nm_per_rad",
)


def perturbed_sea(sea: SEAParams, s: UncertainSample) -> SEAParams:
    """The actuator of sample ``s``."""
    return dataclasses.replace(
        sea,
        motor=_scaled(
            sea.motor, rotor_inertia_kg_m2=s.inertia_factor, coulomb_friction_nm=s.friction_factor
        ),
        gear=_scaled(
            sea.gear,
            worm_inertia_kg_m2=s.inertia_factor,
            coulomb_friction_nm=s.friction_factor,
            backlash_rad=s.backlash_factor,
        ),
        spring=_scaled(sea.spring, **dict.fromkeys(_SPRING_STIFFNESSES, s.stiffness_factor)),
        velocity_loop=_scaled(
            sea.velocity_loop, kp_a_s_per_rad=s.kp_factor, ki_a_per_rad=s.ki_factor
        ),
        drive=_scaled(
            sea.drive, peak_current_a=s.current_factor, continuous_current_a=s.current_factor
        ),
    )


def perturbed_linear(p: SEALinearParams, sea: SEAParams, s: UncertainSample) -> SEALinearParams:
    """Eq. (14)'s parameters of sample ``s``: the nominal ones with the sample's factors."""
    j_nominal, j = sea.equivalent_inertia_kg_m2, perturbed_sea(sea, s).equivalent_inertia_kg_m2
    return _scaled(
        p,
        spring_stiffness_nm_per_rad=s.stiffness_factor,
        equivalent_inertia_kg_m2=j / j_nominal,
        kp_a_s_per_rad=s.kp_factor,
        ki_a_per_rad=s.ki_factor,
    )


# --------------------------------------------------------------------------------------------
# One sample
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ControllerSpec:
    """What a worker needs of a controller: its matrices, loop, estimator and clamp."""

    kind: ControllerKind
    name: str
    controller: DiscreteStateSpace
    loop: ControlLoopParams
    plant_params: SEALinearParams
    torque_loop: TorqueLoop


@dataclass(frozen=True)
class SampleOutcome:
    """What one sample gave (NaN where not measured)."""

    index: int
    stable: bool
    diverged: bool
    current_chatter: bool
    linear_stable: bool
    bandwidth_hz: float
    z_width_nm_per_rad: float
    torque_std_nm: float
    peak_current_fraction: float


@functools.lru_cache(maxsize=8)
def _reference(rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Time (s) and τ_d (N m) of every sample at ``rate_hz`` (computed once, read-only)."""
    n = round((STEP_S + MULTISINE_S) * rate_hz)
    t = np.arange(n) / rate_hz
    ref = np.full(n, STEP_NM)
    ms = t >= STEP_S
    freqs = _multisine_hz(rate_hz)
    for k, f in enumerate(freqs):
        phase = -math.pi * k * (k + 1) / len(freqs)  # Schroeder: a low crest factor
        ref[ms] += MULTISINE_NM * np.sin(2 * math.pi * f * (t[ms] - STEP_S) + phase)
    t.flags.writeable = ref.flags.writeable = False
    return t, ref


def _multisine_hz(rate_hz: float) -> list[float]:
    return [f for f in MULTISINE_HZ if f < 0.25 * rate_hz]


def sample_scenario(
    config: ExperimentConfig, spring: int, spec: ControllerSpec, s: UncertainSample
) -> Scenario:
    """The closed-loop scenario of sample ``s`` (what :func:`replay` rebuilds)."""
    sea = perturbed_sea(config.sea_with(spring), s)
    loop = dataclasses.replace(spec.loop, delay_samples=s.delay_samples)
    t, ref = _reference(loop.rate_hz)
    human = HumanParams(
        stiffness_nm_per_rad=s.wearer_stiffness_nm_per_rad,
        damping_nm_s_per_rad=s.wearer_damping_nm_s_per_rad,
    )
    return Scenario(
        sea=sea,
        loop=loop,
        load=HumanLeg(leg=config.people.leg, human=human),
        program=TorqueControl(
            torque_loop=spec.torque_loop, torque_reference=SampledSignal(ref, loop.rate_hz)
        ),
        duration_s=t.size / loop.rate_hz,
        options=config.sim,
        seed=s.seed,
        name=f"robustness {spec.kind.value} sample {s.index}",
    )


def _measure(
    r: SimulationResult, rate_hz: float, i_peak: float
) -> tuple[bool, bool, float, float, float]:
    t, ref = _reference(rate_hz)
    tau = np.asarray(r.column("torque_spring_nm"))
    cur = np.abs(np.asarray(r.column("current_a")))
    late = (t >= STEP_S - 0.5) & (t < STEP_S)
    std = float(np.std(tau[late]))
    frac = float(np.max(cur[late]) / i_peak)
    stable = std < OSCILLATION_NM
    chatter = frac >= 0.9
    ms = t >= STEP_S
    freqs = _multisine_hz(rate_hz)
    h = sine_fit_response(t[ms], ref[ms], tau[ms], freqs)
    bw = bandwidth_from_response(np.asarray(freqs), np.abs(h), reference=1.0)
    if not math.isfinite(bw):  # within 3 dB over the multisine: censored at its top
        bw = freqs[-1]
    return stable, chatter, bw if stable else math.nan, std, frac


def run_sample(
    config: ExperimentConfig,
    spring: int,
    spec: ControllerSpec,
    s: UncertainSample,
    *,
    linear: bool = True,
) -> SampleOutcome:
    """Simulate sample ``s`` and measure it (module docstring)."""
    sc = sample_scenario(config, spring, spec, s)
    lin_stable, zw = True, math.nan
    if linear:
        p = perturbed_linear(spec.plant_params, config.sea_with(spring), s)
        lp = sc.loop
        port = port_impedance(spec.controller, p, lp, points=Z_POINTS)  # poles included
        lin_stable = port.stable
        if lin_stable:
            zw = z_width(port, s.wearer_damping_nm_s_per_rad)
    try:
        r = simulate(sc)
    except SimulationDivergedError:
        return SampleOutcome(s.index, False, True, False, lin_stable, math.nan, zw, math.nan, 1.0)
    stable, chatter, bw, std, frac = _measure(r, sc.loop.rate_hz, sc.sea.drive.peak_current_a)
    return SampleOutcome(s.index, stable, False, chatter, lin_stable, bw, zw, std, frac)


def warm_up(config: ExperimentConfig, spring: int, spec: ControllerSpec) -> None:
    """Make a worker ready to simulate: its imports, the compiled kernel's cache, the FFT plans.

    One short nominal-ish sample (linear part included), its outcome discarded. Run on every
    worker (``client.run``) before the timed Monte Carlo, so that no task pays the start-up.
    """
    s = UncertainSample(0, 1.0, 1.0, 1.0, 1.0, spec.loop.delay_samples, 1.0, 1.0, 1.0, 50, 1, 0)
    run_sample(config, spring, spec, s)


def run_chunk(
    config: ExperimentConfig,
    spring: int,
    spec: ControllerSpec,
    samples: Sequence[UncertainSample],
    linear: bool = True,
) -> list[SampleOutcome]:
    """:func:`run_sample` for each of ``samples`` (one Dask task)."""
    return [run_sample(config, spring, spec, s, linear=linear) for s in samples]


# --------------------------------------------------------------------------------------------
# Linear robust margins
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LinearMargins:
    """The nominal loop's robust margins (sampled, output locked, broken at the input).

    Attributes
    ----------
    multiplicative_radius
        1/‖T_i‖∞: the largest relative perturbation of the actuator, at every frequency, the
        loop is guaranteed to tolerate (-).
    gain_range
        The loop-gain factors [low, high] the gain margins allow (the exact μ bound for one
        real gain): k_s ±20 % and the velocity-loop gains move the gain.
    delay_margin_samples
        Extra delay (samples) the smallest phase margin allows at its crossover.
    guarantees_stiffness_range
        The stiffness range of the Monte Carlo is inside ``gain_range``.
    guarantees_delay_range
        Two samples of delay in total are within the delay margin.
    """

    multiplicative_radius: float
    gain_range: tuple[float, float]
    delay_margin_samples: float
    guarantees_stiffness_range: bool
    guarantees_delay_range: bool


def linear_margins(tc: TorqueController, ranges: UncertaintyRanges) -> LinearMargins:
    """The linear robust margins of ``tc`` (module docstring)."""
    from kneesea.synthesis.general_loop import actuator_model, closed_loop

    a = tc.analysis
    act = actuator_model(tc.plant_params, tc.loop)
    cl = closed_loop(act, tc.controller).system
    # T_i: from an input disturbance at u to u_K, closed; |T_i| on the grid
    opened = closed_loop(act, tc.controller, open_loop=True).system
    f = np.logspace(-2, math.log10(0.5 * tc.loop.rate_hz * (1 - 1e-9)), 2000)
    lv = -opened.frequency_response(f)[:, 1, 0]
    t_i = np.abs(lv / (1.0 + lv))
    radius = float(1.0 / np.max(t_i)) if cl.n_states else math.inf
    lo, hi = 0.0, math.inf
    for gm in a.gain_margins_db:
        factor = 10.0 ** (gm / 20.0)
        if factor > 1.0:
            hi = min(hi, factor)
        else:
            lo = max(lo, factor)
    pm, fpm = a.phase_margin_deg, a.phase_margin_hz
    dm = (
        math.inf
        if pm is None or fpm is None
        else math.radians(pm) / (2 * math.pi * fpm) * tc.loop.rate_hz
    )
    extra = ranges.delay_samples[1] - tc.loop.delay_samples
    return LinearMargins(
        multiplicative_radius=radius,
        gain_range=(lo, hi),
        delay_margin_samples=dm,
        guarantees_stiffness_range=lo < ranges.stiffness[0] and ranges.stiffness[1] < hi,
        guarantees_delay_range=dm > extra,
    )


# --------------------------------------------------------------------------------------------
# The Monte Carlo
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Distribution:
    """Quantiles of a sampled quantity over the stable samples (NaN-free)."""

    n: int
    mean: float
    p05: float
    p50: float
    p95: float
    minimum: float
    maximum: float

    @classmethod
    def of(cls, x: Sequence[float]) -> Distribution:
        """The distribution of the finite values of ``x``."""
        v = np.asarray([y for y in x if math.isfinite(y)], dtype=float)
        if v.size == 0:
            nan = math.nan
            return cls(0, nan, nan, nan, nan, nan, nan)
        q = np.quantile(v, [0.05, 0.5, 0.95])
        return cls(
            int(v.size), float(v.mean()), float(q[0]), float(q[1]), float(q[2]),
            float(v.min()), float(v.max()),
        )  # fmt: skip


@dataclass(frozen=True)
class ReplayableScenario:
    """A worst case: the sample and what it gave; ``path`` the file :func:`replay` reads.

    The file (:func:`scenario_to_dict`) holds, besides, the controller as its design file
    (:mod:`kneesea.synthesis.io`) and the loop it ran in.
    """

    controller: str
    kind: ControllerKind
    spring: int
    sample: UncertainSample
    outcome: SampleOutcome
    path: str = ""


class LinearVerdict(enum.Enum):
    """μ (linear, output locked) against the Monte Carlo (nonlinear, with the wearer)."""

    AGREE = "agree"
    """Both say stable everywhere, or both find unstable plants."""
    OPTIMISTIC = "optimistic"
    """μ guarantees the whole ranges, the Monte Carlo finds unstable samples."""
    PESSIMISTIC = "pessimistic"
    """μ does not guarantee the ranges, every Monte Carlo sample is stable."""


def verdict(mu: StructuredMu, p_stable: float) -> LinearVerdict:
    """Where the linear analysis stands against the Monte Carlo's P(stable)."""
    if mu.guaranteed and p_stable < 1.0:
        return LinearVerdict.OPTIMISTIC
    if not mu.guaranteed and p_stable == 1.0:
        return LinearVerdict.PESSIMISTIC
    return LinearVerdict.AGREE


def mu_radii(
    tc: TorqueController, ranges: UncertaintyRanges, config: ExperimentConfig
) -> UncertaintyRadii:
    """The Monte Carlo's ranges as μ's radii around ``tc``'s nominal plant: the largest
    relative change of k_s, J_eq (through the rotor and worm inertias), k_p and k_i, and of the
    delay from the loop's."""

    def half(r: tuple[float, float]) -> float:
        return max(abs(r[0] - 1.0), abs(r[1] - 1.0))

    sea = config.sea_with(tc.spring if tc.spring is not None else 3)
    j0 = sea.equivalent_inertia_kg_m2
    one = UncertainSample(0, 1.0, 1.0, 1.0, 1.0, 0, 1.0, 1.0, 1.0, 1.0, 1.0, 0)
    j_factors = [
        perturbed_sea(sea, dataclasses.replace(one, inertia_factor=f)).equivalent_inertia_kg_m2 / j0
        for f in ranges.inertia
    ]
    d0 = tc.loop.delay_samples
    return UncertaintyRadii(
        stiffness=half(ranges.stiffness),
        inertia=max(abs(f - 1.0) for f in j_factors),
        kp=half(ranges.velocity_gains),
        ki=half(ranges.velocity_gains),
        delay_samples=float(max(d0 - ranges.delay_samples[0], ranges.delay_samples[1] - d0)),
    )


@dataclass(frozen=True)
class ControllerRobustness:
    """The Monte Carlo of one controller."""

    name: str
    kind: ControllerKind
    spring: int
    rate_hz: float
    samples: int
    p_stable: float
    p_current_chatter: float
    """Fraction of the stable samples whose current chatters at its limit."""
    p_linear_stable: float
    p_linear_optimistic: float
    """Fraction of samples linearly stable but unstable in the nonlinear plant."""
    p_linear_pessimistic: float
    """Fraction linearly unstable but stable in the nonlinear plant."""
    bandwidth_hz: Distribution
    z_width_nm_per_rad: Distribution
    margins: LinearMargins
    worst: tuple[ReplayableScenario, ...] = field(default=())
    mu: StructuredMu | None = None
    """μ of the loop against k_s, J_eq, k_p, k_i and the delay together (:func:`mu_radii`)."""
    linear_vs_monte_carlo: LinearVerdict | None = None
    """What μ says beside what the Monte Carlo found (:func:`verdict`)."""


@dataclass(frozen=True)
class RobustnessResult:
    """Every controller's Monte Carlo, the ranges and how it was run."""

    controllers: tuple[ControllerRobustness, ...]
    ranges: UncertaintyRanges
    seed: int
    elapsed_s: float
    """Wall time of the Monte Carlo (s): first task sent to last outcome back."""
    workers: int
    warmup_s: float = 0.0
    """Wall time (s) of sending the inputs to every worker and warming it (:func:`warm_up`)."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return _plain(self)


def _plain(x: Any) -> Any:
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, tuple | list):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if hasattr(x, "value") and not isinstance(x, float | int | str | bool):
        return x.value
    return x


def _spec(tc: TorqueController, config: ExperimentConfig, spring: int) -> ControllerSpec:
    from kneesea.experiments.controller_comparison import torque_loop_for

    return ControllerSpec(
        tc.kind,
        tc.name,
        tc.controller,
        tc.loop,
        tc.plant_params,
        torque_loop_for(tc, config.sea_with(spring), config),
    )


def _worst(outcomes: Sequence[SampleOutcome], n: int) -> list[SampleOutcome]:
    def badness(o: SampleOutcome) -> tuple[int, int, float]:
        bw = o.bandwidth_hz if math.isfinite(o.bandwidth_hz) else 0.0
        return (int(o.stable), int(not o.current_chatter), bw)

    return sorted(outcomes, key=badness)[:n]


def run_robustness(
    client: Any,
    controllers: Sequence[TorqueController],
    *,
    config: ExperimentConfig | None = None,
    spring: int = 3,
    samples: int = 200,
    ranges: UncertaintyRanges | None = None,
    seed: int = 0,
    chunk: int | None = None,
    worst: int = 3,
    out_dir: Path | None = None,
    linear: bool = True,
    structured: bool = True,
    on_progress: Callable[[int, int], None] | None = None,
) -> RobustnessResult:
    """The Monte Carlo of each controller on ``client`` (one chunk of samples per task).

    Every controller sees the same samples. Worst cases are written to ``out_dir`` (if given)
    as ``worst-<kind>-<index>.json``.

    How it is distributed (what makes 2 workers twice as fast as one): the configuration and
    each controller are sent to every worker once (``scatter``); every worker is warmed first
    (:func:`warm_up`: imports and the compiled kernel's cache, timed apart as ``warmup_s``);
    the samples go in :func:`~kneesea.cluster.balanced_chunks` — at least
    :data:`~kneesea.cluster.CHUNKS_PER_WORKER` per worker and controller, at most ``chunk``
    (default :data:`MAX_CHUNK`) samples each — so the idle tail is short; a task returns its
    outcomes only (a few hundred bytes per sample). ``elapsed_s`` is the wall time from the
    first task sent to the last outcome back.
    """
    import time

    from kneesea.cluster import as_completed, balanced_chunks

    cfg = config if config is not None else ExperimentConfig()
    rg = ranges if ranges is not None else UncertaintyRanges()
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise InputError("--samples", samples, "must be a whole number >= 1")
    draws = draw_samples(rg, samples, seed=seed)
    workers = len(client.scheduler_info().get("workers", {}))
    chunks = balanced_chunks(draws, workers, max_size=chunk or MAX_CHUNK)
    specs = [_spec(tc, cfg, spring) for tc in controllers]
    t_warm = time.perf_counter()
    cfg_f = client.scatter(cfg, broadcast=True)
    spec_fs = [client.scatter(sp, broadcast=True) for sp in specs]
    if specs:
        client.run(warm_up, cfg, spring, specs[0])
    t0 = time.perf_counter()
    mu_futures = (
        {
            tc.kind: client.submit(structured_mu, tc, mu_radii(tc, rg, cfg), pure=False)
            for tc in controllers
        }
        if structured
        else {}
    )
    futures = {}
    for tc, spec_f in zip(controllers, spec_fs, strict=True):
        for c in chunks:
            fut = client.submit(run_chunk, cfg_f, spring, spec_f, c, linear, pure=False)
            futures[fut] = tc.kind
    results: dict[ControllerKind, list[SampleOutcome]] = {tc.kind: [] for tc in controllers}
    for done, fut in enumerate(as_completed(list(futures)), start=1):
        results[futures[fut]].extend(fut.result())
        if on_progress is not None:
            on_progress(done, len(futures))
    mus: dict[ControllerKind, StructuredMu] = {k: f.result() for k, f in mu_futures.items()}
    elapsed = time.perf_counter() - t0
    out: list[ControllerRobustness] = []
    by_index = {s.index: s for s in draws}
    for tc in controllers:
        res = sorted(results[tc.kind], key=lambda o: o.index)
        n = len(res)
        stable = [o.stable for o in res]
        lin = [o.linear_stable for o in res]
        kept: list[ReplayableScenario] = []
        for o in _worst(res, worst):
            rep = ReplayableScenario(
                controller=tc.name,
                kind=tc.kind,
                spring=spring,
                sample=by_index[o.index],
                outcome=o,
            )
            if out_dir is not None:
                path = _save(rep, tc, out_dir)
                rep = dataclasses.replace(rep, path=str(path))
            kept.append(rep)
        out.append(
            ControllerRobustness(
                name=tc.name,
                kind=tc.kind,
                spring=spring,
                rate_hz=tc.rate_hz,
                samples=n,
                p_stable=sum(stable) / n,
                p_current_chatter=sum(o.current_chatter for o in res if o.stable)
                / max(1, sum(stable)),
                p_linear_stable=sum(lin) / n,
                p_linear_optimistic=sum(lv and not s for lv, s in zip(lin, stable, strict=True))
                / n,
                p_linear_pessimistic=sum(s and not lv for lv, s in zip(lin, stable, strict=True))
                / n,
                bandwidth_hz=Distribution.of([o.bandwidth_hz for o in res if o.stable]),
                z_width_nm_per_rad=Distribution.of([o.z_width_nm_per_rad for o in res]),
                margins=linear_margins(tc, rg),
                worst=tuple(kept),
                mu=mus.get(tc.kind),
                linear_vs_monte_carlo=None
                if tc.kind not in mus
                else verdict(mus[tc.kind], sum(stable) / n),
            )
        )
    return RobustnessResult(tuple(out), rg, seed, elapsed, workers, t0 - t_warm)


SCENARIO_FORMAT = "kneesea.robustness.scenario"
"""The ``format`` of a worst-case file."""
SCENARIO_VERSION = 2
"""Its ``version``: 2 holds the controller as a design file (1 held bare matrices)."""


class ScenarioFileError(InputError):
    """A worst-case file is unreadable, foreign or inconsistent (one line: file, key, why)."""

    def __init__(self, source: str, where: str, why: str, value: object = NO_VALUE) -> None:
        super().__init__(where, value, why, source=source)


def scenario_to_dict(rep: ReplayableScenario, tc: TorqueController) -> dict[str, Any]:
    """The worst-case file of ``rep`` (``tc`` its controller): JSON-ready.

    Keys: ``format``, ``version``, ``controller`` (name), ``kind``, ``spring``, ``loop`` (the
    loop it ran in, before the sample's delay), ``design`` (the controller's design file, the
    one layout of :mod:`kneesea.synthesis.io`: version 1 for an error-form design, version 2
    for a four-input controller), ``sample`` and ``outcome``.
    """
    from kneesea.synthesis.io import controller_to_dict, design_to_dict, loop_to_dict

    return {
        "format": SCENARIO_FORMAT,
        "version": SCENARIO_VERSION,
        "controller": rep.controller,
        "kind": rep.kind.value,
        "spring": rep.spring,
        "loop": loop_to_dict(tc.loop),
        "design": design_to_dict(tc.design) if tc.design is not None else controller_to_dict(tc),
        "sample": _plain(rep.sample),
        "outcome": _plain(rep.outcome),
    }


@dataclass(frozen=True)
class SavedScenario:
    """A worst-case file read back (:func:`read_scenario`)."""

    controller: TorqueController
    spring: int
    sample: UncertainSample
    outcome: SampleOutcome


def read_scenario(path: Path) -> SavedScenario:
    """Read a worst-case file written by ``run_robustness(out_dir=…)``.

    The controller is read by the design-file reader
    (:func:`kneesea.synthesis.io.design_file_from_dict`: every check of a design file holds,
    a four-input controller's sampled loop is recomputed); an error-form design is made a
    :class:`TorqueController` at the file's loop (:func:`~kneesea.synthesis.controllers.
    from_design`), exactly as the Monte Carlo ran it.

    Raises
    ------
    ScenarioFileError, DesignFileError
        One line naming the file, the key and what is wrong.
    """
    from kneesea.model.files import read_text
    from kneesea.synthesis.controllers import from_design
    from kneesea.synthesis.io import design_file_from_dict

    src = str(path)
    text = read_text(path, what="robustness worst-case scenario (JSON)")
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError):
        raise ScenarioFileError(src, "", "not valid JSON") from None
    if not isinstance(data, dict) or data.get("format") != SCENARIO_FORMAT:
        raise ScenarioFileError(src, "format", f"must be {SCENARIO_FORMAT!r}", _get(data, "format"))
    if data.get("version") != SCENARIO_VERSION:
        raise ScenarioFileError(src, "version", f"must be {SCENARIO_VERSION}", data.get("version"))
    try:
        kind = ControllerKind(data["kind"])
        loop = ControlLoopParams(**data["loop"])
        design = design_file_from_dict(data["design"], f"{src} (design)")
        if isinstance(design, TorqueController):
            tc = design
            if tc.kind is not kind or tc.loop != loop:
                raise ScenarioFileError(src, "design", "its kind and loop must be the file's")
        else:
            if design.kind.value != kind.value:
                raise ScenarioFileError(
                    src, "kind", f"must be its design's {design.kind.value!r}", kind.value
                )
            tc = from_design(design, kind, loop)
        spring = data["spring"]
        if spring not in (1, 2, 3) or isinstance(spring, bool):
            raise ScenarioFileError(src, "spring", "must be 1, 2 or 3", spring)
        sample = UncertainSample(**data["sample"])
        # a NaN is written as null (kneesea.model.files.dumps_json)
        nulls: dict[str, Any] = {
            k: math.nan if v is None else v for k, v in data["outcome"].items()
        }
        outcome = SampleOutcome(**nulls)
    except ParameterError as exc:  # of the loop: name the file
        raise ScenarioFileError(src, f"loop ({exc.where})", exc.allowed, exc.value) from None
    except InputError:
        raise
    except KeyError as exc:
        raise ScenarioFileError(src, str(exc.args[0]), "is missing") from None
    except (TypeError, ValueError, AttributeError) as exc:
        raise ScenarioFileError(src, "", f"inconsistent content ({one_line(str(exc))})") from None
    return SavedScenario(tc, int(spring), sample, outcome)


def _get(data: Any, key: str) -> Any:
    return data.get(key) if isinstance(data, dict) else data


def _save(rep: ReplayableScenario, tc: TorqueController, out_dir: Path) -> Path:
    from kneesea.model.files import dumps_json, output_dir, write_text_atomic

    d = output_dir(out_dir)
    path = d / f"worst-{rep.kind.value}-{rep.sample.index}.json"
    write_text_atomic(path, dumps_json(scenario_to_dict(rep, tc), indent=1) + "\n")
    return path


def replay(path: Path, config: ExperimentConfig | None = None) -> tuple[SampleOutcome, Scenario]:
    """Rebuild a saved worst case (:func:`read_scenario`) and simulate it again: its outcome
    and its scenario."""
    cfg = config if config is not None else ExperimentConfig()
    saved = read_scenario(path)
    spec = _spec(saved.controller, cfg, saved.spring)
    return (
        run_sample(cfg, saved.spring, spec, saved.sample, linear=False),
        sample_scenario(cfg, saved.spring, spec, saved.sample),
    )
