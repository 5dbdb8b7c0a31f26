"""Triangular meshes of a validated :class:`~kneesea.spring.outline.Outline` through gmsh.

gmsh keeps global state and is not thread-safe. Every mesh is made inside
:func:`gmsh_session`, which initialises gmsh (without its SIGINT handler, so that it also runs
in a Dask worker thread), serialises use within the process with a lock, and finalises it
afterwards even on error. A Dask sweep therefore runs one design at a time per worker process
(``threads_per_worker=1``).

gmsh's initialisation also resets the process's signal dispositions (SIGPIPE, SIGTERM, SIGHUP,
SIGSEGV, … to their defaults): with SIGPIPE no longer ignored, the next write to a closed pipe
or socket would kill the process instead of raising ``BrokenPipeError``. The session puts every
disposition back as it found it.

The mesh is graded: size ``h`` inside the flexible elements, ``h · corner_refinement`` on the
bends and fillets (where the stress peaks), growing to ``h · coarse_factor`` in the rings.

Examples
--------
>>> from kneesea.spring.outline import Outline
>>> m = mesh_outline(Outline(0.02, 0.01, ()), MeshSettings(size_m=4e-3, coarse_factor=1.0))
>>> m.p.shape[0], m.t.shape[0]
(2, 3)
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import signal
import threading
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kneesea.model import ranges
from kneesea.model.params import si
from kneesea.model.validation import Range, Validated
from kneesea.spring.outline import Arc, Feature, Line, Loop, Outline

__all__ = [
    "MeshSettings",
    "SpringMesh",
    "gmsh_session",
    "mesh_outline",
]

_LOCK = threading.Lock()


_SIGACTION_BYTES = 512
"""Room for the C library's ``struct sigaction`` (152 bytes on Linux x86-64 and arm64)."""
_SIGACTION = getattr(ctypes.CDLL(None, use_errno=True), "sigaction", None)
"""The C library's ``sigaction(2)`` (``None``: not a POSIX C library)."""


def _signal_dispositions() -> dict[int, ctypes.Array[ctypes.c_char]]:
    """Every signal's disposition now, whole, as ``sigaction(2)`` reports it (POSIX only).

    Restored by :func:`_restore_signal_dispositions`, a handler that Python installed (SIGINT's,
    ``kneesea run``'s SIGTERM and SIGHUP) and an ignored signal (SIGPIPE, SIGXFSZ) come back
    exactly, from any thread: ``signal.signal`` could not do this from a Dask worker thread.
    """
    sigaction = _SIGACTION
    if sigaction is None:  # pragma: no cover - not a POSIX C library
        return {}
    kept: dict[int, ctypes.Array[ctypes.c_char]] = {}
    for sig in signal.valid_signals():
        n = int(sig)
        if n in (signal.SIGKILL, signal.SIGSTOP):
            continue
        buf = ctypes.create_string_buffer(_SIGACTION_BYTES)
        if sigaction(n, None, buf) == 0:
            kept[n] = buf
    return kept


def _restore_signal_dispositions(kept: dict[int, ctypes.Array[ctypes.c_char]]) -> None:
    """Put back what :func:`_signal_dispositions` saved."""
    if _SIGACTION is not None:
        for n, buf in kept.items():
            _SIGACTION(n, buf, None)


@contextlib.contextmanager
def gmsh_session() -> Iterator[object]:
    """Initialise gmsh for one job and finalise it afterwards (one job per process at a time);
    the process's signal dispositions are put back right after gmsh's initialisation changed
    them, and again after its finalisation."""
    import gmsh

    with _LOCK:
        kept = _signal_dispositions()
        gmsh.initialize(readConfigFiles=False, interruptible=False)
        _restore_signal_dispositions(kept)
        try:
            gmsh.option.setNumber("General.Terminal", 0)
            gmsh.option.setNumber("General.Verbosity", 0)
            yield gmsh
        finally:
            gmsh.finalize()
            _restore_signal_dispositions(kept)


@dataclass(frozen=True, kw_only=True)
class MeshSettings(Validated):
    """Mesh sizes.

    Attributes
    ----------
    size_m
        Element size h inside the flexible elements (m).
    corner_refinement
        Size on bends and fillets as a fraction of h (-).
    coarse_factor
        Size far from the flexible elements (in the rings) as a multiple of h (-).
    """

    size_m: float = si("element size h in the flexible elements (m)", ranges.MESH_SIZE_M)
    corner_refinement: float = si(
        "size on bends and fillets / h (-)", Range(0.05, 1.0), default=0.5
    )
    coarse_factor: float = si("size in the rings / h (-)", Range(1.0, 50.0), default=6.0)


@dataclass(frozen=True)
class SpringMesh:
    """Nodes ``p`` (2, n) in metres and triangles ``t`` (3, m), counter-clockwise."""

    p: NDArray[np.float64]
    t: NDArray[np.int64]


