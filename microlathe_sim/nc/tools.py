"""Tool tables in LinuxCNC's ``tool.tbl`` format.

One tool per line, words in any order, a comment after ``;``::

    T1 P1 X+0.000 Z+0.000 D0.200 I+95.0 J+155.0 Q2 ;diamond, 0.1 mm nose radius

``T`` tool number and ``P`` pocket (both required), offsets ``X Y Z A B C U V W`` (machine
units: mm here, X as a radius like the machine's X), ``D`` diameter (for a lathe tool, twice
the nose radius), ``I``/``J`` front and back angles [deg], ``Q`` orientation 0-9 (LinuxCNC's
lathe tool orientations). The simulated machine carries one physical tool, the diamond; another
tool's offsets and nose radius change the path (``G43``, ``G41``/``G42``), the cut is still
the diamond's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from microlathe_sim.errors import decode_text
from microlathe_sim.nc.language import ProgramError, err

FIELDS = "TPXYZABCUVWDIJQ"


@dataclass(frozen=True)
class Tool:
    number: int
    pocket: int
    x_mm: float = 0.0
    z_mm: float = 0.0
    diameter_mm: float = 0.0
    front_angle_deg: float = 0.0
    back_angle_deg: float = 0.0
    orientation: int = 0
    comment: str = ""
    other_offsets: tuple[tuple[str, float], ...] = ()  # Y A B C U V W as given (#5402...)

    @property
    def nose_radius_mm(self) -> float:
        return self.diameter_mm / 2


DIAMOND = Tool(1, 1, 0.0, 0.0, 0.2, 95.0, 155.0, 2, "the diamond: 0.1 mm nose radius, the "
                                                   "machine's own tool (zero offsets)")
DEFAULT_TABLE = {1: DIAMOND}
"""The default tool table: the diamond alone."""


def parse_table(text: str, where: str = "tool.tbl") -> dict[int, Tool]:
    """A tool table's tools by number; an error names the file, line and column."""
    tools: dict[int, Tool] = {}
    for n, raw in enumerate(text.splitlines(), 1):
        body, _, comment = raw.partition(";")
        if not body.strip():
            continue
        tool = _tool(_fields(body, where, n), comment.strip(), where, n, tools)
        tools[tool.number] = tool
    if not tools:
        raise ProgramError(f"{where}: the tool table holds no tool")
    return tools


def _fields(s: str, where: str, n: int) -> dict[str, float]:
    """A tool table line's fields (letter and number, separated by spaces)."""
    vals: dict[str, float] = {}
    i = 0
    while i < len(s):
        if s[i].isspace():
            i += 1
            continue
        letter = s[i].upper()
        if letter not in FIELDS:
            raise err(where, n, i + 1, f"unknown tool table field '{s[i]}' (fields: "
                                       f"{' '.join(FIELDS)})")
        j = i + 1
        while j < len(s) and not s[j].isspace():
            j += 1
        try:
            v = float(s[i + 1:j])
        except ValueError:
            raise err(where, n, i + 1, f"field {letter} needs a number, got "
                                       f"'{s[i + 1:j]}'") from None
        if not math.isfinite(v) or abs(v) > 1e6:
            raise err(where, n, i + 1, f"field {letter} needs a finite number (at most "
                                       f"1e6), got '{s[i + 1:j]}'")
        if letter in vals:
            raise err(where, n, i + 1, f"field {letter} twice")
        vals[letter] = v
        i = j
    return vals


def _tool(vals: dict[str, float], comment: str, where: str, n: int, tools: dict) -> Tool:
    """The tool of a line's fields (T and P required, T not already in ``tools``)."""
    for need in "TP":
        if need not in vals:
            raise err(where, n, 1, f"a tool needs {need} (T tool number, P pocket)")
    t = vals["T"]
    if t != int(t) or t < 0:
        raise err(where, n, 1, f"tool number T{t:g} is not a whole number >= 0")
    if int(t) in tools:
        raise err(where, n, 1, f"tool T{int(t)} twice in the table")
    q = vals.get("Q", 0.0)
    if q != int(q) or not 0 <= q <= 9:
        raise err(where, n, 1, f"orientation Q{q:g} is not 0 to 9")
    if vals.get("D", 0.0) < 0:
        raise err(where, n, 1, f"diameter D{vals['D']:g} is negative")
    return Tool(int(t), int(vals["P"]), vals.get("X", 0.0), vals.get("Z", 0.0),
                vals.get("D", 0.0), vals.get("I", 0.0), vals.get("J", 0.0), int(q), comment,
                tuple((k, vals[k]) for k in "YABCUVW" if k in vals))


def load_table(path: str | Path | None) -> dict[int, Tool]:
    """The table in ``path``, or the default table (the diamond) for None."""
    if path is None:
        return dict(DEFAULT_TABLE)
    p = Path(path)
    if not p.is_file():
        raise ProgramError(f"tool table {p} does not exist")
    return parse_table(decode_text(p.read_bytes(), str(p), ProgramError), str(p))
