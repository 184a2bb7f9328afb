"""The passes of a planned program over the stock: where the nose engages the workpiece, how
deep each pass is along the engagement, and what a cut would refuse.

Pure numerics (may import ``microlathe_sim.machining.forces``, ``microlathe_sim.errors`` and
numpy; no MuJoCo): ``microlathe check`` runs it on the shipped pin's geometry
(:data:`DEFAULT_STOCK`) without compiling the machine, ``machine`` on the compiled model's
(:class:`~microlathe_sim.machining.process.Cutting`), so the two refuse the same passes.

The depth of a pass is measured along the tool's engagement, not radially: at each sample it
is how far the stock present at the pass's start reaches into the nose's circle, along the
nose's radius, ``r_n - min |q - c|`` over the stock's points ``q`` (``c`` the nose's centre).
Turning at radius ``r_t`` under a stock of radius ``R`` gives ``R - r_t`` (radial); a facing
pass whose nose reaches ``w`` past the face gives ``w`` (axial); a plunge (a groove) gives its
radial depth, and a profile the layer's thickness normal to the nose there. That is the
thickness of the layer the pass removes, the chip's width the force model is documented for
(:data:`~microlathe_sim.machining.forces.MAX_DEPTH_UM`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from microlathe_sim.machining.forces import CHUCK_CLEARANCE_UM, MAX_DEPTH_UM, nose_profile


@dataclass(frozen=True)
class StockGeometry:
    """The tool and the pin at the start pose, in the workpiece's frame [um].

    Attributes:
        r0_tool_um: the tool tip's distance from the spindle axis.
        a0_tool_um: the tool tip's axial position, from the pin's free end towards the chuck.
        r_stock_um: the pin's radius.
        stickout_um: how far the pin sticks out of the chuck.
    """

    r0_tool_um: float = 1005.0
    a0_tool_um: float = -100.0
    r_stock_um: float = 1000.0
    stickout_um: float = 5000.0


DEFAULT_STOCK = StockGeometry()
"""The shipped model's pin and tool (model/microlathe.xml; ``tests/test_passes.py`` checks it
against the compiled model)."""


@dataclass
class Refusal:
    """A pass a cut would refuse: the program line, what is wrong (one line), and its kind
    (``depth``, ``spindle``, ``chuck``)."""

    line: int
    kind: str
    message: str
    where: str = ""  # the file of the line


def engagement_depth_um(grid: np.ndarray, stock: np.ndarray, on_part: np.ndarray,
                        a_tool: float, r_tool: float, nose_um: float) -> float:
    """How far the stock (radius ``stock`` at axial ``grid``, solid down to the axis, where
    ``on_part``) reaches into the nose's circle of the tool at (``a_tool``, ``r_tool``), along
    the nose's radius [um]; 0 when it does not reach it."""
    ca, cr = a_tool, r_tool + nose_um  # the nose's centre
    da = grid - ca
    # each column's nearest point to the centre: level with it, or its top below it
    dist = np.hypot(da, np.maximum(cr - stock, 0.0))
    reach = np.where(on_part & (np.abs(da) < nose_um), nose_um - dist, 0.0)
    return float(max(np.max(reach, initial=0.0), 0.0))


