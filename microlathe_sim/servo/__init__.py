"""The servo loop and its result: controllers against the simulated machine, period by period.

Holds ``loop`` (:class:`RunConfig`, :class:`ServoLoop` with ``reset()``/``step()``/``run()``,
the ``Controller`` and ``Process`` protocols, the physics-rate tracer), ``batch``
(:class:`BatchRun`: many loops stepped in lockstep by one ``mujoco.batch.Batch``;
:func:`run_batches`: any loops, one batch per model size),
``result`` (the arrays of a run) and ``spindle`` (the spindle's speed loop). It may import
``microlathe_sim.machine`` and ``errors``, never experiments, outputs or the command line.
"""

from microlathe_sim.servo.batch import BatchRun, batch_key, run_batches
from microlathe_sim.servo.loop import (
    Controller,
    Process,
    Reference,
    RunConfig,
    ServoLoop,
    StribeckFriction,
    collect_results,
    full_stroke_command,
)
from microlathe_sim.servo.result import AxisTrace, CycleTrace, RunResult, dumps, jsonable, strict

__all__ = ["AxisTrace", "BatchRun", "batch_key", "Controller", "CycleTrace", "Process", "Reference",
           "RunConfig", "RunResult", "ServoLoop", "StribeckFriction", "collect_results", "dumps",
           "full_stroke_command", "jsonable", "run_batches", "strict"]
