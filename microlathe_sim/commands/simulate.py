"""The commands that run one simulation: ``feed``, ``hold``, ``drive-curve``, ``run``, and
``check`` (a part program planned, not run)."""

from __future__ import annotations

import sys
from pathlib import Path

from microlathe_sim.commands.base import (
    FIGURES,
    SIMULATION,
    USER_CODE_NOTE,
    Command,
    bounded,
    bounded_program,
    common_options,
    controller_type,
    limit_options,
    machine_set_option,
    machine_settings,
    nc_arguments,
    nc_options,
    params_file_option,
    physics_window,
    positive_float,
    record,
    recorded,
    rrd_options,
    trace_options,
    trace_window,
    write_traces,
)
from microlathe_sim.errors import MicrolatheError
from microlathe_sim.experiments.names import AXES, CONTROLLERS, TRAJECTORY_NAMES
from microlathe_sim.files import replace_text
from microlathe_sim.settings import Settings, registry_help


def _feed_arguments(p) -> None:
    p.add_argument("--axis", choices=AXES, default="x", help="slide to drive (default x)")
    p.add_argument("--duration", type=positive_float("--duration"), default=1.0,
                   metavar="S", help="simulated seconds (default 1)")
    p.add_argument("--reverse", action="store_true", help="feed in the negative direction")
    p.add_argument("--stroke", type=positive_float("--stroke"), default=1.0, metavar="F",
                   help="fraction of the full step (0 < F <= 1, default 1: full stroke)")
    common_options(p)
    machine_set_option(p)
    rrd_options(p)
    trace_options(p)
    limit_options(p)


def run_feed(args, outcome) -> dict:
    from microlathe_sim.experiments.open_loop import feed

    if args.stroke > 1.0:
        raise MicrolatheError(f"--stroke must be at most 1 (full stroke), got {args.stroke:g}")
    settings = machine_settings(args, trace_window_s=physics_window(args, args.duration))
    bounded(args.duration, args, "--duration", settings, _timestep_option(args))
    machine = settings.load_machine(args.model)
    out, result = feed(machine, settings.run_config(machine, args.duration), args.axis,
                       stroke=args.stroke, reverse=args.reverse)
    write_traces(args, outcome, result, settings)
    if args.rrd:
        record(args, outcome, recorded(machine, result))
    return out


def _timestep_option(args) -> str:
    return "--set sim.timestep_s" if any(s.strip().startswith("sim.") for s in args.set) \
        else "--timestep"


def _hold_arguments(p) -> None:
    p.add_argument("--axis", choices=AXES, default="x", help="slide to watch (default x)")
    p.add_argument("--duration", type=positive_float("--duration"), default=1.0,
                   metavar="S", help="simulated seconds of holding (default 1)")
    p.add_argument("--feed-first", type=int, default=10, metavar="CYCLES",
                   help="full-stroke cycles on both axes before holding, which leave the feed "
                        "PZTs loaded by their last push (default 10; 0 holds from rest)")
    p.add_argument("--settle", type=float, default=0.01, metavar="S",
                   help="seconds after the last push before the hold is measured: the slide "
                        "rings down on its pre-sliding contacts (default 0.01; reported as "
                        "settle_nm_*)")
    common_options(p)
    machine_set_option(p)
    rrd_options(p)
    trace_options(p)
    limit_options(p)


def run_hold(args, outcome) -> dict:
    from microlathe_sim.experiments.open_loop import HoldPlan, hold

    plan = HoldPlan.make(args.duration, args.feed_first, args.settle)
    settings = machine_settings(args, trace_window_s=physics_window(
        args, plan.total_s, plan.lead * plan.period_s))
    bounded(plan.total_s, args, "--duration plus --feed-first cycles", settings,
            _timestep_option(args))
    machine = settings.load_machine(args.model)
    out, result = hold(machine, settings.run_config(machine, plan.total_s), args.axis, plan)
    write_traces(args, outcome, result, settings)
    if args.rrd:
        record(args, outcome, recorded(machine, result))
    return out


