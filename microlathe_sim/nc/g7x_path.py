"""LinuxCNC's G70-G72 cutting paths: the profile offset by the finishing allowance, the
roughing layers (``pocket``), their entry, retract and climb along the profile, and G70's
passes, as LinuxCNC's rs274ngc/interp_g7x.cc computes them (the algorithm re-expressed in
Python; LinuxCNC is GPL-2).

Points are complex numbers ``z + 1j * x`` in program units (LinuxCNC's tolerances, 1e-6, 1e-3
and 1e-2, are plain numbers of the program's units, so the geometry is computed at full size
and scaled afterwards). The profile is normalised as LinuxCNC does it (rotated by 90 degrees
for G72, mirrored so that Z and X decrease along it), cut, and every move is mapped back on
output. A move is ``("rapid", p)``, ``("feed", p)`` or ``("arc", ccw, centre, p)``.

Bounded: the layers a roughing cycle cuts (``MAX_LAYERS``), G70's passes (``MAX_PASSES``)
and the offset steps and pocket turns of a cycle (``MAX_STEPS``) are counted; a cycle that
would take more is refused (as G76 refuses more than 1000 passes), where LinuxCNC can loop
for ever or plan for minutes.
"""

from __future__ import annotations

import copy
import math

TOL = 1e-6
MAX_STEPS = 200_000
"""The most offset steps and pocket turns one cycle may take."""
MAX_LAYERS = 1000
"""The most roughing layers one G71/G72 may cut (a depth of cut I of a thousandth of the
depth: far finer than any real roughing)."""
MAX_PASSES = 1000
"""The most passes of one G70 (its P)."""


class G7xError(ValueError):
    """A profile LinuxCNC's G7x refuses (its message, after "G7X error: ")."""


class G7xBound(G7xError):
    """A cycle over this simulator's bounds (LinuxCNC would go on)."""


class Out:
    """The moves of a cycle, mapped back from the normalised profile (``flip``: LinuxCNC's
    flip_state: bit 0 mirror in Z, bit 1 mirror in X, bit 2 rotated)."""

    def __init__(self, flip: int = 0):
        self.flip = flip
        self.moves: list = []

    def _map(self, p: complex) -> complex:
        q = 1j * p if self.flip & 4 else p
        mirror = {0: 1, 1: -1, 2: 1, 3: -1, 4: 1, 5: 1, 6: -1, 7: -1}[self.flip]
        conj = self.flip in (1, 2, 5, 6)
        return mirror * (q.conjugate() if conj else q)

    def _ccw(self, ccw: bool) -> bool:
        return ccw ^ bool(self.flip & 1) ^ bool(self.flip & 2)

    def rapid(self, p: complex) -> None:
        self.moves.append(("rapid", self._map(p)))

    def feed(self, p: complex) -> None:
        self.moves.append(("feed", self._map(p)))

    def move(self, fast: bool, p: complex) -> None:
        (self.rapid if fast else self.feed)(p)

    def arc(self, ccw: bool, centre: complex, p: complex) -> None:
        end = self._map(p)
        last = self.moves[-1][-1] if self.moves else None
        if last is not None and abs(last.real - end.real) < 1e-4 \
                and abs(last.imag - end.imag) < 1e-4:  # LinuxCNC: no arc to where it is
            return
        self.moves.append(("arc", self._ccw(ccw), self._map(centre), end))


class Straight:
    """A straight move of the profile."""

    finish = 0.0

    def __init__(self, start: complex, end: complex):
        self.s, self.e = complex(start), complex(end)

    def dup(self):
        return copy.copy(self)

    def radius(self) -> float:
        return abs(self.s - self.e)

    def monotonic(self) -> bool:
        return (self.e - self.s).real <= 1e-3

    def flip_imag(self) -> None:
        self.s, self.e = self.s.conjugate(), self.e.conjugate()

    def flip_real(self) -> None:
        self.s, self.e = -self.s.conjugate(), -self.e.conjugate()

    def rotate(self) -> None:
        self.s, self.e = -1j * self.s, -1j * self.e

    def move(self, d: complex) -> None:
        self.s, self.e = self.s + d, self.e + d

    def offset(self, d: float) -> None:
        shift = 1j * d * (self.s - self.e) / abs(self.s - self.e)
        self.s, self.e = self.s + shift, self.e + shift

    def draw(self, out: Out) -> None:
        out.feed(self.e)

    def do_finish(self, prev, nxt) -> None:
        pass

    def intersection_z(self, x: float) -> list[float]:
        s, e = self.s, self.e
        if min(s.imag, e.imag) > x + TOL or max(s.imag, e.imag) < x - TOL:
            return []
        if abs((s - e).imag) < TOL:
            return [s.real, e.real]
        return [(x - s.imag) / (e.imag - s.imag) * (e.real - s.real) + s.real]

    def climb(self, loc: complex, out: Out) -> tuple[bool, complex]:
        if self.e.imag + TOL < self.s.imag:
            return True, loc  # not climbing
        if abs(loc - self.s) > TOL:
            raise G7xError("How did we get here?")
        out.feed(self.e)
        return False, self.e

    def climb_only(self, loc: complex, out: Out) -> complex:
        if self.e.imag < self.s.imag:
            return loc
        hits = self.intersection_z(loc.imag)
        if not hits:
            return loc
        out.feed(complex(hits[0], loc.imag))
        out.feed(self.e)
        return self.e

    def dive(self, loc: complex, x: float, out: Out, fast: bool) -> tuple[bool, complex]:
        if self.s.imag <= self.e.imag + TOL:
            return True, loc  # not diving
        if x < self.e.imag:
            out.move(fast, self.e)
            return False, self.e
        hits = self.intersection_z(x)
        if not hits:
            raise G7xError("x too large in straight dive")
        end = complex(hits[0], x)
        out.move(fast, end)
        return False, end


