"""Benchmark: the servo loop's own Python cost per servo period, the physics taken out.

``ServoLoop`` runs its periods as usual (encoders, controllers, drive planning, the phase
boundaries' model writes) but its ``mujoco.mj_step`` calls return at once, so what is timed is
everything the loop adds to the physics. Both axes at full stroke, open loop, 1 s simulated
(200 periods); the figure is the least CPU time a period took over ``--repeat`` runs (the
least is the one the host's load disturbed least). ``--baseline-rev REV`` runs the same in
a ``git worktree`` of REV, interleaved with today's tree, so both see the same load.

    python benchmarks/bench_overhead.py [--repeat 15] [--baseline-rev REV] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
import mujoco
from controllers import OpenLoop
from microlathe_sim import Machine, RunConfig, ServoLoop
from microlathe_sim.servo import full_stroke_command
import microlathe_sim.servo.loop as loop_module
repeat = int(sys.argv[1])
machine = Machine.load()
cfg = RunConfig(duration_s=1.0)
u = full_stroke_command(machine, cfg)


class NoPhysics:
    def __getattr__(self, name):
        return getattr(mujoco, name)

    @staticmethod
    def mj_step(m, d, nstep=1):
        pass


loop_module.mujoco = NoPhysics()
best = float("inf")
for _ in range(repeat):
    loop = ServoLoop(machine, cfg)
    c0 = time.process_time()
    loop.run({"x": OpenLoop(command=u), "z": OpenLoop(command=-u)})
    best = min(best, (time.process_time() - c0) / loop.n_ticks)
print(json.dumps({"python_us_per_period": best * 1e6, "periods": loop.n_ticks}))
"""


def child(tree: Path, repeat: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run([sys.executable, "-c", CHILD, str(repeat)], cwd=tree, env=env,
                         capture_output=True, text=True, timeout=1800)
    if out.returncode != 0:
        raise SystemExit(f"the run in {tree} failed: {out.stderr.strip().splitlines()[-1]}")
    return json.loads(out.stdout)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=15)
    p.add_argument("--baseline-rev", default=None, metavar="REV")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    trees = {"today": ROOT}
    with tempfile.TemporaryDirectory() as tmp:
        if args.baseline_rev:
            base = Path(tmp) / "baseline"
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base),
                            args.baseline_rev], check=True, capture_output=True)
            trees = {"baseline": base, "today": ROOT}
        try:
            got: dict[str, float] = {}
            for _ in range(3):  # interleaved: a few children each, the least of all
                for name, tree in trees.items():
                    us = child(tree, args.repeat)["python_us_per_period"]
                    got[name] = min(got.get(name, us), us)
        finally:
            if args.baseline_rev:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                                str(base)], capture_output=True)
    if args.json:
        print(json.dumps(got, indent=2))
        return
    for name, us in got.items():
        label = f"baseline {args.baseline_rev}" if name == "baseline" else "today"
        print(f"{label}: {us:.1f} us of Python per servo period (physics taken out)")


if __name__ == "__main__":
    main()
