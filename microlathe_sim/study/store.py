"""Durable results: results.csv checked whole before a resume writes anything, appended and
synced row by row (one ``write`` each, undone if it fails half-way), read back; indices.
"""

from __future__ import annotations

import codecs
import csv
import os
from dataclasses import dataclass, field
from pathlib import Path

from microlathe_sim.errors import MicrolatheError, decode_text
from microlathe_sim.files import WHAT, kind, open_new
from microlathe_sim.study.spec import StudySpec

MAX_ROW_BYTES = 65_536
"""The longest line of results.csv: a row is its sample's values, metrics and an error of at
most 300 characters, well under a kilobyte; anything longer is not one of ours."""
STATUSES = ("ok", "failed")


# -- results file --------------------------------------------------------------------------------
def columns(spec: StudySpec) -> list[str]:
    return ["sample", *spec.names, *spec.metrics, "status", "error", "wall_s"]


@dataclass
class Results:
    """results.csv as checked: its rows by sample (a later row of a sample wins), and the
    length of its complete lines (``good_bytes``; a torn last line after it, from a process
    killed mid-write, is not a row and is cut by :class:`ResultsWriter` before it appends)."""

    rows: dict[int, dict] = field(default_factory=dict)
    good_bytes: int = 0
    size: int = 0
    header: bool = False


def check_results(path: Path, spec: StudySpec, matrix: list[dict] | None = None) -> Results:
    """Read and check results.csv without changing it: a regular file of UTF-8 text, its
    header the spec's columns, every line one row of them with a sample number of the spec,
    its values the sample matrix's (``matrix``, when given), its metrics numbers and its status
    ``ok`` or ``failed``. Anything else is one error naming the line and the reason."""
    found = kind(path)
    if found == "missing":
        return Results()
    if found != "file":
        raise MicrolatheError(f"{path} {WHAT[found]}; it should be the study's results")
    with open(path, "rb") as f:
        data = f.read()
    out = Results(size=len(data))
    if b"\0" in data:
        line = data.count(b"\n", 0, data.index(b"\0")) + 1
        raise MicrolatheError(f"{path}:{line}: a NUL byte: not the UTF-8 text a study writes "
                              "(UTF-16, or a binary file?)")
    cut = data.rfind(b"\n") + 1
    head, tail = data[:cut], data[cut:]
    text = decode_text(head, str(path))
    cols = columns(spec)
    lines = text.split("\n")[:-1]
    if tail:
        _check_tail(path, tail, len(lines) + 1, cols, header=bool(lines))
    out.good_bytes = cut
    for number, line in enumerate(lines, 1):
        if len(line) > MAX_ROW_BYTES:
            raise MicrolatheError(f"{path}:{number}: a line of {len(line):,} characters, more "
                                  f"than a row ever holds ({MAX_ROW_BYTES:,})")
        fields = _fields(path, number, line)
        if number == 1:
            if fields != cols:
                raise MicrolatheError(f"{path}:1: its columns do not match the spec (expected "
                                      f"{','.join(cols)[:120]})")
            out.header = True
            continue
        if not fields:
            continue  # a blank line
        row = _row(path, number, fields, cols, spec, matrix)
        out.rows[int(row["sample"])] = row
    return out


def _fields(path: Path, number: int, line: str) -> list[str]:
    try:
        return next(csv.reader([line.removesuffix("\r")], strict=True), [])
    except csv.Error as err:
        raise MicrolatheError(f"{path}:{number}: not a CSV row ({err}: an unbalanced "
                              "quote?)") from None


def _check_tail(path: Path, tail: bytes, number: int, cols: list[str], *, header: bool):
    """A last line without its newline is a row torn by a kill mid-write, if it could be one:
    short, text, and the start of the header when there is no header yet."""
    try:
        part = codecs.getincrementaldecoder("utf-8")().decode(tail, final=False)
    except UnicodeDecodeError:
        part = None
    torn = (part is not None and len(tail) <= MAX_ROW_BYTES
            and (header or ",".join(cols).startswith(part)))
    if not torn:
        raise MicrolatheError(f"{path}:{number}: its last line is not a row cut short (no "
                              "newline, and not the start of one)")


