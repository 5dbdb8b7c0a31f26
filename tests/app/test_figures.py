"""The report's figures read well (issue 13, item 7): every phase curve on one branch without
±360° jumps, legends beside the axes (never over the data: the frequency responses, the
time series, Figs. 7, 13, 18, 19, 21 and the controller comparison's), each computed model in
the colour of the measurement it models, and symbols' subscripts as mathtext (τ_l^d drawn as
$\tau_l^d$, not as the raw text)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from matplotlib.colors import to_rgba
from scipy import signal

from kneesea.app.figures import frf_figure, png_bytes
from kneesea.identification import FRFSettings, estimate_frf

RATE = 200.0


def _damping_like(gain: float, seed: int) -> tuple[object, np.ndarray, np.ndarray]:
    """τ = −b θ̇ through a lag: a phase that sits at ±180°, where a wrapped phase jumps."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(40_000)
    b, a = signal.butter(2, 6.0, fs=RATE)
    y = -gain * signal.lfilter(b, a, x) + 0.05 * rng.standard_normal(x.size)
    frf = estimate_frf(x, y, RATE, FRFSettings(segment_length=1024))
    f = np.linspace(0.05, 10.0, 200)
    _, h = signal.freqz(b, a, worN=f, fs=RATE)
    return frf, f, -gain * h


def test_phases_on_one_branch_legend_beside_models_in_their_curves_colour() -> None:
    curves, models = [], []
    for k, gain in enumerate((5.0, 10.0, 15.0)):
        frf, f, h = _damping_like(gain, k)
        curves.append((f"b_v = {gain:g}", frf))
        models.append((f"b_v = {gain:g} (linear)", f, h))
    fig = frf_figure(
        curves,
        max_frequency_hz=10.0,
        models=models,
        model_of=[0, 1, 2],
        magnitude_label="|τ_l/θ̇_l| (dB)",
    )
    png_bytes(fig)  # lay the figure out as the report does
    ax_m, ax_p, _ = fig.axes[:3]
    phases = [line.get_ydata() for line in ax_p.get_lines()]
    assert len(phases) == 9  # H1, H2 of three curves, three models
    for ph in phases:
        ph = np.asarray(ph, dtype=float)
        assert np.max(np.abs(np.diff(ph))) < 90.0  # unwrapped: no ±360° jump
    means = [float(np.mean(np.asarray(ph, dtype=float))) for ph in phases]
    assert max(means) - min(means) < 90.0  # one branch for all (near ±180° here)
    # the legend lies outside every axes
    renderer = fig.canvas.get_renderer()
    legend = ax_m.get_legend().get_window_extent(renderer)
    for ax in fig.axes[:3]:
        assert not legend.overlaps(ax.get_window_extent(renderer))
    # a model takes the colour of its measurement (dotted), not one black for all
    lines = ax_m.get_lines()
    solid = {line.get_label(): to_rgba(line.get_color()) for line in lines if line.get_ls() == "-"}
    dotted = {line.get_label(): to_rgba(line.get_color()) for line in lines if line.get_ls() == ":"}
    for label, colour in solid.items():
        assert dotted[f"{label} (linear)"] == colour
    assert len(set(dotted.values())) == 3
    # symbols as mathtext, in the axis label and the legend
    assert ax_m.get_ylabel() == r"|$\tau_{l}$/$\dot{\theta}_{l}$| (dB)"
    assert _raw_symbols(fig) == []
    assert "$b_{v}$ = 5" in [t.get_text() for t in ax_m.get_legend().get_texts()]


def _raw_symbols(fig: object) -> list[str]:
    """Every label, title and legend entry of ``fig`` with a subscript or superscript
    written as plain text (``τ_l``, ``k_v``, ``^d``) outside mathtext."""
    texts: list[str] = []
    for ax in fig.axes:  # type: ignore[attr-defined]
        texts += [ax.get_xlabel(), ax.get_ylabel(), ax.get_title()]
        legend = ax.get_legend()
        if legend is not None:
            texts += [t.get_text() for t in legend.get_texts()]
    raw = re.compile(r"(?<![\w\\])[A-Za-zτθσγω]\u0307?[_^]")
    return [t for t in texts if raw.search(re.sub(r"\$[^$]*\$", "", t))]


