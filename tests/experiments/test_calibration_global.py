"""The global joint calibration (differential evolution) on stand-in models with known
answers: it recovers a hidden point from the training half only, over a piecewise cost a
gradient fit cannot use, records its trace and says whether its criterion was met."""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pytest

from kneesea.experiments.calibration import (
    Half,
    calibrate_global,
    ids_of,
    load_calibration,
)
from kneesea.experiments.registry import LoopVariant, result_spec
from kneesea.experiments.unpublished import unpublished

V = LoopVariant.AS_BUILT
EFF, PEAK = unpublished("gear_efficiency"), unpublished("peak_current")


_TRAIN = {rid: result_spec(rid).paper for rid in ids_of(Half.TRAINING, V)}
_HELD = {rid: result_spec(rid).paper for rid in ids_of(Half.HELD_OUT, V)}


def _step(u: float) -> float:
    return math.floor(u * 20) / 20


def _stand_in(values: Mapping[str, float]) -> dict[str, float | None]:
    """Training numbers = paper × a staircase (piecewise constant: zero gradient almost
    everywhere): the torque bandwidths in the efficiency, the damping numbers in the peak
    current, both × (1 + 0.05 delay); the paper's on the steps u ∈ [0.55, 0.6) of the
    efficiency and [0.5, 0.55) of the peak current, at delay 0. Held out: paper × 1.3."""
    e = _step(EFF.to_unit(values["gear_efficiency"]))
    p = _step(PEAK.to_unit(values["peak_current"]))
    d = 1 + 0.05 * values.get("delay", 1.0)
    out: dict[str, float | None] = {}
    for rid, paper in _TRAIN.items():
        assert paper is not None
        f = 1 + (e - 0.55) if rid.startswith("torque_bandwidth") else 1 + 0.5 * (p - 0.5)
        out[rid] = paper * f * d
    for rid, paper in _HELD.items():
        assert paper is not None
        out[rid] = paper * 1.3
    return out


def test_differential_evolution_finds_the_hidden_point_of_a_staircase(tmp_path: Path) -> None:
    seen: list[dict[str, float]] = []

    def model(values: Mapping[str, float]) -> dict[str, float | None]:
        seen.append(dict(values))
        out = _stand_in(values)
        for rid in _HELD:  # the fit must never use these
            out[rid] = math.nan
        return out

    res = calibrate_global(
        model,
        V,
        parameters=("gear_efficiency", "peak_current"),
        delays=(0, 2),
        population=6,
        generations=80,
        tol=0.01,
        seed=3,
        full_model=_stand_in,
    )
    # on the step of the staircase that holds the hidden point (1/20 of each range)
    assert _step(EFF.to_unit(res.values["gear_efficiency"])) == pytest.approx(0.55)
    assert _step(PEAK.to_unit(res.values["peak_current"])) == pytest.approx(0.5)
    assert res.values["delay"] == 0.0
    assert res.within(Half.TRAINING) == len(res.half(Half.TRAINING))
    assert all(r.calibrated == pytest.approx(1.3 * r.paper) for r in res.half(Half.HELD_OUT))
    s = res.settings
    assert s["converged"] is True and s["generations_run"] < 80
    trace = s["trace"]
    assert len(trace) == s["generations_run"]
    best = [t["best"] for t in trace]
    assert all(b2 <= b1 + 1e-15 for b1, b2 in itertools.pairwise(best))
    assert trace[-1]["spread"] <= 0.01
    assert res.cost == pytest.approx(best[-1])
    # every run of the fit is an admissible point: delay whole, values within range
    assert all(p["delay"] in (0.0, 1.0, 2.0) for p in seen)
    assert all(EFF.low <= p["gear_efficiency"] <= EFF.high for p in seen)
    back = load_calibration(res.save(tmp_path / "c.json"))
    assert back.settings["trace"] == trace and back.values == res.values


