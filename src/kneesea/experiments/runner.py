"""Run the paper's experiments: every registry task, in parallel processes, into result records.

:func:`run_task` dispatches one :class:`~kneesea.experiments.registry.Task` to its experiment
function; :func:`run_tasks` runs many, in a process pool when ``workers > 1`` (every argument
and result is picklable: frozen configurations, the torque loops, the simulator's results);
:func:`records_from_outcomes` turns the outcomes into one
:class:`~kneesea.experiments.records.ResultRecord` per registry id.

The torque loops (:class:`~kneesea.experiments.loops.LoopDesign`) are made once, before the
pool starts, by :func:`kneesea.experiments.designs.make_designs`, and passed to the tasks that
need them.
"""

from __future__ import annotations

import concurrent.futures as cf
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import replace

from kneesea.experiments.common import agreement
from kneesea.experiments.config import ExperimentConfig
from kneesea.experiments.loops import LoopDesign
from kneesea.experiments.outcome import TaskOutcome
from kneesea.experiments.records import ResultRecord
from kneesea.experiments.registry import RESULTS, ExperimentId, LoopVariant, Task
from kneesea.identification import EstimateRecord

__all__ = [
    "TASK_COST",
    "records_from_outcomes",
    "run_task",
    "run_tasks",
    "with_supervision",
]

DesignKey = tuple[int, LoopVariant]

TASK_COST: dict[ExperimentId, float] = {
    ExperimentId.SPRING_CHARACTERISATION: 4.0,
    ExperimentId.DAMPING_CONTROL: 3.0,
    ExperimentId.STIFFNESS_CONTROL: 3.0,
    ExperimentId.TORQUE_BANDWIDTH: 1.5,
    ExperimentId.VARIABLE_IMPEDANCE: 1.0,
    ExperimentId.IMPEDANCE_GAIT: 1.0,
    ExperimentId.TORQUE_TRACKING: 1.0,
    ExperimentId.ZERO_TORQUE_WALKING: 0.5,
    ExperimentId.DESIGN: 0.2,
    ExperimentId.HINF_SYNTHESIS: 0.1,
}
"""Relative cost of a task on the runtime engine, to start the long ones first (full
records: the spring characterisation's 200 000 cycles, three 160 s operator records, the chirp's
16 000 cycles and its kernel diagnostics)."""


def run_task(
    task: Task,
    config: ExperimentConfig,
    design: LoopDesign | None = None,
    extra: Mapping[str, object] | None = None,
) -> TaskOutcome:
    """Run one task; ``design`` is the torque loop of its spring and variant, if it needs one.

    ``extra`` carries what a task needs beyond the configuration (the H∞ task's synthesis
    summary, made in the parent process).
    """
    t0 = time.perf_counter()
    e = task.experiment
    if e is ExperimentId.SPRING_CHARACTERISATION:
        from kneesea.experiments.spring_characterisation import run_spring_characterisation

        assert task.spring is not None
        out = run_spring_characterisation(config, task.spring)
    elif e is ExperimentId.DESIGN:
        from kneesea.experiments.design_numbers import run_design_numbers

        out = run_design_numbers(config)
    elif e is ExperimentId.HINF_SYNTHESIS:
        from kneesea.experiments.designs import run_hinf_numbers

        assert task.spring is not None
        out = run_hinf_numbers(config, task.spring, extra or {})
    else:
        if design is None or task.variant is None or task.spring is None:
            raise ValueError(f"task {task.key} needs a torque-loop design")
        if e is ExperimentId.TORQUE_BANDWIDTH:
            from kneesea.experiments.torque_bandwidth import run_torque_bandwidth

            out = run_torque_bandwidth(config, task.spring, task.variant, design)
        elif e is ExperimentId.DAMPING_CONTROL:
            from kneesea.experiments.impedance_control import run_damping_control

            out = run_damping_control(config, task.spring, task.variant, design)
        elif e is ExperimentId.STIFFNESS_CONTROL:
            from kneesea.experiments.impedance_control import run_stiffness_control

            out = run_stiffness_control(config, task.spring, task.variant, design)
        else:
            from kneesea.experiments import walking as w

            fn = {
                ExperimentId.ZERO_TORQUE_WALKING: w.run_zero_torque_walking,
                ExperimentId.TORQUE_TRACKING: w.run_torque_tracking,
                ExperimentId.IMPEDANCE_GAIT: w.run_impedance_gait,
                ExperimentId.VARIABLE_IMPEDANCE: w.run_variable_impedance,
            }[e]
            out = fn(config, task.variant, design)
    return with_supervision(replace(out, elapsed_s=time.perf_counter() - t0))


