"""Servo controllers of the micro-lathe: pure numerical code (numpy and scipy, no MuJoCo, no I/O).

Every controller has ``reset()`` and ``update(reference_um, measured_um) -> command`` and exposes
its discrete transfer function in z^-1 for analysis (``tf()`` returns ``(num, den)``).
"""

from controllers.analysis import ClosedLoop, closed_loop, sampled_plant
from controllers.discrete import DirectForm, discretize
from controllers.openloop import OpenLoop, Playback
from controllers.pi import PI, symmetric_optimum
from controllers.reference_model import (
    ClosedLoopUnstableWarning,
    ReferenceModel,
    desired_response,
    rm_continuous,
)
from controllers.rejection import WithRejection

__all__ = [
    "PI",
    "ClosedLoop",
    "ClosedLoopUnstableWarning",
    "DirectForm",
    "OpenLoop",
    "Playback",
    "ReferenceModel",
    "WithRejection",
    "closed_loop",
    "desired_response",
    "discretize",
    "rm_continuous",
    "sampled_plant",
    "symmetric_optimum",
]
