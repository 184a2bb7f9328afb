"""Benchmark: real-time factor of the servo loop against bare mj_step on the same model.

Both axes step at full stroke (x forward, z reverse) with the spindle turning, no logging.
Four friction variants, each against the bare replay of its own model: the default
(pre-sliding elements, native friction), pre-sliding off (rigid Coulomb contacts), and the
high-fidelity Stribeck mode (per-step Python) with and without the elements.
Two baselines of bare ``mujoco.mj_step(model, data, nstep=...)`` on the same compiled model:

* ``bare_rest``: one call for the whole duration, constant controls: the slides stand still.
* ``bare_replay``: the same motion as the servo run, replayed from a precomputed schedule, one
  call per cycle phase with the four PZT numbers set in between: the physics cost of sliding
  friction included, none of the simulator's own work (encoders, controllers, drive planning).

The step API (``ServoLoop.run`` = ``reset()`` and a loop over ``step()``) is compared with the
monolithic loop it replaced: ``--baseline-rev REV`` (default the last commit before the layout
change) loads that revision's ``microlathe_sim/servo.py`` with ``git show``, rewrites its imports
to today's modules and runs it interleaved with the rest, on the same compiled model (skipped
outside a git checkout). ``external loop`` is a user's own loop over ``step_command()``.
``wrappers``: what the feedforward (``Feedforward`` around PI) and the cross-coupling
(``CrossCoupled`` around those) cost, in per cent of the servo loop's time: the circle run once
with both (the loop's wall time), then its samples replayed through each controller alone and
the bare PI's time taken from theirs (``--wrappers-only`` measures this alone).

The runs are interleaved ``--repeat`` times and medians compared, so machine noise hits all alike.

    python benchmarks/bench_servo.py [--duration 2] [--repeat 5] [--baseline-rev REV]
                                     [--wrappers-only] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
import types
from pathlib import Path

import mujoco

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controllers import OpenLoop  # noqa: E402
from microlathe_sim import AXES, Machine, MachineParams, RunConfig, ServoLoop  # noqa: E402
from microlathe_sim.machine.drive import PHASES, StepFeedDrive  # noqa: E402
from microlathe_sim.servo import full_stroke_command  # noqa: E402


def bare(machine: Machine, duration_s: float) -> float:
    m = machine.model
    d = mujoco.MjData(m)
    d.ctrl[machine.spindle_actuator] = machine.design.spindle_voltage_v
    n = int(round(duration_s / m.opt.timestep))
    t0 = time.perf_counter()
    mujoco.mj_step(m, d, nstep=n)
    return duration_s / (time.perf_counter() - t0)


def replay(machine: Machine, duration_s: float) -> float:
    m = machine.model
    d = mujoco.MjData(m)
    d.ctrl[machine.spindle_actuator] = machine.design.spindle_voltage_v
    cfg = RunConfig(duration_s=duration_s).resolve(machine)
    u = full_stroke_command(machine, cfg)
    phase_s = machine.cycle_period_s / PHASES
    drives = {a: StepFeedDrive(machine.design, phase_s=phase_s,
                               command_gain_um=cfg.command_gain_um,
                               fine_threshold_um=cfg.fine_threshold_um) for a in AXES}
    f_on = machine.design.clamp_engaged_friction_n
    f_off = machine.design.clamp_released_friction_n
    schedule = []
    for _ in range(int(round(duration_s / machine.cycle_period_s))):
        px, pz = drives["x"].plan(u), drives["z"].plan(-u)
        for j in range(PHASES):
            schedule.append((px.rates_m_s[j], pz.rates_m_s[j], f_on if px.clamp[j] else f_off,
                             f_on if pz.clamp[j] else f_off))
    ax, az = machine.axis["x"].feed_actuator, machine.axis["z"].feed_actuator
    cx, cz = machine.axis["x"].clamp_friction, machine.axis["z"].clamp_friction
    ctrl, nstep = d.ctrl, machine.steps_per_phase
    saved = cx.read(m), cz.read(m)
    t0 = time.perf_counter()
    for rx, rz, fx, fz in schedule:
        ctrl[ax] = rx
        ctrl[az] = rz
        cx.write(m, fx)
        cz.write(m, fz)
        mujoco.mj_step(m, d, nstep=nstep)
    wall = time.perf_counter() - t0
    cx.write(m, saved[0])
    cz.write(m, saved[1])
    return duration_s / wall


def servo(machine: Machine, duration_s: float, friction: str = "native") -> float:
    cfg = RunConfig(duration_s=duration_s, friction=friction)
    u = full_stroke_command(machine, cfg)
    result = ServoLoop(machine, cfg).run({"x": OpenLoop(command=u), "z": OpenLoop(command=-u)})
    return result.rtf


def legacy_loop(rev: str):
    """The ServoLoop class of revision ``rev`` (before the step API), or None."""
    root = Path(__file__).resolve().parents[1]
    try:
        src = subprocess.run(["git", "show", f"{rev}:microlathe_sim/servo.py"], cwd=root,
                             capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    for old, new in (("microlathe_sim.drive", "microlathe_sim.machine.drive"),
                     ("microlathe_sim.encoder", "microlathe_sim.machine.encoder"),
                     ("microlathe_sim.result", "microlathe_sim.servo.result")):
        src = src.replace(f"from {old} import", f"from {new} import")
    mod = types.ModuleType("legacy_servo")
    sys.modules["legacy_servo"] = mod  # dataclasses look their module up
    exec(compile(src, f"{rev}:microlathe_sim/servo.py", "exec"), mod.__dict__)  # noqa: S102
    return mod


def servo_legacy(mod, machine: Machine, duration_s: float) -> float:
    cfg = mod.RunConfig(duration_s=duration_s)
    u = full_stroke_command(machine, RunConfig(duration_s=duration_s))
    result = mod.ServoLoop(machine, cfg).run({"x": OpenLoop(command=u),
                                              "z": OpenLoop(command=-u)})
    return result.rtf


def servo_external(machine: Machine, duration_s: float) -> float:
    """A user's own loop over ``step_command`` (e.g. an RL environment)."""
    cfg = RunConfig(duration_s=duration_s)
    u = full_stroke_command(machine, cfg)
    loop = ServoLoop(machine, cfg)
    loop.reset({})
    commands = {"x": u, "z": -u}
    t0 = time.perf_counter()
    while not loop.done:
        loop.step_command(commands)
    wall = time.perf_counter() - t0
    return loop.result().sim_s / wall


