"""Benchmark: today's simulator against an earlier revision, side by side in the same run.

The speed targets, each measured on both trees, interleaved ``--repeat`` times (medians
compared, so the machine's noise hits both alike):

* ``servo``: one run of the default machine, both axes at full stroke (x forward, z reverse),
  spindle turning, ``--duration`` simulated seconds: the real-time factor (simulated over wall
  seconds) and the CPU seconds per simulated second, and in today's tree the same motion as a
  bare native replay (one ``mj_step(nstep=...)`` per cycle phase, the PZT numbers set in
  between, no Python of the simulator's): the servo loop's share of the native speed; and
  MuJoCo's own floor, a bare chain of as many slide joints stepped at the same timestep (no
  geom, tendon or actuator): what no model of this size and timestep can beat.
* ``help``: wall seconds of ``python -m microlathe_sim --help`` (a fresh interpreter).
* ``reproduce`` (``--reproduce``): wall seconds of ``microlathe reproduce`` into a temporary
  folder (minutes on the earlier revision).
* ``study`` (``--study SPEC ...``): samples per second of ``microlathe study SPEC`` on 2 local
  workers into a temporary folder, per spec (e.g. the shipped ``studies/*.toml``).

The earlier revision (``--baseline-rev``, default the last commit before issue 25's work) is
checked out with ``git worktree`` into a temporary folder; each measurement runs in a child
interpreter whose ``sys.path`` starts with that tree, so both use this environment's MuJoCo.

    python benchmarks/bench_speed.py [--baseline-rev REV] [--duration 1] [--repeat 3]
                                     [--reproduce] [--study SPEC ...] [--json] [--write]

``--write`` also puts the printed table into docs/development.md (between its bench_speed
markers).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASELINE_REV = "853343b"

SERVO = r"""
import json, sys, time
import mujoco, numpy as np
from controllers import OpenLoop
from microlathe_sim import Machine, RunConfig, ServoLoop
from microlathe_sim.servo import full_stroke_command
duration = float(sys.argv[1])
machine = Machine.load()
cfg = RunConfig(duration_s=duration)
u = full_stroke_command(machine, cfg)
loop = ServoLoop(machine, cfg)
c0, w0 = time.process_time(), time.perf_counter()
r = loop.run({"x": OpenLoop(command=u), "z": OpenLoop(command=-u)})
wall, cpu = time.perf_counter() - w0, time.process_time() - c0
strides = getattr(machine, "phase_strides", (1, 1, 1, 1))  # the baseline has none
out = {"rtf": r.sim_s / wall, "cpu_per_sim_s": cpu / r.sim_s, "timestep_s": machine.timestep_s,
       "nv": machine.model.nv,
       "steps_per_cycle": sum(machine.steps_per_phase // f for f in strides)}
if len(sys.argv) > 2:  # the bare native replay of the same motion, one call per phase at
    # the phase's stride
    from microlathe_sim.machine.drive import StepFeedDrive
    m, d = machine.model, mujoco.MjData(machine.model)
    mujoco.mj_forward(m, d)
    ids = machine.axis
    res = cfg.resolve(machine)
    phase_s = machine.cycle_period_s / 4
    drives = {a: StepFeedDrive(machine.design, phase_s=phase_s,
                               command_gain_um=res.command_gain_um,
                               fine_threshold_um=res.fine_threshold_um, hysteresis=res.hysteresis)
              for a in ("x", "z")}
    cycles = int(round(duration / machine.cycle_period_s))
    plans = [{a: drives[a].plan(s * u) for a, s in (("x", 1), ("z", -1))} for _ in range(cycles)]
    on, off = machine.design.clamp_engaged_friction_n, machine.design.clamp_released_friction_n
    d.ctrl[machine.spindle_actuator] = machine.design.spindle_voltage_v
    n, dt = machine.steps_per_phase, m.opt.timestep
    w0 = time.perf_counter()
    for p in plans:
        for j in range(4):
            for a in ("x", "z"):
                d.ctrl[ids[a].feed_actuator] = p[a].rates_m_s[j]
                ids[a].clamp_friction.write(m, on if p[a].clamp[j] else off)
            m.opt.timestep = strides[j] * dt
            mujoco.mj_step(m, d, nstep=n // strides[j])
    m.opt.timestep = dt
    out["bare_replay_rtf"] = cycles * machine.cycle_period_s / (time.perf_counter() - w0)
    # MuJoCo's own floor: a chain of as many slide joints as the machine has dofs, no geom, no
    # tendon, no actuator, as many steps of the same integrator: what any model of this size
    # costs
    chain = "".join(f'<body><joint type="slide" axis="1 0 0"/><inertial pos="0 0 0" '
                    f'mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>' for _ in range(m.nv))
    bare = mujoco.MjModel.from_xml_string(
        f'<mujoco><option timestep="{m.opt.timestep!r}"/><worldbody>{chain}'
        + "</body>" * m.nv + "</worldbody></mujoco>")
    bare.opt.integrator = m.opt.integrator
    bd = mujoco.MjData(bare)
    steps = cycles * out["steps_per_cycle"]
    w0 = time.perf_counter()
    mujoco.mj_step(bare, bd, nstep=steps)
    out["floor_rtf"] = cycles * machine.cycle_period_s / (time.perf_counter() - w0)
print(json.dumps(out))
"""


@contextlib.contextmanager
def checkout(rev: str):
    """``rev`` checked out with ``git worktree`` into a temporary folder (removed after): the
    tree a baseline runs in."""
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "baseline"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), rev],
                       check=True, capture_output=True)
        try:
            yield base
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)],
                           capture_output=True)


def child(tree: Path, *args: str, timeout: float = 3600) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(tree), HOME=tempfile.gettempdir())
    return subprocess.run([sys.executable, *args], cwd=tree, env=env, capture_output=True,
                          text=True, timeout=timeout)


def servo(tree: Path, duration: float, bare: bool) -> dict:
    out = child(tree, "-c", SERVO, str(duration), *(["bare"] if bare else []))
    if out.returncode != 0:
        raise SystemExit(f"servo run in {tree} failed: {out.stderr.strip().splitlines()[-1]}")
    return json.loads(out.stdout)


def wall(tree: Path, *args: str) -> float:
    t0 = time.perf_counter()
    out = child(tree, "-m", "microlathe_sim", *args)
    if out.returncode != 0:
        raise SystemExit(f"microlathe {' '.join(args)} in {tree} failed: {out.stderr.strip()}")
    return time.perf_counter() - t0


def _strides() -> str:
    """Today's phase strides, as sim.phase_strides writes them."""
    sys.path.insert(0, str(ROOT))
    from microlathe_sim import Machine

    return ",".join(map(str, Machine.load().phase_strides))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline-rev", default=BASELINE_REV)
    p.add_argument("--duration", type=float, default=1.0)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--reproduce", action="store_true")
    p.add_argument("--study", nargs="+", default=[], metavar="SPEC")
    p.add_argument("--json", action="store_true")
    p.add_argument("--write", action="store_true", help="write the table into docs/development.md")
    args = p.parse_args()
    with checkout(args.baseline_rev) as base:
        trees = {"baseline": base, "today": ROOT}
        runs: dict[str, dict[str, list[float]]] = {k: {} for k in trees}
        for _ in range(args.repeat):
            for name, tree in trees.items():
                got = servo(tree, args.duration, bare=name == "today")
                if "bare_replay_rtf" in got:  # ratios of one child's runs, back to back:
                    # the host's load moves less within a child than between children
                    got["over_replay"] = got["rtf"] / got["bare_replay_rtf"]
                    got["over_floor"] = got["rtf"] / got["floor_rtf"]
                got["help_s"] = wall(tree, "--help")
                for key, value in got.items():
                    runs[name].setdefault(key, []).append(value)
        if args.reproduce:
            for name, tree in trees.items():
                with tempfile.TemporaryDirectory() as out_dir:
                    runs[name]["reproduce_s"] = [wall(tree, "reproduce", "--out", out_dir)]
            with tempfile.TemporaryDirectory() as out_dir:  # today's, one run per test
                runs["today"]["reproduce_seeds1_s"] = [
                    wall(ROOT, "reproduce", "--out", out_dir, "--seeds", "1")]
        for spec in args.study:
            for name, tree in trees.items():
                with tempfile.TemporaryDirectory() as out_dir:
                    seconds = wall(tree, "study", str(Path(spec).resolve()), "--out",
                                   out_dir, "--workers", "2", "--no-progress")
                    total = json.loads((Path(out_dir) / "summary.json").read_text())[
                        "samples_total"]
                    runs[name][f"study {Path(spec).stem} samples/s"] = [total / seconds]
    med = {name: {k: statistics.median(v) for k, v in r.items()} for name, r in runs.items()}
    b, t = med["baseline"], med["today"]
    summary = {
        "baseline_rev": args.baseline_rev, "duration_s": args.duration, "repeat": args.repeat,
        "baseline": b, "today": t,
        "servo_speedup": t["rtf"] / b["rtf"],
        # each interleaved pair's own ratio (today's run k over the baseline's run k, run one
        # after the other): how far the host's load moved the figure within this run
        "servo_speedup_pairs": [tr / br for tr, br in zip(runs["today"]["rtf"],
                                                           runs["baseline"]["rtf"],
                                                           strict=True)],
        "cpu_ratio": b["cpu_per_sim_s"] / t["cpu_per_sim_s"],
        "servo_over_bare_replay": t["over_replay"],  # medians of each run's ratio
        "servo_over_floor": t["over_floor"],
        # the most any stepping of as many steps could give: MuJoCo's floor for them over the
        # baseline's servo run (per-run medians of each)
        "servo_speedup_ceiling": t["floor_rtf"] / b["rtf"],
    }
    if args.reproduce:
        summary["reproduce_speedup"] = b["reproduce_s"] / t["reproduce_s"]
        if "reproduce_seeds1_s" in t:
            summary["reproduce_seeds1_speedup"] = b["reproduce_s"] / t["reproduce_seeds1_s"]
    for key in t:
        if key.startswith("study "):
            summary[f"{key} speedup"] = t[key] / b[key]
    if args.json:
        print(json.dumps(summary, indent=2))
        return
    lines = [f"`python benchmarks/bench_speed.py{' '.join([''] + sys.argv[1:])}`: baseline "
             f"{args.baseline_rev}"
             + (" (pad bodies, 5 us)" if args.baseline_rev == BASELINE_REV else "")
             + f" against today, medians of {args.repeat} "
             f"interleaved servo runs, {args.duration:g} s simulated, both axes at full stroke "
             "(reproduce and each study: one run on each tree, one after the other):", "",
             "| | baseline | today |", "|---|---|---|",
             f"| timestep | {b['timestep_s'] * 1e6:g} us | {t['timestep_s'] * 1e6:g} us "
             f"(phase strides {_strides()}) |",
             f"| physics steps a drive cycle | {b['steps_per_cycle']:.0f} | "
             f"{t['steps_per_cycle']:.0f} |",
             f"| nv | {b['nv']:.0f} | {t['nv']:.0f} |",
             f"| servo RTF | {b['rtf']:.3f} | {t['rtf']:.3f} |",
             f"| CPU s per simulated s | {b['cpu_per_sim_s']:.3f} | {t['cpu_per_sim_s']:.3f} |",
             f"| `--help` wall s | {b['help_s']:.3f} | {t['help_s']:.3f} |"]
    if args.reproduce:
        lines.append(f"| `reproduce` wall s | {b['reproduce_s']:.1f} | {t['reproduce_s']:.1f} "
                     "(its default seeds) |")
        if "reproduce_seeds1_s" in t:
            why = " (one run per test, as the baseline)" if args.baseline_rev == BASELINE_REV \
                else ""
            lines.append(f"| `reproduce --seeds 1` wall s{why} | | "
                         f"{t['reproduce_seeds1_s']:.1f} |")
    for key in t:
        if key.startswith("study "):
            lines.append(f"| {key} | {b[key]:.3f} | {t[key]:.3f} |")
    pairs = summary["servo_speedup_pairs"]
    lines += ["", f"Servo speed-up {summary['servo_speedup']:.2f}x (CPU "
              f"{summary['cpu_ratio']:.2f}x; the {len(pairs)} interleaved pairs' own ratios "
              f"{min(pairs):.2f}x to {max(pairs):.2f}x); today's servo loop runs at "
              f"{summary['servo_over_bare_replay']:.3f} of its bare native replay (RTF "
              f"{t['bare_replay_rtf']:.3f}), and at {summary['servo_over_floor']:.3f} of "
              f"MuJoCo's own floor for as many steps (a bare chain of {t['nv']:.0f} slide "
              f"joints, no geom, tendon or actuator: RTF {t['floor_rtf']:.3f}); each share is "
              "the median of the runs' own ratios, the RTFs medians of their own. At that "
              f"floor a servo run would be {summary['servo_speedup_ceiling']:.2f}x the "
              f"baseline's: the ceiling of any speed-up at {t['steps_per_cycle']:.0f} steps a "
              "drive cycle."]
    print("\n".join(lines))
    if args.write:
        sys.path.insert(0, str(ROOT / "tools"))
        from readme_blocks import write_block

        write_block(ROOT / "docs" / "development.md", "bench_speed", lines,
                    "python benchmarks/bench_speed.py --write")
        print(f"wrote {ROOT / 'docs' / 'development.md'}")


if __name__ == "__main__":
    main()
