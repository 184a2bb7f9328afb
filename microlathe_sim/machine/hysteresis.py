"""Rate-independent hysteresis of the feed PZT: a Prandtl-Ishlinskii (PI) model.

The PI model writes the extension as a weighted sum of play (backlash) operators of the drive
voltage, expressed here in nominal metres of extension (``v``)::

    y(t) = sum_i w_i * F_{r_i}[v](t),   F_r: z <- max(v - r, min(v + r, z))

(Kuhnen and Janocha; Ang, Khosla and Riviere, IEEE/ASME Trans. Mechatronics 8 (2003) 194). The
model is rate-independent, so evaluating it at the end points of monotone ramps is exact at
those points: the drive ramps between successive end points, which is all it needs.

Calibration: thresholds evenly spaced over [0, A) with A the half swing of a full step; a linear
operator (r = 0) plus equal weights on the others, chosen so that the full-step loop has a width
at mid-swing of ``ratio`` times its excursion, and an excursion equal to the full swing.
Open-loop hysteresis of PZT stacks is 10-15 % (Physik Instrumente, PICMA datasheets).
"""

from __future__ import annotations

import numpy as np


class PrandtlIshlinskii:
    """Play-operator hysteresis ``y = sum w_i F_{r_i}[v]``; ``v`` and ``y`` in metres.

    Args:
        thresholds_m: play radii r_i >= 0, shape (n,).
        weights: w_i >= 0, shape (n,).
    """

    def __init__(self, thresholds_m: np.ndarray, weights: np.ndarray) -> None:
        self.r = np.asarray(thresholds_m, dtype=float)
        self.w = np.asarray(weights, dtype=float)
        if self.r.shape != self.w.shape or self.r.ndim != 1:
            raise ValueError("thresholds and weights must be 1-D arrays of one shape")
        if np.any(self.r < 0) or np.any(self.w < 0):
            raise ValueError("thresholds and weights must be non-negative")
        self.z = np.zeros_like(self.r)
        self.v = 0.0

    @classmethod
    def for_loop(cls, half_swing_m: float, ratio: float, n: int = 8) -> PrandtlIshlinskii:
        """PI model whose loop between -A and +A (A = ``half_swing_m``) has unit gain end to end
        and width at v = 0 equal to ``ratio`` times the excursion 2A."""
        if not 0 <= ratio < 0.5:
            raise ValueError("hysteresis ratio must be in [0, 0.5)")
        r = half_swing_m * np.arange(n) / n
        # excursion of each operator over the loop: 2(A - r); gap at v = 0: 2 min(r, A - r)
        exc = 2 * (half_swing_m - r)
        gap = 2 * np.minimum(r, half_swing_m - r)
        # w0 linear, w_h on the others: gap/exc = ratio
        g, e = gap[1:].sum(), exc[1:].sum()
        # w_h g / (w0 2A + w_h e) = ratio, and w0 2A + w_h e = 2A
        w_h = ratio * 2 * half_swing_m / g if g > 0 else 0.0
        w0 = (2 * half_swing_m - w_h * e) / (2 * half_swing_m)
        if w0 < 0:
            raise ValueError("hysteresis ratio too large for this operator set")
        weights = np.concatenate([[w0], np.full(n - 1, w_h)])
        return cls(r, weights)

    def reset(self, v_m: float = 0.0) -> None:
        """Demagnetised state at input ``v_m``: every operator centred on it."""
        self.z[:] = v_m
        self.v = v_m

    def update(self, v_m: float) -> float:
        """Move the input to ``v_m`` (monotonically from the last input); return the extension."""
        self.z = np.maximum(v_m - self.r, np.minimum(v_m + self.r, self.z))
        self.v = v_m
        return float(self.w @ self.z)

    def peek(self, v_m: float) -> float:
        """The extension a move of the input to ``v_m`` would give, the state unchanged."""
        return float(self.w @ np.maximum(v_m - self.r, np.minimum(v_m + self.r, self.z)))



class NoHysteresis:
    """Identity: extension equals the nominal command."""

    def reset(self, v_m: float = 0.0) -> None:
        self.v = v_m

    def update(self, v_m: float) -> float:
        self.v = v_m
        return v_m

    def peek(self, v_m: float) -> float:
        return v_m
