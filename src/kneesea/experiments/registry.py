"""The registry of every number of the paper that ``kneesea reproduce`` reproduces — ONE place.

Each :class:`ResultSpec` is one row of the report's table and one record of ``results.json``:
a stable id, the quantity, its unit, the paper's value (``None`` where the paper shows a
figure but prints no number), where the paper gives it, and the experiment that computes it.
Experiments that run through the torque controller are run for both loop variants
(:class:`LoopVariant`), and their ids end in ``.as_designed`` / ``.as_built``.

The full list is documented in ``docs/experiments.md`` (a test checks the two agree).

Examples
--------
>>> spec = result_spec("torque_bandwidth.spring3.as_built")
>>> spec.paper, spec.unit, spec.experiment.value, spec.variant.value
(9.6, 'Hz', 'torque_bandwidth', 'as_built')
>>> result_spec("stiffness_bandwidth.spring1.kv60.as_designed").paper
3.8
>>> len(RESULTS), len({t for t in tasks()})
(99, 33)
"""

from __future__ import annotations

import enum
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

from kneesea.model.validation import InputError
from kneesea.units import VelocityUnitReading

__all__ = [
    "RESULTS",
    "ExperimentId",
    "LoopVariant",
    "ResultSpec",
    "Task",
    "UnknownPrefixError",
    "ids_for_task",
    "result_spec",
    "tasks",
    "tasks_for_prefixes",
]

SPRINGS: tuple[int, ...] = (1, 2, 3)
VIRTUAL_DAMPING_NM_S_PER_RAD: tuple[float, ...] = (5.0, 10.0, 15.0)
"""b_v of section 4.4.1."""
VIRTUAL_STIFFNESS_NM_PER_RAD: tuple[float, ...] = (10.0, 30.0, 60.0)
"""k_v of section 4.4.2 and Table 5."""
GAIT_STIFFNESS_NM_PER_RAD: tuple[float, ...] = (20.0, 100.0)
"""k_v of section 5.2 (Fig. 20)."""


class LoopVariant(enum.Enum):
    """Which H∞ design runs and how the drive reads its output (see ``docs/experiments.md``).

    * ``AS_DESIGNED`` — the sampled-data-safe H∞ design, its rad/s converted to the drive's
      rpm: the loop the synthesis intends.
    * ``AS_BUILT`` — the published design (continuous, discretised), its rad/s number read by
      the drive as rpm: the loop gain falls by 2π/60 (the hypothesis of ``docs/ambiguities.md``).
    """

    AS_DESIGNED = "as_designed"
    AS_BUILT = "as_built"

    @property
    def velocity_unit(self) -> VelocityUnitReading:
        """How the drive reads the controller's command in this variant."""
        if self is LoopVariant.AS_DESIGNED:
            return VelocityUnitReading.AS_DESIGNED
        return VelocityUnitReading.AS_BUILT

    @property
    def label(self) -> str:
        """Human-readable name."""
        return "as designed" if self is LoopVariant.AS_DESIGNED else "as built (rad/s read as rpm)"


class ExperimentId(enum.Enum):
    """The paper's experiments (sections 3.1, 4 and 5) and the synthesis numbers."""

    SPRING_CHARACTERISATION = "spring_characterisation"
    """Section 3.1, Table 2, Fig. 7: position steps against a torque sensor."""
    HINF_SYNTHESIS = "hinf_synthesis"
    """Section 4.3, Fig. 13: γ of the mixed-sensitivity design."""
    TORQUE_BANDWIDTH = "torque_bandwidth"
    """Section 4.3.1, Fig. 14: chirp torque reference, output on the torque sensor."""
    DAMPING_CONTROL = "damping_control"
    """Section 4.4.1, Fig. 16: T_b = τ_l/θ̇_l with the output moved by an operator."""
    STIFFNESS_CONTROL = "stiffness_control"
    """Section 4.4.2, Fig. 17, Table 5: T_k = τ_l/θ_l with the output moved by an operator."""
    ZERO_TORQUE_WALKING = "zero_torque_walking"
    """Section 5.1, Fig. 18: τ_d = 0 while the wearer walks (3 s gait cycle)."""
    TORQUE_TRACKING = "torque_tracking"
    """Section 5.1, Fig. 19: 6 N m, 0.1 Hz sine, subject resisting or compliant."""
    IMPEDANCE_GAIT = "impedance_gait"
    """Section 5.2, Fig. 20: impedance control on a normal gait trajectory (2.2 s cycle)."""
    VARIABLE_IMPEDANCE = "variable_impedance"
    """Section 5.2.1, Fig. 21: K1 = 100 in stance, K2 = 25 N m/rad in swing."""
    DESIGN = "design"
    """Sections 2–3: the design calculators of :mod:`kneesea.model.design` (``kneesea design``)."""

    @property
    def uses_torque_loop(self) -> bool:
        """True when the experiment runs through the H∞ torque loop (both loop variants)."""
        return self not in (
            ExperimentId.SPRING_CHARACTERISATION,
            ExperimentId.HINF_SYNTHESIS,
            ExperimentId.DESIGN,
        )


