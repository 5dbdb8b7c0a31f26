"""Global sensitivity of every section-4–5 number to every unpublished parameter (Morris, SALib).

The model is the reproduction itself: :func:`evaluate` applies a set of unpublished values
(:mod:`kneesea.experiments.unpublished`) to the experiment configuration and runs the section
4–5 tasks of :mod:`kneesea.experiments.registry` on the compiled kernel
(:mod:`kneesea.sim.kernel`, through :func:`kneesea.experiments.runner.run_task`), giving one
value per registry id. :func:`run_morris` samples the unit cube of the parameters with
Morris' elementary-effects design (SALib; ``r`` trajectories of ``k + 1`` points for ``k``
parameters), runs the points over a Dask client (:func:`kneesea.cluster.dask_client`: local
processes by default, a scheduler address for a real cluster) and analyses each number.

For each number and parameter the result holds μ* (mean absolute elementary effect) and σ in
the number's unit per *full admissible range* of the parameter, and μ* relative to the number
at the default parameters. A parameter *moves* a number when its relative μ* is at least
:data:`MOVES_THRESHOLD`; a number that no parameter moves, and whose values over all sampled
points stay within :data:`FIXED_SPREAD` of the default, is *fixed*: no admissible unpublished
parameter can bring it to the paper. A number not determined at some sampled point (e.g. a
bandwidth above the excited band) is reported with how often, and without indices.

Morris screens all 16 parameters against every number in 17 r runs. :func:`run_sobol` then
gives first-order and total Sobol indices (Saltelli's scheme, SALib; ``N (k + 2)`` runs, with
bootstrap intervals) for one experiment at a time, over only the parameters that enter it
(:func:`entering_parameters`, read from the screening: a parameter that does not enter has
indices 0 by construction), so that N can be made large enough to say something within a
budget of runs.

Examples
--------
>>> from kneesea.experiments.unpublished import unpublished
>>> ps = (unpublished("gear_friction"), unpublished("delay"))
>>> def model(values):  # a stand-in for the simulator: y = 2 + friction, z fixed
...     return {"y": 2.0 + values["gear_friction"], "z": 1.0}
>>> res = run_morris(model, MorrisSettings(trajectories=4, seed=1), parameters=ps)
>>> [round(x, 3) for x in res.output("y").mu_star]
[3.0, 0.0]
>>> res.output("y").moved_by, res.output("z").fixed
(('gear_friction',), True)
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import json
import math
import time
import warnings
from collections.abc import Callable, Container, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.engine import Engine
from kneesea.experiments.loops import LoopDesign
from kneesea.experiments.registry import (
    RESULTS,
    ExperimentId,
    LoopVariant,
    ResultSpec,
    Task,
)
from kneesea.experiments.unpublished import (
    UNPUBLISHED,
    UnpublishedParameter,
    apply_unpublished,
    default_values,
    from_unit,
    unpublished,
)
from kneesea.model.validation import InputError

__all__ = [
    "FIXED_SPREAD",
    "MAX_DROPPED",
    "MOVES_THRESHOLD",
    "SECTION_45",
    "MorrisSettings",
    "OutputSensitivity",
    "SensitivityResult",
    "SobolBasis",
    "SobolKey",
    "SobolOutput",
    "SobolRun",
    "SobolSettings",
    "check_base_samples",
    "entering_parameters",
    "evaluate",
    "load_result",
    "merge_sobol",
    "run_morris",
    "run_sobol",
    "saltelli_indices",
    "section_45_specs",
    "section_45_tasks",
    "sobol_by_experiment",
    "sobol_groups",
    "sobol_key",
    "sobol_output",
    "task_model",
]

SECTION_45: tuple[ExperimentId, ...] = (
    ExperimentId.HINF_SYNTHESIS,
    ExperimentId.TORQUE_BANDWIDTH,
    ExperimentId.DAMPING_CONTROL,
    ExperimentId.STIFFNESS_CONTROL,
    ExperimentId.ZERO_TORQUE_WALKING,
    ExperimentId.TORQUE_TRACKING,
    ExperimentId.IMPEDANCE_GAIT,
    ExperimentId.VARIABLE_IMPEDANCE,
)
"""The experiments of sections 4 and 5 (γ, Figs. 14, 16–21, Table 5)."""

MAX_DROPPED = 0.10
"""Sobol: at most this share of base samples may be left out (a run not determined) before a
number gets no indices."""

MOVES_THRESHOLD = 0.05
"""A parameter moves a number when μ* over its range is ≥ 5 % of the number at the default."""

FIXED_SPREAD = 0.10
"""A number is fixed when no parameter moves it and every sampled value is within 10 % of the
default value."""

Model = Callable[[Mapping[str, float]], Mapping[str, float | None]]
"""What :func:`run_morris` analyses: unpublished values → registry id → value."""


def section_45_specs(
    variants: Sequence[LoopVariant] = tuple(LoopVariant),
) -> tuple[ResultSpec, ...]:
    """The registry's section-4–5 numbers (of the given loop variants), in registry order."""
    return tuple(
        s
        for s in RESULTS
        if s.experiment in SECTION_45 and (s.variant is None or s.variant in variants)
    )


def section_45_tasks(variants: Sequence[LoopVariant] = tuple(LoopVariant)) -> tuple[Task, ...]:
    """The tasks that compute :func:`section_45_specs`, each once."""
    seen: dict[Task, None] = {}
    for s in section_45_specs(variants):
        seen.setdefault(s.task, None)
    return tuple(seen)


