"""The ``machine`` command: a part program turned as a cut, its surface measured."""

from __future__ import annotations

import sys
from pathlib import Path

from microlathe_sim.commands.base import (
    FIGURES,
    SIMULATION,
    USER_CODE_NOTE,
    Command,
    bounded_program,
    controller_type,
    limit_options,
    nc_arguments,
    nc_options,
    params_file_option,
    positive_float,
    print_table,
    record,
    rrd_options,
    trace_options,
    write_traces,
)
from microlathe_sim.errors import MicrolatheError
from microlathe_sim.experiments.names import CUTTING_CONTROLLERS
from microlathe_sim.files import replace_text
from microlathe_sim.settings import Settings


def _arguments(p) -> None:
    p.add_argument("--program", required=True, metavar="FILE.ngc", help="the part program")
    p.add_argument("--controller", type=controller_type(cutting=True),
                   default="rm", metavar="{" + ",".join(CUTTING_CONTROLLERS) + "} or module:Name",
                   help="servo controller; rm_r1 adds the R1 rejection of eq. 4; module:Name "
                        "is your own class, arguments from --set ctl.KEY=VALUE (default rm); "
                        + USER_CODE_NOTE)
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a controller, drive or machine parameter (as for run)")
    params_file_option(p)
    p.add_argument("--scale", type=positive_float("--scale"), default=1.0, metavar="S",
                   help="scale the program's coordinates (default 1)")
    nc_arguments(p)
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default runs/machine/<program name>)")
    p.add_argument("--compare", action="store_true",
                   help="cut with every error source off, each alone and all on (with "
                        "--controller), and with PI, RM and RM+R1 (with --error-sources), "
                        "and write MACHINING.md beside the paper's 1.5 um roughness and "
                        "2.5 um roundness")
    p.add_argument("--error-sources", default="all", metavar="LIST",
                   help="error sources on: all, none or a comma-separated list of "
                        "spindle,compliance,edge (default all; model/README.md gives each "
                        "one's values and sources)")
    p.add_argument("--lambda-c", type=positive_float("--lambda-c"), default=None,
                   metavar="MM", help="roughness cut-off lambda_c in mm (default: ISO "
                                      "4288's table from the measured roughness)")
    p.add_argument("--upr", type=int, default=50, metavar="N",
                   help="roundness filter in undulations per revolution (default 50)")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    rrd_options(p)
    trace_options(p)
    limit_options(p)


