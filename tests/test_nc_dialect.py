"""The LinuxCNC dialect beyond motion: how a file must end, how long a program may loop, and
the words real lathe programs use (tool parameters, numbered programs, drilling cycles, modal
state). The oracle is LinuxCNC's own behaviour, read from its interpreter's sources and runs of
its standalone ``rs274`` (quoted where a case was run)."""

from __future__ import annotations

import numpy as np
import pytest

from microlathe_sim.nc import ProgramError, language, load, parse, plan


# -- the end of a file -------------------------------------------------------------------------
@pytest.mark.parametrize("text, last, needle", [
    # rs274 -g: "File ended with no percent sign or program end"
    ("G21 G18\nG0 X1\n", 2, "no percent sign or program end"),
    # rs274 -g: "File ended with no percent sign" (it opened with one)
    ("%\nG21 G18\nG0 X1\n\n", 3, "no percent sign: it opens with '%'"),
])
def test_a_file_without_its_end_is_refused_as_linuxcnc_refuses_it(tmp_path, text, last,
                                                                   needle):
    """Named at the file's last line that is not blank."""
    path = tmp_path / "p.ngc"
    path.write_text(text)
    with pytest.raises(ProgramError) as info:
        load(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}:{last}:1:"), msg
    assert needle in msg and "\n" not in msg
    problems: list[str] = []  # check's mode: one problem, the moves kept
    prog = load(path, problems=problems)
    assert len(problems) == 1 and len(prog.segments) == 1


@pytest.mark.parametrize("text", [
    "G21 G18\nG0 X1\nM2\n",
    "G21 G18\nG0 X1\nM30\nG0 X5\n",  # nothing after the end is read
    "%\nG21 G18\nG0 X1\n%\n",  # the closing % ends it (no M2 needed)
    "%\nG21 G18\nG0 X1\nM2\n",  # M2 before the closing %: rs274 only comments on it
])
def test_a_file_that_ends_as_linuxcnc_requires_is_read(tmp_path, text):
    path = tmp_path / "p.ngc"
    path.write_text(text)
    assert len(load(path).segments) == 1


def test_a_string_of_blocks_needs_no_end():
    """parse() of a string is LinuxCNC's MDI: no program end is required."""
    assert len(parse("G21 G18\nG0 X1\n").segments) == 1


# -- loops bounded by the work they make --------------------------------------------------------
def test_loops_are_bounded_by_work_and_a_long_straight_program_is_not(monkeypatch):
    """The bound is the lines loaded plus MAX_REPEATED: a loop is refused on the first line
    past it (counted, not timed); a straight program longer than MAX_REPEATED is read."""
    monkeypatch.setattr(language, "MAX_REPEATED", 1000)
    straight = "G21 G18\n" + "#1=[#1+1]\n" * 3000 + "G0 X[#1/10000]\n"
    assert parse(straight).segments[0].end is not None  # 3002 lines > 1000: read
    looping = "G21 G18\no1 repeat [5000]\n#1=[#1+1]\no1 endrepeat\nG0 X1\n"
    reader = language.Reader(looping, "loop.ngc")
    with pytest.raises(ProgramError) as info:
        list(reader.blocks())
    # 5 lines loaded + 1000 more: refused on line 1006 of the run, inside the loop
    assert reader.executed == 5 + 1000 + 1
    assert "more than 1005 lines executed (the 5 lines of its files and 1000 more)" in \
        str(info.value)
    # executed: line 1, line 2, then lines 3 and 4 by turns; the 1006th is line 4
    assert str(info.value).startswith("loop.ngc:4:1:"), str(info.value)


# -- tool parameters ---------------------------------------------------------------------------
TOOL_TABLE = "T1 P1 X0.5 Y0.25 Z-1.5 D0.4 I95 J155 Q2 B30\nT2 P2 X0.1 Z0.2 D0.8 I10 J20 Q3\n"
TOOL_PARAMS = ("G21 G18 G8 G90\nT2 M6\nG0 X#5401 Z#5403\nG0 X#5410 Z#5411\nG0 X#5412 Z#5413\n"
               "T1 M6\nG0 X#5402 Z#5405\nG0 X#5400 Z0\nM2\n")


