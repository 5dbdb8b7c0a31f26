"""The 4-input controllers and their sampled loop: closed forms, and agreement with the
error-form analysis where both apply."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from kneesea.control.filters import velocity_filter
from kneesea.control.lti import DiscreteStateSpace
from kneesea.model.params import paper_control_loop, table3
from kneesea.model.sea import sea_model
from kneesea.synthesis.analysis import (
    MarginTargets,
    UnstableDesignError,
    analyse_sampled_controller,
)
from kneesea.synthesis.baselines import tune_pi
from kneesea.synthesis.controllers import (
    ControllerKind,
    cascade_controller,
    dob_controller,
    from_design,
    require_stable,
    tune_cascade,
    tune_dob,
)
from kneesea.synthesis.general_loop import (
    PortImpedance,
    analyse_general,
    error_form,
    port_impedance,
    z_width,
)
from kneesea.units import VelocityUnitReading

P3 = table3(3)
LOOP = paper_control_loop()
LOOP_1K = dataclasses.replace(LOOP, rate_hz=1000.0)


def _z(f_hz: np.ndarray, dt: float) -> np.ndarray:
    return np.exp(2j * np.pi * f_hz * dt)


@pytest.fixture(scope="module")
def pi3():
    return tune_pi(3)


@pytest.mark.parametrize("variant", list(VelocityUnitReading))
def test_error_form_pi_has_the_error_form_loop(variant, pi3):
    d = pi3
    lin = analyse_sampled_controller(d.controller, P3, LOOP, variant)
    k = d.controller
    k4 = error_form(DiscreteStateSpace(k.A, k.B, k.C, k.D, float(k.dt)))
    gen = analyse_general(k4, P3, LOOP, variant)
    assert gen.stable == lin.stable
    assert gen.max_pole_magnitude == pytest.approx(lin.max_pole_magnitude, abs=1e-9)
    assert gen.phase_margin_deg == pytest.approx(lin.phase_margin_deg, abs=1e-6)
    assert gen.gain_margin_db == pytest.approx(lin.gain_margin_db, abs=1e-6)
    assert gen.peak_sensitivity_db == pytest.approx(lin.peak_sensitivity_db, abs=1e-6)
    if lin.bandwidth_hz is None:
        assert gen.bandwidth_hz is None
    else:
        assert gen.bandwidth_hz == pytest.approx(lin.bandwidth_hz, rel=1e-6)


def test_dob_is_its_formula():
    kp, fq = 30.0, 10.0
    k = dob_controller(P3, LOOP, kp_rad_s_per_nm=kp, q_cutoff_hz=fq)
    f = np.array([0.3, 2.0, 15.0, 60.0])
    dt = LOOP.sample_time_s
    z = _z(f, dt)
    a = math.exp(-2 * math.pi * fq * dt)
    q = ((1 - a) / (1 - a / z)) ** 2
    ks = P3.spring_stiffness_nm_per_rad
    p_inv = (1 - 1 / z) / (ks / P3.gear_ratio * dt)
    inner = 1 / (1 - q * z ** -(LOOP.delay_samples + 1))
    want = np.stack([kp * inner, -kp * inner, inner * q * p_inv * ks, -inner * q * p_inv * ks], 1)
    np.testing.assert_allclose(k.frequency_response(f)[:, 0, :], want, rtol=1e-8)


def test_cascade_is_its_formula():
    kd, ki, fv = 80.0, 16.0, 20.0
    k = cascade_controller(
        P3, LOOP, deflection_gain_rad_s_per_rad=kd, integral_gain_rad_s=ki, velocity_cutoff_hz=fv
    )
    f = np.array([0.3, 2.0, 15.0])
    dt = LOOP.sample_time_s
    z = _z(f, dt)
    n, ks = P3.gear_ratio, P3.spring_stiffness_nm_per_rad
    integ = dt / (z - 1)
    v = velocity_filter(fv, LOOP.rate_hz).frequency_response(f)[:, 0, 0]
    want = np.stack(
        [
            n * kd * (1 + ki * integ) / ks,
            -n * kd * ki * integ / ks,
            n * (v + kd),
            -n * kd * np.ones_like(z),
        ],
        1,
    )
    np.testing.assert_allclose(k.frequency_response(f)[:, 0, :], want, rtol=1e-10)


@pytest.mark.parametrize("loop", [LOOP, LOOP_1K], ids=["200Hz", "1kHz"])
@pytest.mark.parametrize("tune", [tune_dob, tune_cascade])
def test_each_rule_meets_the_margins_at_both_rates(tune, loop):
    c = tune(3, loop=loop, iterations=6)  # a coarser bisection: the rule's guarantee holds
    assert c.controller.n_inputs == 4 and c.controller.n_outputs == 1
    assert c.controller.dt == pytest.approx(loop.sample_time_s)
    assert MarginTargets().met_by(c.analysis)
    assert c.analysis.bandwidth_hz is not None and c.analysis.bandwidth_hz > 1.0
    assert require_stable(c) is c.analysis


def test_a_controller_unstable_with_the_drive_reading_is_refused():
    built = dataclasses.replace(LOOP, velocity_unit=VelocityUnitReading.AS_BUILT)
    c = tune_cascade(
        3, loop=built, iterations=6
    )  # compensates 2π/60: ~9.5 times too much gain as designed
    assert require_stable(c).stable
    with pytest.raises(UnstableDesignError, match="not stable in the sampled loop"):
        require_stable(c, VelocityUnitReading.AS_DESIGNED)


def test_from_design_wraps_the_pi(pi3):
    c = from_design(pi3, ControllerKind.PI)
    assert c.kind is ControllerKind.PI and c.analysis.stable
    assert c.gains["kp_rad_s_per_nm"] > 0


def test_port_of_a_zero_controller_is_the_actuators_output_impedance():
    zero = DiscreteStateSpace(
        np.zeros((0, 0)), np.zeros((0, 4)), np.zeros((1, 0)), np.zeros((1, 4)), LOOP.sample_time_s
    )
    port = port_impedance(zero, P3, LOOP, points=200)
    minus_z = sea_model(P3).load_angle_to_torque  # τ_l/θ_l with ω_m^d = 0
    w = 2j * np.pi * port.frequency_hz
    want = -np.array([complex(minus_z(x)) for x in w]) / w
    np.testing.assert_allclose(port.z0, want, rtol=1e-9)
    np.testing.assert_allclose(port.tz, 0.0, atol=0)
    assert not port.stable  # eq. (14)'s integrator: nothing holds the torque at zero
    assert z_width(dataclasses.replace(port, stable=True)) == math.inf
    assert np.all(port.z0.real >= -1e-12)


def test_z_width_is_the_closed_form_bound():
    f = np.array([1.0, 2.0, 3.0])
    port = PortImpedance(
        frequency_hz=f,
        z0=np.array([1.0, 2.0, 3.0]) + 0j,
        tz=np.array([0.1, -0.01, -0.02]) + 0j,
        stable=True,
    )
    assert z_width(port) == pytest.approx(min(2.0 / 0.01, 3.0 / 0.02))
    k = z_width(port)
    assert port.real_part(k).min() == pytest.approx(0.0, abs=1e-12)
    assert port.real_part(1.01 * k).min() < 0
    active = dataclasses.replace(port, z0=np.array([-0.1, 2.0, 3.0]) + 0j)
    assert z_width(active) == 0.0
    assert z_width(active, allowance_nm_s_per_rad=0.1) == pytest.approx(3.1 / 0.02)
    assert z_width(dataclasses.replace(port, stable=False)) == 0.0
