"""Compare this interpreter's path for a program with LinuxCNC's, move for move.

    python tools/linuxcnc_compare.py FILE.ngc [--expected CANON] [--tool-table TBL]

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
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from microlathe_sim.nc import MachineLimits, ProgramError, canon, load  # noqa: E402

FULL_SIZE = MachineLimits(travel_um=1e12, feed_limit_um_s=1e12, spindle_max_rpm=1e9)


def linuxcnc_canon(path: Path, tool_table: Path | None, timeout_s: float = 20.0) -> str:
    """``rs274 -g`` of the program (run in its folder, as LinuxCNC's tests do)."""
    exe = shutil.which("rs274")
    if exe is None:
        raise FileNotFoundError("rs274 is not installed (apt-get install linuxcnc-uspace)")
    cmd = [exe, "-g"] + (["-t", str(tool_table.resolve())] if tool_table else []) + [path.name]
    done = subprocess.run(cmd, cwd=path.parent, capture_output=True, text=True,
                          timeout=timeout_s, stdin=subprocess.DEVNULL)
    return done.stdout + done.stderr


def compare_file(path: Path, expected: str, tool_table: Path | None, tol: float) -> dict:
    prog = load(path, tool_table=tool_table, limits=FULL_SIZE, g54_mm=(0.0, 0.0),
                subroutine_path=[path.parent / "macros"])
    start = np.zeros(2)  # rs274 starts at the origin: G54 at the start pose here too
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
    ap.add_argument("--tol", type=float, default=1e-3, help="mm (default 0.001)")
    a = ap.parse_args(argv)
    try:
        text = a.expected.read_text() if a.expected else linuxcnc_canon(a.program,
                                                                        a.tool_table)
        r = compare_file(a.program, text, a.tool_table, a.tol)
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
