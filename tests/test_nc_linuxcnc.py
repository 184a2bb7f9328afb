"""The interpreter against LinuxCNC itself: LinuxCNC's G7x, lathe-comp (nose radius
compensation) and G76 regression tests (input and its ``expected`` canonical output,
tests/data/linuxcnc/<case>/) move for move, the D0 probe, a G42 entry into a concave corner
computed by hand, and, where LinuxCNC's standalone interpreter ``rs274`` is installed, a live
comparison."""

import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from microlathe_sim.nc import MachineLimits, ProgramError, canon, g7x, parse

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "linuxcnc"
sys.path.insert(0, str(ROOT / "tools"))
import linuxcnc_compare  # noqa: E402

FULL_SIZE = MachineLimits(travel_um=1e12, feed_limit_um_s=1e12, spindle_max_rpm=1e9)
# The expected files print 4 decimals (0.05 um of rounding at full size in mm); 1 um is the
# issue's bar, 20 times that rounding and far below any layer or allowance (>= 40 um here).
TOL_MM = 1e-3
INCH_TOL_MM = TOL_MM + 25.4 * 5e-5
"""A G20 program's canonical output prints 4 decimals of an inch: up to half a digit, 1.27 um,
of rounding on LinuxCNC's side, then the same 1 um bar (1.27 + 1 um stays below the smallest
difference the cases test for, a nose radius of 1.27 mm at full size)."""

CASES = {"g71-with-g70": ("g71-with-g70.ngc", None),
         "g72-facing": ("g72-iterations-present.ngc", "zero.tbl"),
         "g72-missing-iteration": ("g72-iterations-missing.ngc", "zero.tbl"),
         "g71-endless-loop": ("g71-endless-loop.ngc", None),
         "g71-endless-loop2": ("g71-endless-loop2.ngc", None),
         "lathe-comp": ("test.ngc", "inch:test.tbl"),
         "g76": ("g76only.ngc", "inch-no-offsets:test.tbl")}
"""case: (program, tool table): a table of ours (mm) by name, or LinuxCNC's own (inches, as
rs274 reads tables) converted to mm by :func:`mm_table`, its offsets dropped where a G43
applies one (LinuxCNC's canonical positions leave the tool length offset out)."""


def mm_table(src: Path, out_dir: Path, *, offsets: bool = True) -> Path:
    """A copy of one of LinuxCNC's tool tables, whose lengths rs274 reads in inches, in mm as
    this simulator reads tables: X, Y, Z, U, V, W and D times 25.4 (angles I, J and the
    orientation Q as they are); ``offsets=False`` leaves the offsets out (D kept)."""
    def word(m):
        letter, value = m.group(1), float(m.group(2))
        if letter != "D" and not offsets:
            return ""
        return f"{letter}{value * 25.4:.10g}"

    lines = []
    for raw in src.read_text().splitlines():
        body, sep, comment = raw.partition(";")
        lines.append(re.sub(r"(?<![A-Za-z])([XYZUVWD])([-+]?[0-9.]+)", word, body) + sep +
                     comment)
    out = out_dir / (src.stem + "_mm.tbl")
    out.write_text("\n".join(lines) + "\n")
    return out


def case_table(case: str, table: str | None, tmp_path: Path) -> tuple[Path | None, float]:
    """The tool table (mm) for a case and the tolerance its output's precision allows."""
    if table is None or ":" not in table:
        return (DATA / table if table else None), TOL_MM
    kind, name = table.split(":")
    return mm_table(DATA / case / name, tmp_path, offsets=kind == "inch"), INCH_TOL_MM


def test_mm_table_scales_the_lengths_of_linuxcncs_inch_table(tmp_path):
    """lathe-comp's test.tbl: T6 Z0.5 X0.5 D0.1 (inches) becomes 12.7 mm offsets and a
    1.27 mm nose radius, its orientation 6 kept; without offsets only the nose is left."""
    from microlathe_sim.nc.tools import load_table
    t6 = load_table(mm_table(DATA / "lathe-comp" / "test.tbl", tmp_path))[6]
    assert (t6.x_mm, t6.z_mm, t6.nose_radius_mm, t6.orientation) == \
        pytest.approx((12.7, 12.7, 1.27, 6))
    bare = load_table(mm_table(DATA / "lathe-comp" / "test.tbl", tmp_path, offsets=False))[6]
    assert (bare.x_mm, bare.z_mm, bare.nose_radius_mm) == pytest.approx((0.0, 0.0, 1.27))


