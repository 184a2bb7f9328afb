"""The interpreter's state between blocks, typed: :class:`ModalState`.

LinuxCNC's modal groups are its fields (one code each, the one in force), with the values the
words leave behind (feed, spindle speed, tool, offsets, G92, the current point) and the nose
radius compensation's buffer (:class:`Compensation`). ``snapshot()`` / ``restore()`` undo a
line in error (``microlathe check`` reads on after it); ``saved()`` / ``update()`` are M73's
save and its return's restore.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from microlathe_sim.nc.path import Segment
from microlathe_sim.nc.program import DEFAULT_LIMITS, MachineLimits

UNITS_UM = {"G20": 25400.0, "G21": 1000.0}
WORK_SYSTEMS = ("G54", "G55", "G56", "G57", "G58", "G59", "G59.1", "G59.2", "G59.3")
"""LinuxCNC's work coordinate systems, P1 to P9 of G10: G54 at LATHE_ZERO_MM, the others at
machine zero (the start pose) until set."""
MODAL_GROUPS = {"motion": ("G0", "G1", "G2", "G3", "G33", "G33.1", "G73", "G81", "G82", "G83",
                           "G85", "G86", "G89"), "plane": ("G17", "G18"), "retract": ("G98", "G99"),
                "units": ("G20", "G21"), "distance": ("G90", "G91"),
                "arc_distance": ("G90.1", "G91.1"), "lathe": ("G7", "G8"),
                "path": ("G61", "G61.1", "G64"), "tool_comp": ("G43", "G43.1", "G49"),
                "radius_comp": ("G40", "G41", "G42", "G41.1", "G42.1"),
                "cycle": ("G80",), "spindle_mode": ("G96", "G97"),
                "feed_mode": ("G94", "G95"), "work": WORK_SYSTEMS}
"""The modal groups read, by the :class:`ModalState` field that holds each."""
SAVED_BY_M73 = ("motion", "plane", "units", "distance", "arc_distance", "lathe", "path",
                "spindle_mode", "feed_mode", "work", "feed", "rpm", "css", "css_max")
"""What M73 saves in a subroutine and its return restores (LinuxCNC's M73: the modal groups,
the feed and the speed; the spindle's on/off state is not restored here)."""


@dataclass
class Compensation:
    """G41/G42 under way: its moves are buffered until the move after G40 (the exit)."""

    code: str
    side: str  # "left" (G41, G41.1) or "right"
    r: float  # the nose radius [um]
    orientation: int
    start: np.ndarray
    line: int
    moves: list[Segment] = field(default_factory=list)
    exit: bool = False  # G40 given: the next move is the exit


@dataclass
class ModalState:
    """The modes in force and what the words left (machine coordinates, um, lathe directions).

    The arrays and the ``offsets`` dict are replaced, never changed in place (so that
    :meth:`snapshot` can be shallow). ``pos`` is the current point; ``offsets`` the work
    systems' origins; ``g92`` the G92
    offset (``g92_on`` whether it applies); ``tool_offset`` the tool length offset (G43).
    ``feed`` is um/min (G94) or um/rev (G95), None until F; ``rpm`` the programmed speed,
    ``css`` G96's surface speed [um/s] and ``css_max`` its D."""

    limits: MachineLimits = DEFAULT_LIMITS
    scale: float = 1.0
    # the modal groups (MODAL_GROUPS)
    motion: str | None = None
    plane: str = "G18"
    units: str = "G21"
    distance: str = "G90"
    arc_distance: str = "G91.1"
    lathe: str = "G8"  # G7 diameter, G8 radius mode for X
    path: str = "G61"
    tool_comp: str = "G49"
    radius_comp: str = "G40"
    cycle: str = "G80"
    retract: str = "G99"  # drilling cycles: back to R (G99, rs274's default) or the start
    spindle_mode: str = "G97"
    feed_mode: str = "G94"
    work: str = "G54"
    # the words' values
    feed: float | None = None
    rpm: float = 0.0
    css: float = 0.0
    css_max: float = DEFAULT_LIMITS.spindle_max_rpm
    spindle: str = "M5"
    tool: int | None = None
    tool_selected: int | None = None
    offsets: dict[str, np.ndarray] = field(default_factory=dict)
    g92: np.ndarray = field(default_factory=lambda: np.zeros(2))
    g92_on: bool = True
    tool_offset: np.ndarray = field(default_factory=lambda: np.zeros(2))
    pos: np.ndarray = field(default_factory=lambda: np.zeros(2))
    comp: Compensation | None = None
    drill: tuple | None = None  # a drilling cycle under way: (initial Z [um], its sticky
    # words as a tuple of (letter, value) pairs), None after G80 or another motion

    @classmethod
    def start(cls, *, limits: MachineLimits, scale: float, g54_um: np.ndarray,
              tool: int | None) -> ModalState:
        """The state at the start of a program: LinuxCNC's defaults, G54 at ``g54_um``."""
        offsets = {w: np.zeros(2) for w in WORK_SYSTEMS}
        offsets["G54"] = g54_um
        return cls(limits=limits, scale=scale, css_max=limits.spindle_max_rpm, tool=tool,
                   offsets=offsets)

    def snapshot(self) -> Snapshot:
        """A copy to :meth:`restore` if the line fails (the compensation's buffer only grows
        on a line: its length restores it). Shallow: the arrays (``pos``, ``g92``,
        ``tool_offset``) and the ``offsets`` dict are replaced when they change, never changed
        in place, so the snapshot's stay as they were."""
        snap = object.__new__(ModalState)
        snap.__dict__.update(self.__dict__)
        comp = self.comp
        return Snapshot(snap, (len(comp.moves), comp.exit) if comp is not None else None)

    def restore(self, snap: Snapshot) -> None:
        """Back to the state of ``snap`` (taken once, restored once)."""
        self.__dict__.update(snap.state.__dict__)
        if snap.comp_mark is not None:  # the compensation's buffer as it was before the line
            del self.comp.moves[snap.comp_mark[0]:]
            self.comp.exit = snap.comp_mark[1]

    def saved(self) -> dict:
        """M73: the modes, feed and speed, for :meth:`update` at the subroutine's return."""
        return {k: getattr(self, k) for k in SAVED_BY_M73}

    def update(self, values: dict) -> None:
        for k, v in values.items():
            setattr(self, k, v)

    def unit_um(self) -> float:
        """One program unit in um of the machine (the scale included)."""
        return UNITS_UM[self.units] * self.scale

    def axis_um(self, letter: str, value: float, u: float) -> float:
        """An axis word in um of the machine (u a unit's um, scale included); X and U are
        diameters under G7."""
        v = value * u
        return v / 2 if letter in ("X", "U") and self.lathe == "G7" else v

    def active_offset(self) -> np.ndarray:
        """The machine position of the program's zero (x, z) [um]: the active work offset,
        plus the G92 offset while it is on, plus the tool length offset (G43/G43.1)."""
        off = self.offsets[self.work] + self.tool_offset
        return off + self.g92 if self.g92_on else off.copy()

    def rpm_at(self, x_machine_um: float) -> float:
        """The spindle's programmed speed [rpm, >= 0] with the tool at machine X (G96: from
        the radius to X0 of the coordinate system in force)."""
        if self.spindle == "M5":
            return 0.0
        if self.spindle_mode != "G96":
            return float(self.rpm)
        r = abs(x_machine_um - self.active_offset()[0])
        cap = min(self.css_max, self.limits.spindle_max_rpm)
        if r <= 0:
            return cap
        return float(min(cap, self.css / (2 * math.pi * r) * 60.0))

    def publish(self, reader) -> None:
        """System parameters a program may read: the current position (:meth:`publish_position`)
        and LinuxCNC's predefined named parameters of the modes."""
        self.publish_position(reader, self.pos)
        g = reader.globals_
        g["_metric"] = float(self.units == "G21")
        g["_imperial"] = float(self.units == "G20")
        g["_absolute"] = float(self.distance == "G90")
        g["_incremental"] = float(self.distance == "G91")
        g["_current_tool"] = float(self.tool or 0)
        g["_selected_tool"] = float(self.tool_selected if self.tool_selected is not None
                                    else -1)
        g["_rpm"] = float(self.rpm)
        g["_feed"] = float(self.feed / UNITS_UM[self.units]) if self.feed else 0.0
        g["_spindle_on"] = float(self.spindle != "M5")
        reader.params[5400] = float(self.tool or 0)

    def publish_position(self, reader, pos: np.ndarray) -> None:
        """#5420/#5422 and #<_x>/#<_z>: ``pos`` in program coordinates and units, X as a
        radius in G7 too (LinuxCNC)."""
        prog = (pos - self.active_offset()) / self.unit_um()
        reader.params[5420], reader.params[5422] = float(prog[0]), float(prog[1])
        reader.globals_["_x"], reader.globals_["_z"] = float(prog[0]), float(prog[1])


@dataclass
class Snapshot:
    """:meth:`ModalState.snapshot`: the state, and the compensation buffer's length and exit
    flag before the line."""

    state: ModalState
    comp_mark: tuple[int, bool] | None
