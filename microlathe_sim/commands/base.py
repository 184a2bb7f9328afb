"""What every command shares: the :class:`Command` record, the :class:`Outcome` of a run, the
common options and the checks made before any work."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from microlathe_sim.errors import MicrolatheError
from microlathe_sim.files import input_file, kind, name_checked, output_file
from microlathe_sim.parameters import MAX_STEPS
from microlathe_sim.settings import Settings


@dataclass
class Outcome:
    """What a command leaves besides its result: its exit code and the outputs it had to
    write elsewhere (the disk filled, a folder vanished): ``main`` prints ``notes`` as its one
    error line after the results, with exit code 2."""

    command: str
    exit_code: int = 0
    rescued: dict[str, Path] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def save(self, write, target, option: str, *, folder: bool):
        """``write(target)``; if that fails although the output was checked before the run,
        write it into a new folder under the system's temporary folder instead and note
        where: nothing computed is lost."""
        key = str(target)
        if key in self.rescued:  # a folder that failed before: its later files go there too
            return write(self.rescued[key])
        try:
            return write(Path(target))
        except (OSError, RuntimeError) as err:
            import tempfile

            reason = getattr(err, "strerror", None) or str(err).splitlines()[0]
            base = Path(tempfile.mkdtemp(prefix="microlathe-rescued-"))
            self.rescued[key] = base if folder else base / Path(target).name
            result = write(self.rescued[key])
            self.notes.append(f"{option} {target} could not be written ({reason}); "
                              f"saved in {self.rescued[key]} instead")
            return result

    def where(self, target) -> Path:
        """Where ``target`` was written (itself, or its rescue folder)."""
        return self.rescued.get(str(target), Path(target))


@dataclass(frozen=True)
class Command:
    """One subcommand of ``microlathe``.

    Attributes:
        name: the subcommand (``microlathe NAME``).
        help: its line in ``microlathe --help``.
        description: its ``--help`` text.
        arguments: adds its arguments to its parser.
        run: ``run(args, outcome) -> result`` (a JSON-able dict); raises MicrolatheError.
        prints: ``"table"``: ``main`` prints the result as a table (or ``--json``);
            ``"own"``: the command prints its own report (``--json`` still prints the result).
        outputs: the options naming outputs it writes, checked before the run: ``"rrd"``
            (a file), ``"out"`` (a folder).
        preload: the heavy modules it imports, loaded up front by ``cli.preload``.
        preload_more: further modules for some arguments (``args -> names``).
        epilog: ``--help``'s last paragraph (a callable: built only when asked).
    """

    name: str
    help: str
    description: str
    arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable
    prints: str = "table"
    outputs: tuple[str, ...] = ()
    preload: tuple[str, ...] = ()
    preload_more: Callable | None = None
    epilog: Callable[[], str] | None = None

    def modules(self, args) -> list[str]:
        """The modules to preload for ``args``."""
        wanted = list(self.preload)
        if self.preload_more is not None:
            wanted += self.preload_more(args)
        if getattr(args, "rrd", None):
            wanted += ["rerun", "microlathe_sim.output.recording"]
        if getattr(args, "json", False):
            wanted.append("microlathe_sim.servo")  # its dumps prints the JSON
        if "trace" in self.outputs and (getattr(args, "trace", None) or
                                        getattr(args, "trace_physics", None)):
            wanted += ["microlathe_sim.output.trace", "pyarrow.parquet"]
        return list(dict.fromkeys(wanted))

    def check_outputs(self, args) -> None:
        """Every output of the command checked before it runs: nothing computed is lost."""
        if "rrd" in self.outputs and getattr(args, "rrd", None) is not None:
            writable_at(args.rrd, "--rrd", folder=False)
        if "out" in self.outputs and getattr(args, "out", None) is not None:
            writable_at(args.out, "--out", folder=True)
        if "trace" in self.outputs:
            for option in ("--trace", "--trace-physics"):
                target = getattr(args, option[2:].replace("-", "_"), None)
                if target is not None:
                    name_checked(target, option)
                    trace_file(target, option)
                    writable_at(target, option, folder=False)


SIMULATION = ("numpy", "mujoco", "controllers", "microlathe_sim.machine", "microlathe_sim.servo")
FIGURES = ("matplotlib.pyplot",)



def positive_float(name: str):
    """argparse type: a finite number > 0, or one error naming ``name``."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got '{text}'") from None
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"{name} must be positive, got '{text}'")
        return value
    return parse