def test_tool_parameters_read_the_loaded_tool_as_linuxcnc_sets_them(tmp_path):
    """#5400-#5413 after M6, the values rs274 -t prints for the same table (its debug
    messages after T2 M6: x=0.1 z=0.2 d=0.8 i=10 j=20 q=3; T1's Y 0.25 and B 30 are #5402 and
    #5405), read here through moves to them."""
    from microlathe_sim.nc import MachineLimits, canon

    table = tmp_path / "t.tbl"
    table.write_text(TOOL_TABLE)
    prog = tmp_path / "p.ngc"
    prog.write_text(TOOL_PARAMS)
    full_size = MachineLimits(travel_um=1e12, feed_limit_um_s=1e12, spindle_max_rpm=1e9)
    for scale in (1.0, 0.01):  # a scaled program reads its table as written
        moves = canon.program_moves(load(prog, tool_table=table, limits=full_size,
                                         g54_mm=(0.0, 0.0), scale=scale),
                                    origin_mm=(0.0, 0.0), scale=scale)
        ends = [tuple(round(float(v), 9) for v in m.end) for m in moves]
        assert ends == [(0.1, 0.2), (0.8, 10.0), (20.0, 3.0), (0.25, 30.0), (1.0, 0.0)], ends


@pytest.mark.skipif(__import__("shutil").which("rs274") is None,
                    reason="LinuxCNC's rs274 is not installed (apt-get install linuxcnc-uspace)")
def test_tool_parameters_agree_with_rs274_live(tmp_path):
    import subprocess

    from microlathe_sim.nc import MachineLimits, canon

    (tmp_path / "t.tbl").write_text(TOOL_TABLE)
    (tmp_path / "p.ngc").write_text(TOOL_PARAMS)
    out = subprocess.run(["rs274", "-g", "-t", "t.tbl", "p.ngc"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=30, stdin=subprocess.DEVNULL)
    theirs = canon.read_canon(out.stdout)
    full_size = MachineLimits(travel_um=1e12, feed_limit_um_s=1e12, spindle_max_rpm=1e9)
    ours = canon.program_moves(load(tmp_path / "p.ngc", tool_table=tmp_path / "t.tbl",
                                    limits=full_size, g54_mm=(0.0, 0.0)), origin_mm=(0.0, 0.0))
    result = canon.compare(ours, theirs, 1e-6)
    assert result["mismatch"] is None and result["ours"] == result["theirs"] == 5, result


# -- errors where they are ---------------------------------------------------------------------
def test_a_problem_on_a_subroutine_files_line_names_that_file(tmp_path):
    """A move out of the travel on line 3 of sub/far.ngc is that file's line 3, not the
    calling program's (whose line 3 is the call)."""
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "far.ngc").write_text("o<far> sub\nG1 X0.1 F10\nG1 X9 F10\no<far> endsub\nM2\n")
    main = tmp_path / "main.ngc"
    main.write_text("G21 G18\nG0 X1\no<far> call\nM2\n")
    with pytest.raises(ProgramError) as info:
        load(main, subroutine_path=[sub])
    assert str(info.value).startswith(f"{sub / 'far.ngc'}:3:4: the move leaves the X slide"), \
        str(info.value)


# -- bounded and contained ---------------------------------------------------------------------
G7X_PROFILE = "G21 G18 G8\nG0 X1.2 Z0.1\no1 sub\nG1 X1 Z0\nG1 X1.1 Z-1\no1 endsub\n"


@pytest.mark.parametrize("text, needle", [
    # a 0.1 nm layer on a 0.1 mm deep profile: a million layers (LinuxCNC plans for minutes)
    (G7X_PROFILE + "G71 Q1 X1.2 Z0.1 D0 I0.0000001 R0.05 F10\nM2\n",
     "G71: more than 1000 layers"),
    (G7X_PROFILE + "G70 Q1 X1.2 Z0.1 D0.1 E0.01 P1000000000 F10\nM2\n",
     "G70: P1000000000: more than 1000 passes"),
    ("G21 G18\no" + "1" * 5000 + " sub\no1 endsub\nM2\n", "has more than 9 digits"),
])
def test_cycles_and_numbers_are_bounded_before_the_work(text, needle):
    with pytest.raises(ProgramError) as info:
        parse(text, "p.ngc")
    assert needle in str(info.value) and "\n" not in str(info.value), str(info.value)


