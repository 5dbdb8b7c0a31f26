"""Designs shared by the synthesis tests, once per session and spring (each takes 0.02–2 s),
each made when a test first looks it up."""

from collections.abc import Callable, Iterator, Mapping

import pytest

from kneesea.synthesis import ControllerDesign, synthesize, synthesize_sampled, tune_pi

SPRINGS = (1, 2, 3)


class PerSpring(Mapping[int, ControllerDesign]):
    """spring → design for springs 1–3, ``make(spring)`` called on the first lookup of a spring
    (iterating or ``values()`` makes them all): a worker whose tests use spring 1 only does
    not synthesise springs 2 and 3."""

    def __init__(self, make: Callable[[int], ControllerDesign]) -> None:
        self._make = make
        self._made: dict[int, ControllerDesign] = {}

    def __getitem__(self, spring: int) -> ControllerDesign:
        if spring not in SPRINGS:
            raise KeyError(spring)
        if spring not in self._made:
            self._made[spring] = self._make(spring)
        return self._made[spring]

    def __iter__(self) -> Iterator[int]:
        return iter(SPRINGS)

    def __len__(self) -> int:
        return len(SPRINGS)


@pytest.fixture(scope="session")
def paper_designs() -> PerSpring:
    """The paper's H∞ design for springs 1–3 (default reading and inputs)."""
    return PerSpring(synthesize)


@pytest.fixture(scope="session")
def sampled_designs() -> PerSpring:
    """The sampled-safe H∞ design for springs 1–3 at 200 Hz, as designed."""
    return PerSpring(synthesize_sampled)


@pytest.fixture(scope="session")
def pi_designs() -> PerSpring:
    """The PI baseline for springs 1–3 at 200 Hz, as designed."""
    return PerSpring(tune_pi)
