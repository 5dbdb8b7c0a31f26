"""One chirp and one multisine for the simulator and the identification (kneesea.model.signals).

Both former implementations are written out here as references: the simulator's callable
chirp and multisine (``kneesea.sim.signals.Chirp``/``Multisine`` until issue 10) must come out
bit for bit, at the simulator's call site (a callable reference in a scenario) and at the
identification's (``samples``).
"""

from __future__ import annotations

import functools
import pickle

import numpy as np
import pytest

from kneesea.model.params import paper_control_loop, paper_sea
from kneesea.model.signals import ChirpShape, ChirpSpec, Multisine, MultisineSpec
from kneesea.model.validation import ParameterError
from kneesea.sim import FixedOutput, SimOptions
from kneesea.sim.baseline import pi_torque_loop
from kneesea.sim.programs import TorqueControl
from kneesea.sim.scenario import Scenario, simulate


def _former_sim_chirp(
    t: np.ndarray, amplitude: float, f_max_hz: float, sweep_s: float, repeats: int
) -> np.ndarray:
    """The simulator's chirp as it was: 0 → f_max → 0 in sweep_s, repeated, 0 after."""
    half = 0.5 * sweep_s
    k = f_max_hz / half
    n = np.floor(t / sweep_s)
    tau = t - n * sweep_s
    sweep_phase = k * half**2
    up = 0.5 * k * tau**2
    down = sweep_phase - 0.5 * k * (sweep_s - tau) ** 2
    cycles = n * sweep_phase + np.where(tau < half, up, down)
    out = amplitude * np.sin(2.0 * np.pi * cycles)
    return np.where(t < sweep_s * repeats, out, 0.0)


def _former_sim_multisine(t: np.ndarray, freqs: tuple[float, ...], amplitude: float) -> np.ndarray:
    k = np.arange(1, len(freqs) + 1, dtype=float)
    phases = -np.pi * k * (k - 1.0) / k.size
    out = np.zeros(t.shape)
    for f, ph in zip(freqs, phases, strict=True):
        out += np.cos(2.0 * np.pi * f * t + ph)
    return amplitude * out


@pytest.mark.parametrize(
    ("amplitude", "f_max", "sweep", "repeats", "dt"),
    [(5.0, 20.0, 20.0, 4, 1 / 200), (5.0, 20.0, 4.0, 1, 1 / 200), (0.5, 13.0, 7.3, 3, 1e-3)],
)
def test_chirp_is_the_former_simulator_chirp_bit_for_bit(amplitude, f_max, sweep, repeats, dt):
    spec = ChirpSpec(amplitude=amplitude, peak_frequency_hz=f_max, period_s=sweep, repeats=repeats)
    t = np.arange(0.0, sweep * repeats + 5.0, dt)  # past the end: 0
    got, want = spec(t), _former_sim_chirp(t, amplitude, f_max, sweep, repeats)
    assert np.array_equal(got.view(np.uint64), want.view(np.uint64))
    assert np.all(got[t >= spec.duration_s] == 0.0)


def test_chirp_samples_are_the_callable_at_the_sample_times() -> None:
    for spec in (
        ChirpSpec.paper(),
        ChirpSpec(
            amplitude=2.0,
            start_frequency_hz=1.0,
            peak_frequency_hz=15.0,
            period_s=7.0,
            repeats=3,
            shape=ChirpShape.UP,
            offset=0.3,
        ),
    ):
        x = spec.samples(200.0)
        assert np.array_equal(spec(x.time_s), x.values)
        assert spec(np.array([-1.0, spec.duration_s]))[1] == spec.offset


def test_chirp_as_a_scenario_reference_drives_the_former_run() -> None:
    """The simulator's call site: a scenario with the spec as its torque reference runs the
    same trajectory, bit for bit, as with the former chirp."""
    spec = ChirpSpec(amplitude=5.0, peak_frequency_hz=20.0, period_s=2.0, repeats=1)
    former = functools.partial(
        _former_sim_chirp, amplitude=5.0, f_max_hz=20.0, sweep_s=2.0, repeats=1
    )
    loop = paper_control_loop()
    runs = []
    for reference in (spec, former):
        sc = Scenario(
            sea=paper_sea(3),
            loop=loop,
            load=FixedOutput(),
            program=TorqueControl(
                torque_loop=pi_torque_loop(paper_sea(3), loop), torque_reference=reference
            ),
            duration_s=2.5,
            options=SimOptions.linear(),
        )
        runs.append(simulate(sc).torque_spring_nm)
    assert np.array_equal(runs[0], runs[1]) and np.ptp(runs[0]) > 1.0
    assert pickle.loads(pickle.dumps(spec)) == spec


def test_multisine_is_the_former_simulator_multisine_with_its_derivative() -> None:
    freqs = (0.5, 1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 14.0, 17.0, 20.0)
    m = Multisine(freqs, 20.0)
    t = np.arange(0.0, 6.0, 1e-4)
    assert np.array_equal(m(t), _former_sim_multisine(t, freqs, 20.0))
    # Central differences err by (ωh)²/6 ≈ 3e-5 of each line at 20 Hz and h = 1e-4 s.
    np.testing.assert_allclose(
        np.gradient(m(t), t)[1:-1], m.derivative(t)[1:-1], atol=1e-4 * np.abs(m.derivative(t)).max()
    )
    with pytest.raises(ParameterError, match=r"Multisine\.frequencies_hz"):
        Multisine((1.0, -2.0), 1.0)


def test_multisine_spec_renders_the_multisine_of_its_harmonics_scaled_to_its_peak() -> None:
    """The identification's call site: one period of Multisine(harmonics), scaled, tiled."""
    spec = MultisineSpec(
        amplitude=2.0, min_frequency_hz=0.1, max_frequency_hz=20.0, period_s=10.0, repeats=3
    )
    x = spec.samples(200.0)
    n = 2000
    one = Multisine(tuple(spec.frequencies_hz), 1.0)(x.time_s[:n])
    scale = 2.0 / np.abs(one).max()
    assert np.array_equal(x.values, np.tile(scale * one, 3))
    assert np.abs(x.values).max() == pytest.approx(2.0, rel=1e-15)
