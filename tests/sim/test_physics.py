"""Physics of the simulator: energy, equilibria, backlash and quantisation, step size, drive loop."""

import dataclasses
import math

import numpy as np
import pytest

from kneesea.model.params import GRAVITY_M_S2, LegParams, paper_control_loop, paper_sea
from kneesea.model.signals import ChirpSpec
from kneesea.sim import (
    FixedOutput,
    FreeLeg,
    OrthosisPlant,
    SimOptions,
    SimulationDivergedError,
    VelocityLoopModel,
)
from kneesea.sim.baseline import pi_torque_loop
from kneesea.sim.programs import MotorPositionControl, PowerOff, TorqueControl, VelocityCommand
from kneesea.sim.scenario import Scenario, simulate
from kneesea.sim.signals import Steps

SEA = paper_sea(3)
LOOP = paper_control_loop()


def _leg_energy(r, leg, k, backlash):
    d = r.deflection_rad
    dz = np.where(d > backlash, d - backlash, np.where(d < -backlash, d + backlash, 0.0))
    mgd = leg.mass_kg * GRAVITY_M_S2 * leg.com_distance_m
    return (
        0.5 * leg.inertia_about_knee_kg_m2 * r.output_velocity_rad_s**2
        + 0.5 * k * dz**2
        + mgd * (1.0 - np.cos(r.output_angle_rad))
    )


@pytest.mark.parametrize("backlash", [False, True])
def test_energy_conserved_with_motor_locked(backlash):
    """Friction off, joint undamped, worm wheel locked: spring + leg + gravity energy is
    conserved to the integrator's (first-order) accuracy: halving the step halves the drift."""
    leg = LegParams.from_anthropometry(70.0, 1.75, joint_damping_nm_s_per_rad=0.0)
    drift = []
    for h in (1e-3, 5e-4):
        opts = dataclasses.replace(
            SimOptions.linear(), motor_locked=True, backlash=backlash, max_step_s=h
        )
        sc = Scenario(
            sea=SEA,
            loop=LOOP,
            load=FreeLeg(leg=leg, initial_angle_rad=0.4),
            program=PowerOff(),
            duration_s=5.0,
            options=opts,
        )
        r = simulate(sc)
        assert np.all(r.motor_angle_rad == r.motor_angle_rad[0])  # locked
        e = _leg_energy(
            r, leg, SEA.spring.model_stiffness_nm_per_rad, SEA.gear.backlash_rad * backlash
        )
        drift.append(np.max(np.abs(e - e[0])) / e[0])
    assert drift[0] < 2e-3
    assert drift[1] == pytest.approx(drift[0] / 2, rel=0.1)


def test_energy_exact_for_the_linearised_pendulum():
    """Without the sin() remainder (shank hanging horizontal: gravity is a constant torque
    ... here: tiny swing), the step is exact and the energy error is round-off."""
    leg = LegParams.from_anthropometry(70.0, 1.75, joint_damping_nm_s_per_rad=0.0)
    opts = dataclasses.replace(SimOptions.linear(), motor_locked=True)
    sc = Scenario(
        sea=SEA,
        loop=LOOP,
        load=FreeLeg(leg=leg, initial_angle_rad=1e-4),
        program=PowerOff(),
        duration_s=5.0,
        options=opts,
    )
    r = simulate(sc)
    k = SEA.spring.model_stiffness_nm_per_rad
    mgd = leg.mass_kg * GRAVITY_M_S2 * leg.com_distance_m
    e = (
        0.5 * leg.inertia_about_knee_kg_m2 * r.output_velocity_rad_s**2
        + 0.5 * k * r.deflection_rad**2
        + 0.5 * mgd * r.output_angle_rad**2
    )
    # sin(θ) − θ ≈ θ³/6 ~ 1e-13 of the torque at 1e-4 rad
    assert np.max(np.abs(e - e[0])) / e[0] < 1e-7


def test_free_leg_power_off_settles_at_gravity_equilibrium():
    """Power off, friction and efficiency off: nothing holds the spring, so the leg settles
    hanging down (θ = hang angle) with the spring relaxed; the heavy motor side (J_eq, B_eq)
    decays with τ ≈ B_eq (1/k_s + 1/(m g d)) ≈ 6 s."""
    leg = LegParams.from_anthropometry(70.0, 1.75)
    for hang in (0.0, 0.3):
        sc = Scenario(
            sea=SEA,
            loop=LOOP,
            load=FreeLeg(leg=leg, initial_angle_rad=0.5, hang_angle_rad=hang),
            program=PowerOff(),
            duration_s=80.0,
            options=SimOptions.linear(),
        )
        r = simulate(sc)
        assert r.output_angle_rad[-1] == pytest.approx(hang, abs=1e-4)
        assert abs(r.torque_spring_nm[-1]) < 1e-3
        assert np.all(r.current_a == 0.0)


