"""``kneesea sensitivity --sobol``: refused input in one line, and an analysis merged into the
output file at once with its provenance (the command, the commit), resumable."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from kneesea.app.cli import build_app
from kneesea.app.provenance import SourceState


@pytest.mark.parametrize(
    ("args", "where"),
    [
        (["--sobol", "48"], "--sobol = 48"),
        (["--sobol", "8", "--sobol-n", "torque_bandwidth=12"], "--sobol-n = 'torque_bandwidth=12'"),
        (["--sobol", "8", "--sobol-n", "reference_motion=8"], "--sobol-n = 'reference_motion=8'"),
        (["--sobol", "8", "--experiments", "torque_bandwith"], "--experiments = 'torque_bandwith'"),
        (["--sobol", "8", "--variant", "as-wished"], "--variant = 'as_wished'"),
    ],
)
def test_bad_sobol_options_are_refused_before_anything_runs(
    tmp_path: Path, args: list[str], where: str
) -> None:
    result = CliRunner().invoke(build_app(), ["sensitivity", *args, "--out", str(tmp_path)])
    assert result.exit_code == 2, result.output
    assert result.stderr.startswith(f"error: {where}")
    assert len(result.stderr.splitlines()) == 1
    assert not (tmp_path / "sobol.json").exists()


def test_an_analysis_is_merged_into_the_file_with_its_command_and_commit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "sobol.json"
    other = {  # an analysis made before, by another command: it stays
        "experiment": "torque_tracking",
        "variant": "as_designed",
        "N": 8,
        "seed": 2015,
        "quick": True,
        "runs": 64,
        "elapsed_s": 5.0,
        "provenance": {"commit": "abc1234", "command": "kneesea sensitivity --sobol 8"},
    }
    kept = {"id": "torque_tracking.resisting.rms_error.as_designed", "S1": [0.5]}
    settings = {"method": "sobol", "quick": True, "resamples": 200, "variants": ["as_designed"]}
    path.write_text(json.dumps({"settings": settings, "experiments": [other], "outputs": [kept]}))
    argv = ["sensitivity", "--sobol", "4", "--experiments", "hinf_synthesis"]
    argv += ["--workers", "1", "--out", str(tmp_path)]
    monkeypatch.setattr(sys, "argv", ["kneesea", *argv])
    result = CliRunner().invoke(build_app(), argv)
    assert result.exit_code == 0, result.output
    doc = json.loads(path.read_text())
    gamma, tracking = doc["experiments"]  # registry order
    assert tracking == other
    assert gamma["experiment"] == "hinf_synthesis" and gamma["runs"] == 0
    prov = gamma["provenance"]
    assert prov["command"] == "kneesea " + " ".join(argv) and prov["argv"] == ["kneesea", *argv]
    assert prov["source"] in {s.value for s in SourceState}
    assert doc["provenance"]["source_clean"] is False  # the older analysis does not say
    assert prov["commit"] != "" and prov["workers"] == 1
    assert len(prov["load_average_1_5_15min"]) == 3
    assert doc["provenance"]["commands"] == [prov["command"], other["provenance"]["command"]]
    ids = [o["id"] for o in doc["outputs"]]
    assert ids == [f"hinf_gamma.spring{n}" for n in (1, 2, 3)] + [kept["id"]]
    assert all(o["ST"] == [0.0] * len(o["names"]) for o in doc["outputs"][:3])
    # --resume: what the file holds at this N is not run again
    again = CliRunner().invoke(build_app(), [*argv, "--resume"])
    assert again.exit_code == 0, again.output
    assert "0 analyses" in again.output
    assert json.loads(path.read_text())["experiments"][0]["provenance"] == prov
