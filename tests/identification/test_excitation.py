"""Excitation specs: the paper's chirp, Schroeder multisines, band-limited random signals."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import signal

from kneesea.identification import ChirpShape, ChirpSpec, MultisineSpec, RandomSpec
from kneesea.model.signals import schroeder_phases
from kneesea.model.validation import ParameterError

FS = 200.0


def test_paper_chirp_reading_of_in_20_s() -> None:
    """0 → 20 → 0 Hz in one 20 s period (10 s up, 10 s down), four periods: the paper's 80 s."""
    c = ChirpSpec.paper()
    assert (c.amplitude, c.start_frequency_hz, c.peak_frequency_hz) == (5.0, 0.0, 20.0)
    assert c.period_s == 20.0 and c.repeats == 4 and c.duration_s == 80.0
    assert c.sweep_duration_s == 10.0 and c.sweep_rate_hz_per_s == 2.0
    t = np.array([0.0, 2.5, 10.0, 17.5, 20.0, 30.0, 79.0])
    np.testing.assert_allclose(c.frequency_hz(t), [0.0, 5.0, 20.0, 5.0, 0.0, 20.0, 2.0])


def test_chirp_samples_amplitude_phase_continuity_and_derivative() -> None:
    c = ChirpSpec.paper()
    x = c.samples(FS)
    assert x.n_samples == 16000 and x.time_s[-1] == pytest.approx(80.0 - 1 / FS)
    assert np.max(np.abs(x.values)) == pytest.approx(5.0, abs=1e-3)
    assert x.rms == pytest.approx(5.0 / np.sqrt(2), rel=0.01)
    # Phase is continuous: the analytic derivative matches central differences everywhere,
    # including the turn-around at 10 s and the period boundaries at 20, 40, 60 s. (Rendered
    # at 20 kHz, where central differences err by (ωT)²/6 ≈ 7e-6 at 20 Hz.)
    fine = c.samples(20_000.0)
    err = np.abs(np.gradient(fine.values, 1.0 / 20_000.0) - fine.derivative)[1:-1]
    assert np.max(err) < 1e-4 * 5.0 * 2 * np.pi * 20.0
    # Instantaneous frequency from zero crossings follows the law.
    crossings = np.flatnonzero(np.diff(np.signbit(fine.values)))
    tc = fine.time_s[crossings]
    mid = 0.5 * (tc[1:] + tc[:-1])
    f_est = 0.5 / np.diff(tc)
    sel = (mid > 1.0) & (mid < 79.0)
    np.testing.assert_allclose(f_est[sel], c.frequency_hz(mid[sel]), atol=0.05)


def test_chirp_energy_is_in_the_swept_band() -> None:
    x = ChirpSpec.paper().samples(FS).values
    f, p = signal.welch(x, fs=FS, nperseg=1024)
    inband = p[(f > 0.5) & (f < 19.5)]
    assert np.max(inband) / np.min(inband) < 10.0  # roughly flat: linear sweep, equal dwell
    assert np.sum(p[f > 22.0]) < 1e-3 * np.sum(p)


def test_up_only_chirp_and_offset() -> None:
    c = ChirpSpec(
        amplitude=1.0,
        peak_frequency_hz=10.0,
        period_s=5.0,
        repeats=2,
        shape=ChirpShape.UP,
        offset=0.5,
    )
    np.testing.assert_allclose(c.frequency_hz([0.0, 2.5, 4.99, 5.0]), [0, 5, 9.98, 0])
    x = c.samples(100.0)
    assert x.values.mean() == pytest.approx(0.5, abs=0.05)
    assert ChirpSpec(amplitude=1.0, shape="up").shape is ChirpShape.UP  # type: ignore[arg-type]


def test_chirp_validation_names_field_and_rule() -> None:
    with pytest.raises(ParameterError, match=r"ChirpSpec.amplitude = -1.0 .* > 0"):
        ChirpSpec(amplitude=-1.0)
    with pytest.raises(ParameterError, match=r"ChirpSpec.peak_frequency_hz = 2.0 .* exceed"):
        ChirpSpec(amplitude=1.0, start_frequency_hz=3.0, peak_frequency_hz=2.0)
    with pytest.raises(ParameterError, match=r"ChirpSpec.rate_hz = 30.0 .* twice"):
        ChirpSpec.paper().samples(30.0)
    with pytest.raises(ParameterError, match=r"ChirpSpec.shape = 'sideways'"):
        ChirpSpec(amplitude=1.0, shape="sideways")  # type: ignore[arg-type]
    with pytest.raises(dataclasses.FrozenInstanceError):
        ChirpSpec.paper().amplitude = 2.0  # type: ignore[misc]