def test_free_leg_power_off_worm_gear_holds_gravity():
    """With efficiency 0.55 the back-drive efficiency is 2 − 1/η ≈ 0.18: the gear holds a spring
    torque up to F_c/(1 − g_half) ≈ 5 N m; the leg (10.9 N m at horizontal) stops where gravity
    equals the spring torque it can hold."""
    leg = LegParams.from_anthropometry(70.0, 1.75)
    sc = Scenario(
        sea=SEA,
        loop=LOOP,
        load=FreeLeg(leg=leg, initial_angle_rad=0.5),
        program=PowerOff(),
        duration_s=20.0,
    )
    r = simulate(sc)
    theta, tau = r.output_angle_rad[-1], r.torque_spring_nm[-1]
    assert 0.1 < theta < 0.5
    assert tau == pytest.approx(leg.max_gravity_torque_nm * math.sin(theta), rel=0.01)
    assert abs(r.output_velocity_rad_s[-1]) < 1e-4
    eta = SEA.gear.efficiency
    hold = (SEA.gear.coulomb_friction_nm + SEA.motor.coulomb_friction_nm * 150) / (
        1 - 0.5 * (1 / eta - (2 - 1 / eta))
    )
    assert tau <= hold


@pytest.mark.parametrize("linear", [True, False])
def test_free_leg_zero_torque_mode_settles_hanging(linear):
    """Zero-torque mode (PI torque loop, τ_d = 0): the SEA follows the leg, which swings down
    and settles at θ = 0 with (near) zero spring torque; with every nonlinearity on, within
    the backlash and a count of the output encoder."""
    leg = LegParams.from_anthropometry(70.0, 1.75)
    opts = SimOptions.linear() if linear else SimOptions()
    sc = Scenario(
        sea=SEA,
        loop=LOOP,
        load=FreeLeg(leg=leg, initial_angle_rad=0.5),
        program=TorqueControl(torque_loop=pi_torque_loop(SEA, LOOP)),
        duration_s=20.0,
        options=opts,
    )
    r = simulate(sc)
    tail = slice(-400, None)
    count = 2 * math.pi / 2000
    assert np.max(np.abs(r.output_angle_rad[tail])) < (1e-5 if linear else count)
    assert np.max(np.abs(r.torque_spring_nm[tail])) < (1e-3 if linear else 0.35)


def test_backlash_and_spring_characterisation_fig7():
    """Section 3.1 on the simulator: worm-wheel steps of 0.14° held against the torque sensor.
    The true torque is zero inside ±0.0044 rad; regression lines beyond 0.01 rad recover the
    Table 2 stiffnesses and the backlash, as the paper's Fig. 7 does."""
    step = math.radians(0.14)
    ref = Steps.loading_unloading(step, n_up=14, step_s=1.0)
    prog = MotorPositionControl(wheel_angle_reference=ref, gain_per_s=20.0)
    sc = Scenario(
        sea=SEA,
        loop=LOOP,
        load=FixedOutput(),
        program=prog,
        duration_s=ref.duration_s,
        options=dataclasses.replace(SimOptions(), quantisation=False),
    )
    r = simulate(sc)
    settled = np.mod(r.time_s, 1.0) > 0.8
    d, tau = r.deflection_measured_rad[settled], r.torque_spring_nm[settled]
    b = SEA.gear.backlash_rad
    assert np.all(tau[np.abs(d) < b - 1e-6] == 0.0)
    comp, ext = d > 0.01, d < -0.01
    kc, cc = np.polyfit(d[comp], tau[comp], 1)
    ke, ce = np.polyfit(d[ext], tau[ext], 1)
    assert kc == pytest.approx(SEA.spring.stiffness_compression_nm_per_rad, rel=1e-3)
    assert ke == pytest.approx(SEA.spring.stiffness_extension_nm_per_rad, rel=1e-3)
    assert -cc / kc == pytest.approx(b, rel=1e-2)
    assert ce / ke == pytest.approx(b, rel=1e-2)


def test_quantisation_visible_in_measured_signals():
    sc = Scenario(
        sea=SEA,
        loop=LOOP,
        load=FixedOutput(),
        program=VelocityCommand(motor_velocity_reference=0.3),
        duration_s=1.0,
    )
    r = simulate(sc)
    res_m = 2 * math.pi / 4096 / 150
    # the measured deflection lives on the motor encoder's lattice (output fixed at count 0)
    lattice = r.deflection_measured_rad / res_m
    np.testing.assert_allclose(lattice, np.round(lattice), atol=1e-9)
    err = r.deflection_measured_rad - r.deflection_rad
    assert 0 < np.max(np.abs(err)) <= res_m
    off = simulate(
        dataclasses.replace(sc, options=dataclasses.replace(sc.options, quantisation=False))
    )
    np.testing.assert_allclose(off.deflection_measured_rad, off.deflection_rad, atol=1e-15)


def _chirp_torque(opts, duration=20.0):
    sc = Scenario(
        sea=SEA,
        loop=LOOP,
        load=FixedOutput(),
        program=TorqueControl(
            torque_loop=pi_torque_loop(SEA, LOOP),
            torque_reference=ChirpSpec(
                amplitude=5.0, peak_frequency_hz=20.0, period_s=20.0, repeats=1
            ),
        ),
        duration_s=duration,
        options=opts,
    )
    return simulate(sc).torque_spring_nm


