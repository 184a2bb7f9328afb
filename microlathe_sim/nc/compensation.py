"""Nose-radius compensation (G41/G42, G41.1/G42.1) as LinuxCNC does it on a lathe.

The programmed path is the part's contour; the nose's centre runs at the nose radius r to the
left (G41) or right (G42) of the direction of travel, seen from +Y (LinuxCNC's sense in the XZ
plane, whose first axis is Z). This is LinuxCNC's own algorithm, move by move (interp_convert.cc
``convert_straight_comp1``/``comp2``, ``convert_arc_comp1``/``comp2``; interp_queue.cc
``move_endpoint_and_flush``), so that the path agrees with its canonical output:

* The entry (the first move after G41/G42) runs from where the tool stands to the end point
  offset by r perpendicular to that move (an arc entry: the arc through the tool's point and the
  offset end, with a straight move first that takes the control point there).
* Each later move ends offset by r at its end (a line perpendicular to itself, an arc along its
  radius: its radius changed by r, its centre kept). At a convex corner (the turn more than
  TOLERANCE_CONCAVE_CORNER, 0.05 rad) an arc of radius r about the corner joins the two (a
  straight traverse for a G0); at a concave one the moves waiting in the queue (the previous
  one) have their end moved back to where the new move's offset starts (line-line: along the
  previous offset by r/tan(half the corner); line-arc, arc-line, arc-arc: the offsets'
  intersection); a move cut back past its start is refused ("cannot be reached by the tool
  without gouging").
* G40 (or the program's end) flushes the queue as it stands; the move after G40 runs from the
  last offset point to its programmed end.

The control point is the nose centre shifted by the tool's orientation (interp_queue.cc,
latheorigin_x/_z): orientations 1, 2 and 6 shift X by -r, 3, 4 and 8 by +r; 2, 3 and 7 shift Z
by -r, 1, 4 and 5 by +r; 0 and 9 not. As in LinuxCNC, the point where the tool stands when the
compensation starts is taken as the nose centre's.

Coordinates: machine coordinates [um] (x radius, z), the arcs' angles in the (z, x) plane as in
:class:`~microlathe_sim.nc.path.Segment`. Inside, points are (z, x): LinuxCNC's (first, second)
axes of the XZ plane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from microlathe_sim.nc.path import Segment

SHIFT_X = {1: -1, 2: -1, 6: -1, 3: 1, 4: 1, 8: 1}
SHIFT_Z = {2: -1, 3: -1, 7: -1, 1: 1, 4: 1, 5: 1}
SMALL = 0.05
"""LinuxCNC's TOLERANCE_CONCAVE_CORNER [rad]: the angle below which a corner is no corner."""
EQUAL = 1e-4
"""LinuxCNC's TOLERANCE_EQUAL: an arc entry whose geometry degenerates below it is refused."""
GOUGE = "cannot be reached by the tool without gouging (LinuxCNC refuses it too)"


class CompensationError(ValueError):
    """The compensated path cannot be made (the message says why; the caller adds the line)."""

    def __init__(self, index: int, message: str):
        super().__init__(message)
        self.index = index


def orientation_shift(orientation: int, r: float) -> np.ndarray:
    """The control point minus the nose centre (x, z) [um]."""
    return r * np.array([SHIFT_X.get(orientation, 0), SHIFT_Z.get(orientation, 0)], float)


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


def compensate(moves: list[Segment], start: np.ndarray, side: str, r: float, orientation: int,
               exit_to: Segment | None, *, extra: float = 0.0) -> list[Segment]:
    """The control point's path for ``moves`` (the entry first) under G41 (``side`` "left")
    or G42 ("right") with nose radius r [um], from the tool's point ``start``; ``exit_to``,
    the move after G40 (a line), or None if the program ends with the compensation on.
    ``extra``: a further distance to keep off the contour (a G70 pass's), added to r."""
    start = np.asarray(start, float)
    if r + extra <= 0:  # LinuxCNC compensates nothing with a radius of 0
        out = [_copy(s) for s in moves]
    else:
        comp = _Comp(side == "left", r + extra, orientation, _zx(start))
        for i, seg in enumerate(moves):
            comp.move(seg, i)
        comp.flush_at_current()
        out = comp.segments(start, orientation_shift(orientation, r))
    if exit_to is not None:
        begin = out[-1].end.copy() if out else start.copy()
        out.append(Segment("line", begin, exit_to.end.copy(), exit_to.feed_um_s, exit_to.line,
                           rapid=exit_to.rapid, col=exit_to.col))
    return out


