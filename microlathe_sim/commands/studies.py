"""The commands that run many simulations: ``reproduce`` (the paper's experiment), ``compare``
(every controller on the four tests) and ``study`` (a sensitivity study)."""

from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

from microlathe_sim.commands.base import (
    FIGURES,
    SIMULATION,
    Command,
    bounded,
    folder_trace_option,
    limit_options,
    params_file_option,
    positive_float,
    positive_workers,
    record,
    rrd_options,
    write_folder_traces,
)
from microlathe_sim.errors import MicrolatheError, decode_text
from microlathe_sim.settings import REGISTRY, Settings, registry_help


def _run_fields(settings: Settings) -> dict:
    """The run settings among ``--set`` (what every simulation of the command takes)."""
    return {REGISTRY[n].field: v for n, v in settings.values.items()
            if REGISTRY[n].target == "run"}


def _reproduce_arguments(p) -> None:
    p.add_argument("--out", metavar="DIR", default="runs/reproduce",
                   help="output folder (default runs/reproduce)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a machine or run parameter for every simulation, e.g. "
                        "guide.presliding_um=0, sim.friction=stribeck (repeatable; the "
                        "controllers are designed by the experiment itself)")
    params_file_option(p)
    p.add_argument("--compare", action="append", default=[], metavar="DIR",
                   help="an earlier reproduce output folder: REPORT.md shows its figures "
                        "beside this run's (repeatable)")
    p.add_argument("--pi-study", action="append", default=[], metavar="DIR",
                   help="a finished study of PI's dead band and gain (microlathe study "
                        "studies/pi_dead_zone.toml, pi_dead_zone_linear.toml): REPORT.md "
                        "shows its grid and where the paper's PI figures fall (repeatable)")
    p.add_argument("--json", action="store_true", help="print summary.json to stdout")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="parallel worker processes (default: all cores)")
    p.add_argument("--quick", action="store_true",
                   help="shortened durations and scan (a smoke test, not the experiment)")
    p.add_argument("--seeds", type=int, default=None, metavar="N",
                   help="closed-loop runs per test and controller: the nominal one and N-1 "
                        "variants (alpha +-1 %% in the design, 10 nm encoder noise); tables "
                        "give the median [min, max] (default 3; 1 with --quick)")
    p.add_argument("--model", metavar="PATH", default=None,
                   help="MJCF of the machine (default: the shipped model/microlathe.xml)")
    p.add_argument("--no-progress", action="store_true", help="no progress display")
    rrd_options(p)
    folder_trace_option(p)


def run_reproduce(args, outcome) -> dict:
    from microlathe_sim.experiments.reproduce import reproduce
    from microlathe_sim.output import write_reproduce_outputs

    positive_workers(args)
    t0 = time.perf_counter()
    out_dir = Path(args.out)
    settings = Settings.parse(args.set, params_file=args.params_file)
    settings.refuse_controller_settings(
        "reproduce designs its controllers from the identified models")
    compared = [_load_summary(d) for d in args.compare]
    from microlathe_sim.experiments.reproduce import read_pi_study

    pi_studies = [read_pi_study(d) for d in args.pi_study]
    _bounded_reproduce(args, settings)
    machine = settings.load_machine(args.model)
    summary, data = reproduce(machine=machine, workers=args.workers, quick=args.quick,
                              progress=not args.no_progress, trace=bool(args.rrd),
                              run_fields=_run_fields(settings), seeds=args.seeds)
    if pi_studies:
        summary["pi_studies"] = pi_studies
    summary["settings"] = dict(settings.values)
    summary["wall_s"] = time.perf_counter() - t0
    paths = outcome.save(lambda d: write_reproduce_outputs(summary, data, d, compared=compared),
                         out_dir, "--out", folder=True)
    paths += write_folder_traces(args, outcome, out_dir, {
        key: ex.result for key, ex in data["experiments"].items()}, settings)
    if args.rrd:
        paths.append(record(args, outcome, _reproduce_runs(machine, summary, data)))
    if not args.json:  # REPORT.md's wall time is the runs'; writing the outputs comes after
        print(f"wrote {', '.join(str(p) for p in paths)}")
        print(f"wall {summary['wall_s']:.1f} s (as in REPORT.md), "
              f"{time.perf_counter() - t0:.1f} s with the outputs; "
              f"open {paths[0].parent / 'REPORT.md'}")
    return summary