@pytest.mark.parametrize("case", sorted(CASES))
def test_linuxcncs_regression_cases_move_for_move(case, tmp_path):
    """Every move of LinuxCNC's expected output, in order and kind, its end points (and arc
    centres) within 1 um at full size (plus the printed rounding of an inch program); the
    same number of moves."""
    name, table = CASES[case]
    text = (DATA / case / "expected").read_text()
    tbl, tol = case_table(case, table, tmp_path)
    r = linuxcnc_compare.compare_file(DATA / case / name, text, tbl, tol)
    assert r["mismatch"] is None, r["mismatch"][1]
    assert r["ours"] == r["theirs"] > 4 and r["max_difference"] < tol


@pytest.mark.parametrize("case", ["lathe-comp", "g76"])
def test_inch_cases_print_as_linuxcnc_prints_them(case, tmp_path):
    """Stricter than the tolerance: every end point (and arc centre) of ours, in inches rounded
    to the 4 decimals rs274 prints, is the printed value, for all the moves."""
    name, table = CASES[case]
    tbl, _ = case_table(case, table, tmp_path)
    prog = linuxcnc_compare.load(DATA / case / name, tool_table=tbl, limits=FULL_SIZE,
                                 g54_mm=(0.0, 0.0))
    ours = canon.drop_empty(canon.program_moves(prog, origin_mm=(0.0, 0.0)), np.zeros(2))
    theirs = canon.read_canon((DATA / case / "expected").read_text())  # inches, as printed
    theirs = canon.drop_empty(theirs, np.zeros(2))
    assert len(ours) == len(theirs) > 20

    def printed(m):
        pts = [m.end] + ([m.centre] if m.kind == "arc" else [])
        return np.round(np.concatenate(pts) / 25.4, 4)

    for i, (a, b) in enumerate(zip(ours, theirs, strict=True)):
        want = np.concatenate([b.end] + ([b.centre] if b.kind == "arc" else []))
        assert a.kind == b.kind and np.array_equal(printed(a), np.round(want, 4)), i


def test_lathe_comp_compares_nose_paths_not_the_contour(tmp_path):
    """The lathe-comp comparison sees the compensation: the same program with G41/G42 taken
    out (the contour, uncompensated) differs from LinuxCNC's expected output first at the
    first compensated move (move 10, line 21: the G41 entry), by at least the nose radius
    (1.27 mm; up to 2 r where the orientation's shift adds to the offset)."""
    program = (DATA / "lathe-comp" / "test.ngc").read_text()
    bare = tmp_path / "bare.ngc"
    bare.write_text(re.sub(r"^g4[12]$", "", program, flags=re.M))
    r = linuxcnc_compare.compare_file(bare, (DATA / "lathe-comp" / "expected").read_text(),
                                      mm_table(DATA / "lathe-comp" / "test.tbl", tmp_path),
                                      INCH_TOL_MM)
    assert r["mismatch"] is not None and r["mismatch"][0] == 9, r["mismatch"]
    assert 1.27 - 1e-6 <= r["max_difference"] <= 2 * 1.27 + 1e-6


ENTRY = "G18 G20\nT2 M6\nG0 X1.5 Z1\nG42\nG1 X1 Z0.5 F100\nG1 Z-1\nG40\nG53 G0 X0.5 Z0.5\nM2\n"
"""A G42 entry at 45 degrees into the concave corner of a straight along -Z, with tool 2 of
LinuxCNC's sim lathe table (D0.1 inch: r = 0.05 in, orientation 2)."""


