"""The ``log-check`` command: what :func:`microlathe_sim.logs.read_log` finds in a measured
log (axes, samples, period, jitter, span), so that a log can be checked before it is fitted."""

from __future__ import annotations

from microlathe_sim.commands.base import Command, positive_float


def _arguments(p) -> None:
    p.add_argument("log", metavar="LOG", help="the log: our trace schema (.parquet, .csv), a "
                                              "halscope export, a CSV or Parquet with "
                                              "--columns, or MATLAB v7.3 / HDF5 (.mat, .h5)")
    p.add_argument("--columns", metavar="OURS=THEIRS,...", default=None,
                   help="which of the file's columns is which of ours, e.g. "
                        "time_s=t,x_encoder_mm=pos (the unit suffix on the left is the "
                        "file's unit; docs/data.md)")
    p.add_argument("--encoder-resolution-um", type=float, default=0.0625, metavar="UM",
                   help="the encoder count the readings must lie on (default 0.0625; 0: "
                        "no check)")
    p.add_argument("--servo-period", type=positive_float("--servo-period"), default=0.005,
                   metavar="S", help="the servo period the log must have (default 0.005 s)")
    p.add_argument("--resample", action="store_true",
                   help="decimate a log sampled a whole number of times faster than "
                        "--servo-period instead of refusing it")
    p.add_argument("--json", action="store_true", help="print the findings as JSON")


def run_log_check(args, outcome) -> dict:
    from microlathe_sim.logs import parse_columns, read_log

    log = read_log(args.log, parse_columns(args.columns),
                   encoder_resolution_um=args.encoder_resolution_um,
                   servo_period_s=args.servo_period, resample=args.resample)
    return {"path": log.path, "samples": int(log.time_s.size),
            "servo_period_s": log.servo_period_s, "jitter": log.jitter,
            "start_s": float(log.time_s[0]), "span_s": log.span_s,
            "axes": {a: {"encoder_um": True, "command": ax.command is not None,
                         "reference_um": ax.reference_um is not None,
                         "mode": ax.mode is not None,
                         "encoder_range_um": float(ax.encoder_um.max() - ax.encoder_um.min())}
                     for a, ax in log.axes.items()},
            "metadata": sorted(log.meta)}


LOG_CHECK = Command(
    "log-check", "read a measured log and report what it holds, before fitting it",
    "Read a servo log (our trace, halscope, CSV or Parquet with --columns, MATLAB v7.3) as a "
    "fit would, check it (period, jitter, gaps, time order, NaN, the encoder's grid, units, "
    "ambiguous columns) and print its axes, samples, period, jitter and span.",
    _arguments, run_log_check, preload=("numpy", "microlathe_sim.logs"))
