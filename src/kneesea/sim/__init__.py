"""Fast nonlinear simulator of the orthosis: SEA, EPOS velocity loop, leg and human.

* :mod:`kneesea.sim.plant` — :class:`OrthosisPlant`, a steppable plant for co-simulation;
* :mod:`kneesea.sim.plant_drive` — :class:`PlantDrive`, a :class:`kneesea.hal.Drive` over that
  plant on the injected clock (no CAN), what ``kneesea reproduce`` runs the runtime on;
* :mod:`kneesea.sim.scenario` — :class:`Scenario` → :func:`simulate` → :class:`SimulationResult`;
* :mod:`kneesea.sim.loads`, :mod:`kneesea.sim.programs`, :mod:`kneesea.sim.signals`,
  :mod:`kneesea.sim.options` — what a scenario is made of;
* :mod:`kneesea.sim.kernel` and :mod:`kneesea.sim.physics` — the compiled model;
* :mod:`kneesea.sim.baseline`, :mod:`kneesea.sim.frf`, :mod:`kneesea.sim.ablation` —
  a PI torque controller, a simple FRF estimator and the nonlinearity ablation.

See ``docs/simulator.md`` for the physics and the numerical method.
"""

from kneesea.sim.errors import SimulationDivergedError
from kneesea.sim.loads import FixedOutput, FreeLeg, HumanLeg, HumanParams, OperatorDriven
from kneesea.sim.options import CurrentLimitModel, DampingModel, SimOptions, VelocityLoopModel
from kneesea.sim.plant import OrthosisPlant, PlantReadout
from kneesea.sim.plant_drive import PlantDrive

__all__ = [
    "CurrentLimitModel",
    "DampingModel",
    "FixedOutput",
    "FreeLeg",
    "HumanLeg",
    "HumanParams",
    "OperatorDriven",
    "OrthosisPlant",
    "PlantDrive",
    "PlantReadout",
    "SimOptions",
    "SimulationDivergedError",
    "VelocityLoopModel",
]
