"""The excitation signals of kneesea — chirp, multisine, band-limited noise — in one place.

The simulator drives its references with them (a spec is a picklable callable of time, see
:mod:`kneesea.sim.signals`) and the identification renders them at a rate; both import them
from here, so each signal has one implementation.

A spec is a small, frozen, validated description of a signal (amplitude, band, duration); its
:meth:`samples` method renders it at a sampling rate into an :class:`Excitation` — time,
values and their analytic time derivative — so the same spec drives a simulation, a real
experiment, and the documentation of either.

* :class:`ChirpSpec` — the paper's excitation (section 4.3.1): a linear sweep "from 0 to 20 Hz
  and back to 0 Hz in 20 s", repeated four times, 80 s in total, 5 N m amplitude.
  **Reading of "in 20 s"**: one up-and-down sweep takes 20 s (10 s up, 10 s down). This is the
  only reading consistent with the paper's own total: four repeats "totaling a sampling
  period of 80 s". (The alternative, 20 s for each half, would give 160 s.)
  :meth:`ChirpSpec.paper` builds exactly this; every field can be changed. Called with times
  it is the signal itself (the offset before 0 and after its duration).
* :class:`Multisine` — Σ_k a · cos(2π f_k t + φ_k) at given frequencies with Schroeder's
  phases (:func:`schroeder_phases`, low crest factor); a callable of time.
* :class:`MultisineSpec` — the periodic multisine of identification: every harmonic of
  1/period in a band (a :class:`Multisine`), scaled to a given peak value.
* :class:`RandomSpec` — band-limited Gaussian noise (seeded; the spectrum of white noise
  through a zero-phase Butterworth band-pass, synthesised periodic in the record length),
  scaled to a given rms value.

Examples
--------
>>> chirp = ChirpSpec.paper()
>>> chirp.duration_s, chirp.sweep_rate_hz_per_s
(80.0, 2.0)
>>> x = chirp.samples(200.0)
>>> x.values.shape, round(float(abs(x.values).max()), 3)
((16000,), 5.0)
>>> [round(float(chirp.frequency_hz(t)), 1) for t in (0.0, 5.0, 10.0, 15.0, 20.0)]
[0.0, 10.0, 20.0, 10.0, 0.0]
>>> bool(np.array_equal(chirp(x.time_s), x.values)), float(chirp(np.array([90.0]))[0])
(True, 0.0)
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from kneesea.model.params import si
from kneesea.model.validation import (
    Finite,
    IntRange,
    NonNegative,
    ParameterError,
    Positive,
    Validated,
)

__all__ = [
    "ChirpShape",
    "ChirpSpec",
    "Excitation",
    "ExcitationSpec",
    "Multisine",
    "MultisineSpec",
    "RandomSpec",
    "schroeder_phases",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Excitation:
    """A rendered excitation signal.

    Attributes
    ----------
    time_s
        Sample times (s), starting at 0, uniform at ``rate_hz``.
    values
        The signal, in the unit of the spec's amplitude (e.g. N m for a torque reference,
        rad for an angle).
    derivative
        Its time derivative (unit/s): analytic for chirps and multisines, spectral for random
        signals; e.g. the operator's velocity when the signal is an angle.
    rate_hz
        Sampling rate (Hz).
    spec
        The spec that produced it.
    """

    time_s: FloatArray
    values: FloatArray
    derivative: FloatArray
    rate_hz: float
    spec: ExcitationSpec

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.values.size)

    @property
    def rms(self) -> float:
        """Root-mean-square value (unit of the spec's amplitude)."""
        return float(np.sqrt(np.mean(self.values**2)))


class ExcitationSpec(Protocol):
    """What every excitation spec offers."""

    @property
    def duration_s(self) -> float:
        """Total length of the signal (s)."""
        ...

    def samples(self, rate_hz: float) -> Excitation:
        """Render the signal at ``rate_hz``."""
        ...


def _check_rate(owner: str, rate_hz: float, highest_hz: float) -> float:
    rate = Positive().check(owner, "rate_hz", rate_hz)
    if highest_hz >= 0.5 * rate:
        raise ParameterError(
            owner,
            "rate_hz",
            rate_hz,
            f"must exceed twice the highest frequency of the signal ({highest_hz:g} Hz)",
        )
    return rate


def _time(owner: str, duration_s: float, rate_hz: float) -> FloatArray:
    n = round(duration_s * rate_hz)
    if n < 2:
        raise ParameterError(
            owner, "duration_s", duration_s, f"gives fewer than 2 samples at {rate_hz:g} Hz"
        )
    return np.arange(n, dtype=float) / rate_hz


class ChirpShape(enum.Enum):
    """How the frequency of a :class:`ChirpSpec` runs within one period."""

    UP_DOWN = "up-down"
    """Linear up from the start to the peak frequency in half a period, back down in the other
    half (the paper's "0 to 20 Hz and back to 0 Hz")."""
    UP = "up"
    """Linear up over the whole period, then restart at the start frequency."""


@dataclass(frozen=True, kw_only=True)
class ChirpSpec(Validated):
    """A linear frequency sweep, repeated.

    Attributes
    ----------
    amplitude
        Peak value (unit of the signal, e.g. N m).
    start_frequency_hz
        Frequency at the start of each period (Hz), >= 0.
    peak_frequency_hz
        Highest frequency (Hz), > ``start_frequency_hz``.
    period_s
        Duration of one sweep (s): up *and* down for :attr:`ChirpShape.UP_DOWN`.
    repeats
        Number of periods.
    shape
        :class:`ChirpShape`.
    offset
        Constant added to the signal (unit of the signal).
    """

    amplitude: float = si("peak value (signal unit)")
    start_frequency_hz: float = si("start frequency (Hz)", NonNegative(), default=0.0)
    peak_frequency_hz: float = si("peak frequency (Hz)", default=20.0)
    period_s: float = si("duration of one sweep period (s)", default=20.0)
    repeats: int = si("number of periods (-)", IntRange(1, 100_000), default=4)
    shape: ChirpShape = field(
        default=ChirpShape.UP_DOWN, metadata={"enum": ChirpShape, "doc": "sweep shape"}
    )
    offset: float = si("constant offset (signal unit)", Finite(), default=0.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.peak_frequency_hz <= self.start_frequency_hz:
            raise ParameterError(
                type(self).__name__,
                "peak_frequency_hz",
                self.peak_frequency_hz,
                f"must exceed start_frequency_hz ({self.start_frequency_hz:g} Hz)",
            )

    @classmethod
    def paper(cls, amplitude: float = 5.0) -> ChirpSpec:
        """Section 4.3.1: 0 → 20 → 0 Hz in 20 s (10 s each way), four times, 80 s, 5 N m."""
        return cls(amplitude=amplitude)

    @property
    def duration_s(self) -> float:
        """Total length (s)."""
        return self.period_s * self.repeats

    @property
    def sweep_duration_s(self) -> float:
        """Time for one monotonic sweep between start and peak frequency (s)."""
        return 0.5 * self.period_s if self.shape is ChirpShape.UP_DOWN else self.period_s

    @property
    def sweep_rate_hz_per_s(self) -> float:
        """|df/dt| of the sweep (Hz/s)."""
        return (self.peak_frequency_hz - self.start_frequency_hz) / self.sweep_duration_s

    def frequency_hz(self, t_s: ArrayLike) -> FloatArray:
        """Instantaneous frequency (Hz) at times ``t_s`` (s)."""
        tau = np.mod(np.asarray(t_s, dtype=float), self.period_s)
        f0, rate, ts = self.start_frequency_hz, self.sweep_rate_hz_per_s, self.sweep_duration_s
        if self.shape is ChirpShape.UP:
            return np.asarray(f0 + rate * tau)
        return np.asarray(np.where(tau <= ts, f0 + rate * tau, f0 + rate * (2.0 * ts - tau)))

    def _phase_cycles(self, t: FloatArray) -> FloatArray:
        """∫ f dt in cycles; continuous across half-periods and periods."""
        f0, rate, ts, p = (
            self.start_frequency_hz,
            self.sweep_rate_hz_per_s,
            self.sweep_duration_s,
            self.period_s,
        )
        k = np.floor(t / p)
        tau = t - k * p
        if self.shape is ChirpShape.UP:
            per_period = f0 * p + 0.5 * rate * p**2
            within = f0 * tau + 0.5 * rate * tau**2
        else:
            half = f0 * ts + 0.5 * rate * ts**2
            per_period = 2.0 * half
            up = f0 * tau + 0.5 * rate * tau**2
            s = 2.0 * ts - tau  # time left to the end of the period on the way down
            down = per_period - (f0 * s + 0.5 * rate * s**2)
            within = np.where(tau <= ts, up, down)
        return np.asarray(k * per_period + within)

    def __call__(self, t_s: ArrayLike) -> FloatArray:
        """The signal at times ``t_s`` (s); the offset alone before 0 and from the end on."""
        t = np.asarray(t_s, dtype=float)
        values = self.offset + self.amplitude * np.sin(2.0 * np.pi * self._phase_cycles(t))
        return np.asarray(np.where((t >= 0.0) & (t < self.duration_s), values, self.offset))

    def samples(self, rate_hz: float) -> Excitation:
        """Render at ``rate_hz`` (Hz), which must exceed twice the peak frequency."""
        owner = type(self).__name__
        rate = _check_rate(owner, rate_hz, self.peak_frequency_hz)
        t = _time(owner, self.duration_s, rate)
        phase = 2.0 * np.pi * self._phase_cycles(t)
        values = self.offset + self.amplitude * np.sin(phase)
        deriv = self.amplitude * np.cos(phase) * 2.0 * np.pi * self.frequency_hz(t)
        return Excitation(t, values, deriv, rate, self)


def schroeder_phases(n_harmonics: int) -> FloatArray:
    """Schroeder's phases φ_k = −π k (k − 1)/K, k = 1..K, for K equal-amplitude harmonics (rad).

    M. R. Schroeder, "Synthesis of low-peak-factor signals and binary sequences with low
    autocorrelation", IEEE Trans. Inf. Theory 16 (1970) 85–89.
    """
    k = np.arange(1, IntRange(1, 10_000_000).check("schroeder_phases", "n", n_harmonics) + 1)
    return np.asarray(-np.pi * k * (k - 1) / n_harmonics, dtype=float)


@dataclass(frozen=True, eq=False)
class Multisine:
    """Σ_k amplitude · cos(2π f_k t + φ_k) with Schroeder's phases φ_k = −π k(k−1)/K.

    A picklable callable of time (s). Cosines start the integrating paths of the SEA without
    a DC offset.

    Attributes
    ----------
    frequencies_hz
        The frequencies f_k (Hz), > 0.
    amplitude
        Amplitude of each component (signal unit).
    """

    frequencies_hz: tuple[float, ...]
    amplitude: float

    def __post_init__(self) -> None:
        f = tuple(float(v) for v in self.frequencies_hz)
        if not f or not all(np.isfinite(v) and v > 0 for v in f):
            raise ParameterError(
                "Multisine", "frequencies_hz", self.frequencies_hz, "must be > 0 and finite"
            )
        object.__setattr__(self, "frequencies_hz", f)
        Finite().check("Multisine", "amplitude", self.amplitude)

    @property
    def phases_rad(self) -> FloatArray:
        """Schroeder phases (rad)."""
        return schroeder_phases(len(self.frequencies_hz))

    def __call__(self, t_s: ArrayLike) -> FloatArray:
        t = np.asarray(t_s, dtype=float)
        out = np.zeros(t.shape)
        for f, ph in zip(self.frequencies_hz, self.phases_rad, strict=True):
            out += np.cos(2.0 * np.pi * f * t + ph)
        return self.amplitude * out

    def derivative(self, t_s: ArrayLike) -> FloatArray:
        """The time derivative (signal unit/s) at ``t_s`` (s)."""
        t = np.asarray(t_s, dtype=float)
        out = np.zeros(t.shape)
        for f, ph in zip(self.frequencies_hz, self.phases_rad, strict=True):
            out -= 2.0 * np.pi * f * np.sin(2.0 * np.pi * f * t + ph)
        return self.amplitude * out


@dataclass(frozen=True, kw_only=True)
class MultisineSpec(Validated):
    """A periodic multisine: every harmonic of 1/period in a band, a :class:`Multisine`.

    With a segment length of one period and a rectangular window, Welch's estimate of a
    steady-state response has no leakage.

    Attributes
    ----------
    amplitude
        Peak value of the rendered signal (signal unit): the sum of harmonics is scaled so
        that its largest sample has this magnitude.
    min_frequency_hz, max_frequency_hz
        Band of excited harmonics (Hz); the lowest excited line is the first harmonic of
        1/period at or above ``min_frequency_hz``.
    period_s
        Period (s); the line spacing is 1/period.
    repeats
        Number of periods.
    """

    amplitude: float = si("peak value (signal unit)")
    min_frequency_hz: float = si("lowest excited frequency (Hz)", default=0.1)
    max_frequency_hz: float = si("highest excited frequency (Hz)", default=20.0)
    period_s: float = si("period (s)", default=10.0)
    repeats: int = si("number of periods (-)", IntRange(1, 100_000), default=8)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.max_frequency_hz < self.min_frequency_hz:
            raise ParameterError(
                type(self).__name__,
                "max_frequency_hz",
                self.max_frequency_hz,
                f"must be >= min_frequency_hz ({self.min_frequency_hz:g} Hz)",
            )
        if self.harmonics.size == 0:
            raise ParameterError(
                type(self).__name__,
                "period_s",
                self.period_s,
                f"puts no harmonic of 1/period in [{self.min_frequency_hz:g}, "
                f"{self.max_frequency_hz:g}] Hz",
            )

    @property
    def duration_s(self) -> float:
        """Total length (s)."""
        return self.period_s * self.repeats

    @property
    def harmonics(self) -> NDArray[np.int64]:
        """Excited harmonic numbers k (line at k/period Hz)."""
        lo = math.ceil(self.min_frequency_hz * self.period_s - 1e-9)
        hi = math.floor(self.max_frequency_hz * self.period_s + 1e-9)
        return np.arange(max(lo, 1), hi + 1, dtype=np.int64)

    @property
    def frequencies_hz(self) -> FloatArray:
        """Excited line frequencies (Hz)."""
        return np.asarray(self.harmonics / self.period_s, dtype=float)

    def samples(self, rate_hz: float) -> Excitation:
        """Render at ``rate_hz`` (Hz), which must exceed twice ``max_frequency_hz``."""
        owner = type(self).__name__
        rate = _check_rate(owner, rate_hz, self.max_frequency_hz)
        t = _time(owner, self.duration_s, rate)
        lines = Multisine(tuple(self.frequencies_hz), 1.0)
        # The sum is periodic in period_s (every line is a harmonic): render one period, tile.
        n_period = round(self.period_s * rate)
        if abs(n_period - self.period_s * rate) > 1e-6:
            raise ParameterError(
                owner,
                "period_s",
                self.period_s,
                f"must be a whole number of samples at {rate:g} Hz (period_s * rate_hz is "
                f"{self.period_s * rate:g})",
            )
        one = lines(t[:n_period])
        one_deriv = lines.derivative(t[:n_period])
        scale = self.amplitude / float(np.max(np.abs(one)))
        reps = -(-t.size // n_period)
        values = scale * np.tile(one, reps)[: t.size]
        deriv = scale * np.tile(one_deriv, reps)[: t.size]
        return Excitation(t, values, deriv, rate, self)


@dataclass(frozen=True, kw_only=True)
class RandomSpec(Validated):
    """Band-limited Gaussian noise: white noise through a zero-phase Butterworth band-pass.

    Synthesised in the frequency domain, so the record is periodic in its length (no start or
    end transient, exact derivative).

    Attributes
    ----------
    rms
        Root-mean-square value of the rendered signal (signal unit).
    max_frequency_hz
        Upper −3 dB edge of the band (Hz).
    min_frequency_hz
        Lower edge (Hz); 0 for a low-pass.
    duration_s
        Length (s).
    seed
        Seed of the random generator (same seed, same signal).
    filter_order
        Butterworth order of each edge (applied forwards and backwards).
    """

    rms: float = si("rms value (signal unit)")
    max_frequency_hz: float = si("upper band edge (Hz)", default=20.0)
    min_frequency_hz: float = si("lower band edge (Hz)", NonNegative(), default=0.0)
    duration_s: float = si("duration (s)", default=80.0)
    seed: int = si("random seed (-)", IntRange(0, 2**63 - 1), default=0)
    filter_order: int = si("Butterworth order (-)", IntRange(1, 10), default=4)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.max_frequency_hz <= self.min_frequency_hz:
            raise ParameterError(
                type(self).__name__,
                "max_frequency_hz",
                self.max_frequency_hz,
                f"must exceed min_frequency_hz ({self.min_frequency_hz:g} Hz)",
            )

    def _magnitude_squared(self, f: FloatArray) -> FloatArray:
        """|H(f)|² of the analogue Butterworth low-pass (and high-pass) edges."""
        n = 2 * self.filter_order
        mag2 = 1.0 / (1.0 + (f / self.max_frequency_hz) ** n)
        if self.min_frequency_hz > 0.0:
            # high-pass |H|² = (f/f_l)^n / (1 + (f/f_l)^n), written without overflow at f → 0
            r = (f / self.min_frequency_hz) ** n
            mag2 = mag2 * r / (1.0 + r)
        return np.asarray(mag2)

    def samples(self, rate_hz: float) -> Excitation:
        """Render at ``rate_hz`` (Hz), which must exceed twice ``max_frequency_hz``."""
        owner = type(self).__name__
        rate = _check_rate(owner, rate_hz, self.max_frequency_hz)
        t = _time(owner, self.duration_s, rate)
        rng = np.random.default_rng(self.seed)
        # Gaussian noise synthesised in the frequency domain: independent complex Gaussian
        # coefficients shaped by the Butterworth's squared magnitude (the response of the
        # filter run forwards and backwards, zero phase). The record is one period of a
        # stationary Gaussian process, so its spectral derivative is exact.
        freqs = np.asarray(np.fft.rfftfreq(t.size, 1.0 / rate), dtype=float)
        gauss = rng.standard_normal(freqs.size) + 1j * rng.standard_normal(freqs.size)
        coeffs = np.asarray(gauss * self._magnitude_squared(freqs), dtype=complex)
        coeffs[0] = 0.0
        if t.size % 2 == 0:
            coeffs[-1] = coeffs[-1].real
        raw = np.fft.irfft(coeffs, n=t.size)
        scale = self.rms / float(np.sqrt(np.mean(raw**2)))
        shaped = np.asarray(scale * raw, dtype=float)
        deriv = np.asarray(scale * np.fft.irfft(coeffs * (2j * np.pi * freqs), n=t.size), float)
        return Excitation(t, shaped, deriv, rate, self)
