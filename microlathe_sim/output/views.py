"""The geometry of the recordings' and figures' views, without rerun or matplotlib.

The circle's radial-error gain, band, guide rings and scale bar (shared by ``circle.png`` and
the recordings, so that both show the same scale); the 3D view's error magnification; and the
program view in the program's own coordinates: slide displacements as the default G54's X/Z in
mm (X a diameter under G7), the segment under way at each servo tick, rapids as dashes, the
stock's and the finished part's outlines, and the DRO's text.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from microlathe_sim.experiments.trajectories import (
    CIRCLE_CENTRE_UM,
    CIRCLE_RADIUS_UM,
    radial_error_um,
)
from microlathe_sim.output import palette

# -- the circle ---------------------------------------------------------------------------------
CIRCLE_SHARE = 0.3
"""The largest radial error, magnified, shows as at most this share of the circle's radius:
the trace never runs through the centre, RM's chatter included."""
GUIDE_RINGS_UM = (0.5, 1.0)
"""Guide rings about the reference at +/- these radial errors [um], where they fit."""
RING_ROOM = 0.5
"""A guide ring is drawn when it lies within this share of the radius from the reference."""
CIRCLE_HALF_VIEW = 1.6
"""The circle views' half-width, in radii about the centre: the same bounds for every
controller (the rings at most 0.5 R out, the scale bar beside them)."""


def max_radial_error_um(runs_xz) -> float:
    """The largest |radial error| over the whole of each (x, z) true path given [um]."""
    peak = 0.0
    for x, z in runs_xz:
        e = np.abs(radial_error_um(np.asarray(x), np.asarray(z)))
        e = e[np.isfinite(e)]
        peak = max(peak, float(e.max(initial=0.0)))
    return peak


def circle_gain(peak_um: float, radius_um: float = CIRCLE_RADIUS_UM) -> float:
    """The radial error's magnification: the largest 1-2-5 factor with peak x k <= 0.3 R
    (x1000 at most, for a run with no error)."""
    if not peak_um > 0:
        return 1000.0
    return min(palette.nice_factor(CIRCLE_SHARE * radius_um / peak_um), 1000.0)


def guide_rings_um(k: float, radius_um: float = CIRCLE_RADIUS_UM) -> tuple[float, ...]:
    """The rings drawn at +/- each value [um]: 0.5 and 1 um where k x ring <= 0.5 R; else one
    ring at the scale bar's value."""
    fit = tuple(r for r in GUIDE_RINGS_UM if k * r <= RING_ROOM * radius_um)
    return fit or (scale_bar_um(k, radius_um),)


def scale_bar_um(k: float, radius_um: float = CIRCLE_RADIUS_UM) -> float:
    """The scale bar's radial error [um]: the largest 1-2-5 value that shows as at most a
    quarter of the radius."""
    return palette.nice_factor(0.25 * radius_um / k)


def circle_band(x_um, z_um, k: float):
    """The radial error as a band about the reference: for each sample, the reference's point
    at the sample's angle and the point at radius R + k e. Returns (angle, inner (n, 2),
    outer (n, 2)) as (x, z) [um], and e [um]."""
    x, z = np.asarray(x_um, float), np.asarray(z_um, float)
    cx, cz, r0 = CIRCLE_CENTRE_UM["x"], CIRCLE_CENTRE_UM["z"], CIRCLE_RADIUS_UM
    e = radial_error_um(x, z)
    ang = np.arctan2(z - cz, x - cx)
    ring = np.c_[cx + r0 * np.cos(ang), cz + r0 * np.sin(ang)]
    outer = np.c_[cx + (r0 + k * e) * np.cos(ang), cz + (r0 + k * e) * np.sin(ang)]
    return ang, ring, outer, e


def ring_xz(radius_um: float, n: int = 361) -> np.ndarray:
    th = np.linspace(0.0, 2 * np.pi, n)
    return np.c_[CIRCLE_CENTRE_UM["x"] + radius_um * np.cos(th),
                 CIRCLE_CENTRE_UM["z"] + radius_um * np.sin(th)]


def circle_note(k: float, peak_um: float, radius_um: float = CIRCLE_RADIUS_UM) -> str:
    """What the circle views and circle.png say about their scale."""
    rings = ", ".join(f"+/-{r:g}" for r in guide_rings_um(k, radius_um))
    return (f"radial error x{k:g} (max |e| {peak_um:.2f} um x {k:g} = {peak_um * k:.1f} um "
            f"<= 0.3 R = {CIRCLE_SHARE * radius_um:g} um); rings at {rings} um")