def _circle_controllers(machine: Machine, cfg: RunConfig, wrap: str) -> dict:
    """PI on both axes, each in a Feedforward (``wrap`` "ff") and those cross-coupled
    ("ccc"), or bare ("none")."""
    from controllers import PI
    from controllers.contouring import CrossCoupled
    from controllers.feedforward import Feedforward

    limit = full_stroke_command(machine, cfg)
    ctls = {a: PI(output_limit=limit) for a in AXES}
    if wrap in ("ff", "ccc"):
        ctls = {a: Feedforward(c, latency_s=machine.design.drive_command_latency_s)
                for a, c in ctls.items()}
    if wrap == "ccc":
        ctls = CrossCoupled(ctls, 1.0).controllers
    return ctls


def _replay_s(ctls: dict, refs: dict, samples: dict, times) -> float:
    """Wall time of the controllers' own work over a run's samples, as the loop calls them:
    the hand-over, then per sample every ``observe_axes`` and each axis's ``update``."""
    t0 = time.perf_counter()
    observers = []
    for a, c in ctls.items():
        c.reset()
        for layer in (c, getattr(c, "base", None), getattr(getattr(c, "base", None), "base",
                                                               None)):
            if layer is None:
                continue
            if hasattr(layer, "set_reference_ahead"):
                layer.set_reference_ahead(refs[a])
            if hasattr(layer, "observe_axes"):
                observers.append(layer.observe_axes)
    r = {a: refs[a](times) for a in ctls}
    for k in range(len(times)):
        measured = {a: float(samples[a][k]) for a in ctls}
        for obs in observers:
            obs(measured)
        for a, c in ctls.items():
            c.update(float(r[a][k]), measured[a])
    return time.perf_counter() - t0


def wrapper_costs(machine: Machine, duration_s: float, repeat: int) -> dict:
    """What the wrappers cost, in per cent of the servo loop's time: the circle run once with
    PI + Feedforward + CrossCoupled (the loop's wall time), then its samples replayed through
    each controller alone, the median over ``repeat`` replays of the wrapped controllers'
    time less the bare PI's, over the loop's."""
    from microlathe_sim.experiments.trajectories import circle_x, circle_z

    refs = {"x": circle_x, "z": circle_z}
    cfg = RunConfig(duration_s=duration_s)
    loop = ServoLoop(machine, cfg)
    t0 = time.perf_counter()
    result = loop.run(_circle_controllers(machine, cfg, "ccc"), references=refs)
    loop_s = time.perf_counter() - t0
    samples = {a: result.axes[a].measured_um for a in AXES}
    walls = {w: [] for w in ("none", "ff", "ccc")}
    for _ in range(repeat):
        for w in walls:
            walls[w].append(_replay_s(_circle_controllers(machine, cfg, w), refs, samples,
                                      result.time_s))
    med = {w: statistics.median(v) for w, v in walls.items()}
    return {"loop_wall_s": loop_s, "controllers_wall_s": med, "runs": walls,
            "ff_cost_pct": 100.0 * (med["ff"] - med["none"]) / loop_s,
            "ccc_ff_cost_pct": 100.0 * (med["ccc"] - med["none"]) / loop_s}


