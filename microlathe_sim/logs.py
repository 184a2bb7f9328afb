"""Logs in: a measured servo log (or a simulated ``--trace``) read into one :class:`Log`.

:func:`read_log` reads the project's own trace schema (Parquet or CSV, docs/data.md),
LinuxCNC halscope exports (CSV separated by ``;`` or ``,``, or the older ``name value`` pairs
after a ``Sampling period is N ns`` line), any CSV or Parquet with a column map (our names on
the left: ``{"time_s": "t", "x_encoder_um": "pos"}``), and MATLAB v7.3 / HDF5 files through
h5py (the optional extra ``pip install '.[hdf5]'``). Every log is checked before it is
returned: one :class:`LogError` line names the file, the line (or row) and the column of the
first problem: a servo period that is not the expected one, jitter or a gap in the sample
times, time going backwards, NaN, encoder readings off the count grid, an unknown unit, a
missing encoder column, two columns that could be the same quantity.

Our column names carry their unit: ``time_s``, ``x_encoder_um``; a mapped name's suffix says
the unit of the file's column (``x_encoder_mm=pos`` reads millimetres), converted to um and s.
It imports only ``errors`` (numpy, and pyarrow or h5py for those formats), so any layer above
may read logs.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from microlathe_sim.errors import MicrolatheError, decode_text


class LogError(MicrolatheError):
    """A log that cannot be read as it is: one line naming the file, line and column."""


@dataclass
class LogAxis:
    """One axis of a log; every array has the log's n samples."""

    encoder_um: np.ndarray
    command: np.ndarray | None = None
    reference_um: np.ndarray | None = None
    mode: np.ndarray | None = None


@dataclass
class Log:
    """A checked log: sample times, the median period, the axes found, the file's metadata."""

    path: str
    time_s: np.ndarray
    servo_period_s: float
    axes: dict[str, LogAxis]
    meta: dict = field(default_factory=dict)

    @property
    def span_s(self) -> float:
        """Time from the first sample to the last."""
        return float(self.time_s[-1] - self.time_s[0]) if self.time_s.size else 0.0

    @property
    def jitter(self) -> float:
        """The largest deviation of a sample interval from the median, over the median."""
        dt = np.diff(self.time_s)
        return float(np.max(np.abs(dt - self.servo_period_s)) / self.servo_period_s) \
            if dt.size else 0.0


AXES = ("x", "z")
QUANTITIES = {"encoder": "length", "reference": "length", "command": None, "mode": None}
"""What a log may hold per axis (``x_encoder_um``, ``x_command``, ...), and its dimension."""
LENGTH_UM = {"nm": 1e-3, "um": 1.0, "mm": 1e3, "m": 1e6}
TIME_S = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
JITTER_LIMIT = 0.1
"""A sample interval more than 10 % off the median is jitter; the eq. 10 model a fit uses
assumes one fixed period, and a 10 % longer period is a 10 % larger move per sample."""
GAP_LIMIT = 1.5
"""An interval over 1.5 median periods is a gap (at least one sample missing)."""
PERIOD_TOLERANCE = 1e-3
"""The median period may differ from the expected one by 0.1 % (a clock's error)."""
GRID_TOLERANCE = 1e-3
"""An encoder reading may be 0.001 count off its grid (text rounding), no more."""
HALSCOPE_UNIT = "mm"
"""The unit of halscope's position pins: LinuxCNC's machine unit (a metric machine's mm)."""

_NAME = re.compile(r"^(?P<axis>[a-z])_(?P<q>[a-z]+)(?:_(?P<unit>[a-z]+))?$")
_HAL_POS = re.compile(r"^(?:joint|axis)\.(?P<id>[0-9a-z])\.(?:motor-)?pos-(?P<kind>fb|cmd)$")
_HAL_AXIS = {"0": "x", "1": "z", "x": "x", "z": "z"}  # a lathe's joints: 0 is X, 1 is Z


@dataclass
class _Table:
    """A file's columns, with where each row came from (for messages)."""

    path: str
    columns: dict[str, np.ndarray]
    rows: list[str]  # "LINE" of a text file, "row N" of a table
    meta: dict
    period_s: float | None = None  # a halscope file's stated sampling period
    hal: bool = False

    def where(self, i: int) -> str:
        r = self.rows[i]
        return f"{self.path}:{r}" if r[0].isdigit() else f"{self.path}: {r}"


