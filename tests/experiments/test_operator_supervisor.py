"""The supervisor in section 4.4's operator experiments (issue 10): the operator's handle is a
light load that the loop and a stiff arm turn round fast, so the experiment states its own
deceleration bound (:func:`~kneesea.experiments.impedance_control.operator_supervisor`).

* The bound is true: in every damping record (kernel engine, no supervisor) the handle's true
  deceleration stays below ``OperatorConfig.max_deceleration_rad_s2``.
* The paper's operator motion is not a trip: records that were stopped with nothing wrong run
  on under the operator's limits (runtime engine, the records' first seconds, simulated clock).
* A true freeze is still caught: an output encoder that freezes while the operator's handle
  moves above the operator limits' detection speed stops the orthosis within
  ``frozen_cycles`` samples; the same motion without the fault runs on.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from kneesea.control.filters import velocity_filter
from kneesea.control.impedance import ImpedanceLaw
from kneesea.experiments.common import loop_params
from kneesea.experiments.config import ExperimentConfig, apply_overrides
from kneesea.experiments.designs import make_design
from kneesea.experiments.engine import run_on_runtime, supervisor_limits
from kneesea.experiments.impedance_control import operator_run, operator_supervisor
from kneesea.experiments.loops import LoopDesign
from kneesea.experiments.registry import VIRTUAL_DAMPING_NM_S_PER_RAD, LoopVariant
from kneesea.hal import Drive, DriveFeedback
from kneesea.model.params import LegParams
from kneesea.safety import Reason
from kneesea.sim import HumanLeg
from kneesea.sim.plant_drive import PlantDrive
from kneesea.sim.programs import ImpedanceControl
from kneesea.sim.scenario import Scenario
from kneesea.sim.signals import Sine

CONFIG = ExperimentConfig()


@functools.cache
def _design(spring: int, variant: LoopVariant) -> LoopDesign:
    return make_design(CONFIG, spring, variant)


def _damping(bv: float) -> ImpedanceLaw:
    return ImpedanceLaw(stiffness_nm_per_rad=0.0, damping_nm_s_per_rad=bv)


def test_the_operator_limits_are_the_handles():
    lim = operator_supervisor(CONFIG)
    op = CONFIG.operator
    assert lim.max_knee_deceleration_rad_s2 == op.max_deceleration_rad_s2
    # one output count over the 10 ms window plus the window's lag at that deceleration
    assert lim.knee_speed_uncertainty_rad_s == pytest.approx(
        2 * np.pi / 2000 / 0.01 + 0.5 * op.max_deceleration_rad_s2 * 0.01
    )
    # everything else is the configuration's
    rest = dataclasses.replace(
        lim,
        max_knee_deceleration_rad_s2=CONFIG.supervisor.max_knee_deceleration_rad_s2,
        knee_speed_uncertainty_rad_s=CONFIG.supervisor.knee_speed_uncertainty_rad_s,
    )
    assert rest == CONFIG.supervisor


@pytest.mark.parametrize("variant", list(LoopVariant))
@pytest.mark.parametrize("spring", [1, 2, 3])
def test_the_handle_never_decelerates_beyond_the_operators_bound(spring, variant):
    """Every damping record (the violent ones: the handle swings in the loop's current-limited
    oscillation), whole, on the kernel (no supervisor): the true deceleration over each
    sample stays below the bound the operator's supervisor assumes, with the margin the
    configuration claims (≥ 1.25)."""
    kernel = apply_overrides(CONFIG, {"engine": "kernel"})
    bound = CONFIG.operator.max_deceleration_rad_s2
    for i, bv in enumerate(VIRTUAL_DAMPING_NM_S_PER_RAD):
        r = operator_run(kernel, spring, _design(spring, variant), _damping(bv), i).result
        w = np.asarray(r.column("output_velocity_rad_s"))
        peak = float(np.max(np.abs(np.diff(w)))) * r.rate_hz
        assert 50.0 < peak < bound / 1.25, (bv, peak)


# records the supervisor stopped as "output encoder frozen" (a 15 ms speed window and a leg's
# deceleration bound), with the times of those stops, and how much of each runs here
_FALSE_STOPS = [
    (1, LoopVariant.AS_BUILT, 2, 13.0),  # b_v = 15: stopped at 5.695 s, then at 12.285 s
    (3, LoopVariant.AS_DESIGNED, 2, 7.0),  # b_v = 15: stopped at 6.365 s
]


@pytest.mark.parametrize(("spring", "variant", "index", "seconds"), _FALSE_STOPS)
def test_the_papers_operator_motion_is_not_a_trip(spring, variant, index, seconds):
    """The first seconds of records that were stopped with nothing wrong run on under the
    operator's limits, on the runtime engine (the whole records: ``kneesea reproduce``)."""
    cfg = apply_overrides(CONFIG, {"engine": "runtime"})
    law = _damping(VIRTUAL_DAMPING_NM_S_PER_RAD[index])
    run = operator_run(cfg, spring, _design(spring, variant), law, index, duration_s=seconds)
    assert run.supervision is not None
    assert not run.supervision.stopped, run.supervision.stop_detail
    assert run.supervision.cycles == round(seconds * 200)


