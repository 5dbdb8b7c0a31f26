"""One rule for the as-built velocity reading in ``kneesea run`` and ``reproduce``."""

from __future__ import annotations

import pytest

from kneesea.experiments.engine import supervisor_limits
from kneesea.model.params import paper_control_loop
from kneesea.model.validation import ParameterError
from kneesea.safety import SafetyLimits
from kneesea.units import VelocityUnitReading


def test_the_as_built_limits_are_physically_those_of_the_as_designed_drive() -> None:
    lim = SafetyLimits()
    gain = VelocityUnitReading.AS_BUILT.loop_gain
    built = lim.for_command_gain(gain)
    assert built.velocity_command_gain == gain
    # in physical units (command × gain) the limits are unchanged
    assert built.max_motor_velocity_rad_s * gain == pytest.approx(lim.max_motor_velocity_rad_s)
    assert built.frozen_min_expected_motor_travel_rad * gain == pytest.approx(
        lim.frozen_min_expected_motor_travel_rad
    )
    assert lim.for_command_gain(1.0) is lim


def test_reproduce_and_run_use_the_same_rule() -> None:
    lim = SafetyLimits()
    for reading in VelocityUnitReading:
        loop = paper_control_loop(reading)
        assert supervisor_limits(lim, loop) == lim.for_command_gain(reading.loop_gain)


@pytest.mark.parametrize("gain", [0.0, -1.0, float("nan"), float("inf")])
def test_a_gain_that_is_not_positive_and_finite_is_refused(gain: float) -> None:
    with pytest.raises(ParameterError, match="gain"):
        SafetyLimits().for_command_gain(gain)
