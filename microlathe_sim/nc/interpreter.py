"""The blocks of a program executed: :class:`Interpreter` runs the stream of blocks of
:class:`~microlathe_sim.nc.language.Reader` over a typed :class:`ModalState` into a
:class:`Program` (machine coordinates turned into the slides' at the end, the travel checked).

Each block is executed in LinuxCNC's order of execution (the G-code overview's "G-code Order
of Execution" table, ``docs/src/gcode/overview.adoc`` of LinuxCNC): comment and message (the
reader's), feed mode G93/G94/G95, feed F, spindle speed S, select tool T, change tool M6,
spindle on/off M3/M4/M5, save state M70-M73, coolant, overrides, dwell G4, plane, units,
cutter radius compensation G40-G42, tool length offset G43/G49, coordinate system G54-G59.3,
path control G61/G64, distance mode G90/G91, retract mode, home and coordinate offsets
G28/G30/G10/G92, motion G0-G3/G33/G7x/G76/G8x, stop M0/M1/M2/M30/M60.
:meth:`Interpreter._execute` calls one method a step, in that order, with these departures
(kept from the parser this replaces, so that programs read as before):

* the line's modal words (plane, units, distance, work system, ...) are recorded first
  (:meth:`_modes`), and every step sees them; F and S are read in the units before the line's
  G20/G21 (``Line.units_before``), as LinuxCNC reads them;
* G64's P and Q (path control) are read with the feed words, before T;
* the spindle event of the line (M3/M4/M5, S, G96/G97) is recorded after the tool length
  offset, so that G96's radius is from X0 of the line's own offsets;
* the dwell is queued after that (nothing in between makes a move, so the order of the
  segments is LinuxCNC's); M0/M1/M60 and coolant are recorded (warnings), not executed.

(One change from that parser, for a line with two errors only: M6 is checked before M73, in
LinuxCNC's order, where it checked them in the order of the words.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from microlathe_sim.nc import compensation, drilling
from microlathe_sim.nc.g7x import CYCLES, Cycle
from microlathe_sim.nc.language import ProgramError
from microlathe_sim.nc.modal import MODAL_GROUPS, UNITS_UM, WORK_SYSTEMS, Compensation, ModalState
from microlathe_sim.nc.moves import Line, arc, feed_um_s, straight
from microlathe_sim.nc.path import Segment
from microlathe_sim.nc.program import (
    LATHE_ZERO_MM,
    MachineLimits,
    Program,
    SpindleEvent,
    ToolChange,
)
from microlathe_sim.nc.tools import Tool

NON_MODAL = ("G10", "G28", "G28.1", "G30", "G30.1", "G52", "G53", "G92", "G92.1", "G92.2",
             "G92.3")
G_CODES = ("G0", "G1", "G2", "G3", "G4", "G7", "G8", "G17", "G18", "G20", "G21", "G33", "G33.1",
           "G40",
           "G41", "G41.1", "G42", "G42.1", "G43", "G43.1", "G49", "G61", "G61.1", "G64", "G80",
           "G73", "G81", "G82", "G83", "G85", "G86", "G89", "G98", "G99",
           "G90", "G90.1", "G91", "G91.1", "G94", "G95", "G96", "G97") + WORK_SYSTEMS + \
    NON_MODAL + CYCLES
M_CODES = ("M0", "M1", "M2", "M3", "M4", "M5", "M6", "M7", "M8", "M9", "M30", "M60", "M70",
           "M71", "M72", "M73")
NOTED_M = {"M0": "program pause", "M1": "optional pause", "M60": "pallet change pause",
           "M7": "mist coolant on", "M8": "flood coolant on", "M9": "coolant off"}
"""Recorded and reported; the simulation goes on (coolant is not simulated)."""
SURFACE_UM = {"G21": 1e6, "G20": 304800.0}
"""G96's S unit in um: metres (G21) or feet (G20) per minute."""
HOME_PARAMS = {"G28": (5161, 5163), "G30": (5181, 5183)}
"""LinuxCNC's parameters of the G28 and G30 positions (X, Z), machine coordinates in mm."""
REFUSED_UNDER_COMP = ("G17", "G20", "G21", "G28", "G30", "G43", "G43.1", "G49", "G52", "G53",
                      "G76", "G92", "G10") + WORK_SYSTEMS + tuple(c for c in CYCLES if c != "G70")
"""What LinuxCNC refuses while nose radius compensation is on (and M6, and a dwell, which this
simulator does not queue with the compensated moves)."""
VALUE_WORDS = frozenset("XZIJKRFSPQLDEHUW")
GROUP_OF = {code: group for group, codes in MODAL_GROUPS.items() for code in codes}
"""Each modal code's group (the :class:`ModalState` field it sets)."""


@dataclass
class Output:
    """What the program has become so far; ``mark()`` / ``rewind()`` undo a line in error."""

    segments: list[Segment] = field(default_factory=list)
    spindle: list[SpindleEvent] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    changes: list[ToolChange] = field(default_factory=list)
    events: dict[str, list[int]] = field(default_factory=dict)  # noted M code -> lines
    end_line: int | None = None

    def mark(self) -> tuple:
        return (len(self.segments), len(self.spindle), len(self.warnings), len(self.changes),
                {k: len(v) for k, v in self.events.items()}, self.end_line)

    def rewind(self, mark: tuple) -> None:
        n_seg, n_sp, n_warn, n_ch, events, self.end_line = mark
        del self.segments[n_seg:], self.spindle[n_sp:], self.warnings[n_warn:], \
            self.changes[n_ch:]
        for k in [k for k in self.events if k not in events]:
            del self.events[k]
        for k, n in events.items():
            del self.events[k][n:]


