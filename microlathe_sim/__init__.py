"""Simulator of the PZT step-feed micro-lathe of Castillo-Castaneda and Okazaki (2009).

Physics in SI units inside MuJoCo; the servo side (references, commands, reports) in micrometres,
as the paper writes them. Typical use::

    from microlathe_sim import Machine, ServoLoop, RunConfig
    from controllers import OpenLoop

    machine = Machine.load()
    result = ServoLoop(machine, RunConfig(duration_s=1.0)).run({"x": OpenLoop(command=2.0)})
    print(result.axes["x"].true_um[-1])
"""

from microlathe_sim.errors import MicrolatheError, ModelError
from microlathe_sim.machine import AXES, Machine, MachineParams, default_model_path
from microlathe_sim.result import AxisTrace, CycleTrace, RunResult
from microlathe_sim.servo import RunConfig, ServoLoop

__all__ = [
    "AXES",
    "AxisTrace",
    "CycleTrace",
    "Machine",
    "MachineParams",
    "MicrolatheError",
    "ModelError",
    "RunConfig",
    "RunResult",
    "ServoLoop",
    "default_model_path",
]
