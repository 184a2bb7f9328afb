"""The ``fit`` command: registry parameters fitted to encoder logs, with an excitation report
first, intervals that respect the encoder, a validation, and fitted.toml / FIT.md / fit.json /
fit.png in ``--out``."""

from __future__ import annotations

import sys
from pathlib import Path

from microlathe_sim.commands.base import FIGURES, SIMULATION, Command, positive_workers
from microlathe_sim.errors import MicrolatheError
from microlathe_sim.settings import registry_help


class FitNotConverged(MicrolatheError):
    """The fit ran out of evaluations: its partial report is written (exit code 3)."""

    exit_code = 3


def _arguments(p) -> None:
    p.add_argument("logs", metavar="LOG", nargs="+", help="encoder logs (CSV or .npz)")
    p.add_argument("--params", metavar="NAME[=START],...", required=True,
                   help="registry parameters to fit, comma-separated, each with an optional "
                        "start value (default: the model's); their physical ranges are the "
                        "bounds")
    p.add_argument("--out", metavar="DIR", default="runs/fit",
                   help="output folder (default runs/fit)")
    p.add_argument("--validate", metavar="LOG", nargs="+", default=[],
                   help="held-out logs: NRMSE fit, maximum error and reversal peak before and "
                        "after the fit (default: leave-one-log-out with two or more logs)")
    p.add_argument("--max-evaluations", type=int, default=40, metavar="N",
                   help="residual evaluations of the joint refinement (default 40); a fit "
                        "that needs more exits with code 3, its partial report written")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="parallel worker processes for the rollouts (default: all cores)")
    p.add_argument("--seed", type=int, default=0, metavar="N",
                   help="seed of the block bootstrap (default 0)")
    p.add_argument("--model", metavar="PATH", default=None,
                   help="MJCF of the machine (default: the shipped model/microlathe.xml)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a machine setting every rollout runs with, not fitted, e.g. "
                        "sim.preset=coarse for a quicker first look (repeatable; fit.json "
                        "records them)")
    p.add_argument("--json", action="store_true", help="print fit.json to stdout")
    p.add_argument("--no-progress", action="store_true", help="no progress lines")


def run_fit(args, outcome) -> dict:
    from microlathe_sim.experiments.parallel import TaskPool, default_workers
    from microlathe_sim.fit.estimate import check_names
    from microlathe_sim.fit.report import render_markdown, write_outputs
    from microlathe_sim.fit.workflow import fit_logs

    positive_workers(args)
    params = check_names(args.params.split(","))
    if args.max_evaluations < 1:
        raise MicrolatheError(f"--max-evaluations must be at least 1, got "
                              f"{args.max_evaluations}")
    for p in [*args.logs, *args.validate]:
        if not Path(p).is_file():
            raise MicrolatheError(f"{p}: no such log file")
    from microlathe_sim.settings import Settings

    held = dict(Settings.parse(args.set).values)
    both = sorted(set(held) & set(params))
    if both:
        raise MicrolatheError(f"--set {both[0]}: it is fitted (--params); a setting is held "
                              "fixed")

    def say(text: str) -> None:
        if not args.no_progress:
            print(f"fit: {text}", file=sys.stderr)

    with TaskPool(args.workers or min(default_workers(), 2 * len(args.logs) + 2)) as pool:
        summary, data = fit_logs(args.logs, params, pool=pool, validate=args.validate,
                                 model=args.model, max_evaluations=args.max_evaluations,
                                 seed=args.seed, progress=say, settings=held)
    paths = outcome.save(lambda d: write_outputs(summary, data, d), Path(args.out), "--out",
                         folder=True)
    if not args.json:
        text = render_markdown(summary)
        print(text[text.index("## Values"):text.index("## Stages")].rstrip())
        print(f"wrote {', '.join(str(p) for p in paths)}")
    if not summary["converged"]:
        print(f"microlathe fit: the fit did not converge in --max-evaluations "
              f"{args.max_evaluations}; the partial report is in {outcome.where(args.out)}",
              file=sys.stderr)
        outcome.exit_code = FitNotConverged.exit_code
    return summary


FIT = Command(
    "fit", "fit registry parameters to encoder logs, with intervals and a validation",
    "Replay the logs' commands open loop on the simulator and fit the registry parameters "
    "--params so that it reproduces the logged encoder positions: an excitation report first "
    "(a parameter the logs do not excite is 'not identified'), then latency, gain and swing, "
    "friction and pre-sliding, a joint refinement; 95 % intervals by block bootstrap, "
    "correlations, validation; writes DIR/fitted.toml, FIT.md, fit.json and fit.png.",
    _arguments, run_fit, prints="own", outputs=("out",),
    preload=(*SIMULATION, *FIGURES, "scipy.optimize", "microlathe_sim.fit.workflow",
             "microlathe_sim.fit.report", "concurrent.futures.process"),
    epilog=lambda: "Parameters, with their valid ranges: " + registry_help() + ".")