def read_log(path, columns: dict[str, str] | None = None, *, encoder_resolution_um=0.0625,
             servo_period_s=0.005, resample: bool = False) -> Log:
    """Read and check the log at ``path``.

    Args:
        columns: our name -> the file's column (``{"time_s": "t", "x_encoder_mm": "pos"}``);
            the names not mapped are found by their own names (our schema's, or halscope's
            ``joint.N.pos-fb`` / ``pos-cmd`` pins).
        encoder_resolution_um: the encoder's count; each axis' readings must lie on its grid
            (from the first reading); 0 skips the check.
        servo_period_s: the period the log must have; also the period of a file without
            sample times.
        resample: a log sampled k times faster (k whole) is decimated to every k-th sample
            instead of refused.
    """
    path = Path(path)
    if not path.is_file():
        raise LogError(f"{path}: no such file")
    table = _load(path)
    mapped = _resolve(table, dict(columns or {}))
    return _build(table, mapped, encoder_resolution_um, servo_period_s, resample)


# --- reading the formats -------------------------------------------------------------------

def _load(path: Path) -> _Table:
    suffix = path.suffix.lower()
    if suffix in (".parquet", ".pq"):
        return _parquet(path)
    if suffix in (".mat", ".h5", ".hdf5"):
        return _hdf5(path)
    return _text(path)


def _parquet(path: Path) -> _Table:
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except Exception as err:  # noqa: BLE001 - pyarrow's errors have no common base
        raise LogError(f"{path}: not a Parquet file ({str(err).splitlines()[0]})") from None
    meta = table.schema.metadata or {}
    info = json.loads(meta[b"microlathe"]) if b"microlathe" in meta else {}
    cols = {name: table.column(name).to_numpy() for name in table.column_names}
    return _Table(str(path), cols, [f"row {i + 1}" for i in range(table.num_rows)], info)


def _hdf5(path: Path) -> _Table:
    try:
        import h5py
    except ImportError:
        raise LogError(f"{path}: reading MATLAB v7.3 / HDF5 needs h5py: pip install "
                       "'microlathe[hdf5]' (or pip install h5py)") from None
    try:
        f = h5py.File(path, "r")
    except OSError as err:
        raise LogError(f"{path}: not an HDF5 file (MATLAB saves one with -v7.3): {err}") from None
    with f:
        groups = [f] + [g for g in f.values() if isinstance(g, h5py.Group)
                        and not g.name.startswith("/#")]
        cols = {}
        for g in groups:
            for name, d in g.items():
                if isinstance(d, h5py.Dataset) and d.ndim <= 2 and min(d.shape or (0,)) == 1:
                    key = name if g is f else f"{g.name.strip('/')}.{name}"
                    cols[key] = np.asarray(d[()], dtype=float).ravel()
    n = len(next(iter(cols.values()))) if cols else 0
    return _Table(str(path), cols, [f"row {i + 1}" for i in range(n)], {})


def _text(path: Path) -> _Table:
    text = decode_text(path.read_bytes(), str(path), LogError)
    lines = text.splitlines()
    meta, period, i = {}, None, 0
    while i < len(lines) and (not lines[i].strip() or lines[i].lstrip().startswith("#")
                              or lines[i].startswith("Sampling period")):
        line = lines[i].strip()
        if line.startswith("# microlathe:"):
            try:
                meta = json.loads(line.removeprefix("# microlathe:"))
            except json.JSONDecodeError as err:
                raise LogError(f"{path}:{i + 1}: the microlathe metadata is not JSON "
                               f"({err.msg})") from None
        m = re.match(r"Sampling period is\s+(\d+)\s*ns", line)
        if m:
            period = int(m.group(1)) * 1e-9
        i += 1
    if i == len(lines):
        raise LogError(f"{path}: no data (only comments or blank lines)")
    first = lines[i].split()
    if period is not None and len(first) >= 2 and len(first) % 2 == 0 and _number(first[1]) \
            and not _number(first[0]):
        return _pairs(path, lines, i, period)
    sep = ";" if ";" in lines[i] else "\t" if "\t" in lines[i] else ","
    names = [c.strip() for c in lines[i].split(sep)]
    while names and not names[-1]:  # halscope ends each line with a separator
        names.pop()
    rows, values = [], []
    for j in range(i + 1, len(lines)):
        line = lines[j].strip()
        if not line or line.startswith("#"):
            continue
        cells = [c.strip() for c in line.split(sep)]
        while len(cells) > len(names) and not cells[-1]:
            cells.pop()
        if len(cells) != len(names):
            raise LogError(f"{path}:{j + 1}: {len(cells)} values, the header has "
                           f"{len(names)} columns")
        row = []
        for k, c in enumerate(cells):
            try:
                row.append(float(c))
            except ValueError:
                raise LogError(f"{path}:{j + 1}: column {names[k]}: '{c}' is not a "
                               "number") from None
        rows.append(str(j + 1))
        values.append(row)
    arr = np.array(values, dtype=float).reshape(-1, len(names))
    hal = period is not None or any(_HAL_POS.match(n) for n in names)
    return _Table(str(path), {n: arr[:, k] for k, n in enumerate(names)}, rows, meta,
                  period, hal)