def registry_float(option: str, name: str):
    """argparse type: a number inside the range of registry setting ``name``, or one error
    naming ``option`` and the value."""
    from microlathe_sim.parameters import REGISTRY

    def parse(text: str) -> float:
        try:
            return REGISTRY[name].parse(text, "")
        except MicrolatheError as err:
            raise argparse.ArgumentTypeError(f"{option} {text}: " + str(err).removeprefix(
                name + " ")) from None
    return parse


def controller_type(*, cutting: bool = False):
    """argparse type of --controller: its :class:`~microlathe_sim.controller_spec.
    ControllerSpec` (a built-in name or a user's module:Name), decoded once here."""
    from microlathe_sim.controller_spec import ControllerSpec

    def parse(text: str):
        try:
            return ControllerSpec.parse(text, cutting=cutting)
        except MicrolatheError as err:
            raise argparse.ArgumentTypeError(str(err).removeprefix("--controller: ")) from None

    return parse


USER_CODE_NOTE = ("module:Name imports and runs your code in this process as it is, with no "
                  "time limit: a law that never returns stops the run there (Ctrl-C ends it); "
                  "an exit or exception it raises is its error, exit code 2")
"""What --controller module:Name does, said next to the flag (there is no controller
timeout)."""


def rrd_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rrd", metavar="PATH", default=None,
                   help="write a rerun recording of the run (open it with 'microlathe view PATH')")
    p.add_argument("--magnification", type=positive_float("--magnification"), default=None,
                   metavar="K", help="the tool-tip error's magnification in the recording's "
                                     "3D view (default: its 99.5th percentile shows as about "
                                     "0.3 mm, x1 to x10000; the lathe moves at 1:1)")
    p.add_argument("--rrd-tab", metavar="NAME", default=None,
                   help="the tab the recording opens on, by the start of its name (e.g. "
                        "circle, cycle; default, or a name no tab has: the first)")


def limit_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--max-duration", type=positive_float("--max-duration"), default=600.0,
                   metavar="S", help="refuse runs longer than S simulated seconds (default 600)")


def nc_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--tool-table", metavar="FILE", default=None,
                   help="a tool table in LinuxCNC's tool.tbl format (default: the diamond alone, "
                        "T1)")
    p.add_argument("--subroutine-path", metavar="DIR", action="append", default=[],
                   help="a folder searched for o<name> call subroutines kept as DIR/name.ngc "
                        "(LinuxCNC's SUBROUTINE_PATH; repeatable, or DIR1:DIR2; the program's "
                        "own folder is searched last)")


def nc_options(args) -> dict:
    """:func:`microlathe_sim.nc.load`'s options from --tool-table and --subroutine-path."""
    for option, path in (("program", getattr(args, "program", None)),
                         ("--tool-table", args.tool_table)):
        if path is not None and kind(path) not in ("missing", "link"):
            input_file(path, option)  # a folder, FIFO or device: said so, not "missing"
    dirs = [d for entry in args.subroutine_path for d in entry.split(":") if d]
    for d in dirs:
        if not Path(d).is_dir():
            raise MicrolatheError(f"--subroutine-path {d}: not a folder")
    return {"tool_table": args.tool_table, "subroutine_path": dirs}


def common_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", metavar="PATH", default=None,
                   help="MJCF of the machine (default: the shipped model/microlathe.xml)")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument("--no-hysteresis", action="store_true",
                   help="switch the feed PZT hysteresis off")
    p.add_argument("--timestep", type=registry_float("--timestep", "sim.timestep_s"),
                   default=None, metavar="S",
                   help="physics timestep in s (default: the model's own, or sim.preset's)")


def machine_set_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a machine or drive parameter, e.g. guide.presliding_um=0, "
                        "sim.friction=stribeck (repeatable; controller ones do not apply)")
    params_file_option(p)


def params_file_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--params-file", metavar="FILE.toml", default=None,
                   help="a TOML file of --set values (\"guide.friction\" = 0.25, or [guide] "
                        "friction = 0.25), applied before --set, which wins")


TRACE_FORMATS = (".parquet", ".csv")
PHYSICS_WINDOW_MAX_S = 0.2
"""The longest --trace-window (one row per physics step: 0.2 s is some 320 000 rows)."""


