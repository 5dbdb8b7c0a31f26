"""kneesea — software of an active knee orthosis driven by a rotary Series Elastic Actuator.

The system is the one of dos Santos, Caurin & Siqueira, "Design and control of an active knee
orthosis driven by a rotary Series Elastic Actuator", Control Engineering Practice 45 (2015).
Layers, top to bottom (``docs/architecture.md``; ``tests/test_layers.py`` enforces them):
:mod:`kneesea.app`, :mod:`kneesea.experiments`, :mod:`kneesea.rig`, :mod:`kneesea.runtime`,
:mod:`kneesea.hardware`, :mod:`kneesea.sim`, :mod:`kneesea.spring`, :mod:`kneesea.synthesis`,
:mod:`kneesea.identification`, :mod:`kneesea.safety`, :mod:`kneesea.control`,
:mod:`kneesea.cluster`, :mod:`kneesea.model`, :mod:`kneesea.hal` and :mod:`kneesea.units`.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("kneesea")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.1.0+src"

__all__ = ["__version__"]
