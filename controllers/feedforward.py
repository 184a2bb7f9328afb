"""Velocity and acceleration feedforward with preview, around any controller (as a CNC does it).

A CNC control knows the commanded path ahead: LinuxCNC's ``pid`` adds to its feedback output
``FF1`` times the commanded velocity and ``FF2`` times the commanded acceleration. Here the
command the drive needs for the reference's next move is the inverse of the identified eq. 10
model, ``alpha1 s^2 + alpha2 s`` (command = alpha1 a + alpha2 v), with the velocity term taken
instead through the drive's measured command-to-move curve when one is given (a
:class:`~controllers.hysteresis.StepFeedModel`: the command whose cycle moves ``v`` x the
cycle period). With the servo period ``T`` and the preview ``p``, at sample time ``t``::

    v = (r(t + p + T/2) - r(t + p - T/2)) / T,
    a = (r(t + p + T) - 2 r(t + p) + r(t + p - T)) / T^2,
    u = C(r(t), y(t)) + ff1 * u_v(v) + ff2 * alpha1 * a,   u_v(v) = alpha2 v or the drive's.

The command computed at ``t`` is executed by the drive cycle that starts ``latency`` later and
lasts one period, so its move should be the reference's change over that cycle: the default
preview is the latency plus half a servo period, the cycle's middle. ``ff1 = ff2 = 1`` is the
model's exact inverse (LinuxCNC's FF1 = 1 on an output scaled in the position's units).

The reference ahead comes from the servo loop: before a run it hands every controller (and
every controller a wrapper holds as ``base``) that has ``set_reference_ahead`` a function
``reference_ahead(t)`` of the axis's reference (the trajectory's function or the NC plan), so
the reference itself need not change. Without it the wrapper sees only the references passed
to ``update`` and differences them backwards (no preview). Pure numerics (numpy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Eq10:
    """The plant of eq. 10, ``1 / (alpha1 s^2 + alpha2 s)`` from the command to um."""

    alpha1: float = 6.67e-6
    alpha2: float = 0.0033

    def __post_init__(self) -> None:
        for name in ("alpha1", "alpha2"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a non-negative number, got {v!r}")
        if self.alpha2 <= 0:
            raise ValueError(f"alpha2 must be positive, got {self.alpha2!r}")


def _number(name: str, value, *, lower: float | None = None) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or (lower is not None and v < lower):
        raise ValueError(f"{name} must be a finite number >= {lower:g}, got {value!r}"
                         if lower is not None else f"{name} must be finite, got {value!r}")
    return v


class Feedforward:
    """``controller``'s command plus the command the reference's next move needs.

    Args:
        controller: the feedback controller (any object with ``reset()`` and ``update()``).
        model: the identified eq. 10 model (:class:`Eq10`, or anything with ``alpha1`` and
            ``alpha2``); default the paper's.
        preview_s: how far ahead the reference is read [s]; default ``latency_s`` plus half
            a servo period.
        ff1: the velocity feedforward's gain (1: the model's inverse).
        ff2: the acceleration feedforward's gain (1: the model's inverse).
        drive: the drive's command-to-move curve (a ``StepFeedModel``, what ``drive-curve``
            measures): the velocity term is then the command whose cycle moves v x
            ``cycle_s``; None: ``alpha2 * v``.
        period_s: the servo period [s] (default the controller's, else 5 ms).
        latency_s: the command's latency [s] (for the default preview).
        cycle_s: the drive's cycle [s] (default the servo period).
        output_limit: bound of |u| (default the controller's own, if any).
    """

    def __init__(self, controller, model=None, preview_s: float | None = None, *,
                 ff1: float = 1.0, ff2: float = 1.0, drive=None, period_s: float | None = None,
                 latency_s: float = 0.0, cycle_s: float | None = None,
                 output_limit: float | None = None) -> None:
        self.base = controller
        model = Eq10() if model is None else model
        self.model = Eq10(float(model.alpha1), float(model.alpha2))
        self.period_s = _number("period_s", period_s or getattr(controller, "period_s", 0.005),
                                lower=0.0)
        if self.period_s <= 0:
            raise ValueError("period_s must be positive")
        self.latency_s = _number("latency_s", latency_s, lower=0.0)
        self.preview_s = (self.latency_s + self.period_s / 2 if preview_s is None
                          else _number("preview_s", preview_s))
        self.ff1 = _number("ff1", ff1, lower=0.0)
        self.ff2 = _number("ff2", ff2, lower=0.0)
        self.drive = drive
        self.cycle_s = _number("cycle_s", cycle_s or self.period_s, lower=0.0)
        limit = output_limit if output_limit is not None else getattr(controller,
                                                                      "output_limit", None)
        self.output_limit = None if limit is None else _number("output_limit", limit, lower=0.0)
        self._ahead = None
        half = self.period_s / 2
        self._offsets = self.preview_s + np.array([-2 * half, -half, 0.0, half, 2 * half])
        self.reset()

    # -- what the servo loop hands over -------------------------------------------------------
    def set_reference_ahead(self, reference_ahead) -> None:
        """The axis's reference as a function of time [s -> um] (arrays in, arrays out)."""
        self._ahead = reference_ahead

    def reset(self) -> None:
        self.base.reset()
        self.k = 0
        self._seen = []
        self.last_feedforward = 0.0

    def velocity_command(self, v_um_s: float) -> float:
        """The command that makes the velocity ``v_um_s`` [um/s]: eq. 10's ``alpha2 v``, or
        through the drive's curve (the command whose cycle moves ``v x cycle_s``)."""
        if self.drive is None:
            return self.model.alpha2 * v_um_s
        move = v_um_s * self.cycle_s
        d = self.drive
        return d.command_for(move / (d.command_gain_um * d.target_gain))

    def feedforward(self, t_s: float, reference_um: float) -> float:
        """The feedforward command at sample time ``t_s`` (before the gains' sum is bounded)."""
        T = self.period_s
        if self._ahead is not None:
            r = np.asarray(self._ahead(t_s + self._offsets), dtype=float)
            v = (r[3] - r[1]) / T
            a = (r[4] - 2 * r[2] + r[0]) / (T * T)
        else:  # no preview: the references seen so far, differenced backwards
            seen = self._seen
            seen.append(reference_um)
            if len(seen) > 3:
                del seen[0]
            v = (seen[-1] - seen[-2]) / T if len(seen) > 1 else 0.0
            a = (seen[-1] - 2 * seen[-2] + seen[-3]) / (T * T) if len(seen) > 2 else 0.0
        u = 0.0
        if self.ff1 and v:
            u += self.ff1 * self.velocity_command(v)
        if self.ff2 and a:
            u += self.ff2 * self.model.alpha1 * a
        return u

    def update(self, reference_um: float, measured_um: float) -> float:
        ff = self.feedforward(self.k * self.period_s, reference_um)
        self.k += 1
        self.last_feedforward = ff
        u = self.base.update(reference_um, measured_um) + ff
        lim = self.output_limit
        if lim is not None and abs(u) > lim:
            u = math.copysign(lim, u)
        return u

    def tf(self):
        """The feedback path's transfer function (the feedforward adds no pole)."""
        return self.base.tf()

    def __repr__(self) -> str:
        via = "the drive's curve" if self.drive is not None else "alpha2"
        return (f"Feedforward({self.base!r}, ff1={self.ff1:g}, ff2={self.ff2:g}, "
                f"preview_s={self.preview_s:g}, alpha1={self.model.alpha1:g}, "
                f"alpha2={self.model.alpha2:g}, velocity through {via})")
