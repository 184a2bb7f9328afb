"""NC part programs: words, modal state, geometry, planning, pulses, errors, examples."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from helpers import CHECKOUT, microlathe

from microlathe_sim import Machine, MachineParams, nc
from microlathe_sim.experiments.closed_loop import run_program, run_trajectory
from microlathe_sim.nc import ProgramError, parse, plan

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def at_start(text, where="t.ngc", **kw):
    """A program whose G54 is machine zero (the start pose): its coordinates are machine
    coordinates, lathe directions (+X away from the spindle axis, -Z towards the chuck)."""
    return parse(text, where, g54_mm=(0.0, 0.0), **kw)


def segs(text, **kw):
    return at_start(text, **kw).segments


def m(slide_um):
    """Slide displacements [um] as machine coordinates [um]: both axes reversed."""
    return -np.asarray(slide_um, dtype=float)


def test_words_modal_state_units_and_distance_modes():
    s = segs("G21 G90 G1 X0.1 F6\nZ0.05\nG91 X0.02 Z-0.01\nG20 G90 X0.001\nG0 Z0\n")
    assert [x.kind for x in s] == ["line"] * 5
    np.testing.assert_allclose(m(s[0].end), [100, 0])
    np.testing.assert_allclose(m(s[1].end), [100, 50])  # G1 and F are modal
    np.testing.assert_allclose(m(s[2].end), [120, 40])  # G91: incremental
    np.testing.assert_allclose(m(s[3].end), [25.4, 40])  # G20: inch, G90 absolute again
    assert s[0].feed_um_s == pytest.approx(100.0)  # 6 mm/min
    assert s[3].feed_um_s == pytest.approx(100.0)  # F keeps the speed it had when given
    # G0 at the machine's limit (the planner runs it at the fastest its slides allow)
    assert s[4].rapid and s[4].feed_um_s == pytest.approx(380.0)


def test_feed_is_modal_in_its_units_and_clamped_with_a_warning():
    """LinuxCNC's order of execution sets F (step 4) before the length units (step 16): on a
    line with both, F is read in the units in force before the line."""
    p = at_start("G20 G1 X0.001 F0.5\nG21 X0.05 F60\nX0.06\n")
    assert p.segments[0].feed_um_s == pytest.approx(0.5 * 1000 / 60)  # 0.5 mm/min (G21 before)
    np.testing.assert_allclose(m(p.segments[0].end), [25.4, 0])  # X in inches (G20 now)
    # 60 in/min: clamped to the slower slide's 380 um/s (z), which every direction makes
    assert p.segments[1].feed_um_s == pytest.approx(380.0)
    assert p.segments[2].feed_um_s == pytest.approx(380.0)
    assert len(p.warnings) == 2 and all("clamped" in w for w in p.warnings)
    assert "t.ngc:2" in p.warnings[0] and "t.ngc:3" in p.warnings[1]


def test_comments_line_numbers_case_spaces_and_delimiters():
    text = ("%\n(header comment)\nn10 g21 (inline) g90 ; trailing comment G0 X9\n"
            "N20 g 1 x 0.1 f 6\nN30 G4 P0.25\nN40 M2\nG1 X5 (never read: after M2)\n%\n")
    p = at_start(text)
    assert [s.kind for s in p.segments] == ["line", "dwell"]
    np.testing.assert_allclose(m(p.segments[0].end), [100, 0])
    assert p.segments[1].dwell_s == 0.25 and p.end_line == 6


def test_spindle_words():
    p = at_start("S12000 M3\nG1 X0.01 F6\nM4\nG1 X0\nS20000\nM5\nG4 P0.1\n")
    assert [e.rpm for e in p.spindle] == [12000, -12000, -15000, 0]
    assert "above the spindle" in p.warnings[0]
    m = plan(p)
    assert m.spindle_rpm[0] == 12000 and m.spindle_rpm[-1] == 0
    assert -12000 in m.spindle_rpm


@pytest.mark.parametrize("text, line, col, needle", [
    ("G21\nG87 X1\n", 2, 1, "unsupported word G87"),
    ("G1 X0.1 F6 T2\n", 1, 12, "tool T2 is not in the tool table"),
    ("G10 L2 X0.1\n", 1, 1, "needs P0"),
    ("G10 L1 P1 X0.1\n", 1, 1, "needs L2 or L20"),
    ("G92\n", 1, 1, "G92 needs an axis word"),
    ("G91 G53 G0 X0.1\n", 1, 5, "G53 needs G0 or G1 and absolute"),
    ("G92 G10 L2 P1 X0\n", 1, 5, "same modal group"),
    ("G0 X0.1 L2\n", 1, 9, "only read with G10"),
    ("M6\n", 1, 1, "M6 without a tool selected"),
    ("G1 X0.1 F6 H1\n", 1, 12, "only read with G43"),
    ("G1 X0.1 F6 Q1\n", 1, 12, "only read with G64"),
    ("G91.2 X0\n", 1, 1, "unsupported word G91.2"),
    ("G90.1 G2 X0.1 Z0.1 I0.05 F6\n", 1, 10, "needs K"),
    ("G43 H1 H1\n", 1, 8, "word H twice"),
    ("G1 Y0.1 F6\n", 1, 4, "no Y axis"),
    ("G1 X0.1 F6 M50\n", 1, 12, "unsupported word M50"),
    ("G1 X0.1 F6 (open\n", 1, 12, "comment not closed"),
    ("G1 X0.1\n", 1, 4, "without a feed"),
    ("G0 X0.1 G1\n", 1, 9, "same modal group"),
    ("X0.1\n", 1, 1, "without a motion mode"),
    ("G1 X0.1 F6 X0.2\n", 1, 12, "twice"),
    ("G1 X0.1 F6 $\n", 1, 12, "cannot read '$'"),
    ("G17 G2 X0.1 Z0.1 R0.1 F6\n", 1, 8, "no Y axis; select G18"),
    ("G2 X0.1 Z0.1 R0.01 F6\n", 1, 14, "smaller than half"),
    ("G2 X0.1 Z0 I0.03 K0 F6\n", 1, 4, "differs from the radius"),
    ("G2 X0.1 Z0 R0.1 I0.05 F6\n", 1, 12, "either R or I/K"),
    ("G4\n", 1, 1, "needs P"),
    ("G1 X0.1 P2 F6\n", 1, 9, "only read with G4"),
])
def test_errors_name_the_word_line_and_column(text, line, col, needle):
    with pytest.raises(ProgramError) as info:
        parse(text, "bad.ngc")
    msg = str(info.value)
    assert msg.startswith(f"bad.ngc:{line}:{col}:"), msg
    assert needle in msg and "\n" not in msg


def test_moves_beyond_travel_are_refused_before_any_motion():
    with pytest.raises(ProgramError, match=r"bad.ngc:3:1: .*X slide's travel"):
        at_start("G21 G1 F6 X1\nX2\nX2.6\nX0\n", "bad.ngc")
    with pytest.raises(ProgramError, match="Z slide"):  # an arc bulging past the travel
        at_start("G1 F6 Z2.4\nG3 X0 Z2.4 I0 K0.1\n", "bad.ngc")


def test_arcs_are_exact_and_turn_the_right_way():
    # G2 is clockwise seen from +Y in the X-Z plane: from the origin towards +X first
    cw = segs("G18 G21 G2 X0 Z0.04 R0.02 F3.7699\n")[0]
    ccw = segs("G18 G21 G3 X0 Z0.04 R0.02 F3.7699\n")[0]
    assert m(cw.point(1.0))[0] > 0 and m(ccw.point(1.0))[0] < 0
    for arc in (cw, ccw):
        s = np.linspace(0, arc.length, 1001)
        p = m(arc.point(s))
        assert np.max(np.abs(np.hypot(p[:, 0] - 0, p[:, 1] - 20) - 20)) < 0.01
        assert arc.length == pytest.approx(math.pi * 20)
    # the radius form: R > 0 the short arc, R < 0 the long one, same end points
    short = segs("G21 G2 X0.02 Z0.02 R0.02 F6\n")[0]
    long_ = segs("G21 G2 X0.02 Z0.02 R-0.02 F6\n")[0]
    assert short.length == pytest.approx(math.pi * 20 / 2)
    assert long_.length == pytest.approx(3 * math.pi * 20 / 2)
    np.testing.assert_allclose(m(short.end), [20, 20], atol=1e-9)
    np.testing.assert_allclose(m(long_.end), [20, 20], atol=1e-9)
    full = segs("G21 G3 X0 Z0 I0.01 K0 F6\n")[0]  # centre form, full circle
    assert full.length == pytest.approx(2 * math.pi * 10)
    np.testing.assert_allclose(m(full.centre), [10, 0])


def test_planned_motion_keeps_the_feed_and_acceleration_limits():
    p = at_start("G21 G0 X0.1\nG1 Z0.05 F3\nG2 X0.1 Z0.09 R0.02\nG4 P0.1\nG0 X0 Z0\n")
    m = plan(p)
    # each slide under its own speed (x 419, z 380 um/s: the shipped drive's, MachineLimits)
    vx, vz = np.abs(np.diff(m.x_um)) / 0.005, np.abs(np.diff(m.z_um)) / 0.005
    assert np.max(vx) <= 419.0 + 1e-6 and np.max(vz) <= 380.0 + 1e-6
    assert np.max(vx) > 419.0 * 0.99  # the G0 along x runs at x's speed, not z's
    # between samples each slide's speed changes by at most its a*D (its top speed in one
    # period; plus sampling of the ramps)
    assert np.max(np.abs(np.diff(vx))) <= 83_800 * 0.005 * 1.01 + 1e-9
    assert np.max(np.abs(np.diff(vz))) <= 76_000 * 0.005 * 1.01 + 1e-9
    # every sample lies on the programmed path (arcs exact)
    assert np.max(nc.contour_error_um(p, m.x_um, m.z_um)) < 0.01
    assert m.duration_s > 0.1 + (50 / 50) + math.pi * 20 / 2 / 50


def test_the_reference_is_a_pulse_train_of_0_1_um():
    p = nc.load(EXAMPLES / "circle.ngc")
    m = plan(p)
    counts = m.x_ref_um / 0.1
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    assert np.all(np.abs(m.x_ref_um - m.x_um) <= 0.05 + 1e-9)
    assert m.pulses_x.dtype.kind == "i"
    np.testing.assert_allclose(np.cumsum(m.pulses_x) * 0.1, m.x_ref_um, atol=1e-9)
    np.testing.assert_allclose(np.cumsum(m.pulses_z) * 0.1, m.z_ref_um, atol=1e-9)


def test_a_linuxcnc_style_lathe_program_with_arcs_in_the_xz_plane():
    p = nc.load(EXAMPLES / "turning.ngc")
    kinds = [(s.kind, s.line) for s in p.segments]
    assert kinds[3] == ("arc", 10) and kinds[5] == ("arc", 12)
    fillet, corner = p.segments[3], p.segments[5]
    assert fillet.radius == pytest.approx(4) and fillet.sweep < 0  # G2
    assert corner.radius == pytest.approx(2) and corner.sweep > 0  # G3
    assert abs(fillet.sweep) == pytest.approx(math.pi / 2)
    # lathe coordinates (radius from the axis, Z from the face) as the program writes them
    np.testing.assert_allclose(nc.lathe_um(fillet.end), [994, -304], atol=1e-9)
    np.testing.assert_allclose(nc.lathe_um(corner.end), [998, -306], atol=1e-9)
    np.testing.assert_allclose(nc.lathe_um(fillet.centre), [994, -300], atol=1e-9)
    # and on the slides: the straight at X0.990 is 15 um towards the axis from the start pose
    np.testing.assert_allclose(p.segments[2].end, [15, 400], atol=1e-9)
    assert p.segments[7].kind == "dwell" and p.segments[7].dwell_s == 0.1
    assert [e.rpm for e in p.spindle] == [12000, 0]
    assert not p.warnings


def test_scale_scales_coordinates_not_feeds():
    a = segs("G21 G1 X1 F6\n", scale=0.1)[0]
    np.testing.assert_allclose(m(a.end), [100, 0])
    assert a.feed_um_s == pytest.approx(100.0)


@pytest.mark.slow
def test_example_programs_give_the_builtin_trajectories_results():
    """The same motion two ways, on one machine (the cheapest: the ``fast`` preset's rigid
    contacts at 10 us, hysteresis off; the equality of the two paths depends neither on the
    friction model nor on the timestep)."""
    machine = Machine.load(params=MachineParams(pzt_hysteresis=False, preset="fast"))
    settings = {"rm.discretization": "tustin"}
    for traj in ("linear", "sine", "circle"):
        built = run_trajectory(traj, "rm", machine=machine, settings=settings)
        prog = run_program(EXAMPLES / f"{traj}.ngc", "rm", machine=machine, settings=settings,
                           tail_s=0.0)
        if traj == "circle":
            a, b = built.metrics["radial_error_rms_um"], prog.metrics["contour_error_rms_um"]
        else:
            a, b = (built.metrics["axes"]["x"]["rms_error_um"],
                    prog.metrics["axes"]["x"]["rms_error_um"])
        # 15 %, or half an encoder count where the error itself is about one count (the
        # circle: 0.07-0.09 um RMS), where the program's 0.1 um pulse train and the exact
        # reference differ by a fraction of a count
        count = machine.design.encoder_resolution_m * 1e6
        assert b == pytest.approx(a, rel=0.15, abs=0.5 * count), traj
    step = run_program(EXAMPLES / "step.ngc", "pi", machine=machine, tail_s=0.0)
    assert abs(step.metrics["axes"]["x"]["steady_state_error_um"]) < 0.1
    assert step.result.axes["x"].true_um[-1] == pytest.approx(100.0, abs=0.2)


@pytest.mark.slow
def test_run_program_command(tmp_path):
    out = microlathe("run", "--program", str(EXAMPLES / "circle.ngc"), "--controller", "pi",
                     "--json", "--rrd", str(tmp_path / "p.rrd"))
    data = json.loads(out.stdout)
    assert 0 < data["contour_error_max_um"] < 2 and 0 < data["contour_error_rms_um"]
    assert data["program_duration_s"] == pytest.approx(2.0, abs=0.01)
    assert set(data["axes"]) == {"x", "z"}
    import rerun.chunk as rc

    ents = {ch.entity_path for ch in rc.RrdReader(str(tmp_path / "p.rrd")).store().stream()}
    assert {"/run/program/feeds", "/run/program/actual", "/run/x/reference"} <= ents
    bad = tmp_path / "bad.ngc"
    bad.write_text("G21\nG1 X0.1 F6 G87\n")
    res = microlathe("run", "--program", str(bad), "--controller", "pi", check=False)
    assert res.returncode == 2 and f"{bad}:2:12: unsupported word G87" in res.stderr
    both = microlathe("run", "--program", str(bad), "--trajectory", "step", "--controller", "pi",
                      check=False)
    assert both.returncode == 2 and "either --trajectory or --program" in both.stderr


def test_a_number_too_large_and_a_move_off_the_travel_name_their_line_without_warnings():
    """A 400-digit X is refused at its word (line 2, column 4), not as an infinite move at
    'line 0'; a move that leaves the slide's travel names its own line and how far it goes;
    numpy prints no RuntimeWarning on the way."""
    import warnings

    from microlathe_sim.nc import ProgramError, parse

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ProgramError, match=r"^p.ngc:2:4: word X has a value too large"):
            parse("G18 G21 G90\nG1 X" + "9" * 400 + " F100\nM30\n", "p.ngc")
        with pytest.raises(ProgramError, match=r"^p.ngc:3:4: the move leaves the X slide's travel"
                                               r".*X reaches 2.595 mm in machine coordinates "
                                               r"\(G53\), 3.6 mm in the default G54"):
            parse("G18 G21 G90\nG1 X1 F100\nG1 X3.6 F100\nM30\n", "p.ngc")
        with pytest.raises(ProgramError, match="--scale must be between 0.001 and 1000"):
            parse("G18 G21 G90\nG1 X0.01 F100\nM30\n", "p.ngc", scale=1e300)


def test_linuxcnc_defaults_and_recorded_words_are_accepted():
    """G8, G91.1, G61, G40, G49, G54, G80, G94, G97 are LinuxCNC's defaults; G64 P Q is read
    (the planner stops exactly at corners either way); T1 M6 and G43 H1 use the default tool
    table's diamond (zero offsets); M0/M1/M60 and the coolant words are recorded, grouped, and
    the program runs on."""
    text = ("G18 G21 G8 G91.1 G40 G49 G54 G80 G94 G97 G61\nT1 M6\nG43 H1\nG64 P0.01 Q0.005\n"
            "M8\nG1 X0.1 F6\nM0\nM1\nG1 X0.2\nM9\nM60\n")
    p = at_start(text)
    assert [s.kind for s in p.segments] == ["line", "line"]
    np.testing.assert_allclose(m(p.segments[1].end), [200, 0])
    notes = " ".join(p.warnings)
    for code, line in (("M8", 5), ("M0", 7), ("M1", 8), ("M9", 10), ("M60", 11)):
        assert f"{code} (" in notes and f"line {line}" in notes
    assert all("recorded, the simulation goes on" in w for w in p.warnings)


def test_diameter_mode_and_absolute_arc_centres():
    """G7: X words are diameters (half the distance from the axis); G90.1: I and K are the
    centre's absolute coordinates, as in LinuxCNC."""
    p = at_start("G7 G0 X0.2 Z0\nG8 G0 X0.1\nG90.1 G3 X0.1 Z0.2 I0.1 K0.1 F6\n")
    np.testing.assert_allclose(m(p.segments[0].end), [100, 0])  # X0.2 in G7 is 0.1 mm radius
    np.testing.assert_allclose(m(p.segments[1].end), [100, 0])
    arc = p.segments[2]
    np.testing.assert_allclose(m(arc.centre), [100, 100])  # (x, z) from I0.1 K0.1 absolute
    assert arc.radius == pytest.approx(100.0)


