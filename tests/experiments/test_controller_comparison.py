"""The controller comparison: the physical envelope in closed form, the nonlinear bandwidth
under it, the 4-input controllers in the compiled kernel, and ``kneesea compare``."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from kneesea.app.cli import build_app
from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.controller_comparison import (
    AMPLITUDES_NM,
    controller_set,
    sine_bandwidth,
    torque_loop_for,
)
from kneesea.experiments.envelope import _voltage_needed, large_signal_envelope
from kneesea.experiments.torque_bandwidth import large_torque_limit_hz
from kneesea.model.params import paper_sea
from kneesea.synthesis.controllers import ControllerKind

SEA = paper_sea(3)
CONFIG = ExperimentConfig()


def test_envelope_is_its_closed_forms():
    a = 5.0
    e = large_signal_envelope(SEA, a)
    ks, j = SEA.spring.model_stiffness_nm_per_rad, SEA.equivalent_inertia_kg_m2
    n, kt = SEA.gear.ratio, SEA.motor.torque_constant_nm_per_a
    square = 4 / math.pi
    assert e.current_limited_hz == pytest.approx(
        large_torque_limit_hz(a, ks, j, square * SEA.drive.peak_current_a * kt * n)
    )
    tau = a / math.sqrt(2)
    # ω_m = N ω τ/k_s at the speed limit
    w = 2 * math.pi * e.speed_limited_hz
    assert n * w * tau / ks == pytest.approx(square * SEA.motor.max_speed_rad_s)
    v_max = square * SEA.drive.supply_voltage_v * SEA.drive.max_output_voltage_fraction
    assert _voltage_needed(SEA, tau, e.voltage_limited_hz) == pytest.approx(v_max, rel=1e-9)
    assert _voltage_needed(SEA, tau, 0.99 * e.voltage_limited_hz) < v_max
    assert e.bandwidth_hz == min(e.current_limited_hz, e.voltage_limited_hz, e.speed_limited_hz)


def test_envelope_narrows_with_amplitude():
    env = [large_signal_envelope(SEA, a) for a in AMPLITUDES_NM]
    bw = [e.bandwidth_hz for e in env]
    assert all(x > y for x, y in itertools.pairwise(bw))
    assert all(e.continuous_current_limited_hz < e.current_limited_hz for e in env)


@pytest.fixture(scope="module")
def controllers():
    kinds = (ControllerKind.PI, ControllerKind.DOB, ControllerKind.CASCADE)
    return {tc.kind: tc for tc, _ in controller_set(CONFIG, 3, 200.0, kinds)}


@pytest.mark.parametrize("kind", [ControllerKind.PI, ControllerKind.DOB, ControllerKind.CASCADE])
def test_nonlinear_bandwidth_stays_under_the_physical_envelope(controllers, kind):
    tc = controllers[kind]
    freqs = tuple(np.geomspace(2.0, 30.0, 7))
    res = sine_bandwidth(CONFIG, SEA, torque_loop_for(tc, SEA, CONFIG), tc.loop, 5.0, freqs)
    assert res.bandwidth_hz is not None, res.reason
    assert res.bandwidth_hz <= res.envelope.bandwidth_hz
    assert res.peak_current_fraction == pytest.approx(1.0, abs=0.02)  # the current limit binds


def test_dob_tracks_a_small_slow_sine_in_the_kernel(controllers):
    tc = controllers[ControllerKind.DOB]
    res = sine_bandwidth(CONFIG, SEA, torque_loop_for(tc, SEA, CONFIG), tc.loop, 1.0, (1.0,))
    assert res.gains[0] == pytest.approx(1.0, abs=0.1)


def test_compare_refuses_a_bad_rate_with_exit_2():
    r = CliRunner().invoke(build_app(), ["compare", "--rate", "50", "--json"])
    assert r.exit_code == 2
    assert r.output.count("\n") == 1 and "--rate = 50" in r.output


@pytest.mark.slow
def test_compare_json_lists_every_controller_with_bandwidths_and_z_width(tmp_path):
    r = CliRunner().invoke(build_app(), ["compare", "--quick", "--json", "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    data = json.loads(r.output)
    entries = data["entries"]
    assert {e["kind"] for e in entries} == {k.value for k in ControllerKind}
    for e in entries:
        assert set(e["bandwidth_at_amplitude_hz"]) == {f"{a:g}" for a in AMPLITUDES_NM}
        assert "with_wearer_nm_per_rad" in e["z_width"]
        if e["stable"]:
            for a, bw in e["bandwidth_at_amplitude_hz"].items():
                if bw is not None:  # 2 %: the simulated spring is up to 1 % stiffer in
                    # compression than the model's k_s, and the crossing is interpolated
                    assert bw <= 1.02 * e["envelope_at_amplitude_hz"][a]
    for imp in data["improvements"]:  # each one really beats the published entry
        pub = next(e for e in entries if e["kind"] == "paper")
        assert imp["bandwidth_hz"] >= (pub["bandwidth_at_amplitude_hz"]["5"] or 0.0)
    assert (tmp_path / "index.html").read_text().count("<figure") >= 4
    assert json.loads((tmp_path / "comparison.json").read_text()) == data
    # the file reads back (reproduce's report shows it) and writes out the same JSON
    from kneesea.app.report_comparison import comparison_report
    from kneesea.experiments.controller_comparison import Comparison
    from kneesea.model.files import dumps_json

    assert "commit" in data["provenance"]  # what made it, beside what it is:
    result = {k: v for k, v in data.items() if k != "provenance"}
    assert json.loads(dumps_json(Comparison.from_dict(data).to_dict())) == result
    out = tmp_path / "reproduce"
    (out / "comparison").mkdir(parents=True)
    (out / "comparison" / "comparison.json").write_text(r.output)
    rep = comparison_report(out)
    assert [s.title for s in rep.sections] == ["Torque controllers compared"]
    assert str(out / "comparison" / "comparison.json") in rep.sections[0].paragraphs[-1]
    assert len(rep.sections[0].table) == 1 + len(entries) and len(rep.figures) >= 4


def _entry(kind, bw5, z_sim, spring=3):  # type: ignore[no-untyped-def]
    from kneesea.experiments.controller_comparison import (
        AmplitudeBandwidth,
        ComparedController,
        ZWidth,
        ZWidthCheck,
    )
    from kneesea.experiments.registry import LoopVariant

    env = large_signal_envelope(SEA, 5.0)
    return ComparedController(
        name=kind.value,
        kind=kind,
        spring=spring,
        rate_hz=200.0,
        variant=LoopVariant.AS_DESIGNED,
        rule="",
        gains={},
        stable=True,
        small_signal_bandwidth_hz=20.0,
        gain_margin_db=6.0,
        phase_margin_deg=45.0,
        peak_sensitivity_db=5.0,
        peak_tracking_db=1.0,
        bandwidth=(AmplitudeBandwidth(5.0, bw5, "", env, 1.0, ()),),
        intrinsic_damping_nm_s_per_rad=0.5,
        z_width=ZWidth(0.0, 100.0, 0.5, -0.1, 30.0, ZWidthCheck((z_sim,), (0.5,), z_sim)),
    )


def test_improvements_are_better_on_one_and_not_worse_on_the_other():
    from kneesea.experiments.controller_comparison import Comparison, ComparisonSettings

    c = Comparison(
        entries=(
            _entry(ControllerKind.PAPER, 8.0, 100.0),
            _entry(ControllerKind.PI, 9.0, 120.0),  # better on both
            _entry(ControllerKind.DOB, 9.5, 90.0),  # faster, but a narrower Z-width
            _entry(ControllerKind.CASCADE, 8.0, 130.0),  # as fast, wider Z-width
            _entry(ControllerKind.SAMPLED, 9.9, 150.0, spring=2),  # no published entry there
        ),
        settings=ComparisonSettings(),
    )
    got = {i.kind: i.on for i in c.improvements()}
    assert got == {
        ControllerKind.PI: ("bandwidth", "Z-width"),
        ControllerKind.CASCADE: ("Z-width",),
    }
    assert c.to_dict()["improvements"][0]["published_bandwidth_hz"] == 8.0
    from kneesea.model.files import dumps_json

    assert Comparison.from_dict(json.loads(dumps_json(c.to_dict()))) == c


def test_reproduces_report_shows_the_shipped_comparison():
    """The comparison shipped in kneesea/experiments/data is read back whole and becomes a
    section (one row per controller, spring and rate) and a figure per quantity."""
    from kneesea.app.report_comparison import comparison_report

    rep = comparison_report(None)
    (sec,) = rep.sections
    rows = sec.table[1:]
    assert {r[0].split()[0] for r in rows} == {k.value for k in ControllerKind}
    assert len(rows) == len(ControllerKind) * 3 * 2  # springs 1-3, 200 Hz and 1 kHz
    assert "made by `kneesea compare --out " in sec.paragraphs[-1]
    assert "at commit " in sec.paragraphs[-1] and "(source: " in sec.paragraphs[-1]
    assert {f.key for f in rep.figures} >= {"cmp-bandwidth", "cmp-zwidth", "cmp-damping"}


def test_a_comparison_written_before_its_provenance_is_said_by_its_note(tmp_path, monkeypatch):
    """A comparison.json of an earlier kneesea (a typed ``made_by`` note, no provenance) is
    still shown, with what its note says."""
    import kneesea.app.report_comparison as report_comparison
    from kneesea.app.report_calibration import shipped

    data = json.loads(shipped("comparison.json").read_text())
    del data["provenance"]
    data["made_by"] = {"command": "kneesea compare --out DIR", "commit": "0d77963", "date": "d"}
    (tmp_path / "comparison").mkdir()
    (tmp_path / "comparison" / "comparison.json").write_text(json.dumps(data))
    monkeypatch.setattr(report_comparison, "comparison_figures", lambda c: [])
    (sec,) = report_comparison.comparison_report(tmp_path).sections
    assert "made by `kneesea compare --out DIR` at commit 0d77963 (d);" in sec.paragraphs[-1]


def test_compare_records_its_provenance_in_the_json_and_the_report(tmp_path, monkeypatch):
    """``kneesea compare`` writes the command line, the commit and the source's state (the
    one record of :mod:`kneesea.app.provenance`) into its JSON and its report, and
    reproduce's report says them (the comparison itself: the shipped one, not recomputed)."""
    import html
    import sys

    import kneesea.app.report_comparison as report_comparison
    import kneesea.experiments.controller_comparison as cc
    from kneesea.app.provenance import current_provenance
    from kneesea.app.report_calibration import shipped

    shipped_run = cc.Comparison.from_dict(json.loads(shipped("comparison.json").read_text()))
    monkeypatch.setattr(cc, "compare_controllers", lambda settings: shipped_run)
    monkeypatch.setattr(report_comparison, "comparison_figures", lambda c: [])
    out = tmp_path / "reproduce" / "comparison"
    argv = ["compare", "--spring", "3", "--json", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", ["/somewhere/bin/kneesea", *argv])
    r = CliRunner().invoke(build_app(), argv)
    assert r.exit_code == 0, r.output
    prov = json.loads(r.output)["provenance"]
    now = current_provenance(argv).as_dict()
    assert prov == now and prov["argv"] == ["kneesea", *argv]
    assert prov["commit"] not in ("", "?") and prov["source"]
    assert json.loads((out / "comparison.json").read_text())["provenance"] == prov
    said = f"`kneesea compare --spring 3 --json --out {out}` at commit {prov['commit']}"
    page = (out / "index.html").read_text()  # the text escaped as the report escapes it
    assert html.escape(f"Made by {said} (source: {prov['source']}).") in page
    (sec,) = report_comparison.comparison_report(tmp_path / "reproduce").sections
    assert f"made by {said} (source: {prov['source']})" in sec.paragraphs[-1]
