"""Joint calibration of the unpublished parameters on a training half of the paper's numbers.

The split is fixed by experiment, before any fit, and does not look at which numbers fit:

* **training** — section 4.3.1 and 4.4.1: the torque bandwidths of Fig. 14 and the damping
  experiment of Fig. 16 (its bandwidths and the intrinsic damping of the text);
* **held out** — γ of section 4.3, the stiffness bandwidths of Table 5 (section 4.4.2), the
  zero-torque walk of Fig. 18 and the torque tracking of Fig. 19 (section 5.1).

Every paper number of sections 4–5 is in exactly one half (:func:`half_of`; tested). The two
halves share the actuator (current limits, I²t, gear efficiency and friction, delay) and, for
Figs. 16 and Table 5, the operator; the held-out half adds what the training half never sees
(k_v instead of b_v, the wearer of section 5) — which is what a held-out check is for.

:func:`calibrate` fits, for one loop variant, every unpublished parameter *that enters a
training experiment* (:data:`TRAINING_PARAMETERS`: the wearer of section 5 does not, so it
keeps its default), jointly, within the admissible ranges: a bounded least-squares problem
(:func:`scipy.optimize.least_squares`, trust-region reflective) in the unit cube of the
parameters (logarithmic where the range is), on the residuals ln(kneesea/paper) of the
training numbers, plus a weak pull (:data:`PRIOR_WEIGHT`) of each unit coordinate to its
default so that a parameter the training numbers cannot see stays where it was. A number not
determined at a point contributes :data:`MISSING_RESIDUAL`. The integer PC→drive delay is
profiled: chosen by the training cost at the start point, the continuous parameters fitted at
it, and refitted once at another delay if that one is better at the fitted point.
The Jacobian's finite differences run in parallel on a Dask client when one is given.

The held-out numbers are evaluated once, at the fitted point, and reported against the paper.

Examples
--------
>>> half_of("torque_bandwidth.spring1.as_built"), half_of("stiffness_bandwidth.spring1.kv10.as_built")
(<Half.TRAINING: 'training'>, <Half.HELD_OUT: 'held_out'>)
>>> half_of("impedance_gait.kv20.rms_error.as_built") is None  # the paper prints no number
True
"""

from __future__ import annotations

import enum
import functools
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.registry import ExperimentId, LoopVariant, Task, result_spec
from kneesea.experiments.sensitivity import evaluate, section_45_specs, section_45_tasks
from kneesea.experiments.unpublished import (
    UnpublishedParameter,
    default_values,
    from_unit,
    overrides_of,
    to_unit,
    unpublished,
)
from kneesea.model.validation import InputError

__all__ = [
    "HELD_OUT_EXPERIMENTS",
    "MISSING_RESIDUAL",
    "MODEL_LIBRARIES",
    "PRIOR_WEIGHT",
    "TRAINING_EXPERIMENTS",
    "TRAINING_PARAMETERS",
    "CalibrationResult",
    "Half",
    "NumberRow",
    "TrainingModel",
    "calibrate",
    "calibrate_global",
    "check_resumable",
    "energies_differ",
    "half_of",
    "ids_of",
    "load_calibration",
    "model_fingerprint",
    "model_libraries",
    "preset_toml",
    "reuses_energies",
    "stall",
]


class Half(enum.Enum):
    """Which half of the paper's section-4–5 numbers an id belongs to."""

    TRAINING = "training"
    HELD_OUT = "held_out"


TRAINING_EXPERIMENTS: frozenset[ExperimentId] = frozenset(
    {ExperimentId.TORQUE_BANDWIDTH, ExperimentId.DAMPING_CONTROL}
)
"""Fig. 14 and Fig. 16 (sections 4.3.1, 4.4.1)."""

HELD_OUT_EXPERIMENTS: frozenset[ExperimentId] = frozenset(
    {
        ExperimentId.HINF_SYNTHESIS,
        ExperimentId.STIFFNESS_CONTROL,
        ExperimentId.ZERO_TORQUE_WALKING,
        ExperimentId.TORQUE_TRACKING,
    }
)
"""γ, Table 5, Figs. 18–19 (sections 4.3, 4.4.2, 5.1)."""

TRAINING_PARAMETERS: tuple[str, ...] = (
    "arm_stiffness",
    "arm_damping",
    "handle_inertia",
    "excitation_rms",
    "excitation_corner",
    "velocity_filter",
    "peak_current",
    "continuous_current",
    "thermal_time_constant",
    "gear_efficiency",
    "gear_friction",
)
"""The continuous unpublished parameters that enter the torque and damping experiments (the
delay enters too and is profiled; the wearer and the push of section 5 do not enter)."""

PRIOR_WEIGHT = 0.05
"""Weight of the pull of each unit coordinate to its default (a residual of 0.05 per full
range: 1/20 of a factor e on a number)."""

MISSING_RESIDUAL = 1.0
"""Residual of a training number not determined at a point (a factor e)."""


