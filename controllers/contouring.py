"""Cross-coupled contour control of a two-axis path (Koren 1980; Koren and Lo 1991).

Each axis's loop drives its own error to zero; what a part keeps is the error normal to the
path, the contour error, to which both axes contribute. :class:`CrossCoupled` estimates it
every sample from both axes' errors ``e = r - y`` and the path's local direction and
curvature (from the references ahead, central differences over one servo period): with the
unit tangent ``t``, the left normal ``n`` and the signed curvature ``kappa``, the signed
distance of the position from the path is, to second order in the error,

    eps = -(e . n + kappa (e . t)^2 / 2)

(exact for a circle up to third order). It then shifts both axes' references along the normal
by ``-gain * eps * n``, and each axis's own controller follows its shifted reference.

The predicted effect, quasi-statically (a path slow against the axes' loops, T_axis ~ 1 at
its frequencies): the uncoupled contour error eps0 falls to ``eps0 / (1 + gain)``; the
tangential error is untouched, so an axis's own error need not fall. The loop around the
normal is that of each axis with its gain raised ``1 + gain`` times: the gain must stay
inside the axes' margins.

:meth:`CrossCoupled.axis` gives the controller of one axis (what the servo loop calls); the
loop calls :meth:`observe_axes` with every axis's reading before the updates of a sample and
hands each axis ``reference_ahead`` (``set_reference_ahead``). Without the loop's hand-over the
other axis's last seen values are used. Pure numerics (numpy).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np


class CrossCoupled:
    """Contour-error correction shared by two axis controllers.

    Args:
        controllers: axis name -> its controller (two axes: the first is the path's
            abscissa, the second its ordinate; the left normal of tangent (tx, tz) is
            (-tz, tx)).
        gain: the contour loop's gain (0: the axes uncoupled).
        period_s: the servo period (default the first controller's, else 5 ms).
    """

    def __init__(self, controllers: Mapping[str, object], gain: float = 1.0, *,
                 period_s: float | None = None) -> None:
        if len(controllers) != 2:
            raise ValueError(f"cross-coupled control needs two axes, got {len(controllers)}")
        g = float(gain)
        if not (math.isfinite(g) and g >= 0):
            raise ValueError(f"gain must be a non-negative number, got {gain!r}")
        self.gain = g
        self.axes = tuple(controllers)
        first = next(iter(controllers.values()))
        self.period_s = float(period_s or getattr(first, "period_s", 0.005))
        self._axis = {a: _CoupledAxis(self, a, c) for a, c in controllers.items()}
        self._ahead: dict[str, object] = {}
        self._measured: dict[str, float] = {}
        self._last: dict[str, tuple[float, float]] = {}
        self.reset_state()

    def axis(self, name: str) -> _CoupledAxis:
        """The controller of axis ``name`` (what the servo loop calls)."""
        return self._axis[name]

    @property
    def controllers(self) -> dict[str, _CoupledAxis]:
        return dict(self._axis)

    def reset_state(self) -> None:
        self._measured = {}
        self._last = {}
        self._k = -1
        self._shift = {a: 0.0 for a in self.axes}
        self.contour_error_um = 0.0

    def observe_axes(self, measured: Mapping[str, float]) -> None:
        """Every axis's encoder reading of this sample (before any axis's update)."""
        self._measured = {a: float(measured[a]) for a in self.axes if a in measured}

    def _reference(self, axis: str, t: np.ndarray, fallback: float) -> np.ndarray:
        ahead = self._ahead.get(axis)
        if ahead is None:
            return np.full(np.shape(t), fallback)
        return np.asarray(ahead(t), dtype=float)

    def shift_um(self, k: int, axis: str, reference_um: float, measured_um: float) -> float:
        """The shift of ``axis``'s reference at sample ``k`` (computed once per sample)."""
        self._last[axis] = (reference_um, measured_um)
        if k != self._k:
            self._k = k
            self._shift = self._correction(k)
        return self._shift[axis]

    def _correction(self, k: int) -> dict[str, float]:
        a, b = self.axes
        zero = {a: 0.0, b: 0.0}
        if self.gain == 0.0 or any(x not in self._last and x not in self._ahead
                                   for x in self.axes):
            return zero
        T = self.period_s
        t = k * T + np.array([-T, 0.0, T])
        pts = {}
        for x in self.axes:
            r_seen, y_seen = self._last.get(x, (math.nan, math.nan))
            r = self._reference(x, t, r_seen)
            y = self._measured.get(x, y_seen)
            pts[x] = (r, y)
        (ra, ya), (rb, yb) = pts[a], pts[b]
        if not all(math.isfinite(v) for v in (ra[1], rb[1], ya, yb)):
            return zero
        da, db = (ra[2] - ra[0]) / (2 * T), (rb[2] - rb[0]) / (2 * T)
        speed = math.hypot(da, db)
        if speed < 1e-9:  # the path stands still: no direction
            return zero
        dda, ddb = (ra[2] - 2 * ra[1] + ra[0]) / T ** 2, (rb[2] - 2 * rb[1] + rb[0]) / T ** 2
        kappa = (da * ddb - db * dda) / speed ** 3
        ta, tb = da / speed, db / speed
        na, nb = -tb, ta
        ea, eb = ra[1] - ya, rb[1] - yb
        e_n, e_t = ea * na + eb * nb, ea * ta + eb * tb
        bend = kappa * e_t * e_t / 2
        bend = max(-abs(e_t) / 2, min(abs(e_t) / 2, bend))  # beyond: no quadratic estimate
        eps = -(e_n + bend)
        self.contour_error_um = eps
        return {a: -self.gain * eps * na, b: -self.gain * eps * nb}

    def __repr__(self) -> str:
        inner = ", ".join(f"{a}: {c.base!r}" for a, c in self._axis.items())
        return f"CrossCoupled({{{inner}}}, gain={self.gain:g})"


class _CoupledAxis:
    """One axis of a :class:`CrossCoupled`: its controller follows the shifted reference."""

    def __init__(self, parent: CrossCoupled, axis: str, controller) -> None:
        self.parent, self.axis, self.base = parent, axis, controller
        self.period_s = getattr(controller, "period_s", parent.period_s)
        self.output_limit = getattr(controller, "output_limit", None)
        self.k = 0

    def set_reference_ahead(self, reference_ahead) -> None:
        self.parent._ahead[self.axis] = reference_ahead

    def observe_axes(self, measured: Mapping[str, float]) -> None:
        self.parent.observe_axes(measured)

    def reset(self) -> None:
        self.base.reset()
        self.parent.reset_state()
        self.k = 0

    def update(self, reference_um: float, measured_um: float) -> float:
        shift = self.parent.shift_um(self.k, self.axis, reference_um, measured_um)
        self.k += 1
        return self.base.update(reference_um + shift, measured_um)

    def tf(self):
        return self.base.tf()

    def __repr__(self) -> str:
        return f"CrossCoupled axis {self.axis} of {self.parent!r}"