def test_fig21_legends_lie_beside_the_data_and_symbols_are_mathtext(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Fig. 21 (four panels: knee angle and torques, free and pushing) with curves over the
    whole of each axes: no legend overlaps an axes, and no label holds a raw subscript."""
    from kneesea.app import report_figures
    from kneesea.experiments.outcome import TaskOutcome
    from kneesea.experiments.registry import ExperimentId, LoopVariant, Task, ids_for_task

    drawn: list[object] = []
    monkeypatch.setattr(report_figures, "png_base64", lambda fig: drawn.append(fig) or "")
    t = np.arange(0.0, 6.6, 0.01)
    stance = (t % 2.2) < 1.3
    series = {
        "time_s": t,
        "stiffness_nm_per_rad": np.where(stance, 100.0, 25.0),
        "angle_reference_rad": 0.6 * np.sin(2 * np.pi * t / 2.2),
        "knee_angle_rad": 0.6 * np.sin(2 * np.pi * t / 2.2 - 0.2),
        "torque_nm": 10.0 * np.sin(2 * np.pi * t / 1.1),
        "human_torque_nm": 8.0 * np.cos(2 * np.pi * t / 1.1),
    }
    task = Task(ExperimentId.VARIABLE_IMPEDANCE, 3, LoopVariant.AS_BUILT)
    outcome = TaskOutcome(
        task=task,
        values=dict.fromkeys(ids_for_task(task), 0.1),
        series={"free": series, "pushing": series},
    )
    (figure,) = report_figures.fig21([outcome])
    assert figure.key == "fig21_as_built"
    (fig,) = drawn
    assert _legends_off_the_axes(fig) == 4
    assert _raw_symbols(fig) == []


def _legends_off_the_axes(fig: object) -> int:
    """Lay ``fig`` out as the report does (the layout is in inches: a low dpi is enough) and
    check that every legend, of an axes or of the figure, lies inside the figure and overlaps
    no axes (so no plotted point); the number of legends."""
    from kneesea.app.minor_ticks import minor_ticks_as_lines

    fig.set_dpi(30)  # type: ignore[attr-defined]
    minor_ticks_as_lines(fig)  # type: ignore[arg-type]  # as png_bytes does, without the pixels
    fig.draw_without_rendering()  # type: ignore[attr-defined]
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]  # type: ignore[attr-defined]
    legends += list(fig.legends)  # type: ignore[attr-defined]
    page = fig.bbox  # type: ignore[attr-defined]
    for legend in legends:
        box = legend.get_window_extent(renderer)
        assert page.x0 - 1 <= box.x0 and box.x1 <= page.x1 + 1, "legend cut off"
        assert page.y0 - 1 <= box.y0 and box.y1 <= page.y1 + 1, "legend cut off"
        for ax in fig.axes:  # type: ignore[attr-defined]
            assert not box.overlaps(ax.get_window_extent(renderer)), legend.get_texts()[0]
    return len(legends)


def _outcome(experiment: object, spring: int | None, **kw: object) -> object:
    from kneesea.experiments.outcome import TaskOutcome
    from kneesea.experiments.registry import LoopVariant, Task, ids_for_task

    variant = kw.pop("variant", LoopVariant.AS_BUILT)
    task = Task(experiment, spring, variant)  # type: ignore[arg-type]
    return TaskOutcome(task=task, values=dict.fromkeys(ids_for_task(task), 0.1), **kw)  # type: ignore[arg-type]


def _paper_figure_outcomes() -> list[object]:
    """Outcomes with the series Figs. 7, 13, 18 and 19 draw, spread over their whole axes."""
    from kneesea.experiments.registry import ExperimentId as E

    d = np.linspace(-0.03, 0.03, 25)
    points = {"deflection_rad": d, "torque_nm": 80.0 * d, "loading": (d > 0).astype(float)}
    fits = {
        "compression_fit": {"slope": 85.0, "intercept": -0.4},
        "extension_fit": {"slope": 82.0, "intercept": 0.4},
        "compensation": {
            "compression_slope_nm_per_rad": 85.0,
            "compression_offset_nm": -0.4,
            "extension_slope_nm_per_rad": 82.0,
            "extension_offset_nm": 0.4,
        },
    }
    w = np.geomspace(1e-3, 1e6, 60)
    s = 1.0 / (1.0 + 1.0 / (w / 10.0))
    fig13 = {
        "frequency_rad_s": w,
        "sensitivity": s,
        "sensitivity_bound": 2 * s,
        "control_sensitivity": s * 500,
        "control_sensitivity_bound": s * 1000,
    }
    t = np.linspace(0.0, 10.0, 400)
    sine = np.sin(2 * np.pi * 0.1 * t)
    walk = {
        "time_s": t,
        "knee_angle_rad": sine,
        "knee_velocity_rad_s": np.cos(t),
        "interaction_torque_nm": -0.5 * np.cos(t),
    }
    track = {
        "time_s": t,
        "knee_angle_rad": 0.02 * sine,
        "torque_reference_nm": 6 * sine,
        "torque_nm": 5.8 * sine,
        "torque_error_nm": 0.2 * sine,
    }
    return [
        *(
            _outcome(
                E.SPRING_CHARACTERISATION, n, variant=None, series={"points": points}, data=fits
            )
            for n in (1, 2, 3)
        ),
        *(_outcome(E.HINF_SYNTHESIS, n, variant=None, series={"fig13": fig13}) for n in (1, 2, 3)),
        _outcome(
            E.ZERO_TORQUE_WALKING,
            3,
            series={"walk": walk},
            data={"fit": {"slope": -0.5, "intercept": 0.0}},
        ),
        _outcome(E.TORQUE_TRACKING, 3, series={"resisting": track, "compliant": track}),
    ]


@pytest.mark.parametrize(
    ("name", "legends"), [("fig7", 1), ("fig13", 1), ("fig18", 1), ("fig19", 1)]
)
def test_paper_figures_legends_lie_off_the_data(
    name: str, legends: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Figs. 7, 13, 18, 19: one legend for the figure, outside every axes and inside the page
    (their panels share their entries), and no raw subscript."""
    from kneesea.app import report_figures

    drawn: list[object] = []
    monkeypatch.setattr(report_figures, "png_base64", lambda fig: drawn.append(fig) or "")
    made = getattr(report_figures, name)(_paper_figure_outcomes())
    assert len(made) == 1 and made[0].key.startswith(name)
    (fig,) = drawn
    assert _legends_off_the_axes(fig) == legends
    assert _raw_symbols(fig) == []


def test_comparison_figures_legends_lie_off_the_data(monkeypatch: pytest.MonkeyPatch) -> None:
    """The controller comparison's figures (the shipped run's spring 3 at 200 Hz and one entry
    at 1 kHz): the bandwidth panels share one legend, each bar chart of several series has its
    own beside it; symbols as mathtext."""
    import json

    from kneesea.app import figures, report_comparison
    from kneesea.app.report_calibration import shipped
    from kneesea.experiments.controller_comparison import Comparison

    drawn: list[object] = []
    monkeypatch.setattr(figures, "png_base64", lambda fig: drawn.append(fig) or "")
    full = Comparison.from_dict(json.loads(shipped("comparison.json").read_text()))
    s3 = [e for e in full.entries if e.spring == 3]  # 200 Hz (walked) and one at 1 kHz
    c = Comparison((*(e for e in s3 if e.rate_hz == 200), s3[-1]), full.settings)
    keys = [f.key for f in report_comparison.comparison_figures(c)]
    assert keys == ["cmp-bandwidth", "cmp-zwidth", "cmp-damping", "cmp-margins", "cmp-walking"]
    assert [_legends_off_the_axes(fig) for fig in drawn] == [1, 1, 0, 1, 1]
    walked = [e for e in c.entries if e.walking]  # spring 3 at 200 Hz: bars for those only
    assert 0 < len(walked) < len(c.entries) and len(drawn[-1].axes[0].get_xticks()) == len(walked)  # type: ignore[attr-defined]
    assert all(_raw_symbols(fig) == [] for fig in drawn)


def _log_figure(x_max: float) -> object:
    from kneesea.app.figures import new_figure

    fig = new_figure(3.0, 2.4)
    ax_a, ax_b = fig.subplots(2, 1, sharex=True)
    x = np.geomspace(0.01, x_max, 50)
    ax_a.loglog(x, 1.0 / (1.0 + x), label="a")
    ax_b.semilogx(x, np.sin(x))
    for ax in (ax_a, ax_b):
        ax.grid(True, which="both", lw=0.3)
    ax_a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def test_minor_ticks_as_lines_draws_the_pixels_matplotlib_draws() -> None:
    """The report's cheap minor ticks and grid (two lines per axis instead of a Tick object
    per tick) give the same image as matplotlib's own, on log axes sharing x."""
    from matplotlib.ticker import NullLocator

    from kneesea.app.minor_ticks import minor_ticks_as_lines

    def image(fig: object, dpi: int = 60) -> np.ndarray:
        fig.canvas.draw()  # type: ignore[attr-defined]
        return np.asarray(fig.canvas.buffer_rgba()).copy()  # type: ignore[attr-defined]

    mpl_own, ours = _log_figure(10.0), _log_figure(10.0)
    for fig in (mpl_own, ours):
        fig.set_dpi(60)  # type: ignore[attr-defined]
    minor_ticks_as_lines(ours)
    assert all(
        isinstance(axis.get_minor_locator(), NullLocator)
        for ax in ours.axes  # type: ignore[attr-defined]
        for axis in (ax.xaxis, ax.yaxis)
    )
    # the same image, up to the antialiasing of a mark's end (the report's figures: identical)
    diff = np.abs(image(mpl_own).astype(int) - image(ours).astype(int)).max(axis=-1)
    assert diff.max() <= 8 and np.count_nonzero(diff) <= 20
    # minor ticks that carry labels (a log axis spanning under a decade) stay matplotlib's
    short = _log_figure(0.05)
    minor_ticks_as_lines(short)
    ax = short.axes[0]  # type: ignore[attr-defined]
    assert not isinstance(ax.xaxis.get_minor_locator(), NullLocator)
