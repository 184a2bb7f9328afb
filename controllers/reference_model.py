"""Reference-model (RM) control (the paper's section 3, eqs. 5-12, Fig. 5).

With M = 1 and no perturbation term, R = Hd / (G (1 - Hd)) (eq. 5): the loop closed around the
plant G imposes the desired response Hd. G is eq. 10, 1 / (alpha1 s^2 + alpha2 s) (output in um);
Hd is one of the ITAE (Graham-Lathrop) polynomials of eqs. 7-9:

    order 1: wn / (s + wn)
    order 2: wn^2 / (s^2 + 1.4 wn s + wn^2)                 (the paper's choice)
    order 3: wn^3 / (s^3 + 1.75 wn s^2 + 2.15 wn^2 s + wn^3)

which give R(s) = wn (alpha1 s + alpha2) (order 1, improper: a PD), eq. 11
R(s) = wn^2 (alpha1 s + alpha2) / (s + 1.4 wn) (order 2), and
R(s) = wn^3 (alpha1 s + alpha2) / (s^2 + 1.75 wn s + 2.15 wn^2) (order 3).

``discretization="paper"`` is eq. 12 exactly: the forward difference s = (z - 1)/D, i.e.
u(k) = -d1 u(k-1) + d2 e(k) + d3 e(k-1), d1 = 1.4 wn D - 1, d2 = alpha1 wn^2,
d3 = alpha2 wn^2 D - alpha1 wn^2 (the paper writes y for the controller's output and u for its
input). Its own pole is z = 1 - 1.4 wn D: -1.24 at wn = 320, D = 5 ms, outside the unit circle.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from controllers.discrete import METHODS, DirectForm, discretize

ITAE = {1: [1.0], 2: [1.4], 3: [1.75, 2.15]}
"""Graham-Lathrop ITAE coefficients of eqs. 7-9 (between the leading 1 and the last wn^n)."""


class ClosedLoopUnstableWarning(RuntimeWarning):
    """The controller's loop around the ZOH-sampled eq. 10 plant has a pole outside |z| = 1."""


def desired_response(order: int, omega_n: float) -> tuple[np.ndarray, np.ndarray]:
    """Hd(s) of eqs. 7-9 as (num, den) in descending powers of s."""
    if order not in ITAE:
        raise ValueError(f"order must be 1, 2 or 3, got {order!r}")
    if order == 1:
        return np.array([omega_n]), np.array([1.0, omega_n])
    coeffs = ITAE[order]
    den = [1.0] + [c * omega_n ** (i + 1) for i, c in enumerate(coeffs)] + [omega_n ** order]
    return np.array([omega_n ** order]), np.array(den)


def rm_continuous(*, alpha1: float, alpha2: float, omega_n: float,
                  order: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """R(s) = Hd / (G (1 - Hd)) for G = 1/(alpha1 s^2 + alpha2 s), as (num, den) in s.

    With Hd = n/d, 1 - Hd = (d - n)/d, whose constant term vanishes (Hd(0) = 1), so the factor
    s of G's denominator cancels: R = n (alpha1 s + alpha2) / ((d - n) / s).
    """
    n, d = desired_response(order, omega_n)
    d_minus_n = np.polysub(d, n)
    if abs(d_minus_n[-1]) > 1e-9 * abs(d[-1]):
        raise ValueError("Hd must have unit DC gain")
    reduced = d_minus_n[:-1]  # divide by s
    num = np.polymul(n, [alpha1, alpha2])
    return num, reduced


class ReferenceModel:
    """RM controller R (and optional prefilter M), discretised at the servo period.

    Args (keyword-only):
        alpha1: eq. 10's s^2 coefficient [command s^2 / um] (paper: 6.67e-6).
        alpha2: eq. 10's s coefficient [command s / um] (paper: 0.0033).
        omega_n: natural frequency of Hd [rad/s] (paper's best: 320).
        period_s: servo period D [s] (paper: 5 ms).
        order: order of Hd, 1, 2 or 3 (paper: 2).
        discretization: "paper" (eq. 12, forward difference), "forward", "backward", "tustin",
            "zoh" or "matched".
        output_limit: saturation of |u| [command units], or None; the saturated output is what
            enters the recursion's u(k-1).
        prefilter: M as a continuous (num, den) in s, discretised the same way; None = 1.
        warn: warn (``ClosedLoopUnstableWarning``) if the loop around the ZOH-sampled plant of
            eq. 10 with these alpha1, alpha2 is linearly unstable.
    """

    def __init__(self, *, alpha1: float = 6.67e-6, alpha2: float = 0.0033,
                 omega_n: float = 320.0, period_s: float = 0.005, order: int = 2,
                 discretization: str = "paper", output_limit: float | None = None,
                 prefilter: tuple | None = None, warn: bool = True) -> None:
        for name, value in (("alpha1", alpha1), ("alpha2", alpha2), ("omega_n", omega_n),
                            ("period_s", period_s)):
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if order not in ITAE:
            raise ValueError(f"order must be 1, 2 or 3, got {order!r}")
        if discretization not in METHODS:
            raise ValueError(f"unknown discretization '{discretization}' "
                             f"(choose from {', '.join(METHODS)})")
        if output_limit is not None and not (math.isfinite(output_limit) and output_limit > 0):
            raise ValueError(f"output_limit must be positive, got {output_limit!r}")
        self.alpha1, self.alpha2 = float(alpha1), float(alpha2)
        self.omega_n, self.period_s = float(omega_n), float(period_s)
        self.order, self.discretization = int(order), discretization
        self.output_limit = output_limit
        self.continuous = rm_continuous(alpha1=alpha1, alpha2=alpha2, omega_n=omega_n,
                                        order=order)
        try:
            self.num, self.den = discretize(*self.continuous, period_s, discretization)
        except ValueError as err:
            raise ValueError(f"order-{order} RM, discretization '{discretization}': {err}") \
                from None
        self._r = DirectForm(self.num, self.den, limit=output_limit)
        self._m = None
        if prefilter is not None:
            self._m = DirectForm(*discretize(*prefilter, period_s, discretization))
        if warn:
            from controllers.analysis import closed_loop

            cl = closed_loop(self, alpha1=alpha1, alpha2=alpha2, period_s=period_s)
            if not cl.stable:
                warnings.warn(
                    f"RM (order {order}, omega_n={omega_n:g}, {discretization}) is linearly "
                    f"unstable around the sampled eq. 10 plant: largest closed-loop pole "
                    f"magnitude {cl.max_pole_magnitude:.3f}",
                    ClosedLoopUnstableWarning, stacklevel=2)

    def reset(self) -> None:
        self._r.reset()
        if self._m is not None:
            self._m.reset()

    def update(self, reference_um: float, measured_um: float) -> float:
        r = self._m.step(reference_um) if self._m is not None else reference_um
        return self._r.step(r - measured_um)

    def tf(self) -> tuple[np.ndarray, np.ndarray]:
        """R(z) from error to command, (num, den) in ascending powers of z^-1."""
        return self.num.copy(), self.den.copy()

    def __repr__(self) -> str:
        return (f"ReferenceModel(alpha1={self.alpha1:g}, alpha2={self.alpha2:g}, "
                f"omega_n={self.omega_n:g}, period_s={self.period_s:g}, order={self.order}, "
                f"discretization='{self.discretization}', output_limit={self.output_limit})")