def trace_file(text: str, option: str = "--trace") -> str:
    """``text`` if its extension names a trace format, else one error line."""
    if Path(text).suffix.lower() not in TRACE_FORMATS:
        raise MicrolatheError(f"{option} {text}: unknown format "
                              f"'{Path(text).suffix or '(none)'}'; give a .parquet or .csv file")
    return text


def _window(text: str) -> tuple[float, float]:
    start, sep, stop = text.partition(":")
    try:
        window = (float(start), float(stop)) if sep else None
    except ValueError:
        window = None
    if window is None or not (0 <= window[0] < window[1] and math.isfinite(window[1])):
        raise argparse.ArgumentTypeError(f"--trace-window expects START:STOP in seconds with "
                                         f"0 <= START < STOP, got '{text}'")
    if window[1] - window[0] > PHYSICS_WINDOW_MAX_S:
        raise argparse.ArgumentTypeError(f"--trace-window {text} is longer than "
                                         f"{PHYSICS_WINDOW_MAX_S:g} s (a row per physics step)")
    return window


def trace_options(p: argparse.ArgumentParser, *, physics: bool = True) -> None:
    """--trace FILE (and --trace-physics FILE, --trace-window START:STOP)."""
    p.add_argument("--trace", metavar="FILE", default=None,
                   help="write the run's servo-rate time series to FILE, .parquet or .csv "
                        "(columns and metadata: docs/data.md)")
    if physics:
        p.add_argument("--trace-physics", metavar="FILE", default=None,
                       help="write the physics-rate record of a short window (--trace-window) "
                            "to FILE, .parquet or .csv")
        p.add_argument("--trace-window", metavar="START:STOP", type=_window, default=None,
                       help="the physics-rate window in simulated seconds, at most "
                            f"{PHYSICS_WINDOW_MAX_S:g} s long (default 20 ms from 0.1 s, as a "
                            "recording's cycle view)")


def folder_trace_option(p: argparse.ArgumentParser) -> None:
    """--trace [FORMAT] of the commands that write many runs into an --out folder."""
    p.add_argument("--trace", nargs="?", const="parquet", default=None,
                   choices=("parquet", "csv"), metavar="FORMAT",
                   help="also write each run's servo-rate time series into "
                        "DIR/traces/<test>_<controller>.parquet (or .csv with --trace csv; "
                        "columns: docs/data.md)")


def physics_window(args, duration_s: float, start_s: float = 0.1):
    """The physics-rate window of a run: --trace-window, else a recording's; ``None`` when
    neither --rrd nor --trace-physics asks for one."""
    if not (getattr(args, "rrd", None) or getattr(args, "trace_physics", None)):
        return None
    window = getattr(args, "trace_window", None) or trace_window(duration_s, start_s)
    if window[0] >= duration_s:
        raise MicrolatheError(f"--trace-window starts at {window[0]:g} s, after the run's end "
                              f"({duration_s:g} s)")
    return (window[0], min(window[1], duration_s))


def trace_meta(args, settings: Settings | None) -> dict:
    """A trace's metadata of the command: its name, options and settings."""
    def plain(v):
        return v if v is None or isinstance(v, bool | int | float | str) else \
            [plain(x) for x in v] if isinstance(v, list | tuple) else str(v)

    return {"command": args.command,
            "options": {k: plain(v) for k, v in sorted(vars(args).items()) if k != "command"},
            "settings": dict(settings.values) if settings is not None else {}}


def write_traces(args, outcome: Outcome, result, settings: Settings | None, *,
                 forces: dict | None = None, columns: dict | None = None,
                 meta: dict | None = None) -> None:
    """The --trace and --trace-physics files of ``result``, if asked for."""
    if not (getattr(args, "trace", None) or getattr(args, "trace_physics", None)):
        return
    from microlathe_sim.output import trace

    info = {**trace_meta(args, settings), "run": trace.run_info(result), **(meta or {})}
    files = []
    if args.trace:
        cols = columns if columns is not None else trace.trace_columns(result, forces)
        files.append(("--trace", args.trace, lambda p: trace.write_trace(p, cols, info)))
    if getattr(args, "trace_physics", None) and result.trace is not None:
        cols_p = trace.physics_columns(result.trace)
        window = {"window_s": [float(result.trace.time_s[0]), float(result.trace.time_s[-1])]
                  if result.trace.time_s.size else []}
        files.append(("--trace-physics", args.trace_physics,
                      lambda p: trace.write_trace(p, cols_p, {**info, **window},
                                                  trace.PHYSICS_COLUMNS)))
    for option, target, write in files:
        path = outcome.save(write, target, option, folder=False)
        if str(target) not in outcome.rescued:
            print(f"wrote {path}", file=sys.stderr)