# --------------------------------------------------------------------------------------------
# The model: the section 4-5 experiments at one point
# --------------------------------------------------------------------------------------------

_DESIGN_CACHE: dict[Any, Any] = {}
_CACHE_SIZE = 64


def _design_key(config: ExperimentConfig) -> tuple[Any, ...]:
    """What :func:`kneesea.experiments.designs.make_designs` reads of a configuration."""
    parts: list[Any] = [config.loop, config.command_clamp, config.sea.motor.max_speed_rad_s]
    for n in (1, 2, 3):
        sea = config.sea_with(n)
        parts += [sea.linear(), sea.spring, sea.gear.backlash_rad, sea.gear.ratio]
    return tuple(parts)


def _cached(key: Any, make: Callable[[], Any]) -> Any:
    if key not in _DESIGN_CACHE:
        if len(_DESIGN_CACHE) >= _CACHE_SIZE:
            _DESIGN_CACHE.pop(next(iter(_DESIGN_CACHE)))
        _DESIGN_CACHE[key] = make()
    return _DESIGN_CACHE[key]


def designs_for(
    config: ExperimentConfig, tasks: Sequence[Task]
) -> tuple[dict[tuple[int, LoopVariant], LoopDesign], dict[str, Any]]:
    """The torque loops ``tasks`` need (and the synthesis summary if γ is among them), made
    once per process for each distinct plant, loop and clamp: most unpublished parameters
    leave the design unchanged."""
    from kneesea.experiments.designs import make_design, make_designs

    key = _design_key(config)
    if any(t.experiment is ExperimentId.HINF_SYNTHESIS for t in tasks):
        designs, summary = _cached((key, "all"), lambda: make_designs(config))
        for k, d in designs.items():
            _DESIGN_CACHE.setdefault((key, k), d)
        return dict(designs), summary
    out: dict[tuple[int, LoopVariant], LoopDesign] = {}
    for t in tasks:
        if t.spring is not None and t.variant is not None:
            k = (t.spring, t.variant)
            out[k] = _cached((key, k), functools.partial(make_design, config, *k))
    return out, {}


def evaluate(
    values: Mapping[str, float],
    base: ExperimentConfig | None = None,
    variants: Sequence[LoopVariant] = tuple(LoopVariant),
    tasks: Sequence[Task] | None = None,
) -> dict[str, float | None]:
    """The section-4–5 numbers with the unpublished parameters set to ``values``.

    Parameters
    ----------
    values
        ``{name: value}`` of unpublished parameters (the others keep ``base``'s values).
    base
        The configuration the values are applied to (default: ``ExperimentConfig.quick()``,
        the records of ``kneesea reproduce --quick``).
    variants
        Loop variants to run.
    tasks
        Tasks to run (default: every section-4–5 task of ``variants``).

    Returns
    -------
    dict
        Registry id → value (``None`` where not determined).
    """
    from kneesea.experiments.runner import run_task

    # the kernel, the accelerator for sweeps (docs/architecture.md): whatever the base says
    cfg = dataclasses.replace(
        apply_unpublished(base if base is not None else ExperimentConfig.quick(), values),
        engine=Engine.KERNEL,
    )
    todo = tuple(tasks) if tasks is not None else section_45_tasks(variants)
    designs, synthesis = designs_for(cfg, todo)
    out: dict[str, float | None] = {}
    for t in todo:
        design = (
            designs.get((t.spring, t.variant))
            if t.variant is not None and t.spring is not None
            else None
        )
        try:
            o = run_task(t, cfg, design, synthesis)
        except Exception:  # an experiment that fails at a point is not determined there
            from kneesea.experiments.registry import ids_for_task

            out.update(dict.fromkeys(ids_for_task(t)))
            continue
        out.update(o.values)
    return out


# --------------------------------------------------------------------------------------------
# Morris
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MorrisSettings:
    """Settings of a Morris screening.

    Attributes
    ----------
    trajectories
        r, the number of trajectories (each of k + 1 points).
    levels
        p, the grid levels of each parameter in the unit cube (even; Δ = p / (2 (p − 1))).
    seed
        Seed of SALib's sampler and of the bootstrap of μ*'s confidence interval.
    quick
        Records of ``reproduce --quick`` (True) or the full ones.
    variants
        Loop variants run.
    """

    trajectories: int = 4
    levels: int = 4
    seed: int = 2015
    quick: bool = True
    variants: tuple[LoopVariant, ...] = tuple(LoopVariant)

    def __post_init__(self) -> None:
        if isinstance(self.trajectories, bool) or not 2 <= int(self.trajectories) <= 1000:
            raise InputError("--samples", self.trajectories, "must be a whole number in [2, 1000]")
        if self.levels not in (4, 6, 8, 10):
            raise InputError("--levels", self.levels, "must be 4, 6, 8 or 10")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "method": "morris",
            "trajectories": self.trajectories,
            "levels": self.levels,
            "seed": self.seed,
            "quick": self.quick,
            "variants": [v.value for v in self.variants],
        }