# -- the surface skin ---------------------------------------------------------------------------
def surface_residual_um(dev_um: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """The surface's deviation (n_theta, n_axial) [um] without each section's least-squares
    circle's offset from the spindle axis (the runout: the LSCI centre, to first order in the
    deviation) and without the mean diameter over the whole surface: what is left is the
    texture (feed marks, waviness) and the form along the axis."""
    basis = np.c_[np.ones_like(theta), np.cos(theta), np.sin(theta)]  # (n_theta, 3)
    coef, *_ = np.linalg.lstsq(basis, dev_um, rcond=None)
    centred = dev_um - basis[:, 1:] @ coef[1:]
    return centred - centred.mean()


def skin_range_um(residual_um: np.ndarray, rz_um: float | None) -> float:
    """The skin's colour range +/- this [um]: half the cut's Rz (the texture's peak to
    valley spans the colours), or half the residual's 1st-99th percentile span without an
    Rz."""
    if rz_um is not None and np.isfinite(rz_um) and rz_um > 0:
        return 0.5 * float(rz_um)
    lo, hi = np.percentile(residual_um, [1, 99])
    return max(0.5 * float(hi - lo), 1e-6)


# -- the 3D view --------------------------------------------------------------------------------
TRAIL_TARGET_MM = 0.3
"""The 3D view's error magnification shows the error's 99.5th percentile as about this."""


def error_magnification(errors_um, target_mm: float = TRAIL_TARGET_MM) -> float:
    """A 1-2-5 factor showing the given |errors| (tracking, after each run's settling) as
    about ``target_mm`` (x1 to x10000)."""
    v = np.abs(np.concatenate([np.ravel(e) for e in errors_um])) if errors_um else np.zeros(0)
    v = v[np.isfinite(v)]
    p = float(np.percentile(v, 99.5)) if v.size else 0.0
    if p <= 0:
        return 10000.0
    return float(min(max(palette.nice_factor(target_mm * 1e3 / p), 1.0), 10000.0))


# -- the program view ---------------------------------------------------------------------------
_COMMENT = re.compile(r"\([^)]*\)|;.*$")
_LATHE_MODE = re.compile(r"\bG0*([78])(?![\d.])", re.I)


def source_lines(path) -> list[str]:
    """The program's lines (empty if its file cannot be read: a program made in memory)."""
    try:
        return Path(path).read_text(errors="replace").splitlines()
    except (OSError, TypeError):
        return []


def diameter_mode_by_line(lines: list[str]) -> np.ndarray:
    """For each line number (1-based; index 0 unused), whether G7 (diameter mode) is in effect
    after the line: the last G7/G8 word up to it (LinuxCNC's default G8)."""
    mode, out = False, [False]
    for text in lines:
        for m in _LATHE_MODE.finditer(_COMMENT.sub("", text)):
            mode = m.group(1) == "7"
        out.append(mode)
    return np.array(out, dtype=bool)


@dataclass
class ProgramView:
    """A program run as the program view shows it."""

    seg_index: np.ndarray  # the segment under way at each servo tick (-1 before the first)
    rapid: np.ndarray  # (n,) bool: the tick is on a rapid (G0) move
    line: np.ndarray  # (n,) the program line under way
    diameter: np.ndarray  # (n,) bool: G7 in effect (X shown as a diameter)
    seg_diameter: np.ndarray  # per segment: G7 in effect for its line
    text: list[str]  # the program's source lines


def program_mm(slide_um, diameter=False) -> np.ndarray:
    """Slide displacements (..., 2) as (x, z) [um] to program X/Z [mm] of the default G54: X
    the radius from the spindle axis (a diameter where ``diameter``), Z from the pin's face."""
    from microlathe_sim.nc.program import lathe_um

    xz = lathe_um(np.asarray(slide_um, float)) / 1000.0
    scale = np.where(np.asarray(diameter), 2.0, 1.0)
    return np.stack([xz[..., 0] * scale, xz[..., 1]], axis=-1)


def segment_under_way(program, x_um, z_um, tol_um: float = 1.0) -> np.ndarray:
    """The index of the motion segment under way at each sample, from the reference: it moves
    on (never back) to the next segment within ``tol_um`` of the reference when the reference
    leaves the current one (the reference is the path in 0.1 um pulses; dwells keep the move
    before them)."""
    segs = program.segments
    pts = np.c_[x_um, z_um]
    n = pts.shape[0]
    out = np.full(n, -1, dtype=int)
    moving = [i for i, s in enumerate(segs) if s.kind != "dwell"]
    if not moving:
        return out
    # distance of every sample from every moving segment, vectorised per segment
    dist = np.vstack([segs[i].distance(pts) for i in moving])
    cur = 0
    for k in range(n):
        if dist[cur, k] > tol_um:
            ahead = np.flatnonzero(dist[cur + 1:, k] <= tol_um)
            if ahead.size:
                cur += 1 + int(ahead[0])
        out[k] = moving[cur]
    return out


def program_view(program, reference_x_um, reference_z_um) -> ProgramView:
    text = source_lines(program.path)
    modes = diameter_mode_by_line(text)
    seg = segment_under_way(program, reference_x_um, reference_z_um)
    segs = program.segments

    def dia(line: int) -> bool:
        return bool(modes[min(max(line, 0), modes.size - 1)]) if modes.size else False

    seg_dia = np.array([dia(s.line) for s in segs], dtype=bool)
    line = np.array([segs[i].line if i >= 0 else 0 for i in seg], dtype=int)
    rapid = np.array([bool(segs[i].rapid) if i >= 0 else False for i in seg], dtype=bool)
    diameter = np.array([seg_dia[i] if i >= 0 else dia(0) for i in seg], dtype=bool)
    return ProgramView(seg, rapid, line, diameter, seg_dia, text)


def segment_points(seg, step_um: float = 0.5) -> np.ndarray:
    """Points (n, 2) as slide (x, z) [um] along a line or an arc."""
    n = max(2, int(np.ceil(seg.length / step_um)) + 1) if seg.kind == "arc" else 2
    return seg.point(np.linspace(0.0, seg.length, n))


def dashes(strip: np.ndarray, dash: float) -> list[np.ndarray]:
    """A polyline cut into dashes of about ``dash`` with gaps of the same length, the first
    from its start and the last to its end."""
    d = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(strip, axis=0), axis=1))]
    total = d[-1]
    if total <= 0 or dash <= 0:
        return [strip]
    n = max(1, int(round((total / dash + 1) / 2)))
    size = total / (2 * n - 1)
    out = []
    for i in range(n):
        s = np.linspace(2 * i * size, (2 * i + 1) * size, 2 if strip.shape[0] == 2 else 6)
        out.append(np.c_[np.interp(s, d, strip[:, 0]), np.interp(s, d, strip[:, 1])])
    return out


