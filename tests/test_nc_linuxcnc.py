"""The interpreter against LinuxCNC itself: LinuxCNC's G7x regression tests (input and its
``expected`` canonical output, tests/data/linuxcnc/<case>/) move for move, the D0 probe, and,
where LinuxCNC's standalone interpreter ``rs274`` is installed, a live comparison."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from microlathe_sim.nc import MachineLimits, canon, parse

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "linuxcnc"
sys.path.insert(0, str(ROOT / "tools"))
import linuxcnc_compare  # noqa: E402

FULL_SIZE = MachineLimits(travel_um=1e12, feed_limit_um_s=1e12, spindle_max_rpm=1e9)
# The expected files print 4 decimals (0.05 um of rounding at full size in mm); 1 um is the
# issue's bar, 20 times that rounding and far below any layer or allowance (>= 40 um here).
TOL_MM = 1e-3

CASES = {"g71-with-g70": ("g71-with-g70.ngc", None),
         "g72-facing": ("g72-iterations-present.ngc", "zero.tbl"),
         "g72-missing-iteration": ("g72-iterations-missing.ngc", "zero.tbl"),
         "g71-endless-loop": ("g71-endless-loop.ngc", None),
         "g71-endless-loop2": ("g71-endless-loop2.ngc", None)}


@pytest.mark.parametrize("case", sorted(CASES))
def test_linuxcncs_g7x_regression_cases_move_for_move(case):
    """Every move of LinuxCNC's expected output, in order and kind, its end points (and arc
    centres) within 1 um at full size; the same number of moves."""
    name, table = CASES[case]
    text = (DATA / case / "expected").read_text()
    r = linuxcnc_compare.compare_file(DATA / case / name, text,
                                      DATA / table if table else None, TOL_MM)
    assert r["mismatch"] is None, r["mismatch"][1]
    assert r["ours"] == r["theirs"] > 4 and r["max_difference"] < TOL_MM


def test_a_broken_path_fails_the_comparison():
    """The comparison is not blind: one end point moved by 2 um is the first difference."""
    case = DATA / "g72-facing"
    theirs = canon.read_canon((case / "expected").read_text())
    moved = [canon.Move(m.kind, m.end.copy(), m.centre, m.ccw) for m in theirs]
    moved[5].end[1] += 0.002
    r = canon.compare(canon.drop_empty(moved, [0, 0]), canon.drop_empty(theirs, [0, 0]), TOL_MM)
    assert r["mismatch"] is not None and r["mismatch"][0] == 3  # two repeats dropped before


D0_PROBE = """G18 G21 G90 G94 G8
o1 sub
  G1 X10 Z0
  G1 X20 Z-10
o1 endsub
G0 X21 Z1
G71 Q1 X21 Z1 D0 I1 R0.5 F100
M2
"""


def test_the_d0_probe_never_cuts_into_the_profile():
    """Profile x = 10 - z (X10 Z0 to X20 Z-10), layers of I1 from X21, D0: every layer ends
    on the profile or outside it (LinuxCNC leaves 0 there), the X18 layer at Z-8 exactly
    (hand computed: 18 = 10 - z); the first layer at the start level X21."""
    prog = parse(D0_PROBE, "probe.ngc", limits=FULL_SIZE, g54_mm=(0.0, 0.0))
    moves = canon.program_moves(prog, origin_mm=(0.0, 0.0))
    pos = np.zeros(2)
    layers = {}
    for m in moves:
        if m.kind == "feed" and abs(m.end[0] - pos[0]) < 1e-12 and m.end[1] < pos[1] - 1e-9:
            layers.setdefault(round(m.end[0], 9), []).append(m.end[1])
        pos = m.end
    assert min(layers) >= 10 - 1e-9 and max(layers) == pytest.approx(21.0)
    for x, ends in layers.items():  # the profile is at z = 10 - x (x <= 20), the start's X
        assert all(z >= min(10 - x, 0.0) - 1e-9 for z in ends), (x, ends)
    assert min(layers[18.0]) == pytest.approx(-8.0, abs=1e-9)


# ---------------------------------------------------------------- live, against rs274

LIVE_AGREE = ["lathe_pawn.ngc", "lathe_test.ngc", "g71-endless-loop2/g71-endless-loop2.ngc",
              "../../../examples/coarse_feed.ngc", "../../../examples/finishing_pass.ngc",
              "../../../examples/micro_hat.ngc", "../../../examples/sine.ngc",
              "../../../examples/step.ngc"]
"""The programs in tests/data/ and examples/ on which Debian's rs274 (linuxcnc-uspace
2.9.0~pre1) and this interpreter agree; docs/nc.md lists why the others differ."""


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("rs274") is None,
                    reason="LinuxCNC's rs274 is not installed (apt-get install linuxcnc-uspace)")
@pytest.mark.parametrize("name", LIVE_AGREE)
def test_live_against_linuxcncs_rs274(name):
    path = (DATA / name).resolve()
    try:
        text = linuxcnc_compare.linuxcnc_canon(path, None)
    except subprocess.TimeoutExpired:
        pytest.skip(f"rs274 did not finish {name} in 20 s")
    r = linuxcnc_compare.compare_file(path, text, None, TOL_MM)
    assert r["mismatch"] is None, r["mismatch"][1]
