"""PlantDrive: the hal.Drive over the simulated orthosis, on a simulated clock."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.linalg import expm

from kneesea.hal import Drive, DriveState
from kneesea.model.params import paper_control_loop, paper_sea
from kneesea.runtime.clock import SimulatedClock
from kneesea.sim import FixedOutput, PlantDrive, SimOptions
from kneesea.units import RAD_S_PER_RPM, VelocityUnitReading

PERIOD_NS = 5_000_000  # the paper's 200 Hz loop


def _drive(delay: int = 1, unit=VelocityUnitReading.AS_DESIGNED, options=None, seed=None):
    clock = SimulatedClock()
    loop = dataclasses.replace(paper_control_loop(), delay_samples=delay, velocity_unit=unit)
    opts = SimOptions.linear() if options is None else options
    drive = PlantDrive.build(paper_sea(3), FixedOutput(), loop, clock, options=opts, seed=seed)
    return drive, clock


def _closed_form(t_s: float, omega_d: float) -> tuple[float, float]:
    """Motor angle and velocity of eq. (12)-(13) with the output fixed, for a set-point step
    ω_d at t = 0 from rest: x = [θ_w, ω_w, z], exact solution by the augmented exponential."""
    sea = paper_sea(3)
    n = sea.gear.ratio
    kt = sea.motor.torque_constant_nm_per_a
    kp, ki = sea.velocity_loop.kp_a_s_per_rad, sea.velocity_loop.ki_a_per_rad
    j, b = sea.equivalent_inertia_kg_m2, sea.equivalent_damping_nm_s_per_rad
    k = sea.spring.model_stiffness_nm_per_rad
    m = np.zeros((4, 4))
    m[0, 1] = 1.0
    m[1, :3] = [-k / j, -(b + n * kt * kp * n) / j, n * kt * ki / j]
    m[1, 3] = n * kt * kp / j
    m[2, 1], m[2, 3] = -n, 1.0
    x = expm(m * t_s) @ np.array([0.0, 0.0, 0.0, omega_d])
    return n * x[0], n * x[1]


def test_is_a_drive():
    drive, _ = _drive()
    assert isinstance(drive, Drive)
    assert drive.read_feedback().state is DriveState.DISABLED


def test_constant_command_follows_the_closed_form_after_exactly_the_delay():
    for delay in (0, 1, 3):
        drive, clock = _drive(delay)
        drive.enable()
        drive.send_velocity(20.0)
        t_act = delay * PERIOD_NS
        # until the command acts nothing moves, not by a femtoradian
        clock.sleep_until_ns(t_act)
        drive.read_feedback()
        assert drive.readout.motor_angle_rad == 0.0
        assert drive.readout.motor_velocity_rad_s == 0.0
        for t_ns in (t_act + 500_000, t_act + 20_000_000, t_act + 200_000_000):
            clock.sleep_until_ns(t_ns)
            fb = drive.read_feedback()
            theta, omega = _closed_form((t_ns - t_act) * 1e-9, 20.0)
            assert drive.readout.motor_angle_rad == pytest.approx(theta, rel=1e-9, abs=1e-12)
            assert drive.readout.motor_velocity_rad_s == pytest.approx(omega, rel=1e-9)
            assert fb.timestamp_s == pytest.approx(t_ns * 1e-9, abs=1e-15)


def test_counts_are_whole_floor_counts_and_velocity_whole_rpm():
    drive, clock = _drive(0, options=SimOptions(), seed=7)
    drive.enable()
    drive.send_velocity(35.0)
    phase = np.random.default_rng(7).uniform(0.0, 1.0, size=2)[0]
    seen = set()
    for k in range(1, 60):
        clock.sleep_until_ns(k * PERIOD_NS)
        fb = drive.read_feedback()
        r = drive.readout
        assert isinstance(fb.motor_position_counts, int)
        assert fb.motor_position_counts == math.floor(
            r.motor_angle_rad * 4096 / (2 * math.pi) + phase
        )
        rpm = fb.motor_velocity_rad_s / RAD_S_PER_RPM
        assert rpm == pytest.approx(round(rpm), abs=1e-9)
        assert abs(fb.motor_velocity_rad_s - r.motor_velocity_rad_s) <= 0.5 * RAD_S_PER_RPM
        seen.add(fb.motor_position_counts)
    assert len(seen) > 50  # it moved through many counts


def test_as_built_reads_the_rad_s_number_as_rpm():
    built, clock_b = _drive(1, VelocityUnitReading.AS_BUILT)
    designed, clock_d = _drive(1)
    for d in (built, designed):
        d.enable()
    built.send_velocity(100.0)
    designed.send_velocity(100.0 * RAD_S_PER_RPM)
    assert built.setpoint_rad_s == 0.0  # the delay
    for clock in (clock_b, clock_d):
        clock.sleep_until_ns(40 * PERIOD_NS)
    assert built.read_feedback() == designed.read_feedback()
    assert built.setpoint_rad_s == pytest.approx(100.0 * RAD_S_PER_RPM, rel=1e-15)


def test_lock_step_split_reads_do_not_change_the_motion():
    """Reading often or rarely gives the same plant: time is integrated, not sampled."""
    a, clock_a = _drive(1, options=SimOptions())
    b, clock_b = _drive(1, options=SimOptions())
    for d in (a, b):
        d.enable()
        d.send_velocity(-40.0)
    for k in range(1, 41):
        clock_a.sleep_until_ns(k * PERIOD_NS)
        a.read_feedback()
    clock_b.sleep_until_ns(40 * PERIOD_NS)
    assert a.read_feedback() == b.read_feedback()


def test_disabled_ignores_commands_and_quick_stop_ramps_then_powers_off():
    drive, clock = _drive(0, options=SimOptions())
    drive.send_velocity(50.0)  # not enabled: ignored
    clock.sleep_until_ns(10 * PERIOD_NS)
    assert drive.read_feedback().motor_position_counts == 0
    drive.enable()
    drive.send_velocity(30.0)
    clock.sleep_until_ns(30 * PERIOD_NS)
    assert drive.read_feedback().motor_velocity_rad_s == pytest.approx(30.0, rel=0.03)
    drive.quick_stop()
    assert drive.read_feedback().state is DriveState.QUICK_STOP
    ramp_s = 30.0 / (10_000 * RAD_S_PER_RPM)  # EPOS default 10 000 rpm/s
    clock.advance_ns(round(0.5 * ramp_s * 1e9))
    assert drive.setpoint_rad_s == pytest.approx(15.0, abs=0.6)
    assert drive.read_feedback().state is DriveState.QUICK_STOP
    clock.advance_ns(round(0.6 * ramp_s * 1e9))
    fb = drive.read_feedback()
    assert fb.state is DriveState.DISABLED
    assert fb.current_a == 0.0
    drive.send_velocity(100.0)
    assert drive.setpoint_rad_s == 0.0
    with pytest.raises(ValueError, match="finite"):
        drive.send_velocity(math.nan)


def test_fine_step_must_divide_the_period():
    from kneesea.sim import OrthosisPlant

    plant = OrthosisPlant(paper_sea(3), FixedOutput(), options=SimOptions(max_step_s=3e-3))
    with pytest.raises(ValueError, match="divide the loop period"):
        PlantDrive(plant, SimulatedClock(), paper_control_loop())


def test_the_runtime_closes_the_torque_loop_on_it_deterministically():
    """Runtime → PlantDrive on the simulated clock: a constant torque is reached, the
    supervisor lets it through, and two runs are identical cycle by cycle."""
    from kneesea.runtime import Runtime, RuntimeConfig, Zeros
    from kneesea.runtime.modes import ConstantTorque, TorqueMode
    from kneesea.runtime.sensors import SensorModel
    from kneesea.sim.baseline import pi_torque_loop

    sea, loop = paper_sea(3), paper_control_loop()

    def run() -> tuple[list[dict], float]:
        clock = SimulatedClock()
        drive = PlantDrive.build(sea, FixedOutput(), loop, clock)
        rows: list[dict] = []

        class Sink:
            def append(self, row: dict) -> None:
                rows.append(row)

        rt = Runtime(
            drive,
            clock,
            pi_torque_loop(sea, loop),
            RuntimeConfig(sensors=SensorModel.from_sea(sea)),
            telemetry=Sink(),
            zeros=Zeros(motor_counts=0, output_counts=0, referenced=True),
        )
        result = rt.run(3.0, mode=TorqueMode(ConstantTorque(2.0)))
        tau = drive.readout.spring_torque_nm
        rt.stop()  # its stop sequence logs rows of its own after the run's
        assert result.cycles == 600 and not result.latched
        return rows[:600], tau

    rows, tau_end = run()
    assert {r["verdict"] for r in rows} == {"ok"}
    # the loop holds its estimate at the reference; the spring itself carries less, as the
    # linear estimator counts the gear's backlash as deflection
    assert rows[-1]["torque_filtered_nm"] == pytest.approx(2.0, abs=0.02)
    assert 1.0 < tau_end < 2.0
    assert [r["t_s"] for r in rows[:3]] == [0.0, 0.005, 0.01]
    again, _ = run()
    keys = ("motor_counts", "output_counts", "motor_velocity_cmd_rad_s", "torque_filtered_nm")
    assert [[r[k] for k in keys] for r in rows] == [[r[k] for k in keys] for r in again]