def test_a_start_point_enters_the_population_and_a_short_run_says_not_converged() -> None:
    start = {"gear_efficiency": 0.7, "peak_current": 9.0, "delay": 2.0}
    first: list[dict[str, float]] = []

    def model(values: Mapping[str, float]) -> dict[str, float | None]:
        first.append(dict(values))
        return _stand_in(values)

    res = calibrate_global(
        model,
        V,
        parameters=("gear_efficiency", "peak_current"),
        population=4,
        generations=1,
        tol=1e-12,
        start=start,
    )
    assert first[0] == pytest.approx(start)
    assert res.settings["converged"] is False
    assert res.n_evaluations == 12 + 12 + 2  # initial population, one generation, both halves


def _bowl(values: Mapping[str, float]) -> dict[str, float | None]:
    """Training numbers = paper × a smooth bowl in the unit coordinates of the efficiency and
    the peak current (minimum at 0.4 and 0.7, at delay 0); held out: paper × 1.3."""
    e = EFF.to_unit(values["gear_efficiency"]) - 0.4
    p = PEAK.to_unit(values["peak_current"]) - 0.7
    f = math.exp(e * e + 0.5 * p * p) * (1 + 0.05 * values.get("delay", 1.0))
    out: dict[str, float | None] = {rid: paper * f for rid, paper in _TRAIN.items()}
    out.update({rid: paper * 1.3 for rid, paper in _HELD.items()})
    return out


_BOWL = {"parameters": ("gear_efficiency", "peak_current"), "population": 6, "tol": 0.01}


def test_a_run_resumed_in_two_segments_continues_its_trace_and_converges(
    tmp_path: Path,
) -> None:
    one = calibrate_global(_bowl, V, generations=60, **_BOWL)  # type: ignore[arg-type]
    first = calibrate_global(_bowl, V, generations=8, **_BOWL)  # type: ignore[arg-type]
    assert first.settings["converged"] is False
    ran: list[dict[str, float]] = []

    def counted(values: Mapping[str, float]) -> dict[str, float | None]:
        ran.append(dict(values))
        return _bowl(values)

    # through the file, as `kneesea calibrate --resume` does
    saved = load_calibration(first.save(tmp_path / "first.json"))
    rest = calibrate_global(counted, V, generations=52, resume=saved, **_BOWL)  # type: ignore[arg-type]
    s, npop = rest.settings, first.settings["population"]
    trace = s["trace"]
    # the trace goes on: same first segment, generation numbers and evaluations continue
    assert trace[:8] == first.settings["trace"]
    assert [t["generation"] for t in trace] == list(range(1, len(trace) + 1))
    assert (
        len(trace) == s["generations_run"] == 8 + rest.provenance["segments"][-1]["generations_run"]
    )
    # the resumed population is not run again: the first new generation costs one population
    assert trace[8]["evaluations"] == first.n_evaluations + npop
    assert rest.n_evaluations == first.n_evaluations + len(ran)
    assert len(rest.provenance["segments"]) == 2
    best = [t["best"] for t in trace]
    assert all(b2 <= b1 + 1e-15 for b1, b2 in itertools.pairwise(best))
    # the criterion is met, says so, and the point is the one of a single run
    assert one.settings["converged"] is True
    assert s["converged"] is True and trace[-1]["spread"] <= _BOWL["tol"]
    e = np.asarray(s["final_energies"])
    assert s["converged"] == bool(np.std(e) <= 0.01 * abs(float(np.mean(e))))
    assert rest.cost <= first.cost
    assert rest.cost == pytest.approx(one.cost, rel=0.02)
    assert EFF.to_unit(rest.values["gear_efficiency"]) == pytest.approx(0.4, abs=0.05)
    assert PEAK.to_unit(rest.values["peak_current"]) == pytest.approx(0.7, abs=0.07)
    assert rest.values["delay"] == one.values["delay"] == 0.0
    assert s["stall"]["window"] == 10


def test_resuming_for_no_generation_evaluates_the_saved_result_again() -> None:
    first = calibrate_global(_bowl, V, generations=3, **_BOWL)  # type: ignore[arg-type]
    again = calibrate_global(_bowl, V, generations=0, resume=first, **_BOWL)  # type: ignore[arg-type]
    assert again.values == first.values and again.cost == first.cost
    assert again.settings["trace"] == first.settings["trace"]
    assert again.n_evaluations == first.n_evaluations + 2  # both halves at the point only