def test_a_file_longer_than_the_bound_is_refused_with_its_size(monkeypatch, tmp_path):
    monkeypatch.setattr(language, "MAX_FILE_LINES", 100)
    path = tmp_path / "long.ngc"
    path.write_text("G21 G18\n" + "G1 X1 F10\n" * 100 + "M2\n")
    with pytest.raises(ProgramError) as info:
        load(path)
    assert str(info.value).startswith(f"{path}: 102 lines, more than the 100"), str(info.value)


@pytest.mark.parametrize("name", ["../outside/secret", "/ABS/outside/secret", "./secret",
                                  "..\\outside\\secret"])
def test_a_subroutine_name_never_reaches_outside_its_folders(tmp_path, name):
    """A name with a folder is refused before any file is looked at, with the same message
    whether or not the file exists; a symlink out of the folder is not followed."""
    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "secret.ngc").write_text("o<secret> sub\no<secret> endsub\n")
    subs = tmp_path / "subs"
    subs.mkdir()
    name = name.replace("/ABS", str(tmp_path))
    msgs = []
    for exists in (True, False):
        if not exists:
            (tmp_path / "outside" / "secret.ngc").unlink()
        with pytest.raises(ProgramError) as info:
            parse(f"G21 G18\no<{name}> call\nM2\n", str(subs / "main.ngc"),
                  subroutine_path=[subs])
        msgs.append(str(info.value))
    assert msgs[0] == msgs[1] and "by its file name alone" in msgs[0], msgs


def test_a_symlink_out_of_the_subroutine_folder_is_not_followed(tmp_path):
    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "link.ngc").write_text("o<link> sub\nG0 X1\no<link> endsub\n")
    subs = tmp_path / "subs"
    subs.mkdir()
    (subs / "link.ngc").symlink_to(tmp_path / "outside" / "link.ngc")
    with pytest.raises(ProgramError) as info:
        parse("G21 G18\no<link> call\nM2\n", str(subs / "main.ngc"), subroutine_path=[subs])
    assert "unknown subroutine o<link>" in str(info.value)
    (subs / "inside.ngc").write_text("o<inside> sub\nG0 X1\no<inside> endsub\n")  # the oracle:
    assert len(parse("G21 G18\no<inside> call\nM2\n", str(subs / "main.ngc"),  # a file
                     subroutine_path=[subs]).segments) == 1  # inside is read


# -- modal state: M70-M72 ----------------------------------------------------------------------
FULL = dict(travel_um=1e12, feed_limit_um_s=1e12, spindle_max_rpm=1e9)
HAS_RS274 = __import__("shutil").which("rs274") is not None


def _moves(text, tmp_path, name="p.ngc"):
    """Our moves at full size (mm, the program's coordinates), as rs274 would print them."""
    from microlathe_sim.nc import MachineLimits, canon

    path = tmp_path / name
    path.write_text(text)
    prog = load(path, limits=MachineLimits(**FULL), g54_mm=(0.0, 0.0))
    return canon.program_moves(prog, origin_mm=(0.0, 0.0))


def _rs274_moves(text, tmp_path, name="p.ngc"):
    import subprocess

    from microlathe_sim.nc import canon

    (tmp_path / name).write_text(text)
    out = subprocess.run(["rs274", "-g", name], cwd=tmp_path, capture_output=True, text=True,
                         timeout=30, stdin=subprocess.DEVNULL)
    return canon.read_canon(out.stdout, in_mm=True), out.stdout


def _ends(moves):
    return [(m.kind, tuple(round(float(v), 6) for v in m.end)) for m in moves]


M70_PROGRAM = "G21 G18 G90 F100\nG0 X1\nM70\nG20 G91 F7\nM72\nG1 X2\nM2\n"
# rs274 -g: STRAIGHT_TRAVERSE(1, 0, 0), then (M72 back to G21 G90, F100) STRAIGHT_FEED(2, 0, 0)
M70_EXPECTED = [("rapid", (1.0, 0.0)), ("feed", (2.0, 0.0))]


