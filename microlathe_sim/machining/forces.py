"""Cutting forces of diamond turning at micrometre depths, and the tool nose's profile.

Pure numerics (may import only ``microlathe_sim.errors`` and numpy).

Geometry (from the model): the diamond tool is fixed to the base; the 2 mm brass workpiece turns
with the spindle on the stacked slides. In the workpiece's frame the tool tip is at radius
``r_t = r0 - x`` (``r0`` = 1.005 mm at the start pose: 5 um clear of the surface; the x slide
moves the workpiece towards the tool) and at axial position ``a_t = a0 + z`` measured from the
free end towards the chuck (``a0`` = -0.1 mm: the tool starts just beyond the end). The tool
nose is a circle of radius ``nose_radius_um`` (0.1 mm, a common single-crystal diamond tool for
micro-turning); it cuts the surface ``r(theta, a)`` wherever its profile
``r_t + r_n - sqrt(r_n^2 - (a - a_t)^2)`` lies inside it.

Cutting forces (diamond turning of brass at micrometre depths): the specific cutting energy grows
as the uncut chip thickness h shrinks (the size effect; Lucca, Rhorer and Komanduri, CIRP Annals
40 (1991) 69; Moriwaki and Okuda, CIRP Annals 38 (1989) 115):
``Kc(h) = Kc_ref (h / h_ref)^-x`` with Kc_ref = 800 N/mm^2 at h_ref = 10 um (brass, the
macroscopic value of machining handbooks) and x = 0.35, capped at 8000 N/mm^2 (h below about
0.14 um). The main (tangential) force is Kc times the chip area; thrust (radial) and feed (axial)
forces are 0.7 and 0.3 of it (ploughing raises the thrust ratio at these depths). The chip area
and thickness come from the material actually removed: during each chunk of the simulation the
tool sweeps an angle of the workpiece, and the volume it removes divided by the swept arc length
is the chip area. Forces act on the slides (thrust on x, feed on z) and as a torque on the
spindle (speed droop), piecewise constant over a chunk (half a phase, 0.625 ms).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_DEPTH_UM = 20.0
"""Deepest cut per pass the model is documented for (finishing and light roughing)."""
CHUCK_CLEARANCE_UM = 50.0


@dataclass(frozen=True)
class CuttingModel:
    """Specific-energy cutting force model with the size effect (see module docstring).

    Attributes:
        kc_ref_n_mm2: specific cutting energy at ``h_ref_um`` [N/mm^2].
        h_ref_um: reference uncut chip thickness [um].
        size_exponent: x in Kc = Kc_ref (h/h_ref)^-x (0 switches the size effect off).
        kc_max_n_mm2: cap of Kc at vanishing chip thickness [N/mm^2].
        thrust_ratio: radial / main force.
        feed_ratio: axial / main force.
    """

    kc_ref_n_mm2: float = 800.0
    h_ref_um: float = 10.0
    size_exponent: float = 0.35
    kc_max_n_mm2: float = 8000.0
    thrust_ratio: float = 0.7
    feed_ratio: float = 0.3

    def specific_energy_n_mm2(self, h_um: float) -> float:
        if h_um <= 0:
            return self.kc_max_n_mm2 if self.size_exponent > 0 else self.kc_ref_n_mm2
        kc = self.kc_ref_n_mm2 * (h_um / self.h_ref_um) ** (-self.size_exponent)
        return float(min(kc, self.kc_max_n_mm2))

    def forces_n(self, area_um2: float, h_um: float) -> tuple[float, float, float]:
        """(main, thrust, feed) forces [N] for a chip of area [um^2] and thickness [um]."""
        if area_um2 <= 0:
            return 0.0, 0.0, 0.0
        fc = self.specific_energy_n_mm2(h_um) * area_um2 * 1e-6  # N/mm^2 * mm^2
        return fc, self.thrust_ratio * fc, self.feed_ratio * fc


def nose_profile(a_um: np.ndarray, a_tool: float, r_tool: float, nose_um: float) -> np.ndarray:
    """Radius swept by the tool nose at axial positions ``a_um`` (inf outside the nose)."""
    da = np.asarray(a_um) - a_tool
    inside = np.abs(da) < nose_um
    out = np.full(np.shape(da), np.inf)
    out[inside] = r_tool + nose_um - np.sqrt(nose_um ** 2 - da[inside] ** 2)
    return out
