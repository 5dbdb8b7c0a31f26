"""H∞ torque-controller synthesis, baselines, discretisation and sampled-loop analysis.

The entry points other layers use:

>>> from kneesea.synthesis import synthesize, synthesize_sampled, tune_pi
>>> from kneesea.synthesis import analyse_sampled, require_stable_sampled, UnstableDesignError
>>> from kneesea.synthesis import build_torque_loop, controller_state_space
>>> from kneesea.synthesis import save_design, load_design

Modules (see ``docs/synthesis.md``): :mod:`~kneesea.synthesis.weights` (eqs. 15–16, Table 4
readings), :mod:`~kneesea.synthesis.hinf` (γ-bisection H∞ solver),
:mod:`~kneesea.synthesis.mixsens` (Fig. 11–12 generalised plant),
:mod:`~kneesea.synthesis.design` (the "paper" and "sampled" procedures),
:mod:`~kneesea.synthesis.baselines` (PI), :mod:`~kneesea.synthesis.discretise`,
:mod:`~kneesea.synthesis.loop` (sampled-loop blocks), :mod:`~kneesea.synthesis.analysis`,
:mod:`~kneesea.synthesis.reduction`, :mod:`~kneesea.synthesis.io`,
:mod:`~kneesea.synthesis.export`, :mod:`~kneesea.synthesis.plots` (imports matplotlib) and
:mod:`~kneesea.synthesis.norms`.
"""

from kneesea.synthesis.analysis import (
    LoopAnalysis,
    MarginTargets,
    UnstableDesignError,
    analyse_continuous,
    analyse_sampled,
    require_stable_sampled,
)
from kneesea.synthesis.baselines import tune_pi
from kneesea.synthesis.design import synthesize, synthesize_sampled, variant_design
from kneesea.synthesis.discretise import DiscretisationMethod, discretise
from kneesea.synthesis.export import (
    build_torque_loop,
    controller_state_space,
    paper_torque_estimator,
)
from kneesea.synthesis.hinf import (
    IllPosedProblemError,
    InfeasibleProblemError,
    NumericalSynthesisError,
    SynthesisError,
)
from kneesea.synthesis.io import DesignFileError, load_design, read_design_file, save_design
from kneesea.synthesis.mixsens import ExogenousInputs
from kneesea.synthesis.results import ControllerDesign, DesignKind, MixedSensitivityResult
from kneesea.synthesis.weights import (
    PAPER_READING,
    ControlWeight,
    EpsilonAssignment,
    GainReading,
    MixedSensitivityWeights,
    PerformanceWeight,
    Table4,
    Table4Reading,
)

__all__ = [
    "PAPER_READING",
    "ControlWeight",
    "ControllerDesign",
    "DesignFileError",
    "DesignKind",
    "DiscretisationMethod",
    "EpsilonAssignment",
    "ExogenousInputs",
    "GainReading",
    "IllPosedProblemError",
    "InfeasibleProblemError",
    "LoopAnalysis",
    "MarginTargets",
    "MixedSensitivityResult",
    "MixedSensitivityWeights",
    "NumericalSynthesisError",
    "PerformanceWeight",
    "SynthesisError",
    "Table4",
    "Table4Reading",
    "UnstableDesignError",
    "analyse_continuous",
    "analyse_sampled",
    "build_torque_loop",
    "controller_state_space",
    "discretise",
    "load_design",
    "paper_torque_estimator",
    "read_design_file",
    "require_stable_sampled",
    "save_design",
    "synthesize",
    "synthesize_sampled",
    "tune_pi",
    "variant_design",
]