def _drive_curve_arguments(p) -> None:
    p.add_argument("--axis", choices=AXES, default="x", help="slide to drive (default x)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="write drive_curve.json and drive_curve.png there")
    p.add_argument("--band", action="store_true",
                   help="also run the ladder under every pre-sliding law (guide.presliding_law) "
                        "and, under the smooth sequence, the threshold sequence: the band the "
                        "contact law's form leaves open, and the hole the smooth steps close")
    common_options(p)
    machine_set_option(p)
    trace_options(p, physics=False)


def run_drive_curve(args, outcome) -> dict:
    from microlathe_sim.experiments.drive_curve import (
        curve_band,
        drive_design,
        identify_drive,
        measure_moves,
        test_moves_um,
    )
    from microlathe_sim.servo import collect_results

    settings = machine_settings(args)
    machine = settings.load_machine(args.model)
    with collect_results() as runs:
        model = identify_drive(machine, args.axis, settings.run_config(machine, 1.0))
    d, moves = model.ladder["d_um"], model.ladder["move_um"]
    if args.trace:
        from microlathe_sim.output.trace import concatenated

        write_traces(args, outcome, runs[0], settings, columns=concatenated(runs),
                     meta={"runs": [{"run": i, "commanded_move_um": v}
                                    for i, v in enumerate(d)]})
    cfg = settings.run_config(machine, 1.0)
    out = {"axis": args.axis, "sequence": cfg.drive_sequence,
           "presliding_law": machine.design.guide_presliding_law,
           "commanded_move_um": d, "move_um": moves,
           "model_move_um": [model.move_um(v) for v in d],
           "compensated_gain": model.target_gain, "model": model.to_dict(),
           "test_moves_um": test_moves_um(args.axis, cfg.servo_period_s),
           "design": drive_design(machine, cfg)}
    if args.band:
        out["band"] = curve_band(settings, args.axis, ladder_um=d, model_path=args.model)
        if cfg.drive_sequence == "smooth":
            old = settings.with_run(drive_sequence="threshold")
            out["threshold_move_um"] = measure_moves(
                machine, args.axis, old.run_config(machine, 1.0), ladder_um=d,
                add_full=False)[1].tolist()
    if args.out:
        from microlathe_sim.output.figures import drive_curve_figure

        def write(folder: Path) -> list[Path]:
            from microlathe_sim.servo import dumps

            folder.mkdir(parents=True, exist_ok=True)
            replace_text(folder / "drive_curve.json", dumps(out, indent=2))
            return [folder / "drive_curve.json",
                    drive_curve_figure(model, folder / "drive_curve.png", args.axis, out)]

        out["files"] = [str(p) for p in outcome.save(write, Path(args.out), "--out",
                                                      folder=True)]
    return out


def _run_arguments(p) -> None:
    p.add_argument("--trajectory", choices=TRAJECTORY_NAMES, default=None,
                   help="linear (100 um/s, reversal at 1.25 s), sine (20 um, 1 s), sine_pp "
                        "(the paper's 20 um read as peak to peak: 10 um, 1 s), step (100 um), "
                        "circle (20 um radius, both axes)")
    p.add_argument("--program", metavar="FILE.ngc", default=None,
                   help="an NC part program (RS274/NGC lathe subset) instead of a trajectory: "
                        "both axes and the spindle follow it")
    p.add_argument("--scale", type=positive_float("--scale"), default=1.0, metavar="S",
                   help="scale the program's coordinates (not its feeds) by S (default 1)")
    nc_arguments(p)
    p.add_argument("--controller", required=True, type=controller_type(),
                   metavar="{" + ",".join(CONTROLLERS) + "} or module:Name",
                   help="pi (eq. 1 with dead zone), rm (reference model, eq. 12), none; "
                        "pi_ilc and rm_ilc learn over the periods of the sine or the circle "
                        "(ilc.* settings); module:Name is your own class (its arguments "
                        "from --set ctl.KEY=VALUE; module:Name+ilc learns around it); "
                        + USER_CODE_NOTE)
    p.add_argument("--duration", type=positive_float("--duration"), default=None, metavar="S",
                   help="simulated seconds (default: the trajectory's own, e.g. 2.5 for linear)")
    p.add_argument("--axis", choices=AXES, default="x",
                   help="servoed axis of a single-axis trajectory (default x)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a controller, drive or machine parameter, e.g. pi.kp=0.4, "
                        "rm.omega_n=280, rm.discretization=tustin (repeatable)")
    params_file_option(p)
    p.add_argument("--seed", type=int, default=0, help="seed of the encoder noise")
    p.add_argument("--model", metavar="PATH", default=None,
                   help="MJCF of the machine (default: the shipped model/microlathe.xml)")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    rrd_options(p)
    trace_options(p)
    limit_options(p)


def run_run(args, outcome) -> dict:
    from microlathe_sim.experiments.closed_loop import run_trajectory
    from microlathe_sim.experiments.trajectories import TRAJECTORIES
    from microlathe_sim.output.palette import error_from_s

    if (args.trajectory is None) == (args.program is None):
        raise MicrolatheError("give either --trajectory or --program")
    if args.seed < 0:
        raise MicrolatheError(f"--seed must be >= 0, got {args.seed}")
    settings = Settings.parse(args.set, seed=args.seed, params_file=args.params_file)
    settings.check_controller(args.controller)
    if args.program:
        return _run_program(args, outcome, settings)
    duration = args.duration or TRAJECTORIES[args.trajectory].default_duration_s
    bounded(duration, args, "--duration", settings, "--set sim.timestep_s")
    if args.scale != 1.0:
        raise MicrolatheError(f"--scale {args.scale:g} applies to --program only; the built-in "
                              f"trajectory {args.trajectory} has its own size")
    window = physics_window(args, duration)
    if window:
        settings = settings.with_run(trace_window_s=window)
    ex = run_trajectory(args.trajectory, args.controller, axis=args.axis,
                        duration_s=args.duration, settings=settings, model_path=args.model)
    write_traces(args, outcome, ex.result, settings, meta={"trajectory": args.trajectory})
    if args.rrd:
        record(args, outcome, recorded(ex.machine, ex.result,
                                       circle=args.trajectory == "circle",
                                       controller=ex.controller,
                                       error_from_s=error_from_s(args.trajectory)))
    return _run_result(ex, settings, trajectory=args.trajectory)


def _run_program(args, outcome, settings) -> dict:
    from microlathe_sim.experiments import run_program

    if args.duration is not None:
        raise MicrolatheError("--duration applies to --trajectory; a program runs for its own "
                              "duration (see --max-duration)")
    bounded_program(args, settings)
    if args.trace_physics:  # (a program's recording has no cycle view)
        settings = settings.with_run(trace_window_s=args.trace_window or trace_window(1.0))
    ex = run_program(args.program, args.controller, scale=args.scale, settings=settings,
                     model_path=args.model, max_duration_s=args.max_duration,
                     nc_options=nc_options(args))
    write_traces(args, outcome, ex.result, settings, meta={"program": args.program})
    if args.rrd:
        record(args, outcome, recorded(ex.machine, ex.result, program=ex.program,
                                       motion=ex.motion, controller=ex.controller,
                                       error_percentile=95.0))
    return _run_result(ex, settings, program=args.program, scale=args.scale)


def _run_result(ex, settings, **head) -> dict:
    for message in ex.warnings:
        print(f"microlathe run: warning: {message}", file=sys.stderr)
    out = {**head, "controller": ex.controller}
    out.update(ex.metrics)
    out["settings"] = settings.values
    out["controllers"] = ex.controller_repr
    out["warnings"] = ex.warnings
    return out


def _check_arguments(p) -> None:
    p.add_argument("program", metavar="FILE.ngc", help="the part program")
    p.add_argument("--scale", type=positive_float("--scale"), default=1.0, metavar="S",
                   help="scale the program's coordinates (default 1)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    nc_arguments(p)
    p.add_argument("--max-duration", type=positive_float("--max-duration"), default=600.0,
                   metavar="S", help="the longest planned program accepted, in simulated "
                                     "seconds (default 600)")


def run_check(args, outcome) -> dict:
    from microlathe_sim.machining.passes import DEFAULT_STOCK, nose_radius_um, passes
    from microlathe_sim.nc.check import check, render

    options = nc_options(args)

    def refused(program, motion) -> list[str]:  # what `machine` would refuse, pass by pass
        nose = nose_radius_um(program, options.get("tool_table"), args.scale)
        return [r.message for r in passes(program, motion, DEFAULT_STOCK, nose)[1]]

    result = check(args.program, scale=args.scale, max_duration_s=args.max_duration,
                   passes=refused, **options)
    if not args.json:
        print(render(result))
    if result["problems"]:  # listed above (or in the JSON): exit code 2
        outcome.exit_code = 2
    return result


FEED = Command(
    "feed", "open-loop step feed of one axis",
    "Run the open-loop clamp/push cycle at 200 Hz on one axis and report travel, velocity and "
    "step size.", _feed_arguments, run_feed, outputs=("rrd", "trace"), preload=SIMULATION)
HOLD = Command(
    "hold", "hold under the preload with the drive idle",
    "Clamp engaged, no drive: report the drift of the true position (end minus start).",
    _hold_arguments, run_hold, outputs=("rrd", "trace"), preload=SIMULATION)
CHECK = Command(
    "check", "interpret and plan a part program without running it",
    "Read a part program as the run would, plan its motion, and report its duration, extents, "
    "warnings (grouped) and every problem found (not only the first). Exit code 2 when there "
    "is a problem.", _check_arguments, run_check, prints="own",
    preload=("microlathe_sim.nc.check", "microlathe_sim.machining.passes"))
DRIVE_CURVE = Command(
    "drive-curve", "the drive's move per cycle against the command (and its model for pi_hc)",
    "Hold a ladder of steady commands on one axis, open loop, read each one's mean move per "
    "cycle off the encoder, mark the moves the paper's four tests ask for, and fit the "
    "per-cycle model that pi_hc and rm_hc invert (fine gain, steps as a PI loading curve). "
    "--band adds the curve under each pre-sliding law and the threshold sequence's.",
    _drive_curve_arguments, run_drive_curve,
    outputs=("out", "trace"), preload=(*SIMULATION, "microlathe_sim.experiments.drive_curve"),
    preload_more=lambda args: [*FIGURES, "microlathe_sim.output.figures"] if args.out else [])
RUN = Command(
    "run", "closed loop: a controller on one of the paper's trajectories",
    "Servo the simulated machine along one of the paper's four test trajectories with PI, RM "
    "or no control, and report the following errors (on the true position; the encoder's "
    "beside them).", _run_arguments, run_run, outputs=("rrd", "trace"),
    preload=(*SIMULATION, "microlathe_sim.experiments.closed_loop",
             "microlathe_sim.experiments.trajectories", "microlathe_sim.output.palette"),
    epilog=lambda: "Parameters for --set, with their valid ranges: " + registry_help() + ".")