@pytest.mark.parametrize("mismatch_mm, ok", [(0.0008, True), (0.0015, False)])
def test_the_arc_tolerance_is_linuxcncs_and_the_arc_ends_where_programmed(mismatch_mm, ok):
    """A 1 mm radius arc whose end is off its circle: LinuxCNC (interp_arc.cc) refuses radii
    that differ by more than 0.0283 mm or by more than 0.1 % (0.001 mm here). An accepted arc
    spirals to the programmed end: its last point is the end point, where the next move
    starts."""
    end_x = 1.0 + mismatch_mm  # about (x 0, z 1): from (0, 0) to (1, 1)
    text = f"G0 X0 Z0\nG2 X{end_x:.4f} Z1 I0 K1 F6\nG1 X{end_x:.4f} Z1.1\n"
    if not ok:
        with pytest.raises(ProgramError, match="LinuxCNC's tolerance"):
            at_start(text)
        return
    arc = at_start(text).segments[1]
    np.testing.assert_allclose(m(arc.point(arc.length)), [1000 * end_x, 1000], atol=1e-9)
    np.testing.assert_allclose(m(arc.end), [1000 * end_x, 1000], atol=1e-12)
    np.testing.assert_allclose(m(arc.point(0.0)), [0, 0], atol=1e-9)


