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

CONTROLLER_COLORS = {**{n: controller_spec.colour(n) for n in controller_spec.NAMES},
                     **SERIES_COLORS}
"""Every fixed colour, by controller or series name (hex RGB; matplotlib's tab10 and tab20)."""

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
