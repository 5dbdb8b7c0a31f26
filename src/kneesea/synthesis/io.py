"""Saving and loading designs as JSON, so the runtime and the report use exactly what was designed.

The file holds the controller matrices and sample time, the plant parameters, the synthesis
data (weights and their Table 4 reading, exogenous inputs, integrator shift, the synthesis
plant, γ), the PI gains or the reduction, the loop a design was made for (rate, delay,
filter, drive variant) and the library versions. Floats are written with ``repr`` precision,
so a loaded design is bit-for-bit the saved one.

Examples
--------
>>> import tempfile, pathlib
>>> from kneesea.synthesis.design import synthesize
>>> d = synthesize(spring=2)
>>> path = pathlib.Path(tempfile.mkdtemp()) / "k2.json"
>>> _ = save_design(d, path)
>>> e = load_design(path)
>>> e.name, e.gamma == d.gamma
('paper H-infinity, spring 2', True)
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

import control
from kneesea.model.files import read_text, write_text_atomic
from kneesea.model.params import ControlLoopParams, SEALinearParams
from kneesea.model.validation import NO_VALUE, InputError, ParameterError
from kneesea.synthesis.mixsens import ExogenousInputs
from kneesea.synthesis.results import (
    ControllerDesign,
    DesignKind,
    MixedSensitivityResult,
    PIGains,
    ReductionMethod,
    ReductionReport,
)
from kneesea.synthesis.weights import (
    ControlWeight,
    MixedSensitivityWeights,
    PerformanceWeight,
    Table4Reading,
)

__all__ = [
    "DESIGN_FORMAT",
    "DESIGN_FORMAT_VERSION",
    "DesignFileError",
    "design_from_dict",
    "design_to_dict",
    "load_design",
    "save_design",
]

DESIGN_FORMAT = "kneesea.synthesis.design"
"""Value of the ``format`` key of every design file."""
DESIGN_FORMAT_VERSION = 1
"""Version of the layout below; loading refuses other versions."""


class DesignFileError(InputError):
    """A design file is unreadable, foreign, or inconsistent; the message says where and why.

    Attributes
    ----------
    source
        The file.
    where
        The key path inside it (``controller.a``), or empty for the file itself.
    """

    def __init__(self, source: str, where: str, why: str, value: object = NO_VALUE) -> None:
        super().__init__(where, value, why, source=source)


def _ss_to_dict(sys: control.StateSpace) -> dict[str, Any]:
    return {
        "a": np.asarray(sys.A, dtype=float).tolist(),
        "b": np.asarray(sys.B, dtype=float).tolist(),
        "c": np.asarray(sys.C, dtype=float).tolist(),
        "d": np.asarray(sys.D, dtype=float).tolist(),
        "dt": float(sys.dt) if sys.isdtime(strict=True) else 0.0,
    }


def design_to_dict(design: ControllerDesign) -> dict[str, Any]:
    """The JSON-ready description of ``design``."""
    ms = design.mixed_sensitivity
    ms_d: dict[str, Any] | None = None
    if ms is not None:
        ms_d = {
            "weights": {
                "performance": dataclasses.asdict(ms.weights.performance),
                "control": dataclasses.asdict(ms.weights.control),
                "source": ms.weights.source,
            },
            "reading": None
            if ms.reading is None
            else {"gains": ms.reading.gains.value, "epsilons": ms.reading.epsilons.value},
            "inputs": ms.inputs.value,
            "integrator_shift_rad_s": ms.integrator_shift_rad_s,
            "synthesis_plant": _ss_to_dict(ms.synthesis_plant),
            "gamma": ms.gamma,
            "gamma_optimal": ms.gamma_optimal,
            "closed_loop_norm": ms.closed_loop_norm,
            "bandwidth_scale": ms.bandwidth_scale,
            "w_plane_sample_time_s": ms.w_plane_sample_time_s,
            "bisections": ms.bisections,
        }
    loop_d = None
    if design.loop is not None:
        loop_d = dataclasses.asdict(design.loop)
        loop_d["velocity_unit"] = design.loop.velocity_unit.value
    red = design.reduction
    return {
        "format": DESIGN_FORMAT,
        "version": DESIGN_FORMAT_VERSION,
        "name": design.name,
        "kind": design.kind.value,
        "spring": design.spring,
        "plant_params": dataclasses.asdict(design.plant_params),
        "controller": _ss_to_dict(design.controller),
        "mixed_sensitivity": ms_d,
        "pi": None if design.pi is None else dataclasses.asdict(design.pi),
        "loop": loop_d,
        "reduction": None
        if red is None
        else {
            **dataclasses.asdict(red),
            "method": red.method.value,
            "hankel_singular_values": list(red.hankel_singular_values),
        },
        "library_versions": dict(design.library_versions),
    }


def save_design(design: ControllerDesign, path: str | Path) -> Path:
    """Write ``design`` to ``path`` as JSON; return the path."""
    text = json.dumps(design_to_dict(design), indent=1, allow_nan=False) + "\n"
    return write_text_atomic(path, text, what="design file")


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------


class _Reader:
    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, why: str, value: object = NO_VALUE) -> DesignFileError:
        return DesignFileError(self.source, where, why, value)

    def obj(self, d: Any, key: str, where: str) -> dict[str, Any]:
        v = self.get(d, key, where)
        if not isinstance(v, dict):
            raise self.fail(f"{where}.{key}", "must be an object")
        return v

    def get(self, d: Any, key: str, where: str) -> Any:
        if not isinstance(d, dict) or key not in d:
            raise self.fail(where, f"missing key {key!r}")
        return d[key]

    def num(self, d: Any, key: str, where: str) -> float:
        v = self.get(d, key, where)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.fail(f"{where}.{key}", "must be a finite number", v)
        return float(v)

    def text(self, d: Any, key: str, where: str) -> str:
        v = self.get(d, key, where)
        if not isinstance(v, str):
            raise self.fail(f"{where}.{key}", "must be a string", v)
        return v

    def matrix(self, d: Any, key: str, where: str) -> np.ndarray:
        v = self.get(d, key, where)
        try:
            m = np.asarray(v, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise self.fail(f"{where}.{key}", "must be a matrix of numbers", v) from None
        if m.ndim == 1 and m.size == 0:
            return m.reshape(0, 0)
        if m.ndim != 2 or not np.all(np.isfinite(m)):
            raise self.fail(f"{where}.{key}", "must be a rectangular matrix of finite numbers")
        return m

    def state_space(self, d: Any, where: str) -> control.StateSpace:
        a, b, c, dd = (self.matrix(d, k, where) for k in "abcd")
        dt = self.num(d, "dt", where)
        n = a.shape[0]
        p, m = dd.shape
        if n == 0:
            b, c = b.reshape(0, m), c.reshape(p, 0)
        if a.shape != (n, n) or b.shape != (n, m) or c.shape != (p, n):
            raise self.fail(
                where,
                f"matrices do not conform: A {a.shape}, B {b.shape}, C {c.shape}, D {dd.shape}",
            )
        if dt < 0:
            raise self.fail(f"{where}.dt", "must be >= 0 (0: continuous)", dt)
        return control.ss(a, b, c, dd, dt) if dt > 0 else control.ss(a, b, c, dd)

    def enum(self, enum_type: Any, d: Any, key: str, where: str) -> Any:
        v = self.get(d, key, where)
        try:
            return enum_type(v)
        except ValueError:
            allowed = ", ".join(repr(m.value) for m in enum_type)
            raise self.fail(f"{where}.{key}", f"must be one of {allowed}", v) from None


def design_from_dict(data: Any, source: str = "<design>") -> ControllerDesign:
    """Rebuild a design from :func:`design_to_dict` output.

    Raises
    ------
    DesignFileError
        For anything missing, of the wrong type, inconsistent or of another format.
    """
    r = _Reader(source)
    if not isinstance(data, dict) or data.get("format") != DESIGN_FORMAT:
        raise r.fail("format", f"not a kneesea design file (expected format {DESIGN_FORMAT!r})")
    if data.get("version") != DESIGN_FORMAT_VERSION:
        raise r.fail("version", f"must be {DESIGN_FORMAT_VERSION}", data.get("version"))
    try:
        plant = SEALinearParams(**r.obj(data, "plant_params", "design"))
        ms_d = r.get(data, "mixed_sensitivity", "design")
        ms = None
        if ms_d is not None:
            wd = r.obj(ms_d, "weights", "mixed_sensitivity")
            rd = r.get(ms_d, "reading", "mixed_sensitivity")
            ms = MixedSensitivityResult(
                weights=MixedSensitivityWeights(
                    performance=PerformanceWeight(**r.obj(wd, "performance", "weights")),
                    control=ControlWeight(**r.obj(wd, "control", "weights")),
                    source=r.text(wd, "source", "weights"),
                ),
                reading=None if rd is None else Table4Reading(**rd),
                inputs=r.enum(ExogenousInputs, ms_d, "inputs", "mixed_sensitivity"),
                integrator_shift_rad_s=r.num(ms_d, "integrator_shift_rad_s", "mixed_sensitivity"),
                synthesis_plant=r.state_space(
                    r.obj(ms_d, "synthesis_plant", "mixed_sensitivity"), "synthesis_plant"
                ),
                gamma=r.num(ms_d, "gamma", "mixed_sensitivity"),
                gamma_optimal=r.num(ms_d, "gamma_optimal", "mixed_sensitivity"),
                closed_loop_norm=r.num(ms_d, "closed_loop_norm", "mixed_sensitivity"),
                bandwidth_scale=r.num(ms_d, "bandwidth_scale", "mixed_sensitivity"),
                w_plane_sample_time_s=None
                if ms_d.get("w_plane_sample_time_s") is None
                else r.num(ms_d, "w_plane_sample_time_s", "mixed_sensitivity"),
                bisections=int(r.num(ms_d, "bisections", "mixed_sensitivity")),
            )
        pi_d = r.get(data, "pi", "design")
        pi = None
        if pi_d is not None:
            pi = PIGains(
                proportional_rad_s_per_nm=r.num(pi_d, "proportional_rad_s_per_nm", "pi"),
                integral_rad_s2_per_nm=r.num(pi_d, "integral_rad_s2_per_nm", "pi"),
                rule=r.text(pi_d, "rule", "pi"),
            )
        loop_d = r.get(data, "loop", "design")
        loop = None if loop_d is None else ControlLoopParams(**loop_d)
        red_d = r.get(data, "reduction", "design")
        red = None
        if red_d is not None:
            red = ReductionReport(
                method=r.enum(ReductionMethod, red_d, "method", "reduction"),
                original_order=int(r.num(red_d, "original_order", "reduction")),
                order=int(r.num(red_d, "order", "reduction")),
                hankel_singular_values=tuple(
                    float(x) for x in r.get(red_d, "hankel_singular_values", "reduction")
                ),
                error_bound=r.num(red_d, "error_bound", "reduction"),
                measured_error=r.num(red_d, "measured_error", "reduction"),
                full_order_gamma=None
                if red_d.get("full_order_gamma") is None
                else r.num(red_d, "full_order_gamma", "reduction"),
            )
        spring = r.get(data, "spring", "design")
        if spring is not None and (isinstance(spring, bool) or spring not in (1, 2, 3)):
            raise r.fail("design.spring", "must be 1, 2, 3 or null", spring)
        versions = r.obj(data, "library_versions", "design")
        return ControllerDesign(
            name=r.text(data, "name", "design"),
            kind=r.enum(DesignKind, data, "kind", "design"),
            spring=spring,
            plant_params=plant,
            controller=r.state_space(r.obj(data, "controller", "design"), "controller"),
            mixed_sensitivity=ms,
            pi=pi,
            loop=loop,
            reduction=red,
            library_versions={str(k): str(v) for k, v in versions.items()},
        )
    except DesignFileError:
        raise
    except ParameterError as exc:
        raise r.fail(exc.where, exc.allowed, exc.value) from exc
    except (TypeError, ValueError, AttributeError, KeyError, OverflowError) as exc:
        raise r.fail("design", f"inconsistent content ({exc})") from exc


def load_design(path: str | Path) -> ControllerDesign:
    """Read a design written by :func:`save_design`.

    Raises
    ------
    DesignFileError
        If the file cannot be read, is not JSON, or is not a valid kneesea design.
    """
    p = Path(path)
    try:
        text = read_text(p, what="kneesea design file (JSON)")
    except InputError as exc:
        raise DesignFileError(str(p), "", exc.allowed) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DesignFileError(
            str(p), "", f"not valid JSON ({exc.msg} at line {exc.lineno})"
        ) from None
    except RecursionError:
        raise DesignFileError(str(p), "", "not valid JSON (nested too deeply)") from None
    return design_from_dict(data, str(p))