def part_outline_mm(program, seg_diameter, stock_radius_mm: float, stock_length_mm: float,
                    step_mm: float = 0.001) -> np.ndarray:
    """The finished part's outline (n, 2) as program (Z, X) [mm]: the stock cut down to the
    feed moves that pass inside it (the tool's point swept along them; the nose's radius
    left out)."""
    z = np.arange(-stock_length_mm, 0.0 + step_mm / 2, step_mm)
    r = np.full(z.size, stock_radius_mm)
    for seg in program.segments:
        if seg.kind == "dwell" or seg.rapid:
            continue
        p = program_mm(segment_points(seg, step_um=0.25 * step_mm * 1e3), False)
        if not p.size:
            continue
        zi = np.round((p[:, 1] + stock_length_mm) / step_mm).astype(int)
        ok = (zi >= 0) & (zi < z.size)
        np.minimum.at(r, zi[ok], p[ok, 0])
    scale = 2.0 if np.any(seg_diameter) else 1.0
    return np.c_[z, scale * r]


def dro_text(view: ProgramView, k: int, x_mm: float, z_mm: float, program, rpm: float,
             programmed_rpm: float | None) -> str:
    """The DRO at servo tick ``k``: X, Z [mm], F, S and the line with its text."""
    i = int(view.seg_index[k])
    seg = program.segments[i] if i >= 0 else None
    feed = ("rapid" if seg is not None and seg.rapid
            else f"{seg.feed_um_s * 0.06:.1f} mm/min" if seg is not None else "-")
    line = int(view.line[k])
    src = view.text[line - 1].strip() if 0 < line <= len(view.text) else ""
    mode = "diameter, G7" if view.diameter[k] else "radius, G8"
    s_prog = f"  (programmed {programmed_rpm:.0f})" if programmed_rpm is not None else ""
    return (f"X {x_mm:9.4f} mm  ({mode})\nZ {z_mm:9.4f} mm\nF {feed}\n"
            f"S {rpm:7.0f} rpm{s_prog}\nline {line}: {src}")