@dataclass(frozen=True)
class OutputSensitivity:
    """The sensitivity of one number to every parameter.

    Attributes
    ----------
    id
        Registry id.
    default
        Its value at the default parameters (``None`` if not determined there).
    paper
        The paper's value (``None`` if it prints none).
    low, high
        Smallest and largest value over the sampled points.
    n_missing
        Sampled points at which it was not determined.
    mu_star, sigma
        Per parameter: μ* and σ of the elementary effects, in the number's unit per full
        range of the parameter (empty when ``n_missing > 0``).
    mu_star_conf
        Per parameter: half-width of the bootstrap 95 % interval of μ*.
    """

    id: str
    default: float | None
    paper: float | None
    low: float | None
    high: float | None
    n_missing: int
    names: tuple[str, ...]
    mu_star: tuple[float, ...] = ()
    sigma: tuple[float, ...] = ()
    mu_star_conf: tuple[float, ...] = ()

    @property
    def scale(self) -> float:
        """|default| (or the sampled mean magnitude if no default), for relative indices."""
        if self.default is not None and self.default != 0:
            return abs(self.default)
        if self.low is not None and self.high is not None:
            return max(abs(self.low), abs(self.high)) or 1.0
        return 1.0

    @property
    def relative_mu_star(self) -> tuple[float, ...]:
        """μ* relative to the default value."""
        return tuple(m / self.scale for m in self.mu_star)

    @property
    def moved_by(self) -> tuple[str, ...]:
        """Parameters whose relative μ* is at least :data:`MOVES_THRESHOLD`, largest first."""
        rel = self.relative_mu_star
        order = sorted(range(len(rel)), key=lambda i: -rel[i])
        return tuple(self.names[i] for i in order if rel[i] >= MOVES_THRESHOLD)

    @property
    def spread(self) -> float | None:
        """(high − low) relative to the default."""
        if self.low is None or self.high is None:
            return None
        return (self.high - self.low) / self.scale

    @property
    def fixed(self) -> bool:
        """No admissible parameter moves it (see the module's description)."""
        s = self.spread
        return self.n_missing == 0 and not self.moved_by and s is not None and s <= FIXED_SPREAD

    @property
    def paper_reachable(self) -> bool | None:
        """Whether the paper's value lies within the sampled values (None without one)."""
        if self.paper is None or self.low is None or self.high is None:
            return None
        return self.low <= self.paper <= self.high

    @property
    def closest_relative(self) -> float | None:
        """(sampled value nearest the paper − paper)/paper: 0 when the paper's value lies in
        the sampled range (None without a paper value or a determined one)."""
        if self.paper is None or self.low is None or self.high is None or self.paper == 0:
            return None
        nearest = min(max(self.paper, self.low), self.high)
        return (nearest - self.paper) / abs(self.paper)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "id": self.id,
            "default": self.default,
            "paper": self.paper,
            "low": self.low,
            "high": self.high,
            "n_missing": self.n_missing,
            "mu_star": list(self.mu_star),
            "sigma": list(self.sigma),
            "mu_star_conf": list(self.mu_star_conf),
            "moved_by": list(self.moved_by),
            "fixed": self.fixed,
            "paper_reachable": self.paper_reachable,
            "closest_relative": self.closest_relative,
        }


