"""One palette and one naming for controllers and signals, shared by figures and recordings.

Pure data and arithmetic (from the package, only the controllers' registry): each controller
keeps its colour and its
short name everywhere, in the PNG figures, the rerun recordings and their legends. Signals have
one style each: the reference dashed grey (in rerun, which draws no dashes, a thin grey line),
the true position solid in the controller's colour, the encoder's reading thin and lighter.
"""

from __future__ import annotations

import math
import zlib

from microlathe_sim import controller_spec

SERIES_COLORS = {"rm_best": "#2ca02c", "rm_tustin": "#9467bd"}
"""Colours of the series that are variants of a controller, not controllers (``reproduce``'s
RM at its best wn and in Tustin's discretisation); a controller's own colour and label are
its registry entry's (:mod:`microlathe_sim.controller_spec`)."""

SERIES_NAMES = {"rm_best": "RM best wn", "rm_tustin": "RM Tustin"}
"""Short names of those series for legends."""

DISTINCT_COLORS = {"pi_ilc": "#c9b003", "rm_ilc": "#fe86a4", "rm_adaptive": "#17becf",
                   "pi_dob": "#7a5901", "rm_dob": "#137e6d", "pi_hc": "#c20078",
                   "rm_hc": "#556b2f", "pi_adaptive": "#601ef9",
                   "pi_ff": "#a2bffe", "rm_ff": "#673a3f", "pi_ff_ilc": "#12e193",
                   "ccc_pi": "#96ae8d", "ccc_rm": "#fb5ffc", "ccc_pi_ff": "#ffb19a"}
"""The learning, observer, compensated and adaptive controllers' colours, in place of their
registry's tab20 shades (where RM+ILC and RM+HC were both pink, the adaptive pair both brown):
picked one by one from matplotlib's named colours (lightness 38-72, chroma 30 and up, seen on
white and on the viewer's dark theme) as the farthest by CIEDE2000 from those before, after
PI, RM, RM best, RM Tustin, RM+R1 and open loop kept theirs; the feedforward and
cross-coupled ones (six more) the same way from matplotlib's named colours of lightness 30-80
and chroma 20 and up (the narrower range has no six left that far apart)."""

CONTROLLER_COLORS = {**{n: controller_spec.colour(n) for n in controller_spec.NAMES},
                     **DISTINCT_COLORS, **SERIES_COLORS}
"""Every fixed colour, by controller or series name (hex RGB)."""

MIN_DISTANCE_DE2000 = 18.0
"""No two fixed colours are closer than this CIEDE2000 distance. 1-2 is a just noticeable
difference between patches side by side; thin plot lines, seen apart from their legend, need
an order more: the registry's two pinks (RM+ILC, RM+HC), 17.3 apart, read as one colour."""

CONTROLLER_NAMES = {**{n: controller_spec.label(n) for n in controller_spec.NAMES},
                    **SERIES_NAMES}
"""Short names for legends (the figures' panel titles say more)."""

# further colours, for controllers without a fixed one (later controllers, your own)
_MORE = ("#637939", "#8c6d31", "#843c39", "#7b4173", "#5254a3", "#ad494a", "#8ca252",
         "#bd9e39", "#a55194")

REFERENCE_COLOR = "#8c8c8c"  # mid grey: visible on white figures and the viewer's dark theme
WIDTHS = {"reference": 1.0, "true": 2.0, "encoder": 0.8}
"""Line widths: in points (matplotlib) and in UI points (rerun)."""

SIGNAL_NAMES = {"reference": "reference", "true": "true", "measured": "encoder",
                "error": "true error", "encoder_error": "encoder error", "command": "command u"}
"""What each servo-rate signal is called in a legend."""


ERROR_VIEW_FROM_S = {"step": 0.4}
"""Where an error axis takes its scale from, per trajectory (default 0.1 s): tracking after
the start, a step once the slide has arrived (its initial 100 um error is off scale)."""


def error_from_s(trajectory: str | None) -> float:
    return ERROR_VIEW_FROM_S.get(trajectory or "", 0.1)


def color(controller: str) -> str:
    """The controller's colour; a controller without a fixed colour gets one of the further
    colours, the same one every time (from a hash of its name)."""
    if controller in CONTROLLER_COLORS:
        return CONTROLLER_COLORS[controller]
    return _MORE[zlib.crc32(controller.encode()) % len(_MORE)]


def name(controller: str) -> str:
    return CONTROLLER_NAMES.get(controller, controller)


def light(hex_color: str, amount: float = 0.45) -> str:
    """``hex_color`` blended towards white by ``amount`` (the encoder's lighter line)."""
    r, g, b = rgb(hex_color)
    mix = [round(c + (255 - c) * amount) for c in (r, g, b)]
    return "#{:02x}{:02x}{:02x}".format(*mix)


