"""The lathe's canned cycles as moves: G71/G72 roughing and G70 finishing of a profile, and the
G76 threading cycle's passes (LinuxCNC 2.9's words and formulas, docs/src/gcode/g-code.adoc and
interp_convert.cc / interp_g7x.cc).

Pure geometry in machine coordinates [um] (x radius, z), numpy only. A move is
``(kind, (x, z))`` with kind ``"rapid"``, ``"feed"`` or ``"sync"`` (spindle-synchronised).

What differs from LinuxCNC, documented here and in the README:

* G71/G72 need a profile monotonic in Z (G71) or X (G72), as LinuxCNC does, and a start point on
  one side of the whole profile (outside it for turning, inside for boring); each layer is cut
  from the start side up to the first place it meets the profile, so pockets beyond are left (as
  LinuxCNC's G71.1/G72.1 leave them; G71.2/G72.2 are refused). The roughing ends with a pass
  along the profile at the finishing allowance D.
* The allowance D (and G70's D/E distances) is a true normal offset of the profile, computed as
  the envelope of circles of radius D on the sampled profile (samples every ``step`` um).
"""

from __future__ import annotations

import math

import numpy as np

MAX_THREAD_PASSES = 1000


def monotonic(values: np.ndarray, tol: float) -> bool:
    d = np.diff(values)
    return bool(np.all(d <= tol) or np.all(d >= -tol))


def envelope(a: np.ndarray, b: np.ndarray, side: float, d: float, grid: np.ndarray) -> np.ndarray:
    """The profile (a(b) sampled as points) offset by ``d`` towards ``side`` (+1: larger a):
    on each grid b, the extreme over the circles of radius d about the samples (d = 0: the
    samples within half a grid step)."""
    h = float(grid[1] - grid[0]) if grid.size > 1 else 1.0
    reach = max(d, 0.5 * h)
    out = np.full(grid.size, -np.inf)
    order = np.argsort(b)
    b_s, a_s = b[order], side * a[order]
    for bp, ap in zip(b_s, a_s, strict=True):
        lo = np.searchsorted(grid, bp - reach, "left")
        hi = np.searchsorted(grid, bp + reach, "right")
        if hi <= lo:
            continue
        g = grid[lo:hi]
        lift = np.sqrt(np.maximum(d * d - (g - bp) ** 2, 0.0)) if d > 0 else 0.0
        np.maximum(out[lo:hi], ap + lift, out=out[lo:hi])
    # fill grid points no sample reached (between sparse samples): interpolate
    ok = np.isfinite(out)
    if not ok.all() and ok.any():
        out[~ok] = np.interp(grid[~ok], grid[ok], out[ok])
    return side * out


def simplify(points: np.ndarray, tol_rad: float = 1e-4) -> np.ndarray:
    """Drop the points of a polyline where it runs straight on."""
    if len(points) < 3:
        return points
    keep = [0]
    for i in range(1, len(points) - 1):
        u = points[i] - points[keep[-1]]
        v = points[i + 1] - points[i]
        nu, nv = np.linalg.norm(u), np.linalg.norm(v)
        if nu < 1e-9:
            continue
        if nv < 1e-9:
            continue
        c = float(np.clip(u @ v / (nu * nv), -1, 1))
        if math.acos(c) > tol_rad:
            keep.append(i)
    keep.append(len(points) - 1)
    return points[keep]


def rough(a: np.ndarray, b: np.ndarray, start: tuple[float, float], depth: float,
          allowance: float, retract: float, *, step: float,
          pockets: str = "all", side: float | None = None) -> tuple[list, np.ndarray]:
    """G71 in (a, b) = (x, z) (G72: (z, x)): layers parallel to b, stepped by ``depth`` from
    the start point's a towards the profile offset by ``allowance``. On each layer every run
    of material is cut: the first from the start's b until it meets the profile, each pocket
    beyond by a rapid over everything at the start's a, a rapid down to the layer above and a
    feed down into it; each cut is left by a 45 degree retract of ``retract``. ``pockets``:
    "all" (G71), "none" (G71.1: the first run only) or "only" (G71.2: the pockets only). Then
    the pass along the offset profile (over the pockets, flat, for "none"). ``a``, ``b``: the
    profile's samples, running away from the start point's b. Returns the moves (in (a, b))
    and the last pass's polyline. ``side``: +1 turning outside, -1 boring inside (default: from
    the start point's a)."""
    a0, b0 = start
    if side is None:
        side = 1.0 if a0 >= a.max() - 1e-6 else -1.0
    sense = 1.0 if b[-1] >= b[0] else -1.0  # the layers run along +b or -b
    b_far = b[-1]
    lo, hi = min(b0, b_far), max(b0, b_far)
    n = max(int(math.ceil((hi - lo) / step)), 2)
    grid = np.linspace(lo, hi, n + 1)
    inside = (grid >= b.min() - 1e-9) & (grid <= b.max() + 1e-9)
    off = np.full(grid.size, -side * np.inf)
    off[inside] = envelope(a, b, side, allowance, grid[inside])
    if sense < 0:  # walk from the start side
        grid, off = grid[::-1], off[::-1]
    moves: list = []
    level = a0
    reached = side * off
    floor = float(np.min(reached[np.isfinite(reached)])) if np.isfinite(reached).any() else 0.0
    while side * (level - side * depth) > floor + 1e-6:
        above = level
        level -= side * depth
        moves += _layer(grid, off, level, above, start, side=side, sense=sense,
                        retract=retract, pockets=pockets)
    keep = np.isfinite(off)
    path = off.copy()
    if pockets == "none":  # the last pass does not go into the pockets either
        path[keep] = side * np.maximum.accumulate(side * off[keep])
    poly = np.c_[path[keep], grid[keep]]
    return moves, simplify(poly)


