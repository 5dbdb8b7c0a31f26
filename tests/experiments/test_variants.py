"""The same words mean the same thing everywhere (issue 10, item 5): a loop variant is one
controller in ``kneesea run``, ``kneesea synth`` and ``kneesea reproduce``."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kneesea.app.run_sessions import make_torque_loop
from kneesea.app.synth_cmd import DesignChoice, VariantChoice, synth_report
from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.designs import make_design
from kneesea.experiments.registry import LoopVariant
from kneesea.model.params import paper_control_loop
from kneesea.synthesis import build_torque_loop


@pytest.mark.parametrize("variant", list(LoopVariant))
def test_a_variant_is_one_controller_in_run_synth_and_reproduce(variant: LoopVariant) -> None:
    reading = variant.velocity_unit
    reproduce = make_design(ExperimentConfig(), 3, variant).torque_loop.controller
    run, _ = make_torque_loop(spring=3, rate_hz=200.0, variant=reading)
    _, design = synth_report(3, 200.0, DesignChoice.VARIANT, VariantChoice(reading.value))
    synth = build_torque_loop(
        design, dataclasses.replace(paper_control_loop(), velocity_unit=reading)
    ).controller
    for k in (run.controller, synth):
        for m in ("a", "b", "c", "d"):
            np.testing.assert_array_equal(getattr(k, m), getattr(reproduce, m))
        assert k.dt == reproduce.dt