def passes(program, motion, stock: StockGeometry, nose_um: float, *,
           max_depth_um: float = MAX_DEPTH_UM, grid_um: float = 0.5) -> tuple[dict, list]:
    """Follow the planned ``motion`` over the stock: each sample's depth along the engagement
    (0 where the nose does not cut), and every pass a cut refuses (:class:`Refusal`, the first
    sample of each pass and reason, a pass being a run of samples that cut): deeper than
    ``max_depth_um`` (its deepest sample), with the spindle stopped, or reaching the chuck.

    Returns ({``depth_um``, ``engaged``}, refusals)."""
    nose = nose_um
    L = stock.stickout_um
    grid = np.arange(-nose - 10.0, L + nose + grid_um, grid_um)
    on_grid = (grid >= 0) & (grid <= L)
    left = np.full(grid.size, stock.r_stock_um)  # the programmed surface, pass by pass
    n = motion.time_s.size
    depth = np.zeros(n)
    engaged = np.zeros(n, dtype=bool)
    rt = stock.r0_tool_um - np.asarray(motion.x_um)
    at = stock.a0_tool_um + np.asarray(motion.z_um)
    before = left.copy()  # the material at the start of the current pass
    refused: list[Refusal] = []
    seen: dict = {}  # (pass, kind) -> its refusal: each pass refused once for each reason
    n_pass = 0

    def refuse(line, kind, message):
        if (n_pass, kind) not in seen:
            seen[n_pass, kind] = Refusal(int(line), kind, message, where_at(k))
            refused.append(seen[n_pass, kind])

    def where_at(k):  # the file of sample k's line (a subroutine file's own)
        return motion.where(k, path)

    path = getattr(program, "path", "<program>")
    deepest: dict = {}  # line -> the deepest sample of a refused pass
    for k in range(n):
        lo = np.searchsorted(grid, at[k] - nose)
        hi = np.searchsorted(grid, at[k] + nose)
        cutting_now = False
        if hi > lo and rt[k] < stock.r_stock_um:
            prof = nose_profile(grid[lo:hi], at[k], rt[k], nose)
            on_part = on_grid[lo:hi]
            cutting_now = bool(np.any(on_part & (left[lo:hi] - prof > 1e-9)))
        if not cutting_now:
            if engaged[k - 1] if k else False:
                n_pass += 1
            before = left.copy()  # between passes
            continue
        d = engagement_depth_um(grid[lo:hi], before[lo:hi], on_part, at[k], rt[k], nose)
        depth[k], engaged[k] = d, True
        line = motion.line[k]
        if d > max_depth_um + 1e-6:
            deepest[n_pass] = max(deepest.get(n_pass, 0.0), d)
            refuse(line, "depth", "")
        if abs(motion.spindle_rpm[k]) < 1.0:
            refuse(line, "spindle", f"{where_at(k)}:{line}: the tool engages the workpiece "
                   "while the spindle is stopped (M3/M4 with S first)")
        if at[k] + nose > L - CHUCK_CLEARANCE_UM:
            refuse(line, "chuck", f"{where_at(k)}:{line}: the tool would reach the chuck (axial "
                   f"{at[k] / 1000:.3f} mm of a {L / 1000:g} mm stick-out)")
        left[lo:hi] = np.where(on_part, np.minimum(left[lo:hi], prof), left[lo:hi])
    for (i, kind), r in seen.items():
        if kind == "depth":
            r.message = (f"{r.where}:{r.line}: the cut is {deepest[i]:.1f} um deep (along "
                         f"the tool's engagement); the cutting model is documented up to "
                         f"{max_depth_um:g} um a pass: split it into passes")
    return {"depth_um": depth, "engaged": engaged}, refused


def nose_radius_um(program, tool_table=None, scale: float = 1.0) -> float:
    """The nose radius of the tool that cuts [um]: from ``tool_table`` (a tool.tbl path or a
    dict of tools, scaled with the program as the interpreter scales it), the program's first
    tool (its first T/M6, else the table's lowest number); without a table, or for a tool
    without a radius, the machine's own diamond (``nc.tools.DIAMOND``)."""
    from microlathe_sim.nc.tools import DIAMOND, load_table

    if tool_table is None:
        return DIAMOND.nose_radius_mm * 1e3
    tools = dict(tool_table) if isinstance(tool_table, dict) else load_table(tool_table)
    first = program.tool_changes[0].tool if program.tool_changes else min(tools)
    tool = tools.get(first, DIAMOND)
    radius_mm = tool.nose_radius_mm * scale if tool.nose_radius_mm > 0 else DIAMOND.nose_radius_mm
    return radius_mm * 1e3
