"""Torque controllers beside the H∞ designs, each in the form of contract 1, each with its rule.

Every controller here is a :class:`~kneesea.control.lti.DiscreteStateSpace` with the inputs
[τ_d, τ_f, θ_l, θ_ww] (torque reference and filtered measured torque in N m, load and
worm-wheel angles in rad) and one output, the motor-velocity command ω_m^d (rad/s at the
motor), at the loop's rate. Each is tuned by a rule stated once, here, and is accepted only if
its sampled loop (delay, drive unit reading, ZOH actuator, torque filter;
:mod:`kneesea.synthesis.general_loop`) is stable with the
:class:`~kneesea.synthesis.analysis.MarginTargets` — otherwise
:class:`~kneesea.synthesis.analysis.UnstableDesignError` / :class:`SynthesisError`.

The nominal actuator all rules use: the drive's velocity loop makes the worm wheel follow
ω_m^d/N (its pole near 17 kHz and its slow pole/zero pair near 0.1 rad/s cancel), so the
deflection and the torque are integrals of the commanded velocity:
τ ≈ (g k_s/N) ∫ ω_m^d dt − k_s θ_l, with g the drive's velocity-unit gain.

* **PI** — :func:`kneesea.synthesis.baselines.tune_pi` (ω_i = ω_c/5, largest k_p meeting the
  margins), made 4-input by :func:`~kneesea.synthesis.general_loop.error_form`.
* **DOB** (Kong, Tomizuka et al., disturbance-observer torque control of a rotary SEA) —
  the nominal plant P_n(z) = c T z^{−(d+1)}/(1 − z^{−1}), c = g k_s/N; the observer
  d̂ = Q(z)[(1 − z^{−1})/(c T) · τ_r − z^{−(d+1)} u] on the raw deflection torque
  τ_r = k_s(θ_ww − θ_l) (no filter lag), Q(z) = ((1 − a)/(1 − a z^{−1}))² with
  a = e^{−2π f_Q T}; the command u = k_p(τ_d − τ_f) − d̂. Rule: for f_Q = rate/5, rate/10, …,
  rate/80 the largest k_p meeting the margins (bisection); of these pairs the one with the
  largest sampled-loop bandwidth.
  The observer turns a gain error of the actuator (spring, drive unit, velocity loop) and the
  load's motion into an input disturbance it removes below f_Q.
* **cascade** (velocity-sourced SEA, Pratt/Wyeth and Vallery) — the drive's velocity loop is
  the inner loop; the middle loop is a proportional deflection loop on the unfiltered
  encoders, the outer an integral on the filtered torque, and the load's velocity is fed
  forward: ω_m^d = (N/g)[θ̂'_l + K_δ(δ_d − δ)], δ = θ_ww − θ_l,
  δ_d = (τ_d + k_i Σ T(τ_d − τ_f))/k_s, θ̂'_l the filtered difference of θ_l
  (:func:`~kneesea.control.filters.velocity_filter`, f_v = rate/10). Rule: k_i = K_δ/5 (the
  integral corner a factor 5 below the deflection loop's crossover, as for the PI), K_δ the
  largest meeting the margins (bisection).

Examples
--------
>>> c = tune_cascade(spring=3)
>>> c.kind.value, c.controller.n_inputs, c.analysis.stable, round(c.analysis.phase_margin_deg)
('cascade', 4, True, 45)
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

import control
from kneesea.control.filters import velocity_filter
from kneesea.control.lti import DiscreteStateSpace
from kneesea.model.params import ControlLoopParams, SEALinearParams, paper_control_loop
from kneesea.synthesis.analysis import LoopAnalysis, MarginTargets, UnstableDesignError
from kneesea.synthesis.design import ControllerDesign, plant_parameters
from kneesea.synthesis.general_loop import analyse_general, error_form, is_stable
from kneesea.synthesis.hinf import SynthesisError
from kneesea.units import VelocityUnitReading

__all__ = [
    "CASCADE_INTEGRAL_RATIO",
    "DOB_Q_RATIO",
    "DOB_Q_STEPS",
    "VELOCITY_FILTER_RATIO",
    "ControllerKind",
    "TorqueController",
    "cascade_controller",
    "dob_controller",
    "from_design",
    "require_stable",
    "tune_cascade",
    "tune_dob",
]

DOB_Q_RATIO: float = 5.0
"""rate/f_Q of the DOB rule's highest Q-filter cut-off."""
DOB_Q_STEPS: int = 5
"""Q cut-offs the DOB rule tries: rate/5, rate/10, …, rate/80."""
CASCADE_INTEGRAL_RATIO: float = 5.0
"""K_δ/k_i of the cascade rule."""
VELOCITY_FILTER_RATIO: float = 10.0
"""rate/f_v of the cascade's load-velocity estimate."""


