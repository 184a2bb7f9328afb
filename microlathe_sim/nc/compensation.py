"""Nose-radius compensation (G41/G42, G41.1/G42.1) as LinuxCNC does it on a lathe.

The programmed path is the part's contour. The nose's centre runs at the nose radius r to the
left (G41) or right (G42) of the direction of travel, seen from +Y (LinuxCNC's sense in the XZ
plane): lines shift by r, arcs keep their centre with their radius changed by r. At a convex
corner the centre rounds the corner on an arc of radius r about it; at a concave one both
moves are cut back to where their offsets meet (refused where they do not: the tool would
gouge). The first move after G41/G42 is the entry: a straight line from the point where the
tool stands to the offset end of that move, longer than r. The move after G40 is the exit: a
straight line from the last offset point to its programmed end. The control point is the nose
centre shifted by the tool's orientation (interp_queue.cc, latheorigin_x/_z): orientations 1, 2
and 6 shift X by -r, 3, 4 and 8 by +r; 2, 3 and 7 shift Z by -r, 1, 4 and 5 by +r; 0 and 9 not.

Coordinates: machine coordinates [um] (x radius, z), the arcs' angles in the (z, x) plane as in
:class:`~microlathe_sim.nc.path.Segment`.
"""

from __future__ import annotations

import math

import numpy as np

from microlathe_sim.nc.path import Segment

SHIFT_X = {1: -1, 2: -1, 6: -1, 3: 1, 4: 1, 8: 1}
SHIFT_Z = {2: -1, 3: -1, 7: -1, 1: 1, 4: 1, 5: 1}


class CompensationError(ValueError):
    """The compensated path cannot be made (the message says why; the caller adds the line)."""

    def __init__(self, index: int, message: str):
        super().__init__(message)
        self.index = index


def orientation_shift(orientation: int, r: float) -> np.ndarray:
    """The control point minus the nose centre (x, z) [um]."""
    return r * np.array([SHIFT_X.get(orientation, 0), SHIFT_Z.get(orientation, 0)], float)


def _left(t: np.ndarray) -> np.ndarray:
    """The left normal of a direction (x, z), seen from +Y: in the (z, x) plane a quarter turn
    counter-clockwise, from +z towards +x."""
    tz, tx = t[1], t[0]
    return np.array([tz, -tx])


def arc_segment(start, end, centre, ccw: bool, feed: float, line: int, *, rapid=False) -> Segment:
    """An arc from start to end about centre (all (x, z)), counter-clockwise in the (z, x)
    plane (G3) or clockwise (G2), at most a full turn."""
    start, end, centre = (np.asarray(v, float) for v in (start, end, centre))
    th0 = math.atan2(start[0] - centre[0], start[1] - centre[1])
    th1 = math.atan2(end[0] - centre[0], end[1] - centre[1])
    sweep = th1 - th0
    if ccw:
        while sweep <= 1e-12:
            sweep += 2 * math.pi
    else:
        while sweep >= -1e-12:
            sweep -= 2 * math.pi
    r0 = float(np.linalg.norm(start - centre))
    r1 = float(np.linalg.norm(end - centre))
    return Segment("arc", start.copy(), end.copy(), feed, line, centre=centre.copy(), radius=r0,
                   theta0=th0, sweep=sweep, rapid=rapid,
                   radius_end=r1 if abs(r1 - r0) > 1e-9 else None)


def _tangent(seg: Segment, at_end: bool) -> np.ndarray:
    t = seg.tangent(at_end)
    return np.asarray(t, float)


def _offset(seg: Segment, d: float, index: int) -> Segment:
    """The segment offset by d along its left normal (d < 0: to the right)."""
    if seg.kind == "line":
        n = _left(_tangent(seg, False))
        return Segment("line", seg.start + d * n, seg.end + d * n, seg.feed_um_s, seg.line,
                       rapid=seg.rapid)
    ccw = seg.sweep > 0
    r_new = seg.radius - d if ccw else seg.radius + d  # left of a CCW arc is its inside
    if r_new <= 1e-9:
        raise CompensationError(index, f"the nose radius ({abs(d) / 1000:g} mm) is not smaller "
                                       f"than the arc's radius ({seg.radius / 1000:g} mm) it "
                                       "runs inside")
    c = seg.centre
    u0 = (seg.start - c) / np.linalg.norm(seg.start - c)
    u1 = (seg.end - c) / np.linalg.norm(seg.end - c)
    out = arc_segment(c + r_new * u0, c + r_new * u1, c, ccw, seg.feed_um_s, seg.line,
                      rapid=seg.rapid)
    out.sweep = seg.sweep  # keep full turns as programmed
    return out


