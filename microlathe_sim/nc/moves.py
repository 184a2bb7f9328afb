"""The moves a block makes: :class:`Line` (a block's words, read once), straight moves (rapid,
fed, spindle-synchronised), arcs (centre or radius format, LinuxCNC's tolerance) and feeds.

Everything here is in machine coordinates (lathe directions, um, the start pose 0); the
interpreter turns the program's segments into the slides' at its end.
"""

from __future__ import annotations

import math

import numpy as np

from microlathe_sim.nc.language import ProgramError
from microlathe_sim.nc.language import err as _err
from microlathe_sim.nc.modal import ModalState
from microlathe_sim.nc.path import Segment

ARC_TOL = {"G21": 2 * 0.01 * math.sqrt(2), "G20": 2 * 0.001 * math.sqrt(2)}
ARC_REL_TOL = 1e-3
"""LinuxCNC's centre-format arc check (interp_internal.hh: CENTER_ARC_RADIUS_TOLERANCE_MM and
_INCH, SPIRAL_RELATIVE_TOLERANCE): an error when the radii differ by more than 0.0283 mm
(0.00283 in) or by more than 0.1 % of the larger."""


class Line:
    """One block being executed: its words by kind, and what its steps leave for the later
    ones. ``vals`` holds the value words (letter -> (value, column)); a step that reads a word
    pops it, and the words left at the end are refused. (A plain class: the per-line values
    below are class defaults until a step sets them, which keeps a block's cost low.)"""

    col: int = 1  # where the line's move is named in errors
    units_before: str = "G21"  # F and S are read in the units before the line's G20/G21
    cycle: tuple[str, int] | None = None  # the line's canned cycle (code, column)
    offset: np.ndarray | None = None  # the move's program zero in machine coordinates
    pitch_um: float = 0.0  # G33/G76: the distance a revolution
    taper_pitch_um: float = 0.0  # G76's taper moves: the pitch along them
    feed_now: float = 0.0  # a cycle's feed [um/s]
    css_change: bool = False  # S's mode or G96's D changed on the line
    comp_word: tuple[str, int] | None = None  # the line's G40-G42
    spindle_change: str | None = None  # the line's M3/M4/M5
    axes_given: list[str] | tuple = ()  # X/Z left for the motion's move

    def __init__(self, where: str, lineno: int, depth: int, warnings: list[str]):
        self.where, self.lineno, self.depth, self.warnings = where, lineno, depth, warnings
        self.vals: dict[str, tuple[float, int]] = {}
        self.gcodes: list[tuple[str, int]] = []
        self.mcodes: list[tuple[str, int]] = []
        self.codes: set[str] = set()  # the G and M codes on the line

    def err(self, col: int, msg: str) -> ProgramError:
        return _err(self.where, self.lineno, col, msg)

    def has(self, code: str) -> bool:
        """Whether G or M code ``code`` is on the line."""
        return code in self.codes

    def col_of(self, code: str) -> int:
        return [c for g, c in self.gcodes if g == code][0]


def straight(kind: str, pos: np.ndarray, target: np.ndarray, line: Line, state: ModalState,
             col: int) -> Segment:
    """A straight move of a cycle or G33: rapid, fed at the cycle's feed, or synchronised to
    the spindle (``line.pitch_um`` a revolution at the programmed speed; ``taper`` along
    G76's taper at ``line.taper_pitch_um``)."""
    limit = state.limits.feed_limit_um_s
    if kind == "rapid":
        return Segment("line", pos.copy(), np.asarray(target, float).copy(), limit,
                       line.lineno, rapid=True)
    if kind == "feed":
        return Segment("line", pos.copy(), np.asarray(target, float).copy(), line.feed_now,
                       line.lineno)
    pitch = line.taper_pitch_um if kind == "taper" else line.pitch_um
    rpm = state.rpm_at(pos[0])
    if rpm <= 0:
        raise line.err(col, "spindle-synchronised motion (G33, G76) with the spindle stopped: "
                            "start it (M3/M4 with S) first")
    feed = pitch * rpm / 60.0
    if feed > limit * (1 + 1e-9):
        raise line.err(col, f"{pitch / 1000:g} mm a revolution at {rpm:g} rpm is "
                            f"{feed * 60 / 1000:.4g} mm/min, more than the machine's "
                            f"{limit * 60 / 1000:g} mm/min: a thread cannot be clamped; "
                            "lower S")
    return Segment("line", pos.copy(), np.asarray(target, float).copy(), feed, line.lineno,
                   sync_um_rev=pitch)


