"""The lathe's canned cycles over the typed state: G70 (finishing), G71/G72 (roughing along Z
or X, their .1 and .2 pocket variants, and G71's older numbered-lines form) of a profile, and
G76 (threading). :class:`Cycle` reads the cycle's words and returns its moves; the geometry
(layers, offsets, thread passes) is :mod:`microlathe_sim.nc.cycles`'s.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from microlathe_sim.nc import compensation, cycles
from microlathe_sim.nc.language import err as _err
from microlathe_sim.nc.modal import ModalState
from microlathe_sim.nc.moves import Line, arc, feed_um_s
from microlathe_sim.nc.path import Segment

CYCLES = ("G70", "G71", "G71.1", "G71.2", "G72", "G72.1", "G72.2", "G76")
"""Canned cycles: executed once on their line."""


class Cycle:
    """One canned cycle's line: ``moves()`` is a list of (kind, target): ``rapid``, ``feed``,
    ``sync``/``taper`` (G76) with a machine target, or ``seg`` with a ready segment (an arc of
    the profile, a compensated G70 pass)."""

    def __init__(self, code: str, col: int, line: Line, state: ModalState, reader):
        self.code, self.col, self.line, self.state, self.reader = code, col, line, state, reader
        self.vals = line.vals
        self.u = state.unit_um()
        self.pos = state.pos

    def moves(self) -> list:
        code, state = self.code, self.state
        if state.plane != "G18":
            raise self.err(f"{code} needs the XZ plane (G18)")
        comp = state.comp
        if comp is not None and code != "G70":
            raise self.err(f"{code} with nose radius compensation on (LinuxCNC allows it with "
                           "G70 only)")
        if comp is not None and comp.moves:
            raise self.err("G70 after compensated moves: give G40 and its exit first")
        self.offset = state.active_offset()
        if code == "G76":
            return self._g76()
        if code == "G71" and "P" in self.vals and "Q" in self.vals:
            return self._g71_numbered()
        return self._g7x()

    def err(self, msg: str, col: int | None = None):
        return self.line.err(self.col if col is None else col, msg)

    def num(self, k, default=None, *, positive=False, whole=False) -> float:
        """Word ``k``'s value (consumed), ``default`` if absent (None: required)."""
        if k not in self.vals:
            if default is None:
                raise self.err(f"{self.code} needs {k}")
            return default
        v, c = self.vals.pop(k)
        if positive and v <= 0:
            raise self.err(f"{self.code} {k} must be positive, got {v:g}", c)
        if whole and (v != int(v) or v < 0):
            raise self.err(f"{self.code} {k} must be a whole number >= 0, got {v:g}", c)
        return v

    def axis(self, k, i, current) -> float:
        """Axis word ``k`` (index ``i``) as a machine coordinate, ``current`` if absent."""
        if k not in self.vals:
            return current
        v = self.state.axis_um(k, self.vals.pop(k)[0], self.u)
        return current + v if self.state.distance == "G91" else v + self.offset[i]

    def _g76(self) -> list:
        """G76: the thread's passes along the current X to Z (cycles.thread_passes)."""
        pos, u = self.pos, self.u
        if "X" in self.vals:
            raise self.err("G76 takes no X: the drive line is the current X", self.vals["X"][1])
        taper = max(self.num("E", 0.0), 0.0) * u
        ends = int(self.num("L", 0.0, whole=True))
        if ends > 3:
            raise self.err(f"G76 L{ends}: 0 none, 1 entry, 2 exit, 3 both")
        pitch = self.num("P", positive=True) * u
        if "Z" not in self.vals:
            raise self.err("G76 needs Z (the end of the thread)")
        end_z = self.axis("Z", 1, pos[1])
        half = 0.5 if self.state.lathe == "G7" else 1.0  # I, J, K are diameters under G7
        i = self.num("I") * u * half
        j = self.num("J", positive=True) * u * half
        k = self.num("K", positive=True) * u * half
        if i == 0:
            raise self.err("G76 I must not be 0 (negative outside, positive inside)")
        if k <= j:
            raise self.err("G76 K (the full depth) must be greater than J")
        r, q = self.num("R", 1.0), self.num("Q", 0.0)
        h = int(self.num("H", 0.0, whole=True))
        if taper > 0.5 * abs(end_z - pos[1]):
            raise self.err("G76 E is more than half the thread's length")
        self.line.pitch_um = pitch
        self.line.taper_pitch_um = pitch * math.hypot(taper, k) / taper if taper > 0 else pitch
        try:
            passes = cycles.thread_passes(pos[0], pos[1], end_z, i, j, k, degression=r,
                                          q_deg=q, spring=h, taper=taper, ends=ends)
        except ValueError as e:
            raise self.err(str(e)) from None
        return [(kind, np.array(t)) for kind, t in passes]

    def _g7x(self) -> list:
        """G70, G71, G72 of the profile in subroutine Q, from the point X Z (default: here)."""
        code, pos, u = self.code, self.pos, self.u
        if code != "G70" and "P" in self.vals:
            raise self.err(f"{code} P: this older form is not read; LinuxCNC 2.9's is {code} "
                           "Q<subroutine> X Z D I R (and G71 P Q D F J L I K with the profile "
                           "between line numbers)", self.vals["P"][1])
        q = self.num("Q", whole=True)
        start = np.array([self.axis("X", 0, pos[0]), self.axis("Z", 1, pos[1])])
        d = self.num("D", 0.0) * u
        if d < 0:
            raise self.err(f"{code} D must be >= 0")
        self.line.feed_now = feed_um_s(self.line, self.col, code, self.state)
        profile = profile_moves(self.reader, str(int(q)), cycle=self, start=start)
        if not profile:
            raise self.err(f"{code}: the profile o{int(q)} has no move")
        if len(profile) < 2:
            raise self.err(f"{code}: the profile o{int(q)} has only its first move")
        span = max(float(np.ptp([s.end for s in profile], axis=0).max()), 1.0)
        moves: list = [("rapid", start.copy())]
        if code == "G70":
            moves += self._g70_passes(start, d, profile, span)
        else:
            moves += self._roughing(start, d, profile, span)
        return _expand(moves, self.line.lineno, self.line.feed_now)

    def _g70_passes(self, start, d, profile, span) -> list:
        """G70: P passes (default 1) from D to E (the last) off the profile."""
        e = self.num("E", 0.0) * self.u
        if e < 0:
            raise self.err("G70 E must be >= 0")
        passes = int(self.num("P", 1.0, whole=True)) or 1
        moves: list = []
        for n in range(passes, 0, -1):
            dist = (n - 1) * (d - e) / passes + e
            moves.append(("rapid", start.copy()))
            if self.state.comp is not None:  # LinuxCNC: the pass compensated, from the start
                moves += self._compensated_pass(start, profile, dist)
            elif dist <= 0:
                moves.append(("rapid", profile[0].end.copy()))
                moves += [("profile", s) for s in profile[1:]]
            else:
                moves += self._offset_pass(start, profile[1:], dist, span)
        return moves

    def _compensated_pass(self, start, profile, dist) -> list:
        comp, lineno, feed = self.state.comp, self.line.lineno, self.line.feed_now
        run = [Segment("line", start.copy(), profile[0].end.copy(),
                       self.state.limits.feed_limit_um_s, lineno, rapid=True)]
        run += [dataclasses.replace(s, feed_um_s=feed, line=lineno) for s in profile[1:]]
        try:
            done = compensation.compensate(run, start, comp.side, comp.r, comp.orientation,
                                           None, extra=dist)
        except compensation.CompensationError as e:
            raise self.err(f"G70 under {comp.code}: {e}") from None
        return [("seg", s) for s in done] + [("rapid", start.copy())]

    def _offset_pass(self, start, body, dist, span) -> list:
        pts = _samples(body, span / 4000)
        side = 1.0 if start[0] >= pts[:, 0].max() - 1e-6 else -1.0
        if not cycles.monotonic(pts[:, 1], 1e-3 * self.u):
            raise self.err("G70 with D or E: the profile must run one way in Z for its offset "
                           "(not simulated otherwise)")
        poly = cycles.offset_polyline(pts[:, 0], pts[:, 1], side, dist, max(dist, span) / 2000)
        return [("rapid", poly[0])] + [("feed", p) for p in poly[1:]]

    def _roughing(self, start, d, profile, span) -> list:
        """G71/G72 (.1: no pockets, .2: pockets only): layers of I, the retract R, then the
        pass along the profile offset by D (D0: the profile itself)."""
        code, u = self.code, self.u
        i = self.num("I", 1.0, positive=True) * u
        r = self.num("R", 0.5) * u
        if r < 0:
            raise self.err(f"{code} R (the retract) must be >= 0")
        swap = code.startswith("G72")  # G72 is G71 with X and Z exchanged
        a_i, b_i = (1, 0) if swap else (0, 1)
        a, b = self._roughing_samples(start, profile, min(i, d if d > 0 else i, span) / 8,
                                      swap)
        pockets = {"": "all", ".1": "none", ".2": "only"}[code[3:]]
        rough, poly = cycles.rough(a, b, (start[a_i], start[b_i]), i, d, r,
                                   step=min(i, span) / 8 if d == 0 else min(i, d, span) / 8,
                                   pockets=pockets)
        moves = [(kind, _unswap(pa, pb, swap)) for kind, (pa, pb) in rough]
        if d == 0 and pockets != "none":  # the pass along the profile itself, exactly
            moves.append(("rapid", profile[0].end.copy()))
            moves += [("profile", s) for s in profile[1:]]
        elif len(poly):  # the pass along the offset profile, from the start's side
            moves.append(("rapid", _unswap(poly[0][0], start[b_i], swap)))
            moves += [("feed", _unswap(pa, pb, swap)) for pa, pb in poly]
        return moves

    def _roughing_samples(self, start, profile, step, swap) -> tuple[np.ndarray, np.ndarray]:
        """The profile's samples (a across the layers, b along them), running away from the
        start; refused unless monotonic in b, with the start outside it in a."""
        code = self.code
        a_i, b_i = (1, 0) if swap else (0, 1)
        pts = _samples(profile[1:], step)
        a, b = pts[:, a_i], pts[:, b_i]
        if not cycles.monotonic(b, 1e-3 * self.u):
            raise self.err(f"{code}: the profile must run one way in {'X' if swap else 'Z'} "
                           "(LinuxCNC: not monotonic)")
        if not (start[a_i] >= a.max() - 1e-6 or start[a_i] <= a.min() + 1e-6):
            raise self.err(f"{code}: the start point's {'Z' if swap else 'X'} lies within the "
                           "profile's; start outside it")
        if abs(b[0] - start[b_i]) > abs(b[-1] - start[b_i]):  # run away from the start
            a, b = a[::-1], b[::-1]
        return a, b

    def _g71_numbered(self) -> list:
        """The older G71 form LinuxCNC's sample G71test1.ngc uses (interp_convert.cc before
        2.9, convert_lathe_roughing_cycle): ``G71 P<first N> Q<last N> D<depth> F J<X
        allowance> L<Z allowance> I<X> K<Z>``, the profile the lines N<P> to N<Q> after it.
        Roughing in layers of D from the current point to the profile shifted by (J, L) (J a
        diameter under G7), the retract 0.1, then a pass at (I, K) if given; the program goes
        on after N<Q>."""
        code, u, num = self.code, self.u, self.num
        first, last = num("P"), num("Q")
        depth = num("D", positive=True) * u
        half = 0.5 if self.state.lathe == "G7" else 1.0
        shift = (num("J", 0.0) * u * half, num("L", 0.0) * u)
        finish = (num("I", 0.0) * u * half, num("K", 0.0) * u)
        for k in ("R", "X", "Z"):
            self.vals.pop(k, None)  # R: read, not used (the retract is 0.1); the start: here
        self.line.feed_now = feed_um_s(self.line, self.col, code, self.state)
        blocks = self.reader.numbered_blocks(first, last, self.line.where, self.line.lineno,
                                             self.col)
        start = self.pos.copy()
        profile = profile_moves(self.reader, "", cycle=self, start=start, blocks=blocks)
        if len(profile) < 2:
            raise self.err(f"{code}: the profile N{first:g}-N{last:g} needs a move after its "
                           "first")
        pts = _samples(profile[1:], min(depth, 1000.0) / 8)
        if not cycles.monotonic(pts[:, 1], 1e-3 * u):
            raise self.err(f"{code}: the profile must run one way in Z")
        side = 1.0 if start[0] >= pts[:, 0].max() - 1e-6 else -1.0
        if not (start[0] >= pts[:, 0].max() - 1e-6 or start[0] <= pts[:, 0].min() + 1e-6):
            raise self.err(f"{code}: the start X must be the profile's largest or smallest "
                           "(LinuxCNC: start diameter is invalid)")
        return _numbered_moves(pts, start, side, depth=depth, shift=shift, finish=finish,
                               retract=0.1 * u)


