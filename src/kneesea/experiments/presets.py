"""Named sets of the unpublished parameters: the defaults, and the calibrations on the paper.

``default`` is :class:`~kneesea.experiments.config.ExperimentConfig` as it stands; each
``calibrated-VARIANT`` is the set ``kneesea calibrate --paper --variant VARIANT --out`` wrote,
fitted on the training half of the paper's section-4–5 numbers only
(:mod:`kneesea.experiments.calibration`) and shipped in ``kneesea/experiments/data/`` with the
JSON of that run (its settings and commit). ``kneesea reproduce --preset NAME`` runs with one.

Examples
--------
>>> preset_overrides("default")
{}
>>> preset_overrides("tuned")
Traceback (most recent call last):
...
kneesea.experiments.unpublished.UnpublishedValueError: --preset = 'tuned' is not allowed: must be one of default, calibrated-as-designed, calibrated-as-built
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from kneesea.experiments.registry import LoopVariant
from kneesea.experiments.unpublished import UNPUBLISHED, UnpublishedValueError, overrides_of

__all__ = ["PRESETS", "overrides_file", "preset_file", "preset_name", "preset_overrides"]


def preset_name(variant: LoopVariant) -> str:
    """The name of the calibrated preset of a loop variant (``--preset``).

    >>> preset_name(LoopVariant.AS_BUILT)
    'calibrated-as-built'
    """
    return f"calibrated-{variant.value.replace('_', '-')}"


PRESETS: tuple[str, ...] = ("default", *(preset_name(v) for v in LoopVariant))
"""The names of the presets."""


def preset_file(name: str) -> Path:
    """The shipped TOML of a calibrated preset."""
    variant = name.removeprefix("calibrated-").replace("-", "_")
    return Path(
        str(resources.files("kneesea.experiments").joinpath("data", f"calibrated.{variant}.toml"))
    )


def _leaves(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_leaves(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def preset_overrides(name: str) -> dict[str, Any]:
    """``{dotted path: value}`` of a preset (empty for ``default``).

    Raises
    ------
    UnpublishedValueError
        An unknown name, a calibrated preset not shipped, or a file that sets anything but an
        admissible unpublished parameter.
    """
    if name not in PRESETS:
        raise UnpublishedValueError("--preset", name, f"must be one of {', '.join(PRESETS)}")
    if name == "default":
        return {}
    path = preset_file(name)
    if not path.is_file():
        raise UnpublishedValueError("--preset", name, "is not shipped with this kneesea")
    flat = _leaves(tomllib.loads(path.read_text(encoding="utf-8")))
    by_path = {p.path: p.name for p in UNPUBLISHED}
    unknown = [k for k in flat if k not in by_path]
    if unknown:
        raise UnpublishedValueError(str(path), unknown[0], "is not an unpublished parameter")
    return overrides_of({by_path[k]: v for k, v in flat.items()})


def overrides_file(path: Path) -> dict[str, Any]:
    """The TOML file of overrides ``path`` (what ``kneesea calibrate --out`` writes and
    ``reproduce``/``synth --config`` read) as nested tables.

    Raises
    ------
    InputError
        Unreadable, or not valid TOML (one line naming the file).
    """
    from kneesea.model.files import read_text
    from kneesea.model.validation import InputError

    text = read_text(path, what="TOML file of overrides")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError("", allowed=f"not valid TOML: {exc}", source=str(path)) from None
