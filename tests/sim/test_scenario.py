"""The scenario API: results, files, pickling, process pools, errors, and the controller replay."""

import dataclasses
import math
import pickle
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pandas as pd
import pytest

from kneesea.control.filters import velocity_filter
from kneesea.control.impedance import ImpedanceLaw
from kneesea.control.torque_estimation import BacklashCompensatedSpring
from kneesea.model.params import LegParams, paper_control_loop, paper_sea
from kneesea.model.signals import ChirpSpec
from kneesea.model.validation import ParameterError
from kneesea.sim import FixedOutput, HumanLeg, HumanParams, OperatorDriven, SimOptions
from kneesea.sim.baseline import pi_torque_loop
from kneesea.sim.programs import ImpedanceControl, TorqueControl, VelocityCommand
from kneesea.sim.result import COLUMNS, SimulationResult
from kneesea.sim.scenario import Scenario, simulate
from kneesea.sim.signals import SampledSignal, Sine
from kneesea.units import VelocityUnitReading

SEA = paper_sea(3)
LOOP = paper_control_loop()
EST = BacklashCompensatedSpring.from_stiffness(103.0, 106.0, backlash_rad=0.0044)


def _torque_scenario(**kw):
    base = dict(
        sea=SEA,
        loop=LOOP,
        load=FixedOutput(),
        program=TorqueControl(
            torque_loop=pi_torque_loop(SEA, LOOP, estimator=EST),
            torque_reference=ChirpSpec(
                amplitude=5.0, peak_frequency_hz=20.0, period_s=4.0, repeats=1
            ),
        ),
        duration_s=4.0,
        seed=3,
    )
    base.update(kw)
    return Scenario(**base)


def _run(sc):
    return simulate(sc)


def test_result_columns_units_and_files(tmp_path):
    r = simulate(_torque_scenario())
    assert len(r) == 800
    assert r.names == tuple(name for name, _, _ in COLUMNS)
    assert r.units["current_a"] == "A" and r.units["motor_counts"] == "count"
    assert r.motor_counts.dtype == np.int64
    np.testing.assert_allclose(r.time_s, np.arange(800) / 200.0)
    assert r.column("torque_spring_nm") is r.torque_spring_nm
    with pytest.raises(KeyError, match="columns are"):
        r.column("nope")
    frame = r.to_frame()
    assert frame.attrs["units"]["torque_spring_nm"] == "N m"
    csv = pd.read_csv(r.to_csv(tmp_path / "r.csv"))
    np.testing.assert_allclose(csv["torque_spring_nm"], r.torque_spring_nm, rtol=1e-11)
    back = SimulationResult.from_parquet(r.to_parquet(tmp_path / "r.parquet"))
    np.testing.assert_array_equal(back.motor_counts, r.motor_counts)
    assert back.units == r.units and back.rate_hz == 200.0


def test_fine_record():
    sc = _torque_scenario(options=dataclasses.replace(SimOptions(), record_fine=True))
    r = simulate(sc)
    assert r.fine is not None and r.step_s == pytest.approx(5e-4)
    assert len(r.fine["time_s"]) == 800 * 10
    # the controller-rate sample k is the fine record's state at the end of step 10 k
    np.testing.assert_allclose(r.fine["torque_spring_nm"][9::10][:-1], r.torque_spring_nm[1:])


def test_pickle_and_process_pool():
    scs = [_torque_scenario(seed=s) for s in (1, 2)]
    again = pickle.loads(pickle.dumps(scs[0]))
    np.testing.assert_array_equal(
        simulate(again).torque_spring_nm, simulate(scs[0]).torque_spring_nm
    )
    with ProcessPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(_run, scs))
    for sc, r in zip(scs, results, strict=True):
        local = simulate(sc)
        np.testing.assert_array_equal(r.torque_spring_nm, local.torque_spring_nm)
        assert pickle.loads(pickle.dumps(r)).names == r.names
    # different seeds: different encoder phases, hence different measurements
    assert not np.array_equal(results[0].motor_counts, results[1].motor_counts)


