"""Benchmark: real-time factor of the servo loop against bare mj_step on the same model.

Both axes step at full stroke (x forward, z reverse) with the spindle turning, no logging.
Two baselines of bare ``mujoco.mj_step(model, data, nstep=...)`` on the same compiled model:

* ``bare_rest``: one call for the whole duration, constant controls: the slides stand still.
* ``bare_replay``: the same motion as the servo run, replayed from a precomputed schedule, one
  call per cycle phase with the four PZT numbers set in between: the physics cost of sliding
  friction included, none of the simulator's own work (encoders, controllers, drive planning).

The runs are interleaved ``--repeat`` times and medians compared, so machine noise hits all alike.

    python benchmarks/bench_servo.py [--duration 2] [--repeat 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import mujoco

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controllers import OpenLoop  # noqa: E402
from microlathe_sim import AXES, Machine, RunConfig, ServoLoop  # noqa: E402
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
    cx, cz = machine.axis["x"].clamp_dof, machine.axis["z"].clamp_dof
    fl, ctrl, nstep = m.dof_frictionloss, d.ctrl, machine.steps_per_phase
    saved = fl[cx], fl[cz]
    t0 = time.perf_counter()
    for rx, rz, fx, fz in schedule:
        ctrl[ax] = rx
        ctrl[az] = rz
        fl[cx] = fx
        fl[cz] = fz
        mujoco.mj_step(m, d, nstep=nstep)
    wall = time.perf_counter() - t0
    fl[cx], fl[cz] = saved
    return duration_s / wall


def servo(machine: Machine, duration_s: float) -> float:
    cfg = RunConfig(duration_s=duration_s)
    u = full_stroke_command(machine, cfg)
    result = ServoLoop(machine, cfg).run({"x": OpenLoop(command=u), "z": OpenLoop(command=-u)})
    return result.rtf


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run")
    p.add_argument("--repeat", type=int, default=5, help="interleaved repetitions")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    machine = Machine.load()
    servo(machine, 0.05)  # warm up
    rb, rr, rs = [], [], []
    for _ in range(args.repeat):
        rb.append(bare(machine, args.duration))
        rr.append(replay(machine, args.duration))
        rs.append(servo(machine, args.duration))
    med = statistics.median
    out = {
        "timestep_s": machine.timestep_s,
        "duration_s": args.duration,
        "repeat": args.repeat,
        "bare_rest_rtf": med(rb),
        "bare_replay_rtf": med(rr),
        "servo_rtf": med(rs),
        "servo_over_bare_replay": med(rs) / med(rr),
        "servo_over_bare_rest": med(rs) / med(rb),
        "runs": {"bare_rest": rb, "bare_replay": rr, "servo": rs},
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"timestep                 {out['timestep_s']:g} s, {args.duration:g} s simulated, "
              f"median of {args.repeat}")
        print(f"bare mj_step, at rest    RTF {out['bare_rest_rtf']:.3f}")
        print(f"bare mj_step, replay     RTF {out['bare_replay_rtf']:.3f}  (same motion, "
              "one call per phase)")
        print(f"servo loop               RTF {out['servo_rtf']:.3f}  (both axes stepping, "
              "spindle on)")
        print(f"servo / bare replay      {out['servo_over_bare_replay']:.3f}  (target >= 0.9)")
        print(f"servo / bare at rest     {out['servo_over_bare_rest']:.3f}")


if __name__ == "__main__":
    main()