@dataclass(frozen=True)
class SensitivityResult:
    """A Morris screening of the section-4–5 numbers.

    Attributes
    ----------
    settings
        How it was run.
    parameters
        Names of the parameters screened, in column order.
    outputs
        One :class:`OutputSensitivity` per number.
    n_points
        Model evaluations.
    elapsed_s
        Wall time (s).
    provenance
        Where it was made: kneesea version, git commit, workers, scheduler, engine.
    """

    settings: MorrisSettings
    parameters: tuple[str, ...]
    outputs: tuple[OutputSensitivity, ...]
    n_points: int
    elapsed_s: float
    provenance: dict[str, Any] = field(default_factory=dict)

    def output(self, result_id: str) -> OutputSensitivity:
        """The sensitivity of one number."""
        for o in self.outputs:
            if o.id == result_id:
                return o
        raise KeyError(result_id)

    @property
    def fixed(self) -> tuple[str, ...]:
        """Ids of the numbers no admissible parameter moves."""
        return tuple(o.id for o in self.outputs if o.fixed)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (what ``kneesea sensitivity --json`` prints)."""
        return {
            "settings": self.settings.to_dict(),
            "parameters": [
                {
                    "name": n,
                    "path": unpublished(n).path,
                    "low": unpublished(n).low,
                    "high": unpublished(n).high,
                    "unit": unpublished(n).unit,
                }
                for n in self.parameters
            ],
            "thresholds": {"moves": MOVES_THRESHOLD, "fixed_spread": FIXED_SPREAD},
            "n_points": self.n_points,
            "elapsed_s": self.elapsed_s,
            "provenance": self.provenance,
            "outputs": [o.to_dict() for o in self.outputs],
        }

    def save(self, path: Path) -> Path:
        """Write the JSON form (atomically, NaN-free)."""
        from kneesea.model.files import dumps_json, write_text_atomic

        return write_text_atomic(path, dumps_json(self.to_dict()), what="sensitivity result")


def load_result(path: Path) -> SensitivityResult:
    """Read a result written by :meth:`SensitivityResult.save`.

    Raises
    ------
    InputError
        An unreadable file, or one that is not a sensitivity result.
    """
    from kneesea.model.files import read_text

    text = read_text(path, what="sensitivity result (JSON)")
    try:
        d = json.loads(text)
        s = d["settings"]
        settings = MorrisSettings(
            trajectories=int(s["trajectories"]),
            levels=int(s["levels"]),
            seed=int(s["seed"]),
            quick=bool(s["quick"]),
            variants=tuple(LoopVariant(v) for v in s["variants"]),
        )
        names = tuple(p["name"] for p in d["parameters"])
        outputs = tuple(
            OutputSensitivity(
                id=o["id"],
                default=o["default"],
                paper=o["paper"],
                low=o["low"],
                high=o["high"],
                n_missing=int(o["n_missing"]),
                names=names,
                mu_star=tuple(o["mu_star"]),
                sigma=tuple(o["sigma"]),
                mu_star_conf=tuple(o["mu_star_conf"]),
            )
            for o in d["outputs"]
        )
        return SensitivityResult(
            settings, names, outputs, int(d["n_points"]), float(d["elapsed_s"]), d["provenance"]
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(
            "sensitivity result",
            allowed=f"not a kneesea sensitivity result ({exc})",
            source=str(path),
        ) from None


def _problem(parameters: Sequence[UnpublishedParameter]) -> dict[str, Any]:
    return {
        "num_vars": len(parameters),
        "names": [p.name for p in parameters],
        "bounds": [[0.0, 1.0]] * len(parameters),
    }


def morris_points(
    settings: MorrisSettings, parameters: Sequence[UnpublishedParameter] = UNPUBLISHED
) -> np.ndarray:
    """The Morris design in the unit cube: ``trajectories (k + 1)`` rows of ``k`` columns."""
    from SALib.sample import morris as morris_sample

    return np.asarray(
        morris_sample.sample(
            _problem(parameters),
            settings.trajectories,
            num_levels=settings.levels,
            seed=settings.seed,
        ),
        dtype=float,
    )


def run_morris(
    model: Model,
    settings: MorrisSettings,
    *,
    parameters: Sequence[UnpublishedParameter] = UNPUBLISHED,
    client: Any = None,
    paper: Mapping[str, float | None] | None = None,
    provenance: Mapping[str, Any] | None = None,
) -> SensitivityResult:
    """Screen ``model`` over the unit cube of ``parameters`` with Morris' method.

    Parameters
    ----------
    model
        Unpublished values → ``{id: value}`` (e.g. :func:`evaluate` with its base bound).
    settings
        Trajectories, levels, seed.
    parameters
        The parameters screened; the others keep their default values.
    client
        A ``distributed.Client`` to run the points on (``None``: in this process).
    paper
        The paper's value of each id (default: the registry's).
    provenance
        Recorded with the result.
    """
    from SALib.analyze import morris as morris_analyze

    t0 = time.perf_counter()
    X = morris_points(settings, parameters)
    defaults = default_values(None, parameters)
    points = [defaults] + [from_unit(row, parameters) for row in X]
    if client is None:
        values = [dict(model(p)) for p in points]
    else:
        futures = client.map(model, points, pure=False)
        values = [dict(v) for v in client.gather(futures)]
    at_default, sampled = values[0], values[1:]
    paper_of = dict(paper) if paper is not None else {s.id: s.paper for s in RESULTS}
    names = tuple(p.name for p in parameters)
    outputs = []
    for rid in at_default:
        y = np.array([_num(v.get(rid)) for v in sampled])
        finite = np.isfinite(y)
        n_missing = int((~finite).sum())
        lo = float(np.min(y[finite])) if finite.any() else None
        hi = float(np.max(y[finite])) if finite.any() else None
        extra: dict[str, tuple[float, ...]] = {}
        if n_missing == 0:
            Xu = np.array([[p.to_unit(pt[p.name]) for p in parameters] for pt in points[1:]])
            res = morris_analyze.analyze(
                _problem(parameters),
                Xu,
                y,
                num_levels=settings.levels,
                seed=settings.seed,
                print_to_console=False,
            )
            extra = {
                "mu_star": tuple(float(v) for v in res["mu_star"]),
                "sigma": tuple(float(v) for v in res["sigma"]),
                "mu_star_conf": tuple(float(v) for v in res["mu_star_conf"]),
            }
        d = at_default.get(rid)
        outputs.append(
            OutputSensitivity(
                id=rid,
                default=None if d is None or not math.isfinite(d) else float(d),
                paper=paper_of.get(rid),
                low=lo,
                high=hi,
                n_missing=n_missing,
                names=names,
                **extra,
            )
        )
    return SensitivityResult(
        settings,
        names,
        tuple(outputs),
        len(points),
        time.perf_counter() - t0,
        dict(provenance or {}),
    )


def _num(v: float | None) -> float:
    return math.nan if v is None else float(v)


@dataclass(frozen=True)
class _BoundModel:
    """:func:`evaluate` with its base configuration, variants and (optionally) tasks bound
    (picklable for Dask)."""

    base: ExperimentConfig
    variants: tuple[LoopVariant, ...]
    tasks: tuple[Task, ...] | None = None

    def __call__(self, values: Mapping[str, float]) -> dict[str, float | None]:
        return evaluate(values, self.base, self.variants, self.tasks)


def task_model(ids: Sequence[str], quick: bool = True) -> Model:
    """The section-4–5 model restricted to the tasks that compute ``ids`` (each once)."""
    from kneesea.experiments.registry import result_spec

    seen: dict[Task, None] = {}
    for rid in ids:
        seen.setdefault(result_spec(rid).task, None)
    base = ExperimentConfig.of_records(quick)
    return _BoundModel(base, tuple(LoopVariant), tuple(seen))


def bound_model(settings: MorrisSettings) -> Model:
    """The section-4–5 model of ``settings`` (quick or full records, its variants)."""
    base = ExperimentConfig.of_records(settings.quick)
    return _BoundModel(base, settings.variants)


# --------------------------------------------------------------------------------------------
# Sobol (Saltelli's estimators, SALib)
# --------------------------------------------------------------------------------------------


class SobolBasis(enum.Enum):
    """What a number's Sobol indices rest on."""

    ESTIMATED = "estimated"
    """Saltelli's estimators over the parameters that enter it, each index over the base
    samples whose three runs (A, B, AB_i) determine the number."""
    NOTHING_ENTERS = "nothing enters"
    """No unpublished parameter enters it (Morris screening: μ* = 0 for every one):
    S1 = ST = 0 by construction, without runs."""
    NOT_DETERMINED = "not determined"
    """For some index more than :data:`MAX_DROPPED` of the base samples lack a determined run:
    no index of the value; the indices of *whether* it is determined instead."""
    CONSTANT = "constant"
    """One value over every run: nothing to apportion."""


