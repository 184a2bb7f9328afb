"""Open-loop driver: a fixed command, whatever the reference and the measurement."""

from __future__ import annotations

import math

import numpy as np


class OpenLoop:
    """Returns the same command every servo cycle.

    Args:
        command: the command u (eq. 10 input, dimensionless); finite.
    """

    def __init__(self, *, command: float = 0.0) -> None:
        if not math.isfinite(command):
            raise ValueError(f"OpenLoop command must be finite, got {command!r}")
        self.command = float(command)

    def reset(self) -> None:
        """Nothing to reset: the open loop has no state."""

    def update(self, reference_um: float, measured_um: float) -> float:
        return self.command

    def tf(self) -> tuple[np.ndarray, np.ndarray]:
        """Transfer function from error to command in z^-1: zero (no feedback)."""
        return np.array([0.0]), np.array([1.0])
