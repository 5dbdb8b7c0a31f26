"""The torque loop's controller interface (four inputs), its error form, and the tables the
compiled kernel runs: the kernel and TorqueLoop.step give the same numbers bit for bit."""

import dataclasses
import math

import numpy as np
import pytest

from kneesea.control.lti import DiscreteStateSpace, step_flat
from kneesea.control.torque_estimation import (
    BacklashCompensatedSpring,
    LinearSpring,
    PiecewiseLinear,
)
from kneesea.control.torque_loop import CONTROLLER_INPUTS, TorqueLoop, error_form
from kneesea.model.params import paper_control_loop, paper_sea
from kneesea.model.signals import ChirpSpec
from kneesea.sim.baseline import linear_closed_loop, pi_torque_controller, pi_torque_loop
from kneesea.sim.loads import FixedOutput
from kneesea.sim.programs import TorqueControl
from kneesea.sim.scenario import Scenario, simulate

SEA = paper_sea(3)
LOOP = paper_control_loop()
EST = BacklashCompensatedSpring.from_stiffness(103.0, 106.0, backlash_rad=0.0044)


def test_error_form_matrices_and_inputs():
    k = pi_torque_controller(SEA, LOOP)
    g = error_form(k)
    assert CONTROLLER_INPUTS == (
        "torque_reference_nm",
        "torque_filtered_nm",
        "load_angle_rad",
        "wheel_angle_rad",
    )
    np.testing.assert_array_equal(g.b, np.hstack([k.b, -k.b, np.zeros((1, 2))]))
    np.testing.assert_array_equal(g.d, np.hstack([k.d, -k.d, np.zeros((1, 2))]))
    np.testing.assert_array_equal(g.a, k.a)
    with pytest.raises(ValueError, match="must be SISO"):
        error_form(g)


def test_torque_loop_refuses_a_siso_controller_and_recovers_k():
    k = pi_torque_controller(SEA, LOOP)
    with pytest.raises(ValueError, match="from_error_controller"):
        TorqueLoop(k, EST, 150.0, 800.0)
    tl = TorqueLoop.from_error_controller(k, EST, 150.0, 800.0)
    ke = tl.error_controller()
    assert ke is not None
    np.testing.assert_array_equal(ke.b, k.b)
    np.testing.assert_array_equal(ke.d, k.d)
    general = dataclasses.replace(
        tl,
        controller=dataclasses.replace(
            tl.controller, d=tl.controller.d + np.array([[0, 0, 0, 1.0]])
        ),
    )
    assert general.error_controller() is None


def test_error_form_steps_bit_for_bit_as_the_pi_it_came_from():
    """x⁺ = x + T e, u = k_p e + k_i x in plain arithmetic: the four-input step is the same
    float, not a round-off away."""
    k = pi_torque_controller(SEA, LOOP)
    kp, ki, dt = float(k.d[0, 0]), float(k.c[0, 0]), float(k.b[0, 0])
    tl = TorqueLoop.from_error_controller(k, LinearSpring(stiffness_nm_per_rad=105.0), 150.0, 1e9)
    state = tl.initial_state()
    x = 0.0
    rng = np.random.default_rng(1)
    for _ in range(200):
        tau_d, th_m, th_l = (float(v) for v in rng.normal(size=3))
        state, out = tl.step(state, tau_d, th_m, th_l)
        e = tau_d - 105.0 * (th_m / 150.0 - th_l)
        assert out.error_nm == e
        assert out.motor_velocity_command_rad_s == kp * e + ki * x
        x = x + dt * e
        assert state.controller == (x,)


def test_step_flat_is_the_state_space_step():
    rng = np.random.default_rng(2)
    a, b, c, d = (
        rng.normal(size=(3, 3)),
        rng.normal(size=(3, 4)),
        rng.normal(size=(1, 3)),
        rng.normal(size=(1, 4)),
    )
    sys = DiscreteStateSpace(0.3 * a, b, c, d, 0.005)
    f = sys.flat()
    x = rng.normal(size=3)
    u = rng.normal(size=4)
    xn = [0.0] * 3
    y = step_flat(f.a, f.b, f.c, f.d, tuple(x), tuple(u), xn)
    x_ref, y_ref = sys.step(x, u)
    np.testing.assert_allclose(xn, x_ref, rtol=1e-14)
    assert y == pytest.approx(float(y_ref[0]), rel=1e-14)
    with pytest.raises(ValueError, match="one output"):
        DiscreteStateSpace(a, b, np.vstack([c, c]), np.vstack([d, d]), 0.005).flat()


