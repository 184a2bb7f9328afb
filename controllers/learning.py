"""Iterative learning (repetitive) control around any controller, for periodic references.

Serial learning (the learned signal adjusts the reference the wrapped controller follows) over
repetitions of a reference of period ``N`` samples:

    u[k] = C(r[k] + f_i[j], y[k]),        j = k mod N, trial i = k // N,
    f_{i+1}[j] = Q( f_i[j] + gain * e_i[j + lead] ),

with ``e = r - y`` the measured error of the trial just finished and ``lead`` samples of phase
lead that stand for the loop's delay (the 5 ms sample, the command latency, the drive's cycle).
``Q`` is the robustness filter: a zero-phase, periodic (circular) Hann-window average of
``q_taps`` samples, a low-pass that stops learning above the frequencies the loop can follow
(and the encoder's quantisation noise). The trial-to-trial error obeys
e_{i+1} = Q (1 - gain z^lead T) e_i (plus what Q removes), with T the closed loop from reference
to output; monotonic convergence needs |Q (1 - gain z^lead T)| < 1 at every frequency. T is
near 1 where the loop follows, so ``gain`` 0.3-0.8 converges in a few trials there; learning on
the command instead (plant-input ILC) would see the process sensitivity P / (1 + C P), whose
phase near +90 deg at low frequency makes it slow. Bristow, Tharayil and Alleyne, "A survey of
iterative learning control", IEEE Control Systems 26(3), 2006.

Pure numerics (numpy); the same ``reset()`` / ``update()`` interface as the other controllers.
"""

from __future__ import annotations

import math

import numpy as np


def hann_kernel(q_taps: int) -> np.ndarray:
    """Normalised symmetric Hann weights of ``q_taps`` (odd) samples; 1 tap is no filter."""
    if q_taps < 1 or q_taps % 2 == 0:
        raise ValueError(f"q_taps must be a positive odd number, got {q_taps}")
    if q_taps == 1:
        return np.ones(1)
    w = np.hanning(q_taps + 2)[1:-1]
    return w / w.sum()


def circular_filter(x: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Zero-phase circular convolution of one period ``x`` with a symmetric ``kernel``."""
    h = len(kernel) // 2
    if h == 0:
        return x.copy()
    padded = np.r_[x[-h:], x, x[:h]]
    return np.convolve(padded, kernel, mode="valid")


class IterativeLearning:
    """A learned correction of the reference, period by period, for ``controller`` to follow.

    Args:
        controller: the feedback controller (any object with ``reset()`` and ``update()``).
        period_s: the reference's period [s] (1 s for the paper's 1 Hz sine, 2 s for the circle).
        servo_period_s: the sample period (default: the controller's ``period_s``, else 5 ms).
        gain: learning gain (um of reference correction per um of error).
        lead: phase lead in samples (the loop's delay).
        q_taps: width of the robustness filter Q in samples (odd; 1: no filter).
        max_correction_um: bound of |f| [um] (default 5 um: ILC corrects errors, not paths).
    """

    def __init__(self, controller, period_s: float, *, servo_period_s: float | None = None,
                 gain: float = 0.5, lead: int = 2, q_taps: int = 9,
                 max_correction_um: float = 5.0) -> None:
        self.base = controller
        self.period_s = servo_period_s or getattr(controller, "period_s", 0.005)
        if not (math.isfinite(period_s) and period_s > 0):
            raise ValueError(f"period_s must be positive, got {period_s}")
        n = round(period_s / self.period_s)
        if n < 4 or abs(n * self.period_s - period_s) > 1e-9 * max(1.0, period_s):
            raise ValueError(f"period_s {period_s:g} must be a whole number (at least 4) of "
                             f"servo periods of {self.period_s:g} s")
        if not (math.isfinite(gain) and gain > 0):
            raise ValueError(f"gain must be positive, got {gain}")
        if not (0 <= int(lead) < n):
            raise ValueError(f"lead must be between 0 and {n - 1} samples, got {lead}")
        self.samples = n
        self.reference_period_s = period_s
        self.gain, self.lead = float(gain), int(lead)
        self.kernel = hann_kernel(int(q_taps))
        if not (math.isfinite(max_correction_um) and max_correction_um > 0):
            raise ValueError(f"max_correction_um must be positive, got {max_correction_um}")
        self.max_correction_um = float(max_correction_um)
        self.reset()

    def reset(self) -> None:
        self.base.reset()
        self.k = 0
        self.trials = 0
        self.feedforward = np.zeros(self.samples)
        self._errors = np.zeros(self.samples)
        self.last_trial_rms_um = math.nan

    def update(self, reference_um: float, measured_um: float) -> float:
        j = self.k % self.samples
        self._errors[j] = reference_um - measured_um
        u = self.base.update(reference_um + self.feedforward[j], measured_um)
        self.k += 1
        if j == self.samples - 1:  # a trial has ended: learn from it for the next one
            self._learn()
        return u

    def _learn(self) -> None:
        e = np.roll(self._errors, -self.lead)  # e[j + lead]
        f = circular_filter(self.feedforward + self.gain * e, self.kernel)
        self.feedforward = np.clip(f, -self.max_correction_um, self.max_correction_um)
        self.last_trial_rms_um = float(np.sqrt(np.mean(self._errors ** 2)))
        self.trials += 1

    def tf(self):
        """The feedback path's transfer function (learning shapes the reference: no pole)."""
        return self.base.tf()

    def __repr__(self) -> str:
        return (f"IterativeLearning({self.base!r}, period_s={self.reference_period_s:g}, "
                f"gain={self.gain:g}, lead={self.lead}, q_taps={len(self.kernel)})")