class Interpreter:
    """Executes a reader's blocks (see the module's docstring for the order of a block's
    steps). With ``problems`` (a list), a line in error is noted there and undone (the state
    restored, what it made dropped) and the rest is read on; without it the first error is
    raised."""

    def __init__(self, reader, tools: dict[int, Tool], *, where: str, scale: float,
                 limits: MachineLimits, g54_um: np.ndarray, problems: list[str] | None,
                 require_end: bool = False):
        self.reader, self.tools, self.where, self.problems = reader, tools, where, problems
        self.require_end = require_end  # a file: it must end with M2/M30 or a closing %
        self.limits = limits
        self.state = ModalState.start(limits=limits, scale=scale, g54_um=g54_um,
                                      tool=1 if 1 in tools else None)
        self.out = Output()
        self.m73: dict[int, dict] = {}  # call depth -> the modal state M73 saved there
        self.m70: dict[int, dict] = {}  # call depth -> the modal state M70 saved there

    def run(self) -> Program:
        state, out = self.state, self.out
        state.publish(self.reader)
        self._publish_tool()
        for block in self.reader.blocks():
            self._returned_to(block.depth)
            if not block.words:
                continue
            snap, mark = state.snapshot(), out.mark()
            try:
                line = self._execute(block)
            except ProgramError as err:
                if self.problems is None:
                    raise
                self.problems.append(str(err))  # the line is skipped; the rest is read on
                state.restore(snap)
                out.rewind(mark)
                if getattr(err, "drop_comp", False):
                    state.comp, state.radius_comp = None, "G40"
                continue
            self._close_line(line, mark[0])
            state.publish(self.reader)
            if out.end_line is not None:
                break
        if self.require_end and out.end_line is None and not self.reader.closing_percent:
            self._no_end()
        return self._program()

    def _no_end(self) -> None:
        """A file read to its end with no program end: LinuxCNC refuses it (its messages)."""
        lines = self.reader.main.lines
        last = next((n for n in range(len(lines), 0, -1) if lines[n - 1].strip()), 1)
        what = ("the file ended with no percent sign: it opens with '%', so it must close "
                "with one" if self.reader.opening_percent else
                "the file ended with no percent sign or program end (M2 or M30)")
        err = ProgramError(f"{self.where}:{last}:1: {what}, which LinuxCNC refuses")
        if self.problems is None:
            raise err
        self.problems.append(str(err))

    def _returned_to(self, depth: int) -> None:
        """Calls returned to ``depth``: an M73's state restored, an M70's forgotten."""
        for d in [d for d in self.m73 if d > depth]:
            self.state.update(self.m73.pop(d))
        for d in [d for d in self.m70 if d > depth]:
            del self.m70[d]

    def _close_line(self, line: Line, first: int) -> None:
        """The line's segments (from ``first``) named by its column, and marked per
        revolution when fed so (G95) or synchronised."""
        g95 = self.state.feed_mode == "G95"
        for seg in self.out.segments[first:]:
            if seg.col is None:
                seg.col = line.col
            if seg.where is None and line.where != self.where:  # a subroutine file's line
                seg.where = line.where
            if seg.sync_um_rev > 0 or (g95 and not seg.rapid and seg.kind != "dwell"):
                seg.per_rev = True

    def _execute(self, block) -> Line:
        """One block, one method a step of the order of execution."""
        line = self._read(block)
        self._modes(line)
        self._feed_mode(line)
        self._feed_rate(line)
        self._spindle_speed(line)
        self._path_tolerances(line)
        self._select_tool(line)
        self._change_tool(line)
        self._spindle_on_off(line)
        self._save_state(line)
        self._coolant_and_pauses(line)
        self._cutter_comp(line)
        self._tool_length_offset(line)
        self._spindle_event(line)
        self._dwell(line)
        g53 = self._axis_offsets(line)
        self._motion(line, g53)
        self._unused_words(line)
        self._stop(line)
        return line

    # -- reading the block

    def _read(self, block) -> Line:
        """The block's words by kind; unknown codes, repeated words and Y refused."""
        line = Line(block.where, block.line, block.depth, self.out.warnings)
        for letter, value, col in block.words:
            if letter == "G" or letter == "M":
                code = f"{letter}{round(value, 4):g}"
                if code not in (G_CODES if letter == "G" else M_CODES):
                    raise line.err(col, f"unsupported word {code}")
                (line.gcodes if letter == "G" else line.mcodes).append((code, col))
                line.codes.add(code)
            elif letter in VALUE_WORDS or letter == "T":
                if letter == "T":
                    self._check_tool(line, value, col)
                if letter in line.vals:
                    raise line.err(col, f"word {letter} twice on one line")
                line.vals[letter] = (value, col)
            elif letter == "Y":
                raise line.err(col, "word Y: this lathe has no Y axis")
            else:
                raise line.err(col, f"unsupported word {letter}{value:g}")
        line.col = _first_col(block.words)
        return line

    def _check_tool(self, line: Line, value: float, col: int) -> None:
        if value != int(value) or (int(value) not in self.tools and value != 0):
            held = ", ".join(f"T{t}" for t in sorted(self.tools))
            raise line.err(col, f"tool T{value:g} is not in the tool table (it holds {held})")

    def _modes(self, line: Line) -> None:
        """The line's modal words recorded (one a group); at most one canned cycle."""
        state = self.state
        line.units_before = state.units
        gcodes = line.gcodes
        found: dict[str, list[tuple[str, int]]] = {}  # group -> its codes on the line
        for code, col in gcodes:
            group = GROUP_OF.get(code)
            if group is not None:
                found.setdefault(group, []).append((code, col))
        if any(len(these) > 1 for these in found.values()):
            these = next(found[g] for g in MODAL_GROUPS if len(found.get(g, ())) > 1)
            raise line.err(these[1][1], f"{these[0][0]} and {these[1][0]} on one line (same "
                                        "modal group)")
        for group, these in found.items():
            setattr(state, group, these[0][0])
        self._drilling_ends(line)
        cycle_here = [(c, col) for c, col in gcodes if c in CYCLES]
        if len(cycle_here) > 1:
            raise line.err(cycle_here[1][1], "two canned cycles on one line")
        line.cycle = cycle_here[0] if cycle_here else None

    def _drilling_ends(self, line: Line) -> None:
        """G80 or another motion mode ends a drilling cycle (G80: no motion mode, as
        LinuxCNC's G80)."""
        state = self.state
        if line.has("G80") or (state.motion not in drilling.DRILL_CYCLES and
                               state.drill is not None):
            state.drill = None
            if state.motion in drilling.DRILL_CYCLES:
                state.motion = None

    # -- the steps, in LinuxCNC's order of execution

    def _feed_mode(self, line: Line) -> None:
        """G94/G95 (recorded by _modes) clear F, even when already in force (LinuxCNC)."""
        if line.has("G94") or line.has("G95"):
            self.state.feed = None

    def _feed_rate(self, line: Line) -> None:
        """F, in the units before the line's G20/G21; feeds are not scaled."""
        if "F" in line.vals:
            f, col = line.vals["F"]
            if f <= 0:
                raise line.err(col, f"feed F must be positive, got {f:g}")
            self.state.feed = f * UNITS_UM[line.units_before]  # um/min (G94) or um/rev (G95)

    def _spindle_speed(self, line: Line) -> None:
        """S: rpm (G97) or surface speed (G96, with D the highest rpm)."""
        state, vals = self.state, line.vals
        g96_here = line.has("G96")
        line.css_change = g96_here or line.has("G97")
        comp_here = [(c, col) for c, col in line.gcodes if c in MODAL_GROUPS["radius_comp"]]
        line.comp_word = comp_here[0] if comp_here else None
        if "D" in vals and not line.cycle and not (comp_here and comp_here[0][0] != "G40"):
            self._css_limit(line, g96_here)
        if "S" in vals:
            srpm, col = vals["S"]
            if srpm < 0:
                raise line.err(col, f"spindle speed S must be >= 0, got {srpm:g}")
            if state.spindle_mode == "G96":
                state.css = srpm * SURFACE_UM[line.units_before] / 60.0  # um/s
            else:
                top = self.limits.spindle_max_rpm
                if srpm > top:
                    line.warnings.append(f"{line.where}:{line.lineno}: S{srpm:g} above the "
                                         f"spindle's {top:g} rpm, clamped")
                    srpm = top
                state.rpm = srpm
        if g96_here and "S" not in vals:
            raise line.err(line.col_of("G96"), "G96 needs S (the surface speed, m/min under "
                                               "G21, ft/min under G20)")

    def _css_limit(self, line: Line, g96_here: bool) -> None:
        """G96's D: the highest spindle speed under constant surface speed."""
        d, col = line.vals.pop("D")
        if not g96_here and self.state.spindle_mode != "G96":
            raise line.err(col, "word D is only read with G96 (the highest spindle speed under "
                                "constant surface speed)")
        if d <= 0:
            raise line.err(col, f"G96 D must be positive, got {d:g}")
        self.state.css_max = min(d, self.limits.spindle_max_rpm)
        line.css_change = True

    def _path_tolerances(self, line: Line) -> None:
        """G64's P and Q (blending tolerances): read, and the planner stops exactly."""
        vals = line.vals
        for k in ("P", "Q"):
            if k in vals and self.state.path == "G64" and line.has("G64"):
                if vals[k][0] < 0:
                    raise line.err(vals[k][1], f"G64 {k} must be >= 0")
                vals.pop(k)
        if "Q" in vals and not line.cycle and self.state.motion not in ("G73", "G83"):
            raise line.err(vals["Q"][1], "word Q is only read with G64, G70-G72, G73, G76 "
                                         "and G83")

    def _select_tool(self, line: Line) -> None:
        if "T" in line.vals:
            self.state.tool_selected = int(line.vals.pop("T")[0])  # T0: no tool (LinuxCNC)

    def _change_tool(self, line: Line) -> None:
        state = self.state
        for code, col in line.mcodes:
            if code != "M6":
                continue
            if state.tool_selected is None:
                raise line.err(col, "M6 without a tool selected: give T first")
            state.tool = state.tool_selected
            tool = self.tools.get(state.tool, Tool(0, 0, comment="no tool (T0 unloads)"))
            self.out.changes.append(ToolChange(line.lineno, tool.number, tool.comment))
            self._publish_tool()
            if tool.number not in (0, 1):
                line.warnings.append(
                    f"{line.where}:{line.lineno}: T{tool.number} loaded: the machine's one tool "
                    "is the diamond; this tool's offsets and nose radius move the path, the cut "
                    "is the diamond's")

    def _publish_tool(self) -> None:
        """#5400-#5413, the loaded tool's number, offsets X Y Z A B C U V W, diameter, front
        and back angles and orientation, as LinuxCNC's ``set_tool_parameters`` sets them at
        M6: the table's values as written (a scaled program's table is read unscaled), zeros
        with no tool loaded."""
        params, n = self.reader.params, self.state.tool
        tool = self.tools.get(n) if n else None
        for p in range(5400, 5414):
            params[p] = 0.0
        if tool is None:
            return
        scale = self.state.scale
        params[5400] = float(tool.number)
        params[5401], params[5403] = tool.x_mm / scale, tool.z_mm / scale
        for k, v in tool.other_offsets:  # Y, A, B, C, U, V, W: 5402, 5404-5409 (never
            params[5401 + "XYZABCUVW".index(k)] = v  # scaled: no axis of this machine)
        params[5410] = tool.diameter_mm / scale
        params[5411], params[5412] = tool.front_angle_deg, tool.back_angle_deg
        params[5413] = float(tool.orientation)

    def _spindle_on_off(self, line: Line) -> None:
        line.spindle_change = None
        for code, _col in line.mcodes:
            if code in ("M3", "M4", "M5"):
                self.state.spindle = code
                line.spindle_change = code

    def _save_state(self, line: Line) -> None:
        """M70 saves the modal state at this call level, M71 forgets it, M72 restores what
        M70 or M73 saved at this level; M73 saves it for the subroutine's return (LinuxCNC's
        M70-M73; what is saved: ``SAVED_BY_M73``)."""
        for code, col in line.mcodes:
            if code == "M70":
                self.m70[line.depth] = self.state.saved()
            elif code == "M71":
                self.m70.pop(line.depth, None)
            elif code == "M72":
                saved = self.m70.get(line.depth, self.m73.get(line.depth))
                if saved is None:  # rs274: "Cannot restore context from invalid stack frame"
                    raise line.err(col, "M72: no modal state saved at this call level "
                                        "(M70 or M73 first)")
                self.state.update(saved)
            elif code == "M73":
                if line.depth == 0:
                    raise line.err(col, "M73 (save the modal state for the return) outside a "
                                        "subroutine")
                self.m73[line.depth] = self.state.saved()

    def _coolant_and_pauses(self, line: Line) -> None:
        """M7/M8/M9 and M0/M1/M60: recorded (reported at the end), the simulation goes on."""
        for code, _col in line.mcodes:
            if code in NOTED_M:
                self.out.events.setdefault(code, []).append(line.lineno)

    def _cutter_comp(self, line: Line) -> None:
        """Nose radius compensation: what it refuses while on; G40 (its next move is the
        exit), G41/G42 (D: a tool number, default the tool in the spindle; its D/2 and Q from
        the tool table), G41.1/G42.1 (D the nose's diameter, L its orientation)."""
        state = self.state
        if state.comp is not None:
            self._refuse_under_comp(line)
        if line.comp_word is None:
            return
        code, col = line.comp_word
        if code == "G40":
            if state.comp is not None:
                state.comp.exit = True
            return
        if state.comp is not None:
            raise line.err(col, f"{code} while compensation is already on (G40 first)")
        if state.plane != "G18":
            raise line.err(col, f"{code} needs the XZ plane (G18)")
        r, orientation = (self._tool_nose(line, code, col) if code in ("G41", "G42") else
                          self._given_nose(line, code, col))
        state.radius_comp = code
        state.comp = Compensation(code, "left" if code.startswith("G41") else "right", r,
                                  orientation, state.pos.copy(), line.lineno)

    def _refuse_under_comp(self, line: Line) -> None:
        exiting = self.state.comp is not None and self.state.comp.exit  # G40 given: the
        # next move is the exit, and a G53 move may be it (LinuxCNC accepts G53 after G40)
        bad = [(c, col) for c, col in line.gcodes if c in REFUSED_UNDER_COMP
               and not (exiting and c == "G53")]
        bad += [(c, col) for c, col in line.mcodes if c == "M6"]
        bad += [(c, col) for c, col in line.gcodes if c == "G4"]
        if bad:
            raise line.err(bad[0][1], f"{bad[0][0]} while nose radius compensation is on "
                                      "(G41/G42): give G40 first")

    def _tool_nose(self, line: Line, code: str, col: int) -> tuple[float, int]:
        """G41/G42: the nose radius [um] and orientation of tool D or of the spindle's."""
        if "D" in line.vals:
            dv, dcol = line.vals.pop("D")
            if dv != int(dv) or int(dv) not in self.tools:
                raise line.err(dcol, f"{code} D{dv:g}: D is a tool number in the tool table")
            tool = self.tools[int(dv)]
        else:
            tool = self.tools.get(self.state.tool) if self.state.tool else None
            if tool is None:
                raise line.err(col, f"{code} with no tool in the spindle: give T M6 or D")
        return tool.nose_radius_mm * 1000.0, tool.orientation

    def _given_nose(self, line: Line, code: str, col: int) -> tuple[float, int]:
        """G41.1/G42.1: D the nose's diameter, L its orientation (default 0)."""
        vals = line.vals
        if "D" not in vals:
            raise line.err(col, f"{code} needs D (the nose's diameter)")
        dv, dcol = vals.pop("D")
        if dv < 0:
            raise line.err(dcol, f"{code} D must be >= 0")
        orientation = 0
        if "L" in vals:
            lv, lcol = vals.pop("L")
            if lv != int(lv) or not 0 <= lv <= 9:
                raise line.err(lcol, f"{code} L{lv:g}: the orientation is 0 to 9")
            orientation = int(lv)
        return dv * self.state.unit_um() / 2, orientation

    def _tool_length_offset(self, line: Line) -> None:
        """G43 (H, or the tool in the spindle), G43.1 (X/Z in program units), G49."""
        state, vals = self.state, line.vals
        g43 = [(c, col) for c, col in line.gcodes if c in ("G43", "G43.1", "G49")]
        if "H" in vals and not (line.has("G43") or line.has("G76")):
            raise line.err(vals["H"][1], "word H is only read with G43 and G76")
        if not g43:
            return
        code, col = g43[0]
        if code == "G43":
            t = self._length_tool(line, col)
            state.tool_offset = 1000.0 * np.array([t.x_mm, t.z_mm])
        elif code == "G43.1":
            off = np.zeros(2)
            for k, i in (("X", 0), ("Z", 1)):
                if k in vals:
                    off[i] = state.axis_um(k, vals.pop(k)[0], state.unit_um())
            state.tool_offset = off
        else:
            state.tool_offset = np.zeros(2)

    def _length_tool(self, line: Line, col: int) -> Tool:
        """G43's tool: H, or the tool in the spindle; H0 / T0 zero offsets."""
        if "H" in line.vals:
            h, hcol = line.vals.pop("H")
            if h != int(h) or (int(h) not in self.tools and h != 0):
                held = ", ".join(f"T{t}" for t in sorted(self.tools))
                raise line.err(hcol, f"tool length offset H{h:g} is not in the tool table (it "
                                     f"holds {held})")
            n = int(h)
        else:
            n = self.state.tool
        if n is None:
            raise line.err(col, "G43 without H and with no tool in the spindle")
        return self.tools.get(n, Tool(0, 0))

    def _spindle_event(self, line: Line) -> None:
        """A spindle event when the line starts, stops or changes the spindle."""
        state = self.state
        if not (line.spindle_change or line.css_change or
                ("S" in line.vals and state.spindle != "M5")):
            return
        sign = {"M3": 1.0, "M4": -1.0, "M5": 0.0}[state.spindle]
        css = state.spindle_mode == "G96" and state.spindle != "M5"
        top = self.limits.spindle_max_rpm
        self.out.spindle.append(SpindleEvent(
            line.lineno, sign * state.rpm_at(state.pos[0]), len(self.out.segments),
            css_um_s=state.css if css else 0.0,
            max_rpm=min(state.css_max, top) if css else top,
            axis_x_um=float(state.active_offset()[0])))

    def _dwell(self, line: Line) -> None:
        if not line.has("G4"):
            return
        if "P" not in line.vals:
            raise line.err(line.col_of("G4"), "G4 needs P (seconds)")
        p, col = line.vals["P"]
        if p < 0:
            raise line.err(col, f"dwell P must be >= 0, got {p:g}")
        pos = self.state.pos
        self.out.segments.append(Segment("dwell", pos.copy(), pos.copy(), 0.0, line.lineno,
                                         dwell_s=p))

    def _axis_offsets(self, line: Line) -> bool:
        """G10 L2/L20, G28/G28.1/G30/G30.1, G92/G92.1/G92.2/G92.3 (their axis words consumed)
        and G53 (this line's motion in machine coordinates): after the coordinate system is
        selected, before motion. Returns whether G53 is on the line."""
        these = [(c, col) for c, col in line.gcodes if c in NON_MODAL]
        if len(these) > 1:
            raise line.err(these[1][1], f"{these[0][0]} and {these[1][0]} on one line (same "
                                        "modal group)")
        if not these:
            return False
        code, col = these[0]
        state = self.state
        if code == "G53":
            if state.motion not in ("G0", "G1") or state.distance != "G90":
                raise line.err(col, "G53 needs G0 or G1 and absolute distances (G90)")
            return True
        if code in ("G28", "G30"):
            for target in self._home(line, code):
                self.out.segments.append(Segment("line", state.pos.copy(), target.copy(),
                                                 self.limits.feed_limit_um_s, line.lineno,
                                                 rapid=True))
                state.pos = target.copy()
        elif code in ("G28.1", "G30.1"):
            px, pz = HOME_PARAMS[code[:3]]
            params = self.reader.params
            params[px], params[pz] = state.pos[0] / 1000.0, state.pos[1] / 1000.0
        elif code.startswith("G92") or code == "G52":
            self._g92(line, code, col)
        else:
            self._g10(line, col)
        return False

    def _axis_words(self, line: Line) -> dict[int, float]:
        """The line's X and Z (consumed) in um, by axis index."""
        out = {}
        u = self.state.unit_um()
        for k, i in (("X", 0), ("Z", 1)):
            if k in line.vals:
                out[i] = self.state.axis_um(k, line.vals.pop(k)[0], u)
        return out

    def _home(self, line: Line, code: str) -> list[np.ndarray]:
        """G28/G30: the rapid moves' targets, through the point given (if any); only the axes
        named go on to the stored position."""
        state = self.state
        px, pz = HOME_PARAMS[code]
        params = self.reader.params
        home = 1000.0 * np.array([params.get(px, 0.0), params.get(pz, 0.0)])  # machine, mm
        given = self._axis_words(line)
        if not given:
            return [home]
        inter = state.pos.copy()
        off = state.active_offset()
        for i, v in given.items():
            inter[i] = state.pos[i] + v if state.distance == "G91" else v + off[i]
        final = inter.copy()
        for i in given:
            final[i] = home[i]
        return [inter, final]

    def _g92(self, line: Line, code: str, col: int) -> None:
        state = self.state
        if code == "G92":
            given = self._axis_words(line)
            if not given:
                raise line.err(col, "G92 needs an axis word (X and/or Z)")
            base = state.offsets[state.work] + state.tool_offset
            g92 = state.g92.copy()  # replaced, not changed in place (ModalState.snapshot)
            for i, v in given.items():  # the current point becomes v
                g92[i] = state.pos[i] - base[i] - v
            state.g92, state.g92_on = g92, True
        elif code == "G52":  # a local offset: G92's register set to the words, absolute
            given = self._axis_words(line)  # in G91 too (LinuxCNC; rs274 -g agrees)
            if not given:
                raise line.err(col, "G52 needs an axis word (X and/or Z)")
            g92 = state.g92.copy()
            for i, v in given.items():
                g92[i] = v
            state.g92, state.g92_on = g92, True
        elif code == "G92.1":
            state.g92 = np.zeros(2)
        else:
            state.g92_on = code == "G92.3"

    def _g10(self, line: Line, col: int) -> None:
        """G10 L2 (a system's origin, machine coordinates) / L20 (the current point becomes
        the value in that system), P0 the active system."""
        state, vals = self.state, line.vals
        if "L" not in vals or vals["L"][0] not in (2, 20):
            raise line.err(col, "G10 needs L2 or L20 (work offsets; tool table entries are "
                                "given by --tool-table)")
        if "P" not in vals or vals["P"][0] != int(vals["P"][0]) or not 0 <= vals["P"][0] <= 9:
            raise line.err(col, "G10 L2/L20 needs P0 (the active system) to P9")
        level, n = int(vals.pop("L")[0]), int(vals.pop("P")[0])
        system = state.work if n == 0 else WORK_SYSTEMS[n - 1]
        origin = state.offsets[system].copy()  # replaced, not changed in place (snapshot)
        for i, v in self._axis_words(line).items():
            if level == 2:
                origin[i] = v
            else:
                g92 = state.g92[i] if state.g92_on else 0.0
                origin[i] = state.pos[i] - v - g92 - state.tool_offset[i]
        state.offsets = {**state.offsets, system: origin}

    def _motion(self, line: Line, g53: bool) -> None:
        """A canned cycle, then the motion mode's move to the axis words (G53: machine
        coordinates)."""
        if line.cycle:
            self._cycle(line)
        state, vals = self.state, line.vals
        axes_given = [k for k in ("X", "Z") if k in vals]
        motion = state.motion
        if self._drills(line, axes_given, g53):
            return
        if axes_given and not line.has("G4"):
            if motion is None:
                raise line.err(vals[axes_given[0]][1], "axis words without a motion mode (G0, "
                                                       "G1, G2 or G3)")
            self._move(line, motion, axes_given, g53)
        elif motion in ("G2", "G3") and any(k in vals for k in "IKR") and not axes_given:
            col = min(vals[k][1] for k in "IKR" if k in vals)
            raise line.err(col, f"{motion} needs an end point (X and/or Z)")
        line.axes_given = axes_given

    def _cycle(self, line: Line) -> None:
        code, col = line.cycle
        state, segments = self.state, self.out.segments
        for kind, target in Cycle(code, col, line, state, self.reader).moves():
            if kind == "seg":  # a compensated G70 pass's own segment, or a profile's arc
                segments.append(target)
                state.pos = target.end.copy()
                continue
            segments.append(straight(kind, state.pos, target, line, state, col))
            state.pos = target

    def _move(self, line: Line, motion: str, axes_given: list[str], g53: bool) -> None:
        """G0, G1, G2/G3 or G33 to the line's X/Z (absolute words are program coordinates:
        the machine's are offset from them)."""
        state, vals = self.state, line.vals
        pos = state.pos
        target = pos.copy()
        u = state.unit_um()
        offset = np.zeros(2) if g53 else state.active_offset()
        line.offset = offset
        for k, i in (("X", 0), ("Z", 1)):
            if k in vals:
                v = state.axis_um(k, vals[k][0], u)
                target[i] = target[i] + v if state.distance == "G91" else v + offset[i]
        col = vals[axes_given[0]][1]
        if motion == "G0":
            self._emit(Segment("line", pos.copy(), target, self.limits.feed_limit_um_s,
                               line.lineno, rapid=True), line)
        elif motion == "G1":
            feed = feed_um_s(line, col, motion, state)
            self._emit(Segment("line", pos.copy(), target, feed, line.lineno), line)
        elif motion == "G33":
            self._g33(line, target, col)
        elif motion == "G33.1":
            self._g33_1(line, target, col)
            return  # the tap ends where it started
        else:
            feed = feed_um_s(line, col, motion, state)
            self._emit(arc(state, motion, pos, target, vals, at=(line.where, line.lineno), u=u,
                           feed=feed, offset=offset), line)
        state.pos = target

    def _drills(self, line: Line, axes_given: list[str], g53: bool) -> bool:
        """A line of a drilling cycle with X, Z or R: its holes drilled (True)."""
        motion = self.state.motion
        if motion in drilling.DRILL_CYCLES and (axes_given or "R" in line.vals) \
                and not line.has("G4"):
            self._drill(line, motion, g53)
            line.axes_given = axes_given
            return True
        return False

    def _drill(self, line: Line, code: str, g53: bool) -> None:
        """A drilling cycle (G73, G81-G83, G85, G86, G89) under G17, along Z: L holes, each
        approached as LinuxCNC's convert_cycle_xy (up to R if below it, across at that
        level, down to R), then the cycle's moves (:func:`drilling.hole_ops`)."""
        state = self.state
        where = line.col_of(code) if line.has(code) else line.col
        if state.plane != "G17":
            raise line.err(where, f"{code} under G18 drills along Y, which this lathe has "
                                  "not: G17 drills along Z (rs274: \"Y value unspecified in xz "
                                  "plane canned cycle\")")
        if state.comp is not None or g53:
            raise line.err(where, f"{code} with nose radius compensation on or G53")
        il, words, reps, x_word = self._drill_words(line, code, where)
        u, offset = state.unit_um(), state.active_offset()
        incremental = state.distance == "G91"  # R from the initial Z, Z from R
        r = il + words["R"] * u if incremental else words["R"] * u + offset[1]
        bottom = r + words["Z"] * u if incremental else words["Z"] * u + offset[1]
        q_um, p_s = abs(words.get("Q", 0.0)) * u, words.get("P", 0.0)
        why = drilling.check_levels(code, r, bottom, q_um)
        if why is not None:
            raise line.err(where, f"{code}: {why}")
        clear = max(r, il) if state.retract == "G98" else r
        line.feed_now = feed_um_s(line, where, code, state)
        try:
            ops = drilling.hole_ops(code, r, bottom, clear, q_um=q_um, p_s=p_s,
                                    delta_um=drilling.RAPID_DELTA_UM * state.scale)
        except ValueError as e:
            raise line.err(where, str(e)) from None
        x = state.pos[0]
        for _ in range(reps):
            if x_word is not None:
                x = x + x_word if incremental else x_word + offset[0]
            self._drill_approach(line, x, r)
            for op in ops:
                self._drill_op(line, op)
        state.drill = (il, tuple(sorted(words.items())))

    def _drill_words(self, line: Line, code: str, where: int) -> tuple:
        """The cycle's initial Z, its R/Z/Q/P (kept from its earlier lines), L and X [um]."""
        state, vals = self.state, line.vals
        il, sticky = state.drill if state.drill is not None else (state.pos[1], ())
        words = dict(sticky)
        for k in ("R", "Z", "Q", "P"):
            if k in vals:
                words[k] = vals.pop(k)[0]
        for k, what in (("R", "the retract level"), ("Z", "the bottom")):
            if k not in words:
                raise line.err(where, f"{code} needs {k} ({what}); later lines of the cycle "
                                      "may leave it out")
        if words.get("P", 0.0) < 0:
            raise line.err(where, f"{code} P (dwell) must be >= 0, got {words['P']:g}")
        reps = 1
        if "L" in vals:
            lv, lcol = vals.pop("L")
            if lv != int(lv) or not 1 <= lv <= 10_000:
                raise line.err(lcol, f"{code} L (repeats) must be a whole number 1 to 10000, "
                                     f"got {lv:g}")
            reps = int(lv)
        x_word = state.axis_um("X", vals.pop("X")[0], state.unit_um()) if "X" in vals else None
        return il, words, reps, x_word

    def _drill_approach(self, line: Line, x: float, r: float) -> None:
        """To the hole at R: up to R if below it, across at that level, down to R."""
        state, rapid = self.state, self.limits.feed_limit_um_s
        level = state.pos[1]
        targets = [np.array([x, max(level, r)]), np.array([x, r])]
        if level < r:
            targets.insert(0, np.array([state.pos[0], r]))
        for target in targets:
            self._emit(Segment("line", state.pos.copy(), target, rapid, line.lineno,
                               rapid=True), line)
            state.pos = target

    def _drill_op(self, line: Line, op: tuple) -> None:
        state, pos = self.state, self.state.pos
        if op[0] in ("rapid", "feed"):
            target = np.array([pos[0], op[1]])
            self._emit(Segment("line", pos.copy(), target,
                               self.limits.feed_limit_um_s if op[0] == "rapid"
                               else line.feed_now, line.lineno, rapid=op[0] == "rapid"), line)
            state.pos = target
        elif op[0] == "dwell":
            self.out.segments.append(Segment("dwell", pos.copy(), pos.copy(), 0.0, line.lineno,
                                             dwell_s=op[1]))
        else:  # G86: the spindle stopped for the rapid out, then started again
            sign = {"M3": 1.0, "M4": -1.0, "M5": 0.0}[state.spindle]
            self._spindle_now(line, 0.0 if op[0] == "spindle_stop"
                              else sign * state.rpm_at(pos[0]))

    @staticmethod
    def _pitch_k(line: Line, col: int, code: str, what: str) -> tuple[float, int]:
        """A synchronised move's K (taken from the line) and its column: required, positive,
        and with no F beside it (the feed is K a revolution)."""
        vals = line.vals
        if "K" not in vals:
            raise line.err(col, f"{code} needs K ({what})")
        if "F" in vals:
            raise line.err(vals["F"][1], f"{code} takes no F: its feed is K a revolution")
        k, kcol = vals.pop("K")
        if k <= 0:
            raise line.err(kcol, f"{code} K must be positive, got {k:g}")
        return k, kcol

    def _g33(self, line: Line, target: np.ndarray, col: int) -> None:
        """G33: a move synchronised to the spindle, K a revolution."""
        k, kcol = self._pitch_k(line, col, "G33", "the distance per revolution")
        line.pitch_um = abs(k) * self.state.unit_um()
        if self.state.comp is not None:
            raise line.err(col, "G33 with nose radius compensation on")
        self.out.segments.append(straight("sync", self.state.pos, target, line, self.state,
                                          kcol))

    def _g33_1(self, line: Line, target: np.ndarray, col: int) -> None:
        """G33.1: rigid tapping along Z, K a revolution: in synchronised to the bottom, the
        spindle reversed, out synchronised to the start, the spindle's direction restored (as
        LinuxCNC's RIGID_TAP; the spindle follower times both by the measured spindle)."""
        state = self.state
        k, kcol = self._pitch_k(line, col, "G33.1", "the tap's pitch, a revolution")
        if state.comp is not None:
            raise line.err(col, "G33.1 with nose radius compensation on")
        if abs(target[0] - state.pos[0]) > 1e-9:
            raise line.err(col, "G33.1 taps along Z on the spindle axis: X must not change")
        if state.spindle == "M5":
            raise line.err(col, "G33.1 with the spindle stopped: start it (M3/M4 with S) first")
        line.pitch_um = k * state.unit_um()
        start = state.pos.copy()
        sign = 1.0 if state.spindle == "M3" else -1.0
        self.out.segments.append(straight("sync", start, target, line, state, kcol))
        self._spindle_now(line, -sign * state.rpm_at(start[0]))  # reversed at the bottom
        self.out.segments.append(straight("sync", target, start, line, state, kcol))
        self._spindle_now(line, sign * state.rpm_at(start[0]))
        state.pos = start

    def _spindle_now(self, line: Line, rpm: float) -> None:
        """A spindle event before the next segment (a cycle's own stop, start or reversal)."""
        self.out.spindle.append(SpindleEvent(line.lineno, rpm, len(self.out.segments),
                                             axis_x_um=float(self.state.active_offset()[0])))

    def _unused_words(self, line: Line) -> None:
        """The words no step read: refused, naming what reads them."""
        vals, motion = line.vals, self.state.motion
        for k in ("I", "K", "R"):
            if k in vals and (motion not in ("G2", "G3") or not line.axes_given):
                raise line.err(vals[k][1], f"word {k} is only read with G2/G3 (and K with G33, "
                                           "G76)")
        for k in ("J", "E", "U", "W", "H"):
            if k in vals:
                raise line.err(vals[k][1], f"word {k} is only read with G76 (and H with G43)")
        if "P" in vals and not line.has("G4"):
            raise line.err(vals["P"][1], "word P is only read with G4, G10 and G64")
        if "L" in vals:
            raise line.err(vals["L"][1], "word L is only read with G10")

    def _stop(self, line: Line) -> None:
        """M2/M30 end the program (what follows is not read); M0/M1/M60 were recorded."""
        for code, _col in line.mcodes:
            if code in ("M2", "M30"):
                self.out.end_line = line.lineno

    # -- moves under nose radius compensation

    def _emit(self, seg: Segment, line: Line) -> None:
        """A move, or under G41/G42 into the compensation's buffer; the move after G40 ends
        it (the exit) and the buffer's compensated path is appended."""
        comp = self.state.comp
        if seg.col is None:
            seg.col = line.col
        if comp is None:
            self.out.segments.append(seg)
            return
        if not comp.exit:
            comp.moves.append(seg)
            return
        if seg.kind != "line":
            raise line.err(1, "the move after G40 must be a straight line, not an arc "
                              "(LinuxCNC)")
        self._flush(comp, seg, line.where)

    def _flush(self, comp: Compensation, exit_to: Segment | None, where: str) -> None:
        try:
            self.out.segments.extend(compensation.compensate(
                comp.moves, comp.start, comp.side, comp.r, comp.orientation, exit_to))
        except compensation.CompensationError as e:
            at = comp.moves[e.index].line if e.index < len(comp.moves) else comp.line
            bad = ProgramError(f"{where}:{at}:1: {comp.code}: {e}")
            bad.drop_comp = True  # the compensation ends with its error
            raise bad from None
        self.state.comp = None

    # -- the end of the program

    def _program(self) -> Program:
        """The program: the compensation ended, the noted M codes reported, the segments in
        slide coordinates, the travel checked."""
        where, out = self.where, self.out
        if self.state.comp is not None:  # the program ends with the compensation on
            try:
                self._flush(self.state.comp, None, where)
            except ProgramError as e:
                if self.problems is None:
                    raise
                self.problems.append(str(e))
        for code, lines in out.events.items():  # recorded, grouped: the simulation goes on
            at = ", ".join(str(n) for n in lines[:5]) + (f" and {len(lines) - 5} more"
                                                         if len(lines) > 5 else "")
            out.warnings.append(f"{where}:{lines[0]}: {code} ({NOTED_M[code]}) at "
                                f"line{'s' if len(lines) > 1 else ''} {at}: recorded, the "
                                "simulation goes on")
        for seg in out.segments:  # machine coordinates to the slides' (a half turn in X-Z)
            _to_slides(seg)
        for ev in out.spindle:
            ev.axis_x_um = -ev.axis_x_um
        prog = Program(where, out.segments, out.spindle, out.warnings, out.end_line,
                       out.changes)
        for seg in out.segments:  # in program order: the first move that leaves is named
            self._check_travel(seg)
        return prog

    def _check_travel(self, seg: Segment) -> None:
        travel = self.limits.travel_um
        if seg.kind != "arc" or not math.isfinite(seg.length):  # a line's extremes: its ends
            ends = (float(seg.start[0]), float(seg.start[1]), float(seg.end[0]),
                    float(seg.end[1]))
            if all(abs(c) <= travel + 1e-6 for c in ends):  # (False for NaN: checked below)
                return
            pts = np.array([seg.start, seg.end], dtype=float)
        else:
            with np.errstate(all="ignore"):
                pts = np.atleast_2d(seg.point(np.linspace(0, seg.length, 181)))
        for i, name in ((0, "X"), (1, "Z")):
            coords = pts[:, i]
            bad = ~np.isfinite(coords) | (np.abs(coords) > travel + 1e-6)
            if not np.any(bad):
                continue
            reach = coords[np.argmax(np.where(np.isfinite(coords), np.abs(coords), np.inf))]
            lathe = -reach - 1000.0 * LATHE_ZERO_MM[i]
            err = ProgramError(f"{seg.where or self.where}:{seg.line}:{seg.col or 1}: the "
                               "move leaves the "
                               f"{name} slide's travel (+/-{travel / 1000:g} mm from the start "
                               f"pose, machine zero): {name} reaches {-reach / 1000:.4g} mm in "
                               f"machine coordinates (G53), {lathe / 1000:.4g} mm in the "
                               "default G54")
            if self.problems is None:
                raise err
            self.problems.append(str(err))


def _first_col(words: list) -> int:
    """Where a line's move is named in errors: its first X/Z, else its P, else its start."""
    firsts = [c for k, _v, c in words if k in "XZ"] or \
        [c for k, _v, c in words if k == "P"] or [words[0][2]]
    return firsts[0]


def _to_slides(seg: Segment) -> None:
    """A segment in machine coordinates (lathe directions) to slide displacements: both axes
    reversed, a half turn of the X-Z plane (arcs keep their sense of rotation)."""
    seg.start = -np.asarray(seg.start, float)
    seg.end = -np.asarray(seg.end, float)
    if seg.kind == "arc":
        seg.centre = -seg.centre
        seg.theta0 = seg.theta0 + math.pi
