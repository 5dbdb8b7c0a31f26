"""How far each held-out number can go over the admissible box, and why it misses the paper.

The joint calibration (:mod:`kneesea.experiments.calibration`) fits the training half; a
held-out number that still misses the paper by more than :data:`TOLERANCE` needs a reason.
:func:`reach` bounds the number's *reachable range*: the value closest to the paper's over
the admissible box of the parameters that enter its experiment — found by minimising
|ln(value/paper)| of that number alone (a reachability bound, never a preset: nothing is
tuned), from the best of the screening samples, the calibrated point and a Latin hypercube,
refined by a bounded Powell search. :func:`classify` then says why it misses:

* :attr:`Why.UNREACHABLE` — no admissible point found comes within the tolerance: the
  paper's value ± 20 % lies outside the reachable range. The parameters that sit on a bound
  of their range at the closest point are named: they are what pushes the number towards the
  paper, and the range stops them.
* :attr:`Why.TRADE_OFF` — some admissible point reaches it, but that point breaks training
  numbers the calibration met (they are listed), and varying only the parameters no training
  experiment sees does not reach it: the paper's numbers conflict through the model.
* :attr:`Why.UNSEEN` — it is reached by varying only parameters no training number depends on
  (the wearer of section 5), the training fit untouched: the held-out check cannot test it,
  and fitting those on this number would be fitting on the held-out half.
* :attr:`Why.COMPATIBLE` — some admissible point reaches it and breaks no training number
  the calibration met: the training half does not decide it, and the joint fit simply did
  not land there (a sign it is not unique, or not converged).
* :attr:`Why.MET` — within the tolerance at the calibrated point (not a miss).

A bound from optimisation is what the search found, not a proof; it is reported with the
sampled range (every screening run) and the number of runs behind it.

Examples
--------
>>> from kneesea.experiments.unpublished import unpublished
>>> eff = unpublished("gear_efficiency")
>>> def model(v):  # y rises with the efficiency, at most 1.1 × 2 = 2.2 at its top
...     return {"y": 2.0 * (1.0 + 0.1 * eff.to_unit(v["gear_efficiency"]))}
>>> r = reach(model, "y", 3.0, parameters=(eff,), start={"gear_efficiency": 0.6})
>>> round(r.bound, 3), round(r.bound_relative, 3), r.at_bound
(2.2, -0.267, ('gear_efficiency',))
"""

from __future__ import annotations

import enum
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from kneesea.experiments.unpublished import (
    UnpublishedParameter,
    from_unit,
    to_unit,
    unpublished,
)
from kneesea.model.validation import InputError

__all__ = [
    "MECHANISMS",
    "MISSING_OBJECTIVE",
    "PROFILE_POINTS",
    "TOLERANCE",
    "Reach",
    "ReachReport",
    "Why",
    "classify",
    "held_out_reach",
    "load_reach",
    "reach",
    "save_reach",
]

TOLERANCE = 0.20
"""The issue's target: a held-out number within 20 % of the paper."""

MISSING_OBJECTIVE = 10.0
"""|ln(value/paper)| given to a point where the number is not determined."""

Model = Callable[[Mapping[str, float]], Mapping[str, float | None]]


class Why(enum.Enum):
    """Why a held-out number misses the paper (see the module's description)."""

    MET = "met"
    UNREACHABLE = "unreachable"
    TRADE_OFF = "trade-off"
    UNSEEN = "unseen"
    COMPATIBLE = "compatible"


@dataclass(frozen=True)
class Reach:
    """The reachable range of one number toward the paper's value.

    Attributes
    ----------
    id
        Registry id.
    paper
        The paper's value.
    start_value
        The number at the start point (the calibrated set).
    bound
        The value closest to the paper found over the box (``None``: never determined).
    point
        The unpublished values at ``bound`` (every parameter varied, others at the start).
    at_bound
        Parameters on a bound of their range at ``point`` (what pushes toward the paper).
    sampled_low, sampled_high
        The range of the number over every run of the search and the samples given.
    n_runs
        Runs behind the bound (samples given + search + local refinement).
    parameters
        The parameters varied.
    """

    id: str
    paper: float
    start_value: float | None
    bound: float | None
    point: dict[str, float]
    at_bound: tuple[str, ...]
    sampled_low: float | None
    sampled_high: float | None
    n_runs: int
    parameters: tuple[str, ...]

    @property
    def bound_relative(self) -> float | None:
        """(bound − paper)/paper."""
        return None if self.bound is None else (self.bound - self.paper) / abs(self.paper)

    @property
    def reachable(self) -> bool:
        """Whether a point within :data:`TOLERANCE` of the paper was found."""
        r = self.bound_relative
        return r is not None and abs(r) <= TOLERANCE

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "id": self.id,
            "paper": self.paper,
            "start_value": self.start_value,
            "bound": self.bound,
            "bound_relative": self.bound_relative,
            "point": self.point,
            "at_bound": list(self.at_bound),
            "sampled_low": self.sampled_low,
            "sampled_high": self.sampled_high,
            "n_runs": self.n_runs,
            "parameters": list(self.parameters),
        }

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> Reach:
        """Inverse of :meth:`to_dict`."""
        return Reach(
            str(d["id"]),
            float(d["paper"]),
            d["start_value"],
            d["bound"],
            {str(k): float(v) for k, v in d["point"].items()},
            tuple(d["at_bound"]),
            d["sampled_low"],
            d["sampled_high"],
            int(d["n_runs"]),
            tuple(d["parameters"]),
        )