def _bounded_reproduce(args, settings: Settings) -> None:
    """Refuse, before any run, a timestep at which the whole experiment would take more
    physics steps than any command may (:data:`MAX_STEPS`)."""
    from microlathe_sim.commands.base import effective_timestep
    from microlathe_sim.experiments.reproduce import DEFAULT_SEEDS, Plan
    from microlathe_sim.parameters import MAX_STEPS

    plan = Plan.quick() if args.quick else Plan.full()
    seeds = args.seeds if args.seeds is not None else (1 if args.quick else DEFAULT_SEEDS)
    sim_s = plan.simulated_s(min(max(1, seeds), 50))  # reproduce itself refuses others
    dt = effective_timestep(settings, args.model)
    if sim_s / dt > MAX_STEPS:
        raise MicrolatheError(
            f"--set sim.timestep_s {dt:g} makes {sim_s / dt:.3g} physics steps for the "
            f"experiment's {sim_s:g} s simulated, more than the {MAX_STEPS:.0e} a command may "
            f"take; give sim.timestep_s >= {sim_s / MAX_STEPS:.3g}")


def _reproduce_runs(machine, summary, data) -> list:
    from microlathe_sim.experiments.reproduce import distinct_controllers
    from microlathe_sim.output.palette import error_from_s
    from microlathe_sim.output.recording import RecordedRun

    shown = distinct_controllers(summary)  # RM at the best wn, if it is 320, is rm's run
    return [RecordedRun(f"/{traj}/{ctrl}", machine, ex.result, circle=traj == "circle",
                        controller=ctrl, error_from_s=error_from_s(traj))
            for (traj, ctrl), ex in data["experiments"].items() if ctrl in shown]


def _load_summary(folder: str) -> tuple[str, dict]:
    """(folder, summary) of an earlier reproduce run, checked before any work."""
    path = Path(folder) / "summary.json"
    if not path.is_file():
        raise MicrolatheError(f"--compare {folder}: no summary.json there (give the --out "
                              "folder of an earlier microlathe reproduce)")
    try:
        summary = json.loads(decode_text(path.read_bytes(), str(path)))
    except json.JSONDecodeError as err:
        raise MicrolatheError(f"--compare {path}:{err.lineno}:{err.colno}: {err.msg}") from None
    if not isinstance(summary, dict) or not isinstance(summary.get("runs"), list):
        raise MicrolatheError(f"--compare {path}: not a reproduce summary (no list 'runs')")
    _check_compared(path, summary)
    return folder, summary


def _check_compared(path: Path, summary: dict) -> None:
    """What REPORT.md reads of an earlier summary, read now (before the experiment's minutes):
    its friction model and the paper's claims as numbers (or absent)."""
    import numbers

    from microlathe_sim.output.report import claims_rows, friction_label

    try:
        friction_label(summary)
        rows = claims_rows(summary)
    except Exception as err:  # noqa: BLE001 - any shape the report cannot read
        raise MicrolatheError(f"--compare {path}: not a reproduce summary this version reads "
                              f"({type(err).__name__}: {' '.join(str(err).split())[:80]})"
                              ) from None
    for label, value in rows:
        if value is not None and (isinstance(value, bool) or
                                  not isinstance(value, numbers.Real)):
            raise MicrolatheError(f"--compare {path}: '{label[:50]}' is {value!r:.40}, not a "
                                  "number")


def _compare_arguments(p) -> None:
    p.add_argument("--out", metavar="DIR", default="runs/compare",
                   help="output folder (default runs/compare)")
    p.add_argument("--controllers", metavar="A,B,...", default=None,
                   help="comma-separated controllers (default: all built-in but none)")
    p.add_argument("--periods", type=int, default=10, metavar="N",
                   help="periods of the sine (1 s) and the circle (2 s) (default 10)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a machine or run parameter for every run (controllers keep their "
                        "defaults)")
    params_file_option(p)
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="parallel worker processes (default: all cores)")
    p.add_argument("--robustness", action="store_true",
                   help="also each controller's worst case over the plant's ranges (friction "
                        "0.15-0.35, x plate mass x0.7-x1.5, PZT stiffness x0.5-x2, encoder "
                        "noise 0-20 nm): one study per controller in DIR/robustness/")
    p.add_argument("--json", action="store_true", help="print compare.json to stdout")
    p.add_argument("--no-progress", action="store_true", help="no progress display")
    rrd_options(p)
    folder_trace_option(p)
    limit_options(p)


