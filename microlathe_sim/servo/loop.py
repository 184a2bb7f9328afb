"""The servo loop: every servo period read the encoders, call the controllers, drive the PZTs.

:meth:`ServoLoop.step` is one servo period: sample the encoders, call the controllers, plan the
drive cycle of every axis, and step its four phases, each one native
``mujoco.mj_step(model, data, nstep)`` call with the PZT rates and clamp frictions set at the
phase boundary. :meth:`ServoLoop.run` is ``reset()`` and a loop over ``step()``. No Python runs
inside physics steps, except in the optional physics-rate trace window, which steps one step at
a time to record it. The cutting process and the tracer are strategy objects called between
chunks of steps.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import math
import re
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np

from microlathe_sim.errors import MicrolatheError
from microlathe_sim.machine import AXES, Machine
from microlathe_sim.machine.drive import (
    IDLE_PLAN,
    PHASES,
    SEQUENCES,
    StepFeedDrive,
    full_move_m,
)
from microlathe_sim.machine.encoder import Encoder
from microlathe_sim.machine.friction import StribeckFriction  # noqa: F401 - servo re-exports it
from microlathe_sim.servo.result import AxisTrace, CycleTrace, RunResult
from microlathe_sim.servo.spindle import SpindleSpeedLoop


class Controller(Protocol):
    """What the servo loop calls: ``update`` returns the command ``u`` (eq. 10 input)."""

    def reset(self) -> None: ...

    def update(self, reference_um: float, measured_um: float) -> float: ...


class Process(Protocol):
    """A process acting on the machine between chunks of physics steps (the cutting process).

    ``chunks_per_phase`` chunks per drive phase; ``before``/``after`` run around each chunk,
    ``end`` once when the run stops.
    """

    chunks_per_phase: int

    def before(self, m: mujoco.MjModel, d: mujoco.MjData) -> None: ...

    def after(self, m: mujoco.MjModel, d: mujoco.MjData) -> None: ...

    def end(self, m: mujoco.MjModel, d: mujoco.MjData) -> None: ...


Reference = Callable[[np.ndarray], np.ndarray] | np.ndarray | float
_COLLECTED: contextvars.ContextVar[list | None] = contextvars.ContextVar("collected",
                                                                         default=None)


@contextlib.contextmanager
def collect_results() -> Iterator[list[RunResult]]:
    """Collect every :class:`RunResult` a :class:`ServoLoop` returns inside the ``with``
    block, in order (e.g. the ladder of runs an experiment makes, to trace them all)."""
    runs: list[RunResult] = []
    token = _COLLECTED.set(runs)
    try:
        yield runs
    finally:
        _COLLECTED.reset(token)
_BAD_QACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
FRICTION_MODES = ("native", "stribeck")


@dataclass(frozen=True)
class RunConfig:
    """Settings of one run (physics values live in the model; see ``MachineParams``).

    Attributes:
        duration_s: simulated time [s].
        servo_period_s: servo cycle [s]; a whole number of drive cycles (paper: 5 ms = 1 cycle).
        command_gain_um: commanded move per unit of the servo command u [um], both axes;
            ``None`` = the model's calibrated gains, ``drive_command_gain_um`` (x) and
            ``drive_command_gain_z_um`` (z); :meth:`gain_um` gives an axis's.
        fine_threshold_um: moves below this use the feed PZT alone, clamp engaged [um];
            ``None`` = the model's ``drive_fine_threshold_um``.
        hysteresis: feed PZT hysteresis on (the ratio is a model value).
        encoder_noise_um: standard deviation of encoder noise [um].
        seed: seed of the ``numpy.random.Generator`` for the noise.
        spindle_voltage_v: motor voltage [V]; ``None`` = the model's nominal, 0 = spindle off.
        trace_window_s: (start, stop) of the physics-rate trace [s], or ``None``.
        command_latency_s: delay from the encoder sample to the start of the drive cycle that
            executes the command computed from it (computation and transfer of the command
            pulse train) [s]; a whole number of timesteps below one cycle; ``None`` = the
            model's calibrated ``drive_command_latency_s``.
        friction: ``native`` (MuJoCo's friction rows alone, static = kinetic, no Python
            inside the phases) or ``stribeck`` (the high-fidelity mode: before every physics
            step each guide contact's friction is set from its slip velocity v,
            F(v) = F_k (1 + (r - 1) exp(-(v / v_s)^2)), r = ``guide_static_ratio``, v_s the
            Stribeck velocity, so breakaway takes r times the kinetic force).
        spindle_speed_loop: a program's spindle voltages are the feed-forward of a PI on the
            measured speed that holds the programmed speed under the cutting torque
            (:class:`~microlathe_sim.servo.spindle.SpindleSpeedLoop`); off: the voltages
            alone, the motor slowing under load.
        drive_sequence: the drive's step sequence, ``smooth`` (monotone move curve) or
            ``threshold`` (the earlier one); :mod:`microlathe_sim.machine.drive`.
    """

    duration_s: float = 1.0
    servo_period_s: float = 0.005
    command_gain_um: float | None = None
    fine_threshold_um: float | None = None
    hysteresis: bool = True
    encoder_noise_um: float = 0.0
    seed: int = 0
    spindle_voltage_v: float | None = None
    trace_window_s: tuple[float, float] | None = None
    command_latency_s: float | None = None
    friction: str = "native"
    spindle_speed_loop: bool = True
    drive_sequence: str = "smooth"
    command_gain_z_um: float | None = None

    def __post_init__(self) -> None:
        checks = {
            "duration_s": self.duration_s > 0,
            "servo_period_s": self.servo_period_s > 0,
            "command_gain_um": self.command_gain_um is None or self.command_gain_um > 0,
            "command_gain_z_um": self.command_gain_z_um is None or self.command_gain_z_um > 0,
            "fine_threshold_um": self.fine_threshold_um is None or self.fine_threshold_um >= 0,
            "encoder_noise_um": self.encoder_noise_um >= 0,
            "command_latency_s": self.command_latency_s is None or self.command_latency_s >= 0,
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if not (ok and (value is None or math.isfinite(value))):
                raise MicrolatheError(f"run setting {name} is out of range: {value!r}")
        if self.friction not in FRICTION_MODES:
            raise MicrolatheError(f"run setting friction must be one of "
                                  f"{', '.join(FRICTION_MODES)}, got {self.friction!r}")
        if self.drive_sequence not in SEQUENCES:
            raise MicrolatheError(f"run setting drive_sequence must be one of "
                                  f"{', '.join(SEQUENCES)}, got {self.drive_sequence!r}")
        if self.spindle_voltage_v is not None and not self.spindle_voltage_v >= 0:
            raise MicrolatheError(
                f"run setting spindle_voltage_v must be >= 0, got {self.spindle_voltage_v!r}")


    def gain_um(self, axis: str) -> float:
        """``axis``'s commanded move per unit of u [um] (on a resolved config)."""
        gain = self.command_gain_z_um if axis == "z" else self.command_gain_um
        if gain is None:
            raise ValueError("gain_um needs a resolved RunConfig (RunConfig.resolve)")
        return gain

    def resolve(self, machine: Machine) -> RunConfig:
        """A copy with every ``None`` drive setting taken from the machine's model."""
        d = machine.design
        given = self.command_gain_um is not None
        return dataclasses.replace(
            self,
            command_gain_um=self.command_gain_um if given else d.drive_command_gain_um,
            command_gain_z_um=(self.command_gain_z_um if self.command_gain_z_um is not None
                               else self.command_gain_um if given
                               else d.drive_command_gain_z_um),
            fine_threshold_um=d.drive_fine_threshold_um if self.fine_threshold_um is None
            else self.fine_threshold_um,
            command_latency_s=d.drive_command_latency_s if self.command_latency_s is None
            else self.command_latency_s)


