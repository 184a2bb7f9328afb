"""The LinuxCNC dialect beyond motion: how a file must end, how long a program may loop, and
the words real lathe programs use (tool parameters, numbered programs, drilling cycles, modal
state). The oracle is LinuxCNC's own behaviour, read from its interpreter's sources and runs of
its standalone ``rs274`` (quoted where a case was run)."""

from __future__ import annotations

import pytest

from microlathe_sim.nc import ProgramError, load, parse
from microlathe_sim.nc import language


# -- the end of a file -------------------------------------------------------------------------
@pytest.mark.parametrize("text, needle", [
    # rs274 -g: "File ended with no percent sign or program end"
    ("G21 G18\nG0 X1\n", "no percent sign or program end"),
    # rs274 -g: "File ended with no percent sign" (it opened with one)
    ("%\nG21 G18\nG0 X1\n", "no percent sign: it opens with '%'"),
])
def test_a_file_without_its_end_is_refused_as_linuxcnc_refuses_it(tmp_path, text, needle):
    path = tmp_path / "p.ngc"
    path.write_text(text)
    with pytest.raises(ProgramError) as info:
        load(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}:3:1:") or msg.startswith(f"{path}:2:1:"), msg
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
    assert str(info.value).startswith(("loop.ngc:3:1:", "loop.ngc:2:1:", "loop.ngc:4:1:"))
