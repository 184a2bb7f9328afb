"""Linear encoders: the servo sees the slide position quantised, optionally with noise."""

from __future__ import annotations

import numpy as np


class Encoder:
    """Quantising encoder with optional Gaussian noise.

    ``read(true_um)`` returns ``resolution_um * round((true_um + n) / resolution_um)`` with
    ``n ~ N(0, noise_um^2)`` drawn from ``rng`` (a seeded ``numpy.random.Generator``); rounding
    to the nearest count keeps the quantisation error within +/- resolution/2.

    Args:
        resolution_um: count size [um] (the paper's 62.5 nm is 0.0625).
        noise_um: standard deviation of the additive noise before quantisation [um].
        rng: random generator; required when ``noise_um > 0``.
    """

    def __init__(self, *, resolution_um: float, noise_um: float = 0.0,
                 rng: np.random.Generator | None = None) -> None:
        if not resolution_um > 0:
            raise ValueError(f"encoder resolution_um must be positive, got {resolution_um!r}")
        if not noise_um >= 0:
            raise ValueError(f"encoder noise_um must be non-negative, got {noise_um!r}")
        if noise_um > 0 and rng is None:
            raise ValueError("encoder noise needs a numpy.random.Generator (rng)")
        self.resolution_um = float(resolution_um)
        self.noise_um = float(noise_um)
        self.rng = rng

    def read(self, true_um: float) -> float:
        x = true_um
        if self.noise_um > 0:
            x = x + self.noise_um * self.rng.standard_normal()
        return self.resolution_um * round(x / self.resolution_um)