class ControllerKind(enum.Enum):
    """The controllers compared (the value is the CLI name)."""

    PAPER = "paper"
    """The paper's continuous H∞, discretised (Tustin)."""
    SAMPLED = "sampled"
    """The sampled-safe H∞."""
    PI = "pi"
    """PI, ω_i = ω_c/5, largest k_p meeting the margins."""
    DOB = "dob"
    """Disturbance-observer torque control."""
    CASCADE = "cascade"
    """Velocity-sourced cascade with load-velocity feed-forward."""


@dataclass(frozen=True, eq=False, kw_only=True)
class TorqueController:
    """A torque controller of contract 1 with its rule, plant and sampled-loop analysis.

    Attributes
    ----------
    name
        E.g. ``"DOB, spring 3, 200 Hz"``.
    kind
        Which controller.
    controller
        Inputs [τ_d, τ_f, θ_l, θ_ww], output ω_m^d (rad/s), at the loop's rate.
    plant_params, loop
        What it was tuned for (the loop includes the drive's velocity-unit reading).
    rule
        The tuning rule, in words.
    gains
        The rule's numbers (names with units).
    analysis
        Its sampled loop, output locked, with ``loop.velocity_unit``.
    design
        The error-form design it came from (H∞, PI), if any.
    spring
        The paper spring (1, 2, 3) of ``plant_params``, ``None`` for a custom plant.
    """

    name: str
    kind: ControllerKind
    controller: DiscreteStateSpace = field(repr=False)
    plant_params: SEALinearParams
    loop: ControlLoopParams
    rule: str
    gains: Mapping[str, float]
    analysis: LoopAnalysis = field(repr=False)
    design: ControllerDesign | None = field(default=None, repr=False)
    spring: int | None = None

    @property
    def rate_hz(self) -> float:
        """Loop rate (Hz)."""
        return self.loop.rate_hz


def _dss(sys: control.StateSpace) -> DiscreteStateSpace:
    return DiscreteStateSpace(
        np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C), np.asarray(sys.D), float(sys.dt)
    )


def _tf(num: list[float], den: list[float], dt: float) -> control.TransferFunction:
    return control.tf(num, den, dt)


def _lowpass2(cutoff_hz: float, dt: float) -> control.TransferFunction:
    a = math.exp(-2.0 * math.pi * cutoff_hz * dt)
    q1 = _tf([1.0 - a, 0.0], [1.0, -a], dt)  # (1 − a)/(1 − a z⁻¹)
    return q1 * q1


def _z_delay(samples: int, dt: float) -> control.TransferFunction:
    return _tf([1.0], [1.0] + [0.0] * samples, dt)


def dob_controller(
    params: SEALinearParams,
    loop: ControlLoopParams,
    *,
    kp_rad_s_per_nm: float,
    q_cutoff_hz: float,
) -> DiscreteStateSpace:
    """The DOB torque controller (module docstring) for gain k_p and Q cut-off f_Q."""
    dt = loop.sample_time_s
    ks, n = params.spring_stiffness_nm_per_rad, params.gear_ratio
    c = loop.velocity_unit.loop_gain * ks / n
    lag = loop.delay_samples + 1
    q = _lowpass2(q_cutoff_hz, dt)
    p_inv = _tf([1.0, -1.0], [c * dt, 0.0], dt)  # (1 − z⁻¹)/(c T)
    inner = control.feedback(_tf([1.0], [1.0], dt), q * _z_delay(lag, dt), sign=1)
    qp = control.minreal(q * p_inv, verbose=False)
    kp = float(kp_rad_s_per_nm)
    row = [_tf([kp], [1.0], dt), _tf([-kp], [1.0], dt), qp * ks, qp * (-ks)]
    pre = control.tf(
        [[list(np.atleast_1d(r.num[0][0])) for r in row]],
        [[list(np.atleast_1d(r.den[0][0])) for r in row]],
        dt,
    )
    k = control.ss(inner) * control.ss(pre)
    return _dss(control.minreal(k, verbose=False))