def test_schroeder_multisine_low_crest_factor_lines_only_at_harmonics() -> None:
    spec = MultisineSpec(
        amplitude=2.0, min_frequency_hz=0.1, max_frequency_hz=20.0, period_s=10.0, repeats=3
    )
    assert spec.harmonics[0] == 1 and spec.harmonics[-1] == 200
    x = spec.samples(FS)
    assert np.max(np.abs(x.values)) == pytest.approx(2.0)
    crest = np.max(np.abs(x.values)) / x.rms
    # Zero phases would give sqrt(2 K) = 20; Schroeder's gives about 1.5–2.
    assert crest < 2.0
    n = round(spec.period_s * FS)
    np.testing.assert_allclose(x.values[:n], x.values[n : 2 * n], atol=1e-9)  # periodic
    spectrum = np.abs(np.fft.rfft(x.values[:n]))
    lines = np.zeros(spectrum.size, dtype=bool)
    lines[spec.harmonics] = True
    assert np.max(spectrum[~lines]) < 1e-9 * np.max(spectrum)
    # Equal amplitudes on every line.
    assert np.ptp(spectrum[lines]) < 1e-6 * np.max(spectrum)
    fine = spec.samples(4_000.0)  # central differences err by (ωT)²/6 ≈ 1.6e-4 at 20 Hz
    np.testing.assert_allclose(
        np.gradient(fine.values, 1 / 4_000.0)[1:-1],
        fine.derivative[1:-1],
        atol=1e-3 * np.max(np.abs(fine.derivative)),
    )


def test_multisine_validation() -> None:
    assert schroeder_phases(3).tolist() == pytest.approx([0.0, -2 * np.pi / 3, -2 * np.pi])
    with pytest.raises(ParameterError, match=r"puts no harmonic"):
        MultisineSpec(amplitude=1.0, min_frequency_hz=0.11, max_frequency_hz=0.19, period_s=5.0)
    with pytest.raises(ParameterError, match=r"whole number of samples"):
        MultisineSpec(amplitude=1.0, period_s=10.001).samples(FS)


def test_random_band_limited_rms_seeded() -> None:
    spec = RandomSpec(rms=0.1, max_frequency_hz=5.0, duration_s=200.0, seed=3)
    x = spec.samples(FS)
    assert x.rms == pytest.approx(0.1, rel=1e-12)
    assert abs(x.values.mean()) < 1e-12
    f, p = signal.welch(x.values, fs=FS, nperseg=2048)
    assert np.sum(p[f > 10.0]) < 1e-4 * np.sum(p)
    np.testing.assert_array_equal(spec.samples(FS).values, x.values)
    other = dataclasses.replace(spec, seed=4).samples(FS).values
    assert np.corrcoef(other, x.values)[0, 1] < 0.1
    # Periodic synthesis: the spectral derivative is exact, even across the ends of the record.
    wrapped = np.concatenate([x.values[-1:], x.values, x.values[:1]])
    central = (wrapped[2:] - wrapped[:-2]) * FS / 2
    # Central differences err by (ωT)²/6 ≈ 0.4 % at the 5 Hz band edge.
    np.testing.assert_allclose(central, x.derivative, atol=0.01 * np.max(np.abs(x.derivative)))
    band = RandomSpec(rms=1.0, min_frequency_hz=2.0, max_frequency_hz=6.0, duration_s=200.0)
    f, p = signal.welch(band.samples(FS).values, fs=FS, nperseg=2048)
    assert np.sum(p[f < 0.5]) < 1e-3 * np.sum(p)
    with pytest.raises(ParameterError, match=r"RandomSpec.max_frequency_hz"):
        RandomSpec(rms=1.0, min_frequency_hz=6.0, max_frequency_hz=5.0)