def feed_um_s(line: Line, col: int, motion: str, state: ModalState) -> float:
    """The move's feed [um/s]: F per minute (G94) or per revolution of the programmed spindle
    speed at the current point (G95), clamped to the machine's limit with a warning."""
    if state.feed is None:
        why = " (a change of feed mode clears it)" if state.feed_mode == "G95" else ""
        raise line.err(col, f"{motion} without a feed: give F first{why}")
    if state.feed_mode == "G95":
        rpm = state.rpm_at(state.pos[0])
        if rpm <= 0:
            raise line.err(col, f"{motion} under G95 (feed per revolution) with the spindle "
                                "stopped: start it (M3/M4 with S) first")
        feed = state.feed * rpm / 60.0
    else:
        feed = state.feed / 60.0
    limit = state.limits.feed_limit_um_s
    if feed > limit * (1 + 1e-9):
        line.warnings.append(f"{line.where}:{line.lineno}: feed {feed * 60 / 1000:g} mm/min "
                             f"above the machine's {limit * 60 / 1000:g} mm/min "
                             f"({limit / 1000:g} mm/s), clamped")
        feed = limit
    return feed


def arc(state: ModalState, motion: str, start: np.ndarray, end: np.ndarray, vals: dict, *,
        at: tuple[str, int], u: float, feed: float, offset: np.ndarray) -> Segment:
    """G2/G3 from ``start`` to ``end`` (machine coordinates) with I/K (centre) or R (radius)
    in ``vals``; ``at`` the (file, line) named in errors, ``u`` a unit's um, ``offset`` the
    program's zero in machine coordinates (G90.1's absolute centres)."""
    where, lineno = at
    col0 = min(c for _, c in vals.values())
    if state.plane != "G18":
        raise _err(where, lineno, col0, f"{motion} in the G17 (XY) plane: this lathe has no Y "
                                        "axis; select G18 (XZ)")
    cw = motion == "G2"
    # work in the (z, x) plane: u = z (first axis of G18), v = x
    s_uv = np.array([start[1], start[0]])
    e_uv = np.array([end[1], end[0]])
    if "R" in vals:
        centre, r = _radius_centre(vals, s_uv, e_uv, cw, at=at, u=u)
    else:
        centre, r = _centre(state, motion, vals, s_uv, e_uv, at=at, u=u, offset=offset)
    th0 = math.atan2(s_uv[1] - centre[1], s_uv[0] - centre[0])
    th1 = math.atan2(e_uv[1] - centre[1], e_uv[0] - centre[0])
    sweep = _sweep(th1 - th0, cw, bool(np.allclose(s_uv, e_uv, atol=1e-9)))
    # Segment.point uses z = zc + R cos(th), x = xc + R sin(th): th is the angle from +z to +x,
    # the same as atan2(v, u) above
    r_end = float(np.linalg.norm(e_uv - centre))
    seg = Segment("arc", start.copy(), end.copy(), feed, lineno,
                  centre=np.array([centre[1], centre[0]]), radius=r, theta0=th0, sweep=sweep,
                  radius_end=r_end if abs(r_end - r) > 1e-9 else None)
    # the arc ends at the programmed end point (a spiral when the radii differ)
    seg.end = end.copy()
    return seg


