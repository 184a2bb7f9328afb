"""Replaying an encoder log on the simulator: the log's commands ``u`` fed open loop, one per
servo tick, to a machine built with candidate registry values, and the simulated encoder
positions that come back; many such rollouts at once on the studies' process pool.

This is the one module of the fit that imports the log reader (:mod:`microlathe_sim.logs`);
:func:`log_from_run` turns a simulated run into the log a machine would have written and
:func:`write_csv` writes it in the trace's CSV form (``docs/data.md``), which ``read_log`` reads.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from microlathe_sim.errors import MicrolatheError
from microlathe_sim.files import replace_text
from microlathe_sim.logs import Log, LogAxis, read_log

AXES = ("x", "z")

__all__ = ["Log", "LogAxis", "Replay", "ReplayController", "log_from_run", "read_log",
           "rollout", "rollouts", "write_csv"]


class ReplayController:
    """The logged command of each servo tick, in order (the servo loop's Controller)."""

    def __init__(self, command: np.ndarray) -> None:
        self.command = np.asarray(command, dtype=float)
        self.k = 0

    def reset(self) -> None:
        self.k = 0

    def update(self, reference_um: float, measured_um: float) -> float:
        u = self.command[self.k] if self.k < self.command.size else 0.0
        self.k += 1
        return float(u)


@dataclass(frozen=True)
class Replay:
    """What a rollout needs of one log, in plain arrays (sent to worker processes).

    Attributes:
        name: the log's label (its file name).
        period_s: its servo period [s].
        commands: axis -> logged command per tick (open-loop replay), or
        references: axis -> logged reference [um], replayed through ``controller`` (when the
            log has no commands).
        controller: the log's controller name from its metadata (references only).
        measured_um: axis -> logged encoder position, from 0 at the first sample [um].
    """

    name: str
    period_s: float
    measured_um: Mapping[str, np.ndarray]
    commands: Mapping[str, np.ndarray]
    references: Mapping[str, np.ndarray]
    controller: str | None = None

    @property
    def n(self) -> int:
        return len(next(iter(self.measured_um.values())))

    @property
    def duration_s(self) -> float:
        return (self.n - 1) * self.period_s

    @classmethod
    def of(cls, log: Log, name: str | None = None) -> Replay:
        """The axes of ``log`` that moved, with commands (or references and a controller)."""
        name = name or log.path or "log"
        measured, commands, references = {}, {}, {}
        for a, ax in log.axes.items():
            enc = np.asarray(ax.encoder_um, dtype=float)
            if enc.size < 3 or not np.all(np.isfinite(enc)):
                raise MicrolatheError(f"{name}: axis {a}'s encoder_um has fewer than 3 finite "
                                      "samples")
            if ax.command is not None and np.any(np.asarray(ax.command) != 0):
                commands[a] = np.asarray(ax.command, dtype=float)
            elif ax.reference_um is not None and np.ptp(ax.reference_um) > 0:
                references[a] = np.asarray(ax.reference_um, dtype=float)
            else:
                continue
            measured[a] = enc - enc[0]
        if not measured:
            raise MicrolatheError(f"{name}: no axis with commands (or references) to replay")
        controller = log.meta.get("controller") if references else None
        if references and not controller:
            raise MicrolatheError(f"{name}: axis {', '.join(references)} has no commands, and "
                                  "the metadata names no controller to replay its references")
        return cls(name, float(log.servo_period_s), measured, commands, references, controller)


def _prepare(model: str | None, values: Mapping[str, float], replay: Replay):
    """The servo loop, controllers and references of one rollout (not yet run)."""
    from microlathe_sim.servo import ServoLoop
    from microlathe_sim.settings import Settings

    values = dict(values)
    settings = Settings.from_values(values, where="fit: ")
    machine = settings.load_machine(model)
    if "drive.command_latency_s" in values:  # whole timesteps (the loop's rule)
        dt = machine.timestep_s
        lat = round(float(values["drive.command_latency_s"]) / dt) * dt
        settings = settings.with_run(command_latency_s=min(lat, machine.cycle_period_s - dt))
    cfg = settings.run_config(machine, replay.duration_s)
    cfg = dataclasses.replace(cfg, servo_period_s=replay.period_s, encoder_noise_um=0.0)
    controllers = {a: ReplayController(u) for a, u in replay.commands.items()}
    references = {}
    if replay.references:
        from microlathe_sim.experiments.closed_loop import make_controller

        for a, r in replay.references.items():
            controllers[a] = make_controller(replay.controller, machine, cfg, axis=a)
            references[a] = r
    return ServoLoop(machine, cfg), controllers, references


def _positions(result, replay: Replay) -> dict:
    return {a: result.axes[a].true_um - result.axes[a].true_um[0] for a in replay.measured_um}


def rollout(model: str | None, values: Mapping[str, float], replay: Replay) -> dict:
    """Simulate ``replay`` on the machine with registry ``values``: axis -> simulated
    position [um] at each logged sample (the slide's true position: the log's encoder holds
    the quantisation that the residual's statistics account for)."""
    loop, controllers, references = _prepare(model, values, replay)
    return _positions(loop.run(controllers, references), replay)


def rollout_many(jobs: Sequence[tuple]) -> list:
    """:func:`rollout` of each ``(model, values, replay)`` of ``jobs``, their physics stepped
    together on one ``mujoco.batch.Batch`` (:class:`~microlathe_sim.servo.BatchRun`; models
    of different sizes, pre-sliding on and off, in one batch each): per job its positions or
    the :class:`MicrolatheError` it raised (the others go on). A batch steps each run exactly
    as a single run does (``tests/test_fit.py`` compares them array for array)."""
    from microlathe_sim.servo import run_batches

    out: list = [None] * len(jobs)
    prepared = {}
    for i, (model, values, replay) in enumerate(jobs):
        try:
            prepared[i] = _prepare(model, values, replay)
        except MicrolatheError as err:
            out[i] = err
    ready = list(prepared.values())  # (loop, controllers, references) each
    results = run_batches([r[0] for r in ready], [r[1] for r in ready], [r[2] for r in ready])
    for i, res in zip(prepared, results, strict=True):
        if isinstance(res, Exception) and not isinstance(res, MicrolatheError):
            raise res  # a bug, not a candidate the machine refuses: as a single run would
        out[i] = res if isinstance(res, Exception) else _positions(res, jobs[i][2])
    return out


def rollouts(pool, model: str | None, jobs: Sequence[tuple[dict, Replay]]) -> list[dict]:
    """Every ``(values, replay)`` of ``jobs`` simulated on ``pool``
    (:class:`~microlathe_sim.experiments.parallel.TaskPool`), in order, a few to a worker
    call stepped together (:func:`rollout_many`)."""
    got = pool.run_batched(rollout_many,
                           [(str(i), (model, v, r)) for i, (v, r) in enumerate(jobs)])
    out = []
    for i in range(len(jobs)):
        res = got[str(i)]
        if isinstance(res, Exception):
            raise res
        out.append(res)
    return out


def nominal_values(model: str | None = None) -> dict[str, float]:
    """The model's own value of every fittable registry name (and the fine threshold): the
    fit's default start."""
    from microlathe_sim.machine import Machine
    from microlathe_sim.machine.drive import full_move_m

    d = Machine.load(model).design
    return {"drive.command_gain_um": d.drive_command_gain_um,
            "full_move_um": full_move_m(d) * 1e6,  # the default (smooth) drive saturates here
            "pzt.stroke_um": d.pzt_stroke_m * 1e6,
            "drive.command_latency_s": d.drive_command_latency_s,
            "drive.fine_threshold_um": d.drive_fine_threshold_um,
            "guide.friction": d.guide_friction, "guide.preload_n": d.guide_preload_n,
            "guide.presliding_um": d.guide_presliding_m * 1e6,
            "pzt.hysteresis_ratio": d.pzt_hysteresis_ratio,
            "pzt.stiffness_n_per_m": d.pzt_stiffness_n_per_m}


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
    """``log`` as CSV in the trace's column names, its metadata as a first
    ``# microlathe: {json}`` line (the trace's CSV form)."""
    cols = {"time_s": log.time_s}
    for a, ax in log.axes.items():
        for name, arr in (("command", ax.command), ("encoder_um", ax.encoder_um),
                          ("reference_um", ax.reference_um), ("mode", ax.mode)):
            if arr is not None:
                cols[f"{a}_{name}"] = arr
    lines = ["# microlathe: " + json.dumps(log.meta, sort_keys=True), ",".join(cols)]
    arr = np.column_stack(list(cols.values()))
    lines += [",".join(repr(float(v)) for v in row) for row in arr]
    replace_text(path, "\n".join(lines) + "\n")
