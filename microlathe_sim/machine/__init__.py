"""The machine: the compiled MuJoCo model and everything that belongs to the hardware.

Holds ``model`` (the MJCF loaded with :class:`MachineParams`, the design values, the named
elements of each axis), ``drive`` (the step-feed drive: from a command to the PZTs' phase
plan), ``friction`` (the guide contacts' friction: rigid rows or Maxwell-slip elements, the
per-step Stribeck mode), ``hysteresis`` (the feed PZT's Prandtl-Ishlinskii operator) and
``encoder`` (62.5 nm quantisation and noise). It may import only ``microlathe_sim.errors``,
``microlathe_sim.parameters`` (the settings' ranges it validates with), mujoco and numpy.
"""

from microlathe_sim.machine.drive import (
    FINE,
    IDLE,
    IDLE_PLAN,
    PHASES,
    STEP,
    PhasePlan,
    StepFeedDrive,
)
from microlathe_sim.machine.encoder import Encoder
from microlathe_sim.machine.hysteresis import NoHysteresis, PrandtlIshlinskii
from microlathe_sim.machine.model import (
    AXES,
    AxisIds,
    Design,
    Machine,
    MachineParams,
    default_model_path,
)

__all__ = ["AXES", "FINE", "IDLE", "IDLE_PLAN", "PHASES", "STEP", "AxisIds", "Design", "Encoder",
           "Machine", "MachineParams", "NoHysteresis", "PhasePlan", "PrandtlIshlinskii",
           "StepFeedDrive", "default_model_path"]
