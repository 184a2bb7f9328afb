"""What a part program becomes: :class:`Program` (segments, spindle events, tool changes,
warnings) and the machine's limits it is read and planned against (:class:`MachineLimits`).

The start pose's place in the lathe's coordinates (``LATHE_ZERO_MM``) and the conversions
between slide displacements and the default G54's lathe coordinates live here too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from microlathe_sim.nc.path import Segment


@dataclass(frozen=True)
class MachineLimits:
    """What the machine can do, as the interpreter and the planner see it.

    A run builds them once from its machine (``nc`` may not import the machine):
    ``experiments.closed_loop.machine_limits`` reads the slide joints' range, each slide's
    speed as its drive makes it (a short open-loop run at the full command), the acceleration
    the servo reaches from it, the model's ``command_pulse_m`` and the motor's rated speed.
    The defaults are those of the shipped model (``tests/test_nc_limits.py`` checks them
    against it): ``parse``, ``load`` and ``plan`` take ``limits=None`` for them
    (``microlathe check``, which compiles no machine)."""

    travel_um: float = 2500.0
    """Each slide's travel either side of the start pose [um]; a program that leaves it is
    refused before any motion."""
    feed_limit_um_s: float = 380.0
    """The fastest feed every direction makes [um/s] (the slower slide's speed): the clamp of
    programmed feeds and of threads."""
    spindle_max_rpm: float = 15000.0
    """The spindle's highest speed [rpm]: S above it is clamped, G96's D is capped by it."""
    pulse_um: float = 0.1
    """The reference's resolution [um]: each axis's reference is a whole number of pulses."""
    axis_feed_um_s: tuple[float, float] = (419.0, 380.0)
    """Each slide's top speed (x, z) [um/s], to the um/s below what its drive makes at the
    full command: the planner keeps every move's share on each slide under it, and runs G0
    at the fastest both allow."""
    axis_accel_um_s2: tuple[float, float] = (83800.0, 76000.0)
    """Each slide's acceleration limit (x, z) [um/s^2]: its top speed reached in one servo
    period, what the step-feed drive can change its move per cycle by."""


DEFAULT_LIMITS = MachineLimits()

LATHE_ZERO_MM = (-1.005, -0.100)
"""The default G54 offset: the machine position (X, Z) [mm] of the spindle axis and the pin's
face, seen from the start pose (machine zero). The pin's radius is 1 mm and the tool starts
5 um off it and 0.1 mm beyond the face (model/README.md; a test checks it against the MJCF)."""


@dataclass
class SpindleEvent:
    line: int
    rpm: float  # signed: M4 negative, M5 zero (under G96: the speed at the line's radius)
    at_segment: int  # takes effect before this segment
    css_um_s: float = 0.0  # G96: the surface speed [um/s]; 0 under G97
    max_rpm: float = DEFAULT_LIMITS.spindle_max_rpm  # G96's D limit (and the spindle's own)
    axis_x_um: float = 0.0  # G96: the machine X [um] of X0, the radius's origin


@dataclass
class ToolChange:
    line: int
    tool: int
    description: str


@dataclass
class Program:
    path: str
    segments: list[Segment]
    spindle: list[SpindleEvent]
    warnings: list[str] = field(default_factory=list)
    end_line: int | None = None
    tool_changes: list[ToolChange] = field(default_factory=list)

    def bounds_um(self) -> tuple[np.ndarray, np.ndarray]:
        """The path's extent in slide coordinates [um] (the start pose included)."""
        pts = [np.zeros(2)]
        for s in self.segments:
            if s.kind == "arc":
                pts.append(s.point(np.linspace(0, s.length, 721)))
            else:
                pts.append(np.atleast_2d(s.end))
        allp = np.vstack([np.atleast_2d(p) for p in pts])
        return allp.min(axis=0), allp.max(axis=0)


def lathe_um(slide_um) -> np.ndarray:
    """Slide displacements (x, z) [um] as lathe coordinates of the default G54 [um]: X the
    radius from the spindle axis, Z from the pin's face (minus the slides', plus the offset)."""
    return -np.asarray(slide_um, dtype=float) - 1000.0 * np.asarray(LATHE_ZERO_MM)


def slides_um(lathe) -> np.ndarray:
    """Lathe coordinates of the default G54 (x radius, z) [um] as slide displacements [um]."""
    return -(np.asarray(lathe, dtype=float) + 1000.0 * np.asarray(LATHE_ZERO_MM))
