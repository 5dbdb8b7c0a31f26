"""A simple discrete PI torque controller for the 200 Hz loop, and its linear closed loop.

The H∞ designs come from :mod:`kneesea.synthesis`; the simulator's own tests and ablation need
a torque controller that is stable in the sampled loop with its delay and filter, so this
module designs one from the plant's dominant behaviour: with the fast velocity loop,
eq. (14) is nearly the integrator τ_l/ω_m^d ≈ (k_s/N)/s. A PI

    ω_m^d = K_p e + K_i T Σ e,   K_p = ω_c N / (k_s g_u),   K_i = K_p ω_c · ``integral_ratio``

puts the crossover near ω_c (g_u is the drive's velocity-unit gain, so the design is for the
physical loop in both readings). The default 5 Hz crossover leaves about 38° of phase margin and 12.7 dB of gain margin
with one sample of delay and the 50 Hz Butterworth at 200 Hz.

:func:`linear_closed_loop` gives the exact sampled-data closed loop τ_l/τ_d at the sample
instants (eq. 14 discretised with a zero-order hold, the delay, the filter and the controller),
against which the simulator is tested.

Examples
--------
>>> from kneesea.model.params import paper_control_loop, paper_sea
>>> sea, loop = paper_sea(3), paper_control_loop()
>>> cl = linear_closed_loop(sea, loop, pi_torque_loop(sea, loop))
>>> cl.is_stable
True
>>> 8.0 < cl.bandwidth_hz < 12.0
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

import control
from kneesea.control.filters import butterworth_lowpass
from kneesea.control.lti import DiscreteStateSpace
from kneesea.control.torque_estimation import (
    LinearSpring,
    TorqueEstimator,
)
from kneesea.control.torque_loop import TorqueLoop
from kneesea.model.params import ControlLoopParams, SEAParams
from kneesea.model.sea import sea_model

__all__ = [
    "LinearClosedLoop",
    "bandwidth_from_response",
    "linear_closed_loop",
    "pi_torque_controller",
    "pi_torque_loop",
]


def pi_torque_controller(
    sea: SEAParams,
    loop: ControlLoopParams,
    *,
    crossover_hz: float = 5.0,
    integral_ratio: float = 0.2,
) -> DiscreteStateSpace:
    """Discrete PI from torque error (N m) to motor-velocity command (rad/s).

    Parameters
    ----------
    sea, loop
        Plant and loop (for k_s, N, the rate and the velocity-unit gain).
    crossover_hz
        Intended open-loop crossover (Hz), in (0, rate/4].
    integral_ratio
        PI zero as a fraction of the crossover, in [0, 1].
    """
    rate = loop.rate_hz
    if not (math.isfinite(crossover_hz) and 0 < crossover_hz <= rate / 4):
        raise ValueError(f"crossover_hz = {crossover_hz!r} must lie in (0, {rate / 4:g}] Hz")
    if not (math.isfinite(integral_ratio) and 0 <= integral_ratio <= 1):
        raise ValueError(f"integral_ratio = {integral_ratio!r} must lie in [0, 1]")
    wc = 2.0 * math.pi * crossover_hz
    ks, n = sea.spring.model_stiffness_nm_per_rad, sea.gear.ratio
    kp = wc * n / (ks * loop.velocity_unit.loop_gain)
    ki = kp * wc * integral_ratio
    dt = 1.0 / rate
    # x+ = x + T e ; u = K_i x + K_p e
    return DiscreteStateSpace(
        np.array([[1.0]]), np.array([[dt]]), np.array([[ki]]), np.array([[kp]]), dt
    )


def pi_torque_loop(
    sea: SEAParams,
    loop: ControlLoopParams,
    *,
    crossover_hz: float = 5.0,
    integral_ratio: float = 0.2,
    estimator: TorqueEstimator | None = None,
    with_filter: bool = True,
) -> TorqueLoop:
    """A :class:`TorqueLoop` with :func:`pi_torque_controller`, the loop's Butterworth filter
    and an estimator (default: the linear model spring k_s; pass a
    :class:`BacklashCompensatedSpring` for the paper's Fig. 7d estimate)."""
    est = estimator or LinearSpring(stiffness_nm_per_rad=sea.spring.model_stiffness_nm_per_rad)
    filt = (
        butterworth_lowpass(loop.torque_filter_cutoff_hz, loop.rate_hz, loop.torque_filter_order)
        if with_filter
        else None
    )
    return TorqueLoop.from_error_controller(
        controller=pi_torque_controller(
            sea, loop, crossover_hz=crossover_hz, integral_ratio=integral_ratio
        ),
        estimator=est,
        gear_ratio=sea.gear.ratio,
        max_motor_velocity_rad_s=sea.motor.max_speed_rad_s,
        torque_filter=filt,
    )


def bandwidth_from_response(
    f_hz: NDArray[np.float64], mag: NDArray[np.float64], reference: float | None = None
) -> float:
    """First frequency (Hz) at which |H| falls below 1/√2 of ``reference``.

    ``reference`` defaults to |H| at the lowest frequency; a loop with integral action has
    a DC gain of 1, so 1.0 is the natural reference for τ_l/τ_d. Linear interpolation in dB
    between grid points; NaN if it never falls that low.
    """
    f = np.asarray(f_hz, dtype=float)
    m_db = 20.0 * np.log10(np.maximum(np.asarray(mag, dtype=float), 1e-300))
    m_db = m_db - (m_db[0] if reference is None else 20.0 * np.log10(reference))
    below = np.nonzero(m_db < -3.0103)[0]
    if below.size == 0:
        return float("nan")
    i = int(below[0])
    if i == 0:
        return float(f[0])
    f0, f1, m0, m1 = f[i - 1], f[i], m_db[i - 1], m_db[i]
    return float(f0 + (f1 - f0) * (-3.0103 - m0) / (m1 - m0))


@dataclass(frozen=True)
class LinearClosedLoop:
    """The linear sampled-data torque loop τ_l/τ_d at the sample instants.

    Attributes
    ----------
    transfer
        Discrete transfer function (python-control) τ_l(z)/τ_d(z).
    loop_gain
        The open loop K z^{−d} g_u P(z) F(z).
    is_stable
        All closed-loop poles inside the unit circle.
    bandwidth_hz
        First frequency where |τ_l/τ_d| < 1/√2 (Hz), NaN if unstable.
    """

    transfer: control.TransferFunction
    loop_gain: control.TransferFunction
    is_stable: bool
    bandwidth_hz: float

    def frequency_response(self, f_hz: NDArray[np.float64]) -> NDArray[np.complex128]:
        """τ_l/τ_d at ``f_hz`` (Hz)."""
        z = np.exp(2j * np.pi * np.asarray(f_hz, dtype=float) * self.transfer.dt)
        return np.asarray(self.transfer(z), dtype=complex).reshape(-1)


def _dss_tf(sys: DiscreteStateSpace) -> control.TransferFunction:
    return control.ss2tf(control.ss(sys.a, sys.b, sys.c, sys.d, sys.dt))


def _input_column(sys: DiscreteStateSpace, i: int) -> DiscreteStateSpace:
    return DiscreteStateSpace(sys.a, sys.b[:, i : i + 1], sys.c, sys.d[:, i : i + 1], sys.dt)


def linear_closed_loop(
    sea: SEAParams,
    loop: ControlLoopParams,
    torque_loop: TorqueLoop,
    *,
    small_signal: bool = False,
) -> LinearClosedLoop:
    """τ_l/τ_d of the linear plant (eq. 14, ZOH) under ``torque_loop``.

    The estimator enters as a gain on the measured torque: its slope over k_s. For the
    backlash-compensated estimator that is the regression slope (large signals, |δ| beyond
    the knee) or, with ``small_signal``, the compensation lines' slope within the knee.
    """
    dt = 1.0 / loop.rate_hz
    g = sea_model(sea).motor_velocity_to_torque
    p = control.sample_system(control.ss(g), dt, method="zoh")
    p = control.ss2tf(p) * loop.velocity_unit.loop_gain
    f = _dss_tf(torque_loop.torque_filter) if torque_loop.torque_filter is not None else 1
    table = torque_loop.estimator.table()
    ks = sea.spring.model_stiffness_nm_per_rad
    if small_signal:  # the slopes on either side of δ = 0
        i = max(int(np.searchsorted(table.lower, 0.0, side="right")) - 1, 0)
        gain = 0.5 * (table.slope[max(i - 1, 0)] + table.slope[i]) / ks
    else:  # the outermost segments' slopes (large deflections)
        gain = 0.5 * (table.slope[0] + table.slope[-1]) / ks
    delay = control.tf([1.0], [1.0] + [0.0] * loop.delay_samples, dt)
    k_err = torque_loop.error_controller()
    if k_err is not None:
        forward = _dss_tf(k_err) * delay * p
        open_loop = forward * f * gain
        closed = control.feedback(forward, f * gain)
    else:
        # the general controller u = K_r τ_d + K_f τ_f + K_l θ_l + K_w θ_ww; the output is
        # fixed (θ_l = 0), so θ_ww = τ_l/k_s
        kr, kf, kw = (_dss_tf(_input_column(torque_loop.controller, i)) for i in (0, 1, 3))
        back = -(kf * f * gain + kw * (1.0 / ks))
        open_loop = delay * p * back
        closed = kr * control.feedback(delay * p, back)
    closed = control.minreal(closed, verbose=False)
    stable = bool(np.all(np.abs(closed.poles()) < 1.0 - 1e-12))
    bw = float("nan")
    if stable:
        fgrid = np.linspace(0.01, 0.5 * loop.rate_hz * 0.999, 4000)
        zz = np.exp(2j * np.pi * fgrid * dt)
        mag = np.abs(np.asarray(closed(zz), dtype=complex).reshape(-1))
        bw = bandwidth_from_response(fgrid, mag, reference=1.0)
    return LinearClosedLoop(transfer=closed, loop_gain=open_loop, is_stable=stable, bandwidth_hz=bw)
