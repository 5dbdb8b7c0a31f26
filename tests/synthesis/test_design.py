"""Properties of the paper, sampled and PI designs (session fixtures in conftest.py)."""

import math

import numpy as np
import pytest

import control
from kneesea.model.params import paper_control_loop
from kneesea.synthesis import (
    DesignKind,
    ExogenousInputs,
    MarginTargets,
    analyse_continuous,
    analyse_sampled,
    synthesize,
)
from kneesea.synthesis.norms import frequency_response, hinf_norm
from kneesea.synthesis.plots import sensitivity_bounds
from kneesea.synthesis.weights import PAPER_GAMMA, GainReading, Table4Reading
from kneesea.units import VelocityUnitReading

SPRINGS = (1, 2, 3)


@pytest.mark.parametrize("spring", SPRINGS)
def test_paper_closed_loop_stable_and_within_gamma(paper_designs, spring):
    d = paper_designs[spring]
    cl = d.closed_loop
    assert np.max(np.linalg.eigvals(cl.A).real) < 0
    # ‖T_zw‖∞ three ways, none of them the synthesis: SLICOT AB13DD, Hamiltonian, dense sweep.
    om = np.logspace(-4, 7, 20000)
    sweep = np.linalg.norm(frequency_response(cl, om), ord=2, axis=(1, 2)).max()
    assert sweep <= d.gamma
    assert hinf_norm(cl) <= d.gamma * (1 + 1e-9)
    assert control.norm(cl, p="inf") <= d.gamma * (1 + 1e-6)
    assert d.mixed_sensitivity.gamma_optimal <= d.gamma <= 1.02 * d.mixed_sensitivity.gamma_optimal


@pytest.mark.parametrize("spring", SPRINGS)
def test_fig13_curves_lie_under_their_bounds(paper_designs, sampled_designs, spring):
    for d in (paper_designs[spring], sampled_designs[spring]):
        b = sensitivity_bounds(d, np.logspace(-3, 5.9, 20000) if not d.is_discrete else None)
        assert np.all(b.sensitivity <= b.sensitivity_bound)
        assert np.all(b.control_sensitivity <= b.control_bound)
        # the tight form: the weighted stack with the paper's two inputs is below γ
        assert np.all(b.weighted_norm <= b.gamma * (1 + 1e-9))


def test_gamma_is_the_same_controller_problem_for_both_input_sets():
    one = synthesize(3, inputs=ExogenousInputs.REFERENCE)
    two = synthesize(3, inputs=ExogenousInputs.REFERENCE_AND_DISTURBANCE)
    g1, g2 = one.mixed_sensitivity.gamma_optimal, two.mixed_sensitivity.gamma_optimal
    assert g2 == pytest.approx(math.sqrt(2) * g1, rel=1e-6)


def test_no_straightforward_reading_gives_the_papers_gamma():
    """The paper's 0.137 is not reproduced (docs/synthesis.md): every reading misses it by >2 %."""
    for gains in GainReading:
        for inputs in ExogenousInputs:
            d = synthesize(1, reading=Table4Reading(gains=gains), inputs=inputs)
            assert abs(d.mixed_sensitivity.gamma_optimal / PAPER_GAMMA - 1) > 0.02


def test_gamma_falls_with_spring_stiffness(paper_designs):
    g = [paper_designs[s].mixed_sensitivity.gamma_optimal for s in SPRINGS]
    assert g[0] > g[1] > g[2]


@pytest.mark.parametrize("spring", SPRINGS)
def test_published_design_is_unstable_when_sampled_as_designed(paper_designs, spring):
    res = analyse_sampled(paper_designs[spring], paper_control_loop())
    assert not res.stable
    assert res.max_pole_magnitude > 1.1
    assert -10.0 < res.gain_margin_db < -5.0  # "about −7 dB"
    assert res.bandwidth_hz is None  # an unstable loop has no frequency response
    cont = analyse_continuous(paper_designs[spring])
    assert cont.stable and 50.0 < cont.bandwidth_hz < 70.0  # "near 60 Hz"


@pytest.mark.parametrize(("spring", "paper_hz"), [(1, 6.8), (2, 8.5), (3, 9.6)])
def test_as_built_hypothesis_lands_near_the_measured_bandwidth(paper_designs, spring, paper_hz):
    res = analyse_sampled(paper_designs[spring], paper_control_loop(VelocityUnitReading.AS_BUILT))
    assert res.stable
    assert res.gain_margin_db > 6.0 and res.phase_margin_deg > 45.0
    assert res.bandwidth_hz == pytest.approx(paper_hz, rel=0.30)


def test_as_built_bandwidth_grows_with_stiffness_as_measured(paper_designs):
    loop = paper_control_loop(VelocityUnitReading.AS_BUILT)
    bw = [analyse_sampled(paper_designs[s], loop).bandwidth_hz for s in SPRINGS]
    assert bw[0] < bw[1] < bw[2]