def _intersections(a: Segment, b: Segment) -> list[np.ndarray]:
    """Points where the (infinite) line or (full) circle of a meets b's."""
    def circle(s):
        return s.centre, s.radius

    if a.kind == "line" and b.kind == "line":
        p, r = a.start, a.end - a.start
        q, s = b.start, b.end - b.start
        den = r[0] * s[1] - r[1] * s[0]
        if abs(den) < 1e-12:
            return []
        t = ((q[0] - p[0]) * s[1] - (q[1] - p[1]) * s[0]) / den
        return [p + t * r]
    if a.kind == "line" or b.kind == "line":
        ln, ar = (a, b) if a.kind == "line" else (b, a)
        c, rad = circle(ar)
        d = ln.end - ln.start
        f = ln.start - c
        aa, bb, cc = d @ d, 2 * f @ d, f @ f - rad * rad
        disc = bb * bb - 4 * aa * cc
        if disc < 0 or aa == 0:
            return []
        sq = math.sqrt(disc)
        return [ln.start + t * d for t in ((-bb - sq) / (2 * aa), (-bb + sq) / (2 * aa))]
    (c1, r1), (c2, r2) = circle(a), circle(b)
    dvec = c2 - c1
    dist = float(np.linalg.norm(dvec))
    if dist < 1e-12 or dist > r1 + r2 or dist < abs(r1 - r2):
        return []
    x = (dist * dist + r1 * r1 - r2 * r2) / (2 * dist)
    h = math.sqrt(max(r1 * r1 - x * x, 0.0))
    mid = c1 + x * dvec / dist
    perp = np.array([-dvec[1], dvec[0]]) / dist
    return [mid + h * perp, mid - h * perp]


def _trim(seg: Segment, start=None, end=None) -> Segment:
    start = seg.start if start is None else np.asarray(start, float)
    end = seg.end if end is None else np.asarray(end, float)
    if seg.kind == "line":
        return Segment("line", start.copy(), end.copy(), seg.feed_um_s, seg.line,
                       rapid=seg.rapid)
    return arc_segment(start, end, seg.centre, seg.sweep > 0, seg.feed_um_s, seg.line,
                       rapid=seg.rapid)


def compensate(moves: list[Segment], start: np.ndarray, side: str, r: float, orientation: int,
               exit_to: Segment | None, *, extra: float = 0.0) -> list[Segment]:
    """The control point's path for ``moves`` (the entry first) under G41 (``side`` "left")
    or G42 ("right") with nose radius r [um], from the tool's point ``start``; ``exit_to``,
    the move after G40 (a line), or None if the program ends with the compensation on.
    ``extra``: a further distance to keep off the contour (a G70 pass's), added to r."""
    d = (r + extra) if side == "left" else -(r + extra)
    shift = orientation_shift(orientation, r)
    index = [i for i, s in enumerate(moves) if s.length > 1e-9]  # moves of no length drop out
    moves = [moves[i] for i in index]
    if not moves:
        return [] if exit_to is None else [exit_to]
    try:
        off = [_offset(s, d, i) for i, s in enumerate(moves)]
    except CompensationError as e:
        raise CompensationError(index[e.index], str(e)) from None
    moves, index = _entry(moves, off, index, np.asarray(start, float) - shift, d)
    path: list[Segment] = [off[0]]
    for i in range(1, len(off)):
        _join(path, off[i], moves, i, d, index[i])
    path = [s for k, s in enumerate(path) if k == 0 or s.length > 1e-9]  # corners that fit
    return _control_path(path, start, shift, exit_to)


