"""Discrete LTI core, Butterworth filter, backlash-compensated torque, impedance law."""

import numpy as np
import pytest
from scipy import signal

from kneesea.control.filters import butterworth_lowpass
from kneesea.control.impedance import ImpedanceLaw
from kneesea.control.lti import DiscreteStateSpace, series
from kneesea.control.torque_estimation import BacklashCompensatedSpring, deflection_rad
from kneesea.units import VelocityUnitReading, rad_s_to_rpm, rpm_to_rad_s


def test_butterworth_matches_scipy_lfilter():
    f = butterworth_lowpass(50.0, 200.0, 2)
    b, a = signal.butter(2, 50.0, fs=200.0)
    u = np.random.default_rng(0).normal(size=400)
    np.testing.assert_allclose(f.simulate(u)[:, 0], signal.lfilter(b, a, u), atol=1e-12)
    assert f.is_stable()


def test_step_is_pure():
    f = butterworth_lowpass(20.0, 200.0, 2)
    x = f.initial_state()
    x_copy = x.copy()
    f.step(x, [1.0])
    np.testing.assert_array_equal(x, x_copy)


def test_steady_state_and_series():
    f = butterworth_lowpass(20.0, 200.0, 2)
    xs = f.steady_state([2.0])
    x1, y = f.step(xs, [2.0])
    np.testing.assert_allclose(x1, xs, atol=1e-12)
    assert y[0] == pytest.approx(2.0)
    gain = DiscreteStateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[3.0]], f.dt)
    s = series(f, gain)
    assert abs(s.frequency_response([0.0])[0, 0, 0]) == pytest.approx(3.0)


def test_bad_matrices():
    with pytest.raises(ValueError, match="do not conform"):
        DiscreteStateSpace(np.eye(2), np.ones((3, 1)), np.ones((1, 2)), np.zeros((1, 1)), 0.01)
    with pytest.raises(ValueError, match="non-finite"):
        DiscreteStateSpace(np.eye(1) * np.nan, [[1.0]], [[1.0]], [[0.0]], 0.01)
    with pytest.raises(ValueError, match="cutoff_hz"):
        butterworth_lowpass(120.0, 200.0)


def test_backlash_compensation_is_continuous_and_monotone():
    est = BacklashCompensatedSpring.from_stiffness(82.0, 85.0, backlash_rad=0.0044)
    d = np.linspace(-0.05, 0.05, 20001)
    t = est.torque(d)
    assert np.all(np.diff(t) > 0)
    assert est.torque(0.0) == 0.0
    # Continuous at the knees: both sides agree within one grid step of slope.
    for k in (0.01, -0.01):
        assert est.torque(k + 1e-12) == pytest.approx(est.torque(k - 1e-12), abs=1e-8)
    # Beyond the knee: on the regression line through the backlash edge.
    assert est.torque(0.03) == pytest.approx(85.0 * (0.03 - 0.0044))
    assert est.torque(-0.03) == pytest.approx(82.0 * (-0.03 + 0.0044))
    with pytest.raises(ValueError, match="larger than the backlash"):
        BacklashCompensatedSpring.from_stiffness(82.0, 85.0, backlash_rad=0.02)


def test_deflection_and_units():
    assert deflection_rad(150.0 * 0.1, 0.05, 150.0) == pytest.approx(0.05)
    assert rad_s_to_rpm(rpm_to_rad_s(1234.0)) == pytest.approx(1234.0)
    assert VelocityUnitReading.AS_DESIGNED.to_drive_rpm(2 * np.pi) == pytest.approx(60.0)
    assert VelocityUnitReading.AS_BUILT.to_drive_rpm(2 * np.pi) == pytest.approx(2 * np.pi)
    assert VelocityUnitReading("as-built") is VelocityUnitReading.AS_BUILT


def test_impedance_law_validation():
    with pytest.raises(ValueError, match="stiffness_nm_per_rad"):
        ImpedanceLaw(stiffness_nm_per_rad=-1.0, damping_nm_s_per_rad=0.0)


def test_torque_loop_proportional_controller():
    from kneesea.control.filters import velocity_filter
    from kneesea.control.torque_estimation import LinearSpring
    from kneesea.control.torque_loop import TorqueLoop

    k = DiscreteStateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[10.0]], 0.005)
    loop = TorqueLoop.from_error_controller(
        k, LinearSpring(stiffness_nm_per_rad=100.0), 150.0, 50.0
    )
    st = loop.initial_state()
    st, out = loop.step(st, 2.0, motor_angle_rad=150 * 0.01, output_angle_rad=0.0)
    assert out.torque_measured_nm == pytest.approx(1.0)
    assert out.error_nm == pytest.approx(1.0)
    assert out.motor_velocity_command_rad_s == pytest.approx(10.0)
    st, out = loop.step(st, 100.0, 0.0, 0.0)
    assert out.saturated and out.motor_velocity_command_rad_s == 50.0
    v = velocity_filter(20.0, 200.0)
    assert v.is_stable()