def test_kernel_controller_equals_torque_loop_step():
    """Replay the recorded encoder counts through TorqueLoop.step in Python: the commands,
    measured and filtered torques are the kernel's, bit for bit (one implementation)."""
    sc = _torque_scenario()
    r = simulate(sc)
    tl = sc.program.torque_loop
    state = tl.initial_state()
    cmd = np.empty(len(r))
    filt = np.empty(len(r))
    meas = np.empty(len(r))
    for k in range(len(r)):
        th_m = r.motor_counts[k] * 2 * math.pi / 4096
        th_l = r.output_counts[k] * 2 * math.pi / 2000
        state, out = tl.step(state, r.torque_reference_nm[k], th_m, th_l)
        cmd[k], filt[k], meas[k] = (
            out.motor_velocity_command_rad_s,
            out.torque_filtered_nm,
            out.torque_measured_nm,
        )
    np.testing.assert_array_equal(meas, r.torque_measured_nm)
    np.testing.assert_array_equal(filt, r.torque_filtered_nm)
    np.testing.assert_array_equal(cmd, r.motor_velocity_command_rad_s)
    assert np.ptp(cmd) > 100  # it was a real run


def test_kernel_impedance_equals_impedance_law():
    loop = paper_control_loop(VelocityUnitReading.AS_BUILT)
    tl = pi_torque_loop(SEA, loop, estimator=EST)
    law = ImpedanceLaw(stiffness_nm_per_rad=30.0, damping_nm_s_per_rad=2.0)
    vf = velocity_filter(20.0, loop.rate_hz)
    stiff = np.where(np.arange(600) < 300, 100.0, 25.0)
    sc = Scenario(
        sea=SEA,
        loop=loop,
        load=OperatorDriven(trajectory=Sine(amplitude=0.3, frequency_hz=1.0)),
        program=ImpedanceControl(
            torque_loop=tl,
            law=law,
            angle_reference=Sine(amplitude=0.1, frequency_hz=0.5),
            stiffness_schedule=stiff,
            velocity_filter=vf,
        ),
        duration_s=3.0,
    )
    r = simulate(sc)
    xv = vf.initial_state()
    for k in range(len(r)):
        th = r.output_counts[k] * 2 * math.pi / 2000
        xv, w = vf.step(xv, [th])
        law_k = dataclasses.replace(law, stiffness_nm_per_rad=float(stiff[k]))
        tau_d = law_k.desired_torque(
            theta_d=r.angle_reference_rad[k], omega_d=0.0, theta=th, omega=float(w[0])
        )
        assert r.torque_reference_nm[k] == pytest.approx(tau_d, rel=1e-10, abs=1e-10)
        assert r.output_velocity_filtered_rad_s[k] == pytest.approx(float(w[0]), abs=1e-9)
    # the AS_BUILT reading: the drive gets 2π/60 of the command, one sample later
    np.testing.assert_allclose(
        r.motor_velocity_setpoint_rad_s[1:], r.motor_velocity_command_rad_s[:-1] * 2 * math.pi / 60
    )


def test_human_resisting_vs_compliant_fig19():
    """Section 5.1: a 6 N m, 0.1 Hz torque sine. A resisting subject keeps the knee near 0;
    a compliant one lets the orthosis move it."""
    leg = LegParams.from_anthropometry(70.0, 1.75)
    amp = {}
    for name, human in (
        ("resisting", HumanParams.resisting()),
        ("compliant", HumanParams.compliant()),
    ):
        sc = Scenario(
            sea=SEA,
            loop=LOOP,
            load=HumanLeg(leg=leg, human=human, trajectory=0.0),
            program=TorqueControl(
                torque_loop=pi_torque_loop(SEA, LOOP, estimator=EST),
                torque_reference=Sine(amplitude=6.0, frequency_hz=0.1),
            ),
            duration_s=10.0,
        )
        r = simulate(sc)
        amp[name] = np.max(np.abs(r.output_angle_rad))
        err = r.torque_spring_nm - r.torque_reference_nm
        assert np.sqrt(np.mean(err**2)) < 0.2  # the torque is tracked either way
        if name == "resisting":  # the person's impedance takes the orthosis's torque
            np.testing.assert_allclose(r.human_torque_nm, -r.torque_spring_nm, atol=0.5)
    assert amp["resisting"] < 0.04
    assert amp["compliant"] > 5 * amp["resisting"]