def full_stroke_command(machine: Machine, config: RunConfig | None = None,
                        axis: str = "x") -> float:
    """The command |u| at which ``axis``'s drive saturates (a full step)."""
    cfg = (config or RunConfig()).resolve(machine)
    return (full_move_m(machine.design, cfg.drive_sequence, cfg.hysteresis) * 1e6
            / cfg.gain_um(axis))


class ServoLoop:
    """Runs controllers against the simulated machine.

    Args:
        machine: the compiled machine (its model is used as is; not modified except the clamp
            joints' frictionloss, which the cycle switches and restores after the run).
        config: run settings.
    """

    def __init__(self, machine: Machine, config: RunConfig | None = None) -> None:
        self.machine = machine
        self.config = (config or RunConfig()).resolve(machine)
        cycle = machine.cycle_period_s
        ratio = self.config.servo_period_s / cycle
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise MicrolatheError(
                f"servo_period_s={self.config.servo_period_s:g} must be a whole number of "
                f"drive cycles ({cycle:g} s)")
        self.cycles_per_tick = int(round(ratio))
        self.n_ticks = int(round(self.config.duration_s / self.config.servo_period_s))
        if self.n_ticks < 1:
            raise MicrolatheError(
                f"duration_s={self.config.duration_s:g} is shorter than one servo period")
        self._cycle_steps = PHASES * machine.steps_per_phase
        lat = int(round(self.config.command_latency_s / machine.timestep_s))
        if (abs(lat * machine.timestep_s - self.config.command_latency_s) > 1e-9
                or not 0 <= lat < self._cycle_steps):
            raise MicrolatheError(
                f"command_latency_s={self.config.command_latency_s:g} must be a whole number of "
                f"timesteps (timestep_s={machine.timestep_s:g}) in [0, {cycle:g}) s: set "
                "drive.command_latency_s, or a timestep that divides it")
        self._latency_steps = lat
        self._clamp_friction = (machine.design.clamp_engaged_friction_n,
                                machine.design.clamp_released_friction_n)
        self.k = 0
        self._open = False

    # -- the step API ---------------------------------------------------------------------------
    def reset(self, controllers: Mapping[str, Controller],
              references: Mapping[str, Reference] | None = None, *,
              data: mujoco.MjData | None = None, spindle_voltage_v: np.ndarray | None = None,
              process: Process | None = None, reference_warp=None) -> None:
        """Start a run: the machine at rest (or ``data``), controllers reset, drives idle.

        Arguments as for :meth:`run`. Then call :meth:`step` once per servo period (or
        :meth:`step_command` with your own commands), and :meth:`result` at the end.
        """
        m, cfg, mach = self.machine.model, self.config, self.machine
        for axis in controllers:
            if axis not in AXES:
                raise MicrolatheError(f"unknown axis '{axis}' (axes: {', '.join(AXES)})")
        references = references or {}
        n = self.n_ticks + 1
        self.time_s = t = np.arange(n) * cfg.servo_period_s
        self._ref = {a: self._reference(references.get(a, 0.0), t, a) for a in AXES}
        d = data if data is not None else mujoco.MjData(m)
        if data is None:
            mujoco.mj_forward(m, d)
        self.data = d
        d.ctrl[mach.spindle_actuator] = (mach.design.spindle_voltage_v
                                         if cfg.spindle_voltage_v is None
                                         else cfg.spindle_voltage_v)
        if spindle_voltage_v is not None:
            spindle_voltage_v = np.asarray(spindle_voltage_v, dtype=float)
            if spindle_voltage_v.shape != t.shape:
                raise MicrolatheError(f"spindle_voltage_v has shape {spindle_voltage_v.shape}, "
                                      f"expected {t.shape}")
        # a warp rewrites the voltages as it goes: on a copy, not the caller's array
        self._volts = (spindle_voltage_v.copy() if reference_warp is not None and
                       spindle_voltage_v is not None else spindle_voltage_v)
        self._spindle_loop = (SpindleSpeedLoop(mach, cfg.servo_period_s)
                              if cfg.spindle_speed_loop and spindle_voltage_v is not None
                              else None)
        self._applied_v = np.zeros(n) if spindle_voltage_v is not None else None
        rng = np.random.default_rng(cfg.seed)
        res_um = mach.design.encoder_resolution_m * 1e6
        self._encoders = {a: Encoder(resolution_um=res_um, noise_um=cfg.encoder_noise_um,
                                     rng=rng) for a in AXES}
        phase_s = mach.cycle_period_s / PHASES
        self._drives = {a: StepFeedDrive(mach.design, phase_s=phase_s,
                                         command_gain_um=cfg.gain_um(a),
                                         fine_threshold_um=cfg.fine_threshold_um,
                                         hysteresis=cfg.hysteresis,
                                         sequence=cfg.drive_sequence) for a in AXES}
        self._ids = {a: mach.axis[a] for a in AXES}
        for a in AXES:
            d.act[self._ids[a].feed_act] = 0.0
        self.controllers = dict(controllers)
        for c in self.controllers.values():
            c.reset()
        self._observers = self._hand_over(references)
        self._rec = {a: {k: np.zeros(n) for k in ("measured", "true", "command", "move")}
                     for a in AXES}
        self._modes = {a: np.zeros(n, dtype=np.int8) for a in AXES}
        self._speed = np.zeros(n)
        self._qpos = np.zeros((n, m.nq))
        self._saved_friction = {a: self._ids[a].clamp_friction.read(m) for a in AXES}
        self._process = process
        self._warp = reference_warp
        self._tracer = _Tracer(mach, cfg) if cfg.trace_window_s else None
        self._stribeck = StribeckFriction(mach) if cfg.friction == "stribeck" else None
        self._previous = {a: IDLE_PLAN for a in AXES}
        self._bad0 = d.warning[_BAD_QACC].number
        self._mujoco_warnings: list[str] = []  # MuJoCo's warnings, folded into our messages
        self.k = 0
        self._wall = 0.0
        self._open = True

    def _hand_over(self, references: Mapping[str, Reference]) -> list:
        """Give each controller, and each controller a wrapper holds as ``base``, what it
        asks for: ``set_reference_ahead(reference_ahead)`` receives its axis's reference as a
        function of time (the trajectory's function, or the sampled reference interpolated,
        held at its ends: an NC plan); an ``observe_axes(measured)`` is returned, to be
        called with every axis's encoder reading before the updates of each sample. A
        controller that has neither is called as before."""
        observers, seen = [], set()
        for a, ctl in self.controllers.items():
            ahead = self._ahead_function(references.get(a, 0.0), a)
            layer, depth = ctl, 0
            while layer is not None and depth < 32:
                hook = getattr(layer, "set_reference_ahead", None)
                if callable(hook):
                    try:
                        hook(ahead)
                    except Exception as err:  # noqa: BLE001 - a (user's) controller: say where
                        raise MicrolatheError(
                            f"controller {type(layer).__name__} of axis {a} raised "
                            f"{type(err).__name__} in set_reference_ahead: {err}") from None
                observe = getattr(layer, "observe_axes", None)
                if callable(observe) and id(layer) not in seen:
                    seen.add(id(layer))
                    observers.append(observe)
                layer, depth = getattr(layer, "base", None), depth + 1
        return observers

    def _ahead_function(self, spec: Reference, axis: str):
        """``reference_ahead(t)`` of ``axis``: its function where it has one, else its
        samples (the live array: a warp's rewritten samples included) interpolated."""
        if callable(spec):
            def ahead(t, spec=spec):
                t = np.asarray(t, dtype=float)
                return np.broadcast_to(np.asarray(spec(t), dtype=float), t.shape)
            return ahead
        ref, times = self._ref[axis], self.time_s
        return lambda t: np.interp(t, times, ref)

    @property
    def done(self) -> bool:
        """True once every servo sample of ``duration_s`` has been taken."""
        return self.k >= self.n_ticks + 1

    def sample(self) -> dict[str, float]:
        """Read the encoders at the current servo sample (records the true position too)."""
        if not self._open:
            raise MicrolatheError("the run is finished (or not started): call reset() first")
        d, k = self.data, self.k
        self._speed[k] = d.sensordata[self.machine.spindle_speed_sensor]
        self._qpos[k] = d.qpos
        out = {}
        for a in AXES:
            true_um = d.qpos[self._ids[a].main_qpos] * 1e6
            meas = self._encoders[a].read(true_um)
            self._rec[a]["true"][k] = true_um
            self._rec[a]["measured"][k] = meas
            out[a] = meas
        return out

    def step(self) -> dict[str, float]:
        """One servo period: sample the encoders, call the controllers, step the physics.

        Returns the commands ``u`` of each axis (0 where no controller is given).
        """
        return self._period(self._controller_commands)[1]

    def step_command(self, commands: Mapping[str, float]) -> dict[str, float]:
        """One servo period with the caller's commands (e.g. an agent's actions): sample the
        encoders, then execute ``commands`` (axis -> u; missing axes idle). Returns the
        encoder readings taken at the start of the period."""
        return self._period(lambda _: {a: float(commands.get(a, 0.0)) for a in AXES})[0]

    def _period(self, decide) -> tuple[dict[str, float], dict[str, float]]:
        """Sample, ``decide(measured) -> commands``, execute; the model is restored if any of
        it fails. Returns (measured, commands)."""
        t0 = time.perf_counter()
        previous_handler = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(self._mujoco_warnings.append)
        try:
            measured = self.sample()
            commands = decide(measured)
            self._advance(commands)
        except BaseException:
            self._close()
            raise
        finally:
            mujoco.set_mju_user_warning(previous_handler)
            self._wall += time.perf_counter() - t0
        return measured, commands

    def _controller_commands(self, measured: Mapping[str, float]) -> dict[str, float]:
        k, commands = self.k, {}
        if self._warp is not None:  # the reference (and spindle voltage) of this sample, now
            got = self._warp(k, float(self._speed[k]),
                             float(self._qpos[k][self.machine.spindle_qpos]))
            for a in AXES:
                if a in got:
                    self._ref[a][k] = got[a]
            if "spindle_v" in got and self._volts is not None:
                self._volts[k] = got["spindle_v"]
        for observe in self._observers:  # a coupled controller sees every axis first
            try:
                observe(measured)
            except Exception as err:  # noqa: BLE001 - a (user's) controller failed: say where
                owner = type(getattr(observe, "__self__", observe)).__name__
                raise MicrolatheError(f"controller {owner} raised "
                                      f"{type(err).__name__} in observe_axes: {err} at "
                                      f"t={self.time_s[k]:g} s") from None
        for a in AXES:
            ctl = self.controllers.get(a)
            if ctl is None:
                commands[a] = 0.0
                continue
            try:
                u = float(ctl.update(float(self._ref[a][k]), measured[a]))
            except MicrolatheError:
                raise
            except Exception as err:  # noqa: BLE001 - a (user's) controller failed: say where
                raise MicrolatheError(f"controller {_name(ctl)} of axis {a} raised "
                                      f"{type(err).__name__}: {err} at t={self.time_s[k]:g} s"
                                      ) from None
            if not math.isfinite(u):
                raise MicrolatheError(f"controller {_name(ctl)} of axis {a} returned "
                                      f"a non-finite command ({u}) at t={self.time_s[k]:g} s")
            commands[a] = u
        return commands

    def _advance(self, commands: Mapping[str, float]) -> None:
        """Record the commands of sample k, plan them and run their drive cycles."""
        m, d = self.machine.model, self.data
        for nstep in self.advance_steps(commands):
            mujoco.mj_step(m, d, nstep=nstep)

    def advance_steps(self, commands: Mapping[str, float]):
        """:meth:`_advance` as a generator of the physics it needs: it yields each number of
        steps to take (every model field already written for them) and goes on once they are
        taken, on ``self.data``. A single run takes them with ``mj_step``; a
        :class:`~microlathe_sim.servo.batch.BatchRun` takes those of many runs in one call."""
        k, n = self.k, self.n_ticks + 1
        rec, drives = self._rec, self._drives
        if self._volts is not None:
            v = (self._spindle_loop.voltage(float(self._volts[k]), float(self._speed[k]))
                 if self._spindle_loop is not None else float(self._volts[k]))
            self._applied_v[k] = v
            self.data.ctrl[self.machine.spindle_actuator] = v
        for a in AXES:
            rec[a]["command"][k] = commands[a]
        self.k += 1
        if k == n - 1:  # the last sample closes the run; it drives nothing
            self._close()
            return
        plans = {}
        for a in AXES:
            plans[a] = drives[a].plan(commands[a])
            self._modes[a][k] = plans[a].mode
            rec[a]["move"][k] = plans[a].move_m * 1e6
        lat, cycle_steps = self._latency_steps, self._cycle_steps
        t_k = self.time_s[k]
        if lat:  # the tail of the previous command's cycle runs first
            yield from self._segment(self._previous, cycle_steps - lat, cycle_steps, t_k)
        for c in range(self.cycles_per_tick):
            if c > 0:  # repeat the same move each further cycle of a long servo period
                plans = {a: drives[a].plan(commands[a]) for a in AXES}
            last = c == self.cycles_per_tick - 1
            yield from self._segment(plans, 0, cycle_steps - lat if last else cycle_steps, t_k)
        self._previous = plans
        d = self.data
        if d.warning[_BAD_QACC].number > self._bad0 or not np.all(np.isfinite(d.qpos)):
            # MuJoCo resets the state on a non-finite acceleration: never go on silently. Its
            # own warning (captured, not printed) carries the physics time of the blow-up.
            said = self._mujoco_warnings[-1] if self._mujoco_warnings else "unstable acceleration"
            hit = re.search(r"Time = ([0-9]+(?:\.[0-9]+)?(?:[eE][+-]?[0-9]+)?)", said)
            when = f"t={float(hit.group(1)):.6g} s of physics time" if hit else f"t={t_k:g} s"
            raise MicrolatheError(
                f"the simulation diverged at {when}, in the servo period from t={t_k:g} s "
                f"(MuJoCo: {said.rstrip('.')}); timestep {self.machine.model.opt.timestep:g} s "
                "too large for the model")

    def _segment(self, plans, s0: int, s1: int, t_tick: float):
        """Step the cycle of ``plans`` from step s0 to s1 (cycle-relative), phase by phase
        (a generator of the steps to take, as :meth:`advance_steps`)."""
        m, d, ids = self.machine.model, self.data, self._ids
        nstep = self._cycle_steps // PHASES  # Machine.steps_per_phase, fixed at construction
        ctrl = d.ctrl
        f_on, f_off = self._clamp_friction
        process, stribeck = self._process, self._stribeck
        tracing = self._tracer is not None and self._tracer.active(t_tick)
        for j in range(PHASES):
            a0, a1 = max(s0, j * nstep), min(s1, (j + 1) * nstep)
            if a1 <= a0:
                continue
            for a in AXES:
                p = plans[a]
                ctrl[ids[a].feed_actuator] = p.rates_m_s[j]
                force = f_on if p.clamp[j] else f_off
                ids[a].clamp_friction.write(m, force)
                if stribeck is not None:
                    stribeck.set_kinetic(a, force)
            if process is None:
                yield from self._physics(a1 - a0, j, tracing)
                continue
            k = max(1, int(process.chunks_per_phase))
            edges = np.linspace(a0, a1, k + 1).round().astype(int)
            for c0, c1 in zip(edges[:-1], edges[1:], strict=True):
                if c1 <= c0:
                    continue
                process.before(m, d)
                yield from self._physics(c1 - c0, j, tracing)
                process.after(m, d)

    def _physics(self, nstep: int, phase: int, tracing: bool):
        """``nstep`` timesteps of physics in ``phase``: one native call, or step by step when
        the trace records or the Stribeck mode sets the friction before each step (yielded, as
        :meth:`advance_steps`). A phase of stride f (``Machine.phase_strides``) takes them as
        nstep // f steps f timesteps long (the model's timestep set for them), then the
        remainder at the timestep: the same span of time."""
        m, d, stribeck = self.machine.model, self.data, self._stribeck
        f = self.machine.phase_strides[phase]
        long_steps, rest = divmod(nstep, f)
        dt = m.opt.timestep
        try:
            for count, step_s in ((long_steps, f * dt), (rest, dt)):
                if count == 0:
                    continue
                m.opt.timestep = step_s
                if stribeck is None and not tracing:
                    yield count
                    continue
                for _ in range(count):
                    if stribeck is not None:
                        stribeck.update(m, d)
                    yield 1
                    if tracing:
                        self._tracer.record(m, d, phase)
        finally:
            m.opt.timestep = dt

    def _close(self) -> None:
        """Restore the model's clamp friction and idle the PZTs (the run is over)."""
        if not self._open:
            return
        self._open = False
        m, d = self.machine.model, self.data
        if self._stribeck is not None:
            self._stribeck.restore(m)
        for a in AXES:
            self._ids[a].clamp_friction.write(m, self._saved_friction[a])
            d.ctrl[self._ids[a].feed_actuator] = 0.0
        if self._process is not None:
            self._process.end(m, d)

    def result(self) -> RunResult:
        """The run's arrays (the samples taken so far, if it stopped early)."""
        self._close()
        result = self._result()
        collected = _COLLECTED.get()
        if collected is not None:
            collected.append(result)
        return result

    def _result(self) -> RunResult:
        n = self.k
        cfg, t = self.config, self.time_s[:n]
        rec = self._rec
        axes = {a: AxisTrace(reference_um=self._ref[a][:n], measured_um=rec[a]["measured"][:n],
                             true_um=rec[a]["true"][:n], command=rec[a]["command"][:n],
                             mode=self._modes[a][:n], move_um=rec[a]["move"][:n]) for a in AXES}
        return RunResult(time_s=t, axes=axes, spindle_speed_rad_s=self._speed[:n],
                         qpos=self._qpos[:n], sim_s=max(n - 1, 0) * cfg.servo_period_s,
                         wall_s=self._wall, timestep_s=self.machine.timestep_s,
                         phase_strides=self.machine.phase_strides,
                         servo_period_s=cfg.servo_period_s,
                         trace=self._tracer.result() if self._tracer else None,
                         meta={"controllers": sorted(self.controllers),
                               "command_limit": full_stroke_command(self.machine, cfg),
                               "encoder_count_um": self.machine.design.encoder_resolution_m * 1e6,
                               "spindle_qpos": self.machine.spindle_qpos,
                               **({"spindle_voltage_v": self._applied_v[:n]}
                                  if self._applied_v is not None else {})})

    # ------------------------------------------------------------------------------------------
    def run(self, controllers: Mapping[str, Controller],
            references: Mapping[str, Reference] | None = None,
            *, data: mujoco.MjData | None = None,
            spindle_voltage_v: np.ndarray | None = None,
            process: Process | None = None, reference_warp=None) -> RunResult:
        """Run for ``config.duration_s``: :meth:`reset`, then :meth:`step` until done.

        Args:
            controllers: axis name -> controller; axes not named stay idle (clamped, no drive).
            references: axis name -> reference in um: a function of the sample times (array of
                shape (n,) in s), an array of shape (n,), or a constant. Default 0.
            data: an ``MjData`` to start from (default: the model's reference pose, at rest).
            spindle_voltage_v: motor voltage per sample, shape (n,) (an NC program's S and
                M3/M4/M5); default the config's constant voltage.
            process: the cutting process (:class:`Process`), acting on the machine between
                chunks of physics steps; Python then runs between chunks, never inside a
                physics step.
            reference_warp: ``f(k, spindle_rad_s, spindle_angle_rad) -> {axis: reference_um,
                "spindle_v": volts}`` called at each sample before the controllers (e.g.
                :class:`microlathe_sim.nc.planner.SpindleFollower`): its values replace that
                sample's reference and spindle voltage.
        """
        self.reset(controllers, references, data=data, spindle_voltage_v=spindle_voltage_v,
                   process=process, reference_warp=reference_warp)
        while not self.done:
            self.step()
        return self.result()

    @staticmethod
    def _reference(spec: Reference, t: np.ndarray, axis: str) -> np.ndarray:
        if callable(spec):
            r = np.asarray(spec(t), dtype=float)
        else:
            r = np.asarray(spec, dtype=float)
        r = np.broadcast_to(r, t.shape).astype(float) if r.ndim == 0 else r
        if r.shape != t.shape:
            raise MicrolatheError(
                f"reference of axis {axis} has shape {r.shape}, expected {t.shape}")
        if not np.all(np.isfinite(r)):
            raise MicrolatheError(f"reference of axis {axis} is not finite")
        return r

