"""The control functions compiled (numba), for the engines that run them at speed.

The control code is written once, as plain scalar functions (:func:`~kneesea.control.lti.
step_flat`, :func:`~kneesea.control.torque_estimation.piecewise_linear`,
:func:`~kneesea.control.torque_loop.torque_loop_cycle`). This module registers them with numba
(:func:`numba.extending.register_jitable`), so that compiled code — the simulator kernel
(:mod:`kneesea.sim.kernel`) — can call them, and compiles the torque loop's cycle on its own
for the runtime (:class:`TorqueLoopRunner`): the same function, on the same tables, as
machine code. numba does not contract or reorder floating-point operations without
``fastmath``, so the compiled cycle gives the same numbers as the Python one, bit for bit
(``tests/control/test_compiled.py``).

numba stamps a cached function with its own file only; :func:`depend_on_sources` adds the
files of the functions it compiles in, so that an edit there recompiles it.

Examples
--------
>>> import numpy as np
>>> from kneesea.control.lti import DiscreteStateSpace
>>> from kneesea.control.torque_estimation import LinearSpring
>>> from kneesea.control.torque_loop import TorqueLoop
>>> k = DiscreteStateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[2.0]], 0.005)
>>> spring = LinearSpring(stiffness_nm_per_rad=100.0)
>>> loop = TorqueLoop.from_error_controller(k, spring, 100.0, 800.0)  # K(e) = 2 rad/s per N m
>>> runner = TorqueLoopRunner(loop)
>>> runner.step(3.0, 1.0, 0.0)  # τ_d = 3 N m, θ_m = 1 rad, θ_l = 0: δ = 0.01 rad, τ = 1 N m
(4.0, 4.0, 1.0, 1.0, 0.01)
"""

from __future__ import annotations

import os
import sys
from types import ModuleType
from typing import Any

import numpy as np
from numba import njit
from numba.extending import register_jitable

from kneesea.control.lti import step_flat
from kneesea.control.torque_estimation import piecewise_linear
from kneesea.control.torque_loop import TorqueLoop, TorqueLoopState, torque_loop_cycle

__all__ = ["TorqueLoopRunner", "depend_on_sources", "torque_loop_cycle_compiled"]

register_jitable(piecewise_linear)
register_jitable(step_flat)
register_jitable(torque_loop_cycle)

torque_loop_cycle_compiled = njit(cache=True)(torque_loop_cycle)
""":func:`~kneesea.control.torque_loop.torque_loop_cycle`, compiled (arrays for the tables and
states, as the kernel calls it)."""


def depend_on_sources(dispatcher: Any, *modules: ModuleType) -> None:
    """Make ``dispatcher``'s on-disk cache stale when a module it compiles in changes.

    numba stamps a cached function with its own file only; a function that also compiles
    the functions of other modules (:mod:`kneesea.control`'s, through
    :func:`~numba.extending.register_jitable`) adds their files here (else an edit there would
    run the old machine code).
    """
    cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    if cache_file is None or not hasattr(cache_file, "_source_stamp"):
        return
    stamps = []
    for m in modules:
        st = os.stat(str(m.__file__))
        stamps.append((st.st_mtime, st.st_size))
    cache_file._source_stamp = (cache_file._source_stamp, tuple(stamps))


CONTROL_SOURCES: tuple[ModuleType, ...] = (
    sys.modules[step_flat.__module__],
    sys.modules[piecewise_linear.__module__],
    sys.modules[torque_loop_cycle.__module__],
)
"""The modules whose functions compiled code here calls."""

depend_on_sources(torque_loop_cycle_compiled, *CONTROL_SOURCES)


class TorqueLoopRunner:
    """A :class:`~kneesea.control.torque_loop.TorqueLoop` stepped in place by its compiled
    cycle: the runtime's hot path (no record per cycle, states in two pairs of arrays).

    :meth:`step` returns what :meth:`TorqueLoop.step` computes, as a plain tuple; the state
    lives here (:meth:`reset` sets it, :attr:`state` reads it).

    Parameters
    ----------
    loop
        The torque loop (its :meth:`~TorqueLoop.kernel_tables` are what runs).
    """

    __slots__ = ("_args", "_xc", "_xc_next", "_xf", "_xf_next", "loop")

    def __init__(self, loop: TorqueLoop) -> None:
        self.loop = loop
        t = loop.kernel_tables()
        c, f, e = t.controller, t.torque_filter, t.estimator
        self._args = (
            *c.arrays(),
            *f.arrays(),
            np.array(e.lower, dtype=np.float64),
            np.array(e.slope, dtype=np.float64),
            np.array(e.offset, dtype=np.float64),
            t.gear_ratio,
            t.clamp_rad_s,
        )
        self._xc = np.zeros(c.n_states)
        self._xc_next = np.zeros(c.n_states)
        self._xf = np.zeros(f.n_states)
        self._xf_next = np.zeros(f.n_states)
        self.reset(loop.initial_state())  # compiles (or loads the cache) now, not in a cycle
        self.step(0.0, 0.0, 0.0)
        self.reset(loop.initial_state())

    def reset(self, state: TorqueLoopState) -> None:
        """Continue from ``state``."""
        self._xc[:] = state.controller
        self._xf[:] = state.torque_filter

    @property
    def state(self) -> TorqueLoopState:
        """The current state."""
        return TorqueLoopState(tuple(self._xc.tolist()), tuple(self._xf.tolist()))

    def step(
        self, torque_reference_nm: float, motor_angle_rad: float, output_angle_rad: float
    ) -> tuple[float, float, float, float, float]:
        """One cycle: (command after the clamp (rad/s), before it (rad/s), measured torque
        (N m), filtered torque (N m), deflection δ (rad)), as
        :func:`~kneesea.control.torque_loop.torque_loop_cycle` (the inputs as floats: one
        compiled signature, never a compilation in the loop)."""
        xc, xf, xc_next, xf_next = self._xc, self._xf, self._xc_next, self._xf_next
        out: tuple[float, float, float, float, float] = torque_loop_cycle_compiled(
            *self._args, xc, xf, xc_next, xf_next,
            float(torque_reference_nm), float(motor_angle_rad), float(output_angle_rad),
        )  # fmt: skip
        self._xc, self._xc_next = xc_next, xc
        self._xf, self._xf_next = xf_next, xf
        return out