@dataclass(frozen=True)
class SobolSettings:
    """Settings of a Sobol analysis.

    Attributes
    ----------
    base_samples
        N, the base sample size of Saltelli's scheme (a power of two): ``N (k + 2)`` model
        runs for ``k`` parameters (first and total order only).
    seed
        Seed of the scrambled Sobol' sequence and of the bootstrap of the intervals.
    resamples
        Bootstrap resamples of the 95 % confidence intervals.
    quick
        Records of ``reproduce --quick`` (True) or the full ones.
    variants
        Loop variants run.
    """

    base_samples: int = 32
    seed: int = 2015
    resamples: int = 200
    quick: bool = True
    variants: tuple[LoopVariant, ...] = tuple(LoopVariant)

    def __post_init__(self) -> None:
        check_base_samples("--sobol", self.base_samples)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "method": "sobol (Saltelli 2010 / Jansen estimators, SALib)",
            "base_samples": self.base_samples,
            "seed": self.seed,
            "resamples": self.resamples,
            "quick": self.quick,
            "variants": [v.value for v in self.variants],
        }


def check_base_samples(option: str, n: Any) -> int:
    """``n`` if it is a base sample size Saltelli's scheme accepts (a power of two in
    [4, 65536]), else an :class:`InputError` naming ``option``."""
    if isinstance(n, bool) or not isinstance(n, int) or not 4 <= n <= 2**16 or n & (n - 1):
        raise InputError(option, n, "must be a power of two in [4, 65536]")
    return n


@dataclass(frozen=True)
class SobolOutput:
    """First- and total-order Sobol indices of one number.

    Attributes
    ----------
    id
        Registry id.
    names
        The parameters of its analysis, in index order.
    s1, s1_conf, st, st_conf
        First-order and total indices and the half-widths of their bootstrap 95 % intervals
        (empty unless ``basis`` is ESTIMATED or NOTHING_ENTERS).
    low, high
        Smallest and largest value over the runs (``None`` if never determined).
    n_missing
        Runs at which it was not determined.
    n_runs
        Runs of the analysis.
    n_dropped
        The most base samples left out of one index because one of its runs (A, B or AB_i)
        did not determine the number (at most :data:`MAX_DROPPED` of N when estimated).
    basis
        :class:`SobolBasis`.
    determined_s1, determined_s1_conf, determined_st, determined_st_conf
        When the number is not determined at some runs: the indices of the indicator
        "determined (1) or not (0)" — which parameters decide *whether* the number can be
        read — and their intervals (empty otherwise).
    """

    id: str
    names: tuple[str, ...]
    s1: tuple[float, ...]
    s1_conf: tuple[float, ...]
    st: tuple[float, ...]
    st_conf: tuple[float, ...]
    low: float | None
    high: float | None
    n_missing: int
    n_runs: int
    n_dropped: int = 0
    basis: SobolBasis = SobolBasis.ESTIMATED
    determined_s1: tuple[float, ...] = ()
    determined_s1_conf: tuple[float, ...] = ()
    determined_st: tuple[float, ...] = ()
    determined_st_conf: tuple[float, ...] = ()

    @property
    def determined_share(self) -> float | None:
        """Share of the runs that determine the number (``None`` without runs)."""
        return None if self.n_runs == 0 else 1.0 - self.n_missing / self.n_runs

    def ranked(self) -> tuple[str, ...]:
        """The parameters by total index, largest first."""
        order = sorted(range(len(self.st)), key=lambda i: -self.st[i])
        return tuple(self.names[i] for i in order)

    def ranked_determined(self) -> tuple[str, ...]:
        """The parameters by total index of "determined or not", largest first."""
        order = sorted(range(len(self.determined_st)), key=lambda i: -self.determined_st[i])
        return tuple(self.names[i] for i in order)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "id": self.id,
            "basis": self.basis.value,
            "names": list(self.names),
            "S1": list(self.s1),
            "S1_conf": list(self.s1_conf),
            "ST": list(self.st),
            "ST_conf": list(self.st_conf),
            "low": self.low,
            "high": self.high,
            "n_missing": self.n_missing,
            "n_runs": self.n_runs,
            "n_dropped": self.n_dropped,
            "determined_share": self.determined_share,
            "determined_S1": list(self.determined_s1),
            "determined_S1_conf": list(self.determined_s1_conf),
            "determined_ST": list(self.determined_st),
            "determined_ST_conf": list(self.determined_st_conf),
        }

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> SobolOutput:
        """Inverse of :meth:`to_dict`."""

        def floats(key: str) -> tuple[float, ...]:
            return tuple(float(x) for x in d.get(key, ()))

        st = floats("ST")
        missing = int(d["n_missing"])
        default_basis = (
            SobolBasis.ESTIMATED
            if st
            else SobolBasis.NOT_DETERMINED
            if missing
            else SobolBasis.CONSTANT
        )
        return SobolOutput(
            str(d["id"]),
            tuple(d["names"]),
            floats("S1"),
            floats("S1_conf"),
            st,
            floats("ST_conf"),
            d["low"],
            d["high"],
            missing,
            int(d["n_runs"]),
            int(d.get("n_dropped", 0)),
            SobolBasis(d.get("basis", default_basis.value)),
            floats("determined_S1"),
            floats("determined_S1_conf"),
            floats("determined_ST"),
            floats("determined_ST_conf"),
        )