def _sweep(sweep: float, cw: bool, full: bool) -> float:
    """The arc's signed sweep from the angles' difference: clockwise negative, a full turn when
    it ends where it starts."""
    if cw:
        while sweep >= -1e-12:
            sweep -= 2 * math.pi
        if full:
            sweep = -2 * math.pi
    else:
        while sweep <= 1e-12:
            sweep += 2 * math.pi
        if full:
            sweep = 2 * math.pi
    if sweep < -2 * math.pi or sweep > 2 * math.pi:
        sweep = math.copysign(2 * math.pi, sweep)
    return sweep


def _radius_centre(vals: dict, s_uv: np.ndarray, e_uv: np.ndarray, cw: bool, *,
                   at: tuple[str, int], u: float) -> tuple[np.ndarray, float]:
    """The R format's centre (z, x) and radius: R < 0 asks for the arc longer than a half
    turn."""
    where, lineno = at
    if "I" in vals or "K" in vals:
        raise _err(where, lineno, vals["R"][1], "give either R or I/K, not both")
    r_signed = vals["R"][0] * u
    r = abs(r_signed)
    chord = e_uv - s_uv
    c = float(np.linalg.norm(chord))
    if c == 0:
        raise _err(where, lineno, vals["R"][1], "R form cannot make a full circle; use I/K")
    if c > 2 * r + 1e-9:
        raise _err(where, lineno, vals["R"][1],
                   f"R{vals['R'][0]:g} is smaller than half the distance to the end point")
    h = math.sqrt(max(r * r - c * c / 4, 0.0))
    mid = (s_uv + e_uv) / 2
    perp = np.array([-chord[1], chord[0]]) / c  # left of the chord (CCW side)
    # centre on the right of the chord for a short CW arc, left for a short CCW arc
    side = -1.0 if cw else 1.0
    if r_signed < 0:
        side = -side
    return mid + side * h * perp, r


def _centre(state: ModalState, motion: str, vals: dict, s_uv: np.ndarray, e_uv: np.ndarray, *,
            at: tuple[str, int], u: float, offset: np.ndarray) -> tuple[np.ndarray, float]:
    """The centre format's centre (z, x) and radius, within LinuxCNC's tolerance."""
    where, lineno = at
    col0 = min(c for _, c in vals.values())
    if "I" not in vals and "K" not in vals:
        raise _err(where, lineno, col0, f"{motion} needs I/K (centre) or R (radius)")
    i_off = vals["I"][0] * u if "I" in vals else 0.0
    k_off = vals["K"][0] * u if "K" in vals else 0.0
    if state.arc_distance == "G90.1":  # absolute centre: both words, as LinuxCNC
        missing = [w for w in "IK" if w not in vals]
        if missing:
            raise _err(where, lineno, col0, f"{motion} with G90.1 (absolute centre) needs "
                                            f"{' and '.join(missing)}")
        centre = np.array([k_off + offset[1], i_off + offset[0]])
    else:
        centre = s_uv + np.array([k_off, i_off])
    r = float(np.linalg.norm(s_uv - centre))
    r_end = float(np.linalg.norm(e_uv - centre))
    if r == 0 or r_end == 0:
        raise _err(where, lineno, col0, "arc of zero radius")
    # LinuxCNC's rule (interp_arc.cc, arc_data_ijk): an error when the radii differ by
    # more than its centre-arc tolerance (in the program's units) or by more than 0.1 %;
    # an accepted arc spirals to the programmed end
    tol = ARC_TOL[state.units]
    diff = abs(r - r_end)
    if diff > tol * u or diff > ARC_REL_TOL * max(r, r_end):
        unit = "in" if state.units == "G20" else "mm"
        raise _err(where, lineno, col0,
                   f"radius to the end ({r_end / u:.6g}) differs from the radius to the "
                   f"start ({r / u:.6g}) by more than LinuxCNC's tolerance ({tol:.5g} {unit} "
                   f"and {100 * ARC_REL_TOL:g} % of the radius)")
    return centre, r
