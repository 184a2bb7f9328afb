"""Real lathe programs: LinuxCNC's own samples, the canned cycles (G70/G71/G72), threading
(G33/G76) and nose radius compensation (G41/G42), each against geometry computed by hand or
read from the program's text by a reader that shares no code with the interpreter."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from helpers import microlathe

from microlathe_sim import nc
from microlathe_sim.nc import ProgramError, parse, plan
from microlathe_sim.nc.tools import Tool

DATA = Path(__file__).resolve().parent / "data" / "linuxcnc"
SCALE = 0.015  # full size they leave the +/- 2.5 mm travel; 0.015 fits them all
ACCEPTED = ["lathe_pawn.ngc", "lathe_test.ngc", "lathecomp.ngc", "threading.ngc",
            "lathe_g7x_quadrants.ngc", "lathe_g7x_face_boring.ngc", "lathe_g70_71_demo.ngc",
            "G71test1.ngc"]


def lathe(seg_pts):
    return nc.lathe_um(seg_pts) / 1000.0  # mm, the default G54


@pytest.mark.parametrize("name", ACCEPTED)
def test_linuxcncs_lathe_samples_pass_check(name):
    res = microlathe("check", str(DATA / name), "--scale", str(SCALE), "--tool-table",
                     str(DATA / "lathe.tbl"), "--json", check=False)
    out = json.loads(res.stdout)
    assert res.returncode == 0 and out["problems"] == [], out["problems"][:3]
    assert out["duration_s"] > 0 and out["moves"] > 0


def test_the_older_g71_form_of_g71test1_cuts_its_layers():
    """G71test1.ngc: G71 P1 Q8 D0.5 J1 L1 I0.5 K0.5 from X25 Z1, the profile the lines N1-N8
    after it (LinuxCNC's cycle before 2.9): layers every D = 0.5 from X24.5 down to X6.0, the
    profile's smallest X (5) plus J; then the passes along the profile shifted by (J, L) and by
    (I, K); the lines N1-N8 run once, inside the cycle."""
    prog = nc.load(DATA / "G71test1.ngc", scale=SCALE, tool_table=DATA / "lathe.tbl")
    along = [(lathe(s.start) / SCALE, lathe(s.end) / SCALE) for s in prog.segments
             if not s.rapid and s.kind == "line" and abs(s.start[0] - s.end[0]) < 1e-9
             and abs(s.start[1] - s.end[1]) > 30]
    layers = [a[0] for a, b in along if a[1] == pytest.approx(1.0)]
    np.testing.assert_allclose(layers[:38], np.arange(24.5, 5.99, -0.5), atol=1e-9)
    assert {s.line for s in prog.segments} <= {6, 7}  # the cycle's line: N1-N8 not run again


def test_the_pawns_path_is_its_programs_points():
    """Every move of lathe_pawn.ngc ends at the X/Z its line gives (modal words carried), as a
    regular expression reads them from the text, scaled: the interpreter's lathe coordinates
    are the program's."""
    text = (DATA / "lathe_pawn.ngc").read_text()
    prog = nc.load(DATA / "lathe_pawn.ngc", scale=SCALE)
    ends = {}
    for s in prog.segments:
        if s.kind != "dwell":
            ends[s.line] = lathe(s.end)
    x = z = None
    checked = 0
    for n, line in enumerate(text.splitlines(), 1):
        words = dict((k.upper(), float(v)) for k, v in re.findall(r"([XxZz])(-?\d*\.?\d+)",
                                                                 line.split("(")[0]))
        if not words:
            continue
        x, z = words.get("X", x), words.get("Z", z)
        if n in ends and x is not None and z is not None:
            np.testing.assert_allclose(ends[n], [SCALE * x, SCALE * z], atol=1e-9)
            checked += 1
    assert checked > 100


PROFILE = """G18 G21 G90 G94 G8
M3 S12000
G0 X1.005 Z0.05
o10 sub
  G0 X0.90
  G1 Z-0.30
  G1 X1.0
o10 endsub
"""


def _feeds(prog):
    return [(lathe(s.start), lathe(s.end)) for s in prog.segments
            if s.kind == "line" and not s.rapid]


def test_g71_cuts_layers_of_i_down_to_the_profile_then_follows_it():
    """A straight at X0.90 up to a shoulder at Z-0.30, from X1.0: layers of I = 0.03 from the
    start's level (LinuxCNC's pocket(): X1.0, 0.97, 0.94, 0.91), each fed from the start's Z to
    the shoulder exactly (no overshoot), then the profile itself (D0)."""
    prog = parse(PROFILE + "G71 Q10 X1.0 Z0.05 I0.03 D0 R0.01 F12\nM2\n", "t.ngc")
    feeds = _feeds(prog)
    layers = [f for f in feeds if abs(f[0][0] - f[1][0]) < 1e-9 and f[0][0] > 0.905]
    assert [round(f[0][0], 6) for f in layers] == [1.0, 0.97, 0.94, 0.91]
    for (a, b) in layers:  # from the start's Z to the shoulder, exact to rounding (1e-9 mm)
        assert a[1] == pytest.approx(0.05) and b[1] == pytest.approx(-0.30, abs=1e-9)
    contour = [f for f in feeds if abs(f[0][0] - 0.90) < 1e-6 and abs(f[1][0] - 0.90) < 1e-6]
    assert contour and min(c[1][1] for c in contour) == pytest.approx(-0.30, abs=1e-9)
    # the retracts: R = 0.01 up and back along Z, 45 degrees, rapid
    rapids = [lathe(s.end) for s in prog.segments if s.rapid]
    assert any(np.allclose(r, [0.98, -0.29], atol=0.003) for r in rapids)


def test_g70_passes_at_linuxcncs_distances():
    """G70 P2 D0.02 E0: passes at (pass - 1)(D - E)/P + E from the profile, pass = 2, 1: 0.01
    then 0 (the profile itself, exactly)."""
    prog = parse(PROFILE + "G70 Q10 X1.0 Z0.05 D0.02 P2 F12\nM2\n", "t.ngc")
    feeds = _feeds(prog)
    xs = sorted({round(f[0][0], 6) for f in feeds if abs(f[0][0] - f[1][0]) < 1e-9
                 and f[0][1] - f[1][1] > 0.1})
    assert xs == [0.9, 0.91]


def test_corner_fillets_and_chamfers_in_a_profile():
    """A fillet (A) and a chamfer (C) LinuxCNC cannot fit refuse the cycle as LinuxCNC does:
    this profile (a fillet in the step's inside corner, a chamfer on its outside one) makes
    rs274 (LinuxCNC 2.9) print "G7X error: Not monotonic". The fillets LinuxCNC fits are
    checked move for move in tests/test_nc_linuxcnc.py (g71-with-g70's A0.2)."""
    text = ("G18 G21 G90 G94\nM3 S12000\nG0 X1.005 Z0.05\n"
            "o10 sub\n  G0 X0.90\n  G1 Z-0.10 A0.02\n  G1 X0.96 C0.01\n  G1 Z-0.2\n"
            "o10 endsub\nG70 Q10 X1.0 Z0.05 F12\nM2\n")
    with pytest.raises(ProgramError, match=r"^t.ngc:10:1: G70: Not monotonic"):
        parse(text, "t.ngc")
    ok = text.replace(" C0.01", "")  # the fillet alone: an arc of radius A in the corner
    arcs = [s for s in parse(ok, "t.ngc").segments if s.kind == "arc"]
    assert len(arcs) == 1 and arcs[0].radius == pytest.approx(20.0)
    np.testing.assert_allclose(lathe(arcs[0].centre), [0.92, -0.08], atol=1e-9)


def test_g70_under_compensation_runs_the_nose_off_the_profile():
    """G42.1 D0.2 then G70 (LinuxCNC allows it): the pass's nose centre runs r = 0.1 off the
    profile's straight, at X1.0; with P2 D0.02 the first pass 0.01 further."""
    text = (PROFILE.replace("G1 X1.0", "G1 X1.3") +
            "G42.1 D0.2\nG70 Q10 X1.4 Z0.2 D0.02 P2 F12\nG40\nG0 X1.5\nM2\n")
    prog = parse(text, "t.ngc")
    xs = sorted({round(lathe(s.start)[0], 6) for s in prog.segments if s.kind == "line"
                 and not s.rapid and abs(lathe(s.start)[0] - lathe(s.end)[0]) < 1e-9
                 and lathe(s.start)[1] - lathe(s.end)[1] > 0.1})
    assert xs == [1.0, 1.01]


@pytest.mark.parametrize("cycle, needle", [
    ("G71 Q11 X1.0 Z0.05 I0.03", "unknown subroutine o11"),
    ("G71 Q10 X1.0 Z0.05 I0", "G71 I must be greater than zero"),
    ("G72 P1 Q10 X1.0 Z0.05", "this older form is not read"),
    ("G71 P1 Q10 X1.0 Z0.05 D0.01", "must start on the next line, N1"),
])
def test_cycle_errors_name_their_line(cycle, needle):
    with pytest.raises(ProgramError, match=r"^t.ngc:9:\d+: .*" + re.escape(needle)):
        parse(PROFILE + cycle + " F12\nM2\n", "t.ngc")


def test_a_profile_that_turns_back_is_refused_by_g71():
    text = PROFILE.replace("  G1 X1.0\n", "  G1 X0.95 Z-0.2\n  G1 X1.0\n")
    with pytest.raises(ProgramError, match="must run one way in Z"):
        parse(text + "G71 Q10 X1.0 Z0.05 I0.03 F12\n", "t.ngc")


# -------------------------------------------------------------------------------- threading

THREAD = """G18 G21 G90 G94
M3 S6000
G4 P0.1234
G0 X1.02 Z0.05
"""


def _sync(prog):
    return [s for s in prog.segments if s.sync_um_rev > 0]


def test_g76_pass_depths_are_linuxcncs_and_every_pass_starts_at_the_index():
    """Depths from the drive line X1.02: |I| + |J| n^(1/R) while below |I| + |K|, then the full
    depth H + 1 times (R2: 12, 12.83, 13.46, 14, 14.47, 14.90, 15.29, 15.66 um, then 16 twice).
    Each pass starts at the same Z (Q0) a whole number of spindle turns after M3: the thread
    is cut in the same groove every time."""
    prog = parse(THREAD + "G76 P0.002 Z-0.2 I-0.01 J0.002 K0.006 R2 Q0 H1\nM5\nM2\n", "t.ngc")
    passes = _sync(prog)
    want = [10 + 2 * n ** 0.5 for n in range(1, 9)] + [16.0, 16.0]
    got = [1020.0 - nc.lathe_um(s.start)[0] for s in passes]
    np.testing.assert_allclose(got, want, atol=1e-9)
    for s in passes:
        np.testing.assert_allclose(nc.lathe_um(s.start)[1], 50.0, atol=1e-9)
        np.testing.assert_allclose(nc.lathe_um(s.end)[1], -200.0, atol=1e-9)
        assert s.feed_um_s == pytest.approx(2.0 * 6000 / 60)  # 2 um a revolution at 6000 rpm
    m = plan(prog)
    assert len(m.sync_starts_s) == len(passes)
    turns = m.sync_starts_s * 6000 / 60  # the spindle runs from t = 0 (M3 on line 2)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-6)
    # the tool is where the pass starts when the index comes: the reference there and then
    for t0, s in zip(m.sync_starts_s, passes, strict=True):
        k = int(round(t0 / 0.005))
        if abs(k * 0.005 - t0) < 1e-9:
            np.testing.assert_allclose([m.x_um[k], m.z_um[k]], s.start, atol=1e-6)


def test_g76_compound_angle_shifts_each_pass_along_z():
    """Q29.5: each pass starts (depth - |I|) tan(29.5 deg) further along -Z, and the last
    (full depth) ends at Z."""
    prog = parse(THREAD + "G76 P0.002 Z-0.2 I-0.01 J0.002 K0.006 R1 Q29.5\nM2\n", "t.ngc")
    passes = _sync(prog)
    depths = [12.0, 14.0, 16.0]
    tq = math.tan(math.radians(29.5))
    for s, d in zip(passes, depths, strict=True):
        np.testing.assert_allclose(nc.lathe_um(s.start), [1020 - d, 50 - (d - 10) * tq],
                                   atol=1e-9)
    np.testing.assert_allclose(nc.lathe_um(passes[-1].end)[1], -200.0, atol=1e-9)


def test_g33_feeds_k_a_revolution_from_the_index():
    prog = parse(THREAD + "G1 X1.0 F6\nG33 Z-0.1 K0.003\nG0 X1.02\n", "t.ngc")
    (s,) = _sync(prog)
    assert s.feed_um_s == pytest.approx(3.0 * 6000 / 60)
    m = plan(prog)
    assert (m.sync_starts_s[0] * 100) == pytest.approx(round(m.sync_starts_s[0] * 100), abs=1e-6)


@pytest.mark.parametrize("text, needle", [
    ("G33 Z-0.1 K0.003 F6\n", "G33 takes no F"),
    ("G33 Z-0.1\n", "G33 needs K"),
    ("G33 Z-0.1 K0.01\n", "a thread cannot be clamped; lower S"),  # 1 mm/s
    ("M5\nG33 Z-0.1 K0.001\n", "with the spindle stopped"),
    ("G76 P0.002 Z-0.2 I-0.01 J0.006 K0.002\n", "K (the full depth) must be greater than J"),
    ("G76 P0.002 Z-0.2 I0 J0.002 K0.006\n", "I must not be 0"),
    ("G76 P0.002 X1 Z-0.2 I-0.01 J0.002 K0.006\n", "G76 takes no X"),
])
def test_threading_errors(text, needle):
    with pytest.raises(ProgramError, match=re.escape(needle)):
        parse(THREAD + text, "t.ngc")


# ----------------------------------------------------------------- nose radius compensation

TOOLS = {1: Tool(1, 1, diameter_mm=0.2, orientation=0), 2: Tool(2, 2, diameter_mm=0.2,
                                                                orientation=2)}
TURN = ("G0 X1.2 Z0.1\n{comp}\nG1 X1.0 Z0.05 F6\nG1 Z-0.2\nG1 X0.8\nG1 Z-0.4\nG40\n"
        "G0 X1.3\n")


def test_g42_runs_the_nose_centre_one_radius_off_the_contour():
    """Turning towards the chuck with the tool outside, the nose (r = 0.1 mm) on the right of
    the direction of travel (G42, seen from +Y): its centre runs at X1.1 over the X1.0
    straight; round the convex corner at (X1.0, Z-0.2) on an arc of r about it; 0.1 beyond
    the face (Z-0.3) down to the concave corner's X0.9, where the offsets of the face and of
    the X0.8 straight meet; at X0.9 over that straight; the exit from there."""
    prog = parse(TURN.format(comp="G42"), "t.ngc", tool_table=TOOLS)
    segs = [s for s in prog.segments if s.kind != "dwell"]
    lines = [(lathe(s.start), lathe(s.end)) for s in segs if s.kind == "line"]
    arcs = [s for s in segs if s.kind == "arc"]
    assert any(np.allclose(a[0], 1.1) and np.allclose(b[0], 1.1) for a, b in lines)
    assert any(np.allclose(a[1], -0.3) and np.allclose(b[1], -0.3) for a, b in lines)
    assert any(np.allclose(a, [1.0, -0.3]) and np.allclose(b, [0.9, -0.3]) for a, b in lines)
    assert any(np.allclose(a, [0.9, -0.3]) and np.allclose(b, [0.9, -0.4]) for a, b in lines)
    (arc,) = arcs
    np.testing.assert_allclose(lathe(arc.centre), [1.0, -0.2], atol=1e-9)
    assert arc.radius == pytest.approx(100.0)
    np.testing.assert_allclose(lathe(arc.start), [1.1, -0.2], atol=1e-9)
    np.testing.assert_allclose(lathe(arc.end), [1.0, -0.3], atol=1e-9)
    np.testing.assert_allclose(lathe(segs[-1].start), [0.9, -0.4], atol=1e-9)  # the exit
    np.testing.assert_allclose(lathe(segs[-1].end), [1.3, -0.4], atol=1e-9)


def test_the_tool_orientation_moves_the_control_point():
    """Orientation 2 (interp_queue.cc: X - r, Z - r): the same path 0.1 lower in X and Z."""
    a = parse(TURN.format(comp="G42"), "t.ngc", tool_table=TOOLS)
    b = parse("T2 M6\n" + TURN.format(comp="G42"), "t.ngc", tool_table=TOOLS)
    sa = [s for s in a.segments if s.kind != "dwell"][2:-1]
    sb = [s for s in b.segments if s.kind != "dwell"][2:-1]
    for p, q in zip(sa, sb, strict=True):
        np.testing.assert_allclose(lathe(q.end) - lathe(p.end), [-0.1, -0.1], atol=1e-9)


def test_g41_1_takes_the_diameter_from_d_and_g41_is_the_other_side():
    g41 = parse(TURN.format(comp="G41.1 D0.1"), "t.ngc", tool_table=TOOLS)
    xs = [lathe(s.end)[0] for s in g41.segments if s.kind == "line"]
    assert any(abs(x - 0.95) < 1e-9 for x in xs)  # left of travel: towards the axis, r 0.05


def test_compensation_errors():
    with pytest.raises(ProgramError, match="gouging"):  # a slot narrower than the nose
        parse("G0 X1.2 Z0.1\nG42\nG1 X1.0 Z0.05 F6\nG1 Z-0.2\nG1 X0.95\nG1 Z-0.25\n"
              "G1 X1.0\nG1 Z-0.4\nG40\nG0 X1.3\n", "t.ngc", tool_table=TOOLS)
    with pytest.raises(ProgramError, match="not longer than the nose radius"):
        parse("G0 X1.0 Z0.1\nG42\nG1 X1.0 Z0.05 F6\nG1 Z-0.2\nG40\nG0 X1.3\n", "t.ngc",
              tool_table=TOOLS)
    with pytest.raises(ProgramError, match="move after G40 must be a straight line"):
        parse("G0 X1.2 Z0.1\nG42\nG1 X1.0 Z0.05 F6\nG40\nG2 X1.2 Z-0.15 R0.2\n", "t.ngc",
              tool_table=TOOLS)
    with pytest.raises(ProgramError, match="G28 while nose radius compensation is on"):
        parse("G42\nG1 X1.0 Z0.05 F6\nG28\n", "t.ngc", tool_table=TOOLS)


def test_the_nose_keeps_its_radius_off_the_contour_after_linuxcncs_entry():
    """An entry onto a convex arc with the default diamond (r = 0.1 mm, orientation 2: nose
    centre = control point + (r, r)). LinuxCNC's convert_straight_comp1 ends the entry one
    radius from the first move's end (X1.0 Z0), perpendicular to the line from the tool's
    point (X1.2 Z0.2, taken as the nose's centre) to it, on the right: the nose at
    (1.0 + r/sqrt2, -r/sqrt2) by hand, the control point r lower in X and Z. From there on
    (the corner arc, the offset G2, the straight) the nose centre stays at least r from the
    programmed contour; the entry itself comes closer, as LinuxCNC's does (rs274 prints the
    same path: tests/test_nc_linuxcnc.py)."""
    text = "G0 X1.2 Z0.2\nG42\nG1 X1.0 Z0 F10\nG2 X0.8 Z-0.2 R0.2\nG1 Z-0.5\nG40\nG0 X1.3\n"
    prog = parse(text, "t.ngc")
    segs = [s for s in prog.segments if s.kind != "dwell"]
    entry = next(i for i, s in enumerate(segs) if s.line == 3)
    h = 0.1 / math.sqrt(2)
    np.testing.assert_allclose(lathe(segs[entry].end), [1.0 + h - 0.1, -h - 0.1], atol=1e-9)
    pts = np.vstack([nc.lathe_um(s.point(np.linspace(0, s.length, 400)))
                     for s in segs[entry + 1:-1]])
    centre = pts + 100.0
    contour = parse(text.replace("G42\n", ""), "t.ngc").segments[2:4]
    cp = np.vstack([nc.lathe_um(s.point(np.linspace(0, s.length, 500))) for s in contour])
    gap = np.min(np.linalg.norm(centre[:, None, :] - cp[None, :, :], axis=2))
    assert gap > 100.0 - 0.01  # um; the contour sampled every 0.6 um


def test_linuxcncs_g76_sample_is_refused_as_linuxcnc_refuses_it():
    """g76.ngc's subroutine o100 turns G41 on and makes a G0 of no length its entry
    (``g0z1x-1`` / ``g41`` / ``g0z1``): rs274 stops there with "Length of cutter compensation
    entry move is not greater than the tool radius"; so does check, naming line 26."""
    res = microlathe("check", str(DATA / "g76.ngc"), "--scale", str(SCALE), "--tool-table",
                     str(DATA / "lathe.tbl"), "--json", check=False)
    problems = json.loads(res.stdout)["problems"]
    assert problems and all(":26:1: G41: the entry move (0 mm) is not longer than the nose "
                            "radius" in p for p in problems), problems


@pytest.mark.parametrize("text, needle", [
    ("M3 S300\nG0 X1.2 Z0.5\nG76 P0.05 Z-1 I-0.2 J0.0000001 K0.1\n", "more than 1000 passes"),
    ("M3 S300\nG33 Z-0.1 K0\n", "G33 K must be positive"),
])
def test_bad_cycle_words_are_refused(text, needle):
    with pytest.raises(ProgramError, match=re.escape(needle)):
        parse(text, "t.ngc")


def test_linuxcncs_lathe_macro_subroutine_runs_from_the_subroutine_path():
    """LinuxCNC's LatheMacro `turning` subroutine (M73, #<_imperial>, WHILE/IF, G96 D1500,
    G95, M6 T#8 G43), called as its GUI calls it: it turns the pin to the finish diameter
    1.96 mm (radius 0.98) in cuts of 0.02 mm on the diameter, its spindle held at D1500."""
    res = microlathe("check", str(DATA / "macro_call.ngc"), "--subroutine-path",
                     str(DATA / "macros"), "--json", check=False)
    out = json.loads(res.stdout)
    assert res.returncode == 0 and out["problems"] == [], out["problems"]
    assert out["extents"]["x_mm"][0] == pytest.approx(0.98, abs=1e-9)
    assert max(out["spindle_rpm"]) == pytest.approx(1500.0)
    assert [c["tool"] for c in out["tool_changes"]] == [1]


def test_a_line_in_error_under_compensation_leaves_the_rest_compensated():
    """check's problems mode: a compensated move whose line is in error (P after the move is
    read) is taken back out of the compensation's buffer; the rest is the path of the same
    program without that line."""
    good = "G0 X1.2 Z0.1\nG42\nG1 X1.0 Z0.05 F6\nG1 Z-0.2\nG1 X0.8\nG40\nG0 X1.3\n"
    bad = good.replace("G1 Z-0.2\n", "G1 Z-0.2\nG1 Z-0.3 P2\n")
    problems: list[str] = []
    got = parse(bad, "t.ngc", tool_table=TOOLS, problems=problems)
    want = parse(good, "t.ngc", tool_table=TOOLS)
    assert len(problems) == 1 and problems[0].startswith("t.ngc:5:")
    np.testing.assert_allclose([s.end for s in got.segments], [s.end for s in want.segments],
                               atol=1e-9)
