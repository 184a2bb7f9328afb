"""Servo controllers of the micro-lathe: pure numerical code (numpy and scipy, no MuJoCo, no I/O).

Every controller has ``reset()`` and ``update(reference_um, measured_um) -> command`` and exposes
its discrete transfer function in z^-1 for analysis (``tf()`` returns ``(num, den)``).

Holds ``pi`` (PI with dead zone, eq. 1, and its symmetric-optimum design), ``reference_model``
(RM, eqs. 5-12, in every discretisation), ``rejection`` (the perturbation-rejection path R1 of
eq. 4), ``openloop`` (a fixed command, or a played-back one), ``identification`` (least squares
of eq. 10), ``analysis`` (closed-loop poles and margins against the sampled eq. 10),
``discrete`` (transfer functions in z^-1, discretisation, the direct-form filter),
``lti`` (the zero-order hold, state space and lsim of scipy.signal in numpy alone, which
spares every controller scipy.signal's import),
``learning`` (iterative learning around any controller), ``adaptive`` (eq. 10 identified
online by RLS; the adaptive RM and PI), ``observer`` (a disturbance observer) and
``hysteresis`` (Prandtl-Ishlinskii models, their inverse, the step-feed drive's per-cycle
model and its compensation), ``feedforward`` (velocity and acceleration feedforward with
preview of the reference, through eq. 10's inverse and the drive's curve) and ``contouring``
(cross-coupled contour control of two axes). A controller that has ``set_reference_ahead``
or ``observe_axes`` is handed the reference ahead or every axis's reading by the servo loop.
It imports numpy (and scipy where a fit needs it) only, never the simulator
(``microlathe_sim``), MuJoCo or rerun: any layer of the simulator may import it.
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