def run_compare(args, outcome) -> dict:
    from microlathe_sim.experiments import compare as experiment
    from microlathe_sim.output import compare as compare_out

    positive_workers(args)
    ctrls = (tuple(c.strip() for c in args.controllers.split(",") if c.strip())
             if args.controllers is not None else experiment.DEFAULT_CONTROLLERS)
    if not ctrls:
        raise MicrolatheError("--controllers names no controller")
    experiment.check_controllers(ctrls)
    settings = Settings.parse(args.set, params_file=args.params_file)
    settings.refuse_controller_settings("compare runs each controller with its defaults")
    sim_s = experiment.simulated_seconds(ctrls, args.periods)
    if args.robustness:
        from microlathe_sim.study.robustness import simulated_seconds

        sim_s += simulated_seconds(ctrls, args.periods)
    bounded(sim_s, args, "--periods x --controllers" + (" with --robustness" if args.robustness
                                                         else ""),
            settings.machine.timestep_s, "--set sim.timestep_s")
    machine = settings.load_machine(None)
    result = experiment.compare(machine, ctrls, periods=args.periods, workers=args.workers,
                                progress=not args.no_progress, run_fields=_run_fields(settings),
                                keep_results="poses" if args.rrd else bool(args.trace))
    results = result.pop("results", {})
    result["settings"] = dict(settings.values)

    def write(folder):
        return compare_out.write(result, folder)

    if args.robustness:
        from microlathe_sim.study.robustness import robustness

        try:
            result["robustness"] = robustness(machine, result, Path(args.out) / "robustness",
                                              workers=args.workers,
                                              progress=not args.no_progress,
                                              settings=dict(settings.values))
        except BaseException:  # Ctrl-C or a failed study: the comparison is not lost
            outcome.save(write, Path(args.out), "--out", folder=True)
            raise
    paths = outcome.save(write, Path(args.out), "--out", folder=True)
    paths += write_folder_traces(args, outcome, Path(args.out), results, settings)
    if args.rrd:
        paths.append(record(args, outcome, _compare_runs(machine, ctrls, results)))
    if not args.json:
        print("\n".join(line for line in compare_out.render(result).splitlines()
                        if line.startswith(("|", "- "))))  # the table and who is best
        print(f"wrote {', '.join(str(p) for p in paths)}")
    return result


def _compare_runs(machine, ctrls, results) -> list:
    """The recording of ``compare --rrd``: every test a tab, its controllers overlaid (the
    circle one small view per controller, at identical bounds)."""
    from microlathe_sim.experiments.compare import TESTS
    from microlathe_sim.output.palette import error_from_s
    from microlathe_sim.output.recording import RecordedRun

    return [RecordedRun(f"/{test}/{c}", machine, results[(test, c)], circle=test == "circle",
                        controller=c, error_from_s=error_from_s(test))
            for test in TESTS for c in ctrls if (test, c) in results]


def _salib_modules(spec_path) -> list[str]:
    """SALib's sampler and analysis for a Morris or Sobol spec (they import pandas: seconds in
    a fresh environment, during which a Ctrl-C must find them loaded, not half imported); none
    for another method or a spec that does not read (the command then says why)."""
    import os
    import tomllib

    from microlathe_sim.files import kind

    try:  # a regular file of spec size only (a FIFO would block; the command refuses both)
        if kind(spec_path) != "file" or os.path.getsize(spec_path) > 1_000_000:
            return []
        with open(spec_path, "rb") as f:
            method = tomllib.load(f).get("method")
    except (OSError, ValueError, RecursionError):
        return []
    if method not in ("morris", "sobol"):
        return []
    return [f"SALib.sample.{method}", f"SALib.analyze.{method}"]


def _study_arguments(p) -> None:
    p.add_argument("spec", metavar="SPEC.toml", help="the study spec (see studies/)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default runs/study/<spec name>)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run on a Dask distributed cluster, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--worker-timeout", type=positive_float("--worker-timeout"),
                   default=60.0, metavar="S",
                   help="with --scheduler: stop when no Dask worker has been alive for S "
                        "seconds; the samples not run are recorded as failed, exit code 3, "
                        "--resume runs them later (default 60)")
    p.add_argument("--resume", action="store_true",
                   help="finish a study stopped before, without repeating samples")
    p.add_argument("--model", metavar="PATH", default=None,
                   help="MJCF of the machine (default: the shipped model)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress display")


