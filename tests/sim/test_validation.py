"""The simulator against the linear model: eq. (13) and the sampled torque loop.

With every nonlinearity off (``SimOptions.linear()``) the plant is eq. (13) exactly, so

* the response from the desired motor velocity to the torque is G(s) of eq. (14), and the
  response from the load angle to the torque is −Z(s), within 0.5 dB and 5° up to 20 Hz
  (the issue's criterion); measured with a fast PC loop (10 kHz) so that the zero-order hold
  of the set-point does not matter, and at 200 Hz against the ZOH-discretised G exactly;
* the whole closed torque loop at 200 Hz is the sampled-data system of
  :func:`kneesea.sim.baseline.linear_closed_loop` at the sample instants.
"""

import dataclasses

import numpy as np
import pytest

import control
from kneesea.model.params import ControlLoopParams, paper_control_loop, paper_sea
from kneesea.model.sea import sea_model
from kneesea.model.signals import Multisine
from kneesea.sim.baseline import linear_closed_loop, pi_torque_loop
from kneesea.sim.frf import sine_fit_response
from kneesea.sim.loads import FixedOutput, OperatorDriven
from kneesea.sim.options import SimOptions
from kneesea.sim.programs import TorqueControl, VelocityCommand
from kneesea.sim.scenario import Scenario, simulate

FREQS = (0.5, 1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 14.0, 17.0, 20.0)
SETTLE_S = 2.0
WINDOW_S = 4.0


def _window(r):
    t = r.time_s
    return t >= SETTLE_S


def _db_deg(measured, model):
    ratio = measured / model
    return 20 * np.log10(np.abs(ratio)), np.degrees(np.angle(ratio))


@pytest.mark.parametrize("spring", [1, 3])
def test_motor_velocity_to_torque_matches_eq14(spring):
    sea = paper_sea(spring)
    loop = ControlLoopParams(
        rate_hz=10_000.0, torque_filter_cutoff_hz=50.0, torque_filter_order=2, delay_samples=0
    )
    sc = Scenario(
        sea=sea,
        loop=loop,
        load=FixedOutput(),
        program=VelocityCommand(motor_velocity_reference=Multisine(FREQS, 20.0)),
        duration_s=SETTLE_S + WINDOW_S,
        options=SimOptions.linear(),
    )
    r = simulate(sc)
    w = _window(r)
    h = sine_fit_response(
        r.time_s[w], r.motor_velocity_setpoint_rad_s[w], r.torque_spring_nm[w], FREQS
    )
    g = sea_model(sea).motor_velocity_to_torque
    model = np.array([complex(g(2j * np.pi * f)) for f in FREQS])
    db, deg = _db_deg(h, model)
    assert np.max(np.abs(db)) < 0.5
    assert np.max(np.abs(deg)) < 5.0
    # in fact far tighter: the ZOH of a 10 kHz set-point costs < 0.4° at 20 Hz
    assert np.max(np.abs(db)) < 0.01
    assert np.max(np.abs(deg)) < 0.5


def test_motor_velocity_to_torque_at_200hz_is_the_zoh_discretisation():
    sea, loop = paper_sea(3), dataclasses.replace(paper_control_loop(), delay_samples=0)
    sc = Scenario(
        sea=sea,
        loop=loop,
        load=FixedOutput(),
        program=VelocityCommand(motor_velocity_reference=Multisine(FREQS, 20.0)),
        duration_s=SETTLE_S + WINDOW_S,
        options=SimOptions.linear(),
    )
    r = simulate(sc)
    w = _window(r)
    h = sine_fit_response(
        r.time_s[w], r.motor_velocity_setpoint_rad_s[w], r.torque_spring_nm[w], FREQS
    )
    gd = control.sample_system(control.ss(sea_model(sea).motor_velocity_to_torque), 0.005)
    model = np.array([complex(gd(np.exp(2j * np.pi * f * 0.005))) for f in FREQS])
    db, deg = _db_deg(h, model)
    # residual: the slow velocity-loop mode (−0.11 rad/s) against the fit's quadratic drift
    assert np.max(np.abs(db)) < 1e-3
    assert np.max(np.abs(deg)) < 1e-2


@pytest.mark.parametrize("spring", [1, 3])
def test_load_angle_to_torque_matches_eq13(spring):
    sea, loop = paper_sea(spring), paper_control_loop()
    sc = Scenario(
        sea=sea,
        loop=loop,
        load=OperatorDriven(trajectory=Multisine(FREQS, 0.02)),
        program=VelocityCommand(motor_velocity_reference=0.0),
        duration_s=SETTLE_S + WINDOW_S,
        options=SimOptions.linear(),
    )
    r = simulate(sc)
    w = _window(r)
    h = sine_fit_response(r.time_s[w], r.output_angle_rad[w], r.torque_spring_nm[w], FREQS)
    mz = sea_model(sea).load_angle_to_torque
    model = np.array([complex(mz(2j * np.pi * f)) for f in FREQS])
    db, deg = _db_deg(h, model)
    assert np.max(np.abs(db)) < 0.5
    assert np.max(np.abs(deg)) < 5.0
    assert np.max(np.abs(db)) < 0.01  # the FOH of the prescribed angle at the fine step
    assert np.max(np.abs(deg)) < 0.1


def test_closed_torque_loop_is_the_sampled_data_system():
    """Simulated τ_l/τ_d at 200 Hz with delay and filter = linear_closed_loop, to 1e-6."""
    sea, loop = paper_sea(3), paper_control_loop()
    tl = pi_torque_loop(sea, loop)
    sc = Scenario(
        sea=sea,
        loop=loop,
        load=FixedOutput(),
        program=TorqueControl(torque_loop=tl, torque_reference=Multisine(FREQS, 0.5)),
        duration_s=SETTLE_S + WINDOW_S,
        options=SimOptions.linear(),
    )
    r = simulate(sc)
    w = _window(r)
    h = sine_fit_response(r.time_s[w], r.torque_reference_nm[w], r.torque_spring_nm[w], FREQS)
    cl = linear_closed_loop(sea, loop, tl)
    model = cl.frequency_response(np.array(FREQS))
    db, deg = _db_deg(h, model)
    assert np.max(np.abs(db)) < 1e-4
    assert np.max(np.abs(deg)) < 1e-3