def _pairs(path: Path, lines: list[str], start: int, period: float) -> _Table:
    """halscope's ``name value name value`` lines."""
    names, rows, values = None, [], []
    for j in range(start, len(lines)):
        tokens = lines[j].split()
        if not tokens:
            continue
        here = tokens[0::2]
        if names is None:
            names = here
        if here != names or len(tokens) % 2:
            raise LogError(f"{path}:{j + 1}: the channels differ from the first line's "
                           f"({', '.join(names)})")
        try:
            values.append([float(v) for v in tokens[1::2]])
        except ValueError:
            raise LogError(f"{path}:{j + 1}: a value is not a number") from None
        rows.append(str(j + 1))
    arr = np.array(values, dtype=float)
    return _Table(str(path), {n: arr[:, k] for k, n in enumerate(names)}, rows, {}, period,
                  True)


def _number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


# --- which column is which -----------------------------------------------------------------

def _unit_scale(name: str, where: str) -> tuple[str, str | None, float]:
    """(axis or "", quantity, factor to um / s) of one of our names, or a LogError."""
    if name.startswith("time_"):
        unit = name[len("time_"):]
        if unit not in TIME_S:
            raise LogError(f"{where}: unit '{unit}' of {name} is unknown (time: "
                           f"{', '.join(TIME_S)})")
        return "", "time", TIME_S[unit]
    m = _NAME.match(name)
    if not m or m["axis"] not in AXES or m["q"] not in QUANTITIES:
        raise LogError(f"{where}: '{name}' is not one of our names (time_s, and per axis "
                       f"{', '.join(f'x_{q}' for q in QUANTITIES)} with a unit where it has "
                       "one)")
    dim, unit = QUANTITIES[m["q"]], m["unit"]
    if dim is None:
        if unit is not None:
            raise LogError(f"{where}: {m['axis']}_{m['q']} has no unit, got '{name}'")
        return m["axis"], m["q"], 1.0
    if unit not in LENGTH_UM:
        what = f"unit '{unit}' of {name} is unknown" if unit else f"{name} has no unit suffix"
        raise LogError(f"{where}: {what} (lengths: {', '.join(LENGTH_UM)}, e.g. "
                       f"{m['axis']}_{m['q']}_um)")
    return m["axis"], m["q"], LENGTH_UM[unit]


def _resolve(table: _Table, columns: dict[str, str]) -> dict[tuple[str, str], tuple]:
    """(axis, quantity) -> (file column, factor): the map's, then the file's own names."""
    found: dict[tuple[str, str], tuple[str, float]] = {}
    for ours, theirs in columns.items():
        axis, q, factor = _unit_scale(ours, f"{table.path}: --columns {ours}={theirs}")
        if theirs not in table.columns:
            raise LogError(f"{table.path}: --columns {ours}={theirs}: no column '{theirs}' "
                           f"(columns: {', '.join(table.columns)})")
        found[(axis, q)] = (theirs, factor)
    taken = {c for c, _ in found.values()}
    header = table.rows[0] if table.rows and not table.rows[0][0].isdigit() else None
    for name in table.columns:
        if name in taken:
            continue
        key = _own(name, table, header)
        if key is None or key[0] in found and found[key[0]][0] in columns.values():
            continue  # not ours, or mapped explicitly
        if key[0] in found:
            raise LogError(f"{_col_where(table, header)}: columns '{found[key[0]][0]}' and "
                           f"'{name}' could both be {'_'.join(filter(None, key[0]))}; map one "
                           "with --columns")
        found[key[0]] = (name, key[1])
    return found


def _col_where(table: _Table, header) -> str:
    if table.rows and table.rows[0][0].isdigit():  # the header is the line before the data
        return f"{table.path}:{int(table.rows[0]) - 1}"
    return table.path


def _own(name: str, table: _Table, header) -> tuple[tuple[str, str], float] | None:
    """An unmapped column read by its own name, if it names one of our quantities."""
    low = name.lower()
    hal = _HAL_POS.match(low)
    if hal and hal["id"] in _HAL_AXIS:
        q = "encoder" if hal["kind"] == "fb" else "reference"
        return (_HAL_AXIS[hal["id"]], q), LENGTH_UM[HALSCOPE_UNIT]
    m = _NAME.match(low)
    if low == "time":
        raise LogError(f"{_col_where(table, header)}: column {name} has no unit suffix "
                       f"(time: {', '.join(TIME_S)}, e.g. time_s; or map it with --columns)")
    if low.startswith("time_") or (m and m["axis"] in AXES and m["q"] in QUANTITIES):
        axis, q, factor = _unit_scale(low, f"{_col_where(table, header)}: column {name}")
        return (axis, q), factor
    return None


