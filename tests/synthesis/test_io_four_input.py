"""Four-input controllers (DOB, cascade) in the design file: version 2, round trip bit for bit,
the sampled-loop check recomputed on load, hostile files refused in one line; version 1 as
before; ``kneesea synth`` writes them and ``kneesea run`` runs them (lock-step sim)."""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from kneesea.app.cli import build_app
from kneesea.app.run_backend import ModeChoice, RunOptions, execute_run
from kneesea.control.lti import DiscreteStateSpace
from kneesea.model.params import paper_control_loop
from kneesea.model.validation import InputError
from kneesea.runtime import read_log
from kneesea.synthesis import (
    ControllerDesign,
    DesignFileError,
    UnstableDesignError,
    build_torque_loop,
    load_design,
    read_design_file,
    save_design,
)
from kneesea.synthesis.controllers import (
    ControllerKind,
    TorqueController,
    dob_controller,
    tune_cascade,
)
from kneesea.synthesis.design import plant_parameters
from kneesea.synthesis.general_loop import analyse_general
from kneesea.synthesis.io import (
    CONTROLLER_FORMAT_VERSION,
    controller_from_dict,
    controller_to_dict,
)
from kneesea.units import VelocityUnitReading


@functools.cache
def _tuned(kind: ControllerKind) -> TorqueController:
    """The cascade by its rule; the DOB at gains near its rule's (tuning it takes ~5 s)."""
    if kind is ControllerKind.CASCADE:
        return tune_cascade(3)
    p, lp = plant_parameters(3, None), paper_control_loop()
    gains = {"kp_rad_s_per_nm": 90.0, "q_cutoff_hz": 2.5}
    k = dob_controller(p, lp, **gains)
    return TorqueController(
        name="DOB, spring 3, 200 Hz",
        kind=ControllerKind.DOB,
        controller=k,
        plant_params=p,
        loop=lp,
        rule="fixed gains (test)",
        gains=gains,
        analysis=analyse_general(k, p, lp, name="DOB, spring 3, 200 Hz"),
        spring=3,
    )


@functools.cache
def _cascade_doc() -> str:
    return json.dumps(controller_to_dict(_tuned(ControllerKind.CASCADE)))


def _doc() -> dict[str, Any]:
    return json.loads(_cascade_doc())


def _one_line(err: BaseException) -> str:
    text = str(err)
    assert "\n" not in text and text.strip()
    return text


@pytest.mark.parametrize("kind", [ControllerKind.DOB, ControllerKind.CASCADE])
def test_round_trip_of_each_kind_is_bit_identical(tmp_path: Path, kind: ControllerKind) -> None:
    tc = _tuned(kind)
    path = save_design(tc, tmp_path / f"{kind.value}.json")
    data = json.loads(path.read_text())
    assert (data["version"], data["form"], data["kind"]) == (2, "four-input", kind.value)
    assert data["sampled_check"]["stable"] is True
    assert data["sampled_check"]["variant"] == "as-designed"
    e = read_design_file(path)
    assert isinstance(e, TorqueController)
    for m in "abcd":
        x, y = getattr(tc.controller, m), getattr(e.controller, m)
        assert x.shape == y.shape and x.tobytes() == y.tobytes()
    assert e.controller.dt == tc.controller.dt == tc.loop.sample_time_s
    assert (e.name, e.kind, e.spring, e.rule) == (tc.name, tc.kind, 3, tc.rule)
    assert dict(e.gains) == dict(tc.gains)
    assert e.plant_params == tc.plant_params and e.loop == tc.loop
    # the analysis is recomputed from the matrices, and is the one the tuner accepted
    a, b = tc.analysis, e.analysis
    assert b.stable and (a.max_pole_magnitude, a.phase_margin_deg, a.bandwidth_hz) == (
        b.max_pole_magnitude,
        b.phase_margin_deg,
        b.bandwidth_hz,
    )


def test_error_form_files_of_today_stay_version_1_and_load_as_before(
    tmp_path: Path, pi_designs: Mapping[int, ControllerDesign]
) -> None:
    d = pi_designs[3]
    path = save_design(d, tmp_path / "pi.json")
    assert json.loads(path.read_text())["version"] == 1
    for loaded in (load_design(path), read_design_file(path)):
        assert isinstance(loaded, ControllerDesign)
        assert np.array_equal(loaded.controller.A, d.controller.A)
        assert loaded.pi == d.pi


def test_load_design_refuses_a_four_input_file_in_one_line(tmp_path: Path) -> None:
    path = tmp_path / "c.json"
    path.write_text(_cascade_doc())
    with pytest.raises(DesignFileError, match="four-input controller file") as info:
        load_design(path)
    _one_line(info.value)


