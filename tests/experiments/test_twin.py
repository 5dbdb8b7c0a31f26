"""The digital twin: synthetic recordings made with hidden parameter values are fitted back
within the reported uncertainty; bad recordings are refused in one line."""

from __future__ import annotations

import json
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from kneesea.app.cli import build_app
from kneesea.experiments.config import ExperimentConfig, apply_overrides
from kneesea.experiments.registry import LoopVariant
from kneesea.experiments.twin import (
    RecordingSetError,
    Session,
    SessionKind,
    fit_twin,
    read_sessions,
    simulate_session,
    write_recording,
)
from kneesea.experiments.unpublished import apply_unpublished
from kneesea.identification import ChirpSpec

HIDDEN = {"peak_current": 7.0, "delay": 2.0}
NOISE_NM = 0.05


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 10 s, 5 N m chirp against a held output, simulated with hidden values, plus noise."""
    d = tmp_path_factory.mktemp("recordings")
    x = ChirpSpec(amplitude=5.0, peak_frequency_hz=12.0, period_s=10.0, repeats=1).samples(200.0)
    zeros = np.zeros(len(x.values))
    like = Session(
        "chirp", SessionKind.TORQUE, 200.0, 3, LoopVariant.AS_BUILT, x.values, zeros, zeros
    )
    hidden = apply_unpublished(ExperimentConfig(), HIDDEN)
    write_recording(d / "chirp", simulate_session(like, hidden), like, noise_nm=NOISE_NM, seed=7)
    return d


def test_the_fit_recovers_hidden_values_within_its_uncertainty(recordings: Path) -> None:
    sessions = read_sessions(recordings)
    assert [s.kind for s in sessions] == [SessionKind.TORQUE]
    assert sessions[0].variant is LoopVariant.AS_BUILT and sessions[0].spring == 3
    fit = fit_twin(sessions, parameters=("peak_current",), delays=(1, 2))
    assert fit.values["delay"] == HIDDEN["delay"]
    sd = fit.std["peak_current"]
    assert 0 < sd < 0.5
    assert abs(fit.values["peak_current"] - HIDDEN["peak_current"]) <= 3 * sd
    # the replay at the fit leaves the added noise, nothing more
    assert fit.sessions["chirp"] == pytest.approx(NOISE_NM, rel=0.15)
    assert fit.delay_costs[2] < fit.delay_costs[1]
    # white noise: the sandwich is Gauss–Newton's interval, not wider than twice it
    assert 0.5 <= sd / fit.std_gauss_newton["peak_current"] <= 2.0


@pytest.mark.parametrize("other", [7.0, 7.5])
def test_sessions_that_disagree_widen_the_interval_to_their_spread(
    recordings: Path, tmp_path: Path, other: float
) -> None:
    """The fixture's chirp (peak current 7 A) beside a second one made with ``other``: sessions
    that agree leave the interval as it is (random-effects τ = 0); a device whose parameter
    differs between the sessions — a model difference that looks like a change of the
    parameter, which no one session's residual shows — gives an interval that covers both
    values, not the sandwich's, which does not."""
    import shutil

    shutil.copytree(recordings / "chirp", tmp_path / "a")
    (like,) = read_sessions(recordings)
    hidden = apply_unpublished(ExperimentConfig(), {**HIDDEN, "peak_current": other})
    write_recording(tmp_path / "b", simulate_session(like, hidden), like, noise_nm=NOISE_NM, seed=8)
    fit = fit_twin(read_sessions(tmp_path), parameters=("peak_current",), delays=(2,))
    value, sd = fit.values["peak_current"], fit.std["peak_current"]
    pooled = fit.between_sessions["peak_current"]
    if other == HIDDEN["peak_current"]:
        assert pooled["tau"] == 0.0 and not fit.notes
        assert abs(value - other) <= 3 * sd < 0.05
    else:
        assert pooled["tau"] > 0.1 and sd == pooled["std"]
        assert all(abs(value - v) <= 2 * sd for v in (7.0, other))
        assert sd < other - 7.0  # as wide as the spread, not wider
        assert fit.std_gauss_newton["peak_current"] < 0.05  # which would not cover


