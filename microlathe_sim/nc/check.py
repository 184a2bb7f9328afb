"""``microlathe check``: a program interpreted and planned, every problem listed, nothing run.

Pure numerics (may import the parser and the planner).
"""

from __future__ import annotations

import re
from pathlib import Path

from microlathe_sim.nc.parser import Program, ProgramError, lathe_um, load
from microlathe_sim.nc.planner import MAX_DURATION_S, plan

_AT = re.compile(r"^(?P<where>.*?):(?P<line>\d+)(?::\d+)?: (?P<msg>.*)$")


def group_warnings(warnings: list[str]) -> list[dict]:
    """The warnings grouped by their message (what follows the file and line), each with its
    count and lines, in order of first appearance."""
    groups: dict[str, dict] = {}
    for w in warnings:
        m = _AT.match(w)
        msg, line = (m.group("msg"), int(m.group("line"))) if m else (w, None)
        g = groups.setdefault(msg, {"message": msg, "count": 0, "lines": []})
        g["count"] += 1
        if line is not None:
            g["lines"].append(line)
    return list(groups.values())


def check(path: str | Path, *, scale: float = 1.0, servo_period_s: float = 0.005,
          max_duration_s: float = MAX_DURATION_S, tool_table=None,
          subroutine_path: list | None = None, passes=None) -> dict:
    """Interpret and plan ``path`` without simulating: its duration, extents, feeds clamped,
    tool changes, warnings (grouped) and every problem found (each line in error is skipped
    and the rest read on).

    ``extents``: the path's X (radius) and Z range in mm, as lathe coordinates of the default
    G54 (X from the spindle axis, Z from the pin's face); ``extents_slides`` the slides'
    displacements from the start pose; with a scale, ``extents_as_written`` divides
    ``extents`` by it. ``passes``: a function (program, motion) -> the messages of every pass
    a cut would refuse (``machining.passes``; the nc layer cannot import it): listed in
    ``machine_refuses`` and among the warnings."""
    problems: list[str] = []
    try:
        program = load(path, scale=scale, problems=problems, tool_table=tool_table,
                       subroutine_path=subroutine_path)
    except ProgramError as err:  # the file as a whole: not text, an O-block never closed
        problems.append(str(err))
        program = Program(str(path), [], [])
    out: dict = {"program": str(path), "scale": scale, "problems": problems,
                 "moves": sum(s.kind != "dwell" for s in program.segments),
                 "dwells": sum(s.kind == "dwell" for s in program.segments),
                 "warnings": group_warnings(program.warnings),
                 "feeds_clamped": sum("clamped" in w and "feed" in w for w in program.warnings),
                 "spindle_rpm": sorted({e.rpm for e in program.spindle}),
                 "duration_s": None, "extents": None}
    out["tool_changes"] = [{"line": c.line, "tool": c.tool, "description": c.description}
                           for c in program.tool_changes]
    lo, hi = program.bounds_um()
    a, b = lathe_um(lo), lathe_um(hi)  # the slides' axes run against the lathe's
    out["extents"] = {"x_mm": [min(a[0], b[0]) / 1000, max(a[0], b[0]) / 1000],
                      "z_mm": [min(a[1], b[1]) / 1000, max(a[1], b[1]) / 1000]}
    out["extents_slides"] = {"x_mm": [lo[0] / 1000, hi[0] / 1000],
                             "z_mm": [lo[1] / 1000, hi[1] / 1000]}
    if scale != 1.0:
        out["extents_as_written"] = {k: [v / scale for v in vals]
                                     for k, vals in out["extents"].items()}
    if not problems:
        try:
            motion = plan(program, servo_period_s, max_duration_s=max_duration_s)
            out["duration_s"] = float(motion.duration_s)
        except ProgramError as err:
            problems.append(str(err))
        else:
            if passes is not None:
                refused = list(passes(program, motion))
                out["machine_refuses"] = refused
                out["warnings"] = group_warnings(program.warnings + refused)
    return out


def render(result: dict) -> str:
    """The human-readable report of :func:`check`."""
    e = result["extents"]
    lines = [f"{result['program']}: {result['moves']} moves, {result['dwells']} dwells"
             + (f", scaled by {result['scale']:g}" if result["scale"] != 1.0 else "")]
    if result["duration_s"] is not None:
        lines.append(f"  duration {result['duration_s']:.3f} s (planned, not simulated)")
    text = (f"  X {e['x_mm'][0]:.4f} to {e['x_mm'][1]:.4f} mm, Z {e['z_mm'][0]:.4f} to "
            f"{e['z_mm'][1]:.4f} mm (X radius from the spindle axis, Z from the pin's face)")
    if "extents_as_written" in result:
        w = result["extents_as_written"]
        text += (f" (as written: X {w['x_mm'][0]:.4g} to {w['x_mm'][1]:.4g}, Z "
                 f"{w['z_mm'][0]:.4g} to {w['z_mm'][1]:.4g} mm)")
    lines.append(text)
    for c in result.get("tool_changes", []):
        lines.append(f"  tool change at line {c['line']}: T{c['tool']} ({c['description']})")
    if result["spindle_rpm"]:
        lines.append("  spindle " + ", ".join(f"{r:g}" for r in result["spindle_rpm"]) + " rpm")
    for w in result["warnings"]:
        where = (f" (lines {', '.join(map(str, w['lines'][:8]))}"
                 + (" ..." if len(w["lines"]) > 8 else "") + ")") if w["lines"] else ""
        lines.append(f"  warning x{w['count']}: {w['message']}{where}")
    for p in result["problems"]:
        lines.append(f"  problem: {p}")
    n = len(result["problems"])
    lines.append(f"  {n} problem{'s' if n != 1 else ''}")
    return "\n".join(lines)