class _Tracer:
    """Records the physics-rate window, stepping one step at a time inside it.

    Every row belongs to one instant, the state after the step: the clamp flag is the clamping
    stage's friction that MuJoCo integrated with (not the plan's intention), and the feed force
    is computed from the actuator's own parameters at the new state (MuJoCo's
    ``actuator_force`` after ``mj_step`` belongs to the state before the step).
    """

    def __init__(self, machine: Machine, cfg: RunConfig) -> None:
        self.machine = machine
        self.t0, self.t1 = cfg.trace_window_s
        if not self.t1 > self.t0:
            raise MicrolatheError(f"trace window {cfg.trace_window_s} is empty")
        self.rows: list[tuple] = []
        d = machine.design
        self.engaged_above_n = 0.5 * (d.clamp_engaged_friction_n + d.clamp_released_friction_n)
        self.force = {a: _ActuatorForce(machine.model, machine.axis[a].feed_actuator)
                      for a in AXES}

    def active(self, t: float) -> bool:
        return self.t0 <= t + 1e-12 < self.t1

    def record(self, m, d, phase: int) -> None:
        """One row, of the state after the step just taken."""
        ids = self.machine.axis
        row = [d.time, phase]
        for a in AXES:
            i = ids[a]
            row += [d.act[i.feed_act] * 1e6,
                    i.clamp_friction.read(m) > self.engaged_above_n,
                    d.qpos[i.main_qpos] * 1e6, d.qpos[i.clamp_qpos] * 1e6,
                    self.force[a](d)]
        self.rows.append(tuple(row))

    def result(self) -> CycleTrace:
        arr = np.array(self.rows, dtype=float).reshape(-1, 2 + 5 * len(AXES))
        out = {"ext": {}, "clamp": {}, "main": {}, "stage": {}, "force": {}}
        for i, a in enumerate(AXES):
            base = 2 + 5 * i
            out["ext"][a] = arr[:, base]
            out["clamp"][a] = arr[:, base + 1].astype(bool)
            out["main"][a] = arr[:, base + 2]
            out["stage"][a] = arr[:, base + 3]
            out["force"][a] = arr[:, base + 4]
        return CycleTrace(time_s=arr[:, 0], phase=arr[:, 1].astype(np.int8),
                          extension_um=out["ext"], clamp_engaged=out["clamp"],
                          main_um=out["main"], clamp_stage_um=out["stage"],
                          feed_force_n=out["force"])


