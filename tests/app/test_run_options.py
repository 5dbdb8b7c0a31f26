"""`kneesea run` refuses bad options before anything starts, naming the field and the value."""

import pytest
from typer.testing import CliRunner

from kneesea.app.cli import build_app
from kneesea.app.run_backend import RunOptions


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"rate_hz": 0.0}, r"rate_hz = 0.0 .*\[1, 100000\]"),
        ({"rate_hz": 80.0}, "Nyquist"),  # the 50 Hz filter does not fit under 40 Hz
        ({"duration_s": -1.0}, r"duration_s = -1.0 .*\(0, 86400\]"),
        ({"backend": "foo"}, r"--backend = 'foo' .*must be one of sim, canopen"),
        ({"spring": 4}, r"spring = 4"),
        ({"max_stall_s": 0.0}, r"max_stall_s = 0.0"),
        ({"stiffness_nm_per_rad": -5.0}, r"stiffness_nm_per_rad = -5.0"),
        # the same validator for every kind of option: a torque as a stiffness
        ({"torque_nm": float("nan")}, r"torque_nm = nan .*\[-15, 15\]"),
        ({"stiffness_nm_per_rad": float("nan")}, r"stiffness_nm_per_rad = nan .*\[0, 1000\]"),
        ({"torque_frequency_hz": 0.0}, r"torque_frequency_hz = 0.0"),
        ({"torque_chirp_hz": 25.0}, r"torque_chirp_hz = 25.0 .*\(0, 20\]"),
        ({"torque_chirp_hz": 20.0, "torque_nm": 2.0}, r"--torque-chirp = 20.0 .*--torque"),
        # an injection outside the run would never happen
        ({"duration_s": 1.5, "injections": (("estop", 99.0),)}, r"'estop@99' .*\[0, 1.5\)"),
    ],
)
def test_bad_options_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RunOptions(**kwargs)


def test_cli_reports_bad_rate_without_traceback(tmp_path):
    result = CliRunner().invoke(
        build_app(), ["run", "--duration", "1", "--rate", "0", "--log", str(tmp_path / "l")]
    )
    assert result.exit_code == 2
    assert "--rate = 0.0 is not allowed" in result.output
    assert "Traceback" not in result.output
    assert not (tmp_path / "l").exists()  # nothing was started


@pytest.mark.parametrize(
    "args,line",
    [
        (["--mode", "torque", "--torque", "nan"], "--torque = nan is not allowed: torque (N m)"),
        (["--stiffness", "nan"], "--stiffness = nan is not allowed: stiffness (N m/rad)"),
        (["--inject", "estop@99"], "--inject = 'estop@99' is not allowed: the time must lie in"),
        (["--inject", "warp@1"], "--inject = 'warp@1' is not allowed: unknown fault 'warp'"),
        (["--mode", "walk"], "--mode = 'walk' is not allowed: must be one of zero-torque"),
    ],
)
def test_cli_refuses_each_kind_in_one_line_before_starting(tmp_path, args, line):
    log = tmp_path / "l"
    result = CliRunner().invoke(build_app(), ["run", "--duration", "1.5", "--log", str(log), *args])
    assert result.exit_code == 2
    assert result.stderr == f"error: {line}" + result.stderr.split(line, 1)[1]
    assert result.stderr.count("\n") == 1 and result.stdout == ""
    assert not log.exists()  # nothing was started


def test_a_torque_chirp_is_the_papers_sweep_in_the_log(tmp_path):
    """``kneesea run --mode torque --torque-chirp 20``: the set-point of the log is section
    4.3.1's sweep 0 → 20 → 0 Hz in 20 s, timed from the torque mode's entry (lock-step)."""
    import numpy as np

    from kneesea.app.run_backend import ModeChoice, execute_run
    from kneesea.model.signals import ChirpSpec
    from kneesea.runtime import read_log

    log = tmp_path / "log"
    opts = RunOptions(
        mode=ModeChoice.TORQUE,
        duration_s=5.0,
        log=log,
        torque_amplitude_nm=1.5,
        torque_chirp_hz=20.0,
    )
    execute_run(opts, lock_step=True, echo=lambda _: None)
    df = read_log(log)
    torque = df[(df["mode"] == "torque") & (df["blend_weight"] == 1.0)]
    t0 = float(df.loc[df["events"].str.contains("switch torque"), "t_s"].iloc[0])
    want = ChirpSpec(amplitude=1.5, peak_frequency_hz=20.0, period_s=20.0)(torque["t_s"] - t0)
    got = torque["torque_setpoint_nm"].to_numpy()
    assert len(got) > 300
    assert np.max(np.abs(got - want)) < 1e-6