def test_a_g42_entry_into_a_concave_corner_ends_where_linuxcnc_puts_it(tmp_path):
    """convert_straight_comp1 ends the entry's nose r from (X1, Z0.5), perpendicular to the
    45 degree line from the tool's point; at the concave corner (90 + 45 degrees inside)
    convert_straight_comp2 moves that end back along the entry's offset by r tan(22.5 deg),
    onto the Z-1 straight's offset at X1 + r. By hand: the nose at X1 + r, Z0.5 - r tan(22.5
    deg); the control point (orientation 2) r lower in both: X1, Z0.5 - r (1 + tan(22.5 deg))
    = 0.42929 in (rs274 prints 0.4293); the straight's end X1, Z-1 - r; the exit at G53's
    X0.5 Z0.5."""
    path = tmp_path / "entry.ngc"
    path.write_text(ENTRY)
    tbl = mm_table(DATA / "lathe.tbl", tmp_path)
    prog = linuxcnc_compare.load(path, tool_table=tbl, limits=FULL_SIZE, g54_mm=(0.0, 0.0))
    moves = canon.drop_empty(canon.program_moves(prog, origin_mm=(0.0, 0.0)), np.zeros(2))
    r = 0.05 * 25.4
    want = [(38.1, 25.4), (25.4, 12.7 - r * (1 + math.tan(math.pi / 8))), (25.4, -25.4 - r),
            (12.7, 12.7)]
    np.testing.assert_allclose([m.end for m in moves], want, atol=1e-9)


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
              "../../../examples/step.ngc", "lathe_g7x_face_boring.ngc",
              "lathe_g7x_quadrants.ngc", "threading.ngc", "lathe_g70_71_demo.ngc"]
"""The programs in tests/data/ and examples/ on which Debian's rs274 (linuxcnc-uspace
2.9.0~pre1) and this interpreter agree; docs/nc.md lists why the others differ."""

PRE1 = {"lathe_g7x_face_boring.ngc", "lathe_g7x_quadrants.ngc", "lathe_g70_71_demo.ngc"}
"""Read as the pre-release (g7x.LINUXCNC_G7X): G71/G72 profiles that end off the start's X
(Z), which this rs274 closes after the finishing allowance, LinuxCNC's master before; G70
under G42.1, which this rs274 compensates as one path, master pass by pass."""
INCH = {"threading.ngc"}
"""G20 programs: rs274 prints 4 decimals of an inch (INCH_TOL_MM)."""
STORED = ["lathe_g7x_face_boring", "lathe_g7x_quadrants", "threading", "lathe_g70_71_demo"]
"""rs274's output stored in tests/data/linuxcnc/live/ (SOURCE.md), compared without rs274."""


def rs274_setup(name: str, monkeypatch) -> float:
    """The G7x version rs274 2.9.0~pre1 is for ``name`` (set), and the tolerance."""
    if name in PRE1:
        monkeypatch.setattr(g7x, "LINUXCNC_G7X", "2.9.0~pre1")
    return INCH_TOL_MM if name in INCH else TOL_MM


NO_RS274 = pytest.mark.skipif(shutil.which("rs274") is None, reason="LinuxCNC's rs274 is not "
                              "installed (apt-get install linuxcnc-uspace)")


def live(path: Path, rs274_table: Path | None, our_table: Path | None, tol: float) -> dict:
    """rs274 -g on the program (with LinuxCNC's table), compared with ours (with our copy)."""
    try:
        text = linuxcnc_compare.linuxcnc_canon(path, rs274_table)
    except subprocess.TimeoutExpired:
        pytest.skip(f"rs274 did not finish {path.name} in 20 s")
    return linuxcnc_compare.compare_file(path, text, our_table, tol)


@pytest.mark.slow
@NO_RS274
@pytest.mark.parametrize("name", LIVE_AGREE)
def test_live_against_linuxcncs_rs274(name, monkeypatch, tmp_path):
    tol = rs274_setup(name, monkeypatch)
    r = live((DATA / name).resolve(), DATA / "lathe.tbl", mm_table(DATA / "lathe.tbl", tmp_path),
             tol)
    assert r["mismatch"] is None, r["mismatch"][1]


def stored(name: str, tmp_path: Path) -> dict:
    """Ours against rs274's stored output for tests/data/linuxcnc/<name>.ngc."""
    text = (DATA / "live" / f"{name}.expected").read_text()
    tol = INCH_TOL_MM if f"{name}.ngc" in INCH else TOL_MM
    return linuxcnc_compare.compare_file(DATA / f"{name}.ngc", text,
                                         mm_table(DATA / "lathe.tbl", tmp_path), tol)


@pytest.mark.parametrize("name", STORED)
def test_stored_rs274_output_move_for_move(name, monkeypatch, tmp_path):
    """Every move of rs274's stored output, in order and kind, its end points (and arc
    centres) within 1 um at full size (plus an inch program's printed rounding); as many
    moves (each has more than 80)."""
    tol = rs274_setup(f"{name}.ngc", monkeypatch)
    r = stored(name, tmp_path)
    assert r["mismatch"] is None, r["mismatch"][1]
    assert r["ours"] == r["theirs"] > 80 and r["max_difference"] < tol


