"""The torque controllers side by side (issue 14): what each gives at the torque a lab needs.

For each spring and loop rate, five controllers (:mod:`kneesea.synthesis.controllers`):

* **paper** — the published continuous H∞, discretised (Tustin), run as built (the drive reads
  its rad/s as rpm: the loop that reproduces the paper's measurements, docs/ambiguities.md);
* **sampled** — the sampled-data H∞, **pi**, **dob** and **cascade**, each tuned for and run
  with the drive reading rad/s correctly (as designed).

Per controller:

* **bandwidth against amplitude** — on the nonlinear simulator (backlash, friction, gear
  efficiency, current/I²t and voltage limits, quantised encoders), output locked: a stepped
  sine per frequency at each amplitude of :data:`AMPLITUDES_NM`, |τ_l/τ_d| by a least-squares
  sine fit of the spring torque (what a torque sensor reads) over whole periods after a
  settling time; the bandwidth is where the fundamental falls below 1/√2 of the reference
  (bisected between grid points); beside it the physical envelope
  (:mod:`kneesea.experiments.envelope`), an upper bound on exactly this number;
* **linear** — the sampled loop's margins, peak sensitivity, small-signal bandwidth
  (:func:`~kneesea.synthesis.general_loop.analyse_general`);
* **intrinsic damping and Z-width** — the port impedance Z(jω) (N m s/rad) of the loop with
  the impedance law τ_d = −k_v θ_l (:func:`~kneesea.synthesis.general_loop.port_impedance`):
  Re Z at 1 Hz with k_v = 0 (the damping the wearer feels in zero-torque mode), and the
  largest k_v with Re Z ≥ 0 at every frequency (strict Z-width) and with Re Z ≥ −b_h (the
  port together with the compliant wearer's own knee damping b_h), checked in simulation:
  the shank with joint damping b_h swinging freely (a passive environment: inertia, gravity,
  damping) from an initial angle, with rendered stiffnesses from half to twice that Z-width —
  the largest whose motion decays is the simulated Z-width;
* **walking** (200 Hz, spring 3) — the paper's zero-torque walk (the damping the wearer
  feels) and torque-tracking tests (rms error, wearer resisting and compliant) of
  :mod:`kneesea.experiments.walking`.

Examples
--------
>>> from kneesea.experiments.controller_comparison import AMPLITUDES_NM, sine_frequencies_hz
>>> AMPLITUDES_NM
(1.0, 2.0, 5.0, 10.0, 15.0)
>>> f = sine_frequencies_hz(200.0)
>>> round(f[0], 2), round(f[-1], 1), len(f)
(0.5, 40.0, 20)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from kneesea.control.filters import butterworth_lowpass
from kneesea.control.impedance import ImpedanceLaw
from kneesea.control.torque_estimation import BacklashCompensatedSpring
from kneesea.control.torque_loop import TorqueLoop
from kneesea.experiments.config import CommandClamp, ExperimentConfig
from kneesea.experiments.envelope import LargeSignalEnvelope, large_signal_envelope
from kneesea.experiments.loops import LoopDesign
from kneesea.experiments.registry import LoopVariant
from kneesea.model.params import ControlLoopParams, SEAParams
from kneesea.sim.baseline import bandwidth_from_response
from kneesea.sim.errors import SimulationDivergedError
from kneesea.sim.frf import sine_fit_response
from kneesea.sim.loads import FixedOutput, FreeLeg
from kneesea.sim.programs import ImpedanceControl, TorqueControl
from kneesea.sim.scenario import Scenario, simulate
from kneesea.sim.signals import SampledSignal
from kneesea.synthesis.controllers import (
    ControllerKind,
    TorqueController,
    from_design,
    tune_cascade,
    tune_dob,
)
from kneesea.synthesis.general_loop import port_impedance, z_width

__all__ = [
    "AMPLITUDES_NM",
    "AmplitudeBandwidth",
    "ComparedController",
    "Comparison",
    "ComparisonSettings",
    "Improvement",
    "ZWidth",
    "ZWidthCheck",
    "compare_controllers",
    "controller_set",
    "run_entry",
    "sine_bandwidth",
    "sine_frequencies_hz",
    "torque_loop_for",
]

AMPLITUDES_NM: tuple[float, ...] = (1.0, 2.0, 5.0, 10.0, 15.0)
"""Reference amplitudes of the bandwidth test (N m), up to the 15 N m design torque."""
CHECK_FACTORS: tuple[float, ...] = tuple(10.0 ** (k / 10.0) for k in range(-3, 4))
"""Multiples of the predicted Z-width the free swing tries: 0.5 to 2 in tenth-decades."""
REFINE_STEPS = 4
"""Bisections of the stepped sine between the last frequency above −3 dB and the first below."""
VERDICT_AMPLITUDE_NM = 5.0
"""The amplitude at which a controller must beat the published design's bandwidth (N m)."""
CHECK_TORQUE_NM = 3.0
"""Largest rendered torque k_v θ_0 of the free-swing check (N m)."""
INTRINSIC_DAMPING_HZ = 1.0
"""Where the intrinsic damping Re Z(jω) is read (Hz): the band of walking."""


