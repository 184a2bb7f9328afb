"""One palette and one naming for controllers and signals, shared by figures and recordings.

Pure data (no imports from the package): each controller of a run keeps its colour everywhere.
"""

from __future__ import annotations

CONTROLLER_COLORS = {"pi": "#1f77b4", "rm": "#d62728", "rm_best": "#2ca02c",
                     "rm_tustin": "#9467bd", "rm_r1": "#ff7f0e", "none": "#7f7f7f"}
"""Matplotlib's tab10 colours, one per controller (hex RGB)."""


def rgb(hex_color: str) -> tuple[int, int, int]:
    """``#rrggbb`` as an (r, g, b) tuple of 0-255 integers (rerun's colour form)."""
    h = hex_color.lstrip("#")
    return int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16)