def test_m72_restores_what_m70_saved(tmp_path):
    """Without the restore, X2 would be 2 inches on from X1 (G20 G91): 51.8 mm."""
    assert _ends(_moves(M70_PROGRAM, tmp_path)) == M70_EXPECTED


def test_m72_after_m71_has_nothing_to_restore():
    with pytest.raises(ProgramError) as info:  # rs274: "Cannot restore context from invalid
        parse("G21 G18\nM70\nM71\nM72\nM2\n", "p.ngc")  # stack frame - missing M70/M73?"
    assert str(info.value).startswith("p.ngc:4:1: M72: no modal state saved")


@pytest.mark.skipif(not HAS_RS274, reason="LinuxCNC's rs274 is not installed")
def test_m70_m72_agree_with_rs274_live(tmp_path):
    theirs, out = _rs274_moves(M70_PROGRAM, tmp_path)
    assert _ends(theirs) == M70_EXPECTED, out


# -- G52 ---------------------------------------------------------------------------------------
G52_PROGRAM = ("G21 G18 G90\nG0 X0.5 Z0.5\nG52 X1 Z-2\nG0 X0 Z0\nG91 G52 X1\nG90 G0 X0 Z0\n"
               "G52 X0 Z0\nG0 X0 Z0\nG52 X2\nG92.1\nG0 X1\nM2\n")
# rs274 -g (positions printed from the origin in force, its offsets printed before them):
# SET_G92_OFFSET(1, 0, -2) then STRAIGHT_TRAVERSE(0, 0, 0): the machine at X1 Z-2; G91 G52 X1
# is absolute (the offset stays 1, -2); G52 X0 Z0 and G92.1 clear it.
G52_EXPECTED = [("rapid", (0.5, 0.5)), ("rapid", (1.0, -2.0)), ("rapid", (0.0, 0.0)),
                ("rapid", (1.0, 0.0))]


def test_g52_offsets_the_program_as_linuxcnc_does(tmp_path):
    from microlathe_sim.nc import canon

    moves = canon.drop_empty(_moves(G52_PROGRAM, tmp_path), [0.0, 0.0])
    assert _ends(moves) == G52_EXPECTED


@pytest.mark.skipif(not HAS_RS274, reason="LinuxCNC's rs274 is not installed")
@pytest.mark.parametrize("program", [G52_PROGRAM, M70_PROGRAM])
def test_dialect_programs_agree_with_rs274_live(tmp_path, program):
    """Move for move in machine coordinates (LinuxCNC's offsets added back)."""
    from microlathe_sim.nc import canon

    theirs, out = _rs274_moves(program, tmp_path)
    ours = canon.drop_empty(_moves(program, tmp_path), [0.0, 0.0])
    result = canon.compare(ours, canon.drop_empty(theirs, [0.0, 0.0]), 1e-6)
    assert result["mismatch"] is None and result["ours"] == result["theirs"], (result, out)


# -- drilling cycles on the spindle axis --------------------------------------------------------
STORED = sorted(p for d in ("drilling", "fanuc", "tapping") for p in (
    __import__("pathlib").Path(__file__).parent / "data" / "linuxcnc" / d).glob("*.ngc"))