def _numbered_moves(pts, start, side, *, depth, shift, finish, retract) -> list:
    """The older G71's moves: rough to the profile shifted by ``shift``, then (if not zero) a
    pass at ``finish``, then back to the start's X."""
    zside = 1.0 if start[1] >= pts[:, 1].max() - 1e-6 else -1.0

    def shifted(dx, dz):  # the profile moved off by the allowances, not past the start's X
        a = pts[:, 0] + side * dx
        a = np.minimum(a, start[0]) if side > 0 else np.maximum(a, start[0])
        b = pts[:, 1] + zside * dz
        return (a[::-1], b[::-1]) if abs(b[0] - start[1]) > abs(b[-1] - start[1]) else (a, b)

    step = min(depth, 1000.0) / 8
    a, b = shifted(*shift)
    rough, poly = cycles.rough(a, b, (start[0], start[1]), depth, 0.0, retract, step=step,
                               side=side)
    moves: list = [(kind, np.array(p)) for kind, p in rough]
    moves.append(("rapid", np.array([poly[0][0], start[1]])))
    moves += [("feed", np.array(p)) for p in poly]
    if finish[0] or finish[1]:  # the pre-finishing pass at (I, K)
        a2, b2 = shifted(*finish)
        _m, poly2 = cycles.rough(a2, b2, (start[0], start[1]), 1e12, 0.0, retract, step=step,
                                 side=side)
        moves.append(("rapid", start.copy()))
        moves.append(("rapid", np.array([poly2[0][0], start[1]])))
        moves += [("feed", np.array(p)) for p in poly2]
    moves.append(("rapid", np.array([start[0], moves[-1][1][1]])))
    return moves


