"""Fig. 13 and tracking plots; the ``kneesea synth`` command through typer's CliRunner."""

import json

import pytest
from matplotlib.figure import Figure
from typer.testing import CliRunner

from kneesea.app.cli import build_app
from kneesea.model.params import paper_control_loop
from kneesea.synthesis import load_design
from kneesea.synthesis.plots import plot_sensitivity_bounds, plot_tracking_responses

REQUIRED = {
    "gamma",
    "order",
    "variant",
    "stable_sampled",
    "bandwidth_hz_continuous",
    "bandwidth_hz_sampled",
    "gain_margin_db",
    "phase_margin_deg",
}


def test_figures_are_saved(tmp_path, paper_designs, sampled_designs, pi_designs):
    fig = plot_sensitivity_bounds(paper_designs[1], tmp_path / "fig13.png")
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    assert (tmp_path / "fig13.png").stat().st_size > 10_000
    fig = plot_tracking_responses(
        [paper_designs[1], sampled_designs[1], pi_designs[1]],
        paper_control_loop(),
        path=tmp_path / "t.png",
    )
    assert len(fig.axes[0].lines) == 4  # three designs and the −3 dB line
    with pytest.raises(ValueError, match="not an H-infinity design"):
        plot_sensitivity_bounds(pi_designs[1])


def run(*args):
    result = CliRunner().invoke(build_app(), ["synth", *args])
    return result


def test_cli_paper_json():
    r = run("--spring", "1", "--design", "paper", "--json")
    assert r.exit_code == 0, r.output
    data = json.loads(r.output)
    assert set(data) >= REQUIRED
    assert data["variant"] == "as-designed" and data["rate_hz"] == 200.0
    assert data["stable_sampled"] is False and data["bandwidth_hz_sampled"] is None
    assert "stable_sampled" in data["notes"] and "bandwidth_hz_sampled" in data["notes"]
    assert data["order"] == 5 and data["gamma"] > data["gamma_optimal"] > 0


def test_cli_as_built_pi_with_outputs(tmp_path):
    out = tmp_path / "pi.json"
    r = run(
        "--spring",
        "3",
        "--design",
        "pi",
        "--variant",
        "as-built",
        "--json",
        "--out",
        str(out),
        "--plots",
        str(tmp_path / "figs"),
    )
    assert r.exit_code == 0, r.output
    data = json.loads(r.output)
    assert data["gamma"] is None and "gamma" in data["notes"]
    assert data["variant"] == "as-built" and data["stable_sampled"] is True
    assert load_design(out).pi.proportional_rad_s_per_nm == pytest.approx(data["pi_gains"]["kp"])
    assert all((tmp_path / "figs" / p.split("/")[-1]).exists() for p in data["plots"])


def test_cli_sampled_table_output():
    r = run("--spring", "2", "--design", "sampled")
    assert r.exit_code == 0, r.output
    assert "stable_sampled" in r.output and "bandwidth_hz_continuous" in r.output


def test_cli_bad_inputs():
    assert run("--spring", "4").exit_code == 2
    assert run("--design", "lqr").exit_code == 2
    r = run("--rate", "80")  # 50 Hz filter above Nyquist
    assert r.exit_code == 2 and "--rate = 80.0 is not allowed" in r.output
    assert "above 100 Hz (the Nyquist rate of the 50 Hz torque filter)" in r.output
