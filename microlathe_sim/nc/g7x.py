"""The lathe's canned cycles over the typed state: G70 (finishing), G71/G72 (roughing along Z
or X, their .1 and .2 pocket variants, and G71's older numbered-lines form) of a profile, and
G76 (threading). :class:`Cycle` reads the cycle's words and returns its moves; the geometry
(layers, offsets, thread passes) is :mod:`microlathe_sim.nc.cycles`'s.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from microlathe_sim.nc import compensation, cycles, g7x_path
from microlathe_sim.nc.language import err as _err
from microlathe_sim.nc.modal import ModalState
from microlathe_sim.nc.moves import Line, arc, feed_um_s
from microlathe_sim.nc.path import Segment

LINUXCNC_G7X = "master"
"""Which LinuxCNC's G70-G72 this reads as: ``"master"`` (the default: interp_g7x.cc as it is
now, which its regression tests g71-endless-loop and g72-missing-iteration pin) or
``"2.9.0~pre1"`` (Debian's rs274 2.9.0~pre1+git20230208, installed as LinuxCNC's standalone
interpreter). They differ in two steps. A profile that ends off the start's X (G72: Z) is
closed back to it; master adds that closing move before the finishing allowance D (so it is
offset by D with the rest), the pre-release only after (rough(): a layer above the profile's
end runs to the end's X itself, D nearer than master's). G70 under G41/G42: master
suspends the compensation for the rapid to each pass's start, the pre-release compensates
the whole cycle as one path (:meth:`Cycle._pre1_compensated`)."""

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
        """G70, G71, G72 of the profile in subroutine Q, from the point X Z (default: here),
        as LinuxCNC's interp_g7x.cc cuts them (:mod:`microlathe_sim.nc.g7x_path`)."""
        code, pos = self.code, self.pos
        if code != "G70" and "P" in self.vals:
            raise self.err(f"{code} P: this older form is not read; LinuxCNC 2.9's is {code} "
                           "Q<subroutine> X Z D I R (and G71 P Q D F J L I K with the profile "
                           "between line numbers)", self.vals["P"][1])
        q = self.num("Q", whole=True)
        start = np.array([self.axis("X", 0, pos[0]), self.axis("Z", 1, pos[1])])
        words = {k: self.num(k, dflt) for k, dflt in
                 (("D", 0.0), ("E", 0.0), ("I", 1.0), ("R", 0.5), ("U", 0.0), ("W", 0.0))}
        passes = self.num("P", 1.0) if code == "G70" else 1.0
        if words["I"] <= 0:
            raise self.err(f"{code} I must be greater than zero (LinuxCNC: G7X error)")
        self.line.feed_now = feed_um_s(self.line, self.col, code, self.state)
        corners: dict = {}
        profile = profile_moves(self.reader, str(int(q)), cycle=self, start=start,
                                corners=corners)
        moves: list = [("rapid", start.copy())]
        if len(profile) < 2:  # LinuxCNC: nothing but the move to the start point
            self.line.warnings.append(f"{self.line.where}:{self.line.lineno}:{self.col}: "
                                      f"{code}: the profile o{int(q)} has no move after its "
                                      "first: only the move to the start point (LinuxCNC)")
            return moves
        prof = self._profile(profile, corners)
        at = self._program_point(start)
        try:
            if code == "G70":
                cut = g7x_path.g70(prof, at.imag, at.real,
                                   (words["D"], words["E"], max(int(passes), 1)), _mark_comp)
            else:
                cut = g7x_path.rough(prof, {"": 0, ".1": 1, ".2": 2}[code[3:]], at, words,
                                     code.startswith("G72"))
        except g7x_path.G7xBound as e:
            raise self.err(f"{code}: {e}: refused (a bound of this simulator)") from None
        except g7x_path.G7xError as e:
            raise self.err(f"{code}: {e} (LinuxCNC: G7X error)") from None
        if code == "G70" and self.state.comp is not None and LINUXCNC_G7X == "2.9.0~pre1":
            return self._pre1_compensated(cut, start, profile[-1].end)
        return moves + self._machine_moves(cut, start)

    def _program_point(self, m) -> complex:
        """A machine point (x, z) [um] as LinuxCNC's z + 1j x in program units."""
        return complex((m[1] - self.offset[1]) / self.u, (m[0] - self.offset[0]) / self.u)

    def _machine_point(self, p: complex) -> np.ndarray:
        return np.array([p.imag * self.u + self.offset[0], p.real * self.u + self.offset[1]])

    def _profile(self, profile: list[Segment], corners: dict) -> g7x_path.Profile:
        """The profile's moves in program units, with its corners (A, C) and, for G71/G72, the
        closing move LinuxCNC adds back to the start's X (Z for G72)."""
        segs = []
        for k, s in enumerate(profile):
            a, b = self._program_point(s.start), self._program_point(s.end)
            if s.kind == "arc":
                segs.append(g7x_path.Round(s.sweep > 0, a, self._program_point(s.centre), b))
            else:
                segs.append(g7x_path.Straight(a, b))
            if k in corners:
                letter, size = corners[k][:2]
                kind = g7x_path.Fillet if letter == "A" else g7x_path.Chamfer
                segs.append(kind(size / self.u, b))
        start, end = segs[0].s, segs[-1].e
        front, back = segs[0].e - segs[0].s, segs[-1].e - segs[-1].s
        if LINUXCNC_G7X == "2.9.0~pre1":
            return g7x_path.Profile(segs)  # closed after the allowance only (rough())
        if self.code.startswith("G71") and abs(back.real) > 0 \
                and front.imag * (start.imag - end.imag) < 0:
            segs.append(g7x_path.Straight(end, complex(end.real, start.imag)))
        if self.code.startswith("G72") and abs(back.imag) > 0 \
                and front.real * (start.real - end.real) < 0:
            segs.append(g7x_path.Straight(end, complex(start.real, end.imag)))
        return g7x_path.Profile(segs)

    def _machine_moves(self, cut: list, start: np.ndarray) -> list:
        """The cycle's moves in machine coordinates: lines by their end points, arcs as
        segments; under G41/G42 each G70 pass compensated from its start."""
        lineno, feed = self.line.lineno, self.line.feed_now
        moves: list = []
        run: list | None = None
        pos = start.copy()
        for m in cut:
            if m[0] == "comp-off":
                if run is not None:
                    moves += self._compensated(run)
                run = [] if self.state.comp is not None else None
                continue
            end = self._machine_point(m[-1])
            if m[0] == "arc":
                seg = compensation.arc_segment(pos, end, self._machine_point(m[2]), m[1],
                                               feed=feed, line=lineno)
            else:
                seg = Segment("line", pos.copy(), end, feed, lineno, rapid=m[0] == "rapid")
            if run is None:
                moves.append(("seg", seg) if m[0] == "arc" else (m[0], end))
            elif not run:  # the rapid to the pass's start, compensation off
                moves.append((m[0], end))
                run.append(seg)
            else:
                run.append(seg)
            pos = end
        if run is not None:
            moves += self._compensated(run)
        return moves

    def _compensated(self, run: list[Segment]) -> list:
        """One G70 pass under G41/G42: its moves after the rapid to its start, compensated
        from there (LinuxCNC draws the pass with the compensation on)."""
        comp, start = self.state.comp, run[0].end.copy()
        body = [dataclasses.replace(s, line=self.line.lineno) for s in run[1:]]
        if not body:
            return []
        body[0] = dataclasses.replace(body[0], rapid=True,
                                      feed_um_s=self.state.limits.feed_limit_um_s)
        try:
            done = compensation.compensate(body, start, comp.side, comp.r, comp.orientation,
                                           None)
        except compensation.CompensationError as e:
            raise self.err(f"G70 under {comp.code}: {e}") from None
        return [("seg", s) for s in done] + [("rapid", start)]

    def _pre1_compensated(self, cut: list, start: np.ndarray, profile_end: np.ndarray) -> list:
        """G70 under G41/G42 as rs274 2.9.0~pre1 cuts it (its do_g70 has no compensation
        switch): the move to the start point is the entry, drawn before the next move can
        move its end (rs274 reads the profile then); the rapid back to the start point after
        reading, of no length, goes to the nose at the profile's end (the position reading
        left); then every pass, and the rapid back to the start between them, compensated as
        one path."""
        comp, lineno, feed = self.state.comp, self.line.lineno, self.line.feed_now
        fast = self.state.limits.feed_limit_um_s
        body = [Segment("line", self.pos.copy(), start.copy(), fast, lineno, rapid=True)]
        pos = start.copy()
        for m in cut:
            if m[0] == "comp-off":
                continue
            end = self._machine_point(m[-1])
            if m[0] == "arc":
                body.append(compensation.arc_segment(pos, end, self._machine_point(m[2]), m[1],
                                                     feed=feed, line=lineno))
            else:
                body.append(Segment("line", pos.copy(), end, fast if m[0] == "rapid" else feed,
                                    lineno, rapid=m[0] == "rapid"))
            pos = end
        try:
            entry = compensation.compensate(body[:1], self.pos, comp.side, comp.r,
                                            comp.orientation, None)
            done = compensation.compensate(body, self.pos, comp.side, comp.r, comp.orientation,
                                           None)
        except compensation.CompensationError as e:
            raise self.err(f"G70 under {comp.code}: {e}") from None
        if not entry or not done:
            return [("seg", s) for s in done]
        at_end = profile_end + compensation.orientation_shift(comp.orientation, comp.r)
        moves = [("seg", entry[0]), ("rapid", at_end)]  # the control point, nose at the end
        rest = done[1:]
        if rest:  # the rapid to the first pass's start (a line), from the profile's end
            rest[0] = dataclasses.replace(rest[0], start=at_end.copy())
        return moves + [("seg", s) for s in rest]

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


def _samples(segs: list[Segment], step: float) -> np.ndarray:
    pts = [segs[0].start[None, :]]
    for s in segs:
        n = max(int(math.ceil(s.length / max(step, 1e-6))), 1)
        pts.append(np.atleast_2d(s.point(np.linspace(0, s.length, n + 1)[1:])))
    return np.vstack(pts)


def profile_moves(reader, key: str, *, cycle: Cycle, start: np.ndarray,
                  blocks=None, corners: dict | None = None) -> list[Segment]:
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
    keep = corners  # given: the corners are returned in it, not applied
    corners = {} if corners is None else corners  # segment index -> its end's A or C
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
    return segs if keep is not None else _corners(segs, corners, code)


def _mark_comp(out) -> None:
    """G70's marker before each pass's rapid to its start: the compensation is off for it."""
    out.moves.append(("comp-off",))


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
