"""NC part programs: the lathe subset of RS274/NGC read into segments, then planned in time.

Holds ``language`` (comments, # parameters, expressions, O-word control flow: a stream of
blocks), ``parser`` (``parse``/``load``: a program's text to a :class:`Program`),
``interpreter`` (the blocks executed, one method a step of LinuxCNC's order of execution),
``modal`` (the typed modal state, its snapshot for error recovery), ``moves`` (a block's words,
straight moves, arcs, feeds), ``g7x`` (the canned cycles G70-G72 and G76 over the state),
``g7x_path`` (G70-G72's paths as LinuxCNC's interp_g7x.cc cuts them), ``cycles`` (G76's and the
older G71's geometry), ``drilling`` (G73, G81-G89's moves of a hole), ``canon`` (LinuxCNC's
canonical output read, and compared with a program's moves), ``compensation`` (G41/G42),
``tools`` (tool.tbl), ``path`` (``Segment``), ``program`` (what a program becomes:
:class:`Program`, its spindle events and tool changes, and :class:`MachineLimits`), ``planner``
(the program timed and sampled at the servo period as a 0.1 um pulse train, :class:`Motion`;
the contour error of a tool path) and ``check`` (``microlathe check``: interpret and plan, no
simulation). It is pure numerics: it may import only ``microlathe_sim.errors`` and numpy, never
the machine, the servo or the outputs.
"""

from microlathe_sim.nc.parser import (
    FEED_LIMIT_UM_S,
    LATHE_ZERO_MM,
    PULSE_UM,
    SPINDLE_MAX_RPM,
    TRAVEL_UM,
    MachineLimits,
    Program,
    ProgramError,
    Segment,
    SpindleEvent,
    ToolChange,
    lathe_um,
    load,
    parse,
    slides_um,
)
from microlathe_sim.nc.planner import MAX_DURATION_S, Motion, contour_error_um, plan

__all__ = ["FEED_LIMIT_UM_S", "LATHE_ZERO_MM", "MAX_DURATION_S", "PULSE_UM", "SPINDLE_MAX_RPM",
           "TRAVEL_UM", "MachineLimits", "Motion", "Program", "ProgramError", "Segment",
           "SpindleEvent", "ToolChange", "contour_error_um", "lathe_um", "load", "parse", "plan",
           "slides_um"]