def run_machine(args, outcome) -> dict:
    from microlathe_sim.experiments.cutting import cut_plan, run_cuts
    from microlathe_sim.machining import ErrorSources
    from microlathe_sim.output import machining

    settings = Settings.parse(args.set, params_file=args.params_file)
    if args.trace_physics:
        settings = settings.with_run(trace_window_s=args.trace_window or (0.1, 0.12))
    if not args.compare:  # with --compare, PI takes the pi settings and the RMs the rm ones
        settings.check_controller(args.controller)
    if args.lambda_c is not None and not 0.001 <= args.lambda_c <= 80.0:
        raise MicrolatheError(f"--lambda-c must be between 0.001 and 80 mm, got {args.lambda_c:g}")
    if not 1 <= args.upr <= 179:
        raise MicrolatheError(f"--upr must be between 1 and 179 (360 points a revolution), got "
                              f"{args.upr}")
    bounded_program(args, settings)
    seed = settings.run.seed
    plan = cut_plan(args.controller, ErrorSources.parse(args.error_sources, seed=seed),
                    compare=args.compare, seed=seed)
    out = Path(args.out) if args.out else Path("runs/machine") / Path(args.program).stem
    cuts, warned = {}, set()
    for folder, cut in run_cuts(args.program, plan, settings=settings, scale=args.scale,
                                max_duration_s=args.max_duration, lambda_c_mm=args.lambda_c,
                                upr=args.upr, nc_options=nc_options(args)):
        if not any(c is cut for c in cuts.values()):  # a new cut, not one cut before
            for w in cut.metrics["warnings"]:  # each one once: the cuts share controllers
                if w not in warned:
                    print(f"microlathe machine: warning: {w}", file=sys.stderr)
                warned.add(w)
        if cut.measured is None and args.compare:
            raise MicrolatheError(f"program {args.program}: the cut has no turned length to "
                                  "measure (a facing pass or a plunge): --compare compares "
                                  "roughness and roundness; run it without --compare")
        cuts[folder] = cut
        outcome.save(lambda d, c=cut, f=folder: _write(machining, c, d / f if args.compare
                                                       else d),
                     out, "--out", folder=True)
    ctrls = [f for f, _, _ in plan if "/" not in f]
    # with --compare, the cut of --controller with --error-sources (else the first controller)
    traced = cuts[args.controller.name if args.controller.name in cuts else ctrls[0]]
    write_traces(args, outcome, traced.experiment.result, settings, forces=traced.forces,
                 meta={"program": args.program, "controller": args.controller.name,
                       "error_sources": traced.metrics["error_sources"]})
    if args.rrd:
        record(args, outcome, _runs(cuts, ctrls, args.compare))
    if args.compare:
        by_source = {f.split("/", 1)[1]: cuts[f].metrics for f, _, _ in plan if "/" in f}
        figures = {f: f for f, c in cuts.items() if c.measured is not None}
        overlay = {n: cuts[f"sources/{n}"] for n in ("none", "spindle", "compliance", "all")
                   if f"sources/{n}" in cuts}
        if overlay:
            outcome.save(lambda d: machining.profiles_overlay_figure(
                overlay, d / machining.OVERLAY), out, "--out", folder=True)
            figures[machining.OVERLAY] = machining.OVERLAY
        report = machining.compare_report({c: cuts[c].metrics for c in ctrls}, args.program,
                                          sources=by_source, controller=args.controller.name,
                                          figures=figures)
        outcome.save(lambda d: replace_text(d / "MACHINING.md", report), out, "--out",
                     folder=True)
        if not args.json:
            print(report)
        return {"program": args.program, "controllers": {c: cuts[c].metrics for c in ctrls},
                "error_sources": by_source, "controller": args.controller.name}
    m = dict(cuts[args.controller.name].metrics)
    m["program"] = args.program
    if not args.json:
        print_table({k: v for k, v in m.items() if not isinstance(v, list)})
        print(f"wrote {outcome.where(out)}")
    return m


def _write(machining, cut, out: Path) -> list:
    """The cut's files; a cut with no turned length to measure (facing, a plunge) has its
    metrics alone, ``machining.json`` (its depth in ``cut_depth_um``)."""
    if cut.measured is not None:
        return machining.write_cut(cut, out)
    from microlathe_sim.servo import dumps

    out.mkdir(parents=True, exist_ok=True)
    replace_text(out / "machining.json", dumps(cut.metrics, indent=2))
    return [out / "machining.json"]


def _runs(cuts, ctrls, compare: bool) -> list:
    from microlathe_sim.output.recording import RecordedRun

    return [RecordedRun(f"/{c}" if compare else "/run", cuts[c].experiment.machine,
                        cuts[c].experiment.result, program=cuts[c].experiment.program,
                        motion=getattr(cuts[c].experiment, "motion", None),
                        cut=cuts[c], controller=cuts[c].metrics["controller"],
                        error_percentile=95.0)
            for c in ctrls]


MACHINE = Command(
    "machine", "turn a part program: cutting forces, the machined surface",
    "Run a part program as a cut on the 2 mm brass pin: cutting forces load the slides and the "
    "spindle; the surface generated by the tool nose along the true tool path gives "
    "roughness, roundness and diameter error.", _arguments, run_machine, prints="own",
    outputs=("rrd", "out", "trace"),
    preload=(*SIMULATION, *FIGURES, "microlathe_sim.experiments.cutting",
             "microlathe_sim.machining", "microlathe_sim.output.machining"))
