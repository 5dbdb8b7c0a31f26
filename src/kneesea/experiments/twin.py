"""A digital twin from a device's own logs: the unpublished drive parameters fitted to recordings.

A *recording* is a telemetry log of ``kneesea run`` (:mod:`kneesea.runtime.telemetry`, the one
recording format): a directory of Parquet parts and its ``_run.json``. Two kinds of session are
used, told apart by the log's ``mode`` column:

* **torque** (``torque``, ``zero-torque``): the recorded set-point ``torque_setpoint_nm`` is
  the reference — a chirp against a held output (section 4.3.1's rig), a sine, steps;
* **impedance** (``impedance``): the law's recorded ``stiffness_nm_per_rad`` and
  ``damping_nm_s_per_rad`` act on the output moved by an operator.

Each session is replayed on the compiled kernel (:func:`kneesea.sim.scenario.simulate`) with
its own reference and with the output moved along the recorded ``knee_angle_rad``
(:class:`~kneesea.sim.loads.OperatorDriven`: whoever moved it, the device saw that angle), so
only the device's parameters matter — :data:`TWIN_PARAMETERS`, the drive-side entries of the
table of unpublished parameters (:mod:`kneesea.experiments.unpublished`): current limits and
I²t, gear efficiency and friction, the velocity filter, and the delay (whole samples,
profiled). The operator's and wearer's impedances do not enter a replay.

The fit (:func:`fit_twin`) is a bounded least-squares problem in the unit cube of the
parameters on two kinds of residual per session: the time series of the measured torque
``torque_measured_nm`` (every :data:`DECIMATE`-th sample after the first second, divided by
the recording's torque rms, where the replay is reproducible: :func:`reproducible_samples` —
a loop held at its current limit amplifies a 10⁻⁴ N m difference to a newton-metre, and no
replay matches it there sample by sample), and the log magnitude of the frequency response (τ/τ_d or τ/θ) at
the bins where the recording's coherence is at least :data:`MIN_COHERENCE` — of the whole
record where the replay is reproducible throughout, else of its longest reproducible stretch
(:func:`_frf_span`: a frequency response averaged over samples no replay reproduces is not a
function of the parameters).

The replay's encoders are **not quantised** (:func:`replay_config`). With them, the loop feeds
back whole counts, and a change of a parameter flips counts here and there along the whole
replay: the replayed torque is a staircase in the parameter (steps of one motor count, 10⁻³
N m), not a smooth function. A finite-difference Jacobian over such steps measures count flips
— its JᵀJ grows as the step shrinks — and the trust-region fit stops on a step. On a
``kneesea run`` log with the gear efficiency 0.7 hidden (the other simulator: the EPOS node's
plant), the quantised replay gave 0.690 ± 0.0002 while its own cost, profiled on a grid, was
lowest at 0.70 and rose like a parabola of σ ≈ 0.003; the smooth replay gives 0.701 ± 0.002.
The recording's own quantisation is then part of the residual (uniform, of variance Q²/12
for a torque crossing many counts between samples: Widrow & Kollár, *Quantization Noise*,
2008), as measurement noise is.

The uncertainty is the Newey–West sandwich covariance of the least-squares estimate
(:func:`kneesea.identification.hac_covariance`: (JᵀJ)⁻¹ Ω (JᵀJ)⁻¹, Ω the long-run covariance
of the scores Jᵢ rᵢ with Bartlett weights and Andrews' automatic bandwidth, each session's
time series and frequency response a group of its own), mapped from the unit cube to each
parameter's unit. The residual of a recording the replay did not make is not white noise: it
holds the difference between the device (or another simulator) and the model, which is
correlated in time, and Gauss–Newton's s² (JᵀJ)⁻¹ — kept beside it as
``std_gauss_newton`` — reads it as independent samples. The sandwich widens the interval by
as much as the scores are correlated; on white residuals (a synthetic recording with white
noise) it equals Gauss–Newton's. What no interval from one fit can show is a difference
between model and device that looks exactly like a change of the parameter (it moves the
minimum and leaves no residual); it is local and linearised, one-sided at a bound.

At the current limit a replay is a rough function of the parameters (the loop amplifies any
difference, more the nearer a stretch is to where it stops being reproducible), and the
sandwich of the fit's linearisation is not the spread of the estimate: on a ``kneesea run``
chirp held at 8 A it gives ± 0.0008 A for an estimate 0.003 A off. Where a replay is not
reproducible throughout, the interval is therefore the block jackknife's where it is wider
(:func:`_block_jackknife`), and the parameters the torque at the limit is proportional to are
widened by the twin's measured resolution there (:data:`AT_LIMIT_RESOLUTION` of the current
limit, as the fit takes it up). Which samples
are residuals is decided at points the fit compares, not at the solution alone: the search's
candidates share their samples, and the final fit's are those reproducible throughout its
± :data:`BRACKET_SD` σ (a sample reproducible at a wrong solution need not be at the truth,
and a fit that chose its samples at its own solution could stop there). Coverage, measured
(docs/calibration.md, "The interval at the current limit"): the truth within 2 σ on 11 of 11
saturated run logs, those :data:`AT_LIMIT_RESOLUTION` was measured on (on 5 of 11 before), and
on 6 of 6 made afterwards (on 2 of 6 before).

:func:`write_recording` writes a simulated session in the same format: the synthetic
recordings of the tests, made with hidden parameter values.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.registry import LoopVariant
from kneesea.experiments.unpublished import (
    UnpublishedParameter,
    apply_unpublished,
    default_values,
    from_unit,
    to_unit,
    unpublished,
)
from kneesea.model.validation import NO_VALUE, InputError

__all__ = [
    "AT_LIMIT_RESOLUTION",
    "BRACKET_SD",
    "DECIMATE",
    "JACKKNIFE_BLOCKS",
    "MIN_COHERENCE",
    "MIN_FRF_SAMPLES",
    "PERTURBATION_RAD",
    "SENSITIVE_MARGIN_S",
    "SENSITIVE_NM",
    "TWIN_PARAMETERS",
    "UNCERTAINTY_ESTIMATOR",
    "RecordingSetError",
    "Session",
    "SessionKind",
    "TwinFit",
    "fit_twin",
    "read_session",
    "read_sessions",
    "replay_config",
    "reproducible_samples",
    "simulate_session",
    "write_recording",
]

TWIN_PARAMETERS: tuple[str, ...] = (
    "peak_current",
    "continuous_current",
    "thermal_time_constant",
    "gear_efficiency",
    "gear_friction",
    "velocity_filter",
)
"""The continuous unpublished parameters of the device a replay depends on."""

DECIMATE = 4
"""Every 4th sample of the torque time series is a residual (20 ms at 200 Hz)."""

MIN_COHERENCE = 0.9
"""Frequency-response bins of the recording below this coherence are not residuals."""

UNCERTAINTY_ESTIMATOR = (
    "Newey-West sandwich (J'J)^-1 Omega (J'J)^-1 of the least-squares estimate, Bartlett "
    "weights, Andrews (1991) AR(1) bandwidth per residual group (each session's time series "
    "and frequency response); linearised at the solution; with two sessions or more, widened "
    "to the DerSimonian-Laird random-effects interval of the sessions fitted one by one where "
    "they disagree beyond their own intervals; where a replay is not reproducible throughout "
    "(the loop at its current limit), the block jackknife's (8 stretches left out in turn, "
    "Student's t with 7 degrees of freedom) where it is wider, and in quadrature what the fit "
    "takes up of a 0.1 % difference in the current limit (the twin's resolution at the "
    "limit, measured)"
)
"""Which estimator :attr:`TwinFit.std` comes from (also in the JSON output)."""

PERTURBATION_RAD = 1e-5
"""rms of the white output-angle noise of :func:`reproducible_samples` (rad; ≈ 10⁻³ N m of
spring torque, a motor count: the recording's own resolution, below which no replay of a
device matches it; an output count is 3·10⁻³ rad). 10⁻⁶ rad (10⁻⁴ N m, the difference of
two simulators of one device) kept samples whose replay amplifies a count tenfold and more."""

SENSITIVE_NM = 1e-2
"""A replay that moves by more than this (N m) under :data:`PERTURBATION_RAD` is not
reproducible there (10 × the perturbation's direct effect)."""

SENSITIVE_MARGIN_S = 0.25
"""Samples this close (s) to one that is not reproducible are not either (the difference of
two diverged replays crosses zero now and then)."""

MIN_FRF_SAMPLES = 512
"""The shortest reproducible stretch (samples; 2.56 s at 200 Hz, four segments of 128) a
session's frequency response is estimated from when its replay is not reproducible
throughout."""

BRACKET_SD = 3.0
"""The time-series residuals are the samples a replay reproduces throughout the fit's
± 3 σ along each parameter (see :func:`fit_twin`)."""

JACKKNIFE_BLOCKS = 8
"""Where a replay is not reproducible throughout, each session's time-series residuals are cut
into 8 stretches of as many samples, consecutive in time, for the block jackknife
(:func:`_block_jackknife`)."""

AT_LIMIT_RESOLUTION = 1e-3
"""The twin's resolution of a parameter that scales the torque at the current limit (relative):
on 11 lock-step ``kneesea run`` chirps held at their limit (peak current hidden at 7.2–9.2 A,
4.5 and 5.5 N m; the EPOS node's plant, not the twin's kernel) the fitted peak current missed
by 0.09 % rms (at most 0.19 %, mean −0.01 % ± 0.03 %), on recordings whose block jackknife can be
ten times smaller: a difference between device and model that acts like a change of the
limit in every stretch alike, which no spread within a recording shows (docs/calibration.md,
"The interval at the current limit"). Where a replay is not reproducible throughout, that
change of the current limit, as the fit takes it up (:func:`_taken_up_at_limit`), is added in
quadrature."""


_MASK_PASSES = 5
"""Refits from the solution with the samples reproducible there, at most."""

_SKIP_S = 1.0
"""The first second of a session (the loop starting) is not a residual."""


class RecordingSetError(InputError):
    """A recordings directory holds no usable session, or a session cannot be replayed."""


class SessionKind(enum.Enum):
    """What a session ran."""

    TORQUE = "torque"
    IMPEDANCE = "impedance"


_MODES = {
    "torque": SessionKind.TORQUE,
    "zero-torque": SessionKind.TORQUE,
    "impedance": SessionKind.IMPEDANCE,
}


@dataclass(frozen=True, eq=False)
class Session:
    """One recorded session, as the twin replays it.

    Attributes
    ----------
    name
        The log directory's name.
    kind
        Torque or impedance.
    rate_hz
        Loop rate (Hz).
    spring, variant
        The paper spring and loop variant it ran with (from ``_run.json``).
    torque_reference_nm
        τ_d of a torque session (N m).
    torque_measured_nm
        The measured torque (N m): what the twin matches.
    angle_rad
        The output angle θ_l (rad).
    stiffness_nm_per_rad, damping_nm_s_per_rad
        k_v, b_v of an impedance session.
    desired_angle_rad, desired_velocity_rad_s
        θ_d (rad) and θ̇_d (rad/s) the impedance law pulls towards (``kneesea run``'s
        impedance mode follows the gait trajectory); ``None``: 0.
    """

    name: str
    kind: SessionKind
    rate_hz: float
    spring: int
    variant: LoopVariant
    torque_reference_nm: NDArray[np.float64]
    torque_measured_nm: NDArray[np.float64]
    angle_rad: NDArray[np.float64]
    stiffness_nm_per_rad: float = 0.0
    damping_nm_s_per_rad: float = 0.0
    desired_angle_rad: NDArray[np.float64] | None = None
    desired_velocity_rad_s: NDArray[np.float64] | None = None

    @property
    def duration_s(self) -> float:
        """Length (s)."""
        return len(self.torque_measured_nm) / self.rate_hz


def _variant(path: Path, value: object) -> LoopVariant:
    """The loop variant a log's options name (``as-designed`` when they name none)."""
    if value is None:
        return LoopVariant.AS_DESIGNED
    for v in LoopVariant:
        if value in (v.value, v.velocity_unit.value):
            return v
    raise RecordingSetError(
        f"{path}: _run.json options.variant", value, "must be as-designed or as-built"
    )


def _option_number(path: Path, opts: Mapping[str, Any], key: str, default: float) -> float:
    """A number of the log's ``_run.json`` options, or ``default`` when it is absent."""
    value = opts.get(key)
    if value is None:
        return default
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise RecordingSetError(f"{path}: _run.json options.{key}", value, "must be a number")
    return float(value)


def _working_rows(path: Path, df: Any) -> Any:
    """The rows of the session's one mode (torque, zero-torque or impedance), without the
    calibration before it and the idle stop sequence after it, as ``kneesea run`` logs them
    (:func:`kneesea.runtime.telemetry.session_rows`).

    Raises
    ------
    RecordingSetError
        Another mode, more than one, or the mode in more than one stretch of cycles.
    """
    from kneesea.runtime.telemetry import session_rows

    if "mode" not in df.columns or df.empty:
        raise RecordingSetError(str(path), NO_VALUE, "must hold rows with a 'mode' column")
    found = session_rows(df)
    if found is None or found[0] not in _MODES:
        raise RecordingSetError(
            str(path),
            ", ".join(sorted(str(m) for m in df["mode"].unique())),
            "must be one mode of torque, zero-torque or impedance for the whole session, in "
            "one stretch (calibration and idle rows around it are left out)",
        )
    return df.iloc[found[1]].reset_index(drop=True)


def _run_name_options(run: str) -> dict[str, Any]:
    """The spring and loop variant a ``kneesea reproduce`` run's name gives
    (``torque_bandwidth.spring1.as_built``): its logs carry no ``kneesea run`` options.

    >>> _run_name_options("torque_bandwidth.spring1.as_built")
    {'spring': 1, 'variant': 'as_built'}
    """
    out: dict[str, Any] = {}
    for part in run.split("."):
        if part.startswith("spring") and part[6:].isdigit():
            out["spring"] = int(part[6:])
        elif part in {v.value for v in LoopVariant}:
            out["variant"] = part
    return out


def read_session(path: Path) -> Session:
    """Read one telemetry log directory as a :class:`Session`.

    Raises
    ------
    RecordingSetError
        Not a log, an unsupported mode, too short, or non-finite samples.
    """
    from kneesea.runtime.telemetry import read_log, read_run_info

    df = read_log(path)
    info = read_run_info(path)
    cfg = info.get("config", info)
    opts = dict(cfg.get("options", {})) if isinstance(cfg, Mapping) else {}
    if isinstance(cfg, Mapping) and isinstance(cfg.get("run"), str):
        opts = {**_run_name_options(cfg["run"]), **opts}
    df = _working_rows(path, df)
    if len(df) < 400:
        raise RecordingSetError(
            str(path), len(df), "must hold at least 400 cycles (2 s at 200 Hz) of its mode"
        )
    kind = _MODES[str(df["mode"].iloc[0])]
    needed = ["t_s", "torque_measured_nm", "knee_angle_rad"]
    needed += (
        ["stiffness_nm_per_rad", "damping_nm_s_per_rad"]
        if kind is SessionKind.IMPEDANCE
        else ["torque_setpoint_nm"]
    )
    missing = [c for c in needed if c not in df.columns]
    if missing:
        raise RecordingSetError(
            str(path), NO_VALUE, f"a {kind.value} session needs the columns {', '.join(missing)}"
        )
    t = np.asarray(df["t_s"], dtype=float)
    step = float(np.median(np.diff(t)))
    rate = _option_number(path, opts, "rate_hz", 1.0 / step if step > 0 else math.nan)
    if not (math.isfinite(rate) and rate > 0):
        raise RecordingSetError(
            f"{path}: loop rate", rate, "must be > 0 Hz (_run.json options.rate_hz or t_s)"
        )
    spring_value = _option_number(path, opts, "spring", 3)
    if spring_value not in (1, 2, 3):
        raise RecordingSetError(
            str(path), opts.get("spring"), "the session's spring must be 1, 2 or 3"
        )
    spring = int(spring_value)
    names = ["torque_measured_nm", "knee_angle_rad"]
    if kind is SessionKind.TORQUE:
        names.insert(0, "torque_setpoint_nm")
    cols = {name: np.asarray(df[name], dtype=float) for name in names}
    for name, x in cols.items():
        if not np.all(np.isfinite(x)):
            raise RecordingSetError(
                str(path), NO_VALUE, f"column {name} must be finite in every cycle"
            )
    desired: dict[str, NDArray[np.float64] | None] = {}
    for name in ("desired_angle_rad", "desired_velocity_rad_s"):
        ref = np.asarray(df[name], dtype=float) if name in df.columns else None
        if kind is not SessionKind.IMPEDANCE or ref is None or not np.isfinite(ref).any():
            desired[name] = None
        elif not np.all(np.isfinite(ref)):
            raise RecordingSetError(
                str(path), NO_VALUE, f"column {name} must be finite in every cycle or in none"
            )
        else:
            desired[name] = ref
    k = float(np.median(df["stiffness_nm_per_rad"])) if kind is SessionKind.IMPEDANCE else 0.0
    b = float(np.median(df["damping_nm_s_per_rad"])) if kind is SessionKind.IMPEDANCE else 0.0
    return Session(
        name=Path(path).name,
        kind=kind,
        rate_hz=rate,
        spring=spring,
        variant=_variant(path, opts.get("variant")),
        torque_reference_nm=cols.get("torque_setpoint_nm", np.zeros(len(df))),
        torque_measured_nm=cols["torque_measured_nm"],
        angle_rad=cols["knee_angle_rad"],
        stiffness_nm_per_rad=k if math.isfinite(k) else 0.0,
        damping_nm_s_per_rad=b if math.isfinite(b) else 0.0,
        desired_angle_rad=desired["desired_angle_rad"],
        desired_velocity_rad_s=desired["desired_velocity_rad_s"],
    )


def read_sessions(directory: Path) -> tuple[Session, ...]:
    """Every session in ``directory`` (a log itself, or a directory of logs).

    Raises
    ------
    RecordingSetError
        No log in it, or a log that cannot be replayed.
    """
    from kneesea.model.files import existing_dir
    from kneesea.runtime.telemetry import holds_log

    d = Path(directory)
    try:
        existing_dir(d, what="directory of recordings")
    except InputError as exc:
        raise RecordingSetError("--recordings", str(d), exc.allowed) from None
    logs = [d] if holds_log(d) else sorted(p for p in d.iterdir() if p.is_dir() and holds_log(p))
    if not logs:
        raise RecordingSetError(
            "--recordings",
            str(d),
            "must hold telemetry logs of kneesea run (directories with _run.json)",
        )
    return tuple(read_session(p) for p in logs)


# --------------------------------------------------------------------------------------------
# Replay
# --------------------------------------------------------------------------------------------


_DESIGNS: dict[tuple[Any, ...], Any] = {}
_DESIGNS_KEPT = 8


def _loop_for(config: ExperimentConfig, session: Session) -> Any:
    """The torque loop ``session`` ran, of ``config`` (:func:`~kneesea.experiments.designs.
    make_design`: an H∞ synthesis, seconds). Kept for the last few keys: the key is all the
    design reads — the loop, the clamp, the linear plant, the spring and backlash (the
    estimate), the gear ratio and motor speed — none of which a fitted drive parameter
    (:data:`TWIN_PARAMETERS`) changes, so a fit builds one design per delay, and a second fit
    none."""
    from kneesea.experiments.designs import make_design

    sea = config.sea_with(session.spring)
    key = (
        config.loop,
        config.command_clamp,
        sea.linear(),
        sea.spring,
        sea.gear.ratio,
        sea.gear.backlash_rad,
        sea.motor.max_speed_rad_s,
        session.spring,
        session.variant,
    )
    if key not in _DESIGNS:
        while len(_DESIGNS) >= _DESIGNS_KEPT:
            del _DESIGNS[next(iter(_DESIGNS))]
        _DESIGNS[key] = make_design(config, session.spring, session.variant)
    return _DESIGNS[key]


def replay_config(config: ExperimentConfig) -> ExperimentConfig:
    """``config`` as the fit replays it: encoders not quantised (see the module's description:
    with whole counts in the loop the replay is a staircase in the parameters)."""
    if not config.sim.quantisation:
        return config
    return dataclasses.replace(config, sim=dataclasses.replace(config.sim, quantisation=False))


def simulate_session(session: Session, config: ExperimentConfig, design: Any | None = None) -> Any:
    """The kernel's replay of ``session`` with ``config`` (a :class:`SimulationResult`)."""
    from kneesea.control.filters import velocity_filter
    from kneesea.control.impedance import ImpedanceLaw
    from kneesea.experiments.common import loop_params
    from kneesea.sim.loads import OperatorDriven
    from kneesea.sim.programs import ImpedanceControl, TorqueControl
    from kneesea.sim.scenario import Scenario, simulate
    from kneesea.sim.signals import SampledSignal

    d = design if design is not None else _loop_for(config, session)
    loop = dataclasses.replace(loop_params(config, session.variant), rate_hz=session.rate_hz)
    program: Any
    if session.kind is SessionKind.TORQUE:
        program = TorqueControl(
            torque_loop=d.torque_loop,
            torque_reference=SampledSignal(session.torque_reference_nm, session.rate_hz),
        )
    else:
        qd, wd = session.desired_angle_rad, session.desired_velocity_rad_s
        program = ImpedanceControl(
            torque_loop=d.torque_loop,
            law=ImpedanceLaw(
                stiffness_nm_per_rad=session.stiffness_nm_per_rad,
                damping_nm_s_per_rad=session.damping_nm_s_per_rad,
            ),
            angle_reference=0.0 if qd is None else SampledSignal(qd, session.rate_hz),
            velocity_reference=0.0 if wd is None else SampledSignal(wd, session.rate_hz),
            velocity_filter=velocity_filter(config.impedance_velocity_filter_hz, session.rate_hz),
        )
    sc = Scenario(
        sea=config.sea_with(session.spring),
        loop=loop,
        load=OperatorDriven(trajectory=SampledSignal(session.angle_rad, session.rate_hz)),
        program=program,
        duration_s=session.duration_s,
        options=config.sim,
        name=f"replay of {session.name}",
    )
    return simulate(sc)


def write_recording(
    directory: Path,
    result: Any,
    session_like: Session,
    *,
    noise_nm: float = 0.0,
    seed: int = 0,
    counts_per_rev: int = 2000,
) -> Path:
    """Write a simulated session as a telemetry log of ``kneesea run`` (for synthetic
    recordings): ``session_like`` gives the kind, spring, variant and law; ``result`` the
    series; ``noise_nm`` adds white noise of that rms to the measured torque; the angle is the
    output encoder's (``counts_per_rev``)."""
    from kneesea.runtime.telemetry import TelemetryWriter

    rng = np.random.default_rng(seed)
    tau = np.asarray(result.column("torque_measured_nm"), dtype=float)
    tau = tau + noise_nm * rng.standard_normal(len(tau))
    ref = np.asarray(result.column("torque_reference_nm"), dtype=float)
    # the output encoder's angle, as the device logs it
    angle = np.asarray(result.column("output_counts"), dtype=float) * (2 * math.pi / counts_per_rev)
    current = np.asarray(result.column("current_a"), dtype=float)
    mode = "torque" if session_like.kind is SessionKind.TORQUE else "impedance"
    opts = {
        "mode": mode,
        "spring": session_like.spring,
        "variant": session_like.variant.velocity_unit.value,
        "rate_hz": session_like.rate_hz,
    }
    w = TelemetryWriter(directory, config={"options": opts}, flush_interval_s=1e9)
    w.open()
    for k in range(len(tau)):
        w.append(
            {
                "t_s": k / session_like.rate_hz,
                "cycle": k,
                "mode": mode,
                "torque_setpoint_nm": float(ref[k]) if mode == "torque" else math.nan,
                "torque_measured_nm": float(tau[k]),
                "knee_angle_rad": float(angle[k]),
                "current_a": float(current[k]),
                "stiffness_nm_per_rad": session_like.stiffness_nm_per_rad,
                "damping_nm_s_per_rad": session_like.damping_nm_s_per_rad,
            }
        )
    w.close()
    return Path(directory)


# --------------------------------------------------------------------------------------------
# The fit
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Target:
    """What one session's residuals compare with (computed once from the recording)."""

    scale: float
    samples: NDArray[np.intp]
    bins: NDArray[np.intp]
    log_mag: NDArray[np.float64]
    settings: Any
    reproducible: NDArray[np.bool_]
    span: slice = field(default_factory=lambda: slice(None))
    """The samples the frequency response is estimated from (:func:`_frf_span`)."""


def _frf(session: Session, tau: NDArray[np.float64], span: slice = slice(None)) -> Any:
    from kneesea.identification import FRFSettings, Window, estimate_frf

    n = len(tau[span])
    seg = 1 << max(6, min(12, int(math.log2(max(n // 4, 64)))))
    settings = FRFSettings(segment_length=seg, window=Window.HANN)
    x = session.torque_reference_nm if session.kind is SessionKind.TORQUE else session.angle_rad
    return estimate_frf(x[span], tau[span], session.rate_hz, settings), settings


def _frf_span(reproducible: NDArray[np.bool_]) -> slice | None:
    """The samples a session's frequency response is a residual of: all of them where the
    replay is reproducible throughout, else its longest reproducible stretch (``None``: none
    of :data:`MIN_FRF_SAMPLES` or more).

    A frequency response averages over the whole record, so one estimated over samples the
    replay does not reproduce is not a function of the parameters: on a chirp held at its
    current limit it changes by ±0.3 in log magnitude from one 5 mA step of the peak current
    to the next, a rough cost whose local minimum, not the parameter, the fit then reports
    (docs/calibration.md, "The interval at the current limit").
    """
    if reproducible.all():
        return slice(None)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], reproducible.astype(np.int8), [0]])))
    starts, stops = edges[::2], edges[1::2]
    if not len(starts):
        return None
    i = int(np.argmax(stops - starts))
    if stops[i] - starts[i] < MIN_FRF_SAMPLES:
        return None
    return slice(int(starts[i]), int(stops[i]))


def reproducible_samples(
    session: Session, config: ExperimentConfig, design: Any | None = None
) -> NDArray[np.bool_]:
    """Where the replay of ``session`` is reproducible.

    The replay is run again with white noise of :data:`PERTURBATION_RAD` rms (seeded) added to
    the recorded angle — a direct effect on the torque of k_s × 10⁻⁵ rad ≈ 10⁻³ N m a sample,
    a motor count, the recording's own resolution (two simulators of the same device differ
    by a tenth of it: the EPOS node's whole-rpm set-point). Where the two replays differ by
    more than :data:`SENSITIVE_NM`, and within :data:`SENSITIVE_MARGIN_S` of such a sample,
    the loop amplifies the difference tenfold and more: a loop held at its current limit does
    (docs/calibration.md, "Why a saturated chirp replays poorly"), and there no replay matches
    a recording sample by sample, whatever its parameters. Those samples are not time-series
    residuals.
    """
    a = simulate_session(session, config, design)
    rng = np.random.default_rng(0)
    shift = PERTURBATION_RAD * rng.standard_normal(len(session.angle_rad))
    b = simulate_session(
        dataclasses.replace(session, angle_rad=session.angle_rad + shift), config, design
    )
    diff = np.abs(
        np.asarray(a.column("torque_measured_nm"), dtype=float)
        - np.asarray(b.column("torque_measured_nm"), dtype=float)
    )
    margin = round(SENSITIVE_MARGIN_S * session.rate_hz)
    near = np.convolve((diff > SENSITIVE_NM).astype(float), np.ones(2 * margin + 1), "same")
    return np.asarray(near < 0.5)


def _target(session: Session, ok: NDArray[np.bool_]) -> _Target:
    """The residuals' targets of ``session`` with ``ok`` its reproducible samples."""
    tau = session.torque_measured_nm
    skip = int(_SKIP_S * session.rate_hz)
    scale = float(np.sqrt(np.mean(np.square(tau[skip:])))) or 1.0
    samples = np.arange(skip, len(tau), DECIMATE)
    span = _frf_span(ok)
    if span is None:
        empty = np.zeros(0, dtype=np.intp)
        return _Target(scale, samples[ok[samples]], empty, np.zeros(0), None, ok, slice(0, 0))
    frf, settings = _frf(session, tau, span)
    good = (frf.coherence >= MIN_COHERENCE) & (frf.frequency_hz > 0)
    bins = np.flatnonzero(good)
    log_mag = np.log(np.abs(frf.h1[bins]))
    return _Target(scale, samples[ok[samples]], bins, log_mag, settings, ok, span)


def _session_residual(session: Session, target: _Target, result: Any) -> NDArray[np.float64]:
    from kneesea.identification import estimate_frf

    tau = np.asarray(result.column("torque_measured_nm"), dtype=float)
    ts = (tau - session.torque_measured_nm)[target.samples] / target.scale
    if not len(target.bins):
        return ts
    x = session.torque_reference_nm if session.kind is SessionKind.TORQUE else session.angle_rad
    span = target.span
    frf = estimate_frf(x[span], tau[span], session.rate_hz, target.settings)
    mag = np.abs(frf.h1[target.bins])
    fr = np.log(np.maximum(mag, 1e-12)) - target.log_mag
    return np.concatenate([ts, fr])


@dataclass(frozen=True)
class TwinFit:
    """Unpublished device parameters fitted to recordings, with their uncertainty.

    Attributes
    ----------
    values
        Name → fitted value (with ``delay`` when it was profiled).
    std
        Name → one standard deviation, in the parameter's unit (:data:`UNCERTAINTY_ESTIMATOR`):
        the Newey–West sandwich's; where a replay is not reproducible throughout, the block
        jackknife's where wider, with :attr:`std_at_limit` in quadrature; the random-effects one where sessions
        disagree. NaN where the recordings do not determine it (a singular direction), absent
        for the delay.
    std_sandwich
        Name → the Newey–West sandwich's standard deviation alone.
    std_jackknife
        Name → the block jackknife's (× t₀.₉₇₅ of its degrees of freedom / z₀.₉₇₅), where a
        replay is not reproducible throughout.
    std_at_limit
        Name → how far the fit moves it for a difference of :data:`AT_LIMIT_RESOLUTION` in the
        current limit (:func:`_taken_up_at_limit`), where a replay is not reproducible
        throughout.
    std_gauss_newton
        Name → s (JᵀJ)⁻¹ᐟ² of the same J and r: the interval of independent, equal-variance
        residuals, for comparison.
    correlation
        Correlation matrix of the fitted continuous parameters (in ``parameters`` order, from
        the sandwich).
    parameters
        The continuous parameters fitted, in order.
    at_bound
        Parameters that ended on a bound of their admissible range.
    delay_costs
        Delay → final cost of the fit at that delay (the profile).
    cost
        ½ Σ r² at the solution.
    n_residuals
        m, the number of residuals.
    residual_std
        s, the residuals' standard deviation at the solution.
    sessions
        Name → rms torque error of the replay (N m) at the solution.
    n_evaluations, elapsed_s
        Replays run (each of every session) and wall time.
    bandwidths
        Residual group (``session:time`` or ``session:frf``) → the sandwich's Bartlett
        bandwidth (lags) there.
    between_sessions
        Parameter → the DerSimonian–Laird pooling of the sessions fitted one by one
        (``tau``: their spread beyond their own intervals; ``std``: the pooled interval,
        which :attr:`std` takes when it is wider; ``q``, ``n``); with two sessions or more.
    reproducible
        Session → the fraction of its samples where its replay is reproducible
        (:func:`reproducible_samples`, at every point the fit compares: the search's
        candidates, then the final fit's ± :data:`BRACKET_SD` σ); only those are time-series
        residuals.
    """

    values: dict[str, float]
    std: dict[str, float]
    correlation: tuple[tuple[float, ...], ...]
    parameters: tuple[str, ...]
    at_bound: tuple[str, ...]
    delay_costs: dict[int, float]
    cost: float
    n_residuals: int
    residual_std: float
    sessions: dict[str, float]
    n_evaluations: int
    elapsed_s: float
    notes: tuple[str, ...] = field(default=())
    std_gauss_newton: dict[str, float] = field(default_factory=dict)
    bandwidths: dict[str, int] = field(default_factory=dict)
    reproducible: dict[str, float] = field(default_factory=dict)
    between_sessions: dict[str, dict[str, float]] = field(default_factory=dict)
    std_sandwich: dict[str, float] = field(default_factory=dict)
    std_jackknife: dict[str, float] = field(default_factory=dict)
    std_at_limit: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "values": self.values,
            "std": self.std,
            "uncertainty": {
                "estimator": UNCERTAINTY_ESTIMATOR,
                "std_gauss_newton": self.std_gauss_newton,
                "std_sandwich": self.std_sandwich,
                "std_block_jackknife": self.std_jackknife,
                "std_resolution_at_limit": self.std_at_limit,
                "bandwidths": self.bandwidths,
                "between_sessions": self.between_sessions,
            },
            "units": {n: unpublished(n).unit for n in self.values},
            "paths": {n: unpublished(n).path for n in self.values},
            "parameters": list(self.parameters),
            "correlation": [list(r) for r in self.correlation],
            "at_bound": list(self.at_bound),
            "delay_costs": {str(k): v for k, v in self.delay_costs.items()},
            "cost": self.cost,
            "n_residuals": self.n_residuals,
            "residual_std": self.residual_std,
            "sessions_rms_error_nm": self.sessions,
            "sessions_reproducible_fraction": self.reproducible,
            "n_evaluations": self.n_evaluations,
            "elapsed_s": self.elapsed_s,
            "notes": list(self.notes),
        }


