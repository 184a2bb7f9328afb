"""Experiments: what is run on the machine, and the figures of merit of each run.

Holds ``trajectories`` (the paper's four test references), ``closed_loop`` (a trajectory or a
part program with a controller, and the metrics of a run), ``cutting`` (a part program cut with
the cutting process in the loop), ``reproduce`` (the paper's experiment: identification,
design, the four tests) and ``parallel`` (worker processes and a progress display). It may
import ``microlathe_sim.settings``, ``servo``, ``machine``, ``machining``, ``nc``, ``errors`` and
``controllers``; never the outputs, the study engine or the command line.
"""

from microlathe_sim.experiments.closed_loop import (
    CONTROLLERS,
    Experiment,
    make_controller,
    metrics,
    run_program,
    run_trajectory,
)
from microlathe_sim.experiments.trajectories import TRAJECTORIES, radial_error_um

__all__ = ["CONTROLLERS", "TRAJECTORIES", "Experiment", "make_controller", "metrics",
           "radial_error_um", "run_program", "run_trajectory"]