def test_calibrate_command_writes_a_config_reproduce_reads(
    recordings: Path, tmp_path: Path
) -> None:
    out = tmp_path / "twin.toml"
    result = CliRunner().invoke(
        build_app(),
        [
            "calibrate",
            "--recordings",
            str(recordings),
            "--parameters",
            "peak_current",
            "--json",
            "--out",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["paths"]["peak_current"] == "sea.drive.peak_current_a"
    cfg = apply_overrides(ExperimentConfig(), tomllib.loads(out.read_text()))
    assert cfg.sea.drive.peak_current_a == pytest.approx(data["values"]["peak_current"])
    assert cfg.loop.delay_samples == int(data["values"]["delay"])
    # synth reads the same file (the delay enters the sampled design's loop)
    synth = CliRunner().invoke(
        build_app(), ["synth", "--design", "sampled", "--config", str(out), "--json"]
    )
    assert synth.exit_code == 0, synth.output
    assert json.loads(synth.stdout)["stable_sampled"] is True


@pytest.mark.parametrize(
    ("args", "where"),
    [
        (["calibrate"], "--recordings/--paper: give exactly one"),
        (
            ["calibrate", "--recordings", "."],
            "--recordings = '.' is not allowed: must hold telemetry",
        ),
        (["calibrate", "--recordings", "missing-dir"], "--recordings = 'missing-dir'"),
        (["calibrate", "--paper", "--variant", "sideways"], "--variant = 'sideways'"),
    ],
)
def test_bad_input_is_one_line_exit_2(args: list[str], where: str, tmp_path: Path) -> None:
    import os

    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        result = CliRunner().invoke(build_app(), args)
    finally:
        os.chdir(cwd)
    assert result.exit_code == 2, (result.output, result.exception)
    assert result.stderr.startswith(f"error: {where}"), result.stderr
    assert result.stderr.count("\n") == 1


def test_unknown_parameter_and_unreplayable_mode_are_refused(
    recordings: Path, tmp_path: Path
) -> None:
    result = CliRunner().invoke(
        build_app(), ["calibrate", "--recordings", str(recordings), "--parameters", "k_s"]
    )
    assert result.exit_code == 2 and "--parameters = 'k_s'" in result.stderr
    import shutil

    import pandas as pd

    bad = tmp_path / "pos"
    shutil.copytree(recordings / "chirp", bad)
    for part in bad.glob("part-*.parquet"):
        df = pd.read_parquet(part)
        df["mode"] = "trajectory"
        df.to_parquet(part)
    with pytest.raises(RecordingSetError, match="must be one mode of torque"):
        read_sessions(bad)


def test_an_impedance_session_recovers_the_hidden_velocity_filter(tmp_path: Path) -> None:
    """An operator moves the output (angles on whole encoder counts, so the log's encoder
    angle is the angle that moved it); k_v = 30, b_v = 10: the filter of θ̇ shows."""
    import math

    from kneesea.identification import RandomSpec

    res = 2 * math.pi / 2000
    a = (
        RandomSpec(
            rms=0.05,
            max_frequency_hz=3.0,
            min_frequency_hz=0.1,
            duration_s=10.0,
            seed=3,
            filter_order=1,
        )
        .samples(200.0)
        .values
    )
    angle = np.round(a / res) * res
    zeros = np.zeros(len(angle))
    like = Session(
        "imp",
        SessionKind.IMPEDANCE,
        200.0,
        3,
        LoopVariant.AS_BUILT,
        zeros,
        zeros,
        angle,
        30.0,
        10.0,
    )
    hidden = apply_unpublished(ExperimentConfig(), {"velocity_filter": 8.0})
    write_recording(tmp_path / "imp", simulate_session(like, hidden), like, noise_nm=NOISE_NM)
    (session,) = read_sessions(tmp_path)
    assert session.kind is SessionKind.IMPEDANCE and session.damping_nm_s_per_rad == 10.0
    fit = fit_twin([session], parameters=("velocity_filter",), delays=None)
    sd = fit.std["velocity_filter"]
    assert 0 < sd < 0.5
    assert abs(fit.values["velocity_filter"] - 8.0) <= 3 * sd


@pytest.fixture(scope="module")
def saturated_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, list[str]]:
    """(log, config, what the run said): ``kneesea run --torque-chirp 20 --torque-amplitude 5``
    for 7 s (lock-step, simulated clock; the simulated person walking) with the drive's peak
    current 8 A in its ``--config``: the drive sits at its limit from the session's second
    second on, and the replay is not reproducible from about its fourth."""
    from kneesea.app.run_backend import ModeChoice, RunOptions, execute_run

    d = tmp_path_factory.mktemp("saturated")
    cfg = d / "hidden.toml"
    cfg.write_text("[sea.drive]\npeak_current_a = 8.0\n[loop]\ndelay_samples = 2\n")
    log = d / "recordings" / "chirp"
    opts = RunOptions(
        mode=ModeChoice.TORQUE,
        duration_s=7.0,
        log=log,
        config=cfg,
        torque_chirp_hz=20.0,
        torque_amplitude_nm=5.0,
    )
    said: list[str] = []
    execute_run(opts, lock_step=True, echo=said.append)
    return log, cfg, said


def test_run_reads_the_config_the_twin_writes(saturated_run: tuple[Path, Path, list[str]]) -> None:
    """``kneesea run --config``: the simulated actuator of the run is the configured one — a
    drive limited to 8 A holds a 5 N m chirp against the walking person at 8 A, not at the
    EPOS 24/5's 10 A (lock-step, simulated clock)."""
    from kneesea.runtime import read_log

    log, cfg, said = saturated_run
    # the drive's delay is its own one period: the file's 2 is said not to be applied
    assert [s for s in said if "not applied" in s] == [
        f"note: {cfg}: loop.delay_samples = 2 is not applied: the drive acts one period "
        "after the set-point"
    ]
    current = read_log(log)["current_a"].to_numpy()
    assert np.nanmax(np.abs(current)) <= 8.0 + 1e-6
    assert np.nanmax(np.abs(current)) > 7.99  # it is at the limit


def test_the_peak_current_of_a_saturated_run_log_is_within_its_interval(
    saturated_run: tuple[Path, Path, list[str]],
) -> None:
    """The drive's peak current hidden at 8 A in a chirp of ``kneesea run`` that holds the
    drive at its limit (the EPOS node's plant, another simulator than the twin's kernel): the
    interval covers 8 A at 2 σ and is at most 1 % of it (before: 7.991 ± 0.002 A on a 12 s
    chirp, 4 σ short). Where a replay is not reproducible throughout, the linearised sandwich
    is not the spread of the estimate — here it would miss 8 A by more than 2 of its σ — and
    the interval is the block jackknife's, with the twin's resolution at the limit."""
    import math

    from kneesea.experiments.twin import AT_LIMIT_RESOLUTION

    log, _, _ = saturated_run
    fit = fit_twin(read_sessions(log.parent), parameters=("peak_current",), delays=(1,))
    value, sd = fit.values["peak_current"], fit.std["peak_current"]
    assert fit.reproducible["chirp"] < 0.9  # the case in point: not reproducible throughout
    assert abs(value - 8.0) <= 2 * sd
    assert sd <= 0.01 * 8.0
    jackknife = fit.std_jackknife["peak_current"]
    assert jackknife > fit.std_sandwich["peak_current"]
    # a fitted peak current takes up all of a difference in the limit
    assert fit.std_at_limit["peak_current"] == pytest.approx(AT_LIMIT_RESOLUTION * value, rel=0.2)
    assert sd == pytest.approx(math.hypot(jackknife, fit.std_at_limit["peak_current"]))
    assert abs(value - 8.0) > 2 * fit.std_sandwich["peak_current"]


def test_calibrate_fits_a_log_of_kneesea_run_itself(tmp_path: Path) -> None:
    """A log `kneesea run` writes (lock-step sim backend, simulated clock; the EPOS node's
    plant, another simulator than the twin's kernel): the calibration and the stop's idle
    rows around the torque session are left out, and the fit, replayed on the kernel, finds
    the node's one-period delay and the gear efficiency hidden in the run's ``--config`` — a
    parameter the torque loop rejects (it moves the torque by 0.002 N m rms over its whole
    range) — with an interval that covers it (a quantised replay gave 0.690 ± 0.0002) and
    that is not wider than a twentieth of the admissible range [0.5525, 0.75]."""
    from kneesea.app.run_backend import ModeChoice, RunOptions, execute_run
    from kneesea.experiments.twin import UNCERTAINTY_ESTIMATOR
    from kneesea.runtime import read_log

    hidden = tmp_path / "hidden.toml"
    hidden.write_text("[sea.gear]\nefficiency = 0.7\n")
    log = tmp_path / "recordings" / "sine"
    opts = RunOptions(mode=ModeChoice.TORQUE, duration_s=6.0, log=log, config=hidden)
    execute_run(opts, lock_step=True, echo=lambda _: None)
    modes = read_log(log)["mode"]
    assert {"calibration", "torque"} <= set(modes)
    (session,) = read_sessions(log.parent)
    assert session.kind is SessionKind.TORQUE
    assert len(session.torque_measured_nm) == int((modes == "torque").sum())
    result = CliRunner().invoke(
        build_app(),
        ["calibrate", "--recordings", str(log.parent), "--parameters", "gear_efficiency", "--json"],
    )
    assert result.exit_code == 0, result.output
    fit = json.loads(result.stdout)
    assert fit["values"]["delay"] == 1.0  # the sim node's one period
    value, sd = fit["values"]["gear_efficiency"], fit["std"]["gear_efficiency"]
    assert abs(value - 0.7) <= 2 * sd
    assert 0 < sd <= (0.75 - 0.5525) / 20
    assert fit["uncertainty"]["estimator"] == UNCERTAINTY_ESTIMATOR
    assert fit["uncertainty"]["std_gauss_newton"]["gear_efficiency"] > 0


def _run_json_set(log: Path, key: str, value: object) -> None:
    p = log / "_run.json"
    info = json.loads(p.read_text())
    info["config"]["options"][key] = value
    p.write_text(json.dumps(info))


def _drop_column(log: Path, column: str) -> None:
    import pandas as pd

    for part in log.glob("part-*.parquet"):
        pd.read_parquet(part).drop(columns=[column]).to_parquet(part)


@pytest.mark.parametrize(
    ("spoil", "where"),
    [
        (lambda log: _run_json_set(log, "spring", "three"), "_run.json options.spring = 'three'"),
        (lambda log: _run_json_set(log, "rate_hz", -200), "loop rate = -200.0"),
        (lambda log: _run_json_set(log, "variant", "sideways"), "options.variant = 'sideways'"),
        (lambda log: _drop_column(log, "knee_angle_rad"), "needs the columns knee_angle_rad"),
        (lambda log: _drop_column(log, "mode"), "must hold rows with a 'mode' column"),
    ],
)
def test_a_spoilt_recording_is_one_line_exit_2(
    recordings: Path, tmp_path: Path, spoil: Callable[[Path], None], where: str
) -> None:
    import shutil

    log = tmp_path / "recs" / "chirp"
    shutil.copytree(recordings / "chirp", log)
    spoil(log)
    result = CliRunner().invoke(build_app(), ["calibrate", "--recordings", str(log.parent)])
    assert result.exit_code == 2, (result.output, result.exception)
    assert result.stderr.startswith("error: ") and result.stderr.count("\n") == 1
    assert where in result.stderr, result.stderr


def test_a_parameter_named_twice_is_refused(recordings: Path) -> None:
    result = CliRunner().invoke(
        build_app(),
        ["calibrate", "--recordings", str(recordings), "--parameters", "peak_current,peak_current"],
    )
    assert result.exit_code == 2 and "must name each parameter once" in result.stderr


def test_an_impedance_session_of_kneesea_run_is_replayed_along_its_gait_trajectory(
    tmp_path: Path,
) -> None:
    """``kneesea run --mode impedance`` (lock-step, sim backend) pulls the knee towards the
    gait trajectory it logs (``desired_angle_rad``): the replay does the same, and finds the
    runtime's own 20 Hz knee-velocity filter and the node's one-period delay. Without the
    trajectory the replay's law pulls towards 0 rad and misses by 14 N m rms."""
    from kneesea.app.run_backend import ModeChoice, RunOptions, execute_run

    log = tmp_path / "recordings" / "imp"
    opts = RunOptions(
        mode=ModeChoice.IMPEDANCE,
        duration_s=6.0,
        log=log,
        stiffness_nm_per_rad=30.0,
        damping_nm_s_per_rad=2.0,
    )
    execute_run(opts, lock_step=True, echo=lambda _: None)
    (session,) = read_sessions(log.parent)
    assert session.kind is SessionKind.IMPEDANCE and session.desired_angle_rad is not None
    assert float(np.ptp(session.desired_angle_rad)) > 0.5  # a gait, not a fixed point
    fit = fit_twin([session], parameters=("velocity_filter",), delays=(0, 1, 2))
    assert fit.values["delay"] == 1.0
    assert fit.sessions["imp"] < 0.05  # N m rms, of a 0.7 N m rms torque
    assert abs(fit.values["velocity_filter"] - 20.0) <= max(3 * fit.std["velocity_filter"], 0.05)


def test_a_reproduce_log_gives_its_spring_and_variant_by_its_run_name(
    recordings: Path, tmp_path: Path
) -> None:
    """The runtime engine of ``kneesea reproduce`` writes each run as a telemetry log whose
    ``_run.json`` names the run (``torque_bandwidth.spring1.as_built``), not ``kneesea run``'s
    options: its chirps are recordings of spring 1, as built, not of the default spring 3."""
    import shutil

    log = tmp_path / "torque_bandwidth.spring1.as_built"
    shutil.copytree(recordings / "chirp", log)
    info = json.loads((log / "_run.json").read_text())
    info["config"] = {"run": log.name, "rate_hz": 200.0, "source": "kneesea reproduce"}
    (log / "_run.json").write_text(json.dumps(info))
    (session,) = read_sessions(log)
    assert session.spring == 1 and session.variant is LoopVariant.AS_BUILT


def test_a_saturated_chirp_replays_only_where_the_loop_is_reproducible() -> None:
    """Why a 5 N m chirp of ``kneesea run`` (the person walking) replays only to 0.7 N m rms:
    held at its current limit, the loop amplifies any difference — on the kernel itself, a
    10⁻⁴ N m change of the reference grows to more than 0.1 N m rms within two seconds of
    saturation — so no replay matches such a stretch sample by sample. The twin leaves those
    samples out of the time series (:func:`reproducible_samples`); a 1.5 N m chirp, below
    the limit, keeps every sample. (6 s on the kernel, the output swung ± 0.5 rad.)"""
    import dataclasses

    from kneesea.experiments.twin import (
        SENSITIVE_NM,
        _loop_for,
        replay_config,
        reproducible_samples,
    )
    from kneesea.model.signals import ChirpSpec

    cfg = replay_config(apply_unpublished(ExperimentConfig(), {"delay": 1.0}))
    t = np.arange(1200) / 200.0
    swing = 0.5 * np.sin(2 * np.pi * 0.9 * t)
    zeros = np.zeros(len(t))

    def chirp(amplitude: float) -> Session:
        ref = ChirpSpec(amplitude=amplitude, peak_frequency_hz=20.0, period_s=20.0)(t)
        return Session(
            "c", SessionKind.TORQUE, 200.0, 3, LoopVariant.AS_DESIGNED, ref, zeros, swing
        )

    design = _loop_for(cfg, chirp(1.5))
    assert reproducible_samples(chirp(1.5), cfg, design).all()
    big = chirp(5.0)
    ok = reproducible_samples(big, cfg, design)
    a = simulate_session(big, cfg, design)
    limited = np.asarray(a.column("current_limited_fraction"))
    assert ok[:600].all() and 0.2 < 1 - ok.mean() < 0.8  # the first 3 s, then not all
    assert limited[~ok].mean() > 0.9  # where it is not, the drive sits at its limit
    nudged = dataclasses.replace(big, torque_reference_nm=big.torque_reference_nm + 1e-4)
    b = simulate_session(nudged, cfg, design)
    diff = np.asarray(a.column("torque_measured_nm")) - np.asarray(b.column("torque_measured_nm"))
    late = np.sqrt(np.mean(np.square(diff[1000:])))
    assert late > 10 * SENSITIVE_NM


def test_a_recording_no_replay_reproduces_is_one_line_exit_2(
    recordings: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """No sample a replay reproduces and no coherent bin: nothing to fit, said in one line."""
    from kneesea.experiments import twin

    monkeypatch.setattr(twin, "MIN_COHERENCE", 1.1)
    monkeypatch.setattr(
        twin, "reproducible_samples", lambda s, *_: np.zeros(len(s.angle_rad), dtype=bool)
    )
    result = CliRunner().invoke(build_app(), ["calibrate", "--recordings", str(recordings)])
    assert result.exit_code == 2, (result.output, result.exception)
    assert result.stderr.count("\n") == 1
    assert "every replay here diverges at the current limit" in result.stderr


def test_the_frequency_response_is_a_residual_only_where_the_replay_is_reproducible() -> None:
    """A record's frequency response averages over all of it, so where a replay is not
    reproducible throughout, only its longest reproducible stretch gives one (none if it is
    shorter than MIN_FRF_SAMPLES)."""
    from kneesea.experiments.twin import MIN_FRF_SAMPLES, _frf_span

    ok = np.ones(2000, dtype=bool)
    assert _frf_span(ok) == slice(None)
    ok[700:900] = False
    ok[1500:1600] = False
    assert _frf_span(ok) == slice(0, 700)
    ok[:] = False
    ok[100 : 100 + MIN_FRF_SAMPLES - 1] = True
    assert _frf_span(ok) is None
    ok[1000 : 1000 + MIN_FRF_SAMPLES] = True
    assert _frf_span(ok) == slice(1000, 1000 + MIN_FRF_SAMPLES)


def test_a_fitted_peak_current_takes_up_the_resolution_at_the_limit_also_on_its_bound() -> None:
    """The twin's resolution at the limit, propagated through the fit (J⁺ b): on a residual
    linear in the peak current, a fitted peak current takes up exactly 0.1 % of its value —
    also at 10 A, the upper bound of its range, where the difference is one-sided."""
    from kneesea.experiments.twin import AT_LIMIT_RESOLUTION, _taken_up_at_limit

    a = np.linspace(-1.0, 1.0, 7)
    for peak in (8.0, 10.0):
        cfg = apply_unpublished(ExperimentConfig(), {"peak_current": peak})
        jac = (5.0 * a)[:, None]  # dr/du, u = (I - 5 A) / 5 A
        taken = _taken_up_at_limit(jac, cfg, lambda c: a * c.sea.drive.peak_current_a)
        assert 5.0 * taken[0] == pytest.approx(AT_LIMIT_RESOLUTION * peak, rel=1e-9)