@pytest.mark.parametrize("spring", SPRINGS)
def test_sampled_design_meets_its_targets(sampled_designs, spring):
    d = sampled_designs[spring]
    assert d.kind is DesignKind.SAMPLED and d.is_discrete
    assert d.sample_time_s == pytest.approx(0.005)
    res = analyse_sampled(d)
    assert MarginTargets().met_by(res)
    assert res.stable and res.max_pole_magnitude < 1.0
    ms = d.mixed_sensitivity
    assert 0.01 <= ms.bandwidth_scale < 1.0
    # the same weights structure: only the two bandwidths moved, by the same factor
    assert ms.weights.performance.bandwidth_rad_s == pytest.approx(600.0 * ms.bandwidth_scale)
    assert ms.weights.control.bandwidth_rad_s == pytest.approx(600.0 * ms.bandwidth_scale)
    assert ms.weights.performance.peak_sensitivity == pytest.approx(10 ** (29 / 20))
    # it is stable on the as-built drive too (the loop gain only falls)
    assert analyse_sampled(d, paper_control_loop(VelocityUnitReading.AS_BUILT)).stable
    assert analyse_continuous(d) is None  # exists only in discrete time


@pytest.mark.parametrize("spring", SPRINGS)
def test_sampled_design_without_reduction_satisfies_its_gamma(spring):
    from kneesea.synthesis import synthesize_sampled

    d = synthesize_sampled(spring, reduce=False, scales=(0.25,))
    cl = d.closed_loop
    assert np.max(np.linalg.eigvals(cl.A).real) < 0
    assert hinf_norm(cl) <= d.gamma * (1 + 1e-9)


@pytest.mark.parametrize("spring", SPRINGS)
def test_pi_meets_the_same_targets_and_binds_one(pi_designs, spring):
    d = pi_designs[spring]
    assert d.gamma is None and d.closed_loop is None and d.order == 1
    res = analyse_sampled(d)
    t = MarginTargets()
    assert t.met_by(res)
    # the largest gain meeting the targets: one of them is (nearly) active
    assert (
        min(res.phase_margin_deg - t.phase_margin_deg, res.gain_margin_db - t.gain_margin_db) < 0.5
    )
    wi = d.pi.integral_rad_s2_per_nm / d.pi.proportional_rad_s_per_nm
    from kneesea.synthesis.baselines import plant_midband_gain

    wc = d.pi.proportional_rad_s_per_nm * plant_midband_gain(d.plant_params)
    assert wi == pytest.approx(wc / 5)


def test_a_sampled_design_cannot_run_at_another_rate(sampled_designs):
    with pytest.raises(ValueError, match="redesign it for that rate"):
        sampled_designs[3].discrete_controller(0.001)


def test_kneesea_run_refuses_a_sampled_design_file_at_another_rate(sampled_designs, tmp_path):
    """A sampled H∞ design saved for 200 Hz, run with ``--rate 1000``: refused in one line
    naming both rates and how to make one for 1 kHz, exit 2, before anything starts (it was
    an "internal error", exit 1)."""
    from typer.testing import CliRunner

    from kneesea.app.cli import build_app
    from kneesea.synthesis.io import save_design

    path = save_design(sampled_designs[3], tmp_path / "k200.json")
    log = tmp_path / "log"
    argv = ["run", "--rate", "1000", "--mode", "torque", "--design", str(path), "--log", str(log)]
    result = CliRunner().invoke(build_app(), argv)
    assert result.exit_code == 2, result.output
    (line,) = result.stderr.splitlines()
    assert line.startswith("error: --rate = 1000") and "is discrete at 200 Hz" in line
    assert line.endswith("(design it for this rate: kneesea synth --design sampled --rate 1000)")
    assert not log.exists()


def test_published_design_is_fragile_with_its_own_filter_even_unsampled(paper_designs):
    """Continuous loop with the analog 50 Hz Butterworth, no delay: barely stable."""
    from scipy import signal

    from kneesea.model.params import table3
    from kneesea.model.sea import sea_model
    from kneesea.synthesis.analysis import loop_margins

    for spring in SPRINGS:
        g = control.ss(sea_model(table3(spring)).motor_velocity_to_torque)
        b, a = signal.butter(2, 2 * np.pi * 50.0, analog=True)
        loop = g * paper_designs[spring].controller * control.ss(control.tf(b, a))
        closed = control.feedback(
            g * paper_designs[spring].controller, control.ss(control.tf(b, a))
        )
        assert np.max(closed.poles().real) < 0
        gm = min(abs(x) for _, x in loop_margins(loop).gain_margins)
        assert 0.0 < gm < 2.0