def test_check_lists_every_problem_and_plans_a_good_program(tmp_path):
    """`microlathe check`: every line in error is listed (the rest is read on), warnings are
    grouped with their lines, exit code 2; a good program's duration is the planner's own and
    its extents its path's."""
    bad = tmp_path / "bad.ngc"
    bad.write_text("G21\nG87 X1\nM8\nG1 X0.1 F600\nG1 X0.2 F6 T2\nM8\nM50\nG1 X0.3\nM2\n")
    res = microlathe("check", str(bad), "--json", check=False)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    out = json.loads(res.stdout)
    assert [p.split(": ", 1)[0] for p in out["problems"]] == [
        f"{bad}:2:1", f"{bad}:5:12", f"{bad}:7:1"]
    clamp = next(w for w in out["warnings"] if "clamped" in w["message"])
    assert clamp["count"] == 2 and clamp["lines"] == [4, 8]  # line 5 was skipped
    coolant = next(w for w in out["warnings"] if "M8" in w["message"])
    assert "lines 3, 6" in coolant["message"]
    assert out["duration_s"] is None  # a program with problems is not planned
    ended = tmp_path / "ended.ngc"  # an M2 on a line in error does not end the program
    ended.write_text("G21\nG1 X0.1 M2\nG0 X0.2\nM2\nG0 X9\n")
    out = json.loads(microlathe("check", str(ended), "--json", check=False).stdout)
    assert len(out["problems"]) == 1 and out["moves"] == 1
    good = CHECKOUT / "examples" / "turning.ngc"
    res = microlathe("check", str(good), "--scale", "2", "--json")
    out = json.loads(res.stdout)
    assert out["problems"] == []
    prog = nc.load(good, scale=2.0)
    assert out["duration_s"] == pytest.approx(plan(prog).duration_s, rel=1e-12)
    lo, hi = (nc.lathe_um(b) for b in prog.bounds_um())  # lathe Z: minus the slide's
    assert out["extents"]["z_mm"] == pytest.approx([hi[1] / 1000, lo[1] / 1000])
    assert out["extents"]["z_mm"] == pytest.approx([-0.9, 0.1])  # Z-0.45 scaled; the start pose
    assert out["extents_as_written"]["z_mm"] == pytest.approx([hi[1] / 2000, lo[1] / 2000])
    human = microlathe("check", str(good)).stdout
    assert "duration" in human and "0 problems" in human