@dataclass(frozen=True)
class Task:
    """One unit of work: an experiment for one spring (or all) and one loop variant (or none).

    Tasks are what ``kneesea reproduce`` distributes over worker processes.
    """

    experiment: ExperimentId
    spring: int | None = None
    variant: LoopVariant | None = None

    @property
    def key(self) -> str:
        """A stable name, e.g. ``torque_bandwidth.spring3.as_built``."""
        parts = [self.experiment.value]
        if self.spring is not None:
            parts.append(f"spring{self.spring}")
        if self.variant is not None:
            parts.append(self.variant.value)
        return ".".join(parts)


@dataclass(frozen=True)
class ResultSpec:
    """One number of the paper, and where it comes from.

    Attributes
    ----------
    id
        Stable identifier, e.g. ``stiffness_bandwidth.spring1.kv60.as_built``.
    quantity
        What it is, in words.
    unit
        Its unit (SI).
    paper
        The paper's value, or ``None`` where the paper shows only a figure.
    source
        Where the paper gives it (table, figure, section).
    task
        The :class:`Task` that computes it.
    paper_note
        Remarks on the paper's value (e.g. a disagreement between text and table).
    parameters
        Experiment parameters that distinguish this number (e.g. ``{"kv": 60.0}``).
    """

    id: str
    quantity: str
    unit: str
    paper: float | None
    source: str
    task: Task
    paper_note: str = ""
    parameters: dict[str, float] = field(default_factory=dict)

    @property
    def experiment(self) -> ExperimentId:
        """The experiment of :attr:`task`."""
        return self.task.experiment

    @property
    def variant(self) -> LoopVariant | None:
        """The loop variant of :attr:`task`."""
        return self.task.variant

    @property
    def base_id(self) -> str:
        """The id without its loop-variant suffix (one row of the report's table)."""
        if self.variant is not None and self.id.endswith("." + self.variant.value):
            return self.id[: -len(self.variant.value) - 1]
        return self.id


# Paper values -------------------------------------------------------------------------------

_TABLE2_EXTENSION = {1: 82.0, 2: 92.0, 3: 103.0}
_TABLE2_COMPRESSION = {1: 85.0, 2: 96.0, 3: 106.0}
_FIG7_STIFFNESS = {1: 84.0, 2: 94.0, 3: 105.0}
_BACKLASH_RAD = 0.0044
_TORQUE_BANDWIDTH_HZ = {1: 6.8, 2: 8.5, 3: 9.6}
_DAMPING_BANDWIDTH_HZ = 3.0
_INTRINSIC_DAMPING = 3.0
_TABLE5_HZ = {
    1: {10.0: 0.6, 30.0: 1.5, 60.0: 3.8},
    2: {10.0: 0.5, 30.0: 1.4, 60.0: 2.9},
    3: {10.0: 0.4, 30.0: 1.3, 60.0: 2.5},
}
_TEXT_SPRING3_HZ = {10.0: 0.4, 30.0: 1.4, 60.0: 2.7}
_GAMMA = 0.137


def _variants(experiment: ExperimentId, spring: int | None) -> Iterator[tuple[Task, str]]:
    for v in LoopVariant:
        yield Task(experiment, spring, v), "." + v.value


_DESIGN_UNITS = (
    ("_nm_per_kg", "N m/kg"),
    ("_w_per_kg", "W/kg"),
    ("_kg_m2", "kg m^2"),
    ("_hz", "Hz"),
    ("_rpm", "rpm"),
    ("_nm", "N m"),
    ("_kg", "kg"),
)


def _design_unit(key: str) -> tuple[str, str]:
    """(quantity in words, unit) of a design-figure key such as ``omega0_hz_by_stiffness.200``."""
    base, _, at = key.partition(".")
    words, unit = base, "-"
    for suffix, u in _DESIGN_UNITS:
        if base.endswith(suffix) or f"{suffix}_" in base:
            words, unit = base.replace(suffix, "", 1), u
            break
    text = words.replace("_", " ")
    return (f"{text} at k_s = {at} N m/rad" if at else text), unit


