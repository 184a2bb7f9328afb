"""The names the command line offers before anything heavy is imported (no heavy imports).

``microlathe --help`` and an argument error build the whole parser: its choices come from here,
so that neither MuJoCo nor scipy nor matplotlib is loaded to print them. The controllers' names
come from their registry (:mod:`microlathe_sim.controller_spec`), the trajectories' are checked
against ``trajectories.TRAJECTORIES`` by ``tests/test_cli.py``.
"""

from microlathe_sim.controller_spec import cutting_names, trajectory_names

CONTROLLERS = trajectory_names()
"""Built-in controllers of a trajectory or program run; ``module:Name`` (an importable class) is
a user's own (add ``+ilc``, ``module:Name+ilc``, to learn around it on a periodic reference)."""

CUTTING_CONTROLLERS = cutting_names()
"""The controllers of a cut (``microlathe machine``): no learning, and ``rm_r1`` (eq. 4)."""

TRAJECTORY_NAMES = ("linear", "sine", "sine_pp", "step", "circle")
"""The paper's four test trajectories (and the sine with its amplitude read as peak to peak),
the keys of ``trajectories.TRAJECTORIES``."""

AXES = ("x", "z")
"""The machine's two slides, as ``microlathe_sim.machine.AXES`` (the model's) names them."""

__all__ = ["AXES", "CONTROLLERS", "CUTTING_CONTROLLERS", "TRAJECTORY_NAMES"]
