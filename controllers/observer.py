"""Disturbance observer (DOB) on the eq. 10 nominal model, around any controller.

An input disturbance d (friction, the cutting force through the feed PZT, a drive that makes
a little more or less than commanded) enters the ZOH-sampled eq. 10 as

    dy(k) = p dy(k-1) + b1 (u(k-1) + d) + b2 (u(k-2) + d),

so the model's one-step residual of the measured motion, divided by b1 + b2 (= K D (1 - p)),
is a raw estimate of d. The Q filter, a first-order low-pass of bandwidth ``q_bandwidth``
[rad/s] (Q(1) = 1), smooths it: d_hat(k) = a d_hat(k-1) + (1 - a) d_raw(k), a = exp(-w_q D);
the command is the controller's minus d_hat, held within the drive's saturation. A constant
disturbance is then removed in steady state whatever the controller (RM has no integrator: alone
it leaves e = -d / R(1)); the estimate follows d with the filter's time constant 1 / w_q. The
bandwidth trades rejection against the encoder's quantisation noise (62.5 nm counts become
command noise through 1 / (b1 + b2)). Ohnishi's DOB in its discrete form (Umeno and Hori,
IEEE Trans. Ind. Electron. 38(5), 1991).
"""

from __future__ import annotations

import math

from controllers.identification import eq10_increment_coefficients


class DisturbanceObserver:
    """``controller``'s command minus the observed input disturbance.

    Args:
        controller: the feedback controller (reset/update).
        alpha1, alpha2: the nominal eq. 10 model (paper: 6.67e-6, 0.0033).
        q_bandwidth: bandwidth of Q [rad/s] (default 60: 17 ms, a few servo periods).
        period_s: servo period (default: the controller's, else 5 ms).
        output_limit: saturation of |u| (default: the controller's); the disturbance's
            regressor uses the command actually applied.
    """

    def __init__(self, controller, *, alpha1: float = 6.67e-6, alpha2: float = 0.0033,
                 q_bandwidth: float = 60.0, period_s: float | None = None,
                 output_limit: float | None = None) -> None:
        self.base = controller
        self.period_s = period_s or getattr(controller, "period_s", 0.005)
        for name, v in (("alpha1", alpha1), ("alpha2", alpha2), ("q_bandwidth", q_bandwidth)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be positive, got {v!r}")
        self.alpha1, self.alpha2, self.q_bandwidth = float(alpha1), float(alpha2), q_bandwidth
        self.p, self.b1, self.b2 = eq10_increment_coefficients(alpha1, alpha2, self.period_s)
        self.a = math.exp(-q_bandwidth * self.period_s)
        self.limit = output_limit if output_limit is not None else getattr(
            controller, "output_limit", None)
        self.reset()

    def reset(self) -> None:
        self.base.reset()
        self.d_hat = 0.0
        self._y = None
        self._dy = 0.0
        self._u = [0.0, 0.0]  # applied u(k-1), u(k-2)

    def update(self, reference_um: float, measured_um: float) -> float:
        if self._y is not None:
            dy = measured_um - self._y
            residual = dy - self.p * self._dy - self.b1 * self._u[0] - self.b2 * self._u[1]
            d_raw = residual / (self.b1 + self.b2)
            self.d_hat = self.a * self.d_hat + (1.0 - self.a) * d_raw
            self._dy = dy
        self._y = measured_um
        u = self.base.update(reference_um, measured_um) - self.d_hat
        if self.limit is not None:
            u = min(max(u, -self.limit), self.limit)
        self._u = [u, self._u[0]]
        return u

    def tf(self):
        return self.base.tf()

    def __repr__(self) -> str:
        return (f"DisturbanceObserver({self.base!r}, alpha1={self.alpha1:g}, "
                f"alpha2={self.alpha2:g}, q_bandwidth={self.q_bandwidth:g})")
