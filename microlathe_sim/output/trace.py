"""Run data out: a run's servo-rate arrays (``--trace``) and its physics-rate window
(``--trace-physics``) written as Parquet or CSV, one documented column schema each.

:data:`TRACE_COLUMNS` is the servo-rate schema (name -> (unit, description)),
:data:`PHYSICS_COLUMNS` the physics-rate one; ``docs/data.md`` shows both as tables made by
:func:`schema_markdown`. The file's format follows its extension (``.parquet`` or ``.csv``);
the run's settings and the versions of microlathe_sim, MuJoCo and numpy go into its metadata:
Parquet key-value metadata (JSON under the key ``microlathe``), or a CSV's first line
``# microlathe: {json}``. Floats are written exactly: Parquet keeps the float64 bits, the CSV
holds each value's ``repr`` (the shortest text that reads back as the same double; pandas 3
reads it so, older pandas with ``float_precision="round_trip"``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from microlathe_sim.errors import MicrolatheError
from microlathe_sim.files import replacing
from microlathe_sim.machine import AXES
from microlathe_sim.servo import CycleTrace, RunResult, strict

FORMATS = (".parquet", ".csv")
META_KEY = "microlathe"
SCHEMA = "microlathe trace 1"

_AXIS_COLUMNS = {
    "reference_um": ("um", "the reference r at sample k"),
    "command": ("1", "the servo's command u computed at sample k (the drive moves "
                     "u x drive_command_gain_um in the next cycle)"),
    "mode": ("code", "drive mode of the cycle started at sample k: 0 idle, 1 fine (feed PZT "
                     "alone, clamp engaged), 2 step (clamp released while the PZT extends)"),
    "clamp_released": ("flag", "1 when the cycle started at sample k releases the clamp (a "
                               "step, mode 2), derived from the mode"),
    "move_um": ("um", "the move d planned for the cycle started at sample k"),
    "encoder_um": ("um", "the encoder reading the servo saw at sample k (on the count grid)"),
    "true_um": ("um", "the slide's true position at sample k"),
    "error_um": ("um", "the following error, reference minus true position"),
}
_CUT_COLUMNS = {
    "main_force_n": ("N", "cutting force along the cutting speed, in effect at sample k "
                          "(machine only)"),
    "thrust_force_n": ("N", "radial (thrust) cutting force in effect at sample k (machine "
                            "only)"),
    "feed_force_n": ("N", "axial (feed) cutting force in effect at sample k (machine only)"),
}
TRACE_COLUMNS: dict[str, tuple[str, str]] = {
    "time_s": ("s", "servo sample time, from 0 at the run's start"),
    **{f"{a}_{name}": (unit, f"{a} axis: {text}") for a in AXES
       for name, (unit, text) in _AXIS_COLUMNS.items()},
    "spindle_speed_rpm": ("rpm", "spindle speed measured at sample k"),
    "spindle_voltage_v": ("V", "spindle motor voltage applied from sample k (programs only)"),
    **_CUT_COLUMNS,
    "run": ("index", "which run of the command a row belongs to (drive-curve's ladder: one "
                     "run per commanded move, each from time 0)"),
}
"""The servo-rate trace: every column's name, unit (``1``: dimensionless, ``code``: an
integer code, ``flag``: 0 or 1, ``index``: a counter) and meaning."""
OPTIONAL = ("spindle_voltage_v", *_CUT_COLUMNS, "run")
"""Columns present only for some runs (a part program, a cut, several runs in one file)."""

PHYSICS_COLUMNS: dict[str, tuple[str, str]] = {
    "time_s": ("s", "simulated time after the physics step"),
    "phase": ("code", "drive phase of the cycle (0 to 3) the step belongs to"),
    **{f"{a}_{name}": (unit, f"{a} axis: {text}") for a in AXES for name, (unit, text) in {
        "extension_um": ("um", "feed PZT extension"),
        "clamp_engaged": ("flag", "1 while the clamp holds (the clamp friction MuJoCo "
                                  "integrated with)"),
        "main_um": ("um", "main slide position"),
        "clamp_stage_um": ("um", "clamping stage position"),
        "feed_force_n": ("N", "force of the feed PZT on the slide"),
    }.items()},
}
"""The physics-rate trace of a window (``--trace-physics``), one row per physics step."""


def check_path(path, option: str = "--trace") -> Path:
    """``path`` if its extension names a format, else one error line."""
    p = Path(path)
    if p.suffix.lower() not in FORMATS:
        raise MicrolatheError(f"{option} {path}: unknown format '{p.suffix or '(none)'}'; "
                              "give a .parquet or .csv file")
    return p


def versions() -> dict[str, str]:
    """The versions a trace's metadata records."""
    import importlib.metadata

    import mujoco

    try:
        own = importlib.metadata.version("microlathe")
    except importlib.metadata.PackageNotFoundError:  # a source checkout, not installed
        own = "unknown"
    return {"microlathe_sim": own, "mujoco": mujoco.__version__, "numpy": np.__version__}


def _at_samples(time_s: np.ndarray, forces: dict) -> dict[str, np.ndarray]:
    """The cutting forces in effect at each servo sample: the last value set at or before it
    (the process sets them for the chunk that follows); 0 before the first."""
    k = np.searchsorted(forces["time_s"], time_s, side="right") - 1
    out = {}
    for name in _CUT_COLUMNS:
        values = np.asarray(forces[name], dtype=float)
        out[name] = np.where(k >= 0, values[np.clip(k, 0, None)], 0.0) if values.size else \
            np.zeros_like(time_s)
    return out