def _unit_jacobian_scale(p: UnpublishedParameter, u: float) -> float:
    """d value / d u of the unit-cube mapping at ``u``."""
    if p.log_scale:
        return p.from_unit(u) * math.log(p.high / p.low)
    return p.high - p.low


def _checked(targets: list[_Target]) -> list[_Target]:
    """``targets``, unless they leave no residual at all.

    Raises
    ------
    RecordingSetError
        No session has a reproducible sample or a coherent frequency-response bin.
    """
    if not any(len(t.samples) or len(t.bins) for t in targets):
        raise RecordingSetError(
            "--recordings",
            NO_VALUE,
            "must hold a session with samples a replay reproduces or a frequency-response "
            f"bin of coherence >= {MIN_COHERENCE} (every replay here diverges at the current "
            "limit)",
        )
    return targets


def _between_sessions(
    sessions: Sequence[Session],
    *,
    base: ExperimentConfig | None,
    parameters: Sequence[str],
    delay: int | None,
    start: Mapping[str, float],
    max_iterations: int,
    diff_step: float,
) -> dict[str, Any]:
    """Each session fitted alone from the joint solution (at its delay), pooled per parameter
    by :func:`kneesea.identification.random_effects`: a difference between model and device
    that looks like a change of a parameter leaves no trace in one session's residual, but
    moves the parameter differently in sessions of another kind (excitation, operating
    point). Sessions that do not determine a parameter are left out of its pooling."""
    from kneesea.identification import random_effects

    if len(sessions) < 2 or not parameters:
        return {}
    alone = [
        fit_twin(
            [s],
            base=base,
            parameters=parameters,
            delays=None if delay is None else (delay,),
            start=start,
            max_iterations=max_iterations,
            diff_step=diff_step,
            search=0,
        )
        for s in sessions
    ]
    out: dict[str, Any] = {}
    for name in parameters:
        got = [
            (f.values[name], f.std[name] ** 2)
            for f in alone
            if math.isfinite(f.std[name]) and f.std[name] > 0 and name not in f.at_bound
        ]
        if len(got) >= 2:
            out[name] = random_effects([g[0] for g in got], [g[1] for g in got])
    return out