class Round(Straight):
    """An arc of the profile: counter-clockwise in the (z, x) plane (G3) or not (G2)."""

    def __init__(self, ccw: bool, start: complex, centre: complex, end: complex):
        super().__init__(start, end)
        self.ccw, self.c = bool(ccw), complex(centre)

    def radius(self) -> float:
        return min(abs(self.s - self.e), abs(self.s - self.c))

    def monotonic(self) -> bool:
        if self.finish != 0:
            return True
        entry, leave = (self.s - self.c).imag, (self.e - self.c).imag
        dz = (self.e - self.s).real
        if self.ccw:
            return entry >= -1e-3 and leave >= -1e-3 and dz <= -1e-3
        return entry <= 1e-3 and leave <= 1e-3 and dz <= -1e-3

    def flip_imag(self) -> None:
        super().flip_imag()
        self.ccw, self.c = not self.ccw, self.c.conjugate()

    def flip_real(self) -> None:
        super().flip_real()
        self.ccw, self.c = not self.ccw, -self.c.conjugate()

    def rotate(self) -> None:
        super().rotate()
        self.c = -1j * self.c

    def move(self, d: complex) -> None:
        super().move(d)
        self.c += d

    def offset(self, d: float) -> None:
        r = abs(self.s - self.c)
        factor = (r + (1 if self.ccw else -1) * d) / r
        self.s = factor * (self.s - self.c) + self.c
        self.e = factor * (self.e - self.c) + self.c

    def draw(self, out: Out) -> None:
        out.arc(self.ccw, self.c, self.e)

    def on_segment(self, p: complex) -> bool:
        a = ((self.s - self.c).conjugate() * (p - self.c)).imag
        b = ((self.e - self.c).conjugate() * (p - self.c)).imag
        if self.ccw:
            return a >= -TOL and b <= TOL
        return a <= TOL and b >= -TOL

    def intersection_z(self, x: float) -> list[float]:
        r, c = abs(self.s - self.c), self.c
        q = -(x - r - c.imag) * (x + r - c.imag)
        if q < -TOL:
            return []
        q = math.sqrt(max(q, 0.0))
        return [z for z in (c.real + q, c.real - q) if self.on_segment(complex(z, x))]

    def _top(self) -> complex:
        """Where a G3 arc stops climbing: its end, or its top if it goes over."""
        if self.e.real < self.c.real:
            return complex(self.c.real, self.c.imag + abs(self.s - self.c))
        return self.e

    def climb(self, loc: complex, out: Out) -> tuple[bool, complex]:
        if not self.ccw:
            if loc.real > self.c.real:
                return True, loc
            if abs(loc - self.e) > 1e-3:
                out.arc(False, self.c, self.e)
            return False, self.e
        if loc.real < self.c.real:
            return True, loc
        top = self._top()
        if abs(loc - top) > 1e-3:
            out.arc(True, self.c, top)
        return True, top

    def climb_only(self, loc: complex, out: Out) -> complex:
        hits = self.intersection_z(loc.imag)
        if not hits:
            return loc
        z = hits[-1] if not self.ccw else hits[0]
        if (z > self.c.real) if not self.ccw else (z < self.c.real):
            return loc
        loc = complex(z, loc.imag)
        out.feed(loc)
        end = self._top() if self.ccw else self.e
        if abs(loc - end) > 1e-3:
            out.arc(self.ccw, self.c, end)
        return end

    def dive(self, loc: complex, x: float, out: Out, fast: bool) -> tuple[bool, complex]:
        if abs(loc - self.e) < TOL or (loc - self.e).real <= TOL:
            return False, self.e
        hits = self.intersection_z(x) or self.intersection_z(x - TOL)
        if self.ccw:
            if loc.real - TOL > self.c.real:
                return True, loc
            end = self.e if not hits or hits[-1] > self.c.real else complex(hits[-1], x)
        else:
            if loc.real <= self.c.real:
                return True, loc  # already climbing
            if hits and hits[0] < self.c.real:
                return False, loc  # hit at the back only: the pocket steps down
            end = complex(hits[0], x) if hits else self.e
        out.arc(self.ccw, self.c, end)
        return False, end


