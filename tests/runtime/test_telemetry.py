"""Telemetry: every cycle logged, readable by pandas/pyarrow, and a kill -9 loses ≤ 1 s."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pyarrow.dataset as ds
import pytest
from fake_rig import make_rig

from kneesea import __version__
from kneesea.runtime import (
    COLUMNS,
    RuntimeFault,
    TelemetryWriter,
    ZeroTorqueMode,
    read_log,
    read_run_info,
)
from kneesea.runtime.summary import summarize_log
from kneesea.runtime.telemetry import LogError

SRC = Path(__file__).resolve().parents[2] / "src"


def test_runtime_rows_carry_every_column(tmp_path):
    rig = make_rig(walk_start_s=2.5)
    w = TelemetryWriter(tmp_path / "log", config=rig.runtime.config.as_dict())
    rig.runtime.telemetry = w
    w.open()
    rig.runtime.at(4.0, lambda rt: rt.inject(RuntimeFault.TORQUE_SPIKE))
    result = rig.runtime.run(5.0, mode=ZeroTorqueMode(), calibrate=True)
    w.close()
    df = read_log(tmp_path / "log")
    assert list(df.columns) == [c.name for c in COLUMNS]
    assert len(df) == result.cycles == 1000
    assert (df.cycle.diff().dropna() == 1).all()  # every cycle, in order
    assert set(df["mode"]) == {"calibration", "zero-torque"}
    assert df.version.unique().tolist() == [__version__]
    assert df.config_hash.nunique() == 1
    info = read_run_info(tmp_path / "log")
    assert info["config_hash"] == df.config_hash[0]
    assert info["config"]["rate_hz"] == 200.0
    assert "clamp" in set(df.verdict)
    # pandas and pyarrow read the directory as it is.
    assert len(pd.read_parquet(tmp_path / "log")) == 1000
    assert ds.dataset(tmp_path / "log", format="parquet").count_rows() == 1000
    # The summary of the log names what happened.
    text = "\n".join(summarize_log(tmp_path / "log").lines())
    assert "zero-torque" in text and "clamp" in text and "torque-spike" in text


def test_writer_refuses_to_overwrite_a_log(tmp_path):
    w = TelemetryWriter(tmp_path, config={})
    w.open()
    w.append({"t_s": 0.0, "cycle": 0})
    w.close()
    with pytest.raises(LogError, match="holds a log already"):
        TelemetryWriter(tmp_path, config={}).open()


def test_a_second_writer_on_the_same_path_is_refused_while_the_first_runs(tmp_path):
    """Two runs on one log path: the second is refused in one line (the lock), even before
    the first has written a part; once the first has closed, its parts refuse the path."""
    first = TelemetryWriter(tmp_path / "log", config={})
    first.open()
    with pytest.raises(LogError, match="in use by another run") as err:
        TelemetryWriter(tmp_path / "log", config={}).open()
    assert "\n" not in err.value.line()
    first.append({"t_s": 0.0, "cycle": 0})
    first.close()
    with pytest.raises(LogError, match="holds a log already"):
        TelemetryWriter(tmp_path / "log", config={}).open()


def test_an_unwritable_log_path_is_refused_as_input(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(LogError, match="cannot be written"):
        TelemetryWriter(blocker / "log", config={}).open()


CHILD = textwrap.dedent(
    """
    import sys, time
    from kneesea.runtime.telemetry import TelemetryWriter
    w = TelemetryWriter(sys.argv[1], config={"child": True})
    w.open()
    k = 0
    while True:  # a 200 Hz loop: loop time k * 5 ms, paced in real time
        w.append({"t_s": k * 0.005, "cycle": k, "mode": "zero-torque", "verdict": "ok",
                  "knee_angle_rad": 0.1 * k})
        print(k, flush=True)  # after the append: the last line is the last row appended
        k += 1
        time.sleep(0.005)
    """
)


def test_kill_9_loses_at_most_a_quarter_second_and_leaves_the_log_readable(tmp_path):
    """The loss is counted in loop time: the child prints each row's cycle once appended, and
    its last line before the SIGKILL is the last row the loop handed to the writer."""
    log = tmp_path / "log"
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    with subprocess.Popen(
        [sys.executable, "-c", CHILD, str(log)], stdout=subprocess.PIPE, text=True, env=env
    ) as child:
        try:
            assert child.stdout is not None
            for line in child.stdout:
                if int(line) >= 500:
                    break
            child.send_signal(signal.SIGKILL)
            last = max([int(line)] + [int(x) for x in child.stdout.read().split()])
            child.wait(timeout=10)
        finally:
            if child.poll() is None:
                child.kill()
    assert child.returncode == -signal.SIGKILL
    df = read_log(log)  # readable: only complete parts are visible
    assert len(pd.read_parquet(log)) == len(df) > 0
    assert (df.cycle.to_numpy() == range(len(df))).all()  # no gap, nothing half-written
    lost_s = (last - int(df.cycle.iloc[-1])) * 0.005
    # One flush interval (0.1 s) of buffered rows, plus the part being written.
    assert lost_s <= 0.25, lost_s
