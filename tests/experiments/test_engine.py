"""The runtime engine of the experiments: Runtime on PlantDrive, with the supervisor's record."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from kneesea.experiments.common import (
    loop_params,
    record_of,
    run_configured,
    torque_identification,
)
from kneesea.experiments.config import ExperimentConfig, apply_overrides
from kneesea.experiments.engine import (
    Engine,
    run_on_runtime,
    run_scenario,
    supervisor_limits,
)
from kneesea.experiments.outcome import TaskOutcome
from kneesea.experiments.registry import ExperimentId, LoopVariant, Task, ids_for_task
from kneesea.experiments.runner import with_supervision
from kneesea.identification import ChirpSpec, identify
from kneesea.model.params import paper_control_loop, paper_sea
from kneesea.safety import SafetyLimits
from kneesea.sim import FixedOutput, OperatorDriven
from kneesea.sim.baseline import pi_torque_loop
from kneesea.sim.programs import TorqueControl
from kneesea.sim.scenario import Scenario
from kneesea.sim.signals import SampledSignal
from kneesea.units import VelocityUnitReading

SEA, LOOP = paper_sea(3), paper_control_loop()


@functools.cache
def _pi_loop():
    return pi_torque_loop(SEA, LOOP)


def _torque_scenario(reference, duration_s: float, load=None) -> Scenario:
    return Scenario(
        sea=SEA,
        loop=LOOP,
        load=load or FixedOutput(),
        program=TorqueControl(torque_loop=_pi_loop(), torque_reference=reference),
        duration_s=duration_s,
    )


def test_runtime_run_has_the_kernel_columns_and_the_telemetry():
    run = run_on_runtime(_torque_scenario(2.0, 0.5))
    kernel = run_scenario(_torque_scenario(2.0, 0.5), Engine.KERNEL)
    assert run.result.names == kernel.result.names
    assert len(run.result) == len(kernel.result) == 100
    # the telemetry is the session's: the 100 cycles, then the rows of the stop sequence
    tel = run.telemetry
    assert (
        tel is not None and len(tel["t_s"]) > 100 and list(tel["cycle"][:100]) == list(range(100))
    )
    assert set(tel["verdict"][:100]) == {"ok"} and tel["mode"][100] == "idle"
    assert run.supervision is not None and run.supervision.cycles == 100
    assert not run.supervision.stopped and run.supervision.clamped_cycles == 0
    assert run.result.metadata["engine"] == "runtime"
    # τ_d into the torque loop and the drive's set-point are the runtime's
    assert np.all(run.result.column("torque_reference_nm") == 2.0)
    assert run.result.column("motor_velocity_setpoint_rad_s")[0] == 0.0  # one sample delay
    lim = run.result.column("current_limited_fraction")
    assert np.all((lim >= 0.0) & (lim <= 1.0 + 1e-12))


def test_the_current_limit_time_is_recorded_per_period():
    """A 14 N m step against the fixed output drives the current into its limit at once:
    the runtime records the fraction of each period at the limit as the kernel does."""
    sc = _torque_scenario(14.0, 0.2)
    rt = run_on_runtime(sc, limits=SafetyLimits(torque_slew_nm_per_s=1e6))
    kernel = run_scenario(sc, Engine.KERNEL)
    a = rt.result.column("current_limited_fraction")
    b = kernel.result.column("current_limited_fraction")
    np.testing.assert_allclose(a[1:10], 1.0, rtol=1e-9)  # whole periods at the limit
    # the same as the kernel's until the supervisor stops the runtime (its overshoot past
    # the measured-torque bound; the kernel has no supervisor)
    sup = rt.supervision
    k = len(a) if sup is None or sup.stopped_at_s is None else round(sup.stopped_at_s * 200)
    assert k > 10
    np.testing.assert_allclose(a[:k], b[:k], atol=1e-9)


def test_a_limited_command_is_recorded_and_said_in_the_explanations():
    run = run_on_runtime(_torque_scenario(20.0, 0.3))  # above the 15 N m limit
    sup = run.supervision
    assert sup is not None and sup.clamp_reasons.get("torque-limit", 0) > 0
    assert np.nanmax(run.result.column("torque_reference_nm")) == pytest.approx(15.0)
    task = Task(ExperimentId.TORQUE_BANDWIDTH, 3, LoopVariant.AS_DESIGNED)
    ids = ids_for_task(task)
    out = TaskOutcome(
        task=task,
        values=dict.fromkeys(ids, 1.0),
        runs=(record_of("limited", run, "20 N m step"),),
    )
    said = with_supervision(out)
    for i in ids:
        assert "supervisor limited the command of run limited" in said.explanations[i]
        assert "torque-limit" in said.explanations[i]


def test_a_stopped_run_says_so():
    """The output is pulled to −0.3 rad, past the hard range of −10°: a latched stop."""
    t = np.arange(200) / 200.0
    pull = SampledSignal(-0.3 * np.clip(t, 0.0, 1.0), 200.0)
    run = run_on_runtime(_torque_scenario(0.0, 1.0, load=OperatorDriven(trajectory=pull)))
    sup = run.supervision
    assert sup is not None and sup.stopped
    assert "hard-range" in sup.stop_reasons
    # past −10° = −0.1745 rad, within the encoder's resolution and a cycle of travel
    assert 0.17 / 0.3 <= sup.stopped_at_s <= 0.19 / 0.3
    assert "stopped run x at t = " in sup.sentence("x")
    # after the stop nothing moves the motor: no command, or a zero one
    cmd = run.telemetry["motor_velocity_cmd_rad_s"]
    k = round(sup.stopped_at_s * 200)
    assert all(c is None or np.isnan(c) or c == 0.0 for c in cmd[k:])
    assert set(run.telemetry["drive_state"][k + 1 :]) <= {"quick-stop", "disabled"}


def test_the_velocity_limit_is_physical_for_the_as_built_reading():
    limits = SafetyLimits()
    built = dataclasses.replace(LOOP, velocity_unit=VelocityUnitReading.AS_BUILT)
    assert supervisor_limits(limits, LOOP) is limits
    scaled = supervisor_limits(limits, built)
    g = built.velocity_unit.loop_gain
    assert scaled.velocity_command_gain == g
    assert scaled.max_motor_velocity_rad_s * g == pytest.approx(limits.max_motor_velocity_rad_s)


def test_as_built_impedance_runs_on_the_runtime_are_not_stopped_by_the_following_rule():
    from kneesea.experiments.designs import make_design
    from kneesea.experiments.impedance_control import run_stiffness_control

    cfg = dataclasses.replace(ExperimentConfig.quick(), engine=Engine.RUNTIME)
    cfg = dataclasses.replace(cfg, operator=dataclasses.replace(cfg.operator, duration_s=30.0))
    design = make_design(cfg, 3, LoopVariant.AS_BUILT)
    out = run_stiffness_control(cfg, 3, LoopVariant.AS_BUILT, design)
    assert all(r.supervision is None or r.supervision.stopped_at_s is None for r in out.runs)


def _short_chirp_config() -> ExperimentConfig:
    cfg = ExperimentConfig.quick()
    return dataclasses.replace(cfg, torque_chirp=ChirpSpec(amplitude=5.0, period_s=20.0, repeats=2))


def _bandwidths(cfg: ExperimentConfig, torque_loop, variant: LoopVariant) -> dict:
    loop = loop_params(cfg, variant)
    x = cfg.torque_chirp.samples(loop.rate_hz)
    sc = Scenario(
        sea=cfg.sea_with(3),
        loop=loop,
        load=FixedOutput(),
        program=TorqueControl(
            torque_loop=torque_loop, torque_reference=SampledSignal(x.values, loop.rate_hz)
        ),
        duration_s=cfg.torque_chirp.duration_s,
        options=cfg.sim,
    )
    bw = {}
    for engine in Engine:
        run = run_configured(apply_overrides(cfg, {"engine": engine.value}), sc)
        r = run.result
        ident = identify(
            r.column("torque_reference_nm"),
            r.column("torque_measured_nm"),
            loop.rate_hz,
            torque_identification(cfg),
        )
        assert ident.bandwidth.found, ident.bandwidth.reason
        bw[engine] = ident.bandwidth.frequency_hz
        if run.supervision is not None:
            assert not run.supervision.stopped
    return bw


def test_runtime_and_kernel_give_the_same_torque_bandwidth_fast():
    """The reduced case: a PI torque loop, a 20 s chirp (two periods of 0 → 20 → 0 Hz)."""
    cfg = dataclasses.replace(
        ExperimentConfig.quick(), torque_chirp=ChirpSpec(amplitude=5.0, period_s=10.0, repeats=2)
    )
    loop = loop_params(cfg, LoopVariant.AS_DESIGNED)
    bw = _bandwidths(cfg, pi_torque_loop(cfg.sea_with(3), loop), LoopVariant.AS_DESIGNED)
    assert bw[Engine.RUNTIME] == pytest.approx(bw[Engine.KERNEL], rel=0.01)


@pytest.mark.slow
@pytest.mark.parametrize("variant", list(LoopVariant))
def test_runtime_and_kernel_give_the_same_torque_bandwidth(variant: LoopVariant):
    """Issue 10's check: a 40 s chirp (two periods) of the experiments' design for each loop
    variant, spring 3; the bandwidths of the two engines agree to 1 %."""
    from kneesea.experiments.designs import make_design

    cfg = _short_chirp_config()
    bw = _bandwidths(cfg, make_design(cfg, 3, variant).torque_loop, variant)
    assert bw[Engine.RUNTIME] == pytest.approx(bw[Engine.KERNEL], rel=0.01)


def test_a_runtime_run_with_stop_rows_is_written_with_its_simulator_columns(tmp_path) -> None:
    # the stop sequence adds telemetry rows after the last cycle, which have no simulator sample
    import numpy as np

    from kneesea.experiments.outcome import RunRecord
    from kneesea.runtime.telemetry import read_log

    n = 5
    telemetry = {"t_s": [0.005 * i for i in range(n + 2)], "cycle": list(range(n + 2))}
    rec = RunRecord(
        "r",
        {"time_s": np.arange(n) * 0.005, "torque_spring_nm": np.arange(n, dtype=float)},
        200.0,
        telemetry=telemetry,
    )
    frame = read_log(rec.write(tmp_path))
    assert len(frame) == n + 2
    col = frame["sim_torque_spring_nm"].to_numpy()
    assert col[:n].tolist() == list(range(n)) and np.isnan(col[n:]).all()


def test_fig21_phases_come_from_the_runtimes_gait_phase_detector():
    """The variable impedance on the runtime: stance and swing are the phases the runtime's
    detector found (its log), near the gait's 60 % toe-off; on the kernel, the time mask."""
    from kneesea.experiments.designs import make_design
    from kneesea.experiments.walking import run_variable_impedance

    cfg = ExperimentConfig.quick()
    design = make_design(cfg, 3, LoopVariant.AS_BUILT)
    rt = run_variable_impedance(cfg, LoopVariant.AS_BUILT, design)
    run = next(r for r in rt.runs if r.name.endswith("free.as_built"))
    assert run.telemetry is not None
    n = len(rt.series["free"]["stance"])
    detected = np.array([p == "stance" for p in run.telemetry["phase"][:n]])
    np.testing.assert_array_equal(rt.series["free"]["stance"].astype(bool), detected)
    assert 0.55 < detected.mean() < 0.65
    kernel = run_variable_impedance(
        apply_overrides(cfg, {"engine": "kernel"}), LoopVariant.AS_BUILT, design
    )
    mask = kernel.series["free"]["stance"].astype(bool)
    assert not np.array_equal(mask, detected)  # a detector is not a clock
    assert abs(mask.mean() - detected.mean()) < 0.05


def test_the_variable_impedance_phases_are_read_from_the_cycles_not_the_stop_rows() -> None:
    import numpy as np

    from kneesea.control.gait_phase import GaitPhase
    from kneesea.experiments.engine import EngineRun
    from kneesea.experiments.walking import _phases

    n = 4
    stance = np.array([True, True, False, False])
    schedule = np.where(stance, 100.0, 25.0)
    phases = [GaitPhase.STANCE.value] * 2 + [GaitPhase.SWING.value] * 2
    tel = {"phase": phases + ["stance"] * 3, "stiffness_nm_per_rad": list(schedule) + [0.0] * 3}
    run = EngineRun(result=None, engine=Engine.RUNTIME, telemetry=tel)  # type: ignore[arg-type]
    got_stance, got_k = _phases(run, stance, schedule)
    assert got_stance.size == n and got_stance.tolist() == stance.tolist()
    assert got_k.tolist() == schedule.tolist()