def test_errors_name_field_and_value():
    with pytest.raises(ParameterError, match="duration_s"):
        _torque_scenario(duration_s=-1.0)
    with pytest.raises(ParameterError, match="seed"):
        _torque_scenario(seed=1.5)
    with pytest.raises(ValueError, match=r"program.torque_reference is nan at t = 0.045 s"):
        simulate(
            _torque_scenario(
                program=TorqueControl(
                    torque_loop=pi_torque_loop(SEA, LOOP),
                    torque_reference=lambda t: np.where(t > 0.04, np.nan, 0.0),
                )
            )
        )
    ref = np.zeros(800)
    ref[10] = np.inf
    with pytest.raises(ValueError, match=r"program.torque_reference\[10\]"):
        simulate(
            _torque_scenario(
                program=TorqueControl(torque_loop=pi_torque_loop(SEA, LOOP), torque_reference=ref)
            )
        )
    with pytest.raises(ValueError, match="800 are needed"):
        simulate(
            _torque_scenario(
                program=TorqueControl(
                    torque_loop=pi_torque_loop(SEA, LOOP), torque_reference=np.zeros(10)
                )
            )
        )
    fast = dataclasses.replace(LOOP, rate_hz=400.0)
    with pytest.raises(ParameterError, match=r"program\.torque_loop"):
        _torque_scenario(loop=fast)
    leg = LegParams.from_anthropometry(70.0, 1.75)
    with pytest.raises(ValueError, match=r"load\.active_torque"):
        simulate(
            _torque_scenario(
                load=HumanLeg(leg=leg, human=HumanParams.compliant(), active_torque=float("nan"))
            )
        )
    with pytest.raises(ParameterError, match=r"SimOptions\.transition_substeps"):
        SimOptions(transition_substeps=0)
    with pytest.raises(ParameterError, match=r"HumanParams\.stiffness_nm_per_rad"):
        HumanParams(stiffness_nm_per_rad=-1.0, damping_nm_s_per_rad=0.0)
    with pytest.raises(ValueError, match=r"SampledSignal\.values\[1\]"):
        SampledSignal(np.array([0.0, np.nan]), rate_hz=1.0)
    with pytest.raises(ValueError, match="unknown nonlinearity"):
        SimOptions().with_only("gravity")
    with pytest.raises(ParameterError, match="program"):
        Scenario(sea=SEA, loop=LOOP, load=FixedOutput(), program=object(), duration_s=1.0)


def test_velocity_command_as_built_reading():
    loop = paper_control_loop(VelocityUnitReading.AS_BUILT)
    sc = Scenario(
        sea=SEA,
        loop=dataclasses.replace(loop, delay_samples=0),
        load=FixedOutput(),
        program=VelocityCommand(motor_velocity_reference=60.0),
        duration_s=0.5,
        options=SimOptions.linear(),
    )
    r = simulate(sc)
    np.testing.assert_allclose(r.motor_velocity_setpoint_rad_s, 60.0 * 2 * math.pi / 60)
    assert r.motor_velocity_rad_s[-1] == pytest.approx(2 * math.pi, rel=0.02)


def test_reference_io_anchor_is_the_same_physics():
    """The benchmark's python-control anchor (continuous controller, Padé delay) and the
    kernel (sampled controller, ZOH, exact delay) agree on a slow torque sine to within the
    difference sampling makes (the sampled loop's extra lag raises its resonance peak):
    10 % rms of the amplitude, correlation above 0.99."""
    import control
    from kneesea.sim.options import CurrentLimitModel, DampingModel
    from kneesea.sim.reference_io import closed_loop_io_system

    loop = paper_control_loop()
    t = np.arange(0.0, 0.6, 1.0 / loop.rate_hz)
    ref = Sine(amplitude=5.0, frequency_hz=2.0)
    # the loop is stiff (the spring's and the current loop's fast modes beside a 2 Hz sine):
    # LSODA switches to a stiff method and takes 0.4 s where the default RK45 takes 8 s; the two
    # agree to 0.1 % of the amplitude, far inside this test's 10 %
    io = control.input_output_response(
        closed_loop_io_system(SEA, loop), t, ref(t), solve_ivp_method="LSODA"
    )
    opts = dataclasses.replace(
        SimOptions().with_only("current_limit", "backlash", "asymmetric_spring"),
        damping=DampingModel.MOTOR_DATASHEET,
        current_limit_model=CurrentLimitModel.PEAK,
    )
    sc = Scenario(
        sea=SEA,
        loop=loop,
        load=FixedOutput(),
        program=TorqueControl(torque_loop=pi_torque_loop(SEA, loop), torque_reference=ref),
        duration_s=0.6,
        options=opts,
    )
    r = simulate(sc)
    diff = np.asarray(io.outputs[0]) - r.torque_spring_nm
    assert np.sqrt(np.mean(diff**2)) < 0.1 * 5.0
    assert np.corrcoef(np.asarray(io.outputs[0]), r.torque_spring_nm)[0, 1] > 0.99
