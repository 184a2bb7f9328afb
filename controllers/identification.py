"""Least-squares identification of the paper's plant model, eq. 10: G = 1/(alpha1 s^2 + alpha2 s).

Sampled with a zero-order hold at period D, eq. 10 (an integrator 1/alpha2 with the lag
tau = alpha1/alpha2) is exactly, in increments dy(k) = y(k) - y(k-1)::

    dy(k+1) = p dy(k) + b1 u(k) + b2 u(k-1),      p = exp(-D / tau)
    b1 = K (D - tau (1 - p)),   b2 = K (tau (1 - p) - p D),   K = 1 / alpha2

The fit minimises the squared equation error of this relation over (alpha1, alpha2), with
alpha1 >= 0, by ``scipy.optimize.least_squares``: a least-squares identification as the paper's,
parameterised so that the result is always a valid eq. 10 model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def prbs(n: int, *, amplitude: float, hold: int = 2, order: int = 7) -> np.ndarray:
    """Maximum-length pseudo-random binary sequence of +/- ``amplitude``, shape (n,).

    A Fibonacci LFSR of ``order`` (7: x^7 + x^6 + 1, period 127 bits), each bit held for
    ``hold`` samples. Deterministic: the same arguments give the same sequence.
    """
    taps = {5: (5, 3), 6: (6, 5), 7: (7, 6), 9: (9, 5), 10: (10, 7), 11: (11, 9)}
    if order not in taps:
        raise ValueError(f"PRBS order must be one of {sorted(taps)}, got {order}")
    if n < 1 or hold < 1:
        raise ValueError("PRBS length and hold must be positive")
    a, b = taps[order]
    state = [1] * order
    bits = []
    while len(bits) * hold < n:
        new = state[a - 1] ^ state[b - 1]
        bits.append(state[-1])
        state = [new] + state[:-1]
    seq = np.repeat(np.array(bits, dtype=float) * 2 - 1, hold)[:n]
    return amplitude * seq


def eq10_increment_coefficients(alpha1: float, alpha2: float,
                                period_s: float) -> tuple[float, float, float]:
    """(p, b1, b2) of the ZOH-sampled eq. 10 in increment form (see module docstring)."""
    k = 1.0 / alpha2
    tau = alpha1 / alpha2
    p = float(np.exp(-period_s / tau)) if tau > 0 else 0.0
    b1 = k * (period_s - tau * (1 - p))
    b2 = k * (tau * (1 - p) - p * period_s)
    return p, b1, b2


@dataclass(frozen=True)
class Identified:
    """Identified eq. 10 model.

    Attributes:
        alpha1: [command s^2 / um]; alpha2: [command s / um].
        tau_s: alpha1 / alpha2 [s].
        rms_residual_um: RMS equation error of the fit [um].
        fit_ratio: 1 - |residual| / |dy| (1 = perfect).
        samples: number of equations used.
    """

    alpha1: float
    alpha2: float
    tau_s: float
    rms_residual_um: float
    fit_ratio: float
    samples: int


def fit_eq10(command: np.ndarray, position_um: np.ndarray, period_s: float, *,
             skip: int = 2) -> Identified:
    """Fit alpha1, alpha2 of eq. 10 to commands u(k) and positions y(k) (um) at period D.

    Args:
        command: u(k), shape (n,); u(k) acts during the period after sample k.
        position_um: y(k), shape (n,), measured at the samples.
        period_s: sampling period D [s].
        skip: first equations dropped (start-up).
    """
    u = np.asarray(command, dtype=float)
    y = np.asarray(position_um, dtype=float)
    if u.shape != y.shape or u.ndim != 1 or u.size < skip + 10:
        raise ValueError("command and position must be 1-D arrays of one length (>= 12)")
    dy = np.diff(y)  # dy[k] = y(k+1) - y(k): the motion of period k
    # equations for k = 1 .. n-2: dy[k] = p dy[k-1] + b1 u[k] + b2 u[k-1]
    k = np.arange(max(1, skip), len(dy))
    target, prev, uk, uk1 = dy[k], dy[k - 1], u[k], u[k - 1]

    def residual(theta):
        p, b1, b2 = eq10_increment_coefficients(theta[0], theta[1], period_s)
        return target - p * prev - b1 * uk - b2 * uk1

    # start: a pure integrator fitted by linear least squares (alpha1 = 0)
    gain = float(np.dot(uk, target) / max(np.dot(uk, uk), 1e-300))
    alpha2_0 = period_s / gain if gain > 0 else 0.0033
    from scipy.optimize import least_squares  # here, not at import: 0.6 s, for fits only

    best = None
    for frac in (0.05, 0.4, 1.0):  # a few starts for tau: the cost may have local minima
        x0 = [frac * period_s * alpha2_0, alpha2_0]
        sol = least_squares(residual, x0, bounds=([0.0, 1e-12], [np.inf, np.inf]),
                            x_scale=[period_s * alpha2_0, alpha2_0], xtol=1e-14, ftol=1e-14)
        if best is None or sol.cost < best.cost:
            best = sol
    a1, a2 = float(best.x[0]), float(best.x[1])
    r = residual(best.x)
    return Identified(alpha1=a1, alpha2=a2, tau_s=a1 / a2,
                      rms_residual_um=float(np.sqrt(np.mean(r ** 2))),
                      fit_ratio=float(1 - np.linalg.norm(r) / max(np.linalg.norm(target), 1e-300)),
                      samples=int(k.size))
