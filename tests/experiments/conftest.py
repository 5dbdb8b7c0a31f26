"""Fixtures of the experiment tests."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.designs import make_design
from kneesea.experiments.loops import LoopDesign
from kneesea.experiments.registry import LoopVariant


class DesignsOnDemand(dict[tuple[int, LoopVariant], LoopDesign]):
    """:func:`~kneesea.experiments.designs.make_designs`' mapping (spring, variant) → loop, each
    loop made by :func:`~kneesea.experiments.designs.make_design` when first looked up: a test
    module that uses two of the six loops does not synthesise the other four (the sampled
    H∞ designs cost about a second each)."""

    def __init__(self, config: ExperimentConfig) -> None:
        super().__init__()
        self.config = config

    def __missing__(self, key: tuple[int, LoopVariant]) -> LoopDesign:
        spring, variant = key
        self[key] = design = make_design(self.config, spring, variant)
        return design


@pytest.fixture(scope="session")
def designs_on_demand() -> Callable[[ExperimentConfig], DesignsOnDemand]:
    """``designs_on_demand(config)``: a :class:`DesignsOnDemand` of ``config``."""
    return DesignsOnDemand