def _row(path: Path, number: int, fields: list[str], cols: list[str], spec: StudySpec,
         matrix: list[dict] | None) -> dict:
    at = f"{path}:{number}"
    if len(fields) != len(cols):
        raise MicrolatheError(f"{at}: {len(fields)} fields, the header has {len(cols)}")
    row = dict(zip(cols, fields, strict=True))
    total = len(matrix) if matrix is not None else None
    sample = row["sample"]
    if not (sample.isascii() and sample.isdigit()) or len(sample) > 9 or \
            (total is not None and int(sample) >= total):
        span = f" (0 to {total - 1})" if total else ""
        raise MicrolatheError(f"{at}: sample '{sample[:40]}' is not a sample of this "
                              f"spec{span}")
    if row["status"] not in STATUSES:
        raise MicrolatheError(f"{at}: status '{row['status'][:40]}' is neither ok nor failed")
    for name in (*spec.metrics, "wall_s"):
        try:
            float(row[name])
        except ValueError:
            raise MicrolatheError(f"{at}: {name} '{row[name][:40]}' is not a number") from None
    if matrix is not None:
        for name, value in matrix[int(sample)].items():
            if row[name] != str(_fmt(value)):
                raise MicrolatheError(f"{at}: {name} of sample {sample} is {row[name][:40]}, "
                                      f"the spec's is {_fmt(value)}: these results are not "
                                      "this spec's")
    return row


def read_results(path: Path, spec: StudySpec, matrix: list[dict] | None = None) -> dict[int, dict]:
    """Completed rows of results.csv by sample (:func:`check_results`; nothing is written)."""
    return check_results(path, spec, matrix).rows


class ResultsWriter:
    """Appends one row at a time, each in one ``write`` made durable at once (fsync); a write
    that fails half-way (the disk full) is undone, so the file never holds a torn row.
    ``checked``: the file as :func:`check_results` found it (its torn last line is cut)."""

    def __init__(self, path: Path, spec: StudySpec, checked: Results | None = None) -> None:
        self.path = path
        self.cols = columns(spec)
        checked = checked if checked is not None else check_results(path, spec)
        self.fd = open_new(path, append=True)
        self.written = 0
        if os.fstat(self.fd).st_size > checked.good_bytes:
            os.ftruncate(self.fd, checked.good_bytes)
        if not checked.header:
            os.ftruncate(self.fd, 0)
            self._append(_line(self.cols))

    def write(self, row: dict) -> None:
        self._append(_line([_fmt(row.get(k, "")) for k in self.cols]))
        self.written += 1

    def _append(self, line: str) -> None:
        data = line.encode("utf-8")
        before = os.fstat(self.fd).st_size
        try:
            done = 0
            while done < len(data):
                done += os.write(self.fd, data[done:])
            os.fsync(self.fd)
        except OSError as err:
            try:
                os.ftruncate(self.fd, before)
            except OSError:
                pass
            raise ResultsLost(f"{self.path}: a row could not be written ({err.strerror or err}); "
                              f"the rows before it are saved ({self.written} this run): make "
                              "room and run again with --resume") from None

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


class ResultsLost(MicrolatheError):
    """results.csv could not take a row (the disk full): what was saved stays, exit code 2."""


def _line(values: list) -> str:
    import io

    buf = io.StringIO()
    csv.writer(buf).writerow(values)
    return buf.getvalue()


def _fmt(v):
    if isinstance(v, float):
        return repr(v)
    return v


def index_columns(spec: StudySpec) -> list[str]:
    if spec.method == "morris":
        return ["parameter", "metric", "mu_star", "sigma", "mu", "mu_star_conf"]
    if spec.method == "sobol":
        return ["parameter", "metric", "S1", "S1_conf", "ST", "ST_conf"]
    return ["parameter", "metric", "main_effect_range", "slope_per_unit", "levels", "levels_ok",
            "levels_total"]


def write_indices(path: Path, indices: list[dict], spec: StudySpec) -> None:
    cols = index_columns(spec)
    with os.fdopen(open_new(path), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for row in indices:
            w.writerow({k: _fmt(row.get(k, "")) for k in cols})