def _objective(v: float | None, paper: float) -> float:
    if v is None or not math.isfinite(v) or v <= 0 or paper <= 0:
        return MISSING_OBJECTIVE
    return abs(math.log(v / paper))


def reach(
    model: Model,
    result_id: str,
    paper: float,
    *,
    parameters: Sequence[UnpublishedParameter],
    start: Mapping[str, float],
    samples: Sequence[tuple[Mapping[str, float], float | None]] = (),
    search: int = 16,
    local_runs: int = 60,
    seed: int = 2015,
) -> Reach:
    """The value of ``result_id`` closest to ``paper`` over the box of ``parameters``.

    Parameters
    ----------
    model
        Unpublished values → ``{id: value}`` (at least ``result_id``); run in this process.
    result_id, paper
        The number and the paper's value of it.
    parameters
        The parameters varied over their admissible ranges (the others stay at ``start``).
    start
        The unpublished values the search starts from (the calibrated set).
    samples
        Runs already made (values, the number there), e.g. a screening's.
    search
        Latin-hypercube points run before the local refinement.
    local_runs
        Most runs of the bounded Powell refinement from the best point so far.
    seed
        Seed of the Latin hypercube.
    """
    from scipy.optimize import minimize
    from scipy.stats import qmc

    names = tuple(p.name for p in parameters)
    seen: list[tuple[dict[str, float], float | None]] = []

    def run(values: Mapping[str, float]) -> float | None:
        full = {**dict(start), **dict(values)}
        v = model(full).get(result_id)
        out = None if v is None or not math.isfinite(float(v)) else float(v)
        seen.append((full, out))
        return out

    start_value = run({})
    if not parameters:  # nothing enters the number: its reach is the one value
        return Reach(
            result_id,
            float(paper),
            start_value,
            start_value,
            dict(start),
            (),
            start_value,
            start_value,
            1,
            (),
        )
    for values, v in samples:
        full = {**dict(start), **{n: float(values[n]) for n in names if n in values}}
        seen.append((full, None if v is None or not math.isfinite(v) else float(v)))
    if search > 0:
        for u in qmc.LatinHypercube(d=len(parameters), seed=seed).random(search):
            run(from_unit(u, parameters))

    def best() -> tuple[dict[str, float], float | None]:
        return min(seen, key=lambda s: _objective(s[1], paper))

    if local_runs > 0:
        x0 = to_unit(best()[0], parameters)

        def f(u: np.ndarray) -> float:
            return _objective(run(from_unit(np.clip(u, 0.0, 1.0), parameters)), paper)

        minimize(
            f,
            x0,
            method="Powell",
            bounds=[(0.0, 1.0)] * len(parameters),
            options={"maxfev": local_runs, "xtol": 1e-3, "ftol": 1e-4},
        )
    point, bound = best()
    u = to_unit(point, parameters)
    at_bound = tuple(n for n, x in zip(names, u, strict=True) if x <= 1e-3 or x >= 1 - 1e-3)
    finite = [v for _, v in seen if v is not None]
    return Reach(
        result_id,
        float(paper),
        start_value,
        bound,
        {k: float(v) for k, v in point.items()},
        at_bound,
        min(finite) if finite else None,
        max(finite) if finite else None,
        len(seen),
        names,
    )


