"""Discrete transfer functions in z^-1, discretisation of continuous ones, and a filter.

Polynomials are numpy coefficient arrays. Continuous ones are in descending powers of s; discrete
ones are in ascending powers of z^-1 (``num[0] + num[1] z^-1 + ...``), with ``den[0] = 1``.
"""

from __future__ import annotations

import numpy as np

from controllers.lti import zoh_tf

METHODS = ("paper", "forward", "backward", "tustin", "zoh", "matched")


def _compose(poly_s: np.ndarray, num_map: np.ndarray, den_map: np.ndarray,
             degree: int) -> np.ndarray:
    """Substitute s = num_map(z) / den_map(z) into ``poly_s`` and multiply by den_map^degree.

    Returns a polynomial in z (descending powers).
    """
    poly_s = np.atleast_1d(np.asarray(poly_s, dtype=float))
    n = len(poly_s) - 1
    out = np.zeros(1)
    for i, c in enumerate(poly_s):
        power = n - i  # coefficient of s^power
        term = np.array([c])
        for _ in range(power):
            term = np.polymul(term, num_map)
        for _ in range(degree - power):
            term = np.polymul(term, den_map)
        out = np.polyadd(out, term)
    return out


def _z_to_zinv(num_z: np.ndarray, den_z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Descending powers of z (same length) to ascending powers of z^-1, normalised den[0]=1."""
    num_z, den_z = np.atleast_1d(num_z), np.atleast_1d(den_z)
    size = max(len(num_z), len(den_z))
    num_z = np.concatenate([np.zeros(size - len(num_z)), num_z])
    den_z = np.concatenate([np.zeros(size - len(den_z)), den_z])
    # divide numerator and denominator by z^(size-1): coefficients read as powers of z^-1
    lead = np.flatnonzero(np.abs(den_z) > 0)[0]
    if np.any(np.abs(num_z[:lead]) > 0):
        raise ValueError("the discretised transfer function is not causal")
    num, den = num_z[lead:], den_z[lead:]
    return _trim(num / den[0]), _trim(den / den[0])


def _trim(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    nz = np.flatnonzero(np.abs(p) > 1e-300)
    return p[: nz[-1] + 1] if nz.size else np.zeros(1)


def discretize(num_s, den_s, period_s: float, method: str) -> tuple[np.ndarray, np.ndarray]:
    """Discretise the continuous transfer function ``num_s(s) / den_s(s)``.

    Methods:
        ``forward`` (= ``paper``): s = (z - 1) / D (forward difference, eq. 12's form);
        ``backward``: s = (z - 1) / (D z);
        ``tustin``: s = (2 / D) (z - 1) / (z + 1);
        ``zoh``: zero-order-hold equivalent (scipy ``cont2discrete``'s, :mod:`controllers.lti`),
        proper systems only;
        ``matched``: poles and finite zeros mapped by z = exp(s D), DC gain matched; proper only.

    Returns:
        ``(num, den)`` in ascending powers of z^-1, ``den[0] = 1``.
    """
    if method not in METHODS:
        raise ValueError(f"unknown discretization '{method}' (choose from {', '.join(METHODS)})")
    if not period_s > 0:
        raise ValueError(f"period_s must be positive, got {period_s!r}")
    num_s, den_s = _trim_lead(num_s), _trim_lead(den_s)
    d = period_s
    proper = len(num_s) <= len(den_s)
    degree = max(len(num_s), len(den_s)) - 1
    if method in ("paper", "forward"):
        nm, dm = np.array([1.0, -1.0]), np.array([d])
    elif method == "backward":
        nm, dm = np.array([1.0, -1.0]), np.array([d, 0.0])
    elif method == "tustin":
        nm, dm = np.array([2.0, -2.0]), np.array([d, d])
    else:
        if not proper:
            raise ValueError(f"discretization '{method}' needs a proper transfer function; "
                             "this one has more zeros than poles (use paper, backward or tustin)")
        if method == "zoh":
            return _z_to_zinv(*zoh_tf(num_s, den_s, d))
        return _matched(num_s, den_s, d)
    return _z_to_zinv(_compose(num_s, nm, dm, degree), _compose(den_s, nm, dm, degree))


def _trim_lead(p) -> np.ndarray:
    p = np.atleast_1d(np.asarray(p, dtype=float))
    nz = np.flatnonzero(p != 0)
    if not nz.size:
        raise ValueError("a polynomial of the transfer function is zero")
    return p[nz[0]:]


def _matched(num_s, den_s, d) -> tuple[np.ndarray, np.ndarray]:
    zeros, poles = np.roots(num_s), np.roots(den_s)
    zd, pd = np.exp(zeros * d), np.exp(poles * d)
    num_z, den_z = np.real(np.poly(zd)), np.real(np.poly(pd))
    # DC gain (s = 0 <-> z = 1); for a pole at s = 0, match the gain at a low frequency instead
    s0 = 0.0 if np.all(np.abs(poles) > 1e-12) else 1e-3 / d
    z0 = np.exp(s0 * d)
    gain_c = np.polyval(num_s, s0) / np.polyval(den_s, s0)
    gain_d = np.polyval(num_z, z0) / np.polyval(den_z, z0)
    num_z = num_z * np.real(gain_c / gain_d)
    return _z_to_zinv(num_z, den_z)


def freqresp_zinv(num, den, omega_rad_s: np.ndarray, period_s: float) -> np.ndarray:
    """Frequency response of a z^-1 transfer function at z = exp(j w D)."""
    zinv = np.exp(-1j * np.asarray(omega_rad_s) * period_s)
    return (np.polyval(np.asarray(num)[::-1], zinv) / np.polyval(np.asarray(den)[::-1], zinv))


class DirectForm:
    """Difference equation ``y(k) = sum b_i x(k-i) - sum_{i>=1} a_i y(k-i)`` (direct form I).

    The output history holds the *applied* output: with ``limit`` set, y is clipped to
    +/- limit before it enters the recursion, as a controller whose command register saturates.
    """

    def __init__(self, num, den, *, limit: float | None = None) -> None:
        self.b = np.asarray(num, dtype=float)
        self.a = np.asarray(den, dtype=float)
        if self.a[0] != 1.0:
            self.b, self.a = self.b / self.a[0], self.a / self.a[0]
        self.limit = limit
        self.reset()

    def reset(self) -> None:
        self.x = np.zeros(len(self.b))
        self.y = np.zeros(max(len(self.a) - 1, 0))

    def step(self, x: float) -> float:
        self.x = np.roll(self.x, 1)
        self.x[0] = x
        y = float(self.b @ self.x - (self.a[1:] @ self.y if self.y.size else 0.0))
        if self.limit is not None:
            y = min(max(y, -self.limit), self.limit)
        if self.y.size:
            self.y = np.roll(self.y, 1)
            self.y[0] = y
        return y