def cascade_controller(
    params: SEALinearParams,
    loop: ControlLoopParams,
    *,
    deflection_gain_rad_s_per_rad: float,
    integral_gain_rad_s: float,
    velocity_cutoff_hz: float,
) -> DiscreteStateSpace:
    """The velocity-sourced cascade (module docstring) for K_δ, k_i and f_v."""
    dt = loop.sample_time_s
    ks, n = params.spring_stiffness_nm_per_rad, params.gear_ratio
    scale = n / loop.velocity_unit.loop_gain
    kd, ki = float(deflection_gain_rad_s_per_rad), float(integral_gain_rad_s)
    vf = velocity_filter(velocity_cutoff_hz, loop.rate_hz)
    # states: [integral of (τ_d − τ_f) (N m s), velocity-filter states]
    nv = vf.n_states
    a = np.zeros((1 + nv, 1 + nv))
    a[0, 0] = 1.0
    a[1:, 1:] = vf.a
    b = np.zeros((1 + nv, 4))
    b[0, 0], b[0, 1] = dt, -dt
    b[1:, 2] = vf.b[:, 0]
    # u = scale [v̂ + K_δ((τ_d + k_i x_I)/k_s − θ_ww + θ_l)],  v̂ = C_v x_v + D_v θ_l
    c = np.zeros((1, 1 + nv))
    c[0, 0] = scale * kd * ki / ks
    c[0, 1:] = scale * vf.c[0]
    d = np.zeros((1, 4))
    d[0, 0] = scale * kd / ks
    d[0, 2] = scale * (vf.d[0, 0] + kd)
    d[0, 3] = -scale * kd
    return DiscreteStateSpace(a, b, c, d, dt)


def require_stable(
    tc: TorqueController, variant: VelocityUnitReading | None = None
) -> LoopAnalysis:
    """The sampled-loop analysis of ``tc`` with ``variant``, or :class:`UnstableDesignError`."""
    res = (
        tc.analysis
        if variant is None or variant is tc.loop.velocity_unit
        else analyse_general(tc.controller, tc.plant_params, tc.loop, variant, name=tc.name)
    )
    if not res.stable:
        raise UnstableDesignError(
            tc.name, res.variant, tc.loop.rate_hz, float(res.max_pole_magnitude or math.inf)
        )
    return res


def _meets(
    tg: MarginTargets, k: DiscreteStateSpace, p: SEALinearParams, lp: ControlLoopParams
) -> bool:
    """The targets, with the cheap pole test first (half the candidates of a bisection fail it)."""
    return is_stable(k, p, lp) and tg.met_by(analyse_general(k, p, lp))


def _largest(meets: Callable[[float], bool], lo: float, hi: float, iterations: int) -> float | None:
    """Largest x in [lo, hi] (log bisection) with ``meets(x)``; None if not even ``lo``."""
    if not meets(lo):
        return None
    if meets(hi):
        return hi
    for _ in range(iterations):
        mid = math.sqrt(lo * hi)
        if meets(mid):
            lo = mid
        else:
            hi = mid
    return lo


def _label(what: str, spring: int | None, loop: ControlLoopParams) -> str:
    plant = f"spring {spring}" if spring is not None else "custom plant"
    return f"{what}, {plant}, {loop.rate_hz:g} Hz"


@dataclass(frozen=True)
class _Tuning:
    """What a tuning rule starts from: the plant, the loop, the targets (defaults filled in)."""

    kind: ControllerKind
    spring: int | None
    plant: SEALinearParams
    loop: ControlLoopParams
    targets: MarginTargets
    name: str

    @classmethod
    def of(
        cls,
        kind: ControllerKind,
        what: str,
        spring: int | None,
        loop: ControlLoopParams | None,
        params: SEALinearParams | None,
        targets: MarginTargets | None,
    ) -> _Tuning:
        """The plant of ``spring`` (or ``params``), the paper's loop and the default targets
        where not given."""
        lp = loop if loop is not None else paper_control_loop()
        return cls(
            kind,
            spring,
            plant_parameters(spring, params),
            lp,
            targets if targets is not None else MarginTargets(),
            _label(what, spring, lp),
        )

    def meets(self, k: DiscreteStateSpace) -> bool:
        """``k`` meets the targets in the sampled loop."""
        return _meets(self.targets, k, self.plant, self.loop)

    def controller(
        self, k: DiscreteStateSpace, rule: str, gains: Mapping[str, float]
    ) -> TorqueController:
        """``k`` as the :class:`TorqueController` of this tuning, with its sampled analysis."""
        return TorqueController(
            name=self.name,
            kind=self.kind,
            controller=k,
            plant_params=self.plant,
            loop=self.loop,
            rule=rule,
            gains=gains,
            analysis=analyse_general(k, self.plant, self.loop, name=self.name),
            spring=self.spring,
        )


