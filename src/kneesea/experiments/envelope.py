"""The physical envelope of the torque bandwidth: what the drive can deliver at a given amplitude.

No controller makes the SEA's output torque follow τ_d = A sin ωt, output locked, faster than
its motor, drive and supply allow. At the −3 dB point the torque's fundamental has the
amplitude τ̂ = A/√2; with the output fixed the worm wheel moves θ = τ/k_s. The bounds are upper
bounds, for any waveform the controller may command: a signal bounded by X has a fundamental
of at most 4X/π (a square wave), and the gear is taken lossless (friction helps braking in
half of each cycle, so a derating by the forward efficiency would not be a bound). With
damping neglected (derivation in ``docs/comparison.md``):

* **current** — the motor must accelerate J_eq and hold the spring:
  N k_t i = τ̂ |1 − J_eq ω²/k_s| with the current's fundamental ≤ 4 I_max/π (peak or
  continuous current), through
  :func:`~kneesea.experiments.torque_bandwidth.large_torque_limit_hz`;
* **voltage** — the winding needs R i in phase with the spring's angle and k_e ω_m in
  quadrature with it, ω_m = N ω τ̂/k_s: √((R i)² + (k_e ω_m)²) ≤ 4 V_max/π (the drive's
  maximum output voltage); inductance neglected (its corner R/(2πL) is far above);
* **speed** — ω_m = N ω τ̂/k_s ≤ 4 ω_max/π, the motor's rated speed.

The envelope is the smallest of the three. It depends on the amplitude; the small-signal
bandwidth of a loop does not, so the measured bandwidth at amplitude A is at most
min(small-signal, envelope(A)).

Examples
--------
>>> from kneesea.model.params import paper_sea
>>> e = large_signal_envelope(paper_sea(3), 5.0)
>>> e.limiting.value, round(e.bandwidth_hz, 1)
('current', 9.9)
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from kneesea.experiments.torque_bandwidth import large_torque_limit_hz
from kneesea.model.params import SEAParams

__all__ = ["EnvelopeLimit", "LargeSignalEnvelope", "large_signal_envelope"]

_ATTENUATION = 1.0 / math.sqrt(2.0)
_SQUARE = 4.0 / math.pi
"""Largest fundamental of a waveform bounded by 1 (a square wave)."""


class EnvelopeLimit(enum.Enum):
    """What caps the torque bandwidth at an amplitude."""

    CURRENT = "current"
    VOLTAGE = "voltage"
    SPEED = "speed"


@dataclass(frozen=True)
class LargeSignalEnvelope:
    """The three physical limits (Hz) at one amplitude (N m), output locked.

    Attributes
    ----------
    amplitude_nm
        A, the reference amplitude (N m).
    current_limited_hz, continuous_current_limited_hz
        With the drive's peak and continuous current (Hz).
    voltage_limited_hz
        With the drive's maximum output voltage at the peak current's phase (Hz).
    speed_limited_hz
        With the motor's rated speed (Hz).
    """

    amplitude_nm: float
    current_limited_hz: float
    continuous_current_limited_hz: float
    voltage_limited_hz: float
    speed_limited_hz: float

    @property
    def bandwidth_hz(self) -> float:
        """The smallest of the peak-current, voltage and speed limits (Hz)."""
        return min(self.current_limited_hz, self.voltage_limited_hz, self.speed_limited_hz)

    @property
    def limiting(self) -> EnvelopeLimit:
        """Which limit is the smallest."""
        pairs = (
            (self.current_limited_hz, EnvelopeLimit.CURRENT),
            (self.voltage_limited_hz, EnvelopeLimit.VOLTAGE),
            (self.speed_limited_hz, EnvelopeLimit.SPEED),
        )
        return min(pairs, key=lambda p: p[0])[1]


def _voltage_needed(sea: SEAParams, tau: float, f_hz: float) -> float:
    w = 2.0 * math.pi * f_hz
    ks, j = sea.spring.model_stiffness_nm_per_rad, sea.equivalent_inertia_kg_m2
    n, kt = sea.gear.ratio, sea.motor.torque_constant_nm_per_a
    current = tau * abs(1.0 - j * w * w / ks) / (n * kt)
    omega_m = n * w * tau / ks
    return math.hypot(
        sea.motor.terminal_resistance_ohm * current, sea.motor.back_emf_v_s_per_rad * omega_m
    )


def large_signal_envelope(sea: SEAParams, amplitude_nm: float) -> LargeSignalEnvelope:
    """The physical limits of the torque bandwidth at ``amplitude_nm`` (module docstring).

    Raises
    ------
    ValueError
        If the amplitude is not finite and > 0.
    """
    if not (math.isfinite(amplitude_nm) and amplitude_nm > 0):
        raise ValueError(f"amplitude_nm = {amplitude_nm!r} must be finite and > 0")
    tau = _ATTENUATION * amplitude_nm
    ks, j = sea.spring.model_stiffness_nm_per_rad, sea.equivalent_inertia_kg_m2
    n, kt = sea.gear.ratio, sea.motor.torque_constant_nm_per_a
    t_peak = _SQUARE * sea.drive.peak_current_a * kt * n
    t_cont = _SQUARE * sea.drive.continuous_current_a * kt * n
    v_max = _SQUARE * sea.drive.supply_voltage_v * sea.drive.max_output_voltage_fraction
    # voltage: the first frequency (a 1 % scan, refined by bisection) where the need exceeds it
    f_v = math.inf
    prev, f = 0.0, 0.01
    while f < 1e4:
        if _voltage_needed(sea, tau, f) > v_max:
            lo, hi = prev, f
            for _ in range(50):
                mid = 0.5 * (lo + hi)
                if _voltage_needed(sea, tau, mid) > v_max:
                    hi = mid
                else:
                    lo = mid
            f_v = 0.5 * (lo + hi)
            break
        prev, f = f, f * 1.01

    def current_limit(t_max: float) -> float:
        # below the torque itself the drive cannot even hold τ̂ statically: no bandwidth
        return 0.0 if t_max < tau else large_torque_limit_hz(amplitude_nm, ks, j, t_max)

    return LargeSignalEnvelope(
        amplitude_nm=float(amplitude_nm),
        current_limited_hz=current_limit(t_peak),
        continuous_current_limited_hz=current_limit(t_cont),
        voltage_limited_hz=f_v,
        speed_limited_hz=_SQUARE * sea.motor.max_speed_rad_s * ks / (2.0 * math.pi * n * tau),
    )
