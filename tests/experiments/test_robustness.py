"""The robustness Monte Carlo: draws, perturbed plants, the stability criterion against a loop
known to be unstable, replay of a worst case, and the same code path on a scheduler started
as a separate process."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from kneesea.app.cli import build_app
from kneesea.cluster import dask_client
from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.controller_comparison import controller_set
from kneesea.experiments.robustness import (
    ReplayableScenario,
    UncertainSample,
    UncertaintyRanges,
    _spec,
    draw_samples,
    perturbed_linear,
    perturbed_sea,
    read_scenario,
    replay,
    run_robustness,
    run_sample,
    scenario_to_dict,
)
from kneesea.model.files import dumps_json
from kneesea.model.params import paper_control_loop
from kneesea.model.validation import InputError
from kneesea.synthesis import read_design_file
from kneesea.synthesis.controllers import (
    ControllerKind,
    TorqueController,
    dob_controller,
    from_design,
)
from kneesea.synthesis.design import plant_parameters, synthesize
from kneesea.synthesis.general_loop import analyse_general
from kneesea.synthesis.io import CONTROLLER_FORMAT_VERSION, DESIGN_FORMAT_VERSION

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
    assert c.samples == 4 and len(c.worst) == 2 and res.warmup_s >= 0.0
    for w in c.worst:
        again, scenario = replay(Path(w.path))
        assert again.stable == w.outcome.stable
        assert again.bandwidth_hz == pytest.approx(w.outcome.bandwidth_hz, nan_ok=True)
        assert scenario.seed == w.sample.seed
        saved = read_scenario(Path(w.path))
        assert saved.sample == w.sample and saved.outcome.index == w.outcome.index
        assert saved.controller.loop == pi.loop
        np.testing.assert_array_equal(saved.controller.controller.b, pi.controller.b)


def _cheap_dob() -> TorqueController:
    """A DOB at gains near its rule's (the rule's tuning takes seconds)."""
    p, lp = plant_parameters(3, None), paper_control_loop()
    gains = {"kp_rad_s_per_nm": 90.0, "q_cutoff_hz": 2.5}
    k = dob_controller(p, lp, **gains)
    a = analyse_general(k, p, lp, name="DOB (test)")
    return TorqueController(
        name="DOB (test)", kind=ControllerKind.DOB, controller=k, plant_params=p, loop=lp,
        rule="fixed gains (test)", gains=gains, analysis=a, spring=3,
    )  # fmt: skip


@pytest.mark.parametrize("four_input", [False, True])
def test_the_scenario_holds_the_controller_as_its_design_file(pi, four_input, tmp_path):
    """One layout, one reader: the file's ``design`` is a design file (v1 error form, v2 four
    input) that ``read_design_file`` reads; the scenario reader rebuilds the same matrices."""
    tc = _cheap_dob() if four_input else pi
    rep = ReplayableScenario(
        tc.name,
        tc.kind,
        3,
        NOMINAL,
        run_sample(CONFIG, 3, _spec(tc, CONFIG, 3), NOMINAL, linear=False),
    )
    doc = scenario_to_dict(rep, tc)
    assert doc["design"]["version"] == (
        CONTROLLER_FORMAT_VERSION if four_input else DESIGN_FORMAT_VERSION
    )
    alone = tmp_path / "design.json"
    alone.write_text(json.dumps(doc["design"]))
    read = read_design_file(alone)
    assert isinstance(read, TorqueController) == four_input
    path = tmp_path / "worst.json"
    path.write_text(dumps_json(doc))
    saved = read_scenario(path)
    assert saved.controller.kind is tc.kind and saved.controller.loop == tc.loop
    for m in ("a", "b", "c", "d"):
        np.testing.assert_array_equal(
            getattr(saved.controller.controller, m), getattr(tc.controller, m)
        )
    np.testing.assert_equal(dataclasses.astuple(saved.outcome), dataclasses.astuple(rep.outcome))
    again, _ = replay(path)  # the same sample, the same kernel: the same numbers (NaN = NaN)
    np.testing.assert_equal(dataclasses.astuple(again), dataclasses.astuple(rep.outcome))


@pytest.mark.parametrize(
    ("mutate", "where"),
    [
        (lambda d: d.update(format="other"), "format"),
        (lambda d: d.update(version=1), "version"),
        (lambda d: d.pop("sample"), "sample"),
        (lambda d: d.update(kind="dob"), "kind = 'dob'"),
        (lambda d: d["loop"].update(rate_hz=-1.0), "rate_hz"),
        (lambda d: d["design"]["controller"].update(dt=0.5), "design"),
        (lambda d: d.update(spring=7), "spring"),
    ],
)
def test_a_hostile_scenario_file_is_refused_in_one_line(pi, tmp_path, mutate, where):
    rep = ReplayableScenario(
        pi.name,
        pi.kind,
        3,
        NOMINAL,
        run_sample(CONFIG, 3, _spec(pi, CONFIG, 3), NOMINAL, linear=False),
    )
    doc = json.loads(dumps_json(scenario_to_dict(rep, pi)))
    mutate(doc)
    path = tmp_path / "worst.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError) as err:
        read_scenario(path)
    assert str(path) in str(err.value) and where in str(err.value) and "\n" not in str(err.value)


@pytest.mark.slow
def test_the_cli_on_a_scheduler_in_a_separate_process_prints_the_distributions(
    pi, remote_scheduler, remote_client
):
    """``kneesea robustness --scheduler ADDRESS --json`` against a scheduler and worker started
    as separate processes: the JSON has the probabilities, distributions, margins and μ, and
    the same samples on the same kernel in this process (threads) give the same numbers."""
    argv = ["robustness", "--controller", "pi", "--samples", "3", "--json"]
    r = CliRunner().invoke(build_app(), [*argv, "--scheduler", remote_scheduler])
    assert r.exit_code == 0, r.output
    data = json.loads(r.output)
    (c,) = data["controllers"]
    assert c["kind"] == "pi" and c["samples"] == 3 and 0.0 <= c["p_stable"] <= 1.0
    assert {"p05", "p50", "p95"} <= set(c["bandwidth_hz"]) and "z_width_nm_per_rad" in c
    assert "multiplicative_radius" in c["margins"]
    mu = c["mu"]  # structured singular value against k_s, J_eq, k_p, k_i and the delay
    assert 0.0 < mu["peak_lower"] <= mu["peak_upper"] and mu["model_error"] < 0.05
    assert mu["radii"]["stiffness"] == pytest.approx(0.2) and mu["radii"]["delay_samples"] == 1
    assert c["linear_vs_monte_carlo"] in {"agree", "optimistic", "pessimistic"}
    with dask_client(workers=1, processes=False) as local:
        here = run_robustness(
            local, [pi], config=CONFIG, samples=3, seed=0, chunk=3, linear=False, structured=False
        )
    (h,) = here.controllers
    assert h.p_stable == c["p_stable"]  # same samples, same kernel, same answer
    for q in ("p05", "p50", "p95"):
        assert getattr(h.bandwidth_hz, q) == pytest.approx(c["bandwidth_hz"][q], rel=1e-12)


@pytest.mark.parametrize(
    ("args", "option"),
    [(["--samples", "0"], "--samples"), (["--controller", "lqr"], "--controller")],
)
def test_cli_refuses_bad_input_with_exit_2(args, option):
    r = CliRunner().invoke(build_app(), ["robustness", *args])
    assert r.exit_code == 2 and option in r.output and r.output.count("\n") == 1


def test_the_cli_records_its_provenance_in_the_json(tmp_path, monkeypatch):
    """``kneesea robustness`` writes the run's provenance (``kernel_run_provenance``: command
    line, commit, source state, engine, workers, scheduler) beside the results, printed and in
    ``robustness.json`` (the Monte Carlo itself is :func:`run_robustness`'s, stubbed here)."""
    import contextlib
    import sys

    import kneesea.cluster
    import kneesea.experiments.controller_comparison as cc
    import kneesea.experiments.robustness as robustness
    from kneesea.app.provenance import kernel_run_provenance
    from kneesea.experiments.robustness import RobustnessResult

    class Client:
        def scheduler_info(self) -> dict[str, object]:
            return {"workers": {"w0": {}, "w1": {}}}

    monkeypatch.setattr(cc, "controller_set", lambda *a: [])
    monkeypatch.setattr(
        kneesea.cluster, "dask_client", lambda **kw: contextlib.nullcontext(Client())
    )
    done = RobustnessResult((), UncertaintyRanges(), 0, 1.0, 2)
    monkeypatch.setattr(robustness, "run_robustness", lambda *a, **kw: done)
    argv = ["robustness", "--samples", "3", "--json", "--out", str(tmp_path)]
    monkeypatch.setattr(sys, "argv", ["/x/bin/kneesea", *argv])
    r = CliRunner().invoke(build_app(), argv)
    assert r.exit_code == 0, r.output
    data = json.loads(r.output)
    assert data["provenance"] == kernel_run_provenance(2, None, argv)
    assert data["provenance"]["argv"] == ["kneesea", *argv] and data["workers"] == 2
    assert json.loads((tmp_path / "robustness.json").read_text()) == data