def rgb(hex_color: str) -> tuple[int, int, int]:
    """``#rrggbb`` as an (r, g, b) tuple of 0-255 integers (rerun's colour form)."""
    h = hex_color.lstrip("#")
    return int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16)


def error_limit_um(p995_um: float) -> float:
    """Half-range of an error axis from the 99.5th percentile of the finite |error|: 1.15 x
    it (so a spike does not flatten the rest), at least 0.2 um (the encoder's 62.5 nm steps
    stay visible)."""
    return max(1.15 * p995_um, 0.2)


def nice_factor(k: float) -> float:
    """The largest 1-2-5 number not above ``k`` (a magnification that reads well)."""
    if not (k > 0 and math.isfinite(k)):
        return 1.0
    decade = 10 ** math.floor(math.log10(k))
    return float(max(m * decade for m in (1, 2, 5) if m * decade <= k * (1 + 1e-12)))


def lab(hex_color: str) -> tuple[float, float, float]:
    """CIE L*a*b* (D65) of an sRGB colour (IEC 61966-2-1 decoding, CIE 1976 L*a*b*)."""
    lin = []
    for c in rgb(hex_color):
        v = c / 255.0
        lin.append(v / 12.92 if v <= 0.04045 else ((v + 0.055) / 1.055) ** 2.4)
    r, g, b = lin
    xyz = (0.4124564 * r + 0.3575761 * g + 0.1804375 * b,
           0.2126729 * r + 0.7151522 * g + 0.0721750 * b,
           0.0193339 * r + 0.1191920 * g + 0.9503041 * b)
    white = (0.95047, 1.0, 1.08883)
    d = 6 / 29

    def f(t):
        return t ** (1 / 3) if t > d ** 3 else t / (3 * d * d) + 4 / 29

    fx, fy, fz = (f(v / w) for v, w in zip(xyz, white, strict=True))
    return 116 * fy - 16, 500 * (fx - fy), 200 * (fy - fz)


def ciede2000(lab1, lab2) -> float:
    """The CIEDE2000 colour difference of two L*a*b* colours (Sharma, Wu and Dalal 2005,
    kL = kC = kH = 1)."""
    (l1, a1, b1), (l2, a2, b2) = lab1, lab2
    c_bar = 0.5 * (math.hypot(a1, b1) + math.hypot(a2, b2))
    g = 0.5 * (1 - math.sqrt(c_bar ** 7 / (c_bar ** 7 + 25 ** 7)))
    a1p, a2p = (1 + g) * a1, (1 + g) * a2
    c1p, c2p = math.hypot(a1p, b1), math.hypot(a2p, b2)
    h1p = math.degrees(math.atan2(b1, a1p)) % 360 if c1p else 0.0
    h2p = math.degrees(math.atan2(b2, a2p)) % 360 if c2p else 0.0
    dlp, dcp = l2 - l1, c2p - c1p
    dhp = 0.0
    if c1p * c2p:
        dhp = h2p - h1p
        dhp = dhp - 360 if dhp > 180 else dhp + 360 if dhp < -180 else dhp
    dhh = 2 * math.sqrt(c1p * c2p) * math.sin(math.radians(dhp / 2))
    lbp, cbp = 0.5 * (l1 + l2), 0.5 * (c1p + c2p)
    if not c1p * c2p:
        hbp = h1p + h2p
    elif abs(h1p - h2p) <= 180:
        hbp = 0.5 * (h1p + h2p)
    else:
        hbp = 0.5 * (h1p + h2p + (360 if h1p + h2p < 360 else -360))
    t = (1 - 0.17 * math.cos(math.radians(hbp - 30)) + 0.24 * math.cos(math.radians(2 * hbp))
         + 0.32 * math.cos(math.radians(3 * hbp + 6)) - 0.20 * math.cos(math.radians(4 * hbp - 63)))
    d_theta = 30 * math.exp(-(((hbp - 275) / 25) ** 2))
    rc = 2 * math.sqrt(cbp ** 7 / (cbp ** 7 + 25 ** 7))
    sl = 1 + 0.015 * (lbp - 50) ** 2 / math.sqrt(20 + (lbp - 50) ** 2)
    sc, sh = 1 + 0.045 * cbp, 1 + 0.015 * cbp * t
    rt = -math.sin(math.radians(2 * d_theta)) * rc
    return math.sqrt((dlp / sl) ** 2 + (dcp / sc) ** 2 + (dhh / sh) ** 2
                     + rt * (dcp / sc) * (dhh / sh))


def closest_pair(colors: dict[str, str] | None = None) -> tuple[float, str, str]:
    """The two names whose colours are nearest by CIEDE2000, and their distance."""
    colors = CONTROLLER_COLORS if colors is None else colors
    names = list(colors)
    return min((ciede2000(lab(colors[a]), lab(colors[b])), a, b)
               for i, a in enumerate(names) for b in names[i + 1:])
