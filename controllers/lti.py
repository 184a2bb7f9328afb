"""The few linear-system operations the controllers need, in numpy alone.

``scipy.signal`` costs about 1.4 s to import (it loads ``scipy.stats`` and the array-API
backends), and every process that builds a reference-model controller would pay it: the
constructor checks its closed loop around the ZOH-sampled plant. These are the same
algorithms as scipy.signal's (``tf2ss``'s controllable canonical form, ``ss2tf``'s
``poly(A - B C) + (D - 1) poly(A)``, ``cont2discrete``'s zero-order hold and ``lsim``'s
first-order hold through one matrix exponential), single input and single output, and
``tests/test_lti.py`` checks each against scipy.signal itself.

Polynomials in descending powers of s (or z), as numpy's and scipy's.
"""

from __future__ import annotations

import numpy as np

_TAYLOR_TERMS = 20
"""Terms of the exponential's series after scaling to norm <= 1/2: the truncation is below
0.5^21 / 21! ~ 1e-26 of the norm. The squarings, not the series, set the error, which is why
the matrix is balanced first."""


def _balance(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """D^-1 A D with D a diagonal of powers of two that brings each row's and column's
    off-diagonal norms together (the Parlett-Reinsch balancing of LAPACK's gebal, scaling
    only): a companion matrix's entries span wn^n, and balancing shrinks its norm, so the
    squarings that follow are fewer and lose fewer digits. Returns (D^-1 A D, diag(D))."""
    a = a.copy()
    d = np.ones(len(a))
    done = False
    while not done:
        done = True
        for i in range(len(a)):
            c = float(np.sum(np.abs(a[:, i])) - abs(a[i, i]))
            r = float(np.sum(np.abs(a[i, :])) - abs(a[i, i]))
            if c == 0.0 or r == 0.0:
                continue
            total, f = c + r, 1.0
            while c < r / 2:
                f, c = f * 2, c * 4
            while c >= r * 2:
                f, c = f / 2, c / 4
            if (c + r) / f < 0.95 * total:
                done = False
                d[i] *= f
                a[:, i] *= f
                a[i, :] /= f
    return a, d


def expm(a) -> np.ndarray:
    """The matrix exponential: balanced (:func:`_balance`), then scaling and squaring of a
    Taylor series, exp(B) = exp(B / 2^s)^(2^s) with ||B / 2^s||_1 <= 1/2 (the small matrices
    of transfer functions; checked against scipy.linalg.expm in the tests)."""
    a = np.asarray(a, dtype=float)
    if a.size == 0:
        return np.zeros(a.shape)
    b, d = _balance(a)
    norm = float(np.max(np.sum(np.abs(b), axis=0)))
    s = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    x = b / 2.0 ** s
    term = np.eye(len(b))
    out = term.copy()
    for k in range(1, _TAYLOR_TERMS + 1):
        term = term @ x / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return d[:, None] * out / d[None, :]  # D exp(B) D^-1


def _normalize(num, den) -> tuple[np.ndarray, np.ndarray]:
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.atleast_1d(np.asarray(den, dtype=float))
    nz = np.flatnonzero(den != 0)
    if not nz.size:
        raise ValueError("the denominator of the transfer function is zero")
    den = den[nz[0]:]
    num = np.trim_zeros(num, "f") if np.any(num != 0) else np.zeros(1)
    if len(num) > len(den):
        raise ValueError("the transfer function is improper (more zeros than poles)")
    return num / den[0], den / den[0]


def tf2ss(num, den) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A proper SISO transfer function in controllable canonical form (scipy.signal.tf2ss's):
    (A, B, C, D)."""
    num, den = _normalize(num, den)
    n = len(den) - 1
    num = np.concatenate([np.zeros(len(den) - len(num)), num])
    d = np.array([[num[0]]])
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), d
    a = np.zeros((n, n))
    a[0, :] = -den[1:]
    a[1:, :-1] = np.eye(n - 1)
    b = np.zeros((n, 1))
    b[0, 0] = 1.0
    c = (num[1:] - num[0] * den[1:]).reshape(1, n)
    return a, b, c, d


def ss2tf(a, b, c, d) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) of a SISO state-space system: den = poly(A), num = poly(A - B C) +
    (D - 1) poly(A) (scipy.signal.ss2tf's)."""
    a, b, c = np.atleast_2d(a), np.asarray(b, dtype=float), np.asarray(c, dtype=float)
    dd = float(np.ravel(d)[0])
    den = np.poly(a) if a.size else np.ones(1)
    num = (np.poly(a - b @ c) + (dd - 1.0) * den) if a.size else np.array([dd])
    return num, den


def zoh_ss(a, b, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The zero-order-hold equivalent (Ad, Bd) of dx/dt = A x + B u: the blocks of
    exp([[A, B], [0, 0]] D)."""
    a, b = np.atleast_2d(a), np.asarray(b, dtype=float).reshape(len(a), -1)
    n, m = b.shape
    em = np.zeros((n + m, n + m))
    em[:n, :n], em[:n, n:] = a * period_s, b * period_s
    e = expm(em)
    return e[:n, :n], e[:n, n:]


def zoh_tf(num, den, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The zero-order-hold equivalent of num(s)/den(s): (num, den) in descending powers of z
    (scipy.signal.cont2discrete's ``method="zoh"`` on a transfer function)."""
    a, b, c, d = tf2ss(num, den)
    if a.size == 0:  # a static gain is its own ZOH equivalent
        return np.array([float(d[0, 0])]), np.ones(1)
    ad, bd = zoh_ss(a, b, period_s)
    return ss2tf(ad, bd, c, d)


def lsim(num, den, u, t) -> np.ndarray:
    """The response from rest of num(s)/den(s) to ``u`` sampled at the evenly spaced ``t``,
    the input linear between samples (scipy.signal.lsim's default first-order hold)."""
    u = np.asarray(u, dtype=float)
    t = np.asarray(t, dtype=float)
    if u.shape != t.shape or t.ndim != 1:
        raise ValueError("u and t must be 1-D arrays of the same length")
    a, b, c, d = tf2ss(num, den)
    if t.size < 2:
        return float(d[0, 0]) * u
    dt = t[1] - t[0]
    if not np.allclose(np.diff(t), dt):  # scipy's test
        raise ValueError("lsim needs evenly spaced times")
    if dt <= 0 or t[0] < 0:
        raise ValueError("lsim needs increasing times from 0 or later")
    n = a.shape[0]
    # exp of [[A dt, B dt, 0], [0, 0, I], [0, 0, 0]]: x(k+1) = Ad x + B0 u(k) + B1 u(k+1)
    em = np.zeros((n + 2, n + 2))
    em[:n, :n], em[:n, n:n + 1], em[n, n + 1] = a * dt, b * dt, 1.0
    e = expm(em)
    ad, b1 = e[:n, :n], e[:n, n + 1]
    b0 = e[:n, n] - b1
    x = np.zeros(n)
    y = np.empty_like(u)
    cc, dd = c[0], float(d[0, 0])
    for k in range(len(u)):
        y[k] = cc @ x + dd * u[k]
        if k + 1 < len(u):
            x = ad @ x + b0 * u[k] + b1 * u[k + 1]
    return y
