"""Saving and loading designs as JSON, so the runtime and the report use exactly what was designed.

Two layouts share the ``format`` key, told apart by ``version``:

* **version 1 — an error-form design** (:class:`ControllerDesign`: H∞, sampled H∞, PI). The file holds the controller matrices and sample time, the plant parameters, the synthesis
data (weights and their Table 4 reading, exogenous inputs, integrator shift, the synthesis
plant, γ), the PI gains or the reduction, the loop a design was made for (rate, delay,
filter, drive variant) and the library versions. Floats are written with ``repr`` precision,
so a loaded design is bit-for-bit the saved one.
* **version 2 — a four-input controller** (:class:`~kneesea.synthesis.controllers.TorqueController`
  of contract 1: DOB, cascade), ``"form": "four-input"``. The file holds its ``kind``, the
  tuning ``rule`` and its ``gains`` (names with units), the plant and the loop it was tuned for
  (rate, delay, filter, drive reading), the matrices with inputs [τ_d, τ_f, θ_l, θ_ww] and
  sample time, and ``sampled_check``: the sampled-loop analysis it passed (stable, largest
  closed-loop |z|, margins, bandwidth). Loading recomputes that analysis from the matrices and
  refuses the file if its loop is not stable or does not match the record.

:func:`save_design` writes either; :func:`load_design` reads version 1 only (callers that need
a :class:`ControllerDesign`), :func:`read_design_file` either.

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
from kneesea.model.validation import NO_VALUE, InputError, ParameterError, one_line
from kneesea.synthesis.analysis import LoopAnalysis
from kneesea.synthesis.controllers import ControllerKind, TorqueController
from kneesea.synthesis.mixsens import ExogenousInputs
from kneesea.synthesis.results import (
    ControllerDesign,
    DesignKind,
    MixedSensitivityResult,
    PIGains,
    ReductionMethod,
    ReductionReport,
    library_versions,
)
from kneesea.synthesis.weights import (
    ControlWeight,
    MixedSensitivityWeights,
    PerformanceWeight,
    Table4Reading,
)

__all__ = [
    "CONTROLLER_FORMAT_VERSION",
    "DESIGN_FORMAT",
    "DESIGN_FORMAT_VERSION",
    "FOUR_INPUT_KINDS",
    "MAX_CONTROLLER_STATES",
    "DesignFileError",
    "controller_from_dict",
    "controller_to_dict",
    "design_file_from_dict",
    "design_from_dict",
    "design_to_dict",
    "load_design",
    "loop_to_dict",
    "read_design_file",
    "save_design",
]

DESIGN_FORMAT = "kneesea.synthesis.design"
"""Value of the ``format`` key of every design file."""
DESIGN_FORMAT_VERSION = 1
"""Version of the error-form layout (:class:`ControllerDesign`)."""
CONTROLLER_FORMAT_VERSION = 2
"""Version of the four-input layout (:class:`TorqueController`); loading refuses others."""
FOUR_INPUT_KINDS: tuple[ControllerKind, ...] = (ControllerKind.DOB, ControllerKind.CASCADE)
"""Controller kinds a version-2 file may hold (the others are error-form designs, version 1)."""
MAX_CONTROLLER_STATES = 64
"""Largest controller order a file may hold (the rules make ≤ 4; bounds the load's analysis)."""
CONTROLLER_INPUT_NAMES: tuple[str, ...] = ("tau_d_nm", "tau_f_nm", "theta_l_rad", "theta_ww_rad")
"""The ``controller.inputs`` record of a version-2 file (contract 1's order)."""
_CHECK_RTOL = 1e-6
"""Relative agreement of the recomputed sampled-loop analysis with the file's record."""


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
    loop_d = None if design.loop is None else loop_to_dict(design.loop)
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


def loop_to_dict(loop: ControlLoopParams) -> dict[str, Any]:
    """The JSON-ready loop of a design file (``ControlLoopParams(**d)`` reads it back)."""
    d = dataclasses.asdict(loop)
    d["velocity_unit"] = loop.velocity_unit.value
    return d


def _check_to_dict(a: LoopAnalysis) -> dict[str, Any]:
    def fin(x: float | None) -> float | None:
        return None if x is None or not math.isfinite(x) else float(x)

    return {
        "stable": bool(a.stable),
        "variant": a.variant.value,
        "rate_hz": a.rate_hz,
        "max_pole_magnitude": fin(a.max_pole_magnitude),
        "gain_margin_db": fin(a.gain_margin_db),
        "phase_margin_deg": fin(a.phase_margin_deg),
        "bandwidth_hz": fin(a.bandwidth_hz),
        "peak_sensitivity_db": fin(a.peak_sensitivity_db),
    }


def controller_to_dict(tc: TorqueController) -> dict[str, Any]:
    """The JSON-ready description (version 2) of a four-input controller.

    Raises
    ------
    ValueError
        If ``tc`` is an error-form design (save its :class:`ControllerDesign`, version 1) or
        its sampled loop is not stable (a file records only a check that passed).
    """
    if tc.kind not in FOUR_INPUT_KINDS or tc.design is not None:
        raise ValueError(f"{tc.name}: an error-form design; save its ControllerDesign instead")
    if not tc.analysis.stable:
        raise ValueError(f"{tc.name}: its sampled loop is unstable; not saved")
    k = tc.controller
    return {
        "format": DESIGN_FORMAT,
        "version": CONTROLLER_FORMAT_VERSION,
        "form": "four-input",
        "name": tc.name,
        "kind": tc.kind.value,
        "spring": tc.spring,
        "rule": tc.rule,
        "gains": {str(n): float(v) for n, v in tc.gains.items()},
        "plant_params": dataclasses.asdict(tc.plant_params),
        "loop": loop_to_dict(tc.loop),
        "controller": {
            "inputs": list(CONTROLLER_INPUT_NAMES),
            "a": k.a.tolist(),
            "b": k.b.tolist(),
            "c": k.c.tolist(),
            "d": k.d.tolist(),
            "dt": float(k.dt),
        },
        "sampled_check": _check_to_dict(tc.analysis),
        "library_versions": library_versions(),
    }


def save_design(design: ControllerDesign | TorqueController, path: str | Path) -> Path:
    """Write ``design`` to ``path`` as JSON (version 1 or, four-input, version 2); the path."""
    doc = (
        controller_to_dict(design)
        if isinstance(design, TorqueController)
        else design_to_dict(design)
    )
    text = json.dumps(doc, indent=1, allow_nan=False) + "\n"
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
    if data.get("version") == CONTROLLER_FORMAT_VERSION:
        raise r.fail(
            "version",
            "a four-input controller file (version 2); read it with read_design_file",
            data.get("version"),
        )
    if data.get("version") != DESIGN_FORMAT_VERSION:
        allowed = (
            f"{DESIGN_FORMAT_VERSION} (error form) or {CONTROLLER_FORMAT_VERSION} (four-input)"
        )
        raise r.fail("version", f"must be {allowed}", data.get("version"))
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
        spring = _spring(r, data)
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


def _spring(r: _Reader, data: dict[str, Any]) -> int | None:
    spring = r.get(data, "spring", "design")
    if spring is not None and (isinstance(spring, bool) or spring not in (1, 2, 3)):
        raise r.fail("design.spring", "must be 1, 2, 3 or null", spring)
    return None if spring is None else int(spring)


def _agrees(recorded: float | None, computed: float | None) -> bool:
    if recorded is None or computed is None or not math.isfinite(computed):
        return recorded is None and (computed is None or not math.isfinite(computed))
    return math.isclose(recorded, computed, rel_tol=_CHECK_RTOL, abs_tol=1e-9)


def controller_from_dict(data: Any, source: str = "<design>") -> TorqueController:
    """Rebuild a four-input controller from :func:`controller_to_dict` output (version 2).

    The sampled-loop analysis is recomputed from the matrices, the plant and the loop; the
    file is refused unless that loop is stable and agrees with ``sampled_check``.

    Raises
    ------
    DesignFileError
        For anything missing, of the wrong type, inconsistent, unstable or of another format.
    """
    from kneesea.control.lti import DiscreteStateSpace
    from kneesea.synthesis.general_loop import analyse_general

    r = _Reader(source)
    if not isinstance(data, dict) or data.get("format") != DESIGN_FORMAT:
        raise r.fail("format", f"not a kneesea design file (expected format {DESIGN_FORMAT!r})")
    if data.get("version") != CONTROLLER_FORMAT_VERSION:
        raise r.fail("version", f"must be {CONTROLLER_FORMAT_VERSION}", data.get("version"))
    try:
        if r.get(data, "form", "design") != "four-input":
            raise r.fail("design.form", "must be 'four-input'", data.get("form"))
        kind = r.enum(ControllerKind, data, "kind", "design")
        if kind not in FOUR_INPUT_KINDS:
            allowed = ", ".join(repr(k.value) for k in FOUR_INPUT_KINDS)
            raise r.fail(
                "design.kind",
                f"must be one of {allowed} (error-form designs are version 1)",
                kind.value,
            )
        name = r.text(data, "name", "design")
        spring = _spring(r, data)
        rule = r.text(data, "rule", "design")
        gains_d = r.obj(data, "gains", "design")
        gains = {str(k): r.num(gains_d, k, "gains") for k in gains_d}
        plant = SEALinearParams(**r.obj(data, "plant_params", "design"))
        loop = ControlLoopParams(**r.obj(data, "loop", "design"))
        kd = r.obj(data, "controller", "design")
        if r.get(kd, "inputs", "controller") != list(CONTROLLER_INPUT_NAMES):
            raise r.fail("controller.inputs", f"must be {list(CONTROLLER_INPUT_NAMES)}")
        sys = r.state_space(kd, "controller")
        n_states = int(sys.nstates)
        if sys.ninputs != 4 or sys.noutputs != 1:
            raise r.fail(
                "controller",
                f"must have 4 inputs and 1 output, has {sys.ninputs} and {sys.noutputs}",
            )
        if n_states > MAX_CONTROLLER_STATES:
            raise r.fail("controller.a", f"at most {MAX_CONTROLLER_STATES} states", n_states)
        dt = r.num(kd, "dt", "controller")
        if not math.isclose(dt, loop.sample_time_s, rel_tol=1e-12):
            raise r.fail("controller.dt", f"must be the loop's {loop.sample_time_s!r} s", dt)
        k = DiscreteStateSpace(
            np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C), np.asarray(sys.D), dt
        )
        check = r.obj(data, "sampled_check", "design")
        if r.get(check, "stable", "sampled_check") is not True:
            raise r.fail("sampled_check.stable", "must be true (a file holds a passed check)")
        variant = r.get(check, "variant", "sampled_check")
        if variant != loop.velocity_unit.value:
            raise r.fail("sampled_check.variant", "must be the loop's velocity_unit", variant)
        analysis = analyse_general(k, plant, loop, name=name)
        if not analysis.stable:
            raise r.fail(
                "controller",
                "its sampled loop is unstable (largest closed-loop |z| = "
                f"{float(analysis.max_pole_magnitude or math.inf):.4f}); refused",
            )
        recomputed = _check_to_dict(analysis)
        for key in ("max_pole_magnitude", "phase_margin_deg", "bandwidth_hz"):
            got = r.get(check, key, "sampled_check")
            rec = None if got is None else r.num(check, key, "sampled_check")
            if not _agrees(rec, recomputed[key]):
                raise r.fail(
                    f"sampled_check.{key}",
                    f"does not match the matrices (recomputed {recomputed[key]!r})",
                    got,
                )
        versions = r.obj(data, "library_versions", "design")
        del versions  # recorded for the reader; the loaded controller does not depend on them
        return TorqueController(
            name=name,
            kind=kind,
            controller=k,
            plant_params=plant,
            loop=loop,
            rule=rule,
            gains=gains,
            analysis=analysis,
            spring=spring,
        )
    except DesignFileError:
        raise
    except ParameterError as exc:
        raise r.fail(exc.where, exc.allowed, exc.value) from exc
    except (TypeError, ValueError, AttributeError, KeyError, OverflowError) as exc:
        raise r.fail("design", f"inconsistent content ({one_line(str(exc))})") from exc


