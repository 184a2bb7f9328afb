"""NC part programs: the lathe dialect of RS274/NGC (as LinuxCNC reads it) to a servo reference.

The language (comments, ``#`` parameters, ``[ ]`` expressions, O-word subroutines and control
flow) is read by :mod:`microlathe_sim.nc.language`; the blocks are executed by
:mod:`microlathe_sim.nc.interpreter` (over :mod:`~microlathe_sim.nc.modal`'s typed state, the
cycles in :mod:`~microlathe_sim.nc.g7x`); this module is the entry (:func:`parse`,
:func:`load`). Supported, and nothing else (any other word is refused with its line and
column):

* motion ``G0`` (rapid), ``G1`` (line), ``G2``/``G3`` (arcs, centre ``I``/``K`` or radius ``R``;
  ``R`` < 0 asks for the arc longer than a half turn), ``G4 P<seconds>`` (dwell);
* planes ``G17`` (XY: no arcs possible, this lathe has no Y axis) and ``G18`` (XZ, the default);
* units ``G20`` (inch) / ``G21`` (mm, the default); distance ``G90`` (absolute, default) /
  ``G91`` (incremental); ``G7``/``G8`` diameter/radius mode for X; ``G90.1``/``G91.1``
  absolute/incremental arc centres;
* feed ``F`` with ``G94`` (units per minute, the default) or ``G95`` (units per revolution, from
  the programmed spindle speed); G94 and G95 clear F (even when already in force), as
  LinuxCNC's interpreter does;
* spindle ``S``, ``M3``/``M4``/``M5``, ``G97`` (rpm) and ``G96`` (constant surface speed, S in
  m/min under G21 or ft/min under G20, ``D`` the highest rpm; the radius is the distance from
  X0 of the coordinate system in force);
* ``G61``/``G61.1``/``G64`` (``P``, ``Q`` read; the planner stops exactly at corners);
  LinuxCNC's defaults ``G40``, ``G49``, ``G80``;
* work offsets ``G54``-``G59.3`` with ``G10 L2``/``L20 P0-P9``, ``G92``/``G92.1``/``G92.2``/
  ``G92.3`` and ``G53``; ``G28``/``G30`` (an optional intermediate point, then the position in
  ``#5161``/``#5163`` and ``#5181``/``#5183``, set by ``G28.1``/``G30.1``; both the start pose
  until set);
* tools from a LinuxCNC tool table (:mod:`microlathe_sim.nc.tools`; the default holds the
  diamond, ``T1``): ``T``, ``M6``, ``G43`` (``H``), ``G43.1`` (``X``/``Z``), ``G49``;
* ``M0``/``M1``/``M60`` and ``M7``/``M8``/``M9`` recorded as warnings (the simulation goes on);
  ``M2``/``M30`` end (what follows is not read), ``N`` line numbers, ``%`` delimiter lines.

F is read before a G20/G21 on its line (LinuxCNC's order of execution). Centre-format arcs
follow LinuxCNC's tolerance (radii within 0.0283 mm, 0.00283 in, and within 0.1 % of the
radius) and spiral to the programmed end point.

Coordinates, as LinuxCNC's lathes and ISO 841 have them: X is the radius (G8) or the diameter
(G7) from the spindle axis, +X away from it; Z along the spindle axis, Z0 at the workpiece's
face, -Z towards the chuck. Machine coordinates (``G53``) have the same directions and their
zero at the start pose. The default ``G54`` offset (``LATHE_ZERO_MM``) puts the spindle axis and
the face of the 2 mm pin at X0 Z0: the start pose is X1.005 Z0.1 (the tool 5 um off the pin's
surface, 0.1 mm beyond its face). :class:`Segment` coordinates are the slides' displacements
from the start pose in um, what the servo follows: +x moves the tool towards the spindle axis
(deeper), +z along the pin towards the chuck, so a slide displacement is minus the machine
coordinate. The slides' travel is +/- 2.5 mm (assumed: the paper does not give it); a program
that leaves it is refused before any motion. The travel, the feed limit, the spindle's highest
speed and the pulse are :class:`MachineLimits`' defaults (``limits=`` of :func:`parse`).

Motion: the path is followed at the programmed feed, clamped to the machine's 0.4 mm/s (with a
warning); ``G0`` moves at 0.4 mm/s. Speed changes are limited to 80 mm/s^2: a change of one full
step (2 um) per 5 ms cycle in one cycle, what the step-feed drive can do. The planner stops at
corners and runs through tangent junctions at speed (exact stop at a corner, like G61; no corner
blending). Arcs are interpolated exactly (points on the true circle). The reference reaches the
servo as a pulse train at the 0.1 um system resolution [paper]: each axis's reference is a whole
number of pulses.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from microlathe_sim.errors import decode_text
from microlathe_sim.nc.interpreter import Interpreter
from microlathe_sim.nc.language import ProgramError, Reader
from microlathe_sim.nc.path import Segment
from microlathe_sim.nc.program import (
    DEFAULT_LIMITS,
    LATHE_ZERO_MM,
    MachineLimits,
    Program,
    SpindleEvent,
    ToolChange,
    lathe_um,
    slides_um,
)
from microlathe_sim.nc.tools import load_table

TRAVEL_UM = DEFAULT_LIMITS.travel_um
FEED_LIMIT_UM_S = DEFAULT_LIMITS.feed_limit_um_s
PULSE_UM = DEFAULT_LIMITS.pulse_um
SPINDLE_MAX_RPM = DEFAULT_LIMITS.spindle_max_rpm
"""The default :class:`MachineLimits`' fields, under their former names."""