@dataclass(frozen=True)
class ReachReport:
    """One held-out number: its reach, the reason it misses, and the training trade-off.

    Attributes
    ----------
    reach
        The reachable range over the box of every parameter that enters its experiment.
    unseen
        The reach varying only parameters no training experiment sees (``None``: there are
        none for this number, or it was not needed).
    why
        The classification.
    calibrated
        The number at the calibrated set.
    broken
        Training numbers within the tolerance at the calibrated set and outside it at the
        point of ``reach`` (for a :attr:`Why.TRADE_OFF`): id → relative error there.
    mechanism
        The physical mechanism, in words (from the experiment; documented).
    profile
        For a :attr:`Why.UNSEEN` number moved by one unseen parameter: the number on a grid
        of :data:`PROFILE_POINTS` values of that parameter over its range, everything else at
        the calibrated set, as (parameter value, number) pairs — what value the number needs
        (:meth:`needed`). A description, not a fit: nothing of it is shipped as a preset.
    """

    reach: Reach
    unseen: Reach | None
    why: Why
    calibrated: float | None
    broken: dict[str, float | None] = field(default_factory=dict)
    mechanism: str = ""
    profile: tuple[tuple[float, float | None], ...] = ()

    def needed(self, tolerance: float = TOLERANCE) -> tuple[float, float] | None:
        """The lowest and highest profile value of the unseen parameter at which the number
        lies within ``tolerance`` of the paper (``None``: none, or no profile); the grid's
        resolution, not an interpolation.

        Examples
        --------
        >>> box = Reach("y", 1.0, 2.0, 1.0, {}, (), 1.0, 2.0, 3, ("knee_compliant_stiffness",))
        >>> ReachReport(box, box, Why.UNSEEN, 2.0, profile=((1.0, 1.1), (3.0, 1.5), (9.0, 2.0))).needed()
        (1.0, 1.0)
        """
        ok = [
            x
            for x, v in self.profile
            if v is not None and abs((v - self.reach.paper) / abs(self.reach.paper)) <= tolerance
        ]
        return (min(ok), max(ok)) if ok else None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "id": self.reach.id,
            "why": self.why.value,
            "calibrated": self.calibrated,
            "reach": self.reach.to_dict(),
            "unseen": None if self.unseen is None else self.unseen.to_dict(),
            "broken": self.broken,
            "mechanism": self.mechanism,
            "profile": [list(p) for p in self.profile],
        }

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> ReachReport:
        """Inverse of :meth:`to_dict`."""
        return ReachReport(
            Reach.from_dict(d["reach"]),
            None if d["unseen"] is None else Reach.from_dict(d["unseen"]),
            Why(d["why"]),
            d["calibrated"],
            dict(d["broken"]),
            str(d["mechanism"]),
            tuple((float(x), None if v is None else float(v)) for x, v in d.get("profile", ())),
        )


def classify(
    calibrated: float | None,
    paper: float,
    box: Reach,
    unseen: Reach | None,
    training_calibrated: Mapping[str, float | None],
    training_at_reach: Mapping[str, float | None],
    training_paper: Mapping[str, float],
    *,
    tolerance: float = TOLERANCE,
) -> tuple[Why, dict[str, float | None]]:
    """Why a held-out number misses (module description) and the training numbers broken.

    Examples
    --------
    >>> box = Reach("y", 1.0, 2.0, 1.1, {}, (), 1.1, 2.0, 10, ("gear_efficiency",))
    >>> classify(2.0, 1.0, box, None, {"t": 1.0}, {"t": 1.5}, {"t": 1.0})
    (<Why.TRADE_OFF: 'trade-off'>, {'t': 0.5})
    >>> far = Reach("y", 1.0, 2.0, 1.5, {}, ("gear_efficiency",), 1.5, 2.0, 10, ("gear_efficiency",))
    >>> classify(2.0, 1.0, far, None, {"t": 1.0}, {"t": 1.0}, {"t": 1.0})
    (<Why.UNREACHABLE: 'unreachable'>, {})
    """

    def rel(v: float | None, p: float) -> float | None:
        return None if v is None else (v - p) / abs(p)

    r = rel(calibrated, paper)
    if r is not None and abs(r) <= tolerance:
        return Why.MET, {}
    if not box.reachable and not (unseen is not None and unseen.reachable):
        return Why.UNREACHABLE, {}
    if unseen is not None and unseen.reachable:
        return Why.UNSEEN, {}
    broken: dict[str, float | None] = {}
    for tid, p in training_paper.items():
        before, after = rel(training_calibrated.get(tid), p), rel(training_at_reach.get(tid), p)
        if (
            before is not None
            and abs(before) <= tolerance
            and (after is None or abs(after) > tolerance)
        ):
            broken[tid] = after
    return (Why.TRADE_OFF if broken else Why.COMPATIBLE), broken