@pytest.mark.parametrize("name, move, line", [("lathe_g7x_face_boring", 2, 13),
                                              ("lathe_g7x_quadrants", 10, 16)])
def test_master_offsets_the_closing_move_by_the_allowance(name, move, line, tmp_path):
    """The one difference between LinuxCNC's master and this rs274 in these programs: read as
    master (the default), the first layer above the profile's end stops short of rs274's by
    the allowance D0.5 exactly (the closing move offset with the profile), at the same move
    (the programs' G72 (line 13), G71 (line 16)), and nowhere by more."""
    r = stored(name, tmp_path)
    assert r["mismatch"] is not None and r["mismatch"][0] == move, r["mismatch"]
    assert f"(line {line})" in r["mismatch"][1]
    assert r["max_difference"] == pytest.approx(0.5, abs=TOL_MM)


def test_g70_under_g42_1_reads_as_master_or_as_the_pre_release(monkeypatch, tmp_path):
    """lathe_g70_71_demo's G70 (line 31, from X15 Z-37.59 after the G71.2, to the start
    X15 Z3.041; G42.1 D0.3 L2: r = 0.15 mm, orientation 2, its control point r below the nose
    in X and Z). Master: the rapid to the start is not compensated, X15 Z3.041 itself (move
    175). The pre-release, by hand: the entry along +Z ends with the nose r off the start
    (X14.85 Z3.041), drawn as it is, control point X14.7 Z2.891; then the tool goes to the
    nose at the profile's end X15 Z-38.1: X14.85 Z-38.25; rs274's output agrees with both."""
    def g70_moves():
        r = stored("lathe_g70_71_demo", tmp_path)
        prog = linuxcnc_compare.load(DATA / "lathe_g70_71_demo.ngc",
                                     tool_table=mm_table(DATA / "lathe.tbl", tmp_path),
                                     limits=FULL_SIZE, g54_mm=(0.0, 0.0))
        moves = canon.drop_empty(canon.program_moves(prog, origin_mm=(0.0, 0.0)), np.zeros(2))
        return r, [m.end for m in moves[175:177]]

    r, ends = g70_moves()
    assert r["mismatch"][0] == 175
    np.testing.assert_allclose(ends[0], (15.0, 3.041), atol=1e-9)
    monkeypatch.setattr(g7x, "LINUXCNC_G7X", "2.9.0~pre1")
    r, ends = g70_moves()
    assert r["mismatch"] is None, r["mismatch"][1]
    np.testing.assert_allclose(ends, [(14.7, 2.891), (14.85, -38.25)], atol=1e-9)


def test_threading_prints_as_rs274_prints_it(tmp_path):
    """Stricter than the tolerance: every end point of ours in inches, rounded to the 4
    decimals rs274 prints, is the printed value (480 moves of G33 passes whose Z start is
    0.7 + (0.0375 - depth) tan 29 deg)."""
    prog = linuxcnc_compare.load(DATA / "threading.ngc", tool_table=None, limits=FULL_SIZE,
                                 g54_mm=(0.0, 0.0))
    ours = canon.drop_empty(canon.program_moves(prog, origin_mm=(0.0, 0.0)), np.zeros(2))
    theirs = canon.read_canon((DATA / "live" / "threading.expected").read_text())
    theirs = canon.drop_empty(theirs, np.zeros(2))
    assert len(ours) == len(theirs) == 480
    for i, (a, b) in enumerate(zip(ours, theirs, strict=True)):
        assert a.kind == b.kind and np.array_equal(np.round(a.end / 25.4, 4),
                                                   np.round(b.end, 4)), i


@NO_RS274
@pytest.mark.parametrize("name", ["lathecomp.ngc", "entry.ngc"])
def test_live_nose_radius_compensation_against_rs274(name, tmp_path):
    """lathecomp.ngc (G42 and G41 with tools 2 and 7 of the sim lathe's table) and the G42
    entry above, rs274 given LinuxCNC's inch table, this interpreter its mm copy: move for
    move within 1 um plus the inch output's rounding."""
    path = DATA / name
    if name == "entry.ngc":
        path = tmp_path / name
        path.write_text(ENTRY)
    r = live(path.resolve(), DATA / "lathe.tbl", mm_table(DATA / "lathe.tbl", tmp_path),
             INCH_TOL_MM)
    assert r["mismatch"] is None, r["mismatch"][1]
    assert r["ours"] == r["theirs"] >= 4