class Fillet(Round):
    """A corner fillet (A): an arc of the radius between its neighbours, once finished."""

    def __init__(self, size: float, at: complex):
        super().__init__(False, at, at, at)
        self.finish = size

    def do_finish(self, prev, nxt) -> None:
        self.c = corner_finish(self, prev, nxt)
        self.ccw = (self.s - self.c).imag > 0 or (self.e - self.c).imag > 0
        self.finish = 0.0


class Chamfer(Straight):
    """A corner chamfer (C) between its neighbours, once finished."""

    def __init__(self, size: float, at: complex):
        super().__init__(at, at)
        self.finish = size

    def do_finish(self, prev, nxt) -> None:
        corner_finish(self, prev, nxt)


def corner_finish(corner, prev, nxt) -> complex:
    """Trim ``prev`` and ``nxt`` where the corner (offset ``corner.finish`` inside) meets
    them; returns the centre of the fillet's circle."""
    p, n = _offset_pair(prev, nxt, corner.finish)
    if (p.e - n.s).real > 1e-2:
        corner.finish = -corner.finish
        p, n = _offset_pair(prev, nxt, corner.finish)
    if (p.e - n.s).real > 1e-2:
        raise G7xError(f"Corner finish failed at ({prev.e.real:g},{prev.e.imag:g})")
    join(p, n)
    centre = (p.e + n.s) / 2
    p.offset(-corner.finish)
    n.offset(-corner.finish)
    corner.s = prev.e = p.e
    corner.e = nxt.s = n.s
    return centre


def _offset_pair(prev, nxt, d: float):
    p, n = prev.dup(), nxt.dup()
    p.offset(d)
    n.offset(d)
    return p, n


def join(p, n) -> None:
    """Move the end of ``p`` and the start of ``n`` to where they intersect."""
    if isinstance(n, Round) and isinstance(p, Round):
        a, b, c = abs(n.s - n.c), abs(p.s - p.c), abs(n.c - p.c)
        cos_b = (c * c + a * a - b * b) / 2.0 / a / c
        rot = complex(cos_b, math.sqrt(1 - min(cos_b * cos_b, 1.0)))
        p.e = n.s = rot * (p.c - n.c) / c * a + n.c
    elif isinstance(n, Round) or isinstance(p, Round):
        _join_line_arc(p, n)
    else:
        rot = (n.s - n.e).conjugate() / abs(n.s - n.e)
        ps, pe = (p.s - n.e) * rot, (p.e - n.e) * rot
        if (ps - pe).imag == 0:
            raise G7xError("Cannot intersect parallel lines")
        f = ps.imag / (ps - pe).imag
        p.e = n.s = (ps + f * (pe - ps)) / rot + n.e


def _join_line_arc(p, n) -> None:
    """:func:`join` of a straight and an arc (either first)."""
    if abs(n.s - p.e) < TOL:
        return
    line, arc_ = (n, p) if isinstance(p, Round) else (p, n)
    base = n.e if line is n else p.e
    rot = (line.s - line.e).conjugate() / abs(line.s - line.e)
    far = (arc_.e - base) * rot if arc_ is n else (p.e - base) * rot
    pc = (arc_.c - base) * rot
    b = abs(pc - far) ** 2 - pc.imag ** 2
    b = math.sqrt(b) if b >= 0 else 0.0
    s1, s2 = (pc.real + b) / rot + base, (pc.real - b) / rot + base
    p.e = n.s = s1 if abs(n.s - s1) < abs(n.s - s2) else s2