@pytest.mark.parametrize(
    "est",
    [LinearSpring(stiffness_nm_per_rad=105.0), EST],
    ids=["linear", "backlash-compensated"],
)
def test_estimator_tables_are_the_closed_forms(est):
    """Fig. 7(d): the regression lines beyond ±δ_k, lines through the origin within; the
    scalar and the vectorised evaluations are the same floats."""
    k = 0.01
    d = np.array([-0.05, -k, math.nextafter(-k, 1.0), -0.004, -0.0, 0.0, 0.004, k, 0.05])
    if isinstance(est, LinearSpring):
        ref = 105.0 * d
    else:
        kc, cc = est.compression_slope_nm_per_rad, est.compression_offset_nm
        ke, ce = est.extension_slope_nm_per_rad, est.extension_offset_nm
        ref = np.where(
            d >= k,
            kc * d + cc,
            np.where(
                d <= -k,
                ke * d + ce,
                np.where(d >= 0, d * ((kc * k + cc) / k), d * (-(-ke * k + ce) / k)),
            ),
        )
    scalar = np.array([est.torque(float(v)) for v in d])
    np.testing.assert_array_equal(scalar, ref)
    np.testing.assert_array_equal(est.torque(d), ref)
    assert math.isnan(est.torque(math.nan))


def _chirp(tl):
    return Scenario(
        sea=SEA,
        loop=LOOP,
        load=FixedOutput(),
        program=TorqueControl(
            torque_loop=tl,
            torque_reference=ChirpSpec(
                amplitude=4.0, peak_frequency_hz=20.0, period_s=3.0, repeats=1
            ),
        ),
        duration_s=3.0,
        seed=5,
    )


def _replay(tl, r):
    state = tl.initial_state()
    cmd = np.empty(len(r))
    for k in range(len(r)):
        th_m = r.motor_counts[k] * 2 * math.pi / SEA.motor_encoder.counts_per_rev
        th_l = r.output_counts[k] * 2 * math.pi / SEA.output_encoder.counts_per_rev
        state, out = tl.step(state, r.torque_reference_nm[k], th_m, th_l)
        cmd[k] = out.motor_velocity_command_rad_s
    return cmd


def test_kernel_runs_a_general_four_input_controller():
    """A controller that also feeds back the worm-wheel and load angles (not an error form)
    runs in the kernel exactly as TorqueLoop.step runs it: no second implementation."""
    base = pi_torque_loop(SEA, LOOP, estimator=EST)
    c = base.controller
    d = c.d + np.array([[0.0, 0.1 * c.d[0, 1], 30.0, -50.0]])
    b = c.b + np.array([[0.0, 0.0, 0.001, 0.0]])
    tl = dataclasses.replace(base, controller=dataclasses.replace(c, b=b, d=d))
    assert tl.error_controller() is None
    r = simulate(_chirp(tl))
    np.testing.assert_array_equal(_replay(tl, r), r.motor_velocity_command_rad_s)
    assert np.ptp(r.motor_velocity_command_rad_s) > 50


def test_linear_closed_loop_of_a_general_controller():
    """The general path of the linear analysis agrees with the error form when the angle
    inputs vanish (a 1e-300 θ_ww gain only switches the path)."""
    tl = pi_torque_loop(SEA, LOOP, estimator=LinearSpring(stiffness_nm_per_rad=105.0))
    ref = linear_closed_loop(SEA, LOOP, tl)
    c = tl.controller

    def with_kw(kw):
        ctl = dataclasses.replace(c, d=c.d + np.array([[0.0, 0.0, 0.0, -kw]]))
        return dataclasses.replace(tl, controller=ctl)

    same = linear_closed_loop(SEA, LOOP, with_kw(1e-300))
    f = np.array([0.5, 5.0, 20.0])
    np.testing.assert_allclose(same.frequency_response(f), ref.frequency_response(f), rtol=1e-8)
    assert same.bandwidth_hz == pytest.approx(ref.bandwidth_hz, rel=1e-6)
    assert same.is_stable


@dataclasses.dataclass(frozen=True)
class _TwoSlopeSpring:
    """A new torque estimator, written only here: stiffer in compression, no backlash. Its
    table is all the engines need (the one edit of issue 10 item 3)."""

    extension_nm_per_rad: float
    compression_nm_per_rad: float

    def table(self) -> PiecewiseLinear:
        return PiecewiseLinear(
            (-math.inf, 0.0), (self.extension_nm_per_rad, self.compression_nm_per_rad), (0.0, 0.0)
        )

    def torque(self, deflection: float) -> float:
        return self.table().torque(deflection)


def test_a_new_estimator_is_one_class_and_runs_in_both_engines():
    est = _TwoSlopeSpring(90.0, 120.0)
    assert est.torque(-0.01) == -0.9 and est.torque(0.01) == 1.2
    tl = pi_torque_loop(SEA, LOOP, estimator=est)
    r = simulate(_chirp(tl))
    np.testing.assert_array_equal(_replay(tl, r), r.motor_velocity_command_rad_s)
    d = r.deflection_measured_rad
    assert d.min() < 0 < d.max()  # both segments were used
    np.testing.assert_array_equal(
        r.torque_measured_nm, np.where(d >= 0, 120.0 * d + 0.0, 90.0 * d + 0.0)
    )