def _entry(moves: list[Segment], off: list[Segment], index: list[int], centre0: np.ndarray,
           d: float) -> tuple[list[Segment], list[int]]:
    """The entry move, ``off[0]`` replaced (a line) or preceded (an arc) by it: from the
    nose's centre ``centre0`` where the tool stands. Returns the moves and indices, the
    entry's included."""
    first = moves[0]
    if first.kind != "line":  # an arc entry: a straight line to the offset arc's start first
        lead = Segment("line", centre0, off[0].start, first.feed_um_s, first.line,
                       rapid=first.rapid)
        off.insert(0, lead)
        return [lead, *moves], [index[0], *index]
    # LinuxCNC's convert_straight_comp1: straight to the point where that line touches the
    # circle of the offset about the move's end; the corner logic then takes it round onto
    # the next move
    dist = float(np.linalg.norm(first.end - centre0))
    if dist <= abs(d) + 1e-9:
        raise CompensationError(index[0], f"the entry move ({dist / 1000:g} mm from the "
                                          "nose's centre) is not longer than the nose "
                                          f"radius ({abs(d) / 1000:g} mm)")
    u = (centre0 - first.end) / dist
    theta = math.acos(abs(d) / dist)
    perp = _left(u)
    travel_left = _left(-u)
    touch = [first.end + abs(d) * (math.cos(theta) * u + sg * math.sin(theta) * perp)
             for sg in (1.0, -1.0)]
    tangent = max(touch, key=lambda p: float((p - first.end) @ travel_left) * np.sign(d))
    off[0] = Segment("line", centre0, tangent, first.feed_um_s, first.line, rapid=first.rapid)
    return moves, index


def _join(path: list[Segment], nxt: Segment, moves: list[Segment], i: int, d: float,
          at: int) -> None:
    """``nxt`` (the offset of ``moves[i]``) onto ``path``: a convex corner rounded by an arc,
    a concave one cut back to the offsets' meeting point (``at``: the move named in errors)."""
    prev = path[-1]
    if np.allclose(prev.end, nxt.start, atol=1e-6):
        path.append(nxt)
        return
    t1 = _tangent(moves[i - 1], True) if i > 1 else _tangent(prev, True)
    t2 = _tangent(moves[i], False)
    cross = t1[1] * t2[0] - t1[0] * t2[1]  # > 0: the path turns left (z, x plane)
    corner = moves[i].start
    if cross * d < 0 or abs(cross) < 1e-12 and float(t1 @ t2) > 0:  # convex: round it
        path.append(arc_segment(prev.end, nxt.start, corner, cross > 0, nxt.feed_um_s,
                                nxt.line, rapid=nxt.rapid))
        path.append(nxt)
        return
    pts = _intersections(prev, nxt)
    if not pts:
        raise CompensationError(at, "a concave corner the nose cannot reach "
                                    "without gouging (LinuxCNC refuses it too)")
    meet = min(pts, key=lambda p: float(np.linalg.norm(p - corner)))
    # the cut-back must not reverse either move
    if prev.kind == "line" and float((meet - prev.start) @ (prev.end - prev.start)) < -1e-6:
        raise CompensationError(at, "a concave corner the nose cannot reach without "
                                    "gouging: the move before it is shorter than "
                                    "the cut-back")
    if nxt.kind == "line" and float((nxt.end - meet) @ (nxt.end - nxt.start)) < -1e-6:
        raise CompensationError(at, "a concave corner the nose cannot reach without "
                                    "gouging: the move after it is shorter than the "
                                    "cut-back")
    path[-1] = _trim(prev, end=meet)
    path.append(_trim(nxt, start=meet))


def _control_path(path: list[Segment], start: np.ndarray, shift: np.ndarray,
                  exit_to: Segment | None) -> list[Segment]:
    """The nose centre's path as the control point's (shifted by the orientation), from the
    tool's ``start``, with the exit move."""
    out = []
    for s in path:
        moved = _trim(s, start=s.start + shift, end=s.end + shift) if s.kind == "line" else \
            arc_segment(s.start + shift, s.end + shift, s.centre + shift, s.sweep > 0,
                        s.feed_um_s, s.line, rapid=s.rapid)
        out.append(moved)
    out[0] = Segment("line", np.asarray(start, float), out[0].end, out[0].feed_um_s,
                     out[0].line, rapid=out[0].rapid)
    if exit_to is not None:
        out.append(Segment("line", out[-1].end.copy(), exit_to.end.copy(), exit_to.feed_um_s,
                           exit_to.line, rapid=exit_to.rapid))
    return out