def test_halving_the_step_does_not_change_the_results():
    """Linear: exact discretisation, identical to round-off. Every nonlinearity on (peak
    current clamp, quantisation off — a count flip is a discrete event, and so is an I²t
    decision): the 5 N m chirp's torque changes by < 0.1 N m max and < 0.01 N m rms
    (0.2 % of the amplitude) from 1 ms to 0.5 ms, and less again to 0.25 ms."""
    lin = [
        _chirp_torque(dataclasses.replace(SimOptions.linear(), max_step_s=h)) for h in (1e-3, 5e-4)
    ]
    np.testing.assert_allclose(lin[0], lin[1], atol=1e-10)
    base = dataclasses.replace(SimOptions(), quantisation=False, current_limit_model="peak")
    runs = [_chirp_torque(dataclasses.replace(base, max_step_s=h)) for h in (1e-3, 5e-4, 2.5e-4)]
    d1, d2 = runs[0] - runs[1], runs[1] - runs[2]
    assert np.max(np.abs(d1)) < 0.1
    assert np.sqrt(np.mean(d1**2)) < 0.01
    assert np.sqrt(np.mean(d2**2)) < np.sqrt(np.mean(d1**2))


@pytest.mark.parametrize(("rate_hz", "stable"), [(8000.0, False), (9000.0, True)])
def test_sampled_velocity_loop_stability_boundary(rate_hz, stable):
    """A PI sampled at T with Table 3's gains: the proportional loop's discrete pole is
    1 − K T with K = k_t k_p N²/J_eq ≈ 17 089 1/s, stable only for T < 2/K, i.e. above
    ≈ 8.5 kHz (the EPOS's documented speed loop runs at 1 kHz: K T ≈ 17)."""
    sea = dataclasses.replace(
        SEA, velocity_loop=dataclasses.replace(SEA.velocity_loop, rate_hz=rate_hz)
    )
    k = 0.03 * 11.9 * 150**2 / sea.equivalent_inertia_kg_m2
    assert (k / rate_hz < 2) == stable
    opts = dataclasses.replace(
        SimOptions.linear(), velocity_loop=VelocityLoopModel.SAMPLED, max_step_s=1 / rate_hz
    )
    plant = OrthosisPlant(sea, FixedOutput(), options=opts)
    plant.set_power_enabled(True)
    plant.set_velocity_setpoint(1.0)
    if stable:
        plant.advance(0.05)
        assert plant.readout().motor_velocity_rad_s == pytest.approx(1.0, abs=0.02)
    else:
        with pytest.raises(SimulationDivergedError, match="worm-wheel velocity"):
            plant.advance(0.5)


def test_sampled_loop_at_1khz_diverges_in_a_scenario():
    opts = dataclasses.replace(SimOptions(), velocity_loop=VelocityLoopModel.SAMPLED)
    sc = Scenario(
        sea=SEA,
        loop=LOOP,
        load=FixedOutput(),
        program=VelocityCommand(motor_velocity_reference=1.0),
        duration_s=2.0,
        options=dataclasses.replace(opts, current_limit=False, voltage_limit=False),
    )
    with pytest.raises(SimulationDivergedError) as err:
        simulate(sc)
    assert err.value.time_s < 0.1
    # with the current limit the divergence is bounded: a bang-bang limit cycle in which
    # the held ±10 A swings the motor by ± a T/2 each drive period, a = N² k_t I / J_eq
    r = simulate(dataclasses.replace(sc, options=opts))
    assert np.mean(r.current_limited_fraction[50:]) > 0.9
    a = 150**2 * 0.03 * 10.0 / SEA.equivalent_inertia_kg_m2
    swing = 0.5 * np.ptp(r.motor_velocity_rad_s[50:])
    assert swing == pytest.approx(a * 1e-3 / 2, rel=0.1)


def test_current_limit_caps_large_torque_bandwidth():
    """At 10 A the wheel can accelerate J_eq θ̈ ≤ N k_t I (≈ 45 N m) minus the spring torque:
    a 5 N m sine at f needs J_eq (2πf)² τ/k_s, which reaches the limit near
    f = sqrt(N k_t I k_s / (J_eq τ))/2π ≈ 7 Hz — so the saturated fraction rises sharply there."""
    n_kt_i = 150 * 0.03 * 10.0
    f_lim = math.sqrt(n_kt_i * 105.0 / (SEA.equivalent_inertia_kg_m2 * 5.0)) / (2 * math.pi)
    assert 6.5 < f_lim < 7.5
    from kneesea.sim.signals import Sine

    frac = {}
    for f in (3.0, 12.0):
        sc = Scenario(
            sea=SEA,
            loop=LOOP,
            load=FixedOutput(),
            program=TorqueControl(
                torque_loop=pi_torque_loop(SEA, LOOP),
                torque_reference=Sine(amplitude=5.0, frequency_hz=f),
            ),
            duration_s=3.0,
            options=SimOptions().with_only("current_limit"),
        )
        frac[f] = float(np.mean(simulate(sc).current_limited_fraction[200:]))
    assert frac[3.0] < 0.3 < frac[12.0]