def test_a_mismatched_or_old_resume_file_is_refused_in_one_line(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from kneesea.app.cli import build_app
    from kneesea.experiments.calibration import check_resumable
    from kneesea.model.validation import InputError

    first = calibrate_global(_bowl, V, generations=1, **_BOWL)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="variant = 'as_built' is not allowed"):
        check_resumable(first, LoopVariant.AS_DESIGNED, ("gear_efficiency", "peak_current"))
    with pytest.raises(InputError, match="parameters = 'gear_efficiency,peak_current'"):
        calibrate_global(_bowl, V, resume=first)
    path = first.save(tmp_path / "toy.json")
    shipped_old = tmp_path / "old.json"
    doc = __import__("json").loads(path.read_text(encoding="utf-8"))
    del doc["settings"]["final_population"]
    shipped_old.write_text(__import__("json").dumps(doc), encoding="utf-8")
    for args, where in [
        (["--resume", str(path), "--variant", "as-designed"], "resumed calibration variant"),
        (["--resume", str(path)], "resumed calibration parameters"),
        (["--resume", str(shipped_old)], "resumed calibration: has no saved final population"),
        (["--resume", str(tmp_path / "missing.json")], ""),
        (["--resume", str(path), "--start", str(path)], "--start/--resume"),
        (["--generations", "0"], "--generations = 0"),
    ]:
        result = CliRunner().invoke(build_app(), ["calibrate", "--paper", *args])
        assert result.exit_code == 2, (args, result.output, result.exception)
        assert result.stderr.startswith("error: "), result.stderr
        assert where in result.stderr and result.stderr.count("\n") == 1, result.stderr


def test_a_run_stopped_midway_resumes_from_its_last_checkpoint(tmp_path: Path) -> None:
    saved: list[Path] = []

    def keep(r: object) -> None:
        from kneesea.experiments.calibration import CalibrationResult

        assert isinstance(r, CalibrationResult)
        saved.append(r.save(tmp_path / f"ckpt{len(saved) + 1}.json"))

    whole = calibrate_global(_bowl, V, generations=6, checkpoint=keep, **_BOWL)  # type: ignore[arg-type]
    assert len(saved) == 6  # one per generation
    ckpt = load_calibration(saved[2])  # as if stopped during generation 4
    assert ckpt.settings["checkpoint"] is True and ckpt.rows == ()
    assert ckpt.settings["generations_run"] == 3
    assert ckpt.settings["trace"] == whole.settings["trace"][:3]
    assert ckpt.cost == ckpt.settings["trace"][-1]["best"]
    rest = calibrate_global(_bowl, V, generations=3, resume=ckpt, **_BOWL)  # type: ignore[arg-type]
    assert rest.settings["checkpoint"] is False and rest.rows
    assert [t["generation"] for t in rest.settings["trace"]] == [1, 2, 3, 4, 5, 6]
    assert rest.settings["trace"][:3] == whole.settings["trace"][:3]
    assert rest.cost <= ckpt.cost
    segs = rest.provenance["segments"]
    assert [s.get("checkpoint", False) for s in segs] == [True, False]
    assert [s["generations_run"] for s in segs] == [3, 3]


