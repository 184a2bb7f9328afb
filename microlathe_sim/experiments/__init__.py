"""Experiments: what is run on the machine, and the figures of merit of each run.

Holds ``trajectories`` (the paper's four test references), ``closed_loop`` (a trajectory or a
part program with a controller, and the metrics of a run), ``cutting`` (a part program cut with
the cutting process in the loop; its cut plan), ``open_loop`` (the drive's open-loop feed and
hold), ``drive_curve`` (the drive's per-cycle move identified by a
ladder of steady commands, for ``pi_hc`` and ``rm_hc``), ``compare`` (every controller on the
four tests, the periodic ones over many periods), ``reproduce`` (the paper's experiment:
identification, design, the four tests), ``parallel`` (worker processes and a progress
display) and ``names`` (the controller, trajectory and axis names, pure data for the command
line's parser). It may import ``microlathe_sim.settings``, ``servo``, ``machine``,
``machining``, ``nc``, ``errors`` and ``controllers``; never the outputs, the study engine or
the command line.

The names below load on first use (PEP 562), so that ``microlathe_sim.experiments.names`` is
read without MuJoCo and scipy (``microlathe --help`` starts at once).
"""

from microlathe_sim.lazy import lazy_exports

TYPE_CHECKING = False  # (typing.TYPE_CHECKING without importing typing)

_EXPORTS = {
    "CONTROLLERS": "microlathe_sim.experiments.names",
    "Experiment": "microlathe_sim.experiments.closed_loop",
    "make_controller": "microlathe_sim.experiments.closed_loop",
    "metrics": "microlathe_sim.experiments.closed_loop",
    "run_program": "microlathe_sim.experiments.closed_loop",
    "run_trajectory": "microlathe_sim.experiments.closed_loop",
    "TRAJECTORIES": "microlathe_sim.experiments.trajectories",
    "radial_error_um": "microlathe_sim.experiments.trajectories",
}

if TYPE_CHECKING:  # pragma: no cover - for type checkers, readers and the layering test
    from microlathe_sim.experiments.closed_loop import (
        Experiment,
        make_controller,
        metrics,
        run_program,
        run_trajectory,
    )
    from microlathe_sim.experiments.names import CONTROLLERS
    from microlathe_sim.experiments.trajectories import TRAJECTORIES, radial_error_um


__getattr__ = lazy_exports(globals(), _EXPORTS)


__all__ = ["CONTROLLERS", "TRAJECTORIES", "Experiment", "make_controller", "metrics",
           "radial_error_um", "run_program", "run_trajectory"]