def sine_frequencies_hz(rate_hz: float, points: int = 20) -> tuple[float, ...]:
    """The stepped-sine grid: log-spaced from 0.5 Hz to min(40 Hz, rate/5)."""
    top = min(40.0, rate_hz / 5.0)
    return tuple(float(f) for f in np.logspace(math.log10(0.5), math.log10(top), points))


@dataclass(frozen=True, kw_only=True)
class ComparisonSettings:
    """How much the comparison computes (the defaults are the report's; tests use less).

    Attributes
    ----------
    springs, rates_hz
        Paper springs and loop rates (Hz).
    amplitudes_nm
        Bandwidth-test amplitudes (N m).
    sine_points
        Frequencies of the stepped sine.
    settle_s, fit_periods
        Settling time (s, at least two periods) and whole periods fitted.
    kinds
        Which controllers.
    walking
        Run the walking tests (200 Hz, spring 3).
    z_check_s
        Duration of the free-swing check of the Z-width (s); 0 skips it.
    """

    springs: tuple[int, ...] = (1, 2, 3)
    rates_hz: tuple[float, ...] = (200.0, 1000.0)
    amplitudes_nm: tuple[float, ...] = AMPLITUDES_NM
    sine_points: int = 20
    settle_s: float = 1.0
    fit_periods: int = 3
    kinds: tuple[ControllerKind, ...] = tuple(ControllerKind)
    walking: bool = True
    z_check_s: float = 3.0


@dataclass(frozen=True)
class AmplitudeBandwidth:
    """The nonlinear loop's torque bandwidth at one amplitude, beside the physical envelope.

    Attributes
    ----------
    amplitude_nm
        Reference amplitude (N m).
    bandwidth_hz
        −3 dB frequency of |τ_l/τ_d| (Hz); ``None`` with ``reason``.
    reason
        Why there is no number ("" when there is).
    envelope
        The current-, voltage- and speed-limited bandwidths at this amplitude.
    peak_current_fraction
        Largest |i|/I_peak over the sweep (-).
    gains
        |τ_s/τ_d| at the frequencies of the grid up to the first below −3 dB.
    """

    amplitude_nm: float
    bandwidth_hz: float | None
    reason: str
    envelope: LargeSignalEnvelope
    peak_current_fraction: float
    gains: tuple[float, ...]


@dataclass(frozen=True)
class ZWidthCheck:
    """The free-swing check of rendered stiffnesses (a passive environment).

    Attributes
    ----------
    stiffnesses_nm_per_rad
        The k_v tried: the predicted Z-width times :data:`CHECK_FACTORS` (N m/rad).
    decay_ratios
        Per k_v: peak |θ_l − θ_end| over the last quarter of the run over that of the first
        quarter (< 1: the motion decays); NaN if the simulation diverged.
    simulated_nm_per_rad
        The largest k_v tried below the first whose motion does not decay (0 if none decays).
    """

    stiffnesses_nm_per_rad: tuple[float, ...]
    decay_ratios: tuple[float, ...]
    simulated_nm_per_rad: float


