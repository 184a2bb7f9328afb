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


class Playback:
    """Plays a prepared sequence of commands, one per servo cycle, then ``after`` (default 0).

    Used for identification (a PRBS or chirp on the command) and for scripted moves.

    Args:
        commands: the commands u, shape (n,); finite.
        after: command once the sequence is exhausted.
    """

    def __init__(self, *, commands, after: float = 0.0) -> None:
        self.commands = np.asarray(commands, dtype=float).ravel()
        if not np.all(np.isfinite(self.commands)) or not math.isfinite(after):
            raise ValueError("Playback commands must be finite")
        self.after = float(after)
        self.k = 0

    def reset(self) -> None:
        self.k = 0

    def update(self, reference_um: float, measured_um: float) -> float:
        u = self.commands[self.k] if self.k < self.commands.size else self.after
        self.k += 1
        return float(u)

    def tf(self) -> tuple[np.ndarray, np.ndarray]:
        """No feedback: zero transfer function from error to command."""
        return np.array([0.0]), np.array([1.0])