def _add_loop(
    gmsh: object, loop: Loop, points: dict[tuple[float, float], int]
) -> tuple[int, list[int], list[int]]:
    """Add a loop's segments; returns (curve loop tag, flexure curve tags, corner curve tags)."""
    geo = gmsh.model.geo  # type: ignore[attr-defined]

    def point(p: tuple[float, float]) -> int:
        key = (round(p[0], 12), round(p[1], 12))
        tag = points.get(key)
        if tag is None:
            tag = geo.addPoint(p[0], p[1], 0.0)
            points[key] = tag
        return tag

    curves: list[int] = []
    fine: list[int] = []
    refined: list[int] = []
    segs = loop.segments
    starts = [point(s.start) for s in segs]
    for k, s in enumerate(segs):
        a, b = starts[k], starts[(k + 1) % len(segs)]
        if isinstance(s, Line):
            if a != b:
                curves.append(geo.addLine(a, b))
                fine.append(curves[-1])
            continue
        assert isinstance(s, Arc)
        n = max(1, math.ceil(abs(s.sweep_rad) / (0.75 * math.pi)))
        c = geo.addPoint(s.center[0], s.center[1], 0.0)
        prev = a
        for j in range(1, n + 1):
            nxt = b if j == n else point(s.point_at(s.start_angle_rad + s.sweep_rad * j / n))
            tag = geo.addCircleArc(prev, c, nxt)
            curves.append(tag)
            if s.feature in _REFINED:
                refined.append(tag)
            if s.feature not in _COARSE:
                fine.append(tag)
            prev = nxt
    return geo.addCurveLoop(curves), fine, refined


_REFINED = (
    Feature.BEND_INNER,
    Feature.BEND_OUTER,
    Feature.ROOT_FILLET_HUB,
    Feature.ROOT_FILLET_RING,
)
_COARSE = (Feature.HUB, Feature.RING, Feature.OUTER, Feature.BORE)


def _circle(radius_m: float, feature: Feature) -> Loop:
    return Loop((Arc((0.0, 0.0), radius_m, 0.0, 2.0 * math.pi, feature),))


def mesh_outline(outline: Outline, settings: MeshSettings) -> SpringMesh:
    """Mesh an outline with linear triangles (its checks must have passed)."""
    h = settings.size_m
    with gmsh_session() as gmsh:
        gmsh.model.add("spring")  # type: ignore[attr-defined]
        geo = gmsh.model.geo  # type: ignore[attr-defined]
        points: dict[tuple[float, float], int] = {}
        outer, _, _ = _add_loop(gmsh, _circle(outline.outer_radius_m, Feature.OUTER), points)
        bore, _, _ = _add_loop(gmsh, _circle(outline.inner_radius_m, Feature.BORE), points)
        holes, hole_curves, refined = [], [], []
        for w in outline.holes:
            tag, curves, ref = _add_loop(gmsh, w, points)
            holes.append(tag)
            hole_curves += curves
            refined += ref
        geo.addPlaneSurface([outer, bore, *holes])
        geo.synchronize()
        opt = gmsh.option  # type: ignore[attr-defined]
        coarse = h * settings.coarse_factor
        opt.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        opt.setNumber("Mesh.MeshSizeFromPoints", 0)
        opt.setNumber("Mesh.MeshSizeFromCurvature", 0)
        opt.setNumber("Mesh.Algorithm", 5)  # Delaunay
        opt.setNumber("Mesh.MeshSizeMax", coarse)
        field = gmsh.model.mesh.field  # type: ignore[attr-defined]
        fields = []
        if hole_curves:
            d = field.add("Distance")
            field.setNumbers(d, "CurvesList", hole_curves)
            field.setNumber(d, "Sampling", 200)
            th = field.add("Threshold")
            field.setNumber(th, "InField", d)
            field.setNumber(th, "SizeMin", h)
            field.setNumber(th, "SizeMax", coarse)
            field.setNumber(th, "DistMin", 2.0 * h)
            field.setNumber(th, "DistMax", 2.0 * h + 2.0 * coarse)
            fields.append(th)
        if refined:
            d2 = field.add("Distance")
            field.setNumbers(d2, "CurvesList", refined)
            field.setNumber(d2, "Sampling", 60)
            th2 = field.add("Threshold")
            field.setNumber(th2, "InField", d2)
            field.setNumber(th2, "SizeMin", h * settings.corner_refinement)
            field.setNumber(th2, "SizeMax", coarse)
            field.setNumber(th2, "DistMin", 0.5 * h)
            field.setNumber(th2, "DistMax", 0.5 * h + 2.0 * coarse)
            fields.append(th2)
        if fields:
            mn = field.add("Min")
            field.setNumbers(mn, "FieldsList", fields)
            field.setAsBackgroundMesh(mn)
        else:
            opt.setNumber("Mesh.MeshSizeMax", h)
        gmsh.model.mesh.generate(2)  # type: ignore[attr-defined]
        tags, coords, _ = gmsh.model.mesh.getNodes()  # type: ignore[attr-defined]
        _, elem_nodes = gmsh.model.mesh.getElementsByType(2)  # type: ignore[attr-defined]
    tags = np.asarray(tags, dtype=np.int64)
    xyz = np.asarray(coords).reshape(-1, 3)
    index = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
    index[tags] = np.arange(len(tags))
    tri = index[np.asarray(elem_nodes, dtype=np.int64).reshape(-1, 3)]
    used = np.unique(tri)
    remap = np.full(len(tags), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    tri = remap[tri]
    p = xyz[used, :2]
    # counter-clockwise orientation
    a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    cw = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]) < 0
    tri[cw] = tri[cw][:, [0, 2, 1]]
    return SpringMesh(p=np.ascontiguousarray(p.T), t=np.ascontiguousarray(tri.T))
