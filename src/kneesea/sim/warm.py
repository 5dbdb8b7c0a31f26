"""Compile every numba kernel of the simulator now, or load it from numba's on-disk cache.

numba compiles a function on its first call and caches the machine code beside the source
(``__pycache__``). With a cold cache (a fresh clone, an edited kernel) every process that
simulates compiles the same kernels at the same time: two test workers and the Dask workers
they start, each for about 20 s of CPU on a quiet core. :func:`compile_kernels`, run once
before those processes start, compiles them in one process; the others then load the cache in
well under a second. With a warm cache it costs that load only.

Examples
--------
>>> compile_kernels().kernels
('run_closed_loop', 'plant_advance', 'torque_loop_cycle')
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["CompiledKernels", "compile_kernels"]


@dataclass(frozen=True)
class CompiledKernels:
    """What :func:`compile_kernels` made ready.

    Attributes
    ----------
    kernels
        The entry points compiled or loaded (their callees with them).
    """

    kernels: tuple[str, ...]


def compile_kernels() -> CompiledKernels:
    """Compile (or load) the closed-loop kernel, the plant stepper and the torque loop's cycle.

    One 50 ms torque-control scenario on the kernel (``run_closed_loop`` with ``plant_step``,
    ``expm_small``, …), a zero-step run of an :class:`~kneesea.sim.plant.OrthosisPlant`
    (``plant_advance``: the simulated EPOS node's plant) and a
    :class:`~kneesea.control.compiled.TorqueLoopRunner` (the runtime's torque loop). Their
    numba signatures do not depend on the parameters, so these calls compile what every other
    use runs.

    Returns
    -------
    CompiledKernels
        The names of the entry points now ready.
    """
    from kneesea.control.compiled import TorqueLoopRunner
    from kneesea.model.params import paper_control_loop, paper_sea
    from kneesea.sim.baseline import pi_torque_loop
    from kneesea.sim.loads import FixedOutput
    from kneesea.sim.plant import OrthosisPlant
    from kneesea.sim.programs import TorqueControl
    from kneesea.sim.scenario import Scenario, simulate
    from kneesea.sim.signals import Sine

    sea, loop = paper_sea(3), paper_control_loop()
    torque_loop = pi_torque_loop(sea, loop)
    program = TorqueControl(
        torque_loop=torque_loop, torque_reference=Sine(amplitude=1.0, frequency_hz=2.0)
    )
    simulate(Scenario(sea=sea, loop=loop, load=FixedOutput(), program=program, duration_s=0.05))
    OrthosisPlant(sea, FixedOutput(), period_s=1.0 / loop.rate_hz).warm_up()
    TorqueLoopRunner(torque_loop)
    return CompiledKernels(("run_closed_loop", "plant_advance", "torque_loop_cycle"))
