"""Prandtl-Ishlinskii hysteresis and its exact inverse, for feedforward compensation.

A PI model is a weighted sum of play operators of its input,

    y = w_0 v + sum_i w_i F_{r_i}[v],     F_r: z <- max(v - r, min(v + r, z)),  0 < r_1 < ...

and, with w_0 > 0 and w_i >= 0, its inverse is again a PI model (Kuhnen, "Modeling,
identification and compensation of complex hysteretic nonlinearities", Eur. J. Control 9,
2003; Rakotondrabe, ACC 2012, used it to cut a piezo's hysteresis from 23 % to under 2.5 %):

    r'_i = sum_{j <= i} w_j (r_i - r_j),    w'_0 = 1 / w_0,
    w'_i = -w_i / ((sum_{j <= i} w_j) (sum_{j < i} w_j)).

:class:`HysteresisCompensation` wraps any controller: its command, read as the extension wanted
from the PZT, is passed through the inverse model, so that the hysteretic PZT makes what the
controller asked. Pure numerics (numpy).
"""

from __future__ import annotations

import numpy as np


class PlayModel:
    """``y = w @ F_r[v]`` with play operators of radii ``r`` (``r[0] = 0`` is the linear
    term). Rate-independent: exact at the end points of monotone moves of the input."""

    def __init__(self, thresholds, weights) -> None:
        self.r = np.asarray(thresholds, dtype=float)
        self.w = np.asarray(weights, dtype=float)
        if self.r.shape != self.w.shape or self.r.ndim != 1 or self.r.size == 0:
            raise ValueError("thresholds and weights must be 1-D arrays of one shape")
        if np.any(np.diff(self.r) <= 0) or self.r[0] != 0.0:
            raise ValueError("thresholds must start at 0 and increase")
        self.reset()

    def reset(self, v: float = 0.0) -> None:
        self.z = np.full_like(self.r, float(v))

    def update(self, v: float) -> float:
        self.z = np.maximum(v - self.r, np.minimum(v + self.r, self.z))
        return float(self.w @ self.z)

    def inverse(self) -> PlayModel:
        """The inverse PI model; it exists when the loading curve rises everywhere: every
        partial sum w_0 + ... + w_i positive (true for w_0 > 0, w_i >= 0, and for an inverse)."""
        r, w = self.r, self.w
        cum = np.cumsum(w)
        if np.any(cum <= 0):
            raise ValueError("the inverse needs every partial sum of the weights positive "
                             "(a rising loading curve)")
        r_inv = np.array([np.sum(w[: i + 1] * (r[i] - r[: i + 1])) for i in range(r.size)])
        w_inv = np.empty_like(w)
        w_inv[0] = 1.0 / w[0]
        w_inv[1:] = -w[1:] / (cum[1:] * cum[:-1])
        return PlayModel(r_inv, w_inv)


class HysteresisCompensation:
    """``controller``'s command through the inverse of a PI hysteresis model.

    Args:
        controller: the feedback controller.
        model: the PZT's hysteresis as a :class:`PlayModel` from the command to what the
            PZT makes, both in command units (identified on the machine, or given).
    """

    def __init__(self, controller, model: PlayModel) -> None:
        self.base = controller
        self.model = model
        self.inverse = model.inverse()
        self.period_s = getattr(controller, "period_s", 0.005)
        self.output_limit = getattr(controller, "output_limit", None)
        self.reset()

    def reset(self) -> None:
        self.base.reset()
        self.inverse.reset()

    def update(self, reference_um: float, measured_um: float) -> float:
        return self.inverse.update(self.base.update(reference_um, measured_um))

    def tf(self):
        return self.base.tf()

    def __repr__(self) -> str:
        return f"HysteresisCompensation({self.base!r}, {self.model.r.size} play operators)"
