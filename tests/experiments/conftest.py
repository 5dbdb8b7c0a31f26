"""Fixtures of the experiment tests."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping
from typing import Any

import pytest

from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.designs import make_design
from kneesea.experiments.loops import LoopDesign
from kneesea.experiments.registry import SPRINGS, LoopVariant

DESIGN_KEYS = tuple(itertools.product(SPRINGS, LoopVariant))
"""The keys of :func:`~kneesea.experiments.designs.make_designs`' mapping: (spring, variant)."""


@pytest.fixture(scope="session")
def designs_on_demand(
    on_demand: Any,
) -> Callable[[ExperimentConfig], Mapping[tuple[int, LoopVariant], LoopDesign]]:
    """``designs_on_demand(config)``: make_designs' mapping (spring, variant) → loop, each loop
    made by :func:`~kneesea.experiments.designs.make_design` when first looked up (a module
    that uses two of the six loops does not synthesise the other four; the sampled H∞ designs
    cost about a second each)."""

    def designs(config: ExperimentConfig) -> Mapping[tuple[int, LoopVariant], LoopDesign]:
        return on_demand(DESIGN_KEYS, lambda key: make_design(config, *key))

    return designs