def _unswap(pa: float, pb: float, swap: bool) -> np.ndarray:
    return np.array([pb, pa]) if swap else np.array([pa, pb])


def _expand(moves: list, lineno: int, feed: float) -> list:
    """Profile segments as moves: lines by their end points, arcs as themselves at the feed."""
    out = []
    for kind, m in moves:
        if kind == "seg":
            out.append((kind, m))
        elif kind != "profile":
            out.append((kind, np.asarray(m, float)))
        elif m.kind == "arc":
            out.append(("seg", dataclasses.replace(m, feed_um_s=feed, line=lineno)))
        else:
            out.append(("feed", m.end.copy()))
    return out


def _samples(segs: list[Segment], step: float) -> np.ndarray:
    pts = [segs[0].start[None, :]]
    for s in segs:
        n = max(int(math.ceil(s.length / max(step, 1e-6))), 1)
        pts.append(np.atleast_2d(s.point(np.linspace(0, s.length, n + 1)[1:])))
    return np.vstack(pts)


def profile_moves(reader, key: str, *, cycle: Cycle, start: np.ndarray,
                  blocks=None) -> list[Segment]:
    """The moves of a G7x profile subroutine ``key`` (or of ``blocks``) from the cycle's start
    point (machine coordinates): G0/G1/G2/G3 with X/Z (U/W incremental), I/K or R; G0 reads as
    G1; the distance, arc-centre and diameter modes are followed; everything else is ignored,
    as LinuxCNC does."""
    line, code = cycle.line, cycle.code
    st = cycle.state.snapshot().state  # the profile's own modes, from the cycle's
    offset = cycle.state.active_offset()
    mode = "G1"
    pos = start.copy()
    segs: list[Segment] = []
    corners: dict[int, tuple] = {}  # segment index -> its end's fillet (A) or chamfer (C)
    source = blocks if blocks is not None else reader.sub_blocks(key, line.where, line.lineno,
                                                                 cycle.col)
    for block in source:
        mode, vals, corner = _profile_words(block, mode, st, code, cycle.u)
        target = _profile_target(block, vals, st, pos, u=cycle.u, offset=offset)
        if target is None:
            continue
        if mode in ("G0", "G1"):
            segs.append(Segment("line", pos.copy(), target, 0.0, block.line))
        else:
            segs.append(arc(st, mode, pos, target, vals, at=(block.where, block.line),
                            u=cycle.u, feed=0.0, offset=offset))
        if corner:
            corners[len(segs) - 1] = corner
        pos = target
        cycle.state.publish_position(reader, pos)  # the profile reads #<_x>, #<_z> as it goes
    return _corners(segs, corners, code)