def _taken_up_at_limit(
    jac: NDArray[np.float64], config: ExperimentConfig, residual_of: Any
) -> NDArray[np.float64]:
    """How far (unit cube) the fit moves each parameter for a device–model difference of
    :data:`AT_LIMIT_RESOLUTION` in the current limit: the residual's change b under that change
    of the peak current (a difference over ten times it each side, one-sided at a bound of its
    range, scaled back), projected by the fit's least squares, J⁺ b. A fitted peak current
    takes it all up; a fit without it moves whatever the torque at the limit depends on (the
    gear's efficiency, its friction) by as much as that mimics the change."""
    limit = unpublished("peak_current")
    peak = config.sea.drive.peak_current_a
    step = 10 * AT_LIMIT_RESOLUTION
    # one-sided within the admissible range (the EPOS 24/5's 10 A is its upper bound)
    high = min(peak * (1 + step), limit.high)
    low = max(peak * (1 - step), limit.low)
    if not high > low:
        return np.zeros(jac.shape[1])
    try:
        up = residual_of(apply_unpublished(config, {"peak_current": high}))
        down = residual_of(apply_unpublished(config, {"peak_current": low}))
    except (InputError, ValueError):
        return np.zeros(jac.shape[1])
    b = (up - down) / ((high - low) / peak) * AT_LIMIT_RESOLUTION
    return np.asarray(np.linalg.pinv(jac) @ b)