def _copy(s: Segment) -> Segment:
    if s.kind == "arc":
        out = arc_segment(s.start, s.end, s.centre, s.sweep > 0, s.feed_um_s, s.line,
                          rapid=s.rapid)
        out.sweep, out.col = s.sweep, s.col
        return out
    return Segment(s.kind, s.start.copy(), s.end.copy(), s.feed_um_s, s.line, rapid=s.rapid,
                   col=s.col)


def _zx(p) -> np.ndarray:
    """(x, z) to LinuxCNC's (first, second) axes of the XZ plane, (z, x); its own inverse."""
    return np.array([p[1], p[0]], float)


def _ang(v) -> float:
    return math.atan2(v[1], v[0])


def _dir(a: float) -> np.ndarray:
    return np.array([math.cos(a), math.sin(a)])


def find_turn(p1, centre, turn: int, p2) -> float:
    """LinuxCNC's find_turn: the signed angle [rad] an arc of ``turn`` turns (> 0 CCW) sweeps
    from p1 to p2 about centre."""
    if turn == 0:
        return 0.0
    a = _ang(p1 - centre)
    b = _ang(p2 - centre)
    if turn > 0:
        if b <= a:
            b += 2 * math.pi
        return b - a + (turn - 1) * 2 * math.pi
    if a <= b:
        a += 2 * math.pi
    return b - a + (turn + 1) * 2 * math.pi


@dataclass
class _Queued:
    """A move waiting in LinuxCNC's queue (its end may still move): a line with the direction
    it was given, or an arc with its centre, turns and programmed sweep."""

    kind: str  # "line" or "arc"
    end: np.ndarray
    seg: Segment  # the programmed move (feed, line, rapid, col)
    index: int
    direction: np.ndarray | None = None
    centre: np.ndarray | None = None
    turn: int = 0
    original_turns: float = 0.0
    rapid: bool = False


