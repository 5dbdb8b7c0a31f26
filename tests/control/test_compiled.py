"""The compiled torque-loop cycle (kneesea.control.compiled) against the Python one it is
compiled from: the same numbers bit for bit, for the error form and a general four-input
controller, through the clamp, from any state."""

import math
import struct

import numpy as np

from kneesea.control.bumpless import torque_loop_state_at
from kneesea.control.compiled import TorqueLoopRunner, torque_loop_cycle_compiled
from kneesea.control.lti import DiscreteStateSpace
from kneesea.control.torque_estimation import BacklashCompensatedSpring
from kneesea.control.torque_loop import TorqueLoop
from kneesea.model.params import paper_control_loop, paper_sea
from kneesea.sim.baseline import pi_torque_controller

SEA = paper_sea(3)
EST = BacklashCompensatedSpring.from_stiffness(103.0, 106.0, backlash_rad=0.0044)
DT = 0.005


def _bits(values) -> list[bytes]:
    """The IEEE bit patterns (so −0.0 ≠ 0.0 and NaN = NaN)."""
    return [struct.pack("<d", float(v)) for v in values]


def _filter() -> DiscreteStateSpace:
    a = np.array([[0.6, -0.2], [0.1, 0.7]])
    return DiscreteStateSpace(a, [[0.3], [0.1]], [[0.4, 0.5]], [[0.1]], DT)


def _general_loop() -> TorqueLoop:
    rng = np.random.default_rng(3)
    a = 0.9 * np.linalg.qr(rng.normal(size=(5, 5)))[0]  # poles inside the unit circle
    k = DiscreteStateSpace(a, rng.normal(size=(5, 4)), rng.normal(size=(1, 5)), [[2, -2, 1, 3]], DT)
    return TorqueLoop(k, EST, 150.0, 60.0, torque_filter=_filter())


def _error_loop() -> TorqueLoop:
    k = pi_torque_controller(SEA, paper_control_loop())
    return TorqueLoop.from_error_controller(k, EST, 150.0, 800.0, torque_filter=_filter())


def _same_trajectory(loop: TorqueLoop, start) -> None:
    rng = np.random.default_rng(7)
    runner = TorqueLoopRunner(loop)
    runner.reset(start)
    state = start
    saturated = 0
    for _ in range(400):
        tau_d = float(rng.normal(0.0, 20.0))
        theta_m = float(rng.normal(0.0, 3.0))
        theta_l = float(rng.normal(0.0, 0.3))
        state, out = loop.step(state, tau_d, theta_m, theta_l)
        got = runner.step(tau_d, theta_m, theta_l)
        want = (
            out.motor_velocity_command_rad_s,
            out.unclamped_command_rad_s,
            out.torque_measured_nm,
            out.torque_filtered_nm,
            out.deflection_rad,
        )
        assert _bits(got) == _bits(want)
        assert _bits(runner.state.controller) == _bits(state.controller)
        assert _bits(runner.state.torque_filter) == _bits(state.torque_filter)
        saturated += out.saturated
    assert 0 < saturated < 400  # the clamp acted, and not always


def test_compiled_cycle_is_the_python_cycle_bit_for_bit_error_form():
    loop = _error_loop()
    _same_trajectory(loop, torque_loop_state_at(loop, 0.5, 0.002))


def test_compiled_cycle_is_the_python_cycle_bit_for_bit_four_inputs():
    loop = _general_loop()
    _same_trajectory(loop, torque_loop_state_at(loop, -0.3, 0.01))


def test_runner_state_round_trip_and_one_signature_for_ints_and_floats():
    loop = _general_loop()
    runner = TorqueLoopRunner(loop)
    start = loop.initial_state()
    assert runner.state == start
    runner.step(1, 2, 0)  # integers are taken as floats: no second compilation
    runner.step(np.float64(1.0), 2.0, 0.0)
    assert len(torque_loop_cycle_compiled.signatures) == 1
    moved = runner.state
    assert moved != start
    runner.reset(moved)
    a = runner.step(0.5, 0.1, 0.0)
    runner.reset(moved)
    assert runner.step(0.5, 0.1, 0.0) == a


def test_a_nan_reference_gives_a_nan_command_in_both():
    loop = _error_loop()
    runner = TorqueLoopRunner(loop)
    _, out = loop.step(loop.initial_state(), math.nan, 0.0, 0.0)
    got = runner.step(math.nan, 0.0, 0.0)
    assert math.isnan(got[0]) and math.isnan(out.motor_velocity_command_rad_s)