@dataclass(frozen=True)
class ZWidth:
    """The largest stiffnesses rendered passively (N m/rad).

    Attributes
    ----------
    strict_nm_per_rad
        Re Z ≥ 0 at every frequency (0: the loop is active somewhere even at k_v = 0).
    with_wearer_nm_per_rad
        Re Z ≥ −b_h, b_h the compliant wearer's knee damping.
    wearer_damping_nm_s_per_rad
        That b_h.
    min_real_part_nm_s_per_rad, min_real_part_hz
        The most negative Re Z at k_v = 0 and where.
    check
        The free-swing check around ``with_wearer_nm_per_rad`` (``None`` if not run).
    """

    strict_nm_per_rad: float
    with_wearer_nm_per_rad: float
    wearer_damping_nm_s_per_rad: float
    min_real_part_nm_s_per_rad: float
    min_real_part_hz: float
    check: ZWidthCheck | None


@dataclass(frozen=True)
class ComparedController:
    """Everything the comparison says about one controller on one spring at one rate."""

    name: str
    kind: ControllerKind
    spring: int
    rate_hz: float
    variant: LoopVariant
    rule: str
    gains: Mapping[str, float]
    stable: bool
    small_signal_bandwidth_hz: float | None
    gain_margin_db: float | None
    phase_margin_deg: float | None
    peak_sensitivity_db: float
    peak_tracking_db: float
    bandwidth: tuple[AmplitudeBandwidth, ...]
    intrinsic_damping_nm_s_per_rad: float
    z_width: ZWidth
    walking: Mapping[str, float | None] = field(default_factory=dict)

    def bandwidth_at(self, amplitude_nm: float) -> float | None:
        """The nonlinear bandwidth at ``amplitude_nm`` (Hz), if measured."""
        for b in self.bandwidth:
            if math.isclose(b.amplitude_nm, amplitude_nm):
                return b.bandwidth_hz
        return None


@dataclass(frozen=True)
class Improvement:
    """A controller that beats the published design on one spring and rate.

    Attributes
    ----------
    name, kind, spring, rate_hz
        Which controller, where.
    bandwidth_hz, published_bandwidth_hz
        Their nonlinear bandwidths at :data:`VERDICT_AMPLITUDE_NM` (Hz).
    z_width_nm_per_rad, published_z_width_nm_per_rad
        Their simulated Z-widths (N m/rad).
    on
        What it beats the published design on ("bandwidth", "Z-width" or both).
    """

    name: str
    kind: ControllerKind
    spring: int
    rate_hz: float
    bandwidth_hz: float
    published_bandwidth_hz: float
    z_width_nm_per_rad: float
    published_z_width_nm_per_rad: float
    on: tuple[str, ...]


