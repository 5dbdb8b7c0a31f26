"""The robustness Monte Carlo: draws, perturbed plants, the stability criterion against a loop
known to be unstable, replay of a worst case, and the same code path on a scheduler started
as a separate process."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest
from typer.testing import CliRunner

from kneesea.app.cli import build_app
from kneesea.cluster import dask_client
from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.controller_comparison import controller_set
from kneesea.experiments.robustness import (
    UncertainSample,
    UncertaintyRanges,
    _spec,
    draw_samples,
    perturbed_linear,
    perturbed_sea,
    replay,
    run_robustness,
    run_sample,
)
from kneesea.model.params import paper_control_loop
from kneesea.synthesis.controllers import ControllerKind, from_design
from kneesea.synthesis.design import synthesize

CONFIG = ExperimentConfig()
NOMINAL = UncertainSample(0, 1.0, 1.0, 1.0, 1.0, 1, 1.0, 1.0, 1.0, 250.0, 5.0, 7)


@pytest.fixture(scope="module")
def pi():
    return controller_set(CONFIG, 3, 200.0, (ControllerKind.PI,))[0][0]


def test_draws_are_reproducible_and_within_the_ranges():
    r = UncertaintyRanges()
    a, b = draw_samples(r, 50, seed=3), draw_samples(r, 50, seed=3)
    assert a == b and a != draw_samples(r, 50, seed=4)
    for s in a:
        assert r.stiffness[0] <= s.stiffness_factor <= r.stiffness[1]
        assert r.delay_samples[0] <= s.delay_samples <= r.delay_samples[1]
        lo, hi = r.wearer_stiffness_nm_per_rad
        assert lo <= s.wearer_stiffness_nm_per_rad <= hi
    assert {s.delay_samples for s in a} == {0, 1, 2}


def test_perturbed_plant_scales_what_it_says():
    sea = CONFIG.sea_with(3)
    s = dataclasses.replace(NOMINAL, stiffness_factor=1.2, inertia_factor=0.8, current_factor=0.7)
    p = perturbed_sea(sea, s)
    assert p.spring.model_stiffness_nm_per_rad == pytest.approx(
        1.2 * sea.spring.model_stiffness_nm_per_rad
    )
    assert p.drive.peak_current_a == pytest.approx(0.7 * sea.drive.peak_current_a)
    lin = perturbed_linear(sea.linear(), sea, s)
    assert lin.equivalent_inertia_kg_m2 == pytest.approx(
        sea.linear().equivalent_inertia_kg_m2
        * p.equivalent_inertia_kg_m2
        / sea.equivalent_inertia_kg_m2
    )


def test_the_nominal_sample_is_stable_with_a_bandwidth(pi):
    o = run_sample(CONFIG, 3, _spec(pi, CONFIG, 3), NOMINAL)
    assert o.stable and o.linear_stable and not o.diverged
    assert 5.0 < o.bandwidth_hz < 40.0
    assert o.z_width_nm_per_rad > 0


def test_a_loop_unstable_in_the_sampled_analysis_is_unstable_in_the_kernel():
    """The published design with the drive reading rad/s correctly: unstable (docs/synthesis)."""
    tc = from_design(synthesize(3), ControllerKind.PAPER, paper_control_loop())
    assert not tc.analysis.stable
    o = run_sample(CONFIG, 3, _spec(tc, CONFIG, 3), NOMINAL)
    assert not o.stable and not o.linear_stable
    assert math.isnan(o.bandwidth_hz)


def test_worst_cases_replay_to_the_same_outcome(pi, tmp_path):
    with dask_client(workers=1, processes=False) as client:
        res = run_robustness(client, [pi], samples=4, chunk=2, worst=2, out_dir=tmp_path)
    (c,) = res.controllers
    assert c.samples == 4 and len(c.worst) == 2
    for w in c.worst:
        again, scenario = replay(Path(w.path))
        assert again.stable == w.outcome.stable
        assert again.bandwidth_hz == pytest.approx(w.outcome.bandwidth_hz, nan_ok=True)
        assert scenario.seed == w.sample.seed


def test_robustness_runs_on_a_scheduler_in_a_separate_process(pi, remote_client):
    res = run_robustness(remote_client, [pi], samples=3, chunk=1)
    (c,) = res.controllers
    assert c.samples == 3 and 0.0 <= c.p_stable <= 1.0
    with dask_client(workers=1, processes=False) as local:
        here = run_robustness(local, [pi], samples=3, chunk=3)
    assert here.controllers[0].p_stable == c.p_stable  # same samples, same kernel, same answer
    assert here.controllers[0].bandwidth_hz == c.bandwidth_hz


def test_cli_json_has_probabilities_and_distributions(tmp_path):
    r = CliRunner().invoke(
        build_app(),
        ["robustness", "--controller", "pi", "--samples", "3", "--workers", "1", "--json"],
    )
    assert r.exit_code == 0, r.output
    data = json.loads(r.output)
    (c,) = data["controllers"]
    assert c["kind"] == "pi" and 0.0 <= c["p_stable"] <= 1.0
    assert {"p05", "p50", "p95"} <= set(c["bandwidth_hz"]) and "z_width_nm_per_rad" in c
    assert "multiplicative_radius" in c["margins"]


@pytest.mark.parametrize(
    ("args", "option"),
    [(["--samples", "0"], "--samples"), (["--controller", "lqr"], "--controller")],
)
def test_cli_refuses_bad_input_with_exit_2(args, option):
    r = CliRunner().invoke(build_app(), ["robustness", *args])
    assert r.exit_code == 2 and option in r.output and r.output.count("\n") == 1