@dataclass(frozen=True)
class SobolRun:
    """The runs of one Sobol analysis: the points (unit cube) and every number at each."""

    parameters: tuple[str, ...]
    unit_points: np.ndarray
    values: tuple[dict[str, float | None], ...]


def sobol_points(settings: SobolSettings, parameters: Sequence[UnpublishedParameter]) -> np.ndarray:
    """Saltelli's design in the unit cube: ``N (k + 2)`` rows of ``k`` columns."""
    from SALib.sample import sobol as sobol_sample

    return np.asarray(
        sobol_sample.sample(
            _problem(parameters),
            settings.base_samples,
            calc_second_order=False,
            seed=settings.seed,
        ),
        dtype=float,
    )


@dataclass(frozen=True)
class _Indices:
    s1: tuple[float, ...]
    s1_conf: tuple[float, ...]
    st: tuple[float, ...]
    st_conf: tuple[float, ...]
    dropped: tuple[int, ...]
    """Per index: base samples left out (a run of A, B or AB_i not determined)."""


def saltelli_indices(y: np.ndarray, k: int, *, resamples: int, seed: int) -> _Indices:
    """S1 and ST of ``k`` parameters from the values ``y`` (NaN: not determined) at Saltelli's
    ``N (k + 2)`` points (SALib's order: per base sample A, AB_1 … AB_k, B).

    SALib's estimators (Saltelli 2010 for S1, Jansen for ST, on the standardised values), each
    index over only the base samples whose runs A, B and AB_i are all determined: a run that
    is not determined costs the one index it belongs to (or, for A or B, that base sample of
    every index), not the base sample of all of them. Intervals: half-width of the bootstrap
    95 % interval over those base samples (``resamples`` resamples)."""
    from SALib.analyze.sobol import first_order, separate_output_values, total_order
    from scipy.stats import norm

    y = np.asarray(y, dtype=float)
    n = y.size // (k + 2)
    finite = np.isfinite(y)
    z = (y - np.mean(y[finite])) / (np.std(y[finite]) or 1.0)
    A, B, AB, _ = separate_output_values(z, k, n, False)
    rng = np.random.default_rng(seed)
    zq = float(norm.ppf(0.975))
    out: dict[str, list[Any]] = {"s1": [], "s1_conf": [], "st": [], "st_conf": [], "dropped": []}
    for j in range(k):
        keep = np.isfinite(A) & np.isfinite(B) & np.isfinite(AB[:, j])
        a, b, ab = A[keep], B[keep], AB[keep, j]
        m = a.size
        out["dropped"].append(n - m)
        if m < 2:
            out["s1"].append(math.nan)
            out["st"].append(math.nan)
            out["s1_conf"].append(math.nan)
            out["st_conf"].append(math.nan)
            continue
        r = rng.integers(m, size=(m, resamples))
        with warnings.catch_warnings():
            # a constant subset (e.g. a resample of the indicator "determined"): SALib gives 0
            warnings.filterwarnings("ignore", "Constant values encountered", UserWarning)
            out["s1"].append(float(first_order(a, ab, b)))
            out["st"].append(float(total_order(a, ab, b)))
            out["s1_conf"].append(zq * float(np.std(first_order(a[r], ab[r], b[r]), ddof=1)))
            out["st_conf"].append(zq * float(np.std(total_order(a[r], ab[r], b[r]), ddof=1)))
    return _Indices(**{key: tuple(v) for key, v in out.items()})


def _varies(y: np.ndarray) -> bool:
    return y.size > 0 and float(np.ptp(y)) > 1e-12 * max(1.0, abs(float(np.mean(y))))


def sobol_output(
    rid: str,
    y: np.ndarray,
    names: Sequence[str],
    settings: SobolSettings,
) -> SobolOutput:
    """The :class:`SobolOutput` of one number from its values ``y`` (NaN: not determined) at
    :func:`sobol_points`' runs over the parameters ``names``.

    Indices of the value when, for every parameter, at most :data:`MAX_DROPPED` of the base
    samples lack a determined run and the determined values vary. Where the number is not
    determined at some runs, also the indices of the indicator "determined or not" (a
    function of the parameters like any other, so the same estimators apply without loss):
    which parameters decide whether it can be read."""
    k = len(names)
    y = np.asarray(y, dtype=float)
    finite = np.isfinite(y)
    n_missing = int((~finite).sum())
    lo = float(np.min(y[finite])) if finite.any() else None
    hi = float(np.max(y[finite])) if finite.any() else None
    kw = {"resamples": settings.resamples, "seed": settings.seed}
    det: dict[str, tuple[float, ...]] = {}
    if n_missing and finite.any():
        d = saltelli_indices(finite.astype(float), k, **kw)
        det = {
            "determined_s1": d.s1,
            "determined_s1_conf": d.s1_conf,
            "determined_st": d.st,
            "determined_st_conf": d.st_conf,
        }
    n = y.size // (k + 2)
    if not _varies(y[finite]):
        basis = SobolBasis.NOT_DETERMINED if n_missing else SobolBasis.CONSTANT
        return SobolOutput(
            rid, tuple(names), (), (), (), (), lo, hi, n_missing, y.size, 0, basis, **det
        )
    idx = saltelli_indices(y, k, **kw)
    worst = max(idx.dropped)
    if worst > MAX_DROPPED * n:
        return SobolOutput(
            rid, tuple(names), (), (), (), (), lo, hi, n_missing, y.size, worst,
            SobolBasis.NOT_DETERMINED, **det,
        )  # fmt: skip
    return SobolOutput(
        rid, tuple(names), idx.s1, idx.s1_conf, idx.st, idx.st_conf, lo, hi, n_missing,
        y.size, worst, SobolBasis.ESTIMATED, **det,
    )  # fmt: skip


