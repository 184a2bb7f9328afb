"""Linear analysis of a controller against the ZOH-sampled plant of eq. 10.

The sampled loop: at t_k the encoder is read, the controller computes u(k), and u(k) is held over
the next period (zero-order hold). The plant is G(s) = 1 / (alpha1 s^2 + alpha2 s), sampled by
the ZOH equivalent G(z); the closed-loop poles are the roots of den_C den_G + num_C num_G.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers import lti
from controllers.discrete import _z_to_zinv, freqresp_zinv


@dataclass(frozen=True)
class ClosedLoop:
    """Result of :func:`closed_loop`.

    Attributes:
        poles: closed-loop poles in the z plane, shape (n,).
        max_pole_magnitude: largest |z| of the poles.
        stable: all poles strictly inside the unit circle.
        gain_margin: factor by which the loop gain may grow before instability (inf if the
            phase never reaches -180 deg); below 1 for an unstable loop.
        gain_margin_db: the same in dB.
        phase_margin_deg: 180 deg plus the loop phase at the gain crossover (nan if none).
        crossover_rad_s: gain-crossover frequency [rad/s] (nan if none).
    """

    poles: np.ndarray
    max_pole_magnitude: float
    stable: bool
    gain_margin: float
    gain_margin_db: float
    phase_margin_deg: float
    crossover_rad_s: float


def sampled_plant(*, alpha1: float, alpha2: float,
                  period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH equivalent of eq. 10, (num, den) in ascending powers of z^-1."""
    numd, dend = lti.zoh_tf([1.0], [alpha1, alpha2, 0.0], period_s)
    return _z_to_zinv(numd, dend)


def closed_loop_polynomial(controller_tf, plant_tf) -> np.ndarray:
    """Characteristic polynomial in ascending powers of z^-1."""
    (nc, dc), (ng, dg) = controller_tf, plant_tf
    return np.polyadd(np.convolve(dc, dg)[::-1], np.convolve(nc, ng)[::-1])[::-1]


def closed_loop(controller, *, alpha1: float = 6.67e-6, alpha2: float = 0.0033,
                period_s: float | None = None) -> ClosedLoop:
    """Poles and margins of ``controller`` (an object with ``tf()``, or a (num, den) pair in
    z^-1) in the loop around the ZOH-sampled eq. 10 plant with ``alpha1``, ``alpha2``.

    ``period_s`` defaults to the controller's own ``period_s``.
    """
    if hasattr(controller, "tf"):
        ctf = controller.tf()
        period_s = period_s if period_s is not None else controller.period_s
    else:
        ctf = controller
    if period_s is None:
        raise ValueError("period_s is needed for a bare transfer function")
    gtf = sampled_plant(alpha1=alpha1, alpha2=alpha2, period_s=period_s)
    char = np.trim_zeros(closed_loop_polynomial(ctf, gtf), "b")
    # ascending powers of z^-1 read as descending powers of z: same coefficients
    poles = np.roots(char)
    mag = float(np.max(np.abs(poles))) if poles.size else 0.0
    gm, pm, wc = _margins(ctf, gtf, period_s)
    return ClosedLoop(poles=poles, max_pole_magnitude=mag, stable=bool(mag < 1.0),
                      gain_margin=gm, gain_margin_db=20 * np.log10(gm) if gm > 0 else -np.inf,
                      phase_margin_deg=pm, crossover_rad_s=wc)


def _margins(ctf, gtf, period_s: float) -> tuple[float, float, float]:
    nyquist = np.pi / period_s
    w = np.geomspace(1e-4 * nyquist, 0.999999 * nyquist, 20000)
    loop = freqresp_zinv(*ctf, w, period_s) * freqresp_zinv(*gtf, w, period_s)
    mag = np.abs(loop)
    phase = np.unwrap(np.angle(loop))
    # bring the low-frequency phase into (-360, 0]: an integrating loop starts near -90 deg
    phase -= 2 * np.pi * np.ceil(phase[0] / (2 * np.pi) - 1e-9)
    pm, wc = float("nan"), float("nan")
    idx = np.flatnonzero((mag[:-1] >= 1) & (mag[1:] < 1))
    if idx.size:
        i = idx[0]
        f = (np.log(mag[i]) - 0.0) / (np.log(mag[i]) - np.log(mag[i + 1]))
        wc = float(w[i] * (w[i + 1] / w[i]) ** f)
        ph = phase[i] + f * (phase[i + 1] - phase[i])
        pm = float(np.degrees(ph) + 180.0)
    gm = float("inf")
    target = -np.pi
    cross = np.flatnonzero((phase[:-1] - target) * (phase[1:] - target) <= 0)
    if cross.size:
        i = cross[0]
        f = (phase[i] - target) / (phase[i] - phase[i + 1]) if phase[i] != phase[i + 1] else 0
        m = np.exp(np.log(mag[i]) + f * (np.log(mag[i + 1]) - np.log(mag[i])))
        gm = float(1.0 / m)
    return gm, pm, wc


def ideal_error_um(reference_um, t_s, *, omega_n: float, order: int = 2) -> np.ndarray:
    """The error r - y of the continuous desired response Hd (eqs. 7-9) to ``reference_um``
    sampled at ``t_s`` (from rest): what an ideal reference-model loop would make. On a ramp
    of speed v the second-order Hd lags by 1.4 v / wn once its transient has died out."""
    from controllers.reference_model import desired_response

    num, den = desired_response(order, omega_n)
    t = np.asarray(t_s, dtype=float)
    r = np.asarray(reference_um, dtype=float)
    return r - lti.lsim(num, den, r, t)


def sampled_loop_error_um(controller, reference_um, *, alpha1: float, alpha2: float,
                          period_s: float) -> np.ndarray:
    """The error r - y of ``controller`` (its own ``update``, saturation and all) around the
    paper's ZOH-sampled eq. 10 plant, G(s) = 1 / (alpha1 s^2 + alpha2 s), from rest: the loop
    of the paper's design with no friction, no drive and no latency. ``reference_um`` is the
    reference at each sample; u(k) is computed from y(k) and held over the next period."""
    a, b, cd, _ = lti.tf2ss([1.0], [alpha1, alpha2, 0.0])
    ad, bd = lti.zoh_ss(a, b, period_s)
    x = np.zeros(ad.shape[0])
    controller.reset()
    r = np.asarray(reference_um, dtype=float)
    err = np.empty_like(r)
    for k, rk in enumerate(r):
        y = float((cd @ x)[0])
        err[k] = rk - y
        u = float(controller.update(rk, y))
        x = ad @ x + bd[:, 0] * u
    return err