def test_work_offsets_g92_and_g53_as_linuxcnc_has_them():
    """Program coordinates are offset from the machine's by the active work system (G54-G59.3,
    set by G10 L2 to a machine position or by G10 L20 so that the current point reads as
    given) plus G92's offset while it is on (G92 sets it so the current point reads as given,
    G92.1 clears it, G92.2 suspends it, G92.3 restores it); G53 moves in machine coordinates
    for its line. Values in um of the machine (the start pose is 0)."""
    text = ("G21 G90\n"
            "G10 L2 P2 X0.1 Z0.2\n"       # G55's origin at machine (100, 200)
            "G55 G0 X0 Z0\n"              # -> machine (100, 200)
            "G0 X0.05\n"                  # -> (150, 200)
            "G92 X0 Z0\n"                 # here is now program zero
            "G0 X0.01 Z0.02\n"            # -> (160, 220)
            "G92.2\nG0 X0 Z0\n"            # offset suspended: G55's zero, (100, 200)
            "G92.3\nG0 X0 Z0\n"            # restored: (150, 200)
            "G92.1\nG0 X0 Z0\n"            # cleared: (100, 200)
            "G53 G0 X0 Z0\n"              # machine zero (0, 0)
            "G0 X0.02\n"                  # back in G55: (120, 0)
            "G10 L20 P0 X0.5\n"           # now this point (x 120) reads X0.5 in G55
            "G0 X0.5 Z0\n"                # -> (120, 200)
            "G54 G0 X0 Z0\n")             # G54 untouched: (0, 0)
    ends = [m(s.end) for s in at_start(text).segments]
    want = [(100, 200), (150, 200), (160, 220), (100, 200), (150, 200), (100, 200), (0, 0),
            (120, 0), (120, 200), (0, 0)]
    np.testing.assert_allclose(ends, want, atol=1e-9)