def run_sobol(
    model: Model,
    settings: SobolSettings,
    *,
    parameters: Sequence[UnpublishedParameter],
    ids: Sequence[str] | None = None,
    client: Any = None,
) -> tuple[tuple[SobolOutput, ...], SobolRun]:
    """First- and total-order Sobol indices of ``model``'s numbers over ``parameters``' box.

    The other unpublished parameters keep their defaults. Each number's indices by
    :func:`sobol_output`: a run where the number is not determined costs the base sample of
    the index it belongs to; past :data:`MAX_DROPPED` of them for some index, or for a
    constant number, no index (its range, and which parameters decide whether it is
    determined).

    Parameters
    ----------
    model
        Unpublished values → ``{id: value}``.
    settings
        Base sample size, seed, bootstrap.
    parameters
        The parameters varied (those that enter the numbers analysed).
    ids
        The numbers analysed (default: every number the model returns).
    client
        A ``distributed.Client`` (``None``: in this process).

    Examples
    --------
    >>> from kneesea.experiments.unpublished import unpublished
    >>> ps = (unpublished("gear_efficiency"), unpublished("gear_friction"))
    >>> def y(v):  # linear in the unit coordinates: S1 = ST = 4/5 and 1/5
    ...     return {"y": 2 * ps[0].to_unit(v["gear_efficiency"]) + ps[1].to_unit(v["gear_friction"])}
    >>> (out,), run = run_sobol(y, SobolSettings(base_samples=1024, seed=1), parameters=ps)
    >>> [round(s, 1) for s in out.st], run.unit_points.shape
    ([0.8, 0.2], (4096, 2))
    """
    X = sobol_points(settings, parameters)
    points = [from_unit(row, parameters) for row in X]
    if client is None:
        values = [dict(model(p)) for p in points]
    else:
        values = [dict(v) for v in client.gather(client.map(model, points, pure=False))]
    names = tuple(p.name for p in parameters)
    todo = tuple(ids) if ids is not None else tuple(values[0])
    outputs = tuple(
        sobol_output(rid, np.array([_num(v.get(rid)) for v in values]), names, settings)
        for rid in todo
    )
    return outputs, SobolRun(names, X, tuple(values))


def entering_parameters(screening: SensitivityResult, ids: Sequence[str]) -> tuple[str, ...]:
    """The parameters that enter any of ``ids`` according to a Morris screening: μ* > 0 for a
    number with indices, or (for a number not determined everywhere) any parameter that
    enters a number of the same experiment. A parameter that does not enter has Sobol
    indices 0 by construction, so leaving it out only saves runs."""
    from kneesea.experiments.registry import result_spec

    names = screening.parameters
    entered: set[str] = set()
    by_exp: dict[ExperimentId, set[str]] = {}
    for o in screening.outputs:
        exp = result_spec(o.id).experiment
        if o.mu_star:
            nz = {n for n, m in zip(names, o.mu_star, strict=True) if m > 1e-9 * o.scale}
            by_exp.setdefault(exp, set()).update(nz)
    for rid in ids:
        o = screening.output(rid)
        if o.mu_star:
            entered |= {n for n, m in zip(names, o.mu_star, strict=True) if m > 1e-9 * o.scale}
        else:
            entered |= by_exp.get(result_spec(rid).experiment, set())
    return tuple(n for n in names if n in entered)


SobolKey = tuple[str, str | None]
"""An analysis of :func:`sobol_by_experiment`: (experiment, loop variant or ``None``)."""


def sobol_groups(
    variants: Sequence[LoopVariant] = tuple(LoopVariant),
    experiments: Sequence[ExperimentId] = SECTION_45,
) -> dict[SobolKey, tuple[str, ...]]:
    """The analyses of :func:`sobol_by_experiment`, in registry order: one per experiment and
    loop variant (γ has none), each with the ids of its numbers."""
    groups: dict[SobolKey, list[str]] = {}
    for s in section_45_specs(variants):
        if s.experiment in experiments:
            key = (s.experiment.value, None if s.variant is None else s.variant.value)
            groups.setdefault(key, []).append(s.id)
    return {k: tuple(v) for k, v in groups.items()}


def sobol_key(entry: Mapping[str, Any]) -> SobolKey:
    """The :data:`SobolKey` of an analysis entry of a Sobol document."""
    return (str(entry["experiment"]), entry.get("variant"))