class _FrozenOutputEncoder:
    """The drive with its output encoder frozen from ``at_s`` on (the count then held)."""

    def __init__(self, inner: PlantDrive, at_s: float) -> None:
        self._inner = inner
        self._at_s = at_s
        self._held: int | None = None

    def enable(self) -> None:
        self._inner.enable()

    def disable(self) -> None:
        self._inner.disable()

    def quick_stop(self) -> None:
        self._inner.quick_stop()

    def fault_reset(self) -> None:
        self._inner.fault_reset()

    def send_velocity(self, motor_velocity_rad_s: float) -> None:
        self._inner.send_velocity(motor_velocity_rad_s)

    def read_feedback(self) -> DriveFeedback:
        fb = self._inner.read_feedback()
        if fb.timestamp_s < self._at_s - 1e-9:
            return fb
        if self._held is None:
            self._held = fb.output_position_counts
        return fb._replace(output_position_counts=self._held)

    def close(self) -> None:
        self._inner.close()


_SWING = Sine(amplitude=0.4, frequency_hz=2.5, offset=0.4, phase_rad=-np.pi / 2)
"""0 … 0.8 rad (0° … 46°) from rest at full extension, 6.3 rad/s intended at mid-swing."""


def _operator_sine(freeze_at_s: float | None):
    """The operator's arm and handle imposing a 2.5 Hz, 0.4 rad sine (the handle reaches
    ≈ 5 rad/s) on spring 3, as designed, in stiffness control k_v = 10 N m/rad, under the
    operator's limits; the output encoder frozen at ``freeze_at_s`` if given."""
    design = _design(3, LoopVariant.AS_DESIGNED)
    loop = loop_params(CONFIG, LoopVariant.AS_DESIGNED)
    op = CONFIG.operator
    handle = LegParams(
        mass_kg=1e-3,
        com_distance_m=1e-3,
        inertia_about_knee_kg_m2=op.handle_inertia_kg_m2,
        joint_damping_nm_s_per_rad=0.0,
        joint_stiffness_nm_per_rad=0.0,
    )
    sc = Scenario(
        sea=CONFIG.sea_with(3),
        loop=loop,
        load=HumanLeg(leg=handle, human=op.arm, trajectory=_SWING),
        program=ImpedanceControl(
            torque_loop=design.torque_loop,
            law=ImpedanceLaw(stiffness_nm_per_rad=10.0, damping_nm_s_per_rad=0.0),
            velocity_filter=velocity_filter(CONFIG.impedance_velocity_filter_hz, loop.rate_hz),
        ),
        duration_s=2.0,
        options=CONFIG.sim,
    )
    limits = supervisor_limits(operator_supervisor(CONFIG), loop)

    def wrap(drive: PlantDrive) -> Drive:
        return drive if freeze_at_s is None else _FrozenOutputEncoder(drive, freeze_at_s)

    return (
        run_on_runtime(
            sc,
            limits=limits,
            velocity_cutoff_hz=CONFIG.impedance_velocity_filter_hz,
            drive_wrapper=wrap,
        ),
        limits,
        loop.sample_time_s,
    )


def test_a_true_freeze_during_the_operators_motion_is_caught():
    """Without the fault the motion runs on; frozen at the fastest point of a swing (the
    handle above the operator limits' detection speed), the stop comes within frozen_cycles
    samples."""
    free, limits, period = _operator_sine(None)
    assert free.supervision is not None and not free.supervision.stopped
    r = free.result
    t = np.asarray(r.column("time_s"))
    w = np.asarray(r.column("output_velocity_rad_s"))
    detect = limits.frozen_output_detection_speed_rad_s(period)
    late = t >= 1.0  # past the start-up, at the fastest point of a swing
    k = int(np.flatnonzero(late)[np.argmax(np.abs(w[late]))])
    # around the freeze the handle is faster than the detection speed
    assert np.all(np.abs(w[k - 2 : k + 3]) > detect), (w[k - 2 : k + 3], detect)
    frozen, _, _ = _operator_sine(float(t[k]))
    sup = frozen.supervision
    assert sup is not None and sup.stopped
    assert sup.stop_reasons[0] == Reason.OUTPUT_ENCODER_FROZEN.value
    assert t[k] < sup.stopped_at_s <= t[k] + limits.frozen_cycles * period + 1e-9