def _scaled_output(doc: dict[str, Any], factor: float) -> None:
    k = doc["controller"]
    k["c"] = [[factor * x for x in row] for row in k["c"]]
    k["d"] = [[factor * x for x in row] for row in k["d"]]


def _mutations() -> list[tuple[str, Any, str]]:
    def set_(path: tuple[str, ...], value: Any) -> Any:
        def f(doc: dict[str, Any]) -> None:
            parent = doc
            for key in path[:-1]:
                parent = parent[key]
            parent[path[-1]] = value

        return f

    def drop(key: str) -> Any:
        return lambda doc: doc.pop(key)

    return [
        ("gain x20 (unstable)", lambda doc: _scaled_output(doc, 20.0), "sampled loop is unstable"),
        ("gain x1.1 (record)", lambda doc: _scaled_output(doc, 1.1), "does not match"),
        ("kind pi", set_(("kind",), "pi"), "error-form designs are version 1"),
        ("kind foreign", set_(("kind",), "lqr"), "must be one of"),
        ("form", set_(("form",), "error"), "four-input"),
        ("inputs", set_(("controller", "inputs"), ["e"]), "controller.inputs"),
        ("dt", set_(("controller", "dt"), 0.001), "controller.dt"),
        ("check false", set_(("sampled_check", "stable"), False), "must be true"),
        ("variant", set_(("sampled_check", "variant"), "as-built"), "velocity_unit"),
        ("no check", drop("sampled_check"), "sampled_check"),
        ("gain text", set_(("gains", "integral_gain_rad_s"), "x"), "finite number"),
        ("b as text", set_(("controller", "b"), "hi"), "controller.b"),
        ("too many states", set_(("controller", "a"), np.eye(65).tolist()), "do not conform"),
        ("spring 7", set_(("spring",), 7), "1, 2, 3 or null"),
        ("version 3", set_(("version",), 3), "version"),
        ("loop rate", set_(("loop", "rate_hz"), -5.0), "rate"),
    ]


@pytest.mark.parametrize(("what", "mutate", "message"), _mutations(), ids=lambda x: str(x)[:20])
def test_bad_or_hostile_four_input_files_are_refused_in_one_line(
    tmp_path: Path, what: str, mutate: Any, message: str
) -> None:
    doc = copy.deepcopy(_doc())
    mutate(doc)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(DesignFileError, match=message) as info:
        read_design_file(path)
    assert _one_line(info.value).startswith(f"{path}: ")


def test_too_many_states_are_refused_before_any_analysis() -> None:
    doc = _doc()
    n = 65
    doc["controller"].update(
        a=np.eye(n).tolist(), b=np.zeros((n, 4)).tolist(), c=np.zeros((1, n)).tolist()
    )
    with pytest.raises(DesignFileError, match="at most 64 states"):
        controller_from_dict(doc, "big.json")


def test_the_runtime_gate_refuses_another_rate_or_an_unstable_drive_reading() -> None:
    tc = _tuned(ControllerKind.CASCADE)
    loop = build_torque_loop(tc, tc.loop)
    assert loop.controller is tc.controller and loop.dt == tc.loop.sample_time_s
    with pytest.raises(InputError, match="runs at 200 Hz only"):
        build_torque_loop(tc, dataclasses.replace(tc.loop, rate_hz=1000.0))
    k = tc.controller
    louder = dataclasses.replace(
        tc, controller=DiscreteStateSpace(k.a, k.b, 20 * k.c, 20 * k.d, k.dt)
    )
    with pytest.raises(UnstableDesignError) as info:  # 26 dB beyond its 8 dB gain margin
        build_torque_loop(louder, tc.loop)
    _one_line(info.value)
    # read as rpm, the drive runs 1/9.55 of the command: less gain, still stable
    as_built = paper_control_loop(VelocityUnitReading.AS_BUILT)
    assert build_torque_loop(tc, as_built).controller is tc.controller


def test_synth_writes_a_four_input_file_that_run_runs_on_the_simulated_clock(
    tmp_path: Path,
) -> None:
    out = tmp_path / "cascade.json"
    result = CliRunner().invoke(
        build_app(), ["synth", "--design", "cascade", "--out", str(out), "--json"]
    )
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    assert report["stable_sampled"] is True and report["saved_to"] == str(out)
    tc = read_design_file(out)
    assert isinstance(tc, TorqueController) and tc.kind is ControllerKind.CASCADE
    assert json.loads(out.read_text())["version"] == CONTROLLER_FORMAT_VERSION
    assert dict(tc.gains) == report["gains"]
    assert report["phase_margin_deg"] == pytest.approx(45.0, abs=0.5)  # the rule's target
    _run_on_the_simulated_clock(out, tmp_path / "log", "cascade, spring 3, 200 Hz")