__all__ = ["FEED_LIMIT_UM_S", "LATHE_ZERO_MM", "PULSE_UM", "SPINDLE_MAX_RPM", "TRAVEL_UM",
           "MachineLimits", "Program", "ProgramError", "Segment", "SpindleEvent", "ToolChange",
           "lathe_um", "load", "parse", "slides_um"]


def parse(text: str, where: str = "program", *, scale: float = 1.0,
          problems: list[str] | None = None, tool_table=None,
          subroutine_path: list | None = None, g54_mm: tuple[float, float] | None = None,
          max_blocks: int | None = None, limits: MachineLimits | None = None,
          require_end: bool = False) -> Program:
    """Parse a program into tool-path segments (slide coordinates, um) and spindle events.

    ``tool_table``: a tool.tbl path, a dict of :class:`~microlathe_sim.nc.tools.Tool`, or None
    for the default table (the diamond); a table given is scaled with the program (its offsets
    and nose diameters), the default one is the machine's own and is not. ``subroutine_path``:
    folders searched for ``o<name> call`` (LinuxCNC's SUBROUTINE_PATH). ``g54_mm``: G54's
    machine position (X, Z) at the start of the program (LinuxCNC keeps it in its parameter
    file); default ``LATHE_ZERO_MM``. With ``problems`` (a list), a line in error is noted
    there and skipped, and the rest is read on (``microlathe check``); without it the first
    error is raised. ``limits``: the machine's travel, feed, spindle and pulse
    (:class:`MachineLimits`); None for the defaults (a run builds them from its machine:
    ``experiments.closed_loop.machine_limits``). ``require_end``: the text is a file, which
    must end with M2/M30 or (opened by ``%``) its closing ``%``, as LinuxCNC requires
    (:func:`load` sets it; a string of blocks, like LinuxCNC's MDI, needs no end)."""
    if not (math.isfinite(scale) and 1e-3 <= scale <= 1e3):
        raise ProgramError(f"--scale must be between 0.001 and 1000, got {scale!r}")
    tools = dict(tool_table) if isinstance(tool_table, dict) else load_table(tool_table)
    if tool_table is not None and scale != 1.0:  # a full-size program's table scales with it
        tools = {n: dataclasses.replace(t, x_mm=t.x_mm * scale, z_mm=t.z_mm * scale,
                                        diameter_mm=t.diameter_mm * scale)
                 for n, t in tools.items()}
    kwargs = {} if max_blocks is None else {"max_blocks": max_blocks}
    reader = Reader(text, where, subroutine_path=subroutine_path, problems=problems, **kwargs)
    g54_um = 1000.0 * np.asarray(LATHE_ZERO_MM if g54_mm is None else g54_mm, float)
    return Interpreter(reader, tools, where=where, scale=scale,
                       limits=DEFAULT_LIMITS if limits is None else limits, g54_um=g54_um,
                       problems=problems, require_end=require_end).run()


def load(path: str | Path, *, scale: float = 1.0, problems: list[str] | None = None,
         tool_table=None, subroutine_path: list | None = None,
         g54_mm: tuple[float, float] | None = None,
         limits: MachineLimits | None = None) -> Program:
    """:func:`parse` of the file at ``path``."""
    p = Path(path)
    if not p.is_file():
        raise ProgramError(f"program {p} does not exist")
    return parse(decode_text(p.read_bytes(), str(p), ProgramError), str(p), scale=scale,
                 problems=problems, tool_table=tool_table, subroutine_path=subroutine_path,
                 g54_mm=g54_mm, limits=limits, require_end=True)