class _Comp:
    """LinuxCNC's compensation state: the nose's point (``cur``), the programmed point
    (``prog``), the queue, its ``endpoint`` (where the queued moves start) and what has been
    issued (``done``); all points (z, x) [um]."""

    def __init__(self, left: bool, r: float, orientation: int, start: np.ndarray):
        self.left, self.r, self.orientation = left, r, orientation
        self.cur = start.copy()
        self.prog = start.copy()
        self.first = True
        self.queue: list[_Queued] = []
        self.endpoint = start.copy()
        self.endpoint_valid = False
        self.done: list[_Queued] = []

    # -- the queue (interp_queue.cc)

    def dequeue(self) -> None:
        self.endpoint_valid = False
        self.done += self.queue
        self.queue = []

    def set_endpoint(self, p: np.ndarray) -> None:
        self.endpoint = p.copy()
        self.endpoint_valid = True

    def move_endpoint_and_flush(self, p: np.ndarray, index: int) -> None:
        """Every queued move's end moved to p (refused where a move would run backwards or an
        arc sweep further than programmed), then issued."""
        if not self.queue:
            return
        for q in self.queue:
            if q.kind == "arc":
                l2 = find_turn(self.endpoint, q.centre, q.turn, p)
                if q.original_turns and self.endpoint_valid and \
                        abs(l2) > abs(q.original_turns) + 0.001:
                    raise CompensationError(index, f"an arc move in a concave corner {GOUGE}")
            elif self.endpoint_valid and float(q.direction @ (p - self.endpoint)) < 0:
                kind = "straight traverse" if q.rapid else "straight feed"
                raise CompensationError(index, f"a {kind} in a concave corner {GOUGE}")
            q.end = p.copy()
        self.dequeue()
        self.set_endpoint(p)

    def enqueue_line(self, seg: Segment, index: int, direction, end, rapid=None) -> None:
        self.queue.append(_Queued("line", np.asarray(end, float).copy(), seg, index,
                                  direction=np.asarray(direction, float),
                                  rapid=seg.rapid if rapid is None else rapid))

    def enqueue_arc(self, seg: Segment, index: int, *, turns: float, end, centre,
                    turn: int) -> None:
        self.queue.append(_Queued("arc", np.asarray(end, float).copy(), seg, index,
                                  centre=np.asarray(centre, float).copy(), turn=turn,
                                  original_turns=turns))

    def front(self) -> _Queued | None:
        """The first queued move (LinuxCNC's qc().front())."""
        return self.queue[0] if self.queue else None

    def front_is_arc(self) -> bool:
        q = self.front()
        return q is not None and q.kind == "arc"

    def inside(self, turn: int) -> bool:
        """TOOL_INSIDE_ARC: the nose on the arc's inside (G41 on a CCW arc, G42 on a CW)."""
        return (self.left and turn > 0) or (not self.left and turn < 0)

    def flush_at_current(self) -> None:
        """G40 or the program's end: the queue issued as it stands."""
        if not self.first:
            self.move_endpoint_and_flush(self.cur, self.queue[0].index if self.queue else 0)
            self.dequeue()

    # -- the moves (interp_convert.cc)

    def move(self, seg: Segment, index: int) -> None:
        p = _zx(seg.end)
        if seg.kind == "arc":
            centre = _zx(seg.centre)
            turn = (1 if seg.sweep > 0 else -1) * max(
                1, math.ceil(abs(seg.sweep) / (2 * math.pi) - 1e-9))
            if self.first:
                self.arc_comp1(seg, index, p, centre, turn)
            else:
                self.arc_comp2(seg, index, p, centre, turn)
        elif self.first:
            self.straight_comp1(seg, index, p)
        else:
            self.straight_comp2(seg, index, p)

    def straight_comp1(self, seg: Segment, index: int, p: np.ndarray) -> None:
        c = self.cur
        dist = float(np.linalg.norm(p - c))
        if dist <= self.r:
            raise CompensationError(index, f"the entry move ({dist / 1000:g} mm) is not "
                                           f"longer than the nose radius ({self.r / 1000:g} "
                                           "mm)")
        alpha = _ang(p - c) + (math.pi / 2 if self.left else -math.pi / 2)
        end = p + self.r * _dir(alpha)
        self.set_endpoint(c)
        self.enqueue_line(seg, index, _dir(alpha), end)
        self.first = False
        self.cur, self.prog = end, p.copy()

    def straight_comp2(self, seg: Segment, index: int, p: np.ndarray) -> None:
        c, op, r = self.cur.copy(), self.prog.copy(), self.r
        if p[0] == op[0] and p[1] == op[1]:  # no motion in the plane
            self.enqueue_line(seg, index, p - op, c)
            self.prog = p.copy()
            return
        theta, alpha, beta, gamma = self.line_turn(_ang(c - op), _ang(p - op))
        if self.line_concave(beta):
            self.line_concave_join(index, p, beta, theta + gamma)
        elif beta > SMALL:  # a convex corner: round it
            self.line_convex_join(seg, index, op + r * _dir(alpha + gamma))
        else:  # no corner (in line, or tangent)
            self.dequeue()
            self.set_endpoint(c)
        end = p + r * _dir(alpha + gamma)
        self.enqueue_line(seg, index, p - op, end)
        self.cur, self.prog = end, p.copy()

    def line_turn(self, theta: float, alpha: float) -> tuple[float, float, float, float]:
        """convert_straight_comp2's angles: theta (from the programmed point to the nose),
        alpha (the new line's direction), beta (the turn less a quarter: < 0 concave) and
        gamma (the offset's quarter turn from the direction)."""
        if self.left:
            if theta < alpha:
                theta += 2 * math.pi
            return theta, alpha, theta - alpha - math.pi / 2, math.pi / 2
        if alpha < theta:
            alpha += 2 * math.pi
        return theta, alpha, alpha - theta - math.pi / 2, -math.pi / 2

    def line_concave(self, beta: float) -> bool:
        """A concave corner before a line; also the "h" shape (a line straight on from an arc
        the nose ran outside of, turning back): kept above and to the side, not looped
        round."""
        if beta < -SMALL or beta > math.pi + SMALL:
            return True
        q = self.front()
        return beta > math.pi - SMALL and self.front_is_arc() and self.inside(-q.turn)

    def line_concave_join(self, index: int, p, beta: float, back: float) -> None:
        """The queued move's end moved back to where the new line's offset starts: a line's
        along its offset (direction ``back``) by r / tan(half the corner), an arc's to where
        its offset meets the line's."""
        q = self.front()
        if q is not None and q.kind == "arc":
            self.move_endpoint_and_flush(self.arc_line_meet(q, p, self.prog, index), index)
            return
        halfcorner = (beta + math.pi) / 2
        if halfcorner == 0.0:
            raise CompensationError(index, "a zero degree inside corner")
        retreat = self.r / math.tan(halfcorner)
        self.move_endpoint_and_flush(self.cur + retreat * _dir(back), index)

    def line_convex_join(self, seg: Segment, index: int, mid: np.ndarray) -> None:
        """A convex corner before a line: an arc of r about the corner to ``mid`` (a G0: a
        straight traverse there, there is no arc traverse)."""
        self.move_endpoint_and_flush(self.cur, index)
        if seg.rapid:
            self.enqueue_line(seg, index, np.zeros(2), mid)
        else:
            self.enqueue_arc(seg, index, turns=0.0, end=mid, centre=self.prog,
                             turn=-1 if self.left else 1)
        self.dequeue()
        self.set_endpoint(mid)

    def arc_line_meet(self, prev: _Queued, p, op, index: int) -> np.ndarray:
        oldrad = float(np.linalg.norm(prev.centre - prev.end))
        base = _ang(p - op)
        theta = base + math.pi / 2 if prev.turn > 0 else base - math.pi / 2
        phi = _ang(prev.centre - op)
        inside = self.inside(prev.turn)
        uncomp = oldrad + self.r if inside else oldrad - self.r
        d = uncomp * math.cos(theta - phi)
        ratio = (d - self.r if inside else d + self.r) / oldrad
        if not -1.0 <= ratio <= 1.0:
            raise CompensationError(index, "an arc to straight motion makes a corner the "
                                           f"nose {GOUGE}")
        sign = -1 if inside else 1
        a = (sign if prev.turn > 0 else -sign) * math.acos(ratio) + theta + math.pi
        return prev.centre + oldrad * _dir(a)

    def arc_comp1(self, seg: Segment, index: int, p, centre, turn: int) -> None:
        c, r = self.cur.copy(), self.r
        if float(np.linalg.norm(p - c)) <= r:
            raise CompensationError(index, "the entry arc's chord is not longer than the "
                                           f"nose radius ({r / 1000:g} mm)")
        if self.inside(turn) and float(np.linalg.norm(centre - c)) <= r:
            raise CompensationError(index, f"the nose radius ({r / 1000:g} mm) is not smaller "
                                           "than the radius of the arc it runs inside")
        g = _ang(centre - p) if self.inside(turn) else _ang(p - centre)
        self.prog = p.copy()
        end = p + r * _dir(g)
        b_len = float(np.linalg.norm(c - end)) / 2
        ab = _ang(centre - end)
        a_ang = _ang(c - end) - ab
        if abs(math.cos(a_ang)) < EQUAL:
            raise CompensationError(index, f"the nose radius ({r / 1000:g} mm) is not smaller "
                                           "than the entry arc's radius")
        new_centre = end + b_len / math.cos(a_ang) * _dir(ab)
        if self.orientation not in (0, 9):  # the control point taken onto the nose's circle
            self.enqueue_line(seg, index, np.zeros(2), c, rapid=False)
            self.set_endpoint(c)
        self.enqueue_arc(seg, index, turns=find_turn(c, new_centre, turn, end), end=end,
                         centre=new_centre, turn=turn)
        self.first = False
        self.cur = end

    def arc_comp2(self, seg: Segment, index: int, p, centre, turn: int) -> None:
        op, r = self.prog.copy(), self.r
        arc_r = float(np.linalg.norm(centre - p))
        theta = _ang(self.cur - op) + (-math.pi / 2 if self.left else math.pi / 2)
        delta = _ang(centre - op)
        beta = self.arc_turn(theta, delta, turn)
        inside = self.inside(turn)
        if inside and arc_r <= r:
            raise CompensationError(index, f"the nose radius ({r / 1000:g} mm) is not "
                                           f"smaller than the arc's radius "
                                           f"({arc_r / 1000:g} mm) it runs inside")
        g = _ang(centre - p) if inside else _ang(p - centre)
        if beta < -SMALL or beta > math.pi + SMALL or (abs(beta - math.pi) < SMALL
                                                       and not inside):
            arc = (centre, turn, arc_r)
            if self.front_is_arc():
                self.arc_arc_join(index, arc)
            else:
                self.line_arc_join(index, arc, beta=beta, theta=theta)
        elif beta > SMALL:  # convex: an arc of r round the corner first
            mid = op + r * _dir(delta if inside else delta + math.pi)
            self.dequeue()
            self.enqueue_arc(seg, index, turns=0.0, end=mid, centre=op,
                             turn=-1 if self.left else 1)
            self.dequeue()
            self.set_endpoint(mid)
        else:  # tangent
            self.dequeue()
            self.set_endpoint(self.cur)
        new_end = p + r * _dir(g)
        self.enqueue_arc(seg, index, turns=find_turn(op, centre, turn, p), end=new_end,
                         centre=centre, turn=turn)
        self.prog, self.cur = p.copy(), new_end

    def arc_turn(self, theta: float, delta: float, turn: int) -> float:
        """convert_arc_comp2's beta: the turn from the last move onto the arc's start (its
        tangent a quarter turn from ``delta``, the direction to its centre), between -90 and
        270 degrees."""
        alpha = delta - math.pi / 2 if turn > 0 else delta + math.pi / 2
        beta = theta - alpha if self.left else alpha - theta
        if beta > 1.5 * math.pi:
            return beta - 2 * math.pi
        if beta < -math.pi / 2:
            return beta + 2 * math.pi
        return beta

    def line_arc_join(self, index: int, arc: tuple, *, beta: float, theta: float) -> None:
        """A concave corner from a line onto an arc (``arc``: centre, turn, radius): the
        line's end moved to where its offset meets the arc's."""
        centre, turn, arc_r = arc
        r = self.r
        cy = arc_r * math.sin(beta - math.pi / 2)
        inside = self.inside(turn)
        dist = arc_r - r if inside else arc_r + r
        ratio = (cy + r if inside else cy - r) / dist
        if not -1.0 <= ratio <= 1.0:
            raise CompensationError(index, f"an arc move in a concave corner {GOUGE}")
        step = math.asin(ratio) if turn > 0 else -math.asin(ratio)
        a = theta + step if inside else theta + math.pi - step
        self.move_endpoint_and_flush(centre + dist * _dir(a), index)

    def arc_arc_join(self, index: int, arc: tuple) -> None:
        """A concave corner from an arc onto an arc: the first's end moved to where the two
        offsets meet."""
        centre, turn, arc_r = arc
        front = self.front()
        oldrad = float(np.linalg.norm(front.centre - front.end))
        newrad = arc_r - self.r if self.inside(turn) else arc_r + self.r
        cc = float(np.linalg.norm(front.centre - centre))
        if oldrad == 0 or cc == 0:
            raise CompensationError(index, "an arc to arc motion with both arcs about the "
                                           "same centre")
        cos_a = (oldrad ** 2 + cc ** 2 - newrad ** 2) / (2 * oldrad * cc)
        if not -1.0 <= cos_a <= 1.0:
            raise CompensationError(index, f"an arc to arc motion makes a corner the nose "
                                           f"{GOUGE}")
        pull = math.acos(cos_a) if (turn > 0) == self.inside(front.turn) else -math.acos(cos_a)
        d = _ang(centre - front.centre) + pull
        self.move_endpoint_and_flush(front.centre + oldrad * _dir(d), index)

    # -- the issued moves as segments

    def segments(self, start: np.ndarray, shift: np.ndarray) -> list[Segment]:
        """The issued moves as the control point's segments (each from the last one's end,
        the first from the tool's point ``start``), moves of no length left out."""
        out: list[Segment] = []
        pos = start.copy()
        for q in self.done:
            end = _zx(q.end) + shift
            s = q.seg
            if q.kind == "arc":
                centre = _zx(q.centre) + shift
                seg = arc_segment(pos, end, centre, q.turn > 0, s.feed_um_s, s.line)
                if abs(q.turn) > 1:
                    seg.sweep += math.copysign((abs(q.turn) - 1) * 2 * math.pi, q.turn)
            else:
                seg = Segment("line", pos.copy(), end, s.feed_um_s, s.line, rapid=q.rapid)
            seg.col = s.col
            if q.kind == "line" and seg.length <= 1e-9:
                continue
            out.append(seg)
            pos = end
        return out