def _build() -> tuple[ResultSpec, ...]:
    from kneesea.model.design import PAPER_VALUES

    out: list[ResultSpec] = []
    for key, value in PAPER_VALUES.items():
        words, unit = _design_unit(key)
        out.append(
            ResultSpec(
                f"design.{key}",
                words,
                unit,
                value,
                "sections 2–3 (kneesea design)",
                Task(ExperimentId.DESIGN),
            )
        )
    sc = ExperimentId.SPRING_CHARACTERISATION
    for n in SPRINGS:
        t = Task(sc, n)
        out.append(
            ResultSpec(
                f"spring_stiffness.spring{n}.extension",
                f"spring {n} stiffness in extension (regression, δ < 0)",
                "N m/rad",
                _TABLE2_EXTENSION[n],
                "Table 2",
                t,
            )
        )
        out.append(
            ResultSpec(
                f"spring_stiffness.spring{n}.compression",
                f"spring {n} stiffness in compression (regression, δ > 0)",
                "N m/rad",
                _TABLE2_COMPRESSION[n],
                "Table 2",
                t,
            )
        )
        out.append(
            ResultSpec(
                f"spring_stiffness.spring{n}.mean",
                f"spring {n} stiffness, mean of extension and compression",
                "N m/rad",
                _FIG7_STIFFNESS[n],
                "Fig. 7 caption, Table 3",
                t,
            )
        )
        out.append(
            ResultSpec(
                f"backlash.spring{n}.regression",
                f"backlash half-width from the regression lines' zero crossings (spring {n})",
                "rad",
                _BACKLASH_RAD,
                "section 3.1, Fig. 7",
                t,
            )
        )
    out.append(
        ResultSpec(
            "backlash.one_pulse",
            "backlash half-width by the one-pulse initial-positioning procedure",
            "rad",
            _BACKLASH_RAD,
            "section 3.1",
            Task(sc, 3),
            paper_note="The paper's ±0.0044 rad; the procedure measures the full width.",
        )
    )
    for n in SPRINGS:
        out.append(
            ResultSpec(
                f"hinf_gamma.spring{n}",
                f"γ of the mixed-sensitivity H∞ design for spring {n} (Table 4 weights)",
                "-",
                _GAMMA if n == 1 else None,
                "section 4.3, Fig. 13",
                Task(ExperimentId.HINF_SYNTHESIS, n),
                paper_note=(
                    "The paper prints one γ = 0.137, 'for the resulting controller K_1'; "
                    "read here as the design for spring 1."
                    if n == 1
                    else "The paper prints γ only for K_1."
                ),
            )
        )
    for n in SPRINGS:
        for t, sfx in _variants(ExperimentId.TORQUE_BANDWIDTH, n):
            out.append(
                ResultSpec(
                    f"torque_bandwidth.spring{n}{sfx}",
                    f"torque-control bandwidth τ_l/τ_l^d, spring {n}, 5 N m chirp (−3 dB)",
                    "Hz",
                    _TORQUE_BANDWIDTH_HZ[n],
                    "section 4.3.1, Fig. 14",
                    t,
                )
            )
    for n in SPRINGS:
        for t, sfx in _variants(ExperimentId.DAMPING_CONTROL, n):
            for bv in VIRTUAL_DAMPING_NM_S_PER_RAD:
                out.append(
                    ResultSpec(
                        f"damping_bandwidth.spring{n}.bv{bv:g}{sfx}",
                        f"damping-control bandwidth T_b, spring {n}, b_v = {bv:g} N m s/rad",
                        "Hz",
                        _DAMPING_BANDWIDTH_HZ,
                        "section 4.4.1, Fig. 16",
                        t,
                        paper_note="'approximately 3 Hz', for every b_v and spring.",
                        parameters={"bv": bv},
                    )
                )
            out.append(
                ResultSpec(
                    f"intrinsic_damping.spring{n}{sfx}",
                    f"intrinsic damping: low-frequency |T_b| − b_v, spring {n}",
                    "N m s/rad",
                    _INTRINSIC_DAMPING,
                    "section 4.4.1",
                    t,
                )
            )
    for n in SPRINGS:
        for t, sfx in _variants(ExperimentId.STIFFNESS_CONTROL, n):
            for kv in VIRTUAL_STIFFNESS_NM_PER_RAD:
                note = ""
                if n == 3 and _TEXT_SPRING3_HZ[kv] != _TABLE5_HZ[3][kv]:
                    note = (
                        f"Table 5 gives {_TABLE5_HZ[3][kv]:g} Hz, section 4.4.2's text "
                        f"{_TEXT_SPRING3_HZ[kv]:g} Hz; the table is used."
                    )
                out.append(
                    ResultSpec(
                        f"stiffness_bandwidth.spring{n}.kv{kv:g}{sfx}",
                        f"stiffness-control bandwidth T_k, spring {n}, k_v = {kv:g} N m/rad",
                        "Hz",
                        _TABLE5_HZ[n][kv],
                        "Table 5, Fig. 17",
                        t,
                        paper_note=note,
                        parameters={"kv": kv},
                    )
                )
    for t, sfx in _variants(ExperimentId.ZERO_TORQUE_WALKING, 3):
        out.append(
            ResultSpec(
                f"zero_torque_walking.damping{sfx}",
                "slope of interaction torque vs knee velocity, τ_d = 0, 3 s gait cycle",
                "N m s/rad",
                _INTRINSIC_DAMPING,
                "section 5.1, Fig. 18",
                t,
                paper_note=(
                    "Section 5.1 prints no number ('proportional to the joint angular "
                    "velocity ... intrinsic damping'); compared with section 4.4.1's 3 N m s/rad."
                ),
            )
        )
    for t, sfx in _variants(ExperimentId.TORQUE_TRACKING, 3):
        out.append(
            ResultSpec(
                f"torque_tracking.resisting.rms_error{sfx}",
                "rms torque error, 6 N m 0.1 Hz sine, subject resisting",
                "N m",
                0.1,
                "section 5.1, Fig. 19(a)",
                t,
            )
        )
        out.append(
            ResultSpec(
                f"torque_tracking.compliant.rms_error{sfx}",
                "rms torque error, 6 N m 0.1 Hz sine, subject compliant",
                "N m",
                1.06,
                "section 5.1, Fig. 19(b)",
                t,
            )
        )
    for t, sfx in _variants(ExperimentId.IMPEDANCE_GAIT, 3):
        for kv in GAIT_STIFFNESS_NM_PER_RAD:
            out.append(
                ResultSpec(
                    f"impedance_gait.kv{kv:g}.rms_error{sfx}",
                    f"rms knee-angle tracking error, gait trajectory, k_v = {kv:g} N m/rad",
                    "rad",
                    None,
                    "section 5.2, Fig. 20",
                    t,
                    paper_note="Fig. 20 only: 'the higher the stiffness value, the greater "
                    "the accuracy'.",
                    parameters={"kv": kv},
                )
            )
    for t, sfx in _variants(ExperimentId.VARIABLE_IMPEDANCE, 3):
        for case, words in (("free", "no external torque"), ("pushing", "subject pushing")):
            for phase, k in (("stance", 100.0), ("swing", 25.0)):
                out.append(
                    ResultSpec(
                        f"variable_impedance.{case}.{phase}.rms_error{sfx}",
                        f"rms knee-angle error in {phase} (k_v = {k:g} N m/rad), {words}",
                        "rad",
                        None,
                        "section 5.2.1, Fig. 21",
                        t,
                        paper_note=(
                            "Fig. 21 only: without external torque the trajectory is followed "
                            "in both phases; with it, only in the stiff (stance) phase."
                        ),
                        parameters={"kv": k},
                    )
                )
    ids = [r.id for r in out]
    if len(ids) != len(set(ids)):  # pragma: no cover - a programming error
        raise RuntimeError("duplicate result ids in the registry")
    return tuple(out)


