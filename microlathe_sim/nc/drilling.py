"""LinuxCNC's drilling cycles on the spindle axis (G73, G81-G83, G85, G86, G89 under G17,
drilling along Z): the moves of one hole, as LinuxCNC's ``convert_cycle_g8x`` makes them
(checked move for move against its standalone interpreter ``rs274 -g``). Pure numerics.

A hole is drilled from the retract level ``r`` to the ``bottom`` and left at ``clear`` (the
initial level under G98, ``r`` under G99). An op is ``("rapid", z)``, ``("feed", z)``,
``("dwell", seconds)``, ``("spindle_stop",)`` or ``("spindle_start",)``; the x of the hole
does not change within it. G84 (tapping), G87 (back boring) and G88 (boring with a manual
retract) are not drilled here: they need a spindle reversal or an operator.
"""

from __future__ import annotations

import math

DRILL_CYCLES = ("G73", "G81", "G82", "G83", "G85", "G86", "G89")
RAPID_DELTA_UM = 254.0
"""LinuxCNC's G73/G83 clearance (G83_RAPID_DELTA): 0.010 inch, 0.254 mm under G21 too."""
MAX_PECKS = 10_000
"""The most pecks of one G73/G83 hole (a Q far smaller than the depth is refused)."""
NEEDS_Q = ("G73", "G83")
READS_P = ("G82", "G86", "G89")


def hole_ops(code: str, r: float, bottom: float, clear: float, *, q_um: float = 0.0,
             p_s: float = 0.0, delta_um: float = RAPID_DELTA_UM) -> list[tuple]:
    """The ops of one hole of cycle ``code``, from the retract level ``r`` (where the tool
    is) to ``bottom`` and back to ``clear`` [um along Z]."""
    ops: list[tuple] = []
    if code in NEEDS_Q:
        if (r - bottom) / q_um > MAX_PECKS:
            raise ValueError(f"{code} Q: more than {MAX_PECKS} pecks (Q far smaller than the "
                             "depth)")
        depth = r - q_um
        while depth > bottom:  # LinuxCNC: each peck Q deeper, the last to the bottom
            ops.append(("feed", depth))
            if code == "G83":  # back out to R, then rapid down to just above the last depth
                ops.append(("rapid", r))
                ops.append(("rapid", depth + delta_um))
            else:  # G73: a chip break, back by the clearance only
                ops.append(("rapid", depth + delta_um))
            depth -= q_um
        ops.append(("feed", bottom))
        ops.append(("rapid", clear))
    elif code in ("G81", "G82"):
        ops.append(("feed", bottom))
        if code == "G82":
            ops.append(("dwell", p_s))
        ops.append(("rapid", clear))
    elif code == "G85":  # fed out to R, then rapid to the clear level
        ops += [("feed", bottom), ("feed", r), ("rapid", clear)]
    elif code == "G89":  # fed out to the clear level itself (rs274: so under G98 too)
        ops += [("feed", bottom), ("dwell", p_s), ("feed", clear)]
    elif code == "G86":  # the spindle stopped for the rapid out
        ops += [("feed", bottom), ("dwell", p_s), ("spindle_stop",), ("rapid", clear),
                ("spindle_start",)]
    else:
        raise ValueError(f"unknown drilling cycle {code}")
    return ops


def check_levels(code: str, r: float, bottom: float, q_um: float) -> str | None:
    """What LinuxCNC refuses in a hole's levels, or None."""
    if not all(math.isfinite(v) for v in (r, bottom)):
        return "its levels are not finite"
    if bottom > r:
        return "the bottom Z is above the retract level R (LinuxCNC refuses it)"
    if code in NEEDS_Q and not q_um > 0:
        return f"{code} needs Q > 0 (the peck depth)"
    return None