class Profile:
    """A G7x profile: its first move from the cycle's start point, then the subroutine's."""

    def __init__(self, segs: list, flip: int = 0):
        self.segs, self.flip = segs, flip
        self.delta, self.escape = 0.5, complex(0.3, 0.3)
        self.starts: list[complex] = []
        self.steps = 0
        self.layers = 0

    def copy(self) -> Profile:
        return Profile([s.dup() for s in self.segs], self.flip)

    def count(self, what: str) -> None:
        if what == "layers":
            self.layers += 1
            if self.layers > MAX_LAYERS:
                raise G7xBound(f"more than {MAX_LAYERS} layers (a depth of cut I too small "
                               "for the profile's depth)")
        self.steps += 1
        if self.steps > MAX_STEPS:
            raise G7xBound(f"more than {MAX_STEPS} {what} (a depth of cut I too small for the "
                           "profile, or a profile it cannot finish)")

    def rotate(self) -> None:
        for s in self.segs:
            s.rotate()
        self.flip ^= 4

    def swap(self) -> None:
        """Mirror the profile so that Z and X decrease along it."""
        d = self.segs[0].e - self.segs[-1].e
        if d.imag > 0:
            for s in self.segs:
                s.flip_imag()
            self.flip ^= 2
        if d.real < 0:
            for s in self.segs:
                s.flip_real()
            self.flip ^= 1

    def monotonic(self, axis: str) -> None:
        first = self.segs[0]
        if (first.e - first.s).real > 0:
            first.s = complex(first.e.real, first.s.imag)
        if not all(s.monotonic() for s in self.segs):
            raise G7xError(f"Not monotonic (the profile must run one way in {axis})")

    def do_finish(self) -> None:
        segs = self.segs
        for h in range(1, len(segs) - 1):
            segs[h].do_finish(segs[h - 1], segs[h + 1])
        self.segs = [s for s in segs if s.radius() >= 1e-3]

    def should_rotate(self) -> bool:
        body = Profile([s.dup() for s in self.segs[1:]])
        body.swap()
        return not all(s.monotonic() for s in body.segs)


def g70(prof: Profile, x: float, z: float, passes: tuple, comp_off) -> list:
    """G70: ``passes`` = (d, e, p): p passes at (pass-1)(d-e)/p+e off the profile, each from
    the start point. ``comp_off(out)`` marks where nose compensation is suspended (the rapid
    to each pass's start). Returns the moves."""
    d, e, p = passes
    if p > MAX_PASSES:
        raise G7xBound(f"P{p}: more than {MAX_PASSES} passes")
    prof.segs[0].s = complex(z, x)
    rotated = prof.should_rotate()
    if rotated:
        prof.rotate()
    prof.swap()
    prof.do_finish()
    prof.monotonic("X" if rotated else "Z")
    out = Out(prof.flip)
    for k in range(p, 0, -1):
        path = prof.copy()
        add_distance(path, (k - 1) * (d - e) / p + e)
        comp_off(out)
        out.rapid(path.segs[0].s)
        out.rapid(path.segs[0].e)
        for s in path.segs[1:]:
            s.draw(out)
    return out.moves


def rough(prof: Profile, cycle: int, start: complex, words: dict, g72: bool) -> list:
    """G71/G72 (``cycle`` 0: everything, 1: no pockets, 2: the pockets only) from ``start``
    (z + 1j x); ``words``: D (allowance), I (depth of cut), R (retract), U, W (shifts)."""
    prof.segs[0].s = start
    if g72:
        prof.rotate()
    prof.swap()
    prof.do_finish()
    prof.monotonic("X" if g72 else "Z")
    add_distance(prof, words["D"])
    for s in prof.segs:
        s.move(complex(words["W"], words["U"]))
    out = Out(prof.flip)
    prof.delta = max(words["I"], 2 * TOL)
    prof.escape = words["R"] * complex(1, 1)
    first, last = prof.segs[0], prof.segs[-1]
    out.rapid(first.s)
    if last.e.imag < first.s.imag:
        prof.segs.append(Straight(last.e, complex(last.e.real, first.s.imag)))
    prof.starts.append(first.s)
    pocket(prof, cycle, first.s, 0, out)
    return out.moves


def pocket(prof: Profile, cycle: int, loc: complex, p: int, out: Out) -> None:
    """LinuxCNC's pocket(): layers from the pocket's start level down, each cut from the
    diving segment to the next one it meets, with the retract; then along the profile to the
    next pocket (recursively, as a loop here)."""
    while True:
        nxt = _pocket(prof, cycle, loc, p, out)
        if nxt is None:
            return
        cycle, loc, p = nxt