RESULTS: tuple[ResultSpec, ...] = _build()
"""Every number of the report, in report order."""

_BY_ID = {r.id: r for r in RESULTS}


def result_spec(result_id: str) -> ResultSpec:
    """The :class:`ResultSpec` of an id.

    Raises
    ------
    KeyError
        Unknown id (the message lists close matches).
    """
    try:
        return _BY_ID[result_id]
    except KeyError:
        import difflib

        close = difflib.get_close_matches(result_id, list(_BY_ID), n=3)
        raise KeyError(f"unknown result id {result_id!r}; close: {close}") from None


def tasks() -> tuple[Task, ...]:
    """Every task, in registry order, each once."""
    seen: dict[Task, None] = {}
    for r in RESULTS:
        seen.setdefault(r.task, None)
    return tuple(seen)


class UnknownPrefixError(InputError):
    """A ``--only`` prefix that no result id starts with."""


def tasks_for_prefixes(prefixes: Sequence[str]) -> tuple[Task, ...]:
    """The tasks that produce a result id starting with one of ``prefixes`` (registry order).

    Raises
    ------
    UnknownPrefixError
        For a prefix no id starts with (naming the ids' first parts).
    """
    for p in prefixes:
        if not any(r.id.startswith(p) for r in RESULTS):
            heads = sorted({r.id.split(".")[0] for r in RESULTS})
            raise UnknownPrefixError(
                "--only", p, "must be the start of a result id: " + ", ".join(heads)
            )
    return tuple(
        t for t in tasks() if any(i.startswith(p) for i in ids_for_task(t) for p in prefixes)
    )


def ids_for_task(task: Task) -> tuple[str, ...]:
    """The result ids a task must produce."""
    return tuple(r.id for r in RESULTS if r.task == task)