def _run_on_the_simulated_clock(
    design: Path, log: Path, name: str, rate_hz: float = 200.0, duration_s: float = 2.0
) -> Any:
    """``kneesea run --backend sim --mode torque --design FILE --rate R``, lock-step; its log."""
    lines: list[str] = []
    opts = RunOptions(
        mode=ModeChoice.TORQUE, duration_s=duration_s, log=log, design=design, rate_hz=rate_hz
    )
    run = execute_run(opts, lock_step=True, echo=lines.append)
    assert run.exit_code == 0 and run.result.stopped_by == "duration"
    assert f"torque loop: {name} (as-designed)" in lines
    df = read_log(log)
    cycles = round(rate_hz * duration_s)
    assert run.result.cycles == cycles and len(df) >= cycles
    assert np.all(np.isfinite(df.motor_velocity_cmd_rad_s))
    assert df.motor_velocity_cmd_rad_s.abs().max() > 0.0  # the controller commanded something
    return df


def test_a_saved_dob_runs_on_the_simulated_clock(tmp_path: Path) -> None:
    tc = _tuned(ControllerKind.DOB)
    path = save_design(tc, tmp_path / "dob.json")
    _run_on_the_simulated_clock(path, tmp_path / "log", tc.name)


def test_a_four_input_file_tuned_at_1_khz_runs_at_1_khz_on_the_simulated_clock(
    tmp_path: Path,
) -> None:
    """A DOB for the 1 kHz loop (gains of its rule's range; stable there with its margins):
    saved, read back and run lock-step at 1 kHz — 1000 cycles a simulated second, each
    1 ms apart; refused at 200 Hz before anything moves."""
    p = plant_parameters(3, None)
    lp = dataclasses.replace(paper_control_loop(), rate_hz=1000.0)
    gains = {"kp_rad_s_per_nm": 90.0, "q_cutoff_hz": 5.0}
    k = dob_controller(p, lp, **gains)
    name = "DOB, spring 3, 1000 Hz"
    tc = TorqueController(
        name=name, kind=ControllerKind.DOB, controller=k, plant_params=p, loop=lp,
        rule="fixed gains (test)", gains=gains, analysis=analyse_general(k, p, lp, name=name),
        spring=3,
    )  # fmt: skip
    assert tc.analysis.stable and (tc.analysis.phase_margin_deg or 0.0) > 45.0
    path = save_design(tc, tmp_path / "dob-1k.json")
    df = _run_on_the_simulated_clock(path, tmp_path / "log", name, rate_hz=1000.0, duration_s=1.0)
    t = np.asarray(df.t_s, dtype=float)  # each cycle's due time
    assert np.allclose(np.diff(t[:1000]), 1e-3, rtol=1e-9)  # the simulated clock's 1 ms
    argv = ["run", "--duration", "1", "--rate", "200", "--design", str(path)]
    result = CliRunner().invoke(build_app(), argv)
    assert result.exit_code == 2 and "runs at 1000 Hz only" in result.output


def test_synth_refuses_a_controller_whose_sampled_loop_is_unstable(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The gate in ``kneesea synth``: one line, exit 2, no file (the rules themselves accept
    only stable loops, so an unstable one is made by scaling a tuned controller)."""
    import kneesea.synthesis.controllers as controllers

    tc = _tuned(ControllerKind.CASCADE)
    k = tc.controller
    louder = DiscreteStateSpace(k.a, k.b, 20 * k.c, 20 * k.d, k.dt)
    bad = dataclasses.replace(
        tc, controller=louder, analysis=analyse_general(louder, tc.plant_params, tc.loop)
    )
    monkeypatch.setattr(controllers, "tune_cascade", lambda *a, **kw: bad)
    out = tmp_path / "c.json"
    result = CliRunner().invoke(build_app(), ["synth", "--design", "cascade", "--out", str(out)])
    assert result.exit_code == 2
    lines = [x for x in result.output.splitlines() if x.strip()]
    assert len(lines) == 1 and "is not stable in the sampled loop" in lines[0], result.output
    assert not out.exists()


def test_run_refuses_a_four_input_file_at_another_rate_before_anything_moves(
    tmp_path: Path,
) -> None:
    path = tmp_path / "c.json"
    path.write_text(_cascade_doc())
    argv = ["run", "--duration", "1", "--rate", "1000", "--design", str(path)]
    result = CliRunner().invoke(build_app(), argv)
    assert result.exit_code == 2
    assert "runs at 200 Hz only" in result.output
    assert "torque loop:" not in result.output
