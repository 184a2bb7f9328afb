"""A tool path's segments (lines, arcs, dwells) in slide or machine coordinates [um], and the
geometry on them. Pure numerics (numpy only)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class Segment:
    """One move of the tool path in um; arcs carry centre, radius and sweep."""

    kind: str  # "line", "arc", "dwell"
    start: np.ndarray
    end: np.ndarray
    feed_um_s: float
    line: int
    centre: np.ndarray | None = None
    radius: float = 0.0
    theta0: float = 0.0
    sweep: float = 0.0  # signed, radians; angle measured in the (z, x) plane
    dwell_s: float = 0.0
    rapid: bool = False
    radius_end: float | None = None  # a spiral's radius at its end (LinuxCNC's tolerance)
    sync_um_rev: float = 0.0  # G33/G76: spindle-synchronised, this many um a revolution
    col: int | None = None  # the column of the word that made it (its first axis word, or P)
    per_rev: bool = False  # fed per revolution (G95) or synchronised: follows the spindle
    where: str | None = None  # the file of its line (a subroutine's own); None: the program

    @property
    def r_end(self) -> float:
        return self.radius if self.radius_end is None else self.radius_end

    @property
    def length(self) -> float:
        if self.kind == "arc":
            return abs(self.sweep) * 0.5 * (self.radius + self.r_end)
        if self.kind == "line":  # math.hypot: a tenth of np.linalg.norm's cost on two numbers
            return math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1])
        return 0.0

    def point(self, s: float | np.ndarray) -> np.ndarray:
        """Point(s) at arc length s from the start, shape (..., 2) as (x, z)."""
        s = np.asarray(s, dtype=float)
        if self.kind == "arc":
            frac = s / self.length if self.length > 0 else np.zeros_like(s)
            th = self.theta0 + self.sweep * frac
            rad = self.radius + (self.r_end - self.radius) * frac  # a spiral when they differ
            # angle in the (z, x) plane: z = zc + R cos, x = xc + R sin
            return np.stack([self.centre[0] + rad * np.sin(th),
                             self.centre[1] + rad * np.cos(th)], axis=-1)
        if self.kind == "line" and self.length > 0:
            u = (self.end - self.start) / self.length
            return self.start + s[..., None] * u
        return np.broadcast_to(self.start, s.shape + (2,)).copy()

    def tangent(self, at_end: bool) -> np.ndarray | None:
        if self.kind == "line" and self.length > 0:
            return (self.end - self.start) / self.length
        if self.kind == "arc":
            th = self.theta0 + (self.sweep if at_end else 0.0)
            sgn = np.sign(self.sweep)
            return sgn * np.array([np.cos(th), -np.sin(th)])
        return None

    def distance(self, pts: np.ndarray) -> np.ndarray:
        """Distance of points (n, 2) from this segment's geometry."""
        if self.kind == "line":
            d = self.end - self.start
            ll = float(d @ d)
            if ll == 0:
                return np.linalg.norm(pts - self.start, axis=1)
            t = np.clip((pts - self.start) @ d / ll, 0, 1)
            return np.linalg.norm(pts - (self.start + t[:, None] * d), axis=1)
        if self.kind == "arc":
            rel = pts - self.centre
            ang = np.arctan2(rel[:, 0], rel[:, 1])  # (z, x) plane angle
            r = np.linalg.norm(rel, axis=1)
            # is the angle inside the swept range?
            off = (ang - self.theta0) * np.sign(self.sweep)
            off = np.mod(off, 2 * np.pi)
            inside = off <= abs(self.sweep) + 1e-12
            ends = np.minimum(np.linalg.norm(pts - self.start, axis=1),
                              np.linalg.norm(pts - self.end, axis=1))
            frac = np.clip(off / max(abs(self.sweep), 1e-300), 0.0, 1.0)
            return np.where(inside, np.abs(r - (self.radius + (self.r_end - self.radius) * frac)),
                            ends)
        return np.linalg.norm(pts - self.start, axis=1)
