"""LinuxCNC's canonical output (what its standalone interpreter ``rs274 -g`` prints, and the
``expected`` files of its regression tests) read as moves, a planned :class:`Program` turned
into the same moves, and the two compared move for move.

A move is ``(kind, end, centre, ccw)``: kind ``"rapid"``, ``"feed"`` or ``"arc"``, ``end`` and
``centre`` (arcs; else None) as (x, z) in program units (mm under G21) of the program's
coordinate system, the tool length offset left out (LinuxCNC's canonical positions leave it
out too). Moves of no length are dropped on both sides: LinuxCNC prints a G7x cycle's
zero-length feeds, this interpreter does not keep them. Pure numerics.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from microlathe_sim.nc.program import LATHE_ZERO_MM, Program

_NUM = r"(-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)"
_CALL = re.compile(r"(STRAIGHT_TRAVERSE|STRAIGHT_FEED|ARC_FEED|STRAIGHT_PROBE|USE_LENGTH_UNITS|"
                   r"SET_G5X_OFFSET|SET_G92_OFFSET|RIGID_TAP)\(([^)]*)\)")


@dataclass
class Move:
    kind: str
    end: np.ndarray
    centre: np.ndarray | None = None
    ccw: bool | None = None
    line: int | None = None


def read_canon(text: str, *, in_mm: bool = False) -> list[Move]:
    """The XZ moves of a canonical output (STRAIGHT_TRAVERSE/STRAIGHT_FEED(x, y, z, ...);
    ARC_FEED in the XZ plane: (z end, x end, z centre, x centre, rotation, ...)), in the
    program's units as printed; ``in_mm``: each converted to mm from the units in force
    (``USE_LENGTH_UNITS(CANON_UNITS_INCHES)`` before it: inches). LinuxCNC prints positions
    from the origin in force; the work (``SET_G5X_OFFSET``) and G92/G52 (``SET_G92_OFFSET``)
    offsets printed before a move are added back, so moves are in machine coordinates (which
    are the default G54's when it is at 0, as in ``rs274`` without a parameter file)."""
    moves: list[Move] = []
    unit = 1.0
    g5x, g92 = np.zeros(2), np.zeros(2)
    for m in _CALL.finditer(text):
        if m.group(1) == "USE_LENGTH_UNITS":
            unit = 25.4 if in_mm and "INCH" in m.group(2) else 1.0
            continue
        name, args = m.group(1), [unit * float(v) for v in re.findall(_NUM, m.group(2))]
        if name == "SET_G5X_OFFSET":  # (system, x, y, z, ...): the positions printed after
            g5x = np.array([args[1], args[3]])  # it are from this origin (and G92's)
            continue
        if name == "SET_G92_OFFSET":
            g92 = np.array([args[0], args[2]])
            continue
        off = g5x + g92
        if name == "RIGID_TAP":  # (x, y, z): in to it and back out to where it started
            back = moves[-1].end.copy() if moves else off.copy()
            moves.append(Move("feed", np.array([args[0], args[2]]) + off))
            moves.append(Move("feed", back))
            continue
        if name == "ARC_FEED":
            moves.append(Move("arc", np.array([args[1], args[0]]) + off,
                              np.array([args[3], args[2]]) + off, args[4] > 0))
        else:
            moves.append(Move("rapid" if name == "STRAIGHT_TRAVERSE" else "feed",
                              np.array([args[0], args[2]]) + off))
    return moves


def program_moves(prog: Program, *, scale: float = 1.0, unit_mm: float = 1.0,
                  origin_mm=LATHE_ZERO_MM) -> list[Move]:
    """A program's segments as moves in its program units: slide displacements [um] back to
    the default G54's coordinates (``origin_mm``: its machine position), unscaled."""
    per_um = 1.0 / (1000.0 * scale * unit_mm)
    origin = 1000.0 * np.asarray(origin_mm, float)

    def back(p):
        return (-np.asarray(p, float) - origin) * per_um

    moves = []
    for s in prog.segments:
        if s.kind == "dwell":
            continue
        if s.kind == "arc":
            moves.append(Move("arc", back(s.end), back(s.centre), s.sweep > 0, s.line))
        else:
            moves.append(Move("rapid" if s.rapid else "feed", back(s.end), line=s.line))
    return moves


def drop_empty(moves: list[Move], start, tol: float = 5e-5) -> list[Move]:
    """The moves that go somewhere (``tol``: half the canonical output's last digit)."""
    out, pos = [], np.asarray(start, float)
    for m in moves:
        if np.max(np.abs(m.end - pos)) > tol:
            out.append(m)
        pos = m.end
    return out


def compare(ours: list[Move], theirs: list[Move], tol: float) -> dict:
    """Move for move: the kinds, end points (and arc centres) within ``tol``; returns the
    count compared, the largest difference and the first mismatch (index, text) or None."""
    worst, first = 0.0, None
    for i, (a, b) in enumerate(zip(ours, theirs, strict=False)):
        d = float(np.max(np.abs(a.end - b.end)))
        if a.kind == "arc" and b.kind == "arc":
            d = max(d, float(np.max(np.abs(a.centre - b.centre))))
        worst = max(worst, d)
        if first is None and (a.kind != b.kind or d > tol or (a.ccw != b.ccw)):
            first = (i, f"move {i + 1}: ours {describe(a)}, LinuxCNC's {describe(b)}")
    if first is None and len(ours) != len(theirs):
        n = min(len(ours), len(theirs))
        extra = (ours if len(ours) > n else theirs)[n]
        who = "ours" if len(ours) > n else "LinuxCNC's"
        first = (n, f"move {n + 1}: only {who}: {describe(extra)} ({len(ours)} moves against "
                    f"{len(theirs)})")
    return {"moves": min(len(ours), len(theirs)), "ours": len(ours), "theirs": len(theirs),
            "max_difference": worst, "mismatch": first}


def describe(m: Move) -> str:
    where = f"X{m.end[0]:.4f} Z{m.end[1]:.4f}"
    if m.kind == "arc":
        return (f"{'G3' if m.ccw else 'G2'} {where} centre X{m.centre[0]:.4f} "
                f"Z{m.centre[1]:.4f}")
    return f"{'G0' if m.kind == 'rapid' else 'G1'} {where}" + \
        (f" (line {m.line})" if m.line else "")


def hausdorff(ours: list[Move], theirs: list[Move], start, step: float) -> float:
    """The Hausdorff distance of the two feed paths, each sampled every ``step``."""
    a, b = _samples(ours, start, step), _samples(theirs, start, step)
    if not len(a) or not len(b):
        return 0.0 if len(a) == len(b) else float("inf")
    return max(_directed(a, b), _directed(b, a))


def _directed(a: np.ndarray, b: np.ndarray, chunk: int = 2000) -> float:
    """max over a of the distance to the nearest of b, in chunks (memory bounded)."""
    worst = 0.0
    for i in range(0, len(a), chunk):
        d = np.full(min(chunk, len(a) - i), np.inf)
        for j in range(0, len(b), chunk):
            diff = a[i:i + chunk, None, :] - b[None, j:j + chunk, :]
            d = np.minimum(d, np.sqrt((diff ** 2).sum(-1)).min(axis=1))
        worst = max(worst, float(d.max()))
    return worst


def _samples(moves: list[Move], start, step: float) -> np.ndarray:
    pts, pos = [], np.asarray(start, float)
    for m in moves:
        if m.kind == "feed":
            n = max(int(np.linalg.norm(m.end - pos) / step), 1)
            pts.append(pos + np.linspace(0, 1, n + 1)[:, None] * (m.end - pos))
        elif m.kind == "arc":
            pts.append(_arc_points(pos, m, step))
        pos = m.end
    return np.vstack(pts) if pts else np.zeros((0, 2))


def _arc_points(pos, m: Move, step: float) -> np.ndarray:
    c = m.centre
    t0 = np.arctan2(pos[0] - c[0], pos[1] - c[1])
    t1 = np.arctan2(m.end[0] - c[0], m.end[1] - c[1])
    sweep = (t1 - t0) % (2 * np.pi) if m.ccw else -((t0 - t1) % (2 * np.pi))
    r = float(np.linalg.norm(pos - c))
    n = max(int(abs(sweep) * r / step), 1)
    th = t0 + sweep * np.linspace(0, 1, n + 1)
    return np.c_[c[0] + r * np.sin(th), c[1] + r * np.cos(th)]