def write_folder_traces(args, outcome: Outcome, out_dir: Path, runs: dict,
                        settings: Settings | None) -> list[Path]:
    """``DIR/traces/<test>_<controller>.<format>``, one per run of ``runs``
    (``(test, controller) -> RunResult``), when --trace asks for them."""
    if not getattr(args, "trace", None):
        return []
    from microlathe_sim.output import trace

    base = trace_meta(args, settings)

    def write(folder: Path) -> list[Path]:
        paths = []
        for (test, ctrl), result in runs.items():
            meta = {**base, "test": test, "controller": ctrl, "run": trace.run_info(result)}
            paths.append(trace.write_trace(folder / "traces" / f"{test}_{ctrl}.{args.trace}",
                                           trace.trace_columns(result), meta))
        return paths

    return outcome.save(write, out_dir, "--out", folder=True)


def bounded(duration_s: float, args, what: str, timestep_s: float | Settings | None = None,
            timestep_option: str = "--timestep") -> None:
    """Refuse, before anything is allocated, work beyond the documented limits, and a
    ``--duration`` shorter than one servo period (nothing would be measured). ``timestep_s``:
    the run's timestep, or its settings (their sim.timestep_s, sim.preset or the model's)."""
    from microlathe_sim.servo import RunConfig

    period = RunConfig().servo_period_s
    if getattr(args, "duration", None) is not None and args.duration < period:
        raise MicrolatheError(f"--duration must be at least one servo period ({period:g} s), "
                              f"got {args.duration:g}")
    if duration_s > args.max_duration:
        raise MicrolatheError(f"{what} is {duration_s:g} s simulated, more than --max-duration "
                              f"{args.max_duration:g} s; raise --max-duration to run it")
    dt = timestep_s if timestep_s is not None else model_timestep(getattr(args, "model", None))
    if isinstance(timestep_s, Settings):
        dt = effective_timestep(timestep_s, getattr(args, "model", None))
    if duration_s / dt > MAX_STEPS:
        raise MicrolatheError(f"{timestep_option} {dt:g} makes {duration_s / dt:.3g} physics "
                              f"steps for {duration_s:g} s, more than {MAX_STEPS:.0e}")


def bounded_program(args, settings: Settings) -> None:
    """Refuse a --max-duration whose physics steps a program could not take: a program as long
    as it allows would be more than :data:`MAX_STEPS` steps (and its plan one sample per servo
    period, in memory), so it is refused before the program is read."""
    dt = effective_timestep(settings, getattr(args, "model", None))
    if args.max_duration / dt > MAX_STEPS:
        raise MicrolatheError(f"--max-duration {args.max_duration:g} s allows "
                              f"{args.max_duration / dt:.3g} physics steps at the timestep "
                              f"{dt:g} s, more than the {MAX_STEPS:.0e} a command may take; "
                              f"give at most --max-duration {MAX_STEPS * dt:g}")


def effective_timestep(settings: Settings, model=None) -> float:
    """The physics timestep a run with ``settings`` takes: sim.timestep_s, else its
    sim.preset's, else the model file's."""
    from microlathe_sim.machine.model import PRESETS

    if settings.machine.timestep_s is not None:
        return settings.machine.timestep_s
    return PRESETS[settings.machine.preset].get("timestep_s") or model_timestep(model)


def model_timestep(path) -> float:
    """The timestep the model file sets (its spec is read, not compiled)."""
    import mujoco

    from microlathe_sim.errors import ModelError
    from microlathe_sim.files import input_file
    from microlathe_sim.machine import default_model_path

    p = input_file(path or default_model_path(), "model file", ModelError)
    try:  # (MuJoCo warns on its own stderr and log file about a file it cannot read)
        return float(mujoco.MjSpec.from_file(str(p)).option.timestep)
    except ValueError:
        return 5e-6  # unreadable: the load that follows names the file and line