def design_file_from_dict(
    data: Any, source: str = "<design>"
) -> ControllerDesign | TorqueController:
    """Either layout, by its ``version`` (:func:`design_from_dict`, :func:`controller_from_dict`)."""
    if isinstance(data, dict) and data.get("version") == CONTROLLER_FORMAT_VERSION:
        return controller_from_dict(data, source)
    return design_from_dict(data, source)


def _read_json(path: str | Path) -> tuple[Any, str]:
    p = Path(path)
    try:
        text = read_text(p, what="kneesea design file (JSON)")
    except InputError as exc:
        raise DesignFileError(str(p), "", exc.allowed) from None
    try:
        return json.loads(text), str(p)
    except json.JSONDecodeError as exc:
        raise DesignFileError(
            str(p), "", f"not valid JSON ({exc.msg} at line {exc.lineno})"
        ) from None
    except RecursionError:
        raise DesignFileError(str(p), "", "not valid JSON (nested too deeply)") from None


def load_design(path: str | Path) -> ControllerDesign:
    """Read an error-form design (version 1) written by :func:`save_design`.

    Raises
    ------
    DesignFileError
        If the file cannot be read, is not JSON, or is not a valid kneesea error-form design
        (a four-input controller file is read by :func:`read_design_file`).
    """
    return design_from_dict(*_read_json(path))


def read_design_file(path: str | Path) -> ControllerDesign | TorqueController:
    """Read a design file of either layout: a :class:`ControllerDesign` or a
    :class:`~kneesea.synthesis.controllers.TorqueController`.

    Raises
    ------
    DesignFileError
        If the file cannot be read, is not JSON, or is not a valid kneesea design.
    """
    return design_file_from_dict(*_read_json(path))
