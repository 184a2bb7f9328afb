"""PI control with dead zone (the paper's eq. 1 and Fig. 3).

U/E = kp (1 + ki/s), discretised at the servo period with the integral accumulated each cycle
(backward rectangle, as LinuxCNC's ``pid`` component does): a constant error e makes the output
grow by ``kp * ki * period_s * e`` each cycle::

    I(k) = I(k-1) + kp ki D e'(k),   u(k) = kp e'(k) + I(k)

"Considering dead zone" is not defined further in the paper; two readings make sense and both
are offered:

* ``dead_zone_um`` (default reading): an error dead band subtracted from the error, as LinuxCNC's
  ``pid.N.deadband``: e' = sign(e) max(|e| - dz, 0). Inside the band the loop rests instead of
  hunting between encoder counts; it leaves a steady-state error of up to dz.
* ``dead_band_compensation``: compensation of the drive's own dead band (friction, PZT
  hysteresis): a constant ``c`` (command units) added in the direction of the command,
  u' = u + c sign(u) for |u| > 0.

The integrator holds while the output is saturated at ``output_limit`` (conditional integration).
"""

from __future__ import annotations

import math

import numpy as np


def _check(name: str, value, *, positive: bool = False, allow_none: bool = False):
    if value is None and allow_none:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (positive and v == 0):
        need = "positive" if positive else "non-negative"
        raise ValueError(f"{name} must be {need}, got {value!r}")
    return v


def symmetric_optimum(*, alpha1: float, alpha2: float, period_s: float) -> dict[str, float]:
    """PI gains by the symmetric optimum (Kessler) for the plant of eq. 10 in a sampled loop.

    Eq. 10 is an integrator with gain 1/alpha2 and a lag tau = alpha1/alpha2; the sampled loop
    adds about one period of delay (half for the zero-order hold, half for the command's action
    during the next cycle), so T = tau + period_s. The symmetric optimum for K/(s(1 + T s)) is
    Ti = 4 T and kp = 1 / (2 K T): here kp = alpha2 / (2 T) and ki = 1 / Ti (eq. 1's ki is 1/Ti).

    Returns:
        ``{"kp": ..., "ki": ... [1/s], "lag_s": T}``.
    """
    alpha1 = _check("alpha1", alpha1)
    alpha2 = _check("alpha2", alpha2, positive=True)
    period_s = _check("period_s", period_s, positive=True)
    lag = alpha1 / alpha2 + period_s
    return {"kp": alpha2 / (2 * lag), "ki": 1.0 / (4 * lag), "lag_s": lag}


_DEFAULT = symmetric_optimum(alpha1=6.67e-6, alpha2=0.0033, period_s=0.005)


class PI:
    """PI controller with dead zone; input error in um, output the command u (eq. 10 input).

    Args (keyword-only):
        kp: proportional gain [command per um]; default from :func:`symmetric_optimum` on the
            paper's identified model (0.235).
        ki: integral gain of eq. 1 [1/s] (the output's integral part is kp*ki*integral(e));
            default from the symmetric optimum (35.6 1/s).
        period_s: servo period D [s].
        dead_zone_um: error dead band subtracted from the error [um].
        dead_band_compensation: constant added in the direction of the command [command units].
        output_limit: saturation of |u| [command units], or ``None``.
    """

    def __init__(self, *, kp: float = _DEFAULT["kp"], ki: float = _DEFAULT["ki"],
                 period_s: float = 0.005, dead_zone_um: float = 0.0,
                 dead_band_compensation: float = 0.0, output_limit: float | None = None) -> None:
        self.kp = _check("kp", kp)
        self.ki = _check("ki", ki)
        self.period_s = _check("period_s", period_s, positive=True)
        self.dead_zone_um = _check("dead_zone_um", dead_zone_um)
        self.dead_band_compensation = _check("dead_band_compensation", dead_band_compensation)
        self.output_limit = _check("output_limit", output_limit, positive=True, allow_none=True)
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0
        self.saturated = False

    def _dead_zone(self, e: float) -> float:
        dz = self.dead_zone_um
        if e > dz:
            return e - dz
        if e < -dz:
            return e + dz
        return 0.0

    def update(self, reference_um: float, measured_um: float) -> float:
        e = self._dead_zone(reference_um - measured_um)
        integral = self.integral + self.kp * self.ki * self.period_s * e
        u = self.kp * e + integral
        if u != 0.0 and self.dead_band_compensation:
            u += math.copysign(self.dead_band_compensation, u)
        lim = self.output_limit
        self.saturated = lim is not None and abs(u) > lim
        if self.saturated:
            u = math.copysign(lim, u)  # the integrator holds while saturated
        else:
            self.integral = integral
        return u

    def tf(self) -> tuple[np.ndarray, np.ndarray]:
        """Linear part (no dead zone, compensation or limit) from error to command, in z^-1:
        (kp (1 + ki D) - kp z^-1) / (1 - z^-1)."""
        kp, ki, d = self.kp, self.ki, self.period_s
        return np.array([kp * (1 + ki * d), -kp]), np.array([1.0, -1.0])

    def __repr__(self) -> str:
        return (f"PI(kp={self.kp:g}, ki={self.ki:g}, period_s={self.period_s:g}, "
                f"dead_zone_um={self.dead_zone_um:g}, "
                f"dead_band_compensation={self.dead_band_compensation:g}, "
                f"output_limit={self.output_limit})")