def _profile_words(block, mode: str, st: ModalState, code: str, u: float) -> tuple:
    """A profile block's motion mode, value words and corner (A/C); its modes set in ``st``."""
    vals = {}
    corner = None
    for letter, value, c in block.words:
        if letter == "G":
            g = f"G{round(value, 4):g}"
            if g in ("G0", "G1", "G2", "G3"):
                mode = g
            elif g in ("G90", "G91"):
                st.distance = g
            elif g in ("G90.1", "G91.1"):
                st.arc_distance = g
            elif g in ("G7", "G8"):
                st.lathe = g
        elif letter in ("A", "C"):
            if corner:
                raise _err(block.where, block.line, c, f"{code} profile: both A and C on a "
                                                       "corner")
            corner = (letter, value * u, block.where, block.line, c)
        elif letter in "XZUWIKR":
            vals[letter] = (value, c)
    return mode, vals, corner


def _profile_target(block, vals: dict, st: ModalState, pos: np.ndarray, *, u: float,
                    offset: np.ndarray) -> np.ndarray | None:
    """A profile block's end point (X/Z, or U/W incremental; consumed), None if it names no
    axis."""
    target = pos.copy()
    moved = False
    for k, kinc, i in (("X", "U", 0), ("Z", "W", 1)):
        if k in vals and kinc in vals:
            raise _err(block.where, block.line, vals[kinc][1], f"{k} and {kinc} on one line")
        if k in vals:
            v = st.axis_um(k, vals.pop(k)[0], u)
            target[i] = target[i] + v if st.distance == "G91" else v + offset[i]
            moved = True
        elif kinc in vals:
            target[i] += st.axis_um(kinc, vals.pop(kinc)[0], u)
            moved = True
    return target if moved else None


