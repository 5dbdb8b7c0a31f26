"""Designs shared by the synthesis tests, once per session and spring (each takes 0.02–2 s),
each made when a test first looks it up (``on_demand``, tests/conftest.py)."""

from collections.abc import Mapping
from typing import Any

import pytest

from kneesea.synthesis import ControllerDesign, synthesize, synthesize_sampled, tune_pi

SPRINGS = (1, 2, 3)


@pytest.fixture(scope="session")
def paper_designs(on_demand: Any) -> Mapping[int, ControllerDesign]:
    """The paper's H∞ design for springs 1–3 (default reading and inputs)."""
    return on_demand(SPRINGS, synthesize)


@pytest.fixture(scope="session")
def sampled_designs(on_demand: Any) -> Mapping[int, ControllerDesign]:
    """The sampled-safe H∞ design for springs 1–3 at 200 Hz, as designed."""
    return on_demand(SPRINGS, synthesize_sampled)


@pytest.fixture(scope="session")
def pi_designs(on_demand: Any) -> Mapping[int, ControllerDesign]:
    """The PI baseline for springs 1–3 at 200 Hz, as designed."""
    return on_demand(SPRINGS, tune_pi)