BRANCHES = {
    "arc_entry_g42": (
        "G18 G21 G90\nG0 X12 Z3\nG42.1 D1 L2\nG2 X10 Z0 R3 F100\nG1 Z-5\nG3 X8 Z-7 R2\n"
        "G1 Z-10\nG2 X12 Z-14 R4\nG1 X14\nG0 X16 Z-16\nG1 Z-20\nG40\nG0 X20\nM2\n"),
    "g41_arcs_and_a_g0_corner": (
        "G18 G21 G90\nG0 X5 Z5\nG41.1 D0.8 L3\nG1 X4 Z2 F100\nG1 X6 Z0\nG2 X8 Z-2 R2\n"
        "G3 X10 Z-4 R2\nG2 X6 Z-8 R3\nG1 X6 Z-12\nG3 X10 Z-16 I4 K0\nG0 X12\nG1 Z-18\n"
        "G2 X12 Z-22 R2.5\nG1 X8 Z-24\nG40\nG1 X15 Z-24\nM2\n"),
    "g42_steps_and_arcs": (
        "G18 G21 G90\nG0 X10 Z5\nG42.1 D2 L0\nG1 X8 Z2 F100\nG1 Z-3\nG1 X6\nG1 Z-6\n"
        "G1 X9 Z-8\nG3 X9 Z-12 R2.5\nG2 X5 Z-14 R3\nG1 X5 Z-18\nG1 X9\nG40\nG0 X12 Z0\n"
        "M2\n"),
    "orientation_9_arc_entry": (
        "G18 G21 G90\nG0 X2 Z10\nG41.1 D1 L9\nG3 X6 Z6 R4 F100\nG2 X10 Z2 I4 K0\n"
        "G1 X10 Z-2\nG2 X14 Z-6 R4\nG3 X14 Z-10 R2\nG1 X16 Z-12\nM2\n"),
    "g41_inside_a_small_arc": (
        "G18 G21 G90\nG0 X12 Z3\nG41.1 D2 L2\nG1 X10 Z1 F100\nG3 X10 Z-1 R1.5\nG1 Z-9\n"
        "G40\nG0 X14\nM2\n"),
    "zero_radius_and_moves_of_no_length": (
        "G18 G21 G90\nG0 X15 Z10\nG42.1 D0 L2\nG1 X10 Z5 F100\nG1 Z-10\nG40\nG0 X16\n"
        "G0 X15 Z10\nG42.1 D2.5 L2\nG1 X10 Z5 F100\nG1 Z5\nG1 Z-10\nG1 X8\nG1 X8\n"
        "G1 Z-15\nG40\nG0 X16\nM2\n"),
}
"""Programs that take LinuxCNC's compensation through its other branches: an arc entry (with
and without the orientation's straight first), convex corners rounded on arcs (and a G0's
straight traverse), concave line-line, line-arc, arc-line and arc-arc corners, the nose inside
an arc, a nose radius of 0 (no compensation) and moves of no length (their ends moved with the
queue's)."""


@NO_RS274
@pytest.mark.parametrize("name", sorted(BRANCHES))
def test_live_compensation_branches_against_rs274(name, tmp_path):
    path = tmp_path / f"{name}.ngc"
    path.write_text(BRANCHES[name])
    r = live(path, None, None, TOL_MM)
    assert r["mismatch"] is None, r["mismatch"][1]
    assert r["ours"] == r["theirs"] >= 6


def test_a_slot_narrower_than_the_nose_is_refused_where_linuxcnc_refuses_it():
    """A 0.5 mm slot under a 1 mm nose radius: rs274 stops at the slot's far wall (line 8,
    "Straight feed in concave corner cannot be reached by the tool without gouging"), the
    cut-back there would run the wall's move backwards; so does this interpreter."""
    text = ("G18 G21 G90\nG0 X12 Z3\nG42.1 D2 L2\nG1 X10 Z1 F100\nG1 Z-5\nG1 X9\n"
            "G1 Z-5.5\nG1 X10\nG1 Z-9\nG40\nG0 X14\nM2\n")
    with pytest.raises(ProgramError, match=r"^t.ngc:8:1: G42.1: a straight feed in a concave "
                                           r"corner cannot be reached by the tool without "
                                           r"gouging"):
        parse(text, "t.ngc", limits=FULL_SIZE)