def _pocket(prof: Profile, cycle: int, loc: complex, p: int, out: Out):
    segs = prof.segs
    x = prof.starts[-1].imag
    if cycle == 2:  # skip the first roughing pass
        while p < len(segs):
            done, loc = segs[p].dive(loc, -1e9, out, p == 0)
            if done:
                break
            p += 1
        cycle = 3
    while p < len(segs):
        prof.count("layers")
        while x - TOL > loc.imag:
            x -= prof.delta
            prof.count("layers")
        done, loc = segs[p].dive(loc, x, out, p == 0)
        if done:
            return _along(prof, cycle, loc, p, out)
        if p == len(segs) - 1:
            return None  # the last move drawn: no layer after it (LinuxCNC's lead-out)
        if abs(loc.imag - x) > TOL:
            p += 1
            continue
        p, x = _layer(prof, loc, p, x, out)
    return None


def _along(prof: Profile, cycle: int, loc: complex, p: int, out: Out):
    """After a dive: along the profile (G7x.1: to its end; else to the next pocket)."""
    segs = prof.segs
    if cycle == 1:
        for s in segs[p:]:
            loc = s.climb_only(loc, out)
        return None
    for q in range(p, len(segs)):
        up, loc = segs[q].climb(loc, out)
        if up:
            starts = prof.starts
            if cycle == 3:
                if loc.imag > starts[-1].imag and len(starts) > 1:
                    starts.pop()
                if len(starts) == 1:
                    starts.append(loc)
            return cycle, loc, q
    return None


def _layer(prof: Profile, loc: complex, p: int, x: float, out: Out) -> tuple[int, float]:
    """One layer's cut at ``loc``'s level: to the first segment it meets, the retract, back."""
    segs, esc = prof.segs, prof.escape
    for ip in range(p, len(segs)):
        hits = segs[ip].intersection_z(loc.imag)
        if not hits:
            continue
        dest_z = hits[0] if ip != p else hits[-1]
        distance = abs(dest_z - loc.real)
        if dest_z - TOL > loc.real:
            continue  # the diving curve at its start only
        if distance < TOL:
            if ip == p:
                continue
            if abs(loc - segs[ip].s) < TOL:
                return ip, x
            return p, x - prof.delta  # a move of no length: done
        dest = complex(dest_z, loc.imag)
        out.feed(dest)
        scale = 1.0 if esc.real == 0 else min(1.0, distance / 2 / esc.real)
        out.rapid(dest + scale * esc)
        out.rapid(loc - (scale * esc).conjugate())
        out.move(p == 0, loc)
        return p, x - prof.delta
    prof.count("layers")
    return p, x


def add_distance(prof: Profile, distance: float) -> None:
    """Offset the profile (all but its first move) by ``distance`` away from the start, in
    steps of at most half its shortest move, joining the offset moves (LinuxCNC's
    add_distance)."""
    first, last = prof.segs[0], prof.segs[-1]
    angle = (first.e - first.s) / (last.s - first.s)
    if angle.imag < 0:
        distance = -distance
    head = prof.segs.pop(0)
    done = 0.0
    while done != distance:
        prof.count("offset steps")
        step = min([1e9] + [s.radius() / 2 for s in prof.segs])
        last = step >= abs(distance - done)
        step = min(step, abs(distance - done))
        _offset_step(prof, -step if distance < 0 else step, distance > 0)
        done = distance if last else done + (-step if distance < 0 else step)
        if not prof.segs:
            raise G7xError("Profile disappeared while applying stock allowance")
    segs = prof.segs
    for a, b in zip(segs, segs[1:], strict=False):
        a.e = b.s = (a.e + b.s) / 2
    head.e = segs[0].s
    segs.insert(0, head)


def _offset_step(prof: Profile, step: float, outward: bool) -> None:
    for s in prof.segs:
        s.offset(step)
    segs = [s for s in prof.segs if s.radius() >= 1e-3]
    joined = []
    for k, s in enumerate(segs):
        joined.append(s)
        if k + 1 < len(segs) and (s.e - segs[k + 1].s).real > 1e-2:  # a gap: a connecting arc
            a, b = s.dup(), segs[k + 1].dup()
            a.offset(-step)
            b.offset(-step)
            joined.append(Round(outward, s.e, (a.e + b.s) / 2, segs[k + 1].s))
    prof.segs = joined
    _trim(prof)


def _trim(prof: Profile) -> None:
    """Drop the moves the offset turned round (or shrank to nothing), join the rest."""
    segs, i = prof.segs, 0
    while i < len(segs) - 1:
        prof.count("offset steps")
        if not segs[i].monotonic():
            drop = i if i == 0 or segs[i].radius() < segs[i - 1].radius() else i - 1
            del segs[drop]
            i = 0
            if len(segs) < 2:
                break
        if segs[i].radius() < 1e-3:
            del segs[i]  # and on from the second (LinuxCNC restarts, then steps on)
            i = 0
        else:
            join(segs[i], segs[i + 1])
        i += 1
