"""The paper's design sweep (section 3.1, Fig. 5), run in parallel through Dask, resumable.

The sweep varies the corner radius R4 from 2.5 to 3.5 mm in 0.05 mm steps and the thickness E
from 5 to 8 mm in 0.5 mm steps: 21 × 7 = 147 designs (:func:`paper_sweep_plan`). Each design
is analysed in a Dask task; gmsh holds process-global state, so a local cluster runs one
task at a time per worker *process* (``threads_per_worker=1``).

Results are appended to ``results.jsonl`` in the output directory as they arrive, one JSON
line per design, flushed and synced; ``plan.json`` records what the sweep computes. Running
the same plan again on the same directory computes only the designs that are missing, so an
interrupted sweep resumes where it stopped. A plan that differs from the recorded one (other
material, mesh or topology) is refused rather than mixed.

The Dask client is injected (:func:`run_sweep` takes one); :func:`kneesea.cluster.dask_client`
(re-exported here) makes a local cluster or connects to a scheduler address.

Examples
--------
>>> plan = paper_sweep_plan()
>>> len(plan.designs()), plan.designs()[0].key
(147, 'E=5.00mm_R4=2.50mm')
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kneesea.cluster import SCHEDULER_TIMEOUT_S, dask_client
from kneesea.model.files import read_text, write_text_atomic
from kneesea.model.validation import NO_VALUE, InputError
from kneesea.spring.analysis import CONVERGED_MESH, DESIGN_TORQUE_NM, analyse
from kneesea.spring.geometry import DimensionScaling, SpringGeometry, table1_geometry
from kneesea.spring.material import Material, aisi_6150
from kneesea.spring.mesh import MeshSettings
from kneesea.spring.outline import Feature

__all__ = [
    "SCHEDULER_TIMEOUT_S",
    "DesignPoint",
    "DesignResult",
    "PlanMismatchError",
    "SweepOutcome",
    "SweepPlan",
    "SweepStore",
    "analyse_point",
    "dask_client",
    "paper_sweep_plan",
    "run_sweep",
]

RESULTS_FILE = "results.jsonl"
PLAN_FILE = "plan.json"


class PlanMismatchError(InputError):
    """The output directory holds results of a different plan."""


@dataclass(frozen=True)
class DesignPoint:
    """One design of the sweep: thickness E and corner radius R4 (m)."""

    thickness_m: float
    corner_radius_m: float

    @property
    def key(self) -> str:
        """Stable identifier, e.g. ``E=8.00mm_R4=2.80mm``."""
        return f"E={self.thickness_m * 1e3:.2f}mm_R4={self.corner_radius_m * 1e3:.2f}mm"


@dataclass(frozen=True)
class SweepPlan:
    """What a sweep computes.

    Attributes
    ----------
    base
        Geometry whose thickness and corner radius are varied (Table 1 by default).
    thicknesses_m, corner_radii_m
        The grid (m).
    scaling
        How D1–D3 follow R4.
    material, mesh, torque_nm
        Analysis settings.
    """

    base: SpringGeometry
    thicknesses_m: tuple[float, ...]
    corner_radii_m: tuple[float, ...]
    scaling: DimensionScaling = DimensionScaling.STRAIGHT_LENGTH
    material: Material = dataclasses.field(default_factory=aisi_6150)
    mesh: MeshSettings = CONVERGED_MESH
    torque_nm: float = DESIGN_TORQUE_NM

    def designs(self) -> list[DesignPoint]:
        """All designs, thickness-major."""
        return [DesignPoint(e, r) for e in self.thicknesses_m for r in self.corner_radii_m]

    def geometry(self, point: DesignPoint) -> SpringGeometry:
        """The validated geometry of one design."""
        g = self.base.with_corner_radius(point.corner_radius_m, self.scaling)
        return dataclasses.replace(g, thickness_m=point.thickness_m)

    def fingerprint(self) -> dict[str, Any]:
        """Everything that determines a design's result except E and R4 (JSON-ready)."""
        b = self.base
        return {
            "base": {
                f.name: (getattr(b, f.name).value if f.name == "shape" else getattr(b, f.name))
                for f in dataclasses.fields(b)
                if f.name not in ("thickness_m",)
            },
            "scaling": self.scaling.value,
            "material": dataclasses.asdict(self.material),
            "mesh": dataclasses.asdict(self.mesh),
            "torque_nm": self.torque_nm,
        }

    def digest(self) -> str:
        """Short hash of :meth:`fingerprint`."""
        text = json.dumps(self.fingerprint(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _grid(start: float, stop: float, step: float) -> tuple[float, ...]:
    n = round((stop - start) / step)
    return tuple(round(start + i * step, 12) for i in range(n + 1))


def paper_sweep_plan(
    base: SpringGeometry | None = None,
    *,
    scaling: DimensionScaling = DimensionScaling.STRAIGHT_LENGTH,
    mesh: MeshSettings = CONVERGED_MESH,
) -> SweepPlan:
    """R4 = 2.5 … 3.5 mm (0.05 mm) × E = 5 … 8 mm (0.5 mm): 147 designs (section 3.1)."""
    return SweepPlan(
        base=base if base is not None else table1_geometry(),
        thicknesses_m=_grid(5e-3, 8e-3, 0.5e-3),
        corner_radii_m=_grid(2.5e-3, 3.5e-3, 0.05e-3),
        scaling=scaling,
        mesh=mesh,
    )


@dataclass(frozen=True)
class DesignResult:
    """The numbers of one analysed design (SI units)."""

    key: str
    thickness_m: float
    corner_radius_m: float
    stiffness_nm_per_rad: float
    peak_von_mises_pa: float
    safety_factor: float
    peak_x_m: float
    peak_y_m: float
    peak_feature: str
    mass_kg: float
    dofs: int
    elapsed_s: float

    @property
    def peak_von_mises_mpa(self) -> float:
        """Peak von Mises stress (MPa)."""
        return self.peak_von_mises_pa / 1e6

    @property
    def feature(self) -> Feature:
        """The boundary feature at the peak (stored by name)."""
        return Feature[self.peak_feature]

    def to_json(self) -> str:
        """One JSON line."""
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, line: str) -> DesignResult:
        """Parse a line written by :meth:`to_json`."""
        data = json.loads(line)
        if not isinstance(data, dict):
            raise TypeError("a result line must be a JSON object")
        r = cls(**{f.name: data[f.name] for f in dataclasses.fields(cls)})
        numbers = [
            getattr(r, f.name) for f in dataclasses.fields(cls) if f.type in ("float", float)
        ]
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in numbers):
            raise ValueError("a result holds a value that is not a finite number")
        return r