def test_a_resume_from_another_model_runs_the_saved_population_again(tmp_path: Path) -> None:
    import json

    from kneesea.experiments.calibration import energies_differ, model_libraries

    libs = {"python": "3.11.9", "numpy": "1.26.4", "scipy": "1.13.1"}
    first = calibrate_global(
        _bowl, V, generations=3, fingerprint="sha256:a", libraries=libs, **_BOWL
    )  # type: ignore[arg-type]
    assert first.settings["model_fingerprint"] == "sha256:a"
    assert first.settings["model_libraries"] == libs
    assert first.provenance["segments"][-1]["model_libraries"] == libs
    npop = first.settings["population"]
    doc = json.loads(first.save(tmp_path / "a.json").read_text(encoding="utf-8"))
    for name, key in [("old", "model_fingerprint"), ("nolibs", "model_libraries")]:
        made_before = json.loads(json.dumps(doc))  # a file made before this was recorded
        del made_before["settings"][key]
        (tmp_path / f"{name}.json").write_text(json.dumps(made_before), encoding="utf-8")
    newer = {**libs, "scipy": "1.14.0"}
    for name, fp, lib, reused, why in [
        ("a", "sha256:a", libs, True, None),
        ("a", "sha256:b", libs, False, "fingerprint sha256:a, this source's sha256:b"),
        ("old", "sha256:a", libs, False, "fingerprint not recorded, this source's sha256:a"),
        ("a", "sha256:a", newer, False, "scipy 1.13.1, this environment's 1.14.0"),
        ("nolibs", "sha256:a", libs, False, "library versions not recorded"),
    ]:
        ran: list[dict[str, float]] = []

        def counted(
            values: Mapping[str, float], ran: list[dict[str, float]] = ran
        ) -> dict[str, float | None]:
            ran.append(dict(values))
            return _bowl(values)

        saved = load_calibration(tmp_path / f"{name}.json")
        assert energies_differ(saved, fp, lib) == why
        rest = calibrate_global(
            counted, V, generations=1, resume=saved, fingerprint=fp, libraries=lib, **_BOWL
        )  # type: ignore[arg-type]
        # one generation and both halves; from another model the saved population first
        assert len(ran) == (0 if reused else npop) + npop + 2, (name, fp, lib)
        seg = rest.provenance["segments"][-1]
        assert seg["reused_energies"] is reused and seg["model_fingerprint"] == fp
        assert seg["model_libraries"] == lib == rest.settings["model_libraries"]
        assert rest.settings["model_fingerprint"] == fp
        if not reused:  # the bowl is the same model: running it again gives the same energies
            assert rest.settings["trace"][-1]["best"] <= first.cost
        # the docs' convergence table marks the segment that ran its population again
        from kneesea.app.report_calibration import convergence_markdown

        row = convergence_markdown([rest]).splitlines()[-1]
        assert f"| 4 (3 + 1{'' if reused else '†'}) | {rest.n_evaluations} |" in row, row
    # by default this environment's versions, the interpreter's and numpy's among them
    here = calibrate_global(_bowl, V, generations=1, **_BOWL)  # type: ignore[arg-type]
    assert here.settings["model_libraries"] == model_libraries()
    assert model_libraries()["numpy"] == np.__version__


def test_the_training_model_runs_the_training_experiments_inside_the_fingerprint() -> None:
    import inspect

    import kneesea
    from kneesea.experiments.calibration import (
        FINGERPRINT_EXCLUDED,
        TRAINING_EXPERIMENTS,
        TrainingModel,
    )
    from kneesea.experiments.sensitivity import section_45_specs

    for variant in LoopVariant:
        tasks = TrainingModel(variant).tasks
        assert {t.experiment for t in tasks} == TRAINING_EXPERIMENTS
        assert all(t.variant in (None, variant) for t in tasks)
        computed = {s.id for s in section_45_specs((variant,)) if s.task in tasks}
        assert set(ids_of(Half.TRAINING, variant)) <= computed
        assert not computed & set(ids_of(Half.HELD_OUT, variant))
    # its source is part of what model_fingerprint hashes
    root = Path(kneesea.__file__).resolve().parent
    rel = Path(inspect.getfile(TrainingModel)).resolve().relative_to(root)
    assert not any(rel.as_posix().startswith(x + "/") for x in FINGERPRINT_EXCLUDED)


def test_the_model_fingerprint_follows_the_model_source_only(tmp_path: Path) -> None:
    from kneesea.experiments.calibration import model_fingerprint

    root = tmp_path / "kneesea"
    for rel in ("sim/kernel.py", "app/report.py", "experiments/data/calibration.as_built.json"):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text("x = 1\n", encoding="utf-8")
    fp = model_fingerprint.__wrapped__  # uncached: the tree changes below
    before = fp(root)
    (root / "app/report.py").write_text("x = 2\n", encoding="utf-8")
    (root / "experiments/data/calibration.as_built.json").write_text("{}", encoding="utf-8")
    (root / "sim/__pycache__").mkdir()
    (root / "sim/__pycache__/kernel.pyc").write_bytes(b"\0")
    assert fp(root) == before  # presentation, shipped results and caches are not the model
    (root / "sim/kernel.py").write_text("x = 2\n", encoding="utf-8")
    assert fp(root) != before
    assert model_fingerprint() == model_fingerprint() != before  # the package's own
