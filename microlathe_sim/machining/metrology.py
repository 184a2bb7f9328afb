"""Surface metrics of a machined surface: roughness, roundness, diameter error.

Pure numerics (may import ``microlathe_sim.machining.surface``, ``errors`` and numpy).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from microlathe_sim.errors import MicrolatheError
from microlathe_sim.machining.surface import Surface


@dataclass
class SurfaceMetrics:
    ra_um: float
    rz_um: float
    roundness_um: float
    roundness_max_um: float
    diameter_error_um: float
    evaluated_from_um: float
    evaluated_to_um: float


def surface_metrics(surface: Surface, nominal_um: np.ndarray, cut_range: tuple[float, float],
                    *, margin_um: float) -> SurfaceMetrics:
    """Roughness along the feed direction, roundness and diameter error over the cut length.

    ``nominal_um`` is the programmed surface (shape (n_a,)): the envelope of the tool nose swept
    continuously along the programmed path. The roughness profile at each angle is the surface
    minus the nominal, its mean removed: Ra = mean |e|, Rz = max - min over the evaluation length
    (the single-length Rt; ISO's Rz averages five lengths); both averaged over the angles.
    Roundness: max minus min radius over a revolution, the median over the evaluated sections
    (and the maximum). Diameter error: twice the mean radius deviation from the nominal.
    """
    a = surface.a_um
    lo, hi = max(cut_range[0], 0.0) + margin_um, cut_range[1] - margin_um
    sel = (a >= lo) & (a <= hi)
    if np.count_nonzero(sel) < 5:
        raise MicrolatheError("the cut is too short to evaluate a surface (less than the nose "
                              "radius away from its ends)")
    r = surface.r[:, sel]
    dev = r - nominal_um[sel][None, :]
    e = dev - dev.mean(axis=1, keepdims=True)
    ra = float(np.mean(np.abs(e)))
    rz = float(np.mean(e.max(axis=1) - e.min(axis=1)))
    rnd = r.max(axis=0) - r.min(axis=0)
    return SurfaceMetrics(ra_um=ra, rz_um=rz, roundness_um=float(np.median(rnd)),
                          roundness_max_um=float(np.max(rnd)),
                          diameter_error_um=float(2 * np.mean(dev)),
                          evaluated_from_um=float(lo), evaluated_to_um=float(hi))
