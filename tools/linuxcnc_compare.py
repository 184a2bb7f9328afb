"""Compare this interpreter's path for a program with LinuxCNC's, move for move.

    python tools/linuxcnc_compare.py FILE.ngc [--expected CANON] [--tool-table TBL]
        [--table-units mm|inch] [--start-pose]

LinuxCNC's side is a canonical output file (``--expected``, e.g. a regression test's
``expected``) or, without it, a live run of LinuxCNC's standalone interpreter ``rs274 -g``
(Debian's linuxcnc-uspace). The program is read at full size (no travel or feed limits) and
the moves compared in mm (a G20 program's inches converted on both sides): end points (and
arc centres) within ``--tol`` (default 0.001 mm, 1 um), and the Hausdorff distance of the
two feed paths. Exit 0 when they agree,
1 when they differ, 2 on bad input.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from microlathe_sim.nc import LATHE_ZERO_MM, MachineLimits, ProgramError, canon, load  # noqa: E402

FULL_SIZE = MachineLimits(travel_um=1e12, feed_limit_um_s=1e12, spindle_max_rpm=1e9)


INCH_MM = 25.4
"""rs274 standalone is an inch machine: its tool table and parameter file are in inches."""


def converted_table(src: Path, out: Path, factor: float) -> Path:
    """A copy of tool table ``src`` with its X, Z and D (lengths) multiplied by ``factor``."""
    def conv(m):
        return f"{m.group(1)}{float(m.group(2)) * factor:.6f}"

    lines = []
    for line in src.read_text().splitlines():
        body, sep, comment = line.partition(";")
        lines.append(re.sub(r"\b([XZDxzd])([-+]?\d*\.?\d+)", conv, body) + sep + comment)
    out.write_text("\n".join(lines) + "\n")
    return out


def linuxcnc_canon(path: Path, tool_table: Path | None, timeout_s: float = 20.0, *,
                   start_pose: bool = False, table_in_mm: bool = False) -> str:
    """``rs274 -g`` of the program (run in its folder, as LinuxCNC's tests do). ``start_pose``:
    G54 set (a parameter file) so that rs274 starts where this simulator starts, the default
    G54's X1.005 Z0.1; ``table_in_mm``: the table is this simulator's (mm), handed to rs274 in
    inches."""
    exe = shutil.which("rs274")
    if exe is None:
        raise FileNotFoundError("rs274 is not installed (apt-get install linuxcnc-uspace)")
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [exe, "-g"]
        if tool_table:
            table = converted_table(tool_table, Path(tmp) / "inch.tbl", 1 / INCH_MM) \
                if table_in_mm else tool_table.resolve()
            cmd += ["-t", str(table)]
        if start_pose:
            var = Path(tmp) / "start.var"
            x, z = (v / INCH_MM for v in LATHE_ZERO_MM)  # G54: machine mm, in inches
            var.write_text(f"5220\t1.0\n5221\t{x:.10f}\n5222\t0.0\n5223\t{z:.10f}\n")
            cmd += ["-v", str(var)]
        done = subprocess.run(cmd + [path.name], cwd=path.parent, capture_output=True,
                              text=True, timeout=timeout_s, stdin=subprocess.DEVNULL)
    return done.stdout + done.stderr


def compare_file(path: Path, expected: str, tool_table: Path | None, tol: float, *,
                 start_pose: bool = False) -> dict:
    """Our moves and the canonical output's, in machine coordinates (zero where both start):
    G54 at the origin (rs274 without a parameter file), or, ``start_pose``, at this
    simulator's default (the program starts at X1.005 Z0.1)."""
    prog = load(path, tool_table=tool_table, limits=FULL_SIZE,
                g54_mm=None if start_pose else (0.0, 0.0),
                subroutine_path=[path.parent / "macros"])
    start = np.zeros(2)  # both start at machine zero
    ours = canon.drop_empty(canon.program_moves(prog, origin_mm=(0.0, 0.0)), start)
    theirs = canon.drop_empty(canon.read_canon(expected, in_mm=True), np.zeros(2))
    result = canon.compare(ours, theirs, tol)
    ends = np.array([start] + [m.end for m in theirs])
    length = float(np.linalg.norm(np.diff(ends, axis=0), axis=1).sum()) * 1.6  # arcs: < pi/2
    result["hausdorff"] = canon.hausdorff(ours, theirs, start, step=max(tol, length / 3000))
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("program", type=Path)
    ap.add_argument("--expected", type=Path, help="LinuxCNC's canonical output (default: "
                    "run rs274 -g)")
    ap.add_argument("--tool-table", type=Path)
    ap.add_argument("--table-units", choices=("mm", "inch"), default="mm",
                    help="the tool table's length unit: mm (this simulator's, the default) or "
                         "inch (a LinuxCNC sim configuration's); each side gets it in its own")
    ap.add_argument("--start-pose", action="store_true",
                    help="start rs274 where this simulator starts (the default G54's X1.005 "
                         "Z0.1), for programs written for the micro-lathe")
    ap.add_argument("--tol", type=float, default=1e-3, help="mm (default 0.001)")
    a = ap.parse_args(argv)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            ours_table = a.tool_table
            if a.tool_table and a.table_units == "inch":
                ours_table = converted_table(a.tool_table, Path(tmp) / "mm.tbl", INCH_MM)
            text = a.expected.read_text() if a.expected else linuxcnc_canon(
                a.program, a.tool_table, start_pose=a.start_pose,
                table_in_mm=a.table_units == "mm")
            r = compare_file(a.program, text, ours_table, a.tol, start_pose=a.start_pose)
    except (ProgramError, OSError, subprocess.TimeoutExpired) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"{a.program}: {r['moves']} moves compared (ours {r['ours']}, LinuxCNC's "
          f"{r['theirs']}), largest difference {r['max_difference']:.6f}, Hausdorff distance "
          f"of the feed paths {r['hausdorff']:.6f}")
    if r["mismatch"]:
        print("first difference:", r["mismatch"][1])
        return 1
    print("agree")
    return 0


if __name__ == "__main__":
    sys.exit(main())
