"""Time signals for the simulator: references and human inputs as constants, arrays or callables.

A *signal* is one of

* a number (constant in time);
* a 1-D array sampled at a known rate — in a :class:`~kneesea.sim.scenario.Scenario` a plain
  array is sampled at the controller rate; elsewhere wrap it in :class:`SampledSignal`;
  between samples it is interpolated linearly, after its end it holds its last value;
* a callable ``f(t_s: ndarray) -> ndarray`` evaluated at the times needed. For a scenario
  that must be pickled (process pools) use a module-level function or one of the frozen
  callables: :class:`Sine` and :class:`Steps` here, the chirp and multisine of
  :mod:`kneesea.model.signals` (:class:`~kneesea.model.signals.ChirpSpec`,
  :class:`~kneesea.model.signals.Multisine`), which the identification renders too.

Examples
--------
>>> import numpy as np
>>> s = Sine(amplitude=2.0, frequency_hz=1.0)
>>> np.round(s(np.array([0.0, 0.25])), 6)
array([0., 2.])
>>> from kneesea.model.signals import ChirpSpec
>>> c = ChirpSpec.paper(amplitude=5.0)
>>> c.duration_s, c.peak_frequency_hz
(80.0, 20.0)
>>> sample_signal(SampledSignal(np.array([0.0, 1.0]), rate_hz=10.0), np.array([0.05, 1.0]), "x")
array([0.5, 1. ])
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kneesea.model.params import si
from kneesea.model.validation import Finite, NonNegative, Positive, Validated

__all__ = [
    "SampledSignal",
    "Signal",
    "Sine",
    "Steps",
    "sample_signal",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class SampledSignal:
    """A signal given by samples at a fixed rate (linear interpolation, last value held).

    Attributes
    ----------
    values
        Samples, 1-D, finite.
    rate_hz
        Sampling rate (Hz), > 0; sample k is at time k / rate_hz.
    """

    values: FloatArray
    rate_hz: float

    def __post_init__(self) -> None:
        v = np.array(self.values, dtype=float).reshape(-1)
        if v.size == 0:
            raise ValueError("SampledSignal.values is empty")
        bad = ~np.isfinite(v)
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(f"SampledSignal.values[{k}] = {float(v[k])!r} is not finite")
        v.setflags(write=False)
        object.__setattr__(self, "values", v)
        Positive().check("SampledSignal", "rate_hz", self.rate_hz)

    def __call__(self, t_s: FloatArray) -> FloatArray:
        # the grid k × (1/rate), the instants of Scenario.sample_times: at them the samples
        # come back exactly, so both engines read the same reference values
        grid = np.arange(self.values.size) * (1.0 / self.rate_hz)
        return np.interp(np.asarray(t_s, dtype=float), grid, self.values)


Signal = float | int | np.ndarray | SampledSignal | Callable[[FloatArray], FloatArray]
"""A number, an array (at the controller rate in a scenario), a SampledSignal or a callable."""


def sample_signal(
    signal: Signal, times_s: FloatArray, field_name: str, array_rate_hz: float | None = None
) -> FloatArray:
    """Evaluate ``signal`` at ``times_s``; NaN or infinite values raise naming ``field_name``.

    Parameters
    ----------
    signal
        The signal.
    times_s
        Times (s), 1-D.
    field_name
        Name used in error messages (e.g. ``"program.torque_reference"``).
    array_rate_hz
        Rate at which a plain array is sampled; ``None``: plain arrays are refused.
    """
    t = np.asarray(times_s, dtype=float)
    if isinstance(signal, bool):
        raise ValueError(f"{field_name} = {signal!r} is not a signal")
    if isinstance(signal, (int, float, np.floating, np.integer)):
        out = np.full(t.shape, float(signal))
    elif isinstance(signal, SampledSignal):
        out = signal(t)
    elif isinstance(signal, np.ndarray):
        if array_rate_hz is None:
            raise ValueError(
                f"{field_name}: a plain array needs a known rate here; wrap it in "
                "SampledSignal(values, rate_hz)"
            )
        arr = np.asarray(signal, dtype=float).reshape(-1)
        if arr.size == 0:
            raise ValueError(f"{field_name} is an empty array")
        needed = int(np.floor(float(t[-1]) * array_rate_hz + 1e-9)) + 1 if t.size else 0
        if arr.size < needed:
            raise ValueError(
                f"{field_name} has {arr.size} samples; {needed} are needed at "
                f"{array_rate_hz:g} Hz for {needed / array_rate_hz:g} s"
            )
        bad = ~np.isfinite(arr)
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(f"{field_name}[{k}] = {float(arr[k])!r} is not finite")
        grid = np.arange(arr.size) * (1.0 / array_rate_hz)
        out = np.interp(t, grid, arr)
    elif callable(signal):
        out = np.asarray(signal(t), dtype=float)
        if out.shape != t.shape:
            out = np.broadcast_to(out, t.shape).astype(float)
    else:
        raise ValueError(f"{field_name} = {signal!r} is not a number, array or callable")
    bad = ~np.isfinite(out)
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(f"{field_name} is {float(out[k])!r} at t = {t[k]:g} s; must be finite")
    return np.ascontiguousarray(out, dtype=float)


@dataclass(frozen=True, kw_only=True)
class Sine(Validated):
    """offset + amplitude · sin(2π f t + phase): a picklable callable signal."""

    amplitude: float = si("amplitude (signal unit)", Finite())
    frequency_hz: float = si("frequency (Hz)", NonNegative())
    offset: float = si("offset (signal unit)", Finite(), default=0.0)
    phase_rad: float = si("phase (rad)", Finite(), default=0.0)

    def __call__(self, t_s: FloatArray) -> FloatArray:
        t = np.asarray(t_s, dtype=float)
        return self.offset + self.amplitude * np.sin(
            2.0 * np.pi * self.frequency_hz * t + self.phase_rad
        )


@dataclass(frozen=True, eq=False)
class Steps:
    """A staircase: ``levels[k]`` from ``k · step_s`` on (the last level is held).

    Used for the spring characterisation (section 3.1): worm-wheel position steps of 0.14°
    held 10 s each, loading then unloading.
    """

    levels: FloatArray
    step_s: float

    def __post_init__(self) -> None:
        v = np.array(self.levels, dtype=float).reshape(-1)
        if v.size == 0 or not np.all(np.isfinite(v)):
            raise ValueError("Steps.levels must be a non-empty array of finite numbers")
        v.setflags(write=False)
        object.__setattr__(self, "levels", v)
        Positive().check("Steps", "step_s", self.step_s)

    @classmethod
    def loading_unloading(cls, step_rad: float, n_up: int, step_s: float) -> Steps:
        """0, s, 2s … n s, … 0, −s … −n s, … 0: loading and unloading in both directions."""
        up = np.arange(0, n_up + 1) * step_rad
        seq = np.concatenate([up, up[-2::-1], -up[1:], -up[-2::-1]])
        return cls(np.asarray(seq, dtype=np.float64), step_s)

    @property
    def duration_s(self) -> float:
        """Time until the last level starts plus one step (s)."""
        return self.levels.size * self.step_s

    def __call__(self, t_s: FloatArray) -> FloatArray:
        k = np.floor(np.asarray(t_s, dtype=float) / self.step_s + 1e-9).astype(int)
        return self.levels[np.clip(k, 0, self.levels.size - 1)]