def trace_columns(result: RunResult, forces: dict | None = None) -> dict[str, np.ndarray]:
    """The servo-rate columns of ``result`` (``forces``: a cut's force history)."""
    cols: dict[str, np.ndarray] = {"time_s": result.time_s}
    for a in AXES:
        tr = result.axes[a]
        cols.update({f"{a}_reference_um": tr.reference_um, f"{a}_command": tr.command,
                     f"{a}_mode": tr.mode,
                     f"{a}_clamp_released": (tr.mode == 2).astype(np.int8),
                     f"{a}_move_um": tr.move_um, f"{a}_encoder_um": tr.measured_um,
                     f"{a}_true_um": tr.true_um, f"{a}_error_um": tr.error_um})
    cols["spindle_speed_rpm"] = result.spindle_speed_rpm
    if "spindle_voltage_v" in result.meta:
        cols["spindle_voltage_v"] = np.asarray(result.meta["spindle_voltage_v"], dtype=float)
    if forces is not None:
        cols.update(_at_samples(result.time_s, forces))
    return cols


def physics_columns(trace: CycleTrace) -> dict[str, np.ndarray]:
    """The physics-rate columns of a window."""
    cols: dict[str, np.ndarray] = {"time_s": trace.time_s, "phase": trace.phase}
    for a in AXES:
        cols.update({f"{a}_extension_um": trace.extension_um[a],
                     f"{a}_clamp_engaged": trace.clamp_engaged[a].astype(np.int8),
                     f"{a}_main_um": trace.main_um[a],
                     f"{a}_clamp_stage_um": trace.clamp_stage_um[a],
                     f"{a}_feed_force_n": trace.feed_force_n[a]})
    return cols


def run_info(result: RunResult) -> dict:
    """What a trace's metadata records of the run itself."""
    meta = result.meta
    return {"servo_period_s": result.servo_period_s, "timestep_s": result.timestep_s,
            "phase_strides": list(result.phase_strides),
            "sim_s": result.sim_s, "samples": int(result.time_s.size),
            "encoder_count_um": meta.get("encoder_count_um"),
            "command_limit": meta.get("command_limit"),
            "controllers": meta.get("controllers", [])}


def concatenated(results: list[RunResult]) -> dict[str, np.ndarray]:
    """Several runs' columns in one table, each row tagged by its run's index (``run``)."""
    parts = [trace_columns(r) for r in results]
    cols = {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}
    cols["run"] = np.concatenate([np.full(r.time_s.size, i, dtype=np.int32)
                                  for i, r in enumerate(results)])
    return cols


def write_trace(path, columns: dict[str, np.ndarray], meta: dict,
                schema: dict[str, tuple[str, str]] = TRACE_COLUMNS) -> Path:
    """Write ``columns`` (every name one of ``schema``'s) to ``path`` (.parquet or .csv) with
    ``meta`` (the run's settings), the versions and the columns' units in its metadata."""
    path = check_path(path)
    unknown = [c for c in columns if c not in schema]
    if unknown:
        raise ValueError(f"columns outside the schema: {unknown}")
    info = {"schema": SCHEMA if schema is TRACE_COLUMNS else SCHEMA + " (physics rate)",
            **meta, "versions": versions(),
            "units": {c: schema[c][0] for c in columns}}
    text = json.dumps(strict(info), allow_nan=False, default=str)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".parquet":
        _write_parquet(path, columns, schema, text)
    else:
        _write_csv(path, columns, text)
    return path


def _write_parquet(path: Path, columns, schema, text: str) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays, fields = [], []
    for name, values in columns.items():
        arr = pa.array(np.asarray(values))
        arrays.append(arr)
        fields.append(pa.field(name, arr.type, metadata={"unit": schema[name][0]}))
    table = pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata={META_KEY: text}))
    with replacing(path, "wb") as f:
        pq.write_table(table, f)


def _write_csv(path: Path, columns, text: str) -> None:
    names = list(columns)
    cols = [np.asarray(columns[n]) for n in names]
    as_text = [[repr(float(v)) for v in c] if c.dtype.kind == "f" else [str(int(v)) for v in c]
               for c in cols]
    with replacing(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(f"# {META_KEY}: {text}\n")
        f.write(",".join(names) + "\n")
        for row in zip(*as_text, strict=True):
            f.write(",".join(row) + "\n")


def read_meta(path) -> dict:
    """The ``microlathe`` metadata of a trace file (either format)."""
    path = Path(path)
    if path.suffix.lower() == ".parquet":
        import pyarrow.parquet as pq

        return json.loads(pq.read_schema(path).metadata[META_KEY.encode()])
    with open(path, encoding="utf-8") as f:
        return json.loads(f.readline().removeprefix(f"# {META_KEY}:"))


def schema_markdown(schema: dict[str, tuple[str, str]] = TRACE_COLUMNS) -> str:
    """``schema`` as the Markdown table of docs/data.md."""
    lines = ["| column | unit | meaning |", "|---|---|---|"]
    lines += [f"| `{name}` | {unit} | {text} |" for name, (unit, text) in schema.items()]
    return "\n".join(lines)