def _corners(segs: list[Segment], corners: dict, code: str) -> list[Segment]:
    """A G7x profile's corner fillets (A: radius) and chamfers (C: the distance cut off each
    side) between two straight moves, as LinuxCNC's interp_g7x reads them."""
    out: list[Segment] = []
    for k, seg in enumerate(segs):
        out.append(seg)
        if k in corners:
            _corner(segs, k, out, corners[k], code)
    return out


def _corner(segs: list[Segment], k: int, out: list[Segment], corner: tuple, code: str) -> None:
    """The corner at the end of ``segs[k]`` (``out[-1]``): both moves trimmed, the fillet or
    chamfer between them appended; ``segs[k + 1]`` replaced by its trimmed self."""
    letter, size, where, line, col = corner
    seg = segs[k]
    if k + 1 >= len(segs):
        raise _err(where, line, col, f"{code} profile: {letter} on the last move, no corner")
    nxt = segs[k + 1]
    if seg.length <= 1e-9 or nxt.length <= 1e-9:
        raise _err(where, line, col, f"{code} profile: {letter} at a move of no length")
    if seg.kind != "line" or nxt.kind != "line":
        raise _err(where, line, col, f"{code} profile: {letter} between arcs is not "
                                     "simulated yet (between straight moves only)")
    u1 = (seg.end - seg.start) / seg.length
    u2 = (nxt.end - nxt.start) / nxt.length
    turn = math.acos(float(np.clip(u1 @ u2, -1, 1)))
    if turn < 1e-9 or size <= 0:
        return
    cut = size * math.tan(turn / 2) if letter == "A" else size
    if cut >= seg.length - 1e-9 or cut >= nxt.length - 1e-9:
        raise _err(where, line, col, f"{code} profile: {letter}{size / 1000:g} does not fit "
                                     "the moves it joins")
    corner_pt = seg.end.copy()
    a_pt, b_pt = corner_pt - cut * u1, corner_pt + cut * u2
    out[-1] = Segment("line", seg.start.copy(), a_pt, seg.feed_um_s, seg.line)
    segs[k + 1] = Segment("line", b_pt, nxt.end.copy(), nxt.feed_um_s, nxt.line)
    if letter == "C":
        out.append(Segment("line", a_pt, b_pt.copy(), seg.feed_um_s, line))
    else:
        cross = u1[1] * u2[0] - u1[0] * u2[1]  # > 0: turning left in the (z, x) plane
        normal = np.array([u1[1], -u1[0]]) * (1 if cross > 0 else -1)  # towards the turn
        out.append(compensation.arc_segment(a_pt, b_pt, a_pt + size * normal, cross > 0,
                                            feed=seg.feed_um_s, line=line))