def _block_jackknife(
    targets: Sequence[_Target],
    u: NDArray[np.float64],
    refit: Any,
) -> NDArray[np.float64] | None:
    """The block jackknife's estimates in the unit cube (one row per stretch left out;
    ``None`` when every replay is reproducible throughout).

    Each session's time-series residuals are cut into :data:`JACKKNIFE_BLOCKS` stretches of
    as many samples, consecutive in time; the fit is repeated from ``u``
    (``refit(targets, u)``) without stretch b of every session, for each b. The spread of
    those fits is the spread of the estimate itself — of the local fit a replay at its
    current limit makes, however rough its cost — where the sandwich is that of the fit's
    linearisation; stretches of a few tenths of a second are longer than the residual's
    correlation (Künsch 1989, *Ann. Statist.* 17, 1217; Shao & Wu 1989 for a non-smooth
    estimate).
    """
    if all(tg.reproducible.all() for tg in targets):
        return None
    rows = []
    for b in range(JACKKNIFE_BLOCKS):
        cut = []
        for tg in targets:
            block = np.arange(len(tg.samples)) * JACKKNIFE_BLOCKS // max(len(tg.samples), 1)
            cut.append(dataclasses.replace(tg, samples=tg.samples[block != b]))
        if all(len(c.samples) == len(t.samples) for c, t in zip(cut, targets, strict=True)):
            continue
        rows.append(refit(cut, u))
    return np.array(rows) if len(rows) >= 2 else None