def _nothing_enters(screening: SensitivityResult, rid: str) -> SobolOutput:
    o = screening.output(rid)
    zeros = (0.0,) * len(screening.parameters)
    return SobolOutput(
        rid, screening.parameters, zeros, zeros, zeros, zeros, o.low, o.high, 0, 0, 0,
        SobolBasis.NOTHING_ENTERS,
    )  # fmt: skip


def sobol_by_experiment(
    screening: SensitivityResult,
    settings: SobolSettings,
    *,
    base_samples: Mapping[ExperimentId, int] | None = None,
    experiments: Sequence[ExperimentId] = SECTION_45,
    skip: Container[SobolKey] = (),
    client: Any = None,
    progress: Callable[[str], None] | None = None,
    on_entry: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Sobol indices of every section-4–5 number of ``settings.variants``, one analysis per
    experiment and loop variant (:func:`sobol_groups`) over the parameters that enter it
    (:func:`entering_parameters`).

    Parameters
    ----------
    screening
        The Morris screening that says which parameters enter which number.
    settings
        Default base sample size, seed, bootstrap, records, variants.
    base_samples
        N per experiment where it differs from ``settings.base_samples``.
    experiments
        The experiments analysed (default: all of sections 4–5).
    skip
        Analyses left out (e.g. done already).
    client
        A ``distributed.Client`` (``None``: in this process).
    progress
        Called with a line after each analysis.
    on_entry
        Called after each analysis with a document of that analysis alone (the form
        :func:`merge_sobol` merges), e.g. to save it at once.

    Returns
    -------
    dict
        The JSON-ready document: settings; per analysis its experiment, variant, parameters,
        N, seed, runs, wall time and every run's values; every number's indices
        (:meth:`SobolOutput.to_dict`; a number nothing enters has S1 = ST = 0 by
        construction, without runs); total wall time.
    """
    t0 = time.perf_counter()
    doc: dict[str, Any] = {"settings": settings.to_dict(), "experiments": [], "outputs": []}
    for key, ids in sobol_groups(settings.variants, experiments).items():
        if key in skip:
            continue
        exp = ExperimentId(key[0])
        names = entering_parameters(screening, ids)
        n = (base_samples or {}).get(exp, settings.base_samples)
        entry: dict[str, Any] = {
            "experiment": key[0],
            "variant": key[1],
            "parameters": list(names),
            "N": n,
            "seed": settings.seed,
            "resamples": settings.resamples,
            "quick": settings.quick,
        }
        t1 = time.perf_counter()
        if not names:
            entry.update(
                runs=0,
                elapsed_s=0.0,
                note=(
                    "no unpublished parameter enters (Morris screening over "
                    f"{screening.n_points} runs: μ* = 0 for every parameter): "
                    "S1 = ST = 0 by construction"
                ),
            )
            outs: tuple[SobolOutput, ...] = tuple(_nothing_enters(screening, r) for r in ids)
        else:
            outs, run = run_sobol(
                task_model(ids, settings.quick),
                dataclasses.replace(settings, base_samples=n),
                parameters=[unpublished(x) for x in names],
                ids=ids,
                client=client,
            )
            entry.update(
                runs=len(run.values),
                elapsed_s=time.perf_counter() - t1,
                values={rid: [v.get(rid) for v in run.values] for rid in ids},
            )
        one = {"settings": settings.to_dict(), "experiments": [entry], "outputs": []}
        one["outputs"] = [o.to_dict() for o in outs]
        doc["experiments"].append(entry)
        doc["outputs"] += one["outputs"]
        if on_entry is not None:
            on_entry(one)
        if progress is not None:
            label = key[0] if key[1] is None else f"{key[0]} {key[1]}"
            progress(f"sobol {label}: N = {n}, {entry['runs']} runs in {entry['elapsed_s']:.0f} s")
    doc["elapsed_s"] = time.perf_counter() - t0
    return doc


def merge_sobol(base: Mapping[str, Any] | None, new: Mapping[str, Any]) -> dict[str, Any]:
    """One Sobol document from ``base`` and ``new`` (documents of :func:`sobol_by_experiment`):
    every analysis of either, ``new``'s where both have one (same experiment and variant),
    in registry order; so a run made in pieces loses nothing.

    Raises
    ------
    InputError
        The two were made on different records (quick and full): their numbers differ.
    """
    if base is not None and bool(base["settings"]["quick"]) != bool(new["settings"]["quick"]):
        raise InputError(
            "--full", new["settings"]["quick"], "must match the records of the file merged into"
        )
    order = {k: i for i, k in enumerate(sobol_groups())}
    rank = {s.id: i for i, s in enumerate(RESULTS)}
    entries = {sobol_key(e): e for e in (base or {}).get("experiments", ())}
    entries |= {sobol_key(e): e for e in new["experiments"]}
    outputs = {o["id"]: o for o in (base or {}).get("outputs", ())}
    outputs |= {o["id"]: o for o in new["outputs"]}
    kept = sorted(entries.values(), key=lambda e: order.get(sobol_key(e), len(order)))
    variants = {e["variant"] for e in kept if e.get("variant") is not None}
    settings = dict(new["settings"]) | {
        "variants": [v.value for v in LoopVariant if v.value in variants],
        "base_samples": sorted({int(e["N"]) for e in kept if e.get("runs")}),
    }
    return {
        "settings": settings,
        "experiments": kept,
        "outputs": sorted(outputs.values(), key=lambda o: rank.get(o["id"], len(rank))),
        "elapsed_s": float(sum(float(e.get("elapsed_s", 0.0)) for e in kept)),
    }