class _ActuatorForce:
    """The force of an affine ``general`` actuator on a fixed tendon, at the current state:
    gain * act + b0 + b1 * length + b2 * velocity, length and velocity from qpos and qvel."""

    def __init__(self, m: mujoco.MjModel, actuator: int) -> None:
        if m.actuator_trntype[actuator] != mujoco.mjtTrn.mjTRN_TENDON:
            raise MicrolatheError("the feed actuator must act on a tendon")
        ten = int(m.actuator_trnid[actuator, 0])
        adr, num = int(m.tendon_adr[ten]), int(m.tendon_num[ten])
        if not np.all(m.wrap_type[adr:adr + num] == mujoco.mjtWrap.mjWRAP_JOINT):
            raise MicrolatheError("the feed tendon must be a fixed (joint) tendon")
        joints = m.wrap_objid[adr:adr + num]
        self.coef = m.wrap_prm[adr:adr + num].copy() * float(m.actuator_gear[actuator, 0])
        self.qadr = m.jnt_qposadr[joints].copy()
        self.vadr = m.jnt_dofadr[joints].copy()
        self.act = int(m.actuator_actadr[actuator])
        self.gain = float(m.actuator_gainprm[actuator, 0])
        self.bias = m.actuator_biasprm[actuator, :3].copy()
        lo, hi = m.actuator_forcerange[actuator]
        self.limits = (lo, hi) if m.actuator_forcelimited[actuator] else None

    def __call__(self, d: mujoco.MjData) -> float:
        length = float(self.coef @ d.qpos[self.qadr])
        velocity = float(self.coef @ d.qvel[self.vadr])
        f = self.gain * d.act[self.act] + self.bias[0] + self.bias[1] * length + \
            self.bias[2] * velocity
        return float(np.clip(f, *self.limits)) if self.limits else float(f)


def _name(ctl) -> str:
    """A controller's class name (a user's law's own, not its wrapper's)."""
    return getattr(ctl, "controller_name", None) or type(ctl).__name__