def print_wrappers(w: dict) -> None:
    m = w["controllers_wall_s"]
    print(f"wrappers, circle         loop {w['loop_wall_s']:.3f} s; the controllers' own time: "
          f"PI {m['none']:.4f} s, Feedforward(PI) {m['ff']:.4f} s "
          f"({w['ff_cost_pct']:+.2f} % of the loop), CrossCoupled(Feedforward(PI)) "
          f"{m['ccc']:.4f} s ({w['ccc_ff_cost_pct']:+.2f} %)  (target < 5 %)")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run")
    p.add_argument("--repeat", type=int, default=5, help="interleaved repetitions")
    p.add_argument("--baseline-rev", default="29abca2", metavar="REV",
                   help="git revision of the monolithic loop to compare (default 29abca2)")
    p.add_argument("--wrappers-only", action="store_true",
                   help="measure only the wrappers' cost (Feedforward, CrossCoupled)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    machine = Machine.load()
    if args.wrappers_only:
        w = wrapper_costs(machine, args.duration, args.repeat)
        if args.json:
            print(json.dumps(w, indent=2))
        else:
            print_wrappers(w)
        return
    rigid = Machine.load(params=MachineParams(guide_presliding_um=0.0))
    # friction variants: (label, machine, friction mode); each against its own model's replay
    variants = [("default", machine, "native"), ("presliding_off", rigid, "native"),
                ("stribeck", machine, "stribeck"), ("stribeck_rigid", rigid, "stribeck")]
    legacy = legacy_loop(args.baseline_rev)
    servo(machine, 0.05)  # warm up
    rb, rl, re_ = [], [], []
    runs = {label: {"replay": [], "servo": []} for label, *_ in variants}
    for _ in range(args.repeat):
        rb.append(bare(machine, args.duration))
        for label, mach, friction in variants:
            runs[label]["replay"].append(replay(mach, args.duration))
            runs[label]["servo"].append(servo(mach, args.duration, friction))
        re_.append(servo_external(machine, args.duration))
        if legacy is not None:  # the monolithic loop knew rigid contacts only
            rl.append(servo_legacy(legacy, rigid, args.duration))
    med = statistics.median
    variant_out = {label: {"bare_replay_rtf": med(r["replay"]), "servo_rtf": med(r["servo"]),
                           "servo_over_bare_replay": med(r["servo"]) / med(r["replay"])}
                   for label, r in runs.items()}
    default = variant_out["default"]
    out = {
        "timestep_s": machine.timestep_s,
        "duration_s": args.duration,
        "repeat": args.repeat,
        "bare_rest_rtf": med(rb),
        "bare_replay_rtf": default["bare_replay_rtf"],
        "servo_rtf": default["servo_rtf"],
        "servo_over_bare_replay": default["servo_over_bare_replay"],
        "servo_over_bare_rest": default["servo_rtf"] / med(rb),
        "external_loop_rtf": med(re_),
        "friction_variants": variant_out,
        "legacy_loop_rtf": med(rl) if rl else None,
        "step_api_cost_pct": (100.0 * (med(rl) / variant_out["presliding_off"]["servo_rtf"] - 1.0)
                              if rl else None),
        "runs": {"bare_rest": rb, "external": re_, "legacy": rl, **runs},
        "wrappers": wrapper_costs(machine, args.duration, args.repeat),
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"timestep                 {out['timestep_s']:g} s, {args.duration:g} s simulated, "
          f"median of {args.repeat}")
    print(f"bare mj_step, at rest    RTF {out['bare_rest_rtf']:.3f}  (default model)")
    print("friction variant         bare replay RTF   servo RTF   servo / replay")
    notes = {"default": "pre-sliding elements, native friction (target >= 0.9)",
             "presliding_off": "rigid Coulomb contacts",
             "stribeck": "elements + per-step breakaway (high-fidelity)",
             "stribeck_rigid": "rigid contacts + per-step breakaway"}
    for label, v in variant_out.items():
        print(f"  {label:22} {v['bare_replay_rtf']:10.3f} {v['servo_rtf']:12.3f} "
              f"{v['servo_over_bare_replay']:12.3f}   {notes[label]}")
    print(f"servo / bare at rest     {out['servo_over_bare_rest']:.3f}")
    print(f"external step_command    RTF {out['external_loop_rtf']:.3f}  (a user's own loop)")
    if rl:
        print(f"monolithic loop ({args.baseline_rev})  RTF {out['legacy_loop_rtf']:.3f}  "
              "(rigid contacts)")
        print(f"step API cost            {out['step_api_cost_pct']:+.2f} %  "
              "(wall time over the monolithic loop, rigid contacts; target <= 2 %)")
    else:
        print(f"monolithic loop          not measured (no git revision {args.baseline_rev})")
    print_wrappers(out["wrappers"])


if __name__ == "__main__":
    main()
