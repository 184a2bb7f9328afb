"""Perturbation rejection: the R1 path of eq. 4 (Fig. 5).

Eq. 3: Y = G1 P1 + G [R (M Yd - Y) - R1 P1], so Y/P1 = (G1 - G R1)/(1 + G R) (eq. 4), which
vanishes for R1 = G1 / G: the disturbance P1, known (measured or predicted by a model), is fed
through R1 and subtracted from the command. G = 1/(alpha1 s^2 + alpha2 s) (eq. 10).
"""

from __future__ import annotations

import numpy as np

from controllers.discrete import DirectForm


class WithRejection:
    """A controller plus the R1 feedforward of a known disturbance.

    ``update(reference_um, measured_um)`` returns ``base.update(...) - R1 * p(k)``, with p(k)
    the disturbance of the current sample, taken from the schedule given at construction
    (one value per servo sample).

    Args:
        base: the feedback controller (PI or RM).
        r1: R1 as a discrete (num, den) in z^-1, or a constant gain.
        schedule: disturbance per sample (e.g. the predicted cutting force [N]), or None.
    """

    def __init__(self, base, r1, *, schedule=None) -> None:
        self.base = base
        if np.isscalar(r1):
            r1 = (np.array([float(r1)]), np.array([1.0]))
        self.r1 = DirectForm(*r1)
        self.schedule = None if schedule is None else np.asarray(schedule, dtype=float)
        self.period_s = getattr(base, "period_s", 0.005)
        self.reset()

    def reset(self) -> None:
        self.base.reset()
        self.r1.reset()
        self.k = 0
        self.p = 0.0

    def update(self, reference_um: float, measured_um: float) -> float:
        if self.schedule is not None:
            self.p = float(self.schedule[min(self.k, self.schedule.size - 1)])
        self.k += 1
        return self.base.update(reference_um, measured_um) - self.r1.step(self.p)

    def tf(self):
        return self.base.tf()

    def __repr__(self) -> str:
        return (f"WithRejection({self.base!r}, R1 num={self.r1.b.tolist()}, "
                f"den={self.r1.a.tolist()})")