@dataclass(frozen=True)
class Comparison:
    """The comparison: one entry per controller, spring and rate."""

    entries: tuple[ComparedController, ...]
    settings: ComparisonSettings
    notes: tuple[str, ...] = ()

    def improvements(self) -> tuple[Improvement, ...]:
        """Controllers beating the published design (same spring, rate, drive and current
        limit) at 5 N m on bandwidth or on the simulated Z-width, without losing either
        (robustness is :mod:`kneesea.experiments.robustness`'s to say)."""
        out: list[Improvement] = []
        for e in self.entries:
            pub = next(
                (
                    p
                    for p in self.entries
                    if p.kind is ControllerKind.PAPER
                    and p.spring == e.spring
                    and p.rate_hz == e.rate_hz
                ),
                None,
            )
            if pub is None or e is pub or not e.stable:
                continue
            bw, bw_p = e.bandwidth_at(VERDICT_AMPLITUDE_NM), pub.bandwidth_at(VERDICT_AMPLITUDE_NM)
            zw, zw_p = _sim_z(e), _sim_z(pub)
            if bw is None or zw is None:
                continue
            bw_p0 = 0.0 if bw_p is None else bw_p
            zw_p0 = 0.0 if zw_p is None else zw_p
            on = tuple(
                what
                for what, better in (("bandwidth", bw > bw_p0), ("Z-width", zw > zw_p0))
                if better
            )
            if on and bw >= bw_p0 and zw >= zw_p0:
                out.append(
                    Improvement(e.name, e.kind, e.spring, e.rate_hz, bw, bw_p0, zw, zw_p0, on)
                )
        return tuple(out)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dictionary (NaN/inf are turned into null by ``dumps_json``)."""

        def conv(x: Any) -> Any:
            if dataclasses.is_dataclass(x) and not isinstance(x, type):
                return {f.name: conv(getattr(x, f.name)) for f in dataclasses.fields(x)}
            if isinstance(x, Mapping):
                return {str(k): conv(v) for k, v in x.items()}
            if isinstance(x, tuple | list):
                return [conv(v) for v in x]
            if hasattr(x, "value") and not isinstance(x, float | int | str):
                return x.value
            return x

        out = conv(self)
        out["improvements"] = conv(self.improvements())
        for e, src in zip(out["entries"], self.entries, strict=True):
            e["bandwidth_at_amplitude_hz"] = {
                f"{b.amplitude_nm:g}": b.bandwidth_hz for b in src.bandwidth
            }
            e["envelope_at_amplitude_hz"] = {
                f"{b.amplitude_nm:g}": b.envelope.bandwidth_hz for b in src.bandwidth
            }
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Comparison:
        """The comparison back from :meth:`to_dict`'s dictionary (a JSON file written by
        ``kneesea compare --json``/``--out``); null in a float field reads as NaN.

        Raises
        ------
        KeyError, TypeError, ValueError
            If ``d`` is not such a dictionary.
        """
        return Comparison(
            entries=tuple(_entry_from_dict(e) for e in d["entries"]),
            settings=ComparisonSettings(
                springs=tuple(int(x) for x in d["settings"]["springs"]),
                rates_hz=tuple(float(x) for x in d["settings"]["rates_hz"]),
                amplitudes_nm=tuple(float(x) for x in d["settings"]["amplitudes_nm"]),
                sine_points=int(d["settings"]["sine_points"]),
                settle_s=float(d["settings"]["settle_s"]),
                fit_periods=int(d["settings"]["fit_periods"]),
                kinds=tuple(ControllerKind(k) for k in d["settings"]["kinds"]),
                walking=bool(d["settings"]["walking"]),
                z_check_s=float(d["settings"]["z_check_s"]),
            ),
            notes=tuple(str(n) for n in d.get("notes", ())),
        )


def _nan(x: Any) -> float:
    """A float field of a JSON file: null (how NaN and inf are written) reads as NaN."""
    return math.nan if x is None else float(x)


def _opt(x: Any) -> float | None:
    return None if x is None else float(x)


def _entry_from_dict(e: Mapping[str, Any]) -> ComparedController:
    zw, chk = e["z_width"], e["z_width"]["check"]
    return ComparedController(
        name=str(e["name"]),
        kind=ControllerKind(e["kind"]),
        spring=int(e["spring"]),
        rate_hz=float(e["rate_hz"]),
        variant=LoopVariant(e["variant"]),
        rule=str(e["rule"]),
        gains={str(k): _nan(v) for k, v in e["gains"].items()},
        stable=bool(e["stable"]),
        small_signal_bandwidth_hz=_opt(e["small_signal_bandwidth_hz"]),
        gain_margin_db=_opt(e["gain_margin_db"]),
        phase_margin_deg=_opt(e["phase_margin_deg"]),
        peak_sensitivity_db=_nan(e["peak_sensitivity_db"]),
        peak_tracking_db=_nan(e["peak_tracking_db"]),
        bandwidth=tuple(
            AmplitudeBandwidth(
                amplitude_nm=float(b["amplitude_nm"]),
                bandwidth_hz=_opt(b["bandwidth_hz"]),
                reason=str(b["reason"]),
                envelope=LargeSignalEnvelope(**{k: _nan(v) for k, v in b["envelope"].items()}),
                peak_current_fraction=_nan(b["peak_current_fraction"]),
                gains=tuple(_nan(g) for g in b["gains"]),
            )
            for b in e["bandwidth"]
        ),
        intrinsic_damping_nm_s_per_rad=_nan(e["intrinsic_damping_nm_s_per_rad"]),
        z_width=ZWidth(
            strict_nm_per_rad=_nan(zw["strict_nm_per_rad"]),
            with_wearer_nm_per_rad=_nan(zw["with_wearer_nm_per_rad"]),
            wearer_damping_nm_s_per_rad=_nan(zw["wearer_damping_nm_s_per_rad"]),
            min_real_part_nm_s_per_rad=_nan(zw["min_real_part_nm_s_per_rad"]),
            min_real_part_hz=_nan(zw["min_real_part_hz"]),
            check=None
            if chk is None
            else ZWidthCheck(
                stiffnesses_nm_per_rad=tuple(_nan(x) for x in chk["stiffnesses_nm_per_rad"]),
                decay_ratios=tuple(_nan(x) for x in chk["decay_ratios"]),
                simulated_nm_per_rad=_nan(chk["simulated_nm_per_rad"]),
            ),
        ),
        walking={str(k): _opt(v) for k, v in e.get("walking", {}).items()},
    )


# --------------------------------------------------------------------------------------------
# The controllers
# --------------------------------------------------------------------------------------------


def _sim_z(e: ComparedController) -> float | None:
    return e.z_width.check.simulated_nm_per_rad if e.z_width.check is not None else None


def _loop(config: ExperimentConfig, rate_hz: float, variant: LoopVariant) -> ControlLoopParams:
    return dataclasses.replace(config.loop, rate_hz=rate_hz, velocity_unit=variant.velocity_unit)


def controller_set(
    config: ExperimentConfig,
    spring: int,
    rate_hz: float,
    kinds: Sequence[ControllerKind] = tuple(ControllerKind),
) -> list[tuple[TorqueController, LoopVariant]]:
    """The compared controllers for one spring and rate, each with the drive it runs on."""
    from kneesea.synthesis.baselines import tune_pi
    from kneesea.synthesis.design import synthesize, synthesize_sampled

    params = config.sea_with(spring).linear()
    built = _loop(config, rate_hz, LoopVariant.AS_BUILT)
    designed = _loop(config, rate_hz, LoopVariant.AS_DESIGNED)
    makers: dict[ControllerKind, Callable[[], tuple[TorqueController, LoopVariant]]] = {
        ControllerKind.PAPER: lambda: (
            from_design(synthesize(spring, params=params), ControllerKind.PAPER, built),
            LoopVariant.AS_BUILT,
        ),
        ControllerKind.SAMPLED: lambda: (
            from_design(
                synthesize_sampled(spring, params=params, loop=designed),
                ControllerKind.SAMPLED,
                designed,
            ),
            LoopVariant.AS_DESIGNED,
        ),
        ControllerKind.PI: lambda: (
            from_design(tune_pi(spring, params=params, loop=designed), ControllerKind.PI, designed),
            LoopVariant.AS_DESIGNED,
        ),
        ControllerKind.DOB: lambda: (
            tune_dob(spring, params=params, loop=designed),
            LoopVariant.AS_DESIGNED,
        ),
        ControllerKind.CASCADE: lambda: (
            tune_cascade(spring, params=params, loop=designed),
            LoopVariant.AS_DESIGNED,
        ),
    }
    return [makers[k]() for k in kinds]


def _estimator(sea: SEAParams) -> BacklashCompensatedSpring:
    return BacklashCompensatedSpring.from_stiffness(
        sea.spring.stiffness_extension_nm_per_rad,
        sea.spring.stiffness_compression_nm_per_rad,
        backlash_rad=sea.gear.backlash_rad,
    )


def torque_loop_for(
    tc: TorqueController, sea: SEAParams, config: ExperimentConfig | None = None
) -> TorqueLoop:
    """The :class:`TorqueLoop` running ``tc`` on ``sea``: the paper's backlash-compensated
    estimate, the loop's Butterworth, the command clamped at the motor's speed (divided by the
    drive's unit gain when ``config.command_clamp`` is the physical speed, as the experiments do).
    """
    loop = tc.loop
    clamp = sea.motor.max_speed_rad_s
    if config is None or config.command_clamp is CommandClamp.PHYSICAL_SPEED:
        clamp /= loop.velocity_unit.loop_gain
    return TorqueLoop(
        controller=tc.controller,
        estimator=_estimator(sea),
        gear_ratio=sea.gear.ratio,
        max_motor_velocity_rad_s=clamp,
        torque_filter=butterworth_lowpass(
            loop.torque_filter_cutoff_hz, loop.rate_hz, loop.torque_filter_order
        ),
    )


# --------------------------------------------------------------------------------------------
# The nonlinear bandwidth at an amplitude
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _SineGain:
    gain: float
    peak_current_a: float


def _sine_gain(
    config: ExperimentConfig,
    sea: SEAParams,
    torque_loop: TorqueLoop,
    loop: ControlLoopParams,
    amplitude_nm: float,
    f: float,
    settle_s: float,
    fit_periods: int,
) -> _SineGain:
    """|τ_s/τ_d| of one sine (fundamental of the spring torque, whole periods after settling).

    Raises
    ------
    SimulationDivergedError
        If the loop diverges.
    """
    rate = loop.rate_hz
    period = 1.0 / f
    duration = max(settle_s, 2.0 * period) + fit_periods * period
    n = math.ceil(duration * rate)
    t = np.arange(n) / rate
    ref = amplitude_nm * np.sin(2.0 * math.pi * f * t)
    sc = Scenario(
        sea=sea,
        loop=loop,
        load=FixedOutput(),
        program=TorqueControl(torque_loop=torque_loop, torque_reference=SampledSignal(ref, rate)),
        duration_s=n / rate,
        options=config.sim,
        name=f"sine {amplitude_nm:g} N m {f:.3g} Hz",
    )
    r = simulate(sc)
    keep = t >= t[-1] + 1.0 / rate - fit_periods * period - 1e-12
    tau = np.asarray(r.column("torque_spring_nm"))
    h = sine_fit_response(t[keep], ref[keep], tau[keep], [f])
    return _SineGain(float(abs(h[0])), float(np.max(np.abs(r.column("current_a")))))


def sine_bandwidth(
    config: ExperimentConfig,
    sea: SEAParams,
    torque_loop: TorqueLoop,
    loop: ControlLoopParams,
    amplitude_nm: float,
    frequencies_hz: Sequence[float],
    *,
    settle_s: float = 1.0,
    fit_periods: int = 3,
    refine: int = REFINE_STEPS,
) -> AmplitudeBandwidth:
    """The stepped-sine bandwidth of ``torque_loop`` at ``amplitude_nm`` (output locked).

    The first frequency of the grid where |τ_s/τ_d| < 1/√2, then ``refine`` bisections (in
    log frequency, one sine each) between it and the frequency before.
    """
    env = large_signal_envelope(sea, amplitude_nm)
    gains: list[float] = []
    i_peak = 0.0
    threshold = 1.0 / math.sqrt(2.0)

    def run(f: float) -> float:
        nonlocal i_peak
        g = _sine_gain(config, sea, torque_loop, loop, amplitude_nm, f, settle_s, fit_periods)
        i_peak = max(i_peak, g.peak_current_a)
        return g.gain

    try:
        below = None
        for i, f in enumerate(frequencies_hz):
            gains.append(run(f))
            if gains[-1] < threshold:
                below = i
                break
        if below is None:
            return AmplitudeBandwidth(
                amplitude_nm,
                None,
                f"within 3 dB up to {frequencies_hz[-1]:.3g} Hz, the top of the sweep",
                env,
                i_peak / sea.drive.peak_current_a,
                tuple(gains),
            )
        if below == 0:
            bw = float(frequencies_hz[0])
        else:
            lo, hi = float(frequencies_hz[below - 1]), float(frequencies_hz[below])
            g_lo, g_hi = gains[below - 1], gains[below]
            for _ in range(refine):
                mid = math.sqrt(lo * hi)
                g = run(mid)
                if g < threshold:
                    hi, g_hi = mid, g
                else:
                    lo, g_lo = mid, g
            bw = bandwidth_from_response(np.array([lo, hi]), np.array([g_lo, g_hi]), reference=1.0)
    except SimulationDivergedError as exc:
        return AmplitudeBandwidth(amplitude_nm, None, f"diverged ({exc})", env, 1.0, tuple(gains))
    return AmplitudeBandwidth(
        amplitude_nm, bw, "", env, i_peak / sea.drive.peak_current_a, tuple(gains)
    )


# --------------------------------------------------------------------------------------------
# Z-width and its simulated check
# --------------------------------------------------------------------------------------------


def _decay_ratio(
    config: ExperimentConfig,
    sea: SEAParams,
    torque_loop: TorqueLoop,
    loop: ControlLoopParams,
    stiffness: float,
    damping: float,
    duration_s: float,
) -> float:
    # the environment is the shank with the damping the Z-width allows for; the initial angle
    # asks at most CHECK_TORQUE_NM of the spring, far from the current limit
    leg = FreeLeg(
        leg=dataclasses.replace(config.people.leg, joint_damping_nm_s_per_rad=damping),
        initial_angle_rad=min(0.2, CHECK_TORQUE_NM / stiffness),
    )
    sc = Scenario(
        sea=sea,
        loop=loop,
        load=leg,
        program=ImpedanceControl(
            torque_loop=torque_loop,
            law=ImpedanceLaw(stiffness_nm_per_rad=stiffness, damping_nm_s_per_rad=0.0),
        ),
        duration_s=duration_s,
        options=config.sim,
        name=f"free swing k_v = {stiffness:.3g}",
    )
    try:
        r = simulate(sc)
    except SimulationDivergedError:
        return math.nan
    th = np.asarray(r.column("output_angle_rad"))
    q = max(1, th.size // 4)
    end = float(np.mean(th[-q:]))
    return float(np.max(np.abs(th[-q:] - end)) / max(np.max(np.abs(th[:q] - end)), 1e-12))


def _z_check(
    config: ExperimentConfig,
    sea: SEAParams,
    torque_loop: TorqueLoop,
    loop: ControlLoopParams,
    predicted: float,
    damping: float,
    duration_s: float,
) -> ZWidthCheck:
    ks = tuple(predicted * f for f in CHECK_FACTORS)
    ratios: list[float] = []
    simulated = 0.0
    for k in ks:
        r = _decay_ratio(config, sea, torque_loop, loop, k, damping, duration_s)
        ratios.append(r)
        if not (r < 1.0):  # NaN (diverged) does not decay either
            break
        simulated = k
    return ZWidthCheck(ks[: len(ratios)], tuple(ratios), simulated)


def _z_width(
    config: ExperimentConfig,
    tc: TorqueController,
    sea: SEAParams,
    torque_loop: TorqueLoop,
    check_s: float,
) -> tuple[ZWidth, float]:
    port = port_impedance(tc.controller, tc.plant_params, tc.loop)
    b_h = config.people.compliant.damping_nm_s_per_rad
    re0 = port.real_part(0.0)
    i = int(np.argmin(re0))
    strict = z_width(port)
    wearer = z_width(port, b_h)
    check = None
    if check_s > 0 and tc.analysis.stable and math.isfinite(wearer) and wearer > 0:
        check = _z_check(config, sea, torque_loop, tc.loop, wearer, b_h, check_s)
    zw = ZWidth(
        strict_nm_per_rad=strict,
        with_wearer_nm_per_rad=wearer,
        wearer_damping_nm_s_per_rad=b_h,
        min_real_part_nm_s_per_rad=float(re0[i]),
        min_real_part_hz=float(port.frequency_hz[i]),
        check=check,
    )
    return zw, port.damping_at(INTRINSIC_DAMPING_HZ)


# --------------------------------------------------------------------------------------------
# Walking
# --------------------------------------------------------------------------------------------


def _walking(
    config: ExperimentConfig, tc: TorqueController, variant: LoopVariant, torque_loop: TorqueLoop
) -> dict[str, float | None]:
    from kneesea.experiments.walking import run_torque_tracking, run_zero_torque_walking

    a = tc.analysis
    design = LoopDesign(
        spring=3,
        variant=variant,
        torque_loop=torque_loop,
        description=tc.name,
        gamma=math.nan,
        order=tc.controller.n_states,
        stable=a.stable,
        predicted_bandwidth_hz=math.nan if a.bandwidth_hz is None else a.bandwidth_hz,
        gain_margin_db=math.nan if a.gain_margin_db is None else a.gain_margin_db,
        phase_margin_deg=math.nan if a.phase_margin_deg is None else a.phase_margin_deg,
        velocity_unit_gain=variant.velocity_unit.loop_gain,
    )
    cfg = dataclasses.replace(config, loop=tc.loop)
    out: dict[str, float | None] = {}
    for run in (run_zero_torque_walking, run_torque_tracking):
        try:
            outcome = run(cfg, variant, design)
        except SimulationDivergedError:
            continue
        for k, v in outcome.values.items():
            out[k.removesuffix(f".{variant.value}")] = v
    return out


# --------------------------------------------------------------------------------------------
# The comparison
# --------------------------------------------------------------------------------------------


def _num(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def run_entry(
    config: ExperimentConfig,
    tc: TorqueController,
    variant: LoopVariant,
    spring: int,
    settings: ComparisonSettings,
) -> ComparedController:
    """Every number of one controller on one spring (see the module docstring)."""
    sea = config.sea_with(spring)
    a = tc.analysis
    torque_loop = torque_loop_for(tc, sea, config)
    freqs = sine_frequencies_hz(tc.rate_hz, settings.sine_points)
    if a.stable:
        bws = tuple(
            sine_bandwidth(
                config,
                sea,
                torque_loop,
                tc.loop,
                amp,
                freqs,
                settle_s=settings.settle_s,
                fit_periods=settings.fit_periods,
            )
            for amp in settings.amplitudes_nm
        )
    else:
        bws = tuple(
            AmplitudeBandwidth(
                amp,
                None,
                "unstable in the sampled loop: refused",
                large_signal_envelope(sea, amp),
                0.0,
                (),
            )
            for amp in settings.amplitudes_nm
        )
    zw, b_int = _z_width(config, tc, sea, torque_loop, settings.z_check_s if a.stable else 0.0)
    walk: dict[str, float | None] = {}
    if settings.walking and a.stable and spring == 3 and math.isclose(tc.rate_hz, 200.0):
        walk = _walking(config, tc, variant, torque_loop)
    return ComparedController(
        name=tc.name,
        kind=tc.kind,
        spring=spring,
        rate_hz=tc.rate_hz,
        variant=variant,
        rule=tc.rule,
        gains=dict(tc.gains),
        stable=a.stable,
        small_signal_bandwidth_hz=_num(a.bandwidth_hz),
        gain_margin_db=_num(a.gain_margin_db),
        phase_margin_deg=_num(a.phase_margin_deg),
        peak_sensitivity_db=a.peak_sensitivity_db,
        peak_tracking_db=a.peak_tracking_db,
        bandwidth=bws,
        intrinsic_damping_nm_s_per_rad=b_int,
        z_width=zw,
        walking=walk,
    )


def compare_controllers(
    config: ExperimentConfig | None = None,
    settings: ComparisonSettings | None = None,
    *,
    on_entry: Callable[[ComparedController], None] | None = None,
) -> Comparison:
    """Run the comparison (see the module docstring)."""
    cfg = config if config is not None else ExperimentConfig()
    st = settings if settings is not None else ComparisonSettings()
    entries: list[ComparedController] = []
    for rate in st.rates_hz:
        for spring in st.springs:
            for tc, variant in controller_set(cfg, spring, rate, st.kinds):
                e = run_entry(cfg, tc, variant, spring, st)
                entries.append(e)
                if on_entry is not None:
                    on_entry(e)
    return Comparison(entries=tuple(entries), settings=st)