def analyse_point(plan: SweepPlan, point: DesignPoint) -> DesignResult:
    """Analyse one design of ``plan`` (the Dask task)."""
    a = analyse(plan.geometry(point), plan.material, torque_nm=plan.torque_nm, mesh=plan.mesh)
    return DesignResult(
        key=point.key,
        thickness_m=point.thickness_m,
        corner_radius_m=point.corner_radius_m,
        stiffness_nm_per_rad=a.stiffness_nm_per_rad,
        peak_von_mises_pa=a.peak_von_mises_pa,
        safety_factor=a.safety_factor,
        peak_x_m=a.peak.x_m,
        peak_y_m=a.peak.y_m,
        peak_feature=a.peak.feature.name,
        mass_kg=a.mass_kg,
        dofs=a.dofs,
        elapsed_s=a.elapsed_s,
    )


class SweepStore:
    """The results of a sweep in a directory: ``plan.json`` and ``results.jsonl``."""

    def __init__(self, directory: Path | str) -> None:
        self.directory = Path(directory)
        self.invalid_lines = 0
        """Lines of the results file that the last :meth:`load` left out."""

    @property
    def results_path(self) -> Path:
        """The JSON-lines file of results."""
        return self.directory / RESULTS_FILE

    @property
    def plan_path(self) -> Path:
        """The recorded plan."""
        return self.directory / PLAN_FILE

    def open_for(self, plan: SweepPlan) -> None:
        """Create the directory for ``plan``, or check that it already belongs to it."""
        self.directory.mkdir(parents=True, exist_ok=True)
        record = {"digest": plan.digest(), "plan": plan.fingerprint()}
        if self.plan_path.exists():
            old = self._read_json(self.plan_path)
            if not isinstance(old, dict) or old.get("digest") != record["digest"]:
                theirs = old.get("digest") if isinstance(old, dict) else None
                raise PlanMismatchError(
                    str(self.directory),
                    NO_VALUE,
                    f"holds results of another sweep plan (digest {theirs}, this one "
                    f"{record['digest']}); use another --out directory or delete it",
                )
            return
        write_text_atomic(self.plan_path, json.dumps(record, indent=2, sort_keys=True) + "\n")

    @staticmethod
    def _read_json(path: Path) -> Any:
        try:
            return json.loads(read_text(path, what="sweep plan, JSON"))
        except json.JSONDecodeError as exc:
            raise InputError(
                str(path),
                NO_VALUE,
                f"is not valid JSON ({exc.msg}); delete it or choose another --out",
            ) from None

    def load(self) -> dict[str, DesignResult]:
        """Results recorded so far, by key.

        A line that is not a valid result (a torn last line, a number that is not finite) is
        left out, so that its design is computed again; :attr:`invalid_lines` counts them.
        A results file that is not UTF-8 text, or a directory, is refused
        (:class:`~kneesea.model.validation.InputError`).
        """
        out: dict[str, DesignResult] = {}
        self.invalid_lines = 0
        if not self.results_path.exists():
            return out
        for line in read_text(self.results_path, what="sweep results, JSON lines").splitlines():
            line = line.strip()
            if not line:
                continue
            try:
                r = DesignResult.from_json(line)
            except (json.JSONDecodeError, KeyError, TypeError, ValueError, RecursionError):
                self.invalid_lines += 1
                continue
            out[r.key] = r
        return out

    def append(self, result: DesignResult) -> None:
        """Write one result durably (flush and fsync)."""
        self.directory.mkdir(parents=True, exist_ok=True)
        with self.results_path.open("a") as fh:
            fh.write(result.to_json() + "\n")
            fh.flush()
            os.fsync(fh.fileno())

    def _repair_tail(self) -> None:
        """End a torn last line so that the next append starts on a new line."""
        p = self.results_path
        if p.exists() and p.stat().st_size > 0:
            with p.open("rb") as fh:
                fh.seek(-1, os.SEEK_END)
                last = fh.read(1)
            if last != b"\n":
                with p.open("a") as fh:
                    fh.write("\n")