def tune_dob(
    spring: int | None = 3,
    *,
    loop: ControlLoopParams | None = None,
    params: SEALinearParams | None = None,
    targets: MarginTargets | None = None,
    iterations: int = 12,
) -> TorqueController:
    """The DOB by its rule (module docstring).

    Raises
    ------
    SynthesisError
        If no Q cut-off of the rule admits a k_p meeting the targets.
    """
    tu = _Tuning.of(ControllerKind.DOB, "DOB", spring, loop, params, targets)
    p, lp = tu.plant, tu.loop
    kp_nominal = p.gear_ratio / (lp.velocity_unit.loop_gain * p.spring_stiffness_nm_per_rad)
    rule = (
        f"f_Q = rate/{DOB_Q_RATIO:g}/2^j, j < {DOB_Q_STEPS}; per f_Q the largest k_p "
        "meeting the sampled margins; the pair with the largest sampled bandwidth"
    )
    best: TorqueController | None = None
    for k_q in range(DOB_Q_STEPS):
        fq = lp.rate_hz / DOB_Q_RATIO / 2.0**k_q

        def meets(kp: float, fq: float = fq) -> bool:
            return tu.meets(dob_controller(p, lp, kp_rad_s_per_nm=kp, q_cutoff_hz=fq))

        kp = _largest(meets, kp_nominal * 1e-2, kp_nominal * 1e3, iterations)
        if kp is None:
            continue
        cand = tu.controller(
            dob_controller(p, lp, kp_rad_s_per_nm=kp, q_cutoff_hz=fq),
            rule,
            {"kp_rad_s_per_nm": kp, "q_cutoff_hz": fq},
        )
        if best is None or (cand.analysis.bandwidth_hz or 0.0) > (
            best.analysis.bandwidth_hz or 0.0
        ):
            best = cand
    if best is None:
        raise SynthesisError(
            f"DOB: no Q cut-off admits a k_p meeting {tu.targets} at {lp.rate_hz:g} Hz"
        )
    return best


def tune_cascade(
    spring: int | None = 3,
    *,
    loop: ControlLoopParams | None = None,
    params: SEALinearParams | None = None,
    targets: MarginTargets | None = None,
    iterations: int = 12,
) -> TorqueController:
    """The velocity-sourced cascade by its rule (module docstring).

    Raises
    ------
    SynthesisError
        If even K_δ = 0.1 rad/s misses the targets.
    """
    tu = _Tuning.of(ControllerKind.CASCADE, "cascade", spring, loop, params, targets)
    p, lp = tu.plant, tu.loop
    fv = lp.rate_hz / VELOCITY_FILTER_RATIO

    def make(kd: float) -> DiscreteStateSpace:
        return cascade_controller(
            p,
            lp,
            deflection_gain_rad_s_per_rad=kd,
            integral_gain_rad_s=kd / CASCADE_INTEGRAL_RATIO,
            velocity_cutoff_hz=fv,
        )

    kd = _largest(lambda kd: tu.meets(make(kd)), 0.1, 2.0 * math.pi * lp.rate_hz, iterations)
    if kd is None:
        raise SynthesisError(
            f"cascade: even K_delta = 0.1 rad/s misses {tu.targets} at {lp.rate_hz:g} Hz"
        )
    return tu.controller(
        make(kd),
        f"k_i = K_delta/{CASCADE_INTEGRAL_RATIO:g}; load-velocity filter f_v = "
        f"rate/{VELOCITY_FILTER_RATIO:g}; largest K_delta meeting the sampled margins",
        {
            "deflection_gain_rad_s_per_rad": kd,
            "integral_gain_rad_s": kd / CASCADE_INTEGRAL_RATIO,
            "velocity_cutoff_hz": fv,
        },
    )


def from_design(
    design: ControllerDesign, kind: ControllerKind, loop: ControlLoopParams | None = None
) -> TorqueController:
    """An error-form design (H∞, PI) as a :class:`TorqueController` at ``loop``'s rate."""
    lp = design.default_loop() if loop is None else loop
    k = _dss(design.discrete_controller(lp.sample_time_s))
    k4 = error_form(k)
    gains: dict[str, float] = {"order": float(design.order)}
    if design.pi is not None:
        gains = {
            "kp_rad_s_per_nm": design.pi.proportional_rad_s_per_nm,
            "ki_rad_s2_per_nm": design.pi.integral_rad_s2_per_nm,
        }
    rule = design.pi.rule if design.pi is not None else f"{design.kind.value} H-infinity"
    return TorqueController(
        name=design.name if design.is_discrete else f"{design.name}, {lp.rate_hz:g} Hz",
        kind=kind,
        controller=k4,
        plant_params=design.plant_params,
        loop=lp,
        rule=rule,
        gains=gains,
        analysis=analyse_general(k4, design.plant_params, lp, name=design.name),
        design=design,
        spring=design.spring,
    )