@pytest.mark.parametrize("program", STORED, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_drilling_cycles_and_numbered_programs_move_for_move_as_linuxcnc(program):
    """Every move of rs274's output for the program (stored beside it), end points within
    1 nm at full size (rs274 prints 4 decimals: 0.05 um of rounding in mm, and these levels
    are whole tenths, so the ends agree to the digit); the dwells and G86's spindle stop and
    restart as many and where rs274 puts them."""
    import re
    import sys

    sys.path.insert(0, str(program.parents[4] / "tools"))
    import linuxcnc_compare

    expected = program.with_suffix(".expected").read_text()
    r = linuxcnc_compare.compare_file(program, expected, None, 1e-6)
    assert r["mismatch"] is None and r["ours"] == r["theirs"] >= 1, r
    from microlathe_sim.nc import MachineLimits

    prog = load(program, limits=MachineLimits(**FULL), g54_mm=(0.0, 0.0))
    dwells = [s.dwell_s for s in prog.segments if s.kind == "dwell"]
    assert dwells == [float(v) for v in re.findall(r"DWELL\(([\d.]+)\)", expected)]
    if program.parent.name != "drilling":  # (rs274 prints no reversal inside a RIGID_TAP)
        return
    stops = expected.count("STOP_SPINDLE_TURNING") - 1  # the last is M2's
    assert sum(e.rpm == 0 for e in prog.spindle) == stops
    assert sum(e.rpm > 0 for e in prog.spindle) == expected.count("START_SPINDLE_CLOCKWISE")


@pytest.mark.parametrize("text, needle", [
    ("G21 G18 G90\nG0 X0 Z2\nG81 X0 Z-1 R1 F50\nM2\n", "drills along Y, which this lathe"),
    ("G21 G17 G90\nG0 X0 Z2\nG81 X0 Z-1 F50\nM2\n", "G81 needs R"),
    ("G21 G17 G90\nG0 X0 Z2\nG81 X0 Z2 R1 F50\nM2\n", "bottom Z is above the retract level"),
    ("G21 G17 G90\nG0 X0 Z2\nG83 X0 Z-1 R1 F50\nM2\n", "G83 needs Q > 0"),
    ("G21 G17 G90\nG0 X0 Z2\nG83 X0 Z-1 R1 Q0.00001 F50\nM2\n", "more than 10000 pecks"),
    ("G21 G17 G90\nG0 X0 Z2\nG81 X0 Z-1 R1\nM2\n", "G81 without a feed"),
    ("G21 G17 G90\nG0 X0 Z2\nG81 X0 Z-1 R1 L0.5 F50\nM2\n", "L (repeats) must be a whole"),
])
def test_drilling_cycles_refuse_what_they_cannot_drill(text, needle):
    with pytest.raises(ProgramError) as info:
        parse(text, "p.ngc")
    assert needle in str(info.value) and str(info.value).startswith("p.ngc:3:"), str(info.value)


def test_g80_ends_the_drilling_cycle():
    """After G80 an axis word alone has no motion mode (LinuxCNC's G80 is motion mode off)."""
    with pytest.raises(ProgramError) as info:
        parse("G21 G17 G90\nG0 X0 Z2\nG81 X0 Z-1 R1 F50\nG80\nX1\nM2\n", "p.ngc")
    assert str(info.value).startswith("p.ngc:5:") and "without a motion mode" in str(info.value)


@pytest.mark.parametrize("text, line, needle", [
    ("O1\nG21 G18\nM98 P5\nM30\n", 3, "unknown subroutine o5"),
    ("O1\nG21 G18\nM98 P5\nM30\nO5\nG0 X1\n", 5, "O5 (a subprogram) has no M99"),
    ("O1\nG21 G18\nM98\nM30\n", 3, "M98 needs P"),
    ("O1\nG21 G18\nM98 P5 L0\nM30\nO5\nM99\n", 3, "L 1 to 1000000"),
    ("O1\nG21 G18\nM98 P5 G0 X1\nM30\nO5\nM99\n", 3, "M98 with G, X on its line"),
    ("G21 G18\no5 call\nM30\no5 sub\nM99\no5 endsub\n", 5, "M99 in an o-word subroutine"),
    ("O1\nG21 G18\nM98 P5\nM30\no5 sub\no5 endsub\n", 3, "call it with o5 call"),
])
def test_numbered_programs_refuse_what_linuxcnc_cannot_run(text, line, needle):
    with pytest.raises(ProgramError) as info:
        parse(text, "p.ngc")
    assert str(info.value).startswith(f"p.ngc:{line}:") and needle in str(info.value), \
        str(info.value)


def test_rigid_tapping_reverses_the_spindle_at_the_bottom_and_follows_it_out():
    """G33.1 at the micro-lathe's scale: in and out synchronised at K a revolution, the
    spindle reversed between (LinuxCNC's RIGID_TAP), and the spindle follower, fed a perfect
    spindle that reverses at once, brings the reference back to the start Z, the bottom
    reached on the way, the tap's pitch kept in both directions."""
    import math

    from microlathe_sim.nc.planner import SpindleFollower

    prog = parse("G21 G18 G90\nM3 S1000\nG0 X0.5 Z0.1\nG33.1 Z-0.05 K0.005\nG0 X0.6\nM2\n",
                 "tap.ngc")
    taps = [s for s in prog.segments if s.sync_um_rev > 0]
    assert [s.sync_um_rev for s in taps] == [5.0, 5.0]  # K0.005 mm: 5 um a revolution
    assert np.allclose(taps[0].end, taps[1].start) and np.allclose(taps[1].end, taps[0].start)
    rpms = [e.rpm for e in prog.spindle]
    assert rpms == [1000.0, -1000.0, 1000.0], rpms
    motion = plan(prog, 0.005)
    follow = SpindleFollower(motion, 0.005)
    z, angle = [], 0.0
    for k, t in enumerate(motion.time_s):
        rpm = float(np.interp(t, motion.time_s, motion.spindle_rpm))
        omega = rpm * 2 * math.pi / 60.0
        z.append(follow(k, omega, angle)["z"])
        angle += omega * 0.005
    z = np.array(z)
    assert np.min(np.abs(z - taps[0].end[1])) <= 0.1 + 1e-9  # the bottom reached
    assert abs(z[-1] - taps[0].start[1]) <= 0.1 + 1e-9  # one 0.1 um pulse: the reference's


@pytest.mark.parametrize("text, needle", [
    ("G21 G18\nM3 S100\nG33.1 Z-1\nM2\n", "G33.1 needs K"),
    ("G21 G18\nM3 S100\nG33.1 X1 Z-1 K0.01\nM2\n", "X must not change"),
    ("G21 G18\nM5\nG33.1 Z-1 K0.01\nM2\n", "spindle stopped"),
])
def test_rigid_tapping_refuses_what_it_cannot_tap(text, needle):
    with pytest.raises(ProgramError) as info:
        parse(text, "p.ngc")
    assert needle in str(info.value) and str(info.value).startswith("p.ngc:3:"), str(info.value)


def test_a_percent_line_delimits_a_file_only_from_its_first_line(tmp_path):
    """rs274: a '%' after a comment line is "Bad character '%' used"; blank lines before the
    first '%' are allowed (rs274 reads such a file)."""
    bad = tmp_path / "late.ngc"
    bad.write_text("( a comment first )\n%\nG21 G18\nG0 X1\n%\n")
    with pytest.raises(ProgramError) as info:
        load(bad)
    assert str(info.value).startswith(f"{bad}:2:1: a '%' line after the file's first line")
    good = tmp_path / "blank.ngc"
    good.write_text("\n%\nG21 G18\nG0 X1\n%\n")
    assert len(load(good).segments) == 1


# -- the examples, as LinuxCNC runs them -------------------------------------------------------
EXAMPLES = sorted((__import__("pathlib").Path(__file__).parents[1] / "examples").glob("*.ngc"))


@pytest.mark.parametrize("program", EXAMPLES, ids=lambda p: p.stem)
def test_every_example_moves_as_linuxcnc_moves_it(program):
    """rs274's output for each example (stored: tests/data/linuxcnc/examples, started at the
    micro-lathe's start pose with the examples' tool table), move for move. rs274 prints mm to
    4 decimals, so our moves are rounded to the same 0.1 um grid before moves of no length are
    dropped (a sine's 0.01 um steps at its crest print as repeats); the ends must then agree
    to within that grid's rounding (0.05 um, plus float noise)."""
    from microlathe_sim.nc import MachineLimits, canon

    expected = (program.parents[1] / "tests" / "data" / "linuxcnc" / "examples"
                / f"{program.stem}.expected").read_text()
    prog = load(program, tool_table=program.parent / "tool.tbl", limits=MachineLimits(**FULL))
    ours = canon.program_moves(prog, origin_mm=(0.0, 0.0))
    for m in ours:
        m.end = np.round(m.end, 4)
        m.centre = None if m.centre is None else np.round(m.centre, 4)
    ours = canon.drop_empty(ours, [0.0, 0.0])
    theirs = canon.drop_empty(canon.read_canon(expected, in_mm=True), [0.0, 0.0])
    r = canon.compare(ours, theirs, 5e-5 + 1e-9)
    assert r["mismatch"] is None and r["ours"] == r["theirs"] >= 1, r
