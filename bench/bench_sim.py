"""Benchmark of the simulator: the paper's 80 s chirp experiment (section 4.3.1).

Records (``make bench`` → ``bench/results.json``):

* ``sim.chirp80s_device`` — median wall time of :func:`kneesea.sim.simulate` for the 80 s,
  5 N m chirp (spring 3, 200 Hz PI torque loop with the Fig. 7d estimator, one sample of delay,
  50 Hz filter, every nonlinearity on, plant at its 0.5 ms fine step). Anchor: the simplified
  closed loop of :mod:`kneesea.sim.reference_io` through ``control.input_output_response``,
  timed on the first ``ANCHOR_S`` seconds of the same chirp *in this run* and scaled to 80 s.
* ``sim.chirp80s_simplified`` — the kernel on the anchor's own simplifications (only current
  clamp, backlash, asymmetric spring; datasheet damping), same anchor.
* ``sim.realtime_factor`` — 80 s / median of the device run (× real time; no anchor).
* ``sim.first_call`` — the first call in this process (loading numba's on-disk cache).
* ``sim.compile`` — the first call in a fresh process with an empty numba cache directory:
  the kernels' compile time (excluded from the medians).
* ``sim.plant_advance_1ms`` — one ``OrthosisPlant.advance(0.001)`` (co-simulation cost).
"""

from __future__ import annotations

import dataclasses
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from run import record

import control
from kneesea.control.torque_estimation import BacklashCompensatedSpring
from kneesea.model.params import paper_control_loop, paper_sea
from kneesea.model.signals import ChirpSpec
from kneesea.sim.baseline import pi_torque_loop
from kneesea.sim.loads import FixedOutput
from kneesea.sim.options import CurrentLimitModel, DampingModel, SimOptions
from kneesea.sim.plant import OrthosisPlant
from kneesea.sim.programs import TorqueControl
from kneesea.sim.reference_io import closed_loop_io_system
from kneesea.sim.scenario import Scenario, simulate

__all__ = ["run"]

ANCHOR_S = 1.0
REPEAT = 21


def _scenario(options: SimOptions) -> Scenario:
    sea, loop = paper_sea(3), paper_control_loop()
    est = BacklashCompensatedSpring.from_stiffness(
        sea.spring.stiffness_extension_nm_per_rad,
        sea.spring.stiffness_compression_nm_per_rad,
        backlash_rad=sea.gear.backlash_rad,
    )
    return Scenario(
        sea=sea,
        loop=loop,
        load=FixedOutput(),
        program=TorqueControl(
            torque_loop=pi_torque_loop(sea, loop, estimator=est),
            torque_reference=ChirpSpec.paper(5.0),
        ),
        duration_s=80.0,
        options=options,
    )


def _median(fn, repeat: int = REPEAT) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


_COMPILE_SNIPPET = """
import time
t0 = time.perf_counter()
import bench_sim
bench_sim.simulate(bench_sim._scenario(bench_sim.SimOptions()))
print(time.perf_counter() - t0)
"""


def _compile_time() -> float:
    """First call in a fresh interpreter whose numba cache directory is empty (s)."""
    here = Path(__file__).resolve().parent
    src = here.parent / "src"
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        env["PYTHONPATH"] = os.pathsep.join([str(src), str(here), env.get("PYTHONPATH", "")])
        out = subprocess.run(
            [sys.executable, "-c", _COMPILE_SNIPPET],
            env=env,
            cwd=here,
            capture_output=True,
            text=True,
            check=True,
            timeout=600,
        )
    return float(out.stdout.strip().splitlines()[-1])


def run() -> list[dict]:
    """Time the kernel and the python-control anchor in the same run."""
    device = _scenario(SimOptions())
    t0 = time.perf_counter()
    simulate(device)
    first = time.perf_counter() - t0
    t_device = _median(lambda: simulate(device))
    simplified = _scenario(
        dataclasses.replace(
            SimOptions().with_only("current_limit", "backlash", "asymmetric_spring"),
            damping=DampingModel.MOTOR_DATASHEET,
            current_limit_model=CurrentLimitModel.PEAK,
        )
    )
    t_simpl = _median(lambda: simulate(simplified))

    sea, loop = device.sea, device.loop
    io = closed_loop_io_system(sea, loop)
    t = np.arange(0.0, ANCHOR_S, 1.0 / loop.rate_hz)
    u = ChirpSpec.paper(5.0)(t)
    t0 = time.perf_counter()
    control.input_output_response(io, t, u)
    anchor = (time.perf_counter() - t0) * (80.0 / ANCHOR_S)

    plant = OrthosisPlant(sea, FixedOutput())
    plant.set_power_enabled(True)
    plant.set_velocity_setpoint(50.0)
    plant.advance(0.001)
    t_adv = _median(lambda: plant.advance(0.001), repeat=501)
    return [
        record("sim.chirp80s_device", t_device, "s", anchor_value=anchor),
        record("sim.chirp80s_simplified", t_simpl, "s", anchor_value=anchor),
        record("sim.realtime_factor", 80.0 / t_device, "x"),
        record("sim.first_call", first, "s"),
        record("sim.compile", _compile_time(), "s"),
        record("sim.plant_advance_1ms", t_adv, "s"),
    ]