def _layer(grid: np.ndarray, off: np.ndarray, level: float, above: float,
           start: tuple[float, float], *, side: float, sense: float, retract: float,
           pockets: str) -> list:
    """One layer's cuts of :func:`rough` at ``level`` (the layer before at ``above``)."""
    a0, b0 = start
    moves: list = []
    free = side * off < side * level - 1e-9  # material above the profile on this layer
    edges = np.flatnonzero(np.diff(np.r_[False, free, False].astype(int)))
    runs = list(zip(edges[::2], edges[1::2] - 1, strict=True))  # [first, last] indices
    for k, (i0, i1) in enumerate(runs):
        first = k == 0 and i0 == 0
        if (pockets == "none" and not first) or (pockets == "only" and first):
            continue
        b_start, b_end = grid[i0], grid[min(i1 + 1, grid.size - 1)]
        if first:
            b_start = b0
            moves.append(("rapid", (level, b0)))
        else:  # over the part at the start's a, down to the layer above, feed in
            moves.append(("rapid", (a0, b_start)))
            moves.append(("rapid", (above, b_start)))
            moves.append(("feed", (level, b_start)))
        if abs(b_end - b_start) < 1e-6:
            continue
        moves.append(("feed", (level, b_end)))
        moves.append(("rapid", (level + side * retract, b_end - sense * retract)))
        if first:
            moves.append(("rapid", (level + side * retract, b0)))
        else:  # out over the part and back to the start's side
            moves.append(("rapid", (a0, b_end - sense * retract)))
            moves.append(("rapid", (a0, b0)))
    return moves


def offset_polyline(a: np.ndarray, b: np.ndarray, side: float, d: float, step: float) -> np.ndarray:
    """The profile offset by d towards ``side`` of a, as a polyline over b (the profile must be
    monotonic in b), in the profile's own direction."""
    lo, hi = float(b.min()), float(b.max())
    n = max(int(math.ceil((hi - lo) / step)), 2)
    grid = np.linspace(lo, hi, n + 1)
    off = envelope(a, b, side, d, grid)
    poly = np.c_[off, grid]
    if b[-1] < b[0]:
        poly = poly[::-1]
    return simplify(poly)


def thread_depths(i: float, j: float, k: float, degression: float, spring: int) -> list[float]:
    """G76's pass depths from the drive line (LinuxCNC's convert_threading_cycle): |I| + |J|
    n^(1/R) for n = 1, 2, ... while below |I| + |K|, then |I| + |K| cut H + 1 times."""
    degression = max(degression, 1.0)
    end = abs(i) + abs(k)
    depths, n = [], 1
    depth = abs(i) + abs(j)
    while depth < end:
        if len(depths) >= MAX_THREAD_PASSES:
            raise ValueError(f"G76 would make more than {MAX_THREAD_PASSES} passes (J small "
                             "for K, or R large)")
        depths.append(depth)
        n += 1
        depth = abs(i) + abs(j) * n ** (1.0 / degression)
    depths += [end] * (spring + 1)
    return depths


def thread_passes(drive_x: float, start_z: float, end_z: float, i: float, j: float, k: float, *,
                  degression: float, q_deg: float, spring: int, taper: float = 0.0,
                  ends: int = 0) -> list:
    """G76's moves: for each depth, back (rapid), in (rapid, or with an entry taper, L1 or L3,
    a synchronised move in over ``taper`` along Z), the synchronised pass (with an exit taper,
    L2 or L3, ending ``taper`` early and rising by K over it), out (rapid), the compound angle
    Q shifting each pass along Z by (depth - |I|) tan Q; the tool ends on the drive line at Z
    (LinuxCNC's threading_pass). Taper moves are kind "taper" (synchronised at the pitch times
    hypot(E, K) / E)."""
    boring = i > 0
    s = 1.0 if boring else -1.0  # into the material: -X outside, +X inside
    end_depth = abs(i) + abs(k)
    zdir = 1.0 if end_z > start_z else -1.0
    tq = math.tan(math.radians(q_deg)) * -zdir
    target_z = end_z + abs(k) * tq
    entry, exit_ = bool(ends & 1) and taper > 0, bool(ends & 2) and taper > 0
    moves = []
    for depth in thread_depths(i, j, k, degression, spring):
        zoff = (depth - abs(i)) * tq
        back = drive_x + s * (depth - end_depth)
        x_in = drive_x + s * depth
        z0, z1 = start_z - zoff, target_z - zoff
        if entry:
            moves.append(("rapid", (x_in - s * abs(k), z0)))
            moves.append(("taper", (x_in, z0 + zdir * taper)))
        else:
            moves.append(("rapid", (back, z0)))
            moves.append(("rapid", (x_in, z0)))
        if exit_:
            moves.append(("sync", (x_in, z1 - zdir * taper)))
            moves.append(("taper", (x_in - s * abs(k), z1)))
        else:
            moves.append(("sync", (x_in, z1)))
        moves.append(("rapid", (back, z1)))
    moves.append(("rapid", (drive_x, end_z)))
    return moves
