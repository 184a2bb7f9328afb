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

    The defaults are this simulator's assumptions for the paper's lathe: +/- 2.5 mm of travel
    from the start pose (the paper does not give it), 0.4 mm/s on each slide, a 15000 rpm
    spindle and the 0.1 um pulse of the system's resolution [paper]. ``parse``, ``load`` and
    ``plan`` take ``limits=None`` for these defaults (``microlathe check``, which compiles no
    machine). A run builds them from its machine's design (``nc`` may not import the machine):
    ``experiments.closed_loop.machine_limits`` reads the slide joints' range, the model's
    ``feed_limit_m_s`` and ``command_pulse_m`` and the motor's rated speed; for the shipped
    model they equal these defaults (``tests/test_nc_limits.py``)."""

    travel_um: float = 2500.0
    """Each slide's travel either side of the start pose [um]; a program that leaves it is
    refused before any motion."""
    feed_limit_um_s: float = 400.0
    """The fastest feed of each slide [um/s]: G0's speed, and the clamp of programmed feeds."""
    spindle_max_rpm: float = 15000.0
    """The spindle's highest speed [rpm]: S above it is clamped, G96's D is capped by it."""
    pulse_um: float = 0.1
    """The reference's resolution [um]: each axis's reference is a whole number of pulses."""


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
