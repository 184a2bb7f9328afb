"""Durable results: results.csv appended and synced row by row, read back on resume; indices.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

from microlathe_sim.errors import MicrolatheError, decode_text
from microlathe_sim.study.spec import StudySpec


# -- results file --------------------------------------------------------------------------------
def columns(spec: StudySpec) -> list[str]:
    return ["sample", *spec.names, *spec.metrics, "status", "error", "wall_s"]


def read_results(path: Path, spec: StudySpec) -> dict[int, dict]:
    """Completed rows of results.csv by sample; a torn last line (a kill mid-write) is cut."""
    if not path.exists():
        return {}
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        data = data[: data.rfind(b"\n") + 1]
        path.write_bytes(data)
    rows = {}
    reader = csv.DictReader(io.StringIO(decode_text(data, str(path))))
    if reader.fieldnames and reader.fieldnames != columns(spec):
        raise MicrolatheError(f"{path}: its columns do not match the spec")
    for row in reader:
        if None in row or any(v is None for v in row.values()):
            continue
        try:
            rows[int(row["sample"])] = row
        except ValueError:
            continue
    return rows


class ResultsWriter:
    """Appends one row at a time and makes it durable at once (flush and fsync)."""

    def __init__(self, path: Path, spec: StudySpec) -> None:
        self.cols = columns(spec)
        new = not path.exists() or path.stat().st_size == 0
        self.f = path.open("a", newline="")
        self.w = csv.DictWriter(self.f, fieldnames=self.cols, extrasaction="ignore")
        if new:
            self.w.writeheader()
            self._sync()

    def write(self, row: dict) -> None:
        buf = io.StringIO()
        csv.DictWriter(buf, fieldnames=self.cols, extrasaction="ignore").writerow(
            {k: _fmt(row.get(k, "")) for k in self.cols})
        self.f.write(buf.getvalue())  # one write per row
        self._sync()

    def _sync(self) -> None:
        self.f.flush()
        os.fsync(self.f.fileno())

    def close(self) -> None:
        self.f.close()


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
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for row in indices:
            w.writerow({k: _fmt(row.get(k, "")) for k in cols})
