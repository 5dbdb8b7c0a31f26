"""Closed-loop analysis of a torque controller: stability, margins, −3 dB bandwidth.

Two loops are analysed for every design and drive variant:

* **continuous** — the design's own loop L(s) = g·G(s)·K(s), eq. (14) with its integrator,
  no delay and no filter (g: the drive's velocity-unit gain). For a controller that exists
  only in discrete time, K(s) is its bilinear continuous equivalent.
* **sampled** — the loop the PC runs: K(z), one sample of delay, the drive's unit
  conversion, eq. (14) behind a zero-order hold, and the 50 Hz Butterworth on the measured
  torque (:mod:`kneesea.synthesis.loop`).

Stability is decided by the closed-loop poles (never by the margins). Margins come from the
loop transfer function on a dense frequency grid with the crossings refined by bisection:
the phase margin at each |L| = 1 crossing is the angular distance of L from −1,
180° − |∠L| in [0°, 180°] (the smallest is reported; it is sign-free because loops with
unstable controller poles have crossings on either side of −1); the gain margin at each
crossing of the negative real axis is −20 log10 |L| (the one closest to 0 dB is reported;
negative means the gain must *fall* that much to reach −1, as for an unstable loop). The
bandwidth is the first frequency at which |τ_l/τ_l^d| falls 3 dB below its value at 1 mHz.

Examples
--------
>>> from kneesea.synthesis.analysis import MarginTargets
>>> MarginTargets()
MarginTargets(gain_margin_db=6.0, phase_margin_deg=45.0)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

import control
from kneesea.model.params import ControlLoopParams, SEALinearParams, si
from kneesea.model.sea import sea_model
from kneesea.model.validation import NO_VALUE, InputError, Range, Validated
from kneesea.synthesis.discretise import DiscretisationMethod
from kneesea.synthesis.loop import sampled_plant_blocks
from kneesea.synthesis.norms import response_function
from kneesea.synthesis.results import ControllerDesign
from kneesea.units import VelocityUnitReading

__all__ = [
    "PAPER_MEASURED_BANDWIDTH_HZ",
    "LoopAnalysis",
    "LoopMargins",
    "MarginTargets",
    "UnstableDesignError",
    "analyse_continuous",
    "analyse_continuous_controller",
    "analyse_sampled",
    "analyse_sampled_controller",
    "loop_margins",
    "require_stable_sampled",
]

ComplexArray = NDArray[np.complex128]
PAPER_MEASURED_BANDWIDTH_HZ: dict[int, float] = {1: 6.8, 2: 8.5, 3: 9.6}
"""Torque bandwidths the paper measured on springs 1–3 (section 4.3.1), for comparison."""

_F_REF_HZ = 1e-3
_NEGLIGIBLE_LOOP_GAIN = 1e-6  # |L| below this (GM > 120 dB) is numerical noise, not a crossing


class UnstableDesignError(InputError):
    """A design's sampled loop is not stable; the runtime refuses to run it (refused input).

    Attributes
    ----------
    design_name, variant, rate_hz, max_pole_magnitude
        The design, the drive's velocity-unit reading, the loop rate (Hz) and the largest
        closed-loop pole magnitude (≥ 1).
    """

    def __init__(
        self, design_name: str, variant: VelocityUnitReading, rate_hz: float, pole: float
    ) -> None:
        self.design_name = design_name
        self.variant = variant
        self.rate_hz = rate_hz
        self.max_pole_magnitude = pole
        super().__init__(
            f"design {design_name!r}",
            NO_VALUE,
            f"is not stable in the sampled loop at {rate_hz:g} Hz with the drive reading "
            f"{variant.value!r}: a closed-loop pole has |z| = {pole:.6f} >= 1; refusing to run it",
        )


@dataclass(frozen=True, kw_only=True)
class MarginTargets(Validated):
    """Robustness targets of the sampled loop, shared by the sampled H∞ and the PI tuning.

    Attributes
    ----------
    gain_margin_db
        Every crossing of the negative real axis at least this far from 0 dB.
    phase_margin_deg
        Every gain crossover with at least this phase margin.
    """

    gain_margin_db: float = si("required gain margin (dB)", Range(0.0, 60.0), default=6.0)
    phase_margin_deg: float = si("required phase margin (deg)", Range(0.0, 90.0), default=45.0)

    def met_by(self, analysis: LoopAnalysis) -> bool:
        """True when ``analysis`` is stable and meets both targets."""
        if not analysis.stable:
            return False
        gm_ok = all(abs(g) >= self.gain_margin_db for g in analysis.gain_margins_db)
        pm_ok = analysis.phase_margin_deg is None or (
            analysis.phase_margin_deg >= self.phase_margin_deg
        )
        return gm_ok and pm_ok


@dataclass(frozen=True, kw_only=True)
class LoopAnalysis:
    """Stability, margins and bandwidth of one loop.

    Attributes
    ----------
    design_name
        Name of the analysed design.
    variant
        The drive's velocity-unit reading in the analysed loop.
    sampled
        True for the sampled loop, False for the continuous one.
    rate_hz
        Loop rate (Hz) of the sampled loop, ``None`` for the continuous one.
    discretisation
        How a continuous controller was discretised (``None`` when it was discrete already
        or the loop is continuous).
    stable
        All closed-loop poles strictly inside the unit circle (sampled) or in the open left
        half-plane (continuous).
    max_pole_magnitude
        Sampled: the largest |z| of the closed-loop poles. Continuous: ``None``.
    max_pole_real_rad_s
        Continuous: the largest real part of the closed-loop poles (rad/s). Sampled: ``None``.
    gain_margin_db, gain_margin_hz
        The gain margin closest to 0 dB and its frequency; ``None`` without a crossing of the
        negative real axis.
    gain_margins_db
        Every such crossing, low to high frequency.
    phase_margin_deg, phase_margin_hz
        The smallest phase margin (180° − |∠L|) over the gain crossovers and its frequency;
        ``None`` without a crossover.
    bandwidth_hz
        −3 dB frequency of τ_l/τ_l^d; ``None`` if the loop is unstable (it has no
        steady-state frequency response) or stays above −3 dB up to ``max_frequency_hz``.
    peak_sensitivity_db
        max |S| = 1/min|1 + L| (dB).
    peak_tracking_db
        max |τ_l/τ_l^d| (dB).
    max_frequency_hz
        Highest analysed frequency (the Nyquist frequency of the sampled loop).
    """

    design_name: str
    variant: VelocityUnitReading
    sampled: bool
    rate_hz: float | None
    discretisation: DiscretisationMethod | None
    stable: bool
    max_pole_magnitude: float | None
    max_pole_real_rad_s: float | None
    gain_margin_db: float | None
    gain_margin_hz: float | None
    gain_margins_db: tuple[float, ...]
    phase_margin_deg: float | None
    phase_margin_hz: float | None
    bandwidth_hz: float | None
    peak_sensitivity_db: float
    peak_tracking_db: float
    max_frequency_hz: float


# --------------------------------------------------------------------------------------------
# Frequency-domain helpers
# --------------------------------------------------------------------------------------------


def _bisect(fn: Callable[[float], float], lo: float, hi: float, n: int = 40) -> float:
    """Root of ``fn`` in the log-frequency interval [lo, hi] (signs differ at the ends)."""
    flo = fn(lo)
    for _ in range(n):
        mid = math.sqrt(lo * hi)
        fm = fn(mid)
        if (fm > 0) == (flo > 0):
            lo, flo = mid, fm
        else:
            hi = mid
    return math.sqrt(lo * hi)


def _grid(f_max: float, sampled: bool) -> NDArray[np.float64]:
    top = f_max * (1.0 - 1e-9) if sampled else f_max
    f = np.logspace(math.log10(_F_REF_HZ), math.log10(top), 4000)
    return np.append(f, f_max) if sampled else f


def _margins(
    loop_fn: Callable[[NDArray[np.float64]], ComplexArray],
    f: NDArray[np.float64],
    lv: ComplexArray,
    sampled: bool,
) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
    """(gain margins [(Hz, dB)], phase margins [(Hz, deg)]) of L (values ``lv`` on ``f``)."""
    mag = np.abs(lv)
    gms: list[tuple[float, float]] = []
    pms: list[tuple[float, float]] = []
    up = lv.imag > 0
    above = mag > 1.0
    # the grid intervals where Im L changes sign (L not negligible) or |L| crosses 1, found on
    # the whole grid at once; each is then refined in the interval's order as before
    sign_change = (up[:-1] != up[1:]) & (np.maximum(mag[:-1], mag[1:]) > _NEGLIGIBLE_LOOP_GAIN)
    unit_crossing = above[:-1] != above[1:]
    for i in np.flatnonzero(sign_change | unit_crossing).tolist():
        if sign_change[i]:
            fc = _bisect(lambda x: float(loop_fn(np.array([x]))[0].imag), f[i], f[i + 1])
            lc = loop_fn(np.array([fc]))[0]
            if lc.real < 0.0 and abs(lc) > _NEGLIGIBLE_LOOP_GAIN:
                gms.append((float(fc), float(-20.0 * math.log10(abs(lc)))))
        if unit_crossing[i]:
            fc = _bisect(lambda x: float(abs(loop_fn(np.array([x]))[0]) - 1.0), f[i], f[i + 1])
            lc = loop_fn(np.array([fc]))[0]
            pms.append((float(fc), float(180.0 - abs(math.degrees(np.angle(lc))))))
    if sampled and not (gms and gms[-1][0] >= f[-2]):
        last = lv[-1]
        if last.real < -_NEGLIGIBLE_LOOP_GAIN and abs(last.imag) <= 1e-9 * abs(last):
            gms.append((float(f[-1]), float(-20.0 * math.log10(abs(last)))))
    return gms, pms


def _bandwidth(
    tracking_fn: Callable[[NDArray[np.float64]], ComplexArray],
    f: NDArray[np.float64],
    t: NDArray[np.float64],
) -> float | None:
    ref = float(np.abs(tracking_fn(np.array([_F_REF_HZ]))[0]))
    below = np.nonzero(t < ref / math.sqrt(2.0))[0]
    if below.size == 0:
        return None
    i = int(below[0])
    if i == 0:
        return float(f[0])
    return _bisect(
        lambda x: float(abs(tracking_fn(np.array([x]))[0]) - ref / math.sqrt(2.0)),
        f[i - 1],
        f[i],
    )


def _assemble(
    *,
    name: str,
    variant: VelocityUnitReading,
    sampled: bool,
    rate_hz: float | None,
    method: DiscretisationMethod | None,
    poles: ComplexArray,
    loop_fn: Callable[[NDArray[np.float64]], ComplexArray],
    tracking_fn: Callable[[NDArray[np.float64]], ComplexArray],
    f_max: float,
) -> LoopAnalysis:
    f = _grid(f_max, sampled)
    lv = loop_fn(f)
    tv = np.abs(tracking_fn(f))
    gms, pms = _margins(loop_fn, f, lv, sampled)
    if sampled:
        pole_mag: float | None = float(np.max(np.abs(poles))) if poles.size else 0.0
        pole_re = None
        stable = bool(pole_mag is not None and pole_mag < 1.0 - 1e-9)
    else:
        pole_mag = None
        pole_re = float(np.max(poles.real)) if poles.size else -math.inf
        stable = bool(pole_re < 0.0)
    gm = min(gms, key=lambda x: abs(x[1])) if gms else None
    pm = min(pms, key=lambda x: x[1]) if pms else None
    return LoopAnalysis(
        design_name=name,
        variant=variant,
        sampled=sampled,
        rate_hz=rate_hz,
        discretisation=method,
        stable=stable,
        max_pole_magnitude=pole_mag,
        max_pole_real_rad_s=pole_re,
        gain_margin_db=None if gm is None else gm[1],
        gain_margin_hz=None if gm is None else gm[0],
        gain_margins_db=tuple(g for _, g in gms),
        phase_margin_deg=None if pm is None else pm[1],
        phase_margin_hz=None if pm is None else pm[0],
        bandwidth_hz=_bandwidth(tracking_fn, f, tv) if stable else None,
        peak_sensitivity_db=float(-20.0 * math.log10(np.min(np.abs(1.0 + lv)))),
        peak_tracking_db=float(20.0 * math.log10(np.max(tv))),
        max_frequency_hz=f_max,
    )


def _siso(sys: control.StateSpace) -> Callable[[NDArray[np.float64]], ComplexArray]:
    resp = response_function(sys)

    def fn(f_hz: NDArray[np.float64]) -> ComplexArray:
        return np.asarray(resp(2.0 * np.pi * f_hz)[:, 0, 0])

    return fn


# --------------------------------------------------------------------------------------------
# Controller-level analysis
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LoopMargins:
    """Every margin crossing of a loop transfer function.

    Attributes
    ----------
    gain_margins
        (frequency Hz, −20 log10 |L| dB) at each crossing of the negative real axis.
    phase_margins
        (frequency Hz, 180° − |∠L| deg) at each |L| = 1 crossing.
    """

    gain_margins: tuple[tuple[float, float], ...]
    phase_margins: tuple[tuple[float, float], ...]


def loop_margins(loop: control.StateSpace, max_frequency_hz: float = 1e5) -> LoopMargins:
    """Margins of a SISO loop L (continuous up to ``max_frequency_hz``, discrete to Nyquist)."""
    sampled = bool(loop.isdtime(strict=True))
    f_max = 0.5 / float(loop.dt) if sampled else max_frequency_hz
    fn = _siso(loop)
    f = _grid(f_max, sampled)
    gms, pms = _margins(fn, f, fn(f), sampled)
    return LoopMargins(gain_margins=tuple(gms), phase_margins=tuple(pms))


def analyse_sampled_controller(
    controller: control.StateSpace,
    params: SEALinearParams,
    loop: ControlLoopParams,
    variant: VelocityUnitReading | None = None,
    *,
    name: str = "controller",
    method: DiscretisationMethod | None = None,
) -> LoopAnalysis:
    """Analyse a discrete controller K(z) (error N m → command rad/s) in the sampled loop.

    Raises
    ------
    ValueError
        If the controller's sample time is not the loop's.
    """
    if not controller.isdtime(strict=True) or not np.isclose(
        float(controller.dt), loop.sample_time_s
    ):
        raise ValueError(
            f"analyse_sampled_controller: controller sample time {controller.dt!r} s differs "
            f"from the loop's {loop.sample_time_s:g} s"
        )
    blocks = sampled_plant_blocks(params, loop, variant)
    forward = blocks.actuator_path() * controller
    closed = control.feedback(forward, blocks.torque_filter)
    poles = np.linalg.eigvals(np.asarray(closed.A)) if closed.nstates else np.zeros(0, complex)
    k_fn, d_fn, p_fn = _siso(controller), _siso(blocks.delay), _siso(blocks.plant)
    filt_fn, gain = _siso(blocks.torque_filter), blocks.drive_unit.gain

    def fwd_fn(f: NDArray[np.float64]) -> ComplexArray:
        return gain * k_fn(f) * d_fn(f) * p_fn(f)

    def loop_fn(f: NDArray[np.float64]) -> ComplexArray:
        return fwd_fn(f) * filt_fn(f)

    def tracking_fn(f: NDArray[np.float64]) -> ComplexArray:
        fw = fwd_fn(f)
        return fw / (1.0 + fw * filt_fn(f))

    return _assemble(
        name=name,
        variant=blocks.drive_unit.reading,
        sampled=True,
        rate_hz=loop.rate_hz,
        method=method,
        poles=poles,
        loop_fn=loop_fn,
        tracking_fn=tracking_fn,
        f_max=0.5 * loop.rate_hz,
    )


def analyse_continuous_controller(
    controller: control.StateSpace,
    params: SEALinearParams,
    variant: VelocityUnitReading = VelocityUnitReading.AS_DESIGNED,
    *,
    name: str = "controller",
    max_frequency_hz: float = 1e5,
) -> LoopAnalysis:
    """Analyse a continuous K(s) on eq. (14) with the drive gain, no delay, no filter."""
    if controller.isdtime(strict=True):
        raise ValueError("analyse_continuous_controller: the controller must be continuous")
    g = control.ss(sea_model(params).motor_velocity_to_torque)
    forward = (variant.loop_gain * g) * controller
    closed = control.feedback(forward, 1.0)
    poles = np.linalg.eigvals(np.asarray(closed.A)) if closed.nstates else np.zeros(0, complex)
    k_fn, g_fn, gain = _siso(controller), _siso(g), variant.loop_gain

    def fwd_fn(f: NDArray[np.float64]) -> ComplexArray:
        return gain * g_fn(f) * k_fn(f)

    def tracking_fn(f: NDArray[np.float64]) -> ComplexArray:
        fw = fwd_fn(f)
        return fw / (1.0 + fw)

    return _assemble(
        name=name,
        variant=variant,
        sampled=False,
        rate_hz=None,
        method=None,
        poles=poles,
        loop_fn=fwd_fn,
        tracking_fn=tracking_fn,
        f_max=max_frequency_hz,
    )


# --------------------------------------------------------------------------------------------
# Design-level analysis
# --------------------------------------------------------------------------------------------


def analyse_sampled(
    design: ControllerDesign,
    loop: ControlLoopParams | None = None,
    variant: VelocityUnitReading | None = None,
    *,
    method: DiscretisationMethod = DiscretisationMethod.TUSTIN,
    prewarp_hz: float | None = None,
) -> LoopAnalysis:
    """The sampled loop of ``design`` (discretised with ``method`` if it is continuous).

    Parameters
    ----------
    design
        Any :class:`~kneesea.synthesis.results.ControllerDesign`.
    loop
        The PC loop; default: the loop the design was made for, else the paper's 200 Hz loop.
    variant
        The drive's velocity-unit reading; default ``loop.velocity_unit``.
    method, prewarp_hz
        Discretisation of a continuous controller (ignored for discrete designs).
    """
    lp = design.default_loop() if loop is None else loop
    k = design.discrete_controller(lp.sample_time_s, method, prewarp_hz)
    return analyse_sampled_controller(
        k,
        design.plant_params,
        lp,
        variant,
        name=design.name,
        method=None if design.is_discrete else method,
    )


def analyse_continuous(
    design: ControllerDesign, variant: VelocityUnitReading = VelocityUnitReading.AS_DESIGNED
) -> LoopAnalysis | None:
    """The continuous loop g·G(s)·K(s) of ``design``; ``None`` for a sampled design.

    A sampled design exists only in discrete time, so it has no continuous loop of its own.
    """
    k = design.continuous_controller()
    if k is None:
        return None
    return analyse_continuous_controller(k, design.plant_params, variant, name=design.name)


def require_stable_sampled(
    design: ControllerDesign,
    loop: ControlLoopParams | None = None,
    variant: VelocityUnitReading | None = None,
    *,
    method: DiscretisationMethod = DiscretisationMethod.TUSTIN,
    prewarp_hz: float | None = None,
) -> LoopAnalysis:
    """The sampled-loop analysis of ``design``, or :class:`UnstableDesignError`.

    This is the gate the runtime passes a design through before it runs it.

    Raises
    ------
    UnstableDesignError
        If any closed-loop pole of the sampled loop has |z| ≥ 1.
    """
    lp = design.default_loop() if loop is None else loop
    res = analyse_sampled(design, lp, variant, method=method, prewarp_hz=prewarp_hz)
    if not res.stable:
        raise UnstableDesignError(
            design.name, res.variant, lp.rate_hz, float(res.max_pole_magnitude or math.inf)
        )
    return res
