"""Closed-loop experiments: a trajectory or a part program, a controller, the machine, the metrics.

:func:`run_trajectory` and :func:`run_program` take one :class:`~microlathe_sim.settings.Settings`
(machine parameters, run settings, controller keyword arguments), build the machine, the
``RunConfig`` and the controllers from it, run the servo loop and compute the metrics.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from controllers import OpenLoop
from controllers.learning import IterativeLearning
from controllers.observer import DisturbanceObserver
from microlathe_sim import controller_spec, interrupts, nc
from microlathe_sim.controller_spec import ControllerSpec
from microlathe_sim.errors import MicrolatheError
from microlathe_sim.experiments.names import CONTROLLERS  # noqa: F401 - compare and tests read it here
from microlathe_sim.experiments.trajectories import (
    START_S,
    TRAJECTORIES,
    radial_error_um,
    ramp_and_reversal_masks,
)
from microlathe_sim.machine import AXES, Machine
from microlathe_sim.nc.planner import SpindleFollower
from microlathe_sim.servo import RunConfig, ServoLoop, full_stroke_command
from microlathe_sim.servo.result import RunResult
from microlathe_sim.settings import Settings, as_settings


def check_controller_name(name, option: str = "--controller") -> ControllerSpec:
    """The spec of ``name`` (:meth:`ControllerSpec.parse`: a built-in or ``module:Name``)."""
    return controller_spec.parse(name, option)


def load_user_controller(name):
    """The class of a user's ``module:Name`` (a name or a spec), imported; one clear error if
    the module does not import or the class is not a controller: a class defined in that
    module (not one it imports), outside Python's standard library (never imported), with
    ``update(reference_um, measured_um)``. A name is thus a controller, never any importable
    class with an ``update`` method (a study spec could otherwise construct, say, a shelf
    writing files anywhere)."""
    import importlib
    import os
    import sys

    spec = controller_spec.parse(name)
    module, _, cls = spec.user.partition(":")
    top = module.split(".")[0]
    if top in sys.stdlib_module_names or top in ("microlathe_sim", "controllers"):
        raise MicrolatheError(f"--controller {spec.name}: '{module}' is not your module (Python's "
                              "standard library or the simulator's own): module:Name names "
                              "your controller class")
    if os.getcwd() not in sys.path:  # a module in the folder the command runs from, last
        sys.path.append(os.getcwd())
    try:
        mod = importlib.import_module(module)
    except BaseException as err:  # noqa: BLE001 - any import failure is the user's to see
        if interrupts.real(err):
            raise
        sys.modules.pop(module, None)
        raise MicrolatheError(f"--controller {spec.name}: cannot import module '{module}' "
                              f"({_what(err)})") from None
    klass = getattr(mod, cls, None)
    if klass is None:
        raise MicrolatheError(f"--controller {spec.name}: module '{module}' has no '{cls}'")
    if not _is_controller_class(klass, mod):
        raise MicrolatheError(f"--controller {spec.name}: '{cls}' is not a controller class (a "
                              f"class of module '{module}' with update(reference_um, "
                              "measured_um) -> command)")
    return klass


def _is_controller_class(klass, mod) -> bool:
    """A class defined in ``mod`` whose ``update`` takes two positional arguments."""
    import inspect

    if not inspect.isclass(klass) or getattr(klass, "__module__", None) != mod.__name__:
        return False
    update = getattr(klass, "update", None)
    if not callable(update):
        return False
    try:
        params = list(inspect.signature(update).parameters.values())[1:]  # after self
    except (TypeError, ValueError):
        return False
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    return len(positional) >= 2 and all(p.default is p.empty for p in positional[:2]) and \
        all(p.default is not p.empty or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
            for p in params if p not in positional[:2])


def _build_user(spec: ControllerSpec, kw: dict):
    """A user's controller from its ``--set ctl.KEY=VALUE`` arguments; ``period_s`` and
    ``output_limit`` are passed only when its constructor takes them."""
    import inspect

    name = spec.name
    klass = load_user_controller(spec)
    try:
        params = inspect.signature(klass).parameters
    except (TypeError, ValueError):
        params = {}
    takes_any = any(p.kind is p.VAR_KEYWORD for p in params.values())
    extra = {k: kw.pop(k) for k in ("period_s", "output_limit")}
    for k, v in extra.items():
        if takes_any or k in params:
            kw.setdefault(k, v)
    try:
        ctl = klass(**kw)
    except BaseException as err:  # noqa: BLE001 - the user's constructor
        if interrupts.real(err):
            raise
        raise MicrolatheError(f"--controller {name}: {cls_name(klass)}(**{kw}) failed: "
                              f"{_what(err)}") from None
    return UserLaw(ctl, name)


def cls_name(klass) -> str:
    return getattr(klass, "__name__", str(klass))


def _what(err: BaseException) -> str:
    """``Type: message`` of what user code raised; an exit or an interrupt it raised itself
    says so (it may not end the command: it is this controller's error)."""
    text = " ".join(str(err).split())[:200]
    if interrupts.stops(err):
        return (f"{type(err).__name__}({text}) raised by the controller's own code, which may "
                "not exit or interrupt the run")
    return f"{type(err).__name__}: {text}"


class UserLaw:
    """A user's controller as the servo loop runs it: its ``update`` and ``reset`` (optional:
    a law without state has none) called as they are, but a ``SystemExit``,
    ``KeyboardInterrupt`` (short of a real Ctrl-C) or a failing ``reset`` is one error naming
    the controller, never the end of the command. Its other attributes and its ``repr`` are
    the user's object's."""

    def __init__(self, law, name: str) -> None:
        self.law, self.name = law, name
        self.controller_name = type(law).__name__

    def update(self, reference_um: float, measured_um: float) -> float:
        try:
            return self.law.update(reference_um, measured_um)
        except Exception:  # the loop names it, with the axis and the time
            raise
        except BaseException as err:
            if interrupts.real(err):
                raise
            raise MicrolatheError(f"--controller {self.name}: update() failed: "
                                  f"{_what(err)}") from None

    def reset(self) -> None:
        reset = getattr(self.law, "reset", None)
        if reset is None:
            return  # a controller without state to reset
        try:
            if not callable(reset):
                raise TypeError(f"its reset is a {type(reset).__name__}, not a method")
            reset()
        except BaseException as err:  # noqa: BLE001 - the user's reset
            if interrupts.real(err):
                raise
            raise MicrolatheError(f"--controller {self.name}: reset() failed: "
                                  f"{_what(err)}") from None

    def __getattr__(self, attr: str):
        if attr == "law":  # (unpickling: not set yet)
            raise AttributeError(attr)
        return getattr(self.law, attr)

    def __repr__(self) -> str:
        return repr(self.law)
STEADY_WINDOW_S = 0.5


@dataclass
class Experiment:
    """What :func:`run_trajectory` returns: the run's arrays and its metrics."""

    trajectory: str
    controller: str
    axes: tuple[str, ...]
    result: RunResult
    metrics: dict
    warnings: list[str] = field(default_factory=list)
    controller_repr: dict[str, str] = field(default_factory=dict)
    machine: Machine | None = field(default=None, repr=False, compare=False)


def identify_drives(spec: ControllerSpec, machine: Machine, config: RunConfig,
                    axes, feedforward: Mapping[str, object] | None = None) -> dict:
    """The drive models a controller needs before it can be built: for a hysteresis-
    compensated one (``pi_hc``, ``rm_hc``) and a feedforward (``pi_ff``, ``rm_ff``, unless its
    ``feedforward`` settings say ``drive_curve=False``), each axis's per-cycle curve
    identified on ``machine`` with ``config``'s servo settings
    (:func:`~microlathe_sim.experiments.drive_curve.identify_drive`, a ladder of open-loop
    runs); none for the others. Identify once and hand the result to every run on the same
    machine and settings (``drives=``)."""
    spec = controller_spec.parse(spec)
    if not spec.needs_drive_curve or (not spec.hysteresis_compensated and
                                      not (feedforward or {}).get("drive_curve", True)):
        return {}
    from microlathe_sim.experiments.drive_curve import identify_drive

    return {a: identify_drive(machine, a, config) for a in axes}


def make_controller(name, machine: Machine, config: RunConfig,
                    kwargs: Mapping[str, object] | None = None, *,
                    learning: Mapping[str, object] | None = None,
                    reference_period_s: float | None = None,
                    observer: Mapping[str, object] | None = None, axis: str = "x",
                    drive=None, feedforward: Mapping[str, object] | None = None):
    """Build the controller ``name`` (a name or a :class:`ControllerSpec`) with its keyword
    arguments: its base, then each wrapper around it: learning (``ilc``: the
    IterativeLearning arguments ``learning``, over the reference's period
    ``reference_period_s``), a disturbance observer (``dob``: ``observer``), the hysteresis
    compensation (``hc``: ``drive``, the axis's identified drive model, see
    :func:`identify_drives`; identified here when not given), the feedforward with preview
    (``ff``: ``feedforward``, the ``ff.*`` settings; the same drive model for its velocity
    term). Cross-coupling (``ccc``) joins two axes' controllers: :func:`couple`.

    Unless given, ``period_s`` is the run's servo period and ``output_limit`` the drive's
    saturation command (the full step), as a servo's command range would be.
    """
    spec = controller_spec.parse(name, "controller")
    if spec.learns and reference_period_s is None:
        raise MicrolatheError(f"--controller {spec.name} learns over the periods of a periodic "
                              "reference: use it with --trajectory sine or circle")
    ctl = _make_base(spec, machine, config, kwargs, axis)
    for wrapper in spec.wrappers:
        try:
            if wrapper == "hc":
                from controllers.hysteresis import HysteresisCompensation

                if drive is None:
                    drive = identify_drives(spec, machine, config, (axis,))[axis]
                ctl = HysteresisCompensation(ctl, drive)
            elif wrapper == "dob":
                ctl = DisturbanceObserver(ctl, period_s=config.servo_period_s,
                                          **(observer or {}))
            elif wrapper == "ff":
                ctl = _feedforward(ctl, spec, machine, config, axis, drive, feedforward)
            elif wrapper == "ccc":
                continue  # joins the axes: couple()
            elif wrapper == "ilc":
                ctl = IterativeLearning(ctl, reference_period_s,
                                        servo_period_s=config.servo_period_s,
                                        **(learning or {}))
            else:  # r1 needs the cut's predicted forces: experiments.cutting puts it on
                raise MicrolatheError(f"controller {spec.name}: the {wrapper} wrapper is "
                                      "built by the cut (microlathe machine)")
        except ValueError as err:
            raise MicrolatheError(f"{spec.name}: {err}") from None
    return ctl


def _feedforward(ctl, spec: ControllerSpec, machine: Machine, config: RunConfig, axis: str,
                 drive, kwargs):
    """``ctl`` with the feedforward of :mod:`controllers.feedforward` around it: the eq. 10
    model of the ``ff.*`` settings (default the paper's), the drive's identified curve for the
    velocity term unless ``ff.drive_curve=false``, the preview default from the run's latency."""
    from controllers.feedforward import Eq10, Feedforward

    kw = dict(kwargs or {})
    model = Eq10(kw.pop("alpha1", Eq10.alpha1), kw.pop("alpha2", Eq10.alpha2))
    if kw.pop("drive_curve", True):
        if drive is None:
            drive = identify_drives(spec, machine, config, (axis,))[axis]
    else:
        drive = None
    return Feedforward(ctl, model, kw.pop("preview_s", None), drive=drive,
                       period_s=config.servo_period_s,
                       latency_s=config.resolve(machine).command_latency_s,
                       cycle_s=machine.cycle_period_s,
                       output_limit=full_stroke_command(machine, config, axis), **kw)


def couple(spec, controllers: dict, kwargs: Mapping[str, object] | None = None) -> dict:
    """The axes' controllers joined by cross-coupled contour control when ``spec`` asks for
    it (``ccc_pi``: :class:`controllers.contouring.CrossCoupled` with the ``ccc.*`` settings);
    else ``controllers`` as they are."""
    spec = controller_spec.parse(spec, "controller")
    if not spec.two_axis:
        return controllers
    from controllers.contouring import CrossCoupled

    if len(controllers) != 2:
        raise MicrolatheError(f"--controller {spec.name} couples the two axes of a path: use "
                              "it with --trajectory circle or a part program")
    try:
        return CrossCoupled(controllers, **dict(kwargs or {})).controllers
    except ValueError as err:
        raise MicrolatheError(f"{spec.name}: {err}") from None


def _make_base(spec: ControllerSpec, machine: Machine, config: RunConfig, kwargs,
               axis: str = "x") -> object:
    """The innermost controller of ``spec``, from its family's keyword arguments."""
    kw = dict(kwargs or {})
    kw.setdefault("period_s", config.servo_period_s)
    kw.setdefault("output_limit", full_stroke_command(machine, config, axis))
    if spec.user:
        return _build_user(spec, kw)
    if spec.base == "none":
        return OpenLoop(command=0.0)
    if spec.base == "pi_adaptive":
        fixed = sorted({"kp", "ki"} & set(kw))
        if fixed:
            raise MicrolatheError(f"pi_adaptive designs kp and ki from its estimates: "
                                  f"{', '.join('pi.' + k for k in fixed)} does not apply")
    module, _, cls = controller_spec.BASES[spec.base].factory.partition(":")
    klass = getattr(importlib.import_module(module), cls)
    try:
        return klass(**kw)
    except ValueError as err:
        raise MicrolatheError(f"{spec.name}: {err}") from None


def run_trajectory(trajectory: str, controller, *, axis: str = "x",
                   duration_s: float | None = None, drives=None,
                   settings: Settings | Mapping[str, object] | None = None,
                   machine: Machine | None = None, model_path=None,
                   config_overrides: Mapping[str, object] | None = None,
                   axis_kwargs: Mapping[str, Mapping[str, object]] | None = None) -> Experiment:
    """Run one of the paper's trajectories with a controller on the simulated machine.

    Args:
        trajectory: "linear", "sine", "step" or "circle" (the circle servoes both axes).
        controller: a name ("pi", "rm", "rm_dob", ..., or a user's "module:Name") or its
            :class:`~microlathe_sim.controller_spec.ControllerSpec`.
        axis: the servoed axis of a single-axis trajectory.
        duration_s: simulated seconds; default the trajectory's own.
        settings: the run's :class:`~microlathe_sim.settings.Settings` (parsed once at the
            edge), or a mapping of registry names to values.
        machine: a machine to reuse (compiled with the settings' machine parameters); else it
            is loaded from ``model_path`` (default: the shipped model) with them.
        config_overrides: further RunConfig fields (seed, trace_window_s, ...), over the
            settings' own.
        axis_kwargs: per-axis controller keyword arguments, over those from ``settings`` (e.g.
            gains designed from each axis's identified model).
        drives: the identified drive models of a hysteresis-compensated controller (from
            :func:`identify_drives`; identified on ``machine`` when not given).
    """
    p = _prepare(trajectory, controller, axis=axis, duration_s=duration_s, settings=settings,
                 machine=machine, model_path=model_path, config_overrides=config_overrides,
                 axis_kwargs=axis_kwargs, drives=drives)
    return p.finish(p.loop.run(p.controllers, references=p.references))


def _prepare(trajectory: str, controller, *, axis: str = "x", duration_s=None,
             settings=None, machine=None, model_path=None, config_overrides=None,
             axis_kwargs=None, drives=None) -> _Prepared:
    """:func:`run_trajectory` up to its run: the loop, controllers and references
    (``drives``: the identified drive models of a hysteresis-compensated controller, see
    :func:`identify_drives`; identified here when not given)."""
    if trajectory not in TRAJECTORIES:
        raise MicrolatheError(f"unknown trajectory '{trajectory}' "
                              f"(choose from {', '.join(TRAJECTORIES)})")
    spec = check_controller_name(controller, "controller")
    if axis not in AXES:
        raise MicrolatheError(f"unknown axis '{axis}' (axes: {', '.join(AXES)})")
    traj = TRAJECTORIES[trajectory]
    settings = as_settings(settings).with_run(**(config_overrides or {}))
    machine = settings.load_machine(model_path, machine)
    config = settings.run_config(
        machine, duration_s if duration_s is not None else traj.default_duration_s)
    axes = AXES if traj.two_axis else (axis,)
    if spec.two_axis and not traj.two_axis:
        raise MicrolatheError(f"--controller {spec.name} couples the two axes of a path: use "
                              "it with --trajectory circle or a part program")
    if drives is None:
        drives = identify_drives(spec, machine, config, axes,
                                 settings.controller_kwargs("ff"))
    ctl_kwargs = settings.controller_kwargs(spec)
    controllers = {}
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        for a in axes:
            kw = dict(ctl_kwargs)
            kw.update((axis_kwargs or {}).get(a, {}))
            controllers[a] = make_controller(spec, machine, config, kw,
                                             learning=settings.controller_kwargs("ilc"),
                                             reference_period_s=traj.period_s,
                                             observer=settings.controller_kwargs("dob"),
                                             axis=a, drive=drives.get(a),
                                             feedforward=settings.controller_kwargs("ff"))
        controllers = couple(spec, controllers, settings.controller_kwargs("ccc"))
    caught = sorted({str(x.message) for x in w})
    refs = traj.references(axis)
    return _Prepared(trajectory, spec.name, axes, machine, ServoLoop(machine, config),
                     controllers, refs, caught)


@dataclass
class _Prepared:
    """A trajectory run ready to go: its loop, controllers and references."""

    trajectory: str
    controller: str
    axes: tuple
    machine: Machine
    loop: ServoLoop
    controllers: dict
    references: dict
    warnings: list

    def finish(self, result: RunResult) -> Experiment:
        return Experiment(trajectory=self.trajectory, controller=self.controller, axes=self.axes,
                          result=result, metrics=metrics(result, self.trajectory, self.axes),
                          warnings=self.warnings,
                          controller_repr={a: repr(c) for a, c in self.controllers.items()},
                          machine=self.machine)


def run_trajectories(jobs, *, nthread: int = 1,
                     raise_errors: bool = False) -> list[Experiment | Exception]:
    """Many :func:`run_trajectory` runs at once, their physics stepped together by one
    ``mujoco.batch.Batch`` (:class:`~microlathe_sim.servo.BatchRun`): each job is a dict of
    run_trajectory's arguments (``trajectory``, ``controller`` and the keywords), each with its
    own ``machine`` or ``settings``. Returns, per job, its experiment or the error it raised
    (a failed job does not stop the others; with ``raise_errors`` the first error is raised
    once all have run, as a single run would raise it). Jobs whose models differ in size
    (pre-sliding on and off) are stepped in one batch each."""
    from microlathe_sim.servo import run_batches

    out: list[Experiment | Exception | None] = [None] * len(jobs)
    prepared = {}
    for i, job in enumerate(jobs):
        job = dict(job)
        try:
            prepared[i] = _prepare(job.pop("trajectory"), job.pop("controller"), **job)
        except Exception as err:  # noqa: BLE001 - this job failed, the others go on
            out[i] = err
    ready = list(prepared.values())
    results = run_batches([p.loop for p in ready], [p.controllers for p in ready],
                          [p.references for p in ready], nthread=nthread)
    for i, p, res in zip(prepared, ready, results, strict=True):
        out[i] = res if isinstance(res, Exception) else p.finish(res)
    if raise_errors:
        for res in out:
            if isinstance(res, Exception):
                raise res
    return out  # type: ignore[return-value]


def axis_metrics(result: RunResult, axis: str, trajectory: str) -> dict[str, float]:
    """Following-error metrics of one axis, on the true position (and the encoder's)."""
    tr = result.axes[axis]
    e, em = tr.error_um, tr.measured_error_um
    out = {
        "max_abs_error_um": float(np.max(np.abs(e))),
        "rms_error_um": float(np.sqrt(np.mean(e ** 2))),
        "final_error_um": float(e[-1]),
        "measured_max_abs_error_um": float(np.max(np.abs(em))),
        "measured_rms_error_um": float(np.sqrt(np.mean(em ** 2))),
        "measured_final_error_um": float(em[-1]),
    }
    t = result.time_s
    late = t >= t[-1] - STEADY_WINDOW_S + 1e-12
    out["steady_state_error_um"] = float(np.mean(e[late]))
    out["steady_state_max_abs_error_um"] = float(np.max(np.abs(e[late])))
    out["oscillation_pp_um"] = float(np.ptp(tr.true_um[late]))
    if trajectory == "step":
        target = float(tr.reference_um[-1])
        out["overshoot_um"] = float(max(0.0, np.sign(target) * (tr.true_um - target).max()))
        out["overshoot_pct"] = 100.0 * out["overshoot_um"] / abs(target) if target else 0.0
    # tracking error once the reference is under way (after the first 0.1 s)
    settled = t >= min(START_S, t[-1])
    out["tracking_max_abs_error_um"] = float(np.max(np.abs(e[settled])))
    out["tracking_max_abs_error_time_s"] = float(t[settled][np.argmax(np.abs(e[settled]))])
    traj = TRAJECTORIES.get(trajectory)
    if traj is not None and traj.ramps:
        out.update(ramp_metrics(traj, t, e, em, result.meta.get("encoder_count_um")))
    return out


def ramp_metrics(traj, t, error_um, measured_error_um, count_um=None) -> dict[str, float]:
    """The paper's way of reading its figures: the largest error along the ramps (after 0.1 s,
    +-0.1 s around each reversal left out) and at the reversals (inside those windows), on the
    true position and the encoder's (also in encoder counts when ``count_um`` is known)."""
    ramp, rev = ramp_and_reversal_masks(traj, t)
    out = {}
    for prefix, e in (("", np.asarray(error_um)), ("measured_", np.asarray(measured_error_um))):
        if ramp.any():
            out[f"{prefix}ramp_max_abs_error_um"] = float(np.max(np.abs(e[ramp])))
        if rev.any():
            out[f"{prefix}reversal_max_abs_error_um"] = float(np.max(np.abs(e[rev])))
    if count_um:
        for key in [k for k in out if k.startswith("measured_")]:
            out[key.replace("_um", "_counts")] = out[key] / count_um
    return out


def last_period(result: RunResult, period_s: float) -> np.ndarray | None:
    """Mask of the samples of the run's last whole period of the reference (the last
    ``period_s`` seconds), or None when the run is shorter than one period."""
    t = result.time_s
    if t.size < 2 or t[-1] < period_s - 1e-9:
        return None
    return t > t[-1] - period_s + 1e-9


def metrics(result: RunResult, trajectory: str, axes) -> dict:
    out: dict = {"axes": {a: axis_metrics(result, a, trajectory) for a in axes}}
    traj = TRAJECTORIES.get(trajectory)
    last = last_period(result, traj.period_s) if traj and traj.period_s else None
    if last is not None:  # periodic references: what learning leaves, measured after it
        for a in axes:
            e = result.axes[a].error_um[last]
            out["axes"][a]["last_period_rms_error_um"] = float(np.sqrt(np.mean(e ** 2)))
            out["axes"][a]["last_period_max_abs_error_um"] = float(np.max(np.abs(e)))
    if trajectory == "circle":
        r = radial_error_um(result.axes["x"].true_um, result.axes["z"].true_um)
        rm_ = radial_error_um(result.axes["x"].measured_um, result.axes["z"].measured_um)
        out["radial_error_max_um"] = float(np.max(np.abs(r)))
        out["radial_error_rms_um"] = float(np.sqrt(np.mean(r ** 2)))
        out["measured_radial_error_max_um"] = float(np.max(np.abs(rm_)))
        out["measured_radial_error_rms_um"] = float(np.sqrt(np.mean(rm_ ** 2)))
        if last is not None:
            out["last_period_radial_error_max_um"] = float(np.max(np.abs(r[last])))
    out["sim_s"] = result.sim_s
    out["wall_s"] = result.wall_s
    out["rtf"] = result.rtf
    return out


SPEED_RUN_CYCLES = (10, 40)
"""The open-loop run that measures a slide's speed: the full command for 40 drive cycles, the
speed over the last 30 (the first ten carry the start's transient; the steady speed is within
0.1 um/s of a 1 s run's)."""

_LIMITS: dict = {}


def axis_speed_um_s(machine: Machine, axis: str, config: RunConfig | None = None) -> float:
    """The speed ``axis``'s drive makes at the full command, steady, open loop [um/s] (what
    ``microlathe feed --axis`` measures, without the start's transient)."""
    skip, cycles = SPEED_RUN_CYCLES
    base = config or RunConfig()
    period = base.servo_period_s
    cfg = dataclasses.replace(base, duration_s=cycles * period, trace_window_s=None)
    u = full_stroke_command(machine, cfg, axis)
    true = ServoLoop(machine, cfg).run({axis: OpenLoop(command=u)}).axes[axis].true_um
    return float((true[-1] - true[skip]) / ((true.size - 1 - skip) * period))


def machine_limits(machine: Machine, config: RunConfig | None = None) -> nc.MachineLimits:
    """What the NC interpreter and planner may ask of ``machine`` (under ``config``'s drive
    settings), built once per machine: each slide's travel (the slide joints' range), its top
    speed (:func:`axis_speed_um_s`, to the um/s below) and acceleration (that speed in one
    servo period: the drive changes its move per cycle by up to the full move from one cycle
    to the next), the programmed feeds' clamp (the slower slide's speed), the command pulse
    (the model's ``command_pulse_m``), the spindle's rated speed (the motor's no-load speed
    at its nominal voltage, to the rpm)."""
    cfg = config or RunConfig()
    key = (machine.xml, repr(machine.params), repr(dataclasses.replace(cfg, duration_s=1.0,
                                                                      trace_window_s=None)))
    if key in _LIMITS:
        return _LIMITS[key]
    d = machine.design

    def um(metres: float) -> float:  # to the picometre: 1e-7 m is 0.1 um, not 0.0999...
        return round(metres * 1e6, 6)

    speeds = tuple(float(math.floor(axis_speed_um_s(machine, a, cfg))) for a in AXES)
    accel = tuple(v / cfg.servo_period_s for v in speeds)
    limits = nc.MachineLimits(travel_um=um(machine.travel_m), feed_limit_um_s=min(speeds),
                              spindle_max_rpm=float(round(machine.spindle_rated_rpm)),
                              pulse_um=um(d.command_pulse_m), axis_feed_um_s=speeds,
                              axis_accel_um_s2=accel)
    _LIMITS[key] = limits
    return limits


@dataclass
class ProgramSetup:
    """A part program made ready to run: its motion, the machine, config and controllers."""

    program: object
    machine: Machine
    motion: object
    config: RunConfig
    controllers: dict
    settings: Settings
    warnings: list[str]
    limits: nc.MachineLimits | None = None
    """The machine's limits the program was read and planned against (built once)."""


def program_setup(path, controller, *, scale: float = 1.0,
                  settings: Settings | Mapping[str, object] | None = None,
                  machine: Machine | None = None,
                  model_path=None, config_overrides: Mapping[str, object] | None = None,
                  tail_s: float = 0.2, max_duration_s: float = nc.MAX_DURATION_S,
                  nc_options: Mapping[str, object] | None = None) -> ProgramSetup:
    """Load, check and plan a program; build the machine, run config and controllers.
    ``nc_options``: :func:`microlathe_sim.nc.load`'s ``tool_table`` and ``subroutine_path``."""
    settings = as_settings(settings).with_run(**(config_overrides or {}))
    machine = settings.load_machine(model_path, machine)
    limits = machine_limits(machine, settings.run_config(machine, 1.0))
    program = nc.load(path, scale=scale, limits=limits, **(nc_options or {}))
    if not program.segments:
        raise MicrolatheError(f"program {path} has no motion")
    motion = nc.plan(program, settings.run.servo_period_s, tail_s=tail_s,
                     max_duration_s=max_duration_s, limits=limits)
    if motion.per_rev.any():  # room for a spindle slower than programmed
        rpm = np.abs(motion.spindle_rpm)
        turn_s = 60.0 / max(float(rpm[rpm > 0].min()), 1.0) if (rpm > 0).any() else 0.0
        margin = 0.1 * motion.per_rev.sum() * settings.run.servo_period_s + \
            turn_s * len(motion.sync_starts_s) + 0.05
        motion = nc.plan(program, settings.run.servo_period_s, tail_s=tail_s + margin,
                         max_duration_s=max_duration_s + margin, limits=limits)
    config = settings.run_config(machine, motion.time_s[-1])
    spec = controller_spec.parse(controller)
    drives = identify_drives(spec, machine, config, AXES, settings.controller_kwargs("ff"))
    ctl_kwargs = settings.controller_kwargs(spec)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        controllers = {a: make_controller(spec, machine, config, ctl_kwargs,
                                          learning=settings.controller_kwargs("ilc"),
                                          observer=settings.controller_kwargs("dob"),
                                          axis=a, drive=drives.get(a),
                                          feedforward=settings.controller_kwargs("ff"))
                       for a in AXES}
        controllers = couple(spec, controllers, settings.controller_kwargs("ccc"))
    caught = sorted({str(x.message) for x in w}) + program.warnings
    return ProgramSetup(program, machine, motion, config, controllers, settings, caught,
                        limits)


def spindle_follower(motion, config, volts, limits=None):
    """A :class:`~microlathe_sim.nc.planner.SpindleFollower` for a program with moves fed per
    revolution or synchronised to the spindle (None without: its reference is the plan's)."""
    if not motion.per_rev.any():  # (synchronised moves are per revolution too)
        return None
    return SpindleFollower(motion, config.servo_period_s, volts, limits=limits)


def run_program(path, controller, *, scale: float = 1.0,
                settings: Settings | Mapping[str, object] | None = None,
                machine: Machine | None = None,
                model_path=None, config_overrides: Mapping[str, object] | None = None,
                tail_s: float = 0.2,
                max_duration_s: float = nc.MAX_DURATION_S,
                nc_options: Mapping[str, object] | None = None) -> Experiment:
    """Run an NC part program (both axes and the spindle) with ``controller``.

    The reference of each axis is the program's pulse train (whole 0.1 um pulses), sampled at
    the servo period; the run lasts the program's duration plus ``tail_s`` to settle. Metrics add
    ``contour_error_max_um`` / ``contour_error_rms_um`` (distance of the true tool path from the
    programmed path) and ``program_duration_s``.
    """
    setup = program_setup(path, controller, scale=scale, settings=settings, machine=machine,
                          model_path=model_path, config_overrides=config_overrides,
                          tail_s=tail_s, max_duration_s=max_duration_s, nc_options=nc_options)
    program, machine, motion, config, controllers = (
        setup.program, setup.machine, setup.motion, setup.config, setup.controllers)
    caught = setup.warnings
    volts = machine.spindle_voltage_for(motion.spindle_rpm)
    result = ServoLoop(machine, config).run(
        controllers, references={"x": motion.x_ref_um, "z": motion.z_ref_um},
        spindle_voltage_v=volts,
        reference_warp=spindle_follower(motion, config, volts, setup.limits))
    m = metrics(result, "program", AXES)
    ce = nc.contour_error_um(program, result.axes["x"].true_um, result.axes["z"].true_um)
    m["contour_error_max_um"] = float(np.max(ce))
    m["contour_error_rms_um"] = float(np.sqrt(np.mean(ce ** 2)))
    m["program_duration_s"] = motion.duration_s
    m["pulses"] = {"x": int(np.abs(motion.pulses_x).sum()), "z": int(np.abs(motion.pulses_z).sum())}
    ex = Experiment(trajectory=str(path), controller=controller_spec.parse(controller).name,
                    axes=AXES, result=result,
                    metrics=m, warnings=caught,
                    controller_repr={a: repr(c) for a, c in controllers.items()},
                    machine=machine)
    ex.program = program
    ex.motion = motion
    return ex
