"""A private stand-in for the encoder-log reader (``microlathe_sim.logs``, built elsewhere):
the same :class:`Log` and :class:`LogAxis` records and ``read_log`` signature, reading the
trace's column names (``time_s``, ``x_command``, ``x_encoder_um``, ``x_reference_um``,
``x_mode``, ...) from CSV or ``.npz``, and :func:`log_from_run`, a simulated run as a log.

Only :mod:`microlathe_sim.fit.replay` imports it: when the real reader lands, that one import
becomes ``from microlathe_sim.logs import Log, LogAxis, read_log`` and this file goes.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from microlathe_sim.errors import MicrolatheError

AXES = ("x", "z")


@dataclass
class LogAxis:
    encoder_um: np.ndarray
    command: np.ndarray | None = None
    reference_um: np.ndarray | None = None
    mode: np.ndarray | None = None


@dataclass
class Log:
    path: str
    time_s: np.ndarray
    servo_period_s: float
    axes: dict[str, LogAxis]
    meta: dict = field(default_factory=dict)


def read_log(path, columns=None, *, encoder_resolution_um=0.0625,
             servo_period_s=0.005) -> Log:
    """A log from CSV (a first line ``# {json}`` is its metadata) or ``.npz`` (a ``meta``
    entry holds the JSON). ``columns`` maps the trace's names to the file's (unused here)."""
    path = Path(path)
    if not path.is_file():
        raise MicrolatheError(f"{path}: no such log file")
    meta: dict = {}
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            data = {k: np.asarray(z[k], dtype=float) for k in z.files if k != "meta"}
            if "meta" in z.files:
                meta = json.loads(str(z["meta"]))
    else:
        lines = path.read_text().splitlines()
        if lines and lines[0].startswith("#"):
            try:
                meta = json.loads(lines[0][1:])
            except json.JSONDecodeError as err:
                raise MicrolatheError(f"{path}:1:{err.colno + 1}: metadata is not JSON "
                                      f"({err.msg})") from None
            lines = lines[1:]
        if not lines:
            raise MicrolatheError(f"{path}: no header line")
        names = [c.strip() for c in lines[0].split(",")]
        rows = []
        for i, line in enumerate(lines[1:], 2 + bool(meta)):
            cells = line.split(",")
            if len(cells) != len(names):
                raise MicrolatheError(f"{path}:{i}: {len(cells)} columns, expected "
                                      f"{len(names)}")
            try:
                rows.append([float(c) for c in cells])
            except ValueError:
                raise MicrolatheError(f"{path}:{i}: not a number in {line!r}") from None
        arr = np.array(rows, dtype=float).reshape(-1, len(names))
        data = {n: arr[:, j] for j, n in enumerate(names)}
    if "time_s" not in data:
        raise MicrolatheError(f"{path}: no time_s column")
    t = data["time_s"]
    period = float(np.median(np.diff(t))) if t.size > 1 else servo_period_s
    axes = {}
    for a in AXES:
        if f"{a}_encoder_um" not in data:
            continue
        axes[a] = LogAxis(encoder_um=data[f"{a}_encoder_um"],
                          command=data.get(f"{a}_command"),
                          reference_um=data.get(f"{a}_reference_um"),
                          mode=data.get(f"{a}_mode"))
    if not axes:
        raise MicrolatheError(f"{path}: no <axis>_encoder_um column")
    meta.setdefault("encoder_resolution_um", encoder_resolution_um)
    return Log(str(path), t, period, axes, meta)


def log_from_run(result, axes=AXES, meta: dict | None = None) -> Log:
    """A :class:`~microlathe_sim.servo.RunResult` as the log a machine would have written."""
    return Log("", result.time_s.copy(), float(result.servo_period_s),
               {a: LogAxis(encoder_um=result.axes[a].measured_um.copy(),
                           command=result.axes[a].command.copy(),
                           reference_um=result.axes[a].reference_um.copy(),
                           mode=result.axes[a].mode.astype(float))
                for a in axes},
               {"encoder_resolution_um": float(result.meta.get("encoder_count_um", 0.0625)),
                **(meta or {})})


def write_csv(log: Log, path) -> None:
    """``log`` as CSV in the trace's column names, its metadata as a first ``# {json}`` line."""
    cols = {"time_s": log.time_s}
    for a, ax in log.axes.items():
        for name, arr in (("command", ax.command), ("encoder_um", ax.encoder_um),
                          ("reference_um", ax.reference_um), ("mode", ax.mode)):
            if arr is not None:
                cols[f"{a}_{name}"] = arr
    lines = ["# " + json.dumps(log.meta, sort_keys=True), ",".join(cols)]
    arr = np.column_stack(list(cols.values()))
    lines += [",".join(f"{v:.10g}" for v in row) for row in arr]
    Path(path).write_text("\n".join(lines) + "\n")