def save_reach(reports: Sequence[ReachReport], path: Path, meta: Mapping[str, Any]) -> Path:
    """Write the reports (and how they were made) as JSON, atomically."""
    from kneesea.model.files import dumps_json, write_text_atomic

    doc = {**dict(meta), "reports": [r.to_dict() for r in reports]}
    return write_text_atomic(path, dumps_json(doc, indent=1), what="reach of the held-out half")


def load_reach(path: Path) -> tuple[tuple[ReachReport, ...], dict[str, Any]]:
    """Read what :func:`save_reach` wrote.

    Raises
    ------
    InputError
        Unreadable, or not a reach result.
    """
    from kneesea.model.files import read_text

    text = read_text(path, what="reach of the held-out half (JSON)")
    try:
        d = json.loads(text)
        reports = tuple(ReachReport.from_dict(r) for r in d["reports"])
        for r in reports:
            for n in r.reach.parameters:
                unpublished(n)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(
            "reach result", allowed=f"not a kneesea reach result ({exc})", source=str(path)
        ) from None
    meta = {k: v for k, v in d.items() if k != "reports"}
    return reports, meta


MECHANISMS: dict[str, str] = {
    "hinf_synthesis": (
        "γ is the H∞ synthesis on the published plant with Table 4's weights: no unpublished "
        "parameter enters it (μ* = 0 for all of them in the screening), so its reach is one "
        "value; its gap is the reading of Table 4 (docs/ambiguities.md)"
    ),
    "stiffness_control": (
        "T_k = k_v T + Z: the published torque loop's lag at Table 5's frequencies turns part "
        "of k_v into a negative damping k_v sin φ/ω, so the stiffness loop departs from k_v "
        "later than the spring-damper the paper's numbers follow (kneesea.experiments.gaps; "
        "tests/experiments/test_held_out_reason.py: the lag exceeds what the paper's numbers "
        "allow at 8 of 9 entries even at delay 0). What the unpublished parameters move is "
        "where the operator's excitation reads the crossing and how far the drive's limits "
        "let the loop follow: where a Table 5 entry is reached, it is by changing the "
        "operator (excitation, arm) that Fig. 16's damping runs share and the drive limits "
        "that Fig. 14's chirps see, and the point breaks those training numbers — a "
        "trade-off through the shared operator and actuator; where it is not, the crossing "
        "jumps past the paper's value (the bandwidth moves in steps of the FRF's bins)"
    ),
    "zero_torque_walking": (
        "the zero-torque loop's residual damping is the published torque loop's impedance at "
        "the gait's frequencies; of the unpublished values only the delay, the current limit "
        "and the gear's friction move it, by a few per cent"
    ),
    "torque_tracking": (
        "the rms error of the 0.1 Hz torque sine is the loop's residual impedance acting on "
        "the motion the torque gives the wearer's knee: it falls as the knee stiffens "
        "(resisting) and grows as it softens (compliant). The knee's stiffness is the only "
        "parameter that moves it much (Sobol ST ≈ 1) and no training experiment has a "
        "wearer: where the knee alone reaches the paper's value the number is unseen by the "
        "training half; where the paper's value needs a knee beyond its admissible range "
        "(stiffer than 500 N m/rad resisting, softer than 1 N m/rad compliant) it is "
        "unreachable"
    ),
}
"""The physical mechanism behind each held-out experiment's number, by experiment."""


@dataclass(frozen=True)
class _ReachJob:
    """One :func:`reach` run, picklable for Dask."""

    result_id: str
    paper: float
    parameters: tuple[str, ...]
    start: dict[str, float]
    search: int
    local_runs: int
    seed: int
    model_for: Callable[[Sequence[str]], Model]

    def __call__(self) -> Reach:
        return reach(
            self.model_for([self.result_id]),
            self.result_id,
            self.paper,
            parameters=[unpublished(n) for n in self.parameters],
            start=self.start,
            search=self.search,
            local_runs=self.local_runs,
            seed=self.seed,
        )


PROFILE_POINTS = 13
"""Grid points of the profile of an unseen number over its one unseen parameter."""


@dataclass(frozen=True)
class _ProfileJob:
    """The number over a grid of one parameter's range, the rest at ``start`` (picklable)."""

    result_id: str
    parameter: str
    start: dict[str, float]
    model_for: Callable[[Sequence[str]], Model]

    def __call__(self) -> tuple[tuple[float, float | None], ...]:
        model = self.model_for([self.result_id])
        p = unpublished(self.parameter)
        out: list[tuple[float, float | None]] = []
        for u in np.linspace(0.0, 1.0, PROFILE_POINTS):
            x = from_unit(np.array([u]), [p])[self.parameter]
            v = model({**self.start, self.parameter: x}).get(self.result_id)
            out.append((float(x), None if v is None or not math.isfinite(v) else float(v)))
        return tuple(out)