# --- the checks ----------------------------------------------------------------------------

def _build(table: _Table, found, resolution_um: float, period_s: float, resample: bool) -> Log:
    n = len(table.rows)
    encoders = sorted(a for a, q in found if q == "encoder")
    if not encoders:
        raise LogError(f"{table.path}: no encoder column (columns: "
                       f"{', '.join(table.columns) or 'none'}); name one with --columns "
                       "x_encoder_um=COLUMN")
    if n < 2:
        raise LogError(f"{table.path}: {n} samples; a log needs at least two")
    data = {key: np.asarray(table.columns[col], dtype=float) * factor
            for key, (col, factor) in found.items()}
    for key, (col, _) in found.items():
        bad = np.flatnonzero(~np.isfinite(data[key]))
        if bad.size:
            raise LogError(f"{table.where(bad[0])}: column {col}: NaN or infinite value "
                           f"({bad.size} rows); drop or fill them before reading")
    if ("", "time") in data:
        t = data[("", "time")]
        time_col = found[("", "time")][0]
    else:
        t = np.arange(n) * (table.period_s or period_s)
        time_col = None
    dt = np.diff(t)
    back = np.flatnonzero(dt <= 0)
    if back.size:
        i = back[0] + 1
        raise LogError(f"{table.where(i)}: column {time_col}: time {t[i]:.9g} s is not after "
                       f"the previous sample's {t[i - 1]:.9g} s")
    median = float(np.median(dt))
    gaps = np.flatnonzero(dt > GAP_LIMIT * median)
    if gaps.size:
        i = gaps[0] + 1
        raise LogError(f"{table.where(i)}: column {time_col}: a gap of {dt[i - 1] * 1e3:.6g} ms "
                       f"before this sample ({median * 1e3:.6g} ms a sample elsewhere)")
    jitter = np.flatnonzero(np.abs(dt - median) > JITTER_LIMIT * median)
    if jitter.size:
        i = jitter[0] + 1
        raise LogError(f"{table.where(i)}: column {time_col}: jitter: the interval before "
                       f"this sample is {dt[i - 1] * 1e3:.6g} ms, the median "
                       f"{median * 1e3:.6g} ms (more than {JITTER_LIMIT:.0%} off)")
    keep = slice(None)
    if abs(median / period_s - 1) > PERIOD_TOLERANCE:
        k = period_s / median
        if not (resample and round(k) >= 2 and abs(k / round(k) - 1) <= PERIOD_TOLERANCE):
            hint = (f"; --resample decimates it to every {round(k)}th sample" if round(k) >= 2
                    and abs(k / round(k) - 1) <= PERIOD_TOLERANCE and not resample else "")
            raise LogError(f"{table.path}: the servo period is {median * 1e3:.6g} ms (median "
                           f"sample interval), not {period_s * 1e3:.6g} ms{hint}")
        keep = slice(None, None, round(k))
        median = float(np.median(np.diff(t[keep])))
    if resolution_um > 0:
        for a in encoders:
            col = found[(a, "encoder")][0]
            x = data[(a, "encoder")]
            counts = (x - x[0]) / resolution_um
            off = np.abs(counts - np.round(counts))
            bad = np.flatnonzero(off > GRID_TOLERANCE)
            if bad.size:
                i = bad[0]
                raise LogError(f"{table.where(i)}: column {col}: reading {x[i]:.9g} um is "
                               f"{off[i]:.3g} of a count off the {resolution_um:g} um encoder "
                               "grid; give the encoder's resolution (--encoder-resolution-um)")
    axes = {a: LogAxis(encoder_um=data[(a, "encoder")][keep],
                       command=_pick(data, a, "command", keep),
                       reference_um=_pick(data, a, "reference", keep),
                       mode=None if (a, "mode") not in data
                       else data[(a, "mode")][keep].astype(np.int8))
            for a in encoders}
    return Log(path=table.path, time_s=t[keep], servo_period_s=median, axes=axes,
               meta=table.meta)


def _pick(data, axis: str, q: str, keep) -> np.ndarray | None:
    return data[(axis, q)][keep] if (axis, q) in data else None


def parse_columns(text: str | None) -> dict[str, str]:
    """``--columns time_s=t,x_encoder_um=pos`` as a map (our names on the left)."""
    out: dict[str, str] = {}
    for item in filter(None, (s.strip() for s in (text or "").split(","))):
        ours, sep, theirs = (s.strip() for s in item.partition("="))
        if not sep or not ours or not theirs:
            raise LogError(f"--columns expects OURS=THEIRS pairs separated by commas, got "
                           f"'{item}'")
        if ours in out:
            raise LogError(f"--columns maps {ours} twice")
        out[ours] = theirs
    return out