def half_of(result_id: str) -> Half | None:
    """The half of a section-4–5 paper number, or ``None`` (no paper value, other section)."""
    spec = result_spec(result_id)
    if spec.paper is None:
        return None
    if spec.experiment in TRAINING_EXPERIMENTS:
        return Half.TRAINING
    if spec.experiment in HELD_OUT_EXPERIMENTS:
        return Half.HELD_OUT
    return None


def ids_of(half: Half, variant: LoopVariant) -> tuple[str, ...]:
    """The ids of one half for one loop variant (γ, which has no variant, is in both)."""
    return tuple(
        s.id
        for s in section_45_specs((variant,))
        if half_of(s.id) is half and (s.variant is None or s.variant is variant)
    )


Model = Callable[[Mapping[str, float]], Mapping[str, float | None]]


@dataclass(frozen=True)
class TrainingModel:
    """The section-4–5 model restricted to the training experiments of one loop variant: what
    ``kneesea calibrate --paper`` minimises (picklable for Dask). It lives here, inside
    :func:`model_fingerprint`'s scope, because which tasks it runs decides the energies.

    Parameters
    ----------
    variant
        The loop variant whose training numbers it computes.
    base
        The experiment configuration the unpublished values override (default: the quick
        records, :meth:`ExperimentConfig.quick`, as the sensitivity analysis).

    Examples
    --------
    >>> m = TrainingModel(LoopVariant.AS_BUILT)
    >>> sorted({t.experiment.value for t in m.tasks})
    ['damping_control', 'torque_bandwidth']
    """

    variant: LoopVariant
    base: ExperimentConfig = field(default_factory=ExperimentConfig.quick)

    @property
    def tasks(self) -> tuple[Task, ...]:
        """The section-4–5 tasks of :data:`TRAINING_EXPERIMENTS` for the variant."""
        return tuple(
            t for t in section_45_tasks((self.variant,)) if t.experiment in TRAINING_EXPERIMENTS
        )

    def __call__(self, values: Mapping[str, float]) -> dict[str, float | None]:
        return evaluate(values, self.base, (self.variant,), self.tasks)


@dataclass(frozen=True)
class NumberRow:
    """One paper number at the default and at the calibrated parameters."""

    id: str
    half: Half
    paper: float
    default: float | None
    calibrated: float | None

    @staticmethod
    def _rel(v: float | None, paper: float) -> float | None:
        return None if v is None else (v - paper) / abs(paper)

    @property
    def default_relative(self) -> float | None:
        """(default − paper)/paper."""
        return self._rel(self.default, self.paper)

    @property
    def calibrated_relative(self) -> float | None:
        """(calibrated − paper)/paper."""
        return self._rel(self.calibrated, self.paper)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "id": self.id,
            "half": self.half.value,
            "paper": self.paper,
            "default": self.default,
            "calibrated": self.calibrated,
            "default_relative": self.default_relative,
            "calibrated_relative": self.calibrated_relative,
        }


@dataclass(frozen=True)
class CalibrationResult:
    """A joint calibration on the training half, and the held-out half at its result.

    Attributes
    ----------
    variant
        The loop variant calibrated.
    values
        Every unpublished parameter fitted (with the delay), name → value.
    defaults
        Their default values.
    rows
        Every paper number of both halves at the default and at the calibrated values.
    cost
        Final ½ Σ r² (training residuals and prior).
    n_evaluations
        Model evaluations.
    elapsed_s
        Wall time (s).
    settings
        How it was run (quick records, prior weight, iterations…).
    provenance
        Version, commit, workers.
    """

    variant: LoopVariant
    values: dict[str, float]
    defaults: dict[str, float]
    rows: tuple[NumberRow, ...]
    cost: float
    n_evaluations: int
    elapsed_s: float
    settings: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)

    def half(self, half: Half) -> tuple[NumberRow, ...]:
        """The rows of one half."""
        return tuple(r for r in self.rows if r.half is half)

    def within(self, half: Half, tolerance: float = 0.2, *, calibrated: bool = True) -> int:
        """How many numbers of ``half`` land within ``tolerance`` of the paper."""
        n = 0
        for r in self.half(half):
            rel = r.calibrated_relative if calibrated else r.default_relative
            n += rel is not None and abs(rel) <= tolerance
        return n

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "variant": self.variant.value,
            "values": self.values,
            "defaults": self.defaults,
            "paths": {n: unpublished(n).path for n in self.values},
            "rows": [r.to_dict() for r in self.rows],
            "cost": self.cost,
            "n_evaluations": self.n_evaluations,
            "elapsed_s": self.elapsed_s,
            "settings": self.settings,
            "provenance": self.provenance,
            "summary": {
                h.value: {
                    "n": len(self.half(h)),
                    "within_20pct_default": self.within(h, calibrated=False),
                    "within_20pct_calibrated": self.within(h),
                }
                for h in Half
            },
        }

    def save(self, path: Path) -> Path:
        """Write the JSON form (atomically, NaN-free)."""
        from kneesea.model.files import dumps_json, write_text_atomic

        return write_text_atomic(path, dumps_json(self.to_dict(), indent=1), what="calibration")