def held_out_reach(
    calibration: Any,
    screening: Any,
    *,
    client: Any = None,
    search: int = 16,
    local_runs: int = 60,
    seed: int = 2015,
    model_for: Callable[[Sequence[str]], Model] | None = None,
) -> tuple[ReachReport, ...]:
    """Why each held-out number of ``calibration`` misses the paper: its reach over the box of
    the parameters that enter its experiment (from ``screening``), the reach over those of
    them no training experiment sees, and the training numbers broken at the box's point.

    Parameters
    ----------
    calibration
        A :class:`~kneesea.experiments.calibration.CalibrationResult`.
    screening
        The Morris screening (:class:`~kneesea.experiments.sensitivity.SensitivityResult`)
        that says which parameters enter which number.
    client
        A ``distributed.Client``: one number's search per task (``None``: in this process).
    search, local_runs, seed
        Of each :func:`reach`.
    model_for
        Registry ids → the model that computes them (default:
        :func:`kneesea.experiments.sensitivity.task_model`, the section-4–5 experiments on
        the kernel).
    """
    from kneesea.experiments.calibration import Half
    from kneesea.experiments.registry import result_spec
    from kneesea.experiments.sensitivity import entering_parameters, task_model
    from kneesea.experiments.unpublished import default_values

    make = model_for if model_for is not None else task_model
    start = {**default_values(), **dict(calibration.values)}
    training = calibration.half(Half.TRAINING)
    seen_by_training = set(entering_parameters(screening, [r.id for r in training]))
    missed = [
        r
        for r in calibration.half(Half.HELD_OUT)
        if r.calibrated_relative is None or abs(r.calibrated_relative) > TOLERANCE
    ]
    jobs: list[_ReachJob] = []
    for r in missed:
        names = entering_parameters(screening, [r.id])
        jobs.append(_ReachJob(r.id, r.paper, names, start, search, local_runs, seed, make))
        hidden = tuple(n for n in names if n not in seen_by_training)
        if hidden:
            jobs.append(_ReachJob(r.id, r.paper, hidden, start, search, local_runs, seed, make))
    if client is None:
        reaches = [j() for j in jobs]
    else:
        reaches = list(client.gather([client.submit(j, pure=False) for j in jobs]))
    by_key = {(j.result_id, j.parameters): x for j, x in zip(jobs, reaches, strict=True)}
    train_model = make([t.id for t in training])
    box_points = [by_key[(j.result_id, j.parameters)].point for j in jobs if _is_box(j, jobs)]
    if client is None:
        at_points = [dict(train_model(p)) for p in box_points]
    else:
        at_points = [dict(v) for v in client.gather(client.map(train_model, box_points))]
    t_cal = {t.id: t.calibrated for t in training}
    t_paper = {t.id: t.paper for t in training}
    reports = []
    for r, at in zip(missed, at_points, strict=True):
        names = entering_parameters(screening, [r.id])
        box = by_key[(r.id, names)]
        only = tuple(n for n in names if n not in seen_by_training)
        unseen = by_key.get((r.id, only)) if only else None
        why, broken = classify(r.calibrated, r.paper, box, unseen, t_cal, at, t_paper)
        exp = result_spec(r.id).experiment.value
        reports.append(ReachReport(box, unseen, why, r.calibrated, broken, MECHANISMS.get(exp, "")))
    # what value an unseen number needs of its one unseen parameter (described, not fitted)
    profiles = [
        _ProfileJob(rep.reach.id, rep.unseen.parameters[0], start, make)
        for rep in reports
        if rep.why is Why.UNSEEN and rep.unseen is not None and len(rep.unseen.parameters) == 1
    ]
    if client is None:
        got = [j() for j in profiles]
    else:
        got = list(client.gather([client.submit(j, pure=False) for j in profiles]))
    by_id = {j.result_id: g for j, g in zip(profiles, got, strict=True)}
    return tuple(
        replace(rep, profile=by_id[rep.reach.id]) if rep.reach.id in by_id else rep
        for rep in reports
    )


def _is_box(job: _ReachJob, jobs: Sequence[_ReachJob]) -> bool:
    """The first (whole-box) job of its number."""
    return next(j for j in jobs if j.result_id == job.result_id) is job
