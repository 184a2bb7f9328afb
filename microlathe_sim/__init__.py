"""Simulator of the PZT step-feed micro-lathe of Castillo-Castaneda and Okazaki (2009).

Physics in SI units inside MuJoCo; the servo side (references, commands, reports) in micrometres,
as the paper writes them. Typical use::

    from microlathe_sim import Machine, ServoLoop, RunConfig
    from controllers import OpenLoop

    machine = Machine.load()
    result = ServoLoop(machine, RunConfig(duration_s=1.0)).run({"x": OpenLoop(command=2.0)})
    print(result.axes["x"].true_um[-1])

The package is layered; each layer imports only from the layers below it (see ARCHITECTURE.md):
``errors`` <- ``machine``, ``nc`` <- ``servo``, ``machining`` <- ``settings`` <- ``experiments``
<- ``output`` <- ``study`` <- ``cli``. ``controllers`` (a sibling package) is pure numerics.
"""

from microlathe_sim.errors import MicrolatheError, ModelError
from microlathe_sim.machine import AXES, Machine, MachineParams, default_model_path
from microlathe_sim.servo import AxisTrace, CycleTrace, RunConfig, RunResult, ServoLoop
from microlathe_sim.settings import Settings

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
    "Settings",
    "default_model_path",
]