def trace_window(duration_s: float, start_s: float = 0.1) -> tuple[float, float]:
    """The physics-rate window a recording's cycle view shows: 20 ms from ``start_s`` (from 0
    when the run is shorter)."""
    start = start_s if duration_s >= start_s + 0.02 else 0.0
    return (start, min(start + 0.02, duration_s))


def machine_settings(args, **run_fields) -> Settings:
    """The settings of the open-loop commands: --set (machine and drive), --no-hysteresis,
    --timestep."""
    from microlathe_sim.machine import MachineParams

    params = MachineParams(pzt_hysteresis=not args.no_hysteresis, timestep_s=args.timestep)
    settings = Settings.parse(args.set, machine=params, params_file=args.params_file,
                              **run_fields)
    settings.refuse_controller_settings(f"{args.command} runs no controller")
    return settings


def record(args, outcome: Outcome, runs) -> Path | None:
    """The --rrd recording of ``runs`` (RecordedRun), if asked for."""
    if not getattr(args, "rrd", None):
        return None
    from microlathe_sim.output.recording import write_recording

    tab = getattr(args, "rrd_tab", None)
    path = outcome.save(lambda p: write_recording(p, runs, magnification=args.magnification,
                                                  active_tab=tab),
                        args.rrd, "--rrd", folder=False)
    if str(args.rrd) not in outcome.rescued:  # else main's error line says where it went
        print(f"wrote {path}", file=sys.stderr)
    return path


def recorded(machine, result, **kw) -> list:
    """One run, as :func:`record` takes it."""
    from microlathe_sim.output.recording import RecordedRun

    return [RecordedRun("/run", machine, result, **kw)]  # controller "": open loop


def print_table(out: dict) -> None:
    """A result as a two-column table: ``axes`` flattened to ``x.name``, lists and dicts as
    JSON, floats to 6 significant digits."""
    import json

    flat = {}
    for key, value in out.items():
        if key == "axes":
            for axis, metrics in value.items():
                for name, v in metrics.items():
                    flat[f"{axis}.{name}"] = v
        elif isinstance(value, dict | list):
            if value:
                flat[key] = json.dumps(value)
        else:
            flat[key] = value
    width = max(len(k) for k in flat)
    for key, value in flat.items():
        text = f"{value:.6g}" if isinstance(value, float) else str(value)
        print(f"{key:<{width}}  {text}")


def positive_workers(args) -> None:
    if args.workers is not None and args.workers < 1:
        raise MicrolatheError(f"--workers must be at least 1, got {args.workers}")


MAX_SCANNED = 10_000
"""Entries of an existing output folder scanned for symbolic links (its files, the subfolders'
too); a folder larger than that is scanned that far."""


def links_out(folder: Path, option: str) -> None:
    """Refuse an output folder holding a symbolic link that leads out of it: a file the
    command writes there would be written wherever the link points."""
    import os

    root = folder.resolve()
    seen = 0
    for base, dirs, files in os.walk(folder):
        for name in dirs + files:
            seen += 1
            p = Path(base) / name
            if p.is_symlink():
                target = p.resolve()
                if target != root and root not in target.parents:
                    raise MicrolatheError(f"{option} {folder}: {p} is a symbolic link out of "
                                          f"the folder (to {target}); outputs are not written "
                                          "through it: remove it or choose another --out")
            if seen >= MAX_SCANNED:
                return


def writable_at(path: Path | str, option: str, *, folder: bool) -> None:
    """Refuse, before any work, an output that cannot be written: an empty name, a name longer
    than the file system takes, a file where a folder is meant or the reverse, a FIFO, a
    device or a symbolic link where a file is meant (what is written would block or go
    elsewhere), a parent that is a file, a place where nothing can be created."""
    import tempfile

    path = name_checked(path, option)
    if path.exists():
        if folder and not path.is_dir():
            raise MicrolatheError(f"{option} {path} exists and is not a folder")
        if not folder and path.is_dir():
            raise MicrolatheError(f"{option} {path} is a folder; give a file name")
    if not folder:
        output_file(path, option)
    elif path.is_dir():
        links_out(path, option)
    base = path if folder and path.is_dir() else path.parent
    while not base.exists():
        base = base.parent
    if not base.is_dir():
        raise MicrolatheError(f"{option} {path}: {base} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=base):
            pass
    except OSError as err:
        raise MicrolatheError(f"{option} {path}: cannot write in {base} "
                              f"({err.strerror or err})") from None