def with_supervision(out: TaskOutcome) -> TaskOutcome:
    """``out`` with the supervisor's interventions in its runs said in every explanation.

    A run the supervisor stopped, or whose command it limited, is named with when and why in
    each of the task's explanations (the runtime engine; the kernel has no supervisor).
    """
    words = " ".join(
        s for s in (r.supervision.sentence(r.name) for r in out.runs if r.supervision) if s
    )
    if not words:
        return out
    explanations = {k: (out.explanations.get(k, "") + " " + words).strip() for k in out.values}
    return replace(out, explanations=explanations)


def _failed(task: Task, exc: BaseException) -> TaskOutcome:
    from kneesea.experiments.registry import ids_for_task

    msg = f"The experiment failed: {type(exc).__name__}: {exc}"
    ids = ids_for_task(task)
    return TaskOutcome(
        task=task,
        values=dict.fromkeys(ids),
        explanations=dict.fromkeys(ids, msg),
        notes=(f"{task.key}: {msg}",),
    )


def run_tasks(
    tasks: Sequence[Task],
    config: ExperimentConfig,
    designs: Mapping[DesignKey, LoopDesign],
    *,
    workers: int = 1,
    extra: Mapping[str, object] | None = None,
    on_done: Callable[[TaskOutcome], None] | None = None,
) -> list[TaskOutcome]:
    """Run ``tasks`` (longest first), in ``workers`` processes; outcomes in ``tasks`` order.

    No more processes than tasks are started, and a single task runs in this process (each
    worker process costs an interpreter and kneesea's imports, a few CPU-seconds). A task that
    raises gives an outcome whose values are ``None`` with the error as the explanation, so
    one failing experiment does not lose the others.
    """
    workers = min(workers, len(tasks))

    def design_of(t: Task) -> LoopDesign | None:
        if t.spring is None or t.variant is None:
            return None
        return designs.get((t.spring, t.variant))

    order = sorted(range(len(tasks)), key=lambda i: -TASK_COST.get(tasks[i].experiment, 1.0))
    results: dict[int, TaskOutcome] = {}
    if workers <= 1:
        for i in order:
            t = tasks[i]
            try:
                out = run_task(t, config, design_of(t), extra)
            except Exception as exc:  # one experiment's failure is reported, not fatal
                out = _failed(t, exc)
            results[i] = out
            if on_done is not None:
                on_done(out)
    else:
        from kneesea.sim.warm import compile_kernels

        compile_kernels()  # once here: the workers then load the kernels, none compiles them
        with cf.ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {
                pool.submit(run_task, tasks[i], config, design_of(tasks[i]), extra): i
                for i in order
            }
            for fut in cf.as_completed(futures):
                i = futures[fut]
                try:
                    out = fut.result()
                except Exception as exc:
                    out = _failed(tasks[i], exc)
                results[i] = out
                if on_done is not None:
                    on_done(out)
    return [results[i] for i in range(len(tasks))]


def records_from_outcomes(outcomes: Iterable[TaskOutcome]) -> list[ResultRecord]:
    """One record per registry id, in registry order; the paper's notes join the explanation."""
    values: dict[str, float | None] = {}
    explanations: dict[str, str] = {}
    estimates: dict[str, EstimateRecord] = {}
    for o in outcomes:
        values.update(o.values)
        explanations.update({k: v for k, v in o.explanations.items() if v})
        estimates.update(o.estimates)
    records = []
    for spec in RESULTS:
        value = values.get(spec.id)
        text = explanations.get(spec.id, "")
        if not text and spec.id not in values:
            text = "Not run."
        if not text and value is not None:
            text = agreement(value, spec.paper)
        records.append(ResultRecord.from_spec(spec, value, text, estimates.get(spec.id)))
    return records