def load_calibration(path: Path) -> CalibrationResult:
    """Read a result written by :meth:`CalibrationResult.save`.

    Raises
    ------
    InputError
        Unreadable, not a calibration, or naming a parameter that is not unpublished.
    """
    from kneesea.model.files import read_text

    text = read_text(path, what="calibration result (JSON)")
    try:
        d = json.loads(text)
        values = {str(k): float(v) for k, v in d["values"].items()}
        overrides_of(values)  # every name unpublished, every value admissible
        rows = tuple(
            NumberRow(r["id"], Half(r["half"]), float(r["paper"]), r["default"], r["calibrated"])
            for r in d["rows"]
        )
        return CalibrationResult(
            LoopVariant(d["variant"]),
            values,
            {str(k): float(v) for k, v in d["defaults"].items()},
            rows,
            float(d["cost"]),
            int(d["n_evaluations"]),
            float(d["elapsed_s"]),
            d.get("settings", {}),
            d.get("provenance", {}),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(
            "calibration result", allowed=f"not a kneesea calibration ({exc})", source=str(path)
        ) from None


def preset_toml(values: Mapping[str, float], header: str = "") -> str:
    """The values as a TOML file of overrides (nested tables of ``ExperimentConfig`` paths),
    which ``kneesea reproduce --config`` reads."""
    import tomli_w

    nested: dict[str, Any] = {}
    for path, v in overrides_of(values).items():
        node = nested
        *heads, leaf = path.split(".")
        for h in heads:
            node = node.setdefault(h, {})
        node[leaf] = v
    lines = "".join(f"# {line}\n" for line in header.splitlines())
    return lines + ("\n" if lines else "") + tomli_w.dumps(nested)


# --------------------------------------------------------------------------------------------
# The fit
# --------------------------------------------------------------------------------------------


def _residuals(values: Mapping[str, float | None], ids: Sequence[str]) -> np.ndarray:
    out = []
    for rid in ids:
        v = values.get(rid)
        paper = result_spec(rid).paper
        assert paper is not None
        if v is None or not math.isfinite(v) or v <= 0:
            out.append(MISSING_RESIDUAL)
        else:
            out.append(math.log(v / paper))
    return np.array(out)


def _map(model: Model, points: Sequence[Mapping[str, float]], client: Any) -> list[dict[str, Any]]:
    if client is None:
        return [dict(model(p)) for p in points]
    futures = client.map(model, list(points), pure=False)
    return [dict(v) for v in client.gather(futures)]


def calibrate(
    model: Model,
    variant: LoopVariant,
    *,
    parameters: Sequence[str] = TRAINING_PARAMETERS,
    delays: Sequence[int] | None = (0, 1, 2),
    client: Any = None,
    max_iterations: int = 12,
    diff_step: float = 0.08,
    search: int = 0,
    seed: int = 2015,
    full_model: Model | None = None,
    settings: Mapping[str, Any] | None = None,
    provenance: Mapping[str, Any] | None = None,
) -> CalibrationResult:
    """Fit ``parameters`` jointly to the training numbers of ``variant``; evaluate held out.

    Parameters
    ----------
    model
        Unpublished values → ``{id: value}`` of (at least) the training numbers; called with
        every fitted parameter (and ``delay`` when ``delays`` is given).
    variant
        The loop variant whose numbers are fitted.
    parameters
        Names of the continuous unpublished parameters fitted.
    delays
        Admissible delays profiled (``None``: the delay is not fitted).
    client
        A ``distributed.Client`` for the finite differences (``None``: in this process).
    max_iterations
        Most Jacobian evaluations per delay.
    search
        Points of a Latin-hypercube search of the unit cube (seeded by ``seed``) evaluated
        first, in parallel; the best of them and the start point starts the local fit. The
        training numbers are piecewise in the parameters (a bandwidth jumps where a crossing
        changes), so a local fit from the defaults alone can stall.
    diff_step
        Finite-difference step in the unit cube.
    full_model
        Computes both halves at the default and the fitted point (default: ``model``).
    """
    from scipy.optimize import least_squares

    t0 = time.perf_counter()
    ps: list[UnpublishedParameter] = [unpublished(n) for n in parameters]
    train = ids_of(Half.TRAINING, variant)
    held = ids_of(Half.HELD_OUT, variant)
    u0 = to_unit(default_values(None, ps), ps)
    n_eval = 0

    def point(u: np.ndarray, delay: int | None) -> dict[str, float]:
        vals = from_unit(u, ps)
        if delay is not None:
            vals["delay"] = float(delay)
        return vals

    def full_residual(values: Mapping[str, float | None], u: np.ndarray) -> np.ndarray:
        return np.concatenate([_residuals(values, train), PRIOR_WEIGHT * (u - u0)])

    def fit_at(delay: int | None, u_init: np.ndarray) -> tuple[float, np.ndarray]:
        cache: dict[bytes, np.ndarray] = {}

        def fun(u: np.ndarray) -> np.ndarray:
            nonlocal n_eval
            key = np.round(u, 12).tobytes()
            if key not in cache:
                n_eval += 1
                cache[key] = full_residual(model(point(u, delay)), u)
            return cache[key]

        def jac(u: np.ndarray, *_: Any) -> np.ndarray:
            nonlocal n_eval
            f0 = fun(u)
            steps = []
            for i in range(len(u)):
                h = diff_step if u[i] + diff_step <= 1.0 else -diff_step
                ui = u.copy()
                ui[i] += h
                steps.append((ui, h))
            vals = _map(model, [point(ui, delay) for ui, _ in steps], client)
            n_eval += len(steps)
            J = np.empty((len(f0), len(u)))
            for i, ((ui, h), v) in enumerate(zip(steps, vals, strict=True)):
                fi = full_residual(v, ui)
                cache[np.round(ui, 12).tobytes()] = fi
                J[:, i] = (fi - f0) / h
            return J

        sol = least_squares(
            fun,
            u_init,
            jac=jac,
            bounds=(np.zeros(len(u_init)), np.ones(len(u_init))),
            method="trf",
            max_nfev=max_iterations,
            x_scale=1.0,
        )
        return float(sol.cost), np.asarray(sol.x)

    def profile(u: np.ndarray) -> dict[int, float]:
        nonlocal n_eval
        assert delays is not None
        vals = _map(model, [point(u, d) for d in delays], client)
        n_eval += len(delays)
        return {
            d: 0.5 * float(np.sum(full_residual(v, u) ** 2))
            for d, v in zip(delays, vals, strict=True)
        }

    def searched(delay: int | None) -> np.ndarray:
        """The best of the start point and ``search`` Latin-hypercube points."""
        nonlocal n_eval
        if search <= 0:
            return u0
        from scipy.stats import qmc

        pts = qmc.LatinHypercube(d=len(u0), seed=seed).random(search)
        vals = _map(model, [point(u, delay) for u in pts], client)
        n_eval += len(pts)
        costs = [
            0.5 * float(np.sum(full_residual(v, u) ** 2)) for u, v in zip(pts, vals, strict=True)
        ]
        start_cost = 0.5 * float(np.sum(full_residual(model(point(u0, delay)), u0) ** 2))
        n_eval += 1
        i = int(np.argmin(costs))
        search_costs.append({"start": start_cost, "best": costs[i], "n": len(pts)})
        return np.asarray(pts[i]) if costs[i] < start_cost else u0

    search_costs: list[dict[str, float]] = []
    profiles: list[dict[int, float]] = []
    if delays is None:
        delay_best: int | None = None
        cost, u_best = fit_at(None, searched(None))
    else:
        # the integer delay is profiled: chosen at the start point, the continuous parameters
        # fitted at it, and refitted once if another delay is better at the fitted point
        profiles.append(profile(u0))
        delay_best = min(profiles[0], key=profiles[0].__getitem__)
        cost, u_best = fit_at(delay_best, searched(delay_best))
        profiles.append(profile(u_best))
        other = min(profiles[1], key=profiles[1].__getitem__)
        if other != delay_best and profiles[1][other] < cost:
            cost2, u2 = fit_at(other, u_best)
            if cost2 < cost:
                cost, u_best, delay_best = cost2, u2, other
    fitted = point(u_best, delay_best)
    # round-trip through the ranges (clipping, whole delay) before reporting
    fitted, defaults, rows = _rows_at(
        fitted, model if full_model is None else full_model, client, train, held
    )
    n_eval += 2
    return CalibrationResult(
        variant=variant,
        values=fitted,
        defaults=defaults,
        rows=tuple(rows),
        cost=cost,
        n_evaluations=n_eval,
        elapsed_s=time.perf_counter() - t0,
        settings={
            "parameters": list(parameters),
            "delays": None if delays is None else list(delays),
            "delay_profiles": [{str(k): v for k, v in p.items()} for p in profiles],
            "search": search,
            "search_costs": search_costs,
            "seed": seed,
            "max_iterations": max_iterations,
            "diff_step": diff_step,
            "prior_weight": PRIOR_WEIGHT,
            "missing_residual": MISSING_RESIDUAL,
            "training": list(train),
            "held_out": list(held),
            **dict(settings or {}),
        },
        provenance=dict(provenance or {}),
    )


def _rows_at(
    point: Mapping[str, float],
    evaluator: Any,
    client: Any,
    train: Sequence[str],
    held: Sequence[str],
) -> tuple[dict[str, float], dict[str, float], list[NumberRow]]:
    """The fitted point round-tripped through its ranges (clipping, whole delay), the defaults
    of the same parameters, and one row per training and held-out number at both (two
    evaluations of ``evaluator``)."""
    fitted = {n: unpublished(n).check(v) for n, v in point.items()}
    defaults = default_values(None, [unpublished(n) for n in fitted])
    at_default, at_fit = _map(evaluator, [defaults, fitted], client)
    rows = []
    for half, ids in ((Half.TRAINING, train), (Half.HELD_OUT, held)):
        for rid in ids:
            paper = result_spec(rid).paper
            assert paper is not None
            rows.append(
                NumberRow(rid, half, paper, _clean(at_default.get(rid)), _clean(at_fit.get(rid)))
            )
    return fitted, defaults, rows


def _clean(v: Any) -> float | None:
    if v is None:
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def calibrate_global(
    model: Model,
    variant: LoopVariant,
    *,
    parameters: Sequence[str] = TRAINING_PARAMETERS,
    delays: tuple[int, int] | None = (0, 2),
    client: Any = None,
    population: int = 2,
    generations: int = 10,
    tol: float = 0.02,
    seed: int = 2015,
    start: Mapping[str, float] | None = None,
    resume: CalibrationResult | None = None,
    checkpoint: Callable[[CalibrationResult], Any] | None = None,
    full_model: Model | None = None,
    settings: Mapping[str, Any] | None = None,
    provenance: Mapping[str, Any] | None = None,
    fingerprint: str | None = None,
    libraries: Mapping[str, str | None] | None = None,
) -> CalibrationResult:
    """Fit ``parameters`` (and the delay) jointly to the training numbers by differential
    evolution; evaluate both halves at the result.

    The same cost as :func:`calibrate` (½ Σ of the training log residuals squared, a number
    not determined counting :data:`MISSING_RESIDUAL`, plus the weak pull to the defaults), but
    minimised globally: :func:`scipy.optimize.differential_evolution` over the unit cube of
    the continuous parameters and the whole-number delay (``integrality``), every generation's
    population run at once over ``client``. The training numbers are piecewise in the
    parameters (a bandwidth jumps where a crossing moves or the coherence gate closes), which
    is why a gradient fit stalls and a population method does not need one.

    Convergence is SciPy's criterion, std(population costs) ≤ ``tol`` · |mean| (atol 0): the
    population has collapsed onto one cost. The trace of every generation (best cost, mean,
    spread) is in ``settings["trace"]``; ``settings["converged"]`` says whether the criterion
    was met within ``generations``.

    Parameters
    ----------
    model
        Unpublished values → ``{id: value}`` of (at least) the training numbers.
    variant
        The loop variant whose numbers are fitted.
    parameters
        Names of the continuous unpublished parameters fitted.
    delays
        The admissible delay range (whole samples) fitted with them (``None``: not fitted).
    client
        A ``distributed.Client`` for each generation (``None``: in this process).
    population
        SciPy's ``popsize``: the population is ``population × (number of variables)``.
    generations
        Most generations after the initial population.
    tol
        Relative convergence tolerance of the population's costs.
    seed
        Seed of the initial Latin hypercube and of the mutations.
    start
        A point put into the initial population (e.g. a previous calibration), ``None``: none.
    resume
        A result of this function to continue (:func:`check_resumable`): its final population
        (``settings["final_population"]``, unit-cube coordinates and the delay) is the initial
        one, with its energies (the model is not run again on it) when the file records the
        same ``fingerprint`` and ``libraries`` (:func:`reuses_energies`; otherwise the population is run again,
        one generation's runs), and the mutations continue
        from its saved random state (``settings["rng_state"]``); the trace, the generation
        numbers, the evaluations, the wall time and the segments of
        ``provenance["segments"]`` continue from it. ``generations`` is this segment's budget
        (0: no new generation, the result evaluated again). ``seed``, ``population`` and
        ``start`` are the resumed run's.
    checkpoint
        Called after every generation with a resumable result of the run so far (its best
        point, trace, population and random state; no halves evaluated, ``rows`` empty,
        ``settings["checkpoint"]`` true): e.g. saved, so that a run stopped midway is resumed
        from its last generation.
    full_model
        Computes both halves at the default and the fitted point (default: ``model``).
    fingerprint
        What identifies the model that computes the energies, recorded in
        ``settings["model_fingerprint"]`` and in this segment (default:
        :func:`model_fingerprint`, the package's source).
    libraries
        The versions of the libraries the model rests on, recorded in
        ``settings["model_libraries"]`` and in this segment (default: :func:`model_libraries`);
        a resumed file's energies are reused only at the same fingerprint *and* versions
        (:func:`energies_differ`).

    Notes
    -----
    ``settings["stall"]`` records, beside (not instead of) the criterion, how much the best cost
    fell over the last 10 generations (:func:`stall`).

    Examples
    --------
    >>> from kneesea.experiments.registry import result_spec
    >>> def toy(v):  # training numbers ∝ efficiency; the paper's at 0.65
    ...     ids = ids_of(Half.TRAINING, LoopVariant.AS_BUILT)
    ...     return {i: result_spec(i).paper * v["gear_efficiency"] / 0.65 for i in ids}
    >>> res = calibrate_global(toy, LoopVariant.AS_BUILT, parameters=("gear_efficiency",),
    ...                        delays=None, population=8, generations=30, tol=1e-4)
    >>> round(res.values["gear_efficiency"], 2), res.settings["converged"]
    (0.65, True)
    """
    from scipy.optimize import differential_evolution

    t0 = time.perf_counter()
    ps: list[UnpublishedParameter] = [unpublished(n) for n in parameters]
    train = ids_of(Half.TRAINING, variant)
    held = ids_of(Half.HELD_OUT, variant)
    u0 = to_unit(default_values(None, ps), ps)
    k = len(ps)
    before: dict[str, Any] = {}
    if resume is not None:
        check_resumable(resume, variant, parameters, delays)
        before = resume.settings
        seed, population, start = before["seed"], before["popsize"], before["start"]
    n_eval = resume.n_evaluations if resume is not None else 0
    fingerprint = model_fingerprint() if fingerprint is None else fingerprint
    libraries = dict(model_libraries() if libraries is None else libraries)
    reused = resume is not None and reuses_energies(resume, fingerprint, libraries)
    # energies already known (the resumed population's, computed by the same model): looked
    # up, not run again; from another model (or an unknown one) they are computed again
    known: list[tuple[np.ndarray, float]] = [
        (np.asarray(x, dtype=float), float(e))
        for x, e in zip(
            before.get("final_population", ()), before.get("final_energies", ()), strict=True
        )
        if reused
    ]

    def point(x: np.ndarray) -> dict[str, float]:
        vals = from_unit(x[:k], ps)
        if delays is not None:
            vals["delay"] = float(round(float(x[k])))
        return vals

    def cost_of(values: Mapping[str, float | None], x: np.ndarray) -> float:
        r = np.concatenate([_residuals(values, train), PRIOR_WEIGHT * (x[:k] - u0)])
        return 0.5 * float(np.sum(r**2))

    def lookup(x: np.ndarray) -> float | None:
        for y, e in known:
            if y.shape == x.shape and float(np.max(np.abs(y - x))) <= 1e-9:
                return e
        return None

    def costs(xs: np.ndarray) -> np.ndarray:  # xs: (variables, S), SciPy's vectorised form
        nonlocal n_eval
        cols = [np.asarray(xs[:, j], dtype=float) for j in range(xs.shape[1])]
        out = [lookup(x) for x in cols]
        todo = [j for j, e in enumerate(out) if e is None]
        vals = _map(model, [point(cols[j]) for j in todo], client)
        n_eval += len(todo)
        for j, v in zip(todo, vals, strict=True):
            out[j] = cost_of(v, cols[j])
        known.clear()  # only the resumed population is known; every trial is run
        return np.array(out, dtype=float)

    lo = np.zeros(k + (delays is not None))
    hi = np.ones(k + (delays is not None))
    integrality = np.zeros(len(lo), dtype=bool)
    if delays is not None:
        lo[k], hi[k] = float(delays[0]), float(delays[1])
        integrality[k] = True
    npop = population * len(lo)
    from scipy.stats import qmc

    rng = np.random.default_rng(seed)
    if resume is not None:
        init = np.asarray(before["final_population"], dtype=float)
        rng.bit_generator.state = before["rng_state"]
    else:
        init = qmc.LatinHypercube(d=len(lo), seed=seed).random(npop) * (hi - lo) + lo
        if delays is not None:
            init[:, k] = np.round(init[:, k])
        if start is not None:
            x_start = to_unit(start, ps)
            init[0, :k] = x_start
            if delays is not None:
                init[0, k] = float(start.get("delay", unpublished("delay").default()))
    trace: list[dict[str, float]] = [dict(t) for t in before.get("trace", ())]

    n_before = resume.n_evaluations if resume is not None else 0

    def result_of(
        x: np.ndarray,
        fun: float,
        population_: np.ndarray,
        energies: np.ndarray,
        nit: int,
        message: str,
        rows: Sequence[NumberRow] | None,
    ) -> CalibrationResult:
        """The result (``rows`` ``None``: a checkpoint after generation ``nit``, no halves)."""
        if rows is None:
            fitted = {n: unpublished(n).check(v) for n, v in point(x).items()}
            defaults = default_values(None, [unpublished(n) for n in fitted])
        else:
            fitted, defaults = dict(point(x)), {}
        converged = bool(np.std(energies) <= tol * abs(float(np.mean(energies))))
        elapsed = time.perf_counter() - t0
        segment = {
            **dict(provenance or {}),
            "generations": generations,
            "generations_run": nit,
            "evaluations": n_eval - n_before,
            "elapsed_s": elapsed,
            "resumed": resume is not None,
            "model_fingerprint": fingerprint,
            "model_libraries": libraries,
        }
        if resume is not None:
            segment["reused_energies"] = reused
        if rows is None:
            segment["checkpoint"] = True
        segments = [*(resume.provenance.get("segments", ()) if resume is not None else ())]
        return CalibrationResult(
            variant=variant,
            values=fitted,
            defaults=defaults,
            rows=tuple(rows or ()),
            cost=float(fun),
            n_evaluations=n_eval,
            elapsed_s=elapsed + (resume.elapsed_s if resume is not None else 0.0),
            settings={
                **dict(before),
                **dict(settings or {}),
                "method": "differential evolution (scipy), deferred updating, no polish",
                "parameters": list(parameters),
                "delays": None if delays is None else list(delays),
                "population": npop,
                "popsize": population,
                "generations": generations + int(before.get("generations", 0)),
                "generations_run": nit + int(before.get("generations_run", 0)),
                "tol": tol,
                "convergence_criterion": (
                    "std(population costs) <= tol * |mean(population costs)|"
                ),
                "converged": converged,
                "message": message,
                "checkpoint": rows is None,
                "model_fingerprint": fingerprint,
                "model_libraries": libraries,
                "start": None if start is None else dict(start),
                "trace": list(trace),
                "stall": stall(trace),
                "seed": seed,
                "prior_weight": PRIOR_WEIGHT,
                "missing_residual": MISSING_RESIDUAL,
                "training": list(train),
                "held_out": list(held),
                "final_population": np.asarray(population_, dtype=float).tolist(),
                "final_energies": np.asarray(energies, dtype=float).tolist(),
                "rng_state": rng.bit_generator.state,
            },
            provenance={**dict(provenance or {}), "segments": [*segments, segment]},
        )

    def record(intermediate_result: Any) -> None:
        e = np.asarray(intermediate_result.population_energies, dtype=float)
        trace.append(
            {
                "generation": len(trace) + 1,
                "best": float(np.min(e)),
                "mean": float(np.mean(e)),
                "std": float(np.std(e)),
                "spread": float(np.std(e) / max(abs(float(np.mean(e))), 1e-300)),
                "evaluations": n_eval,
            }
        )
        if checkpoint is not None:
            done = len(trace) - len(before.get("trace", ()))
            checkpoint(
                result_of(
                    np.asarray(intermediate_result.x, dtype=float),
                    float(intermediate_result.fun),
                    np.asarray(intermediate_result.population, dtype=float),
                    e,
                    done,
                    f"in progress: checkpoint after generation {len(trace)}",
                    None,
                )
            )

    sol = differential_evolution(
        costs,
        bounds=list(zip(lo, hi, strict=True)),
        popsize=population,
        maxiter=generations,
        tol=tol,
        atol=0.0,
        init=init,
        rng=rng,
        polish=False,
        integrality=integrality,
        vectorized=True,
        updating="deferred",
        callback=record,
    )
    x_best = np.asarray(sol.x, dtype=float)
    fitted, defaults, rows = _rows_at(
        point(x_best), model if full_model is None else full_model, client, train, held
    )
    n_eval += 2
    res = result_of(
        x_best,
        float(sol.fun),
        np.asarray(sol.population, dtype=float),
        np.asarray(sol.population_energies, dtype=float),
        int(sol.nit),
        str(sol.message),
        rows,
    )
    return replace(res, values=fitted, defaults=defaults)


FINGERPRINT_EXCLUDED = ("app", "experiments/data")
"""Folders of the package (relative to ``src/kneesea``) :func:`model_fingerprint` leaves out:
the command line, report and console (``app``: presentation; the training model it runs,
:class:`TrainingModel`, is defined here, inside the scope) and the results shipped beside the
code (``experiments/data``: outputs of the calibrations and of the sensitivity analysis, which
no training number reads)."""


@functools.cache
def model_fingerprint(root: Path | None = None) -> str:
    """A hash of the source that defines the simulated numbers the calibration fits.

    SHA-256 over the relative path and the bytes of every file of the package (Python sources
    and package data, ``__pycache__`` and compiled files aside) except the folders of
    :data:`FINGERPRINT_EXCLUDED`. The scope is deliberately wide: the training cost depends on
    the experiments, the simulator and its compiled kernel, the controllers and their
    synthesis, the parameter tables and the cost itself (this module), which import one
    another across the layers, so a narrower list could miss an edit that changes the
    energies. A needless mismatch costs one generation's runs (:func:`calibrate_global`
    evaluates the resumed population again); a missed one mixes models silently. The
    libraries the numbers rest on are outside the package: their versions are recorded and
    compared beside it (:func:`model_libraries`, :func:`energies_differ`).

    Parameters
    ----------
    root
        The package folder (default: the installed ``kneesea``'s).

    Returns
    -------
    str
        ``"sha256:"`` and the first 16 hex digits.

    Examples
    --------
    >>> model_fingerprint().startswith("sha256:"), model_fingerprint() == model_fingerprint()
    (True, True)
    """
    import hashlib

    if root is None:
        import kneesea

        root = Path(kneesea.__file__).resolve().parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*")):
        rel = f.relative_to(root).as_posix()
        if (
            not f.is_file()
            or "__pycache__" in f.parts
            or f.suffix in (".pyc", ".pyo", ".so", ".nbi", ".nbc")
            or any(rel == x or rel.startswith(x + "/") for x in FINGERPRINT_EXCLUDED)
        ):
            continue
        h.update(rel.encode() + b"\0" + f.read_bytes() + b"\0")
    return "sha256:" + h.hexdigest()[:16]


MODEL_LIBRARIES: tuple[str, ...] = ("numpy", "scipy", "numba", "llvmlite", "control", "slycot")
"""The distributions whose numbers the simulated numbers rest on (arrays and linear algebra,
signal processing and matrix exponentials, the compiled kernel and its compiler, the H∞
synthesis and its SLICOT backend): an upgrade can change the energies without changing a
line of the package, which :func:`model_fingerprint` alone would not see."""


@functools.cache
def model_libraries() -> dict[str, str | None]:
    """The versions of Python and of :data:`MODEL_LIBRARIES` in this environment.

    Returns
    -------
    dict
        ``{"python": version, distribution: version or None (not installed), ...}``.

    Examples
    --------
    >>> v = model_libraries()
    >>> list(v) == ["python", *MODEL_LIBRARIES], v["numpy"] == __import__("numpy").__version__
    (True, True)
    """
    import importlib.metadata
    import platform

    def version(name: str) -> str | None:
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            return None

    return {"python": platform.python_version(), **{n: version(n) for n in MODEL_LIBRARIES}}


def energies_differ(
    resume: CalibrationResult,
    fingerprint: str,
    libraries: Mapping[str, str | None] | None = None,
) -> str | None:
    """Why a resumed run may not take its saved population's energies from the file, or
    ``None`` when it may: the file must record the same :func:`model_fingerprint` and the same
    :func:`model_libraries` (a file without either, made before it was recorded, counts as
    another model).

    Parameters
    ----------
    resume
        The result resumed.
    fingerprint
        This model's :func:`model_fingerprint`.
    libraries
        This environment's versions (default: :func:`model_libraries`).

    Returns
    -------
    str or None
        One phrase naming what differs (the fingerprints, or each library that changed).
    """
    libraries = model_libraries() if libraries is None else libraries
    saved = resume.settings.get("model_fingerprint")
    if saved != fingerprint:
        return f"fingerprint {saved or 'not recorded'}, this source's {fingerprint}"
    versions = resume.settings.get("model_libraries")
    if not isinstance(versions, Mapping):
        return "library versions not recorded"
    changed = [
        f"{n} {versions.get(n) or 'not recorded'}, this environment's {libraries.get(n)}"
        for n in sorted(set(versions) | set(libraries))
        if versions.get(n) != libraries.get(n)
    ]
    return "; ".join(changed) or None


def reuses_energies(
    resume: CalibrationResult,
    fingerprint: str,
    libraries: Mapping[str, str | None] | None = None,
) -> bool:
    """Whether a resumed run may take its saved population's energies from the file: only
    when :func:`energies_differ` finds nothing different."""
    return energies_differ(resume, fingerprint, libraries) is None


STALL_WINDOW = 10
"""Generations over which :func:`stall` measures the fall of the best cost."""


def stall(trace: Sequence[Mapping[str, float]], window: int = STALL_WINDOW) -> dict[str, Any]:
    """How much the best cost fell over the last ``window`` generations of a trace: a record
    beside SciPy's criterion (which is the convergence statement), not a replacement.

    Returns
    -------
    dict
        ``window`` (generations actually compared, fewer when the trace is shorter),
        ``best_before``, ``best_now`` and ``relative_fall`` = (before − now)/before
        (``None`` with fewer than two generations).

    Examples
    --------
    >>> stall([{"best": 2.0}, {"best": 1.5}, {"best": 1.0}])["relative_fall"]
    0.5
    """
    best = [float(t["best"]) for t in trace]
    if len(best) < 2:
        return {"window": 0, "best_before": None, "best_now": None, "relative_fall": None}
    w = min(window, len(best) - 1)
    b0, b1 = best[-1 - w], best[-1]
    return {
        "window": w,
        "best_before": b0,
        "best_now": b1,
        "relative_fall": (b0 - b1) / max(abs(b0), 1e-300),
    }


def check_resumable(
    result: CalibrationResult,
    variant: LoopVariant,
    parameters: Sequence[str] = TRAINING_PARAMETERS,
    delays: tuple[int, int] | None = (0, 2),
    *,
    source: str = "",
) -> None:
    """Refuse to continue ``result`` unless it is a differential evolution of :func:`calibrate_global`
    for the same ``variant``, ``parameters`` and ``delays``, with its final population saved.

    Raises
    ------
    InputError
        One line naming what does not match.
    """
    s = result.settings
    where = "resumed calibration"
    if result.variant is not variant:
        raise InputError(
            f"{where} variant", result.variant.value, f"must be {variant.value}", source=source
        )
    if "final_population" not in s or "rng_state" not in s:
        raise InputError(
            where,
            allowed="has no saved final population (a run made before --resume existed, or "
            "not a differential evolution); start from its values instead",
            source=source,
        )
    if list(s.get("parameters", ())) != list(parameters):
        raise InputError(
            f"{where} parameters",
            ",".join(s.get("parameters", ())),
            f"must be {','.join(parameters)}",
            source=source,
        )
    want = None if delays is None else list(delays)
    if s.get("delays") != want:
        raise InputError(f"{where} delays", s.get("delays"), f"must be {want}", source=source)
    pop = np.asarray(s["final_population"], dtype=float)
    n_var = len(parameters) + (delays is not None)
    if (
        pop.ndim != 2
        or pop.shape != (int(s.get("population", -1)), n_var)
        or len(s.get("final_energies", ())) != pop.shape[0]
        or not np.all(np.isfinite(pop))
    ):
        raise InputError(
            f"{where} final population",
            f"shape {pop.shape}",
            f"must be {s.get('population')} × {n_var} finite values with one energy each",
            source=source,
        )