@dataclass(frozen=True)
class SweepOutcome:
    """All results of a plan (in plan order) and how many were computed in this run."""

    results: tuple[DesignResult, ...]
    computed: tuple[str, ...]
    reused: int

    def by_thickness(self) -> dict[float, list[DesignResult]]:
        """Results grouped by thickness, each sorted by R4."""
        groups: dict[float, list[DesignResult]] = {}
        for r in self.results:
            groups.setdefault(r.thickness_m, []).append(r)
        return {e: sorted(v, key=lambda r: r.corner_radius_m) for e, v in sorted(groups.items())}


ProgressCallback = Callable[[DesignResult, int, int], None]


def run_sweep(
    plan: SweepPlan,
    store: SweepStore,
    client: Any,
    *,
    on_result: ProgressCallback | None = None,
    limit: int | None = None,
) -> SweepOutcome:
    """Analyse every design of ``plan`` not yet in ``store`` on the Dask ``client``.

    Parameters
    ----------
    plan
        The designs and analysis settings.
    store
        Where results are read from and appended to as they arrive.
    client
        A ``distributed.Client`` (local cluster or remote scheduler).
    on_result
        Called as ``on_result(result, done, total)`` after each result is stored.
    limit
        Compute at most this many missing designs (to split a sweep, or in tests).
    """
    from distributed import as_completed

    store.open_for(plan)
    store._repair_tail()
    done = store.load()
    wanted = plan.designs()
    missing = [p for p in wanted if p.key not in done]
    if limit is not None:
        missing = missing[: max(0, limit)]
    total = len(wanted)
    count = sum(1 for p in wanted if p.key in done)
    computed: list[str] = []
    if missing:
        futures = [client.submit(analyse_point, plan, p, pure=False) for p in missing]
        for fut in as_completed(futures):
            result: DesignResult = fut.result()
            store.append(result)
            done[result.key] = result
            computed.append(result.key)
            count += 1
            if on_result is not None:
                on_result(result, count, total)
    results = tuple(done[p.key] for p in wanted if p.key in done)
    return SweepOutcome(
        results=results, computed=tuple(computed), reused=len(results) - len(computed)
    )