def fit_twin(
    sessions: Sequence[Session],
    *,
    base: ExperimentConfig | None = None,
    parameters: Sequence[str] = TWIN_PARAMETERS,
    delays: Sequence[int] | None = (0, 1, 2),
    start: Mapping[str, float] | None = None,
    max_iterations: int = 30,
    diff_step: float = 0.02,
    search: int | None = None,
    seed: int = 0,
) -> TwinFit:
    """Fit ``parameters`` (and the delay) to ``sessions``; see the module's description.

    Parameters
    ----------
    sessions
        The recordings.
    base
        The configuration the values are applied to (default: :class:`ExperimentConfig`).
    parameters
        Continuous unpublished parameters fitted (a subset of :data:`TWIN_PARAMETERS`, or any
        unpublished parameter a replay depends on).
    delays
        Admissible delays profiled, or ``None`` to keep ``base``'s.
    start
        Starting values (default: ``base``'s).
    search
        Points of a Latin hypercube of the unit cube (seeded by ``seed``) evaluated, beside
        the start, before the local fit; the local fit starts from the lowest. The torque of a
        closed loop changes with a parameter the loop rejects (the gear's efficiency and
        friction) by a few thousandths of its rms, and a cost that flat can hold local minima
        a trust-region fit from the default stops in (with a quantised replay it always did:
        see the module's description). Default
        ``2 p + 2`` for p parameters; 0: the local fit alone.
    """
    from scipy.optimize import least_squares
    from scipy.stats import norm
    from scipy.stats import t as student_t

    from kneesea.identification import hac_covariance

    t0 = time.perf_counter()
    if not sessions:
        raise RecordingSetError("--recordings", NO_VALUE, "must hold at least one session")
    cfg0 = replay_config(base if base is not None else ExperimentConfig())
    if len(set(parameters)) != len(parameters):
        raise RecordingSetError(
            "--parameters", ",".join(parameters), "must name each parameter once"
        )
    ps = [unpublished(n) for n in parameters]
    u_start = to_unit({**default_values(cfg0, ps), **dict(start or {})}, ps)
    n_eval = 0

    def config_at(u: NDArray[np.float64], delay: int | None) -> ExperimentConfig:
        vals = from_unit(u, ps)
        if delay is not None:
            vals["delay"] = float(delay)
        return apply_unpublished(cfg0, vals)

    def reproducible_at(
        points: Sequence[NDArray[np.float64]], delay: int | None
    ) -> list[NDArray[np.bool_]]:
        """Per session, the samples its replay reproduces at every one of ``points``."""
        masks = [np.ones(len(s.torque_measured_nm), dtype=bool) for s in sessions]
        for point in points:
            cfg = config_at(point, delay)
            for k, s in enumerate(sessions):
                masks[k] &= reproducible_samples(s, cfg, _loop_for(cfg, s))
        return masks

    n_search = 2 * len(ps) + 2 if search is None else int(search)
    if n_search < 0:
        raise ValueError(f"fit_twin: search = {search} must be >= 0")
    candidates = [u_start]
    if n_search and ps:
        from scipy.stats import qmc

        candidates += list(qmc.LatinHypercube(d=len(ps), seed=seed).random(n_search))
    # The search compares the costs of its candidates, so they are costs of the same samples:
    # those every candidate's replay reproduces, at every delay (else, when none is, those
    # of the start's).
    every = [ok.copy() for ok in reproducible_at(candidates, None if delays is None else delays[0])]
    for delay in list(delays or ())[1:]:
        for k, ok_d in enumerate(reproducible_at(candidates, delay)):
            every[k] &= ok_d
    targets = [_target(s, ok) for s, ok in zip(sessions, every, strict=True)]
    if not any(len(t.samples) or len(t.bins) for t in targets):
        first = reproducible_at([u_start], None if delays is None else delays[0])
        targets = _checked([_target(s, ok) for s, ok in zip(sessions, first, strict=True)])

    def residual_of(cfg: ExperimentConfig) -> NDArray[np.float64]:
        nonlocal n_eval
        n_eval += 1
        parts = []
        for s, tg in zip(sessions, targets, strict=True):
            parts.append(_session_residual(s, tg, simulate_session(s, cfg, _loop_for(cfg, s))))
        return np.concatenate(parts)

    def residual(u: NDArray[np.float64], delay: int | None) -> NDArray[np.float64]:
        return residual_of(config_at(u, delay))

    def local_fit(u0: NDArray[np.float64], delay: int | None) -> Any:
        """The bounded trust-region fit from ``u0`` at ``delay`` (one set of options)."""
        return least_squares(
            residual,
            u0,
            args=(delay,),
            bounds=(np.zeros(len(ps)), np.ones(len(ps))),
            method="trf",
            diff_step=diff_step,
            max_nfev=max_iterations,
            x_scale=1.0,
        )

    def solve(starts: Sequence[NDArray[np.float64]]) -> dict[int | None, Any]:
        out: dict[int | None, Any] = {}
        for delay in delays if delays is not None else (None,):
            costs = [float(np.sum(np.square(residual(c, delay)))) for c in starts]
            out[delay] = local_fit(starts[int(np.argmin(costs))], delay)
        return out

    def groups_of(tgs: Sequence[_Target]) -> list[int]:
        return [n for tg in tgs for n in (len(tg.samples), len(tg.bins))]

    fits = solve(candidates)
    for _ in range(_MASK_PASSES):
        # Where a replay is reproducible depends on the parameters (a lower current limit
        # saturates more), and a sample reproducible at the solution need not be at the
        # truth: the residuals are the samples reproducible throughout the interval the fit
        # reports (± BRACKET_SD σ along each parameter), so that the cost the interval reads
        # is one smooth function of the parameters there, not a different set of samples at
        # each of its points.
        best_delay = min(fits, key=lambda d: fits[d].cost)
        sol = fits[best_delay]
        u_at = np.asarray(sol.x)
        sd_at = np.sqrt(
            np.clip(
                np.diag(hac_covariance(sol.jac, sol.fun, groups_of(targets)).covariance), 0, None
            )
        )
        points = [u_at]
        for i, sd_i in enumerate(sd_at):
            if math.isfinite(sd_i) and sd_i > 0:
                for sign in (-1.0, 1.0):
                    v = u_at.copy()
                    v[i] = min(max(u_at[i] + sign * BRACKET_SD * sd_i, 0.0), 1.0)
                    points.append(v)
        masks = reproducible_at(points, best_delay)
        if all(np.array_equal(ok, tg.reproducible) for ok, tg in zip(masks, targets, strict=True)):
            break
        again = [_target(s, ok) for s, ok in zip(sessions, masks, strict=True)]
        if not any(len(t.samples) or len(t.bins) for t in again):
            break
        targets = again
        fits = solve([u_at])
    best_delay = min(fits, key=lambda d: fits[d].cost)
    sol = fits[best_delay]

    def fit_from(tgs: list[_Target], u0: NDArray[np.float64]) -> NDArray[np.float64]:
        nonlocal targets
        kept, targets = targets, tgs
        try:
            return np.asarray(polish(u0).x)
        finally:
            targets = kept

    def polish(u0: NDArray[np.float64]) -> Any:
        return local_fit(u0, best_delay)

    u = np.asarray(sol.x)
    J = np.asarray(sol.jac)
    r = np.asarray(sol.fun)
    m, p = len(r), len(ps)
    groups = groups_of(targets)
    group_names = [f"{sess.name}:{g}" for sess in sessions for g in ("time", "frf")]
    s2 = float(r @ r) / max(m - p, 1)
    notes: list[str] = []
    hac = hac_covariance(J, r, groups)
    cov_u, cov_gn = hac.covariance, hac.gauss_newton
    at_bound = tuple(ps[i].name for i in range(p) if u[i] <= 1e-6 or u[i] >= 1 - 1e-6)
    if at_bound:
        notes.append(
            "at a bound of the admissible range (the interval is one-sided there): "
            + ", ".join(at_bound)
        )
    values = from_unit(u, ps)
    std: dict[str, float] = {}
    std_gn: dict[str, float] = {}
    scale = np.array([_unit_jacobian_scale(q, float(ui)) for q, ui in zip(ps, u, strict=True)])
    sd_u = np.sqrt(np.clip(np.diag(cov_u), 0.0, None))
    sd_gn = np.sqrt(np.clip(np.diag(cov_gn), 0.0, None))
    singular = np.linalg.matrix_rank(J) < p
    std_sandwich: dict[str, float] = {}
    for i, q in enumerate(ps):
        col = np.abs(J[:, i]).max() if len(J) else 0.0
        std_sandwich[q.name] = float(sd_u[i] * scale[i]) if col > 0 else math.nan
        std_gn[q.name] = float(sd_gn[i] * scale[i]) if col > 0 else math.nan
        std[q.name] = std_sandwich[q.name]
    jack = _block_jackknife(targets, u, lambda tgs, u0: fit_from(tgs, u0))
    std_jack: dict[str, float] = {}
    std_limit: dict[str, float] = {}
    if jack is not None:
        factor = float(student_t.ppf(0.975, jack.shape[0] - 1) / norm.ppf(0.975))
        spread = np.sqrt(
            (jack.shape[0] - 1) / jack.shape[0] * np.sum(np.square(jack - jack.mean(0)), axis=0)
        )
        for i, q in enumerate(ps):
            std_jack[q.name] = float(spread[i] * scale[i] * factor)
            if math.isfinite(std[q.name]) and std_jack[q.name] > std[q.name]:
                std[q.name] = std_jack[q.name]
        taken = _taken_up_at_limit(J, config_at(u, best_delay), residual_of)
        for i, q in enumerate(ps):
            std_limit[q.name] = float(abs(taken[i]) * scale[i])
            if math.isfinite(std[q.name]):
                std[q.name] = math.hypot(std[q.name], std_limit[q.name])
        notes.append(
            "a replay not reproducible throughout (the loop at its current limit): each "
            "interval is the block jackknife's where it is wider than the sandwich's "
            f"({jack.shape[0]} stretches of the recordings left out in turn, Student's t with "
            f"{jack.shape[0] - 1} degrees of freedom), with the twin's resolution at the limit "
            f"({AT_LIMIT_RESOLUTION:.1%} of the current limit, as the fit takes it up) in "
            "quadrature"
        )
    if singular:
        notes.append("the recordings do not determine every parameter (J is rank-deficient)")
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_u / np.outer(sd_u, sd_u)
    if best_delay is not None:
        values["delay"] = float(best_delay)
    final_cfg = apply_unpublished(cfg0, values)
    rms = {}
    reproducible = {}
    for s, tg in zip(sessions, targets, strict=True):
        res = simulate_session(s, final_cfg)
        err = np.asarray(res.column("torque_measured_nm"), dtype=float) - s.torque_measured_nm
        rms[s.name] = float(np.sqrt(np.mean(np.square(err))))
        reproducible[s.name] = float(np.mean(tg.reproducible))
        if not tg.reproducible.all():
            notes.append(
                f"{s.name}: the replay is not reproducible at {1 - reproducible[s.name]:.0%} of "
                f"its samples (noise of {PERTURBATION_RAD:g} rad on the angle moves it by more "
                f"than {SENSITIVE_NM:g} N m: a loop at its current limit amplifies any "
                "difference); those are not residuals; rms torque error on the rest "
                f"{float(np.sqrt(np.mean(np.square(err[tg.reproducible])))):.3g} N m"
            )
    between = _between_sessions(
        sessions,
        base=base,
        parameters=parameters,
        delay=best_delay,
        start={n: values[n] for n in parameters},
        max_iterations=max_iterations,
        diff_step=diff_step,
    )
    for name, pooled in between.items():
        if pooled.tau > 0 and pooled.std > std[name]:
            notes.append(
                f"{name}: the sessions alone disagree beyond their intervals (between-sessions "
                f"sd {pooled.tau:.3g}): the interval is the random-effects one, "
                f"{pooled.std:.3g} (sandwich {std[name]:.3g})"
            )
            std[name] = pooled.std
    return TwinFit(
        values=values,
        std=std,
        correlation=tuple(tuple(float(x) for x in row) for row in corr),
        parameters=tuple(q.name for q in ps),
        at_bound=at_bound,
        delay_costs={int(d): float(f.cost) for d, f in fits.items() if d is not None},
        cost=float(sol.cost),
        n_residuals=m,
        residual_std=math.sqrt(s2),
        sessions=rms,
        n_evaluations=n_eval,
        elapsed_s=time.perf_counter() - t0,
        notes=tuple(notes),
        std_gauss_newton=std_gn,
        std_sandwich=std_sandwich,
        std_jackknife=std_jack,
        std_at_limit=std_limit,
        reproducible=reproducible,
        between_sessions={
            n: {"tau": b.tau, "std": b.std, "q": b.q, "n": float(b.n)} for n, b in between.items()
        },
        bandwidths={n: b for n, b, g in zip(group_names, hac.bandwidths, groups, strict=True) if g},
    )