def run_study(args, outcome) -> dict:
    from microlathe_sim.machine import Machine
    from microlathe_sim.study import format_table, load_spec, run_study
    from microlathe_sim.study.spec import check_steps

    spec = load_spec(args.spec)
    positive_workers(args)
    _announce_user_code(spec)
    if args.scheduler and args.workers:
        raise MicrolatheError("--workers applies to the local pool; a Dask cluster has its own")
    if args.scheduler and not re.match(r"^(tcp|tls|inproc|ucx)://", args.scheduler):
        raise MicrolatheError(f"--scheduler must look like tcp://HOST:PORT, got "
                              f"'{args.scheduler}'")
    out = Path(args.out) if args.out else Path("runs/study") / Path(args.spec).stem
    machine = Machine.load(args.model)
    check_steps(spec, machine.timestep_s)
    xml = machine.xml
    summary = run_study(spec, out, workers=args.workers, scheduler=args.scheduler,
                        resume=args.resume, progress=not args.no_progress, machine_xml=xml,
                        worker_timeout_s=args.worker_timeout)
    if not args.json:
        print(format_table(summary["indices"], spec))
        print(f"{summary['samples_ok']} ok, {summary['samples_failed']} failed of "
              f"{summary['samples_total']} samples ({summary['ran_now']} run now, "
              f"{summary['resumed_from']} from before) in {summary['wall_s']:.1f} s on "
              f"{summary['executor']}; results in {out}")
    return summary


def _announce_user_code(spec) -> None:
    """A spec whose controller is a user's class says so first, and where its module comes
    from; the class is checked here, before any sample (one line if it is not a controller)."""
    from microlathe_sim import controller_spec
    from microlathe_sim.experiments.closed_loop import load_user_controller

    ctl = controller_spec.parse(spec.controller)
    if ctl.user is None:
        return
    module = ctl.user.partition(":")[0]
    print(f"microlathe study: controller = \"{spec.controller}\" runs your code: module "
          f"'{module}' is imported from the Python path or the current folder, in this process "
          "and in every worker", file=sys.stderr)
    klass = load_user_controller(ctl)
    source = getattr(sys.modules.get(klass.__module__), "__file__", None)
    print(f"microlathe study: {ctl.user} is {source or 'a module without a file'}",
          file=sys.stderr)


REPRODUCE = Command(
    "reproduce", "the paper's experiment: identification, four trajectories, report",
    "Identify eq. 10 on each simulated axis, design PI and RM from the identified models, run "
    "the paper's four trajectories, and write REPORT.md, summary.json and PNG figures.",
    _reproduce_arguments, run_reproduce, prints="own", outputs=("rrd", "out"),
    preload=(*SIMULATION, *FIGURES, "microlathe_sim.experiments.reproduce",
             "microlathe_sim.output", "microlathe_sim.output.figures",
             "microlathe_sim.output.report", "microlathe_sim.output.palette"))
COMPARE = Command(
    "compare", "every controller on the paper's four tests, learning measured after",
    "Run every controller (or --controllers) with its defaults on linear, step, sine and "
    "circle, the sine and the circle for --periods periods, and write COMPARE.md, compare.json "
    "and compare.png.", _compare_arguments, run_compare, prints="own", outputs=("out", "rrd"),
    preload=(*SIMULATION, *FIGURES, "microlathe_sim.experiments.compare",
             "microlathe_sim.output.compare"),
    preload_more=lambda args: (["microlathe_sim.study.robustness",
                                "microlathe_sim.study.engine"] if args.robustness else []))
STUDY = Command(
    "study", "parameter sensitivity study (Morris, Sobol, one-at-a-time, grid)",
    "Run a sensitivity study described by a TOML spec on a local process pool (default) or a "
    "Dask cluster. Every finished sample is appended to DIR/results.csv at once; --resume "
    "finishes an interrupted study.", _study_arguments, run_study, prints="own",
    outputs=("out",),
    preload=(*SIMULATION, *FIGURES, "microlathe_sim.study", "microlathe_sim.study.engine",
             "concurrent.futures.process"),
    preload_more=lambda args: _salib_modules(args.spec),
    epilog=lambda: "Parameters, with their valid ranges: " + registry_help() + ".")
