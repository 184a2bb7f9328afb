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
import contextlib
import json
from pathlib import Path

from bench_speed import ROOT, checkout, child  # the same worktree and child process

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


def periods(tree: Path, repeat: int) -> float:
    out = child(tree, "-c", CHILD, str(repeat), timeout=1800)
    if out.returncode != 0:
        raise SystemExit(f"the run in {tree} failed: {out.stderr.strip().splitlines()[-1]}")
    return json.loads(out.stdout)["python_us_per_period"]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=15)
    p.add_argument("--baseline-rev", default=None, metavar="REV")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    with contextlib.ExitStack() as stack:
        trees = {"today": ROOT}
        if args.baseline_rev:
            trees = {"baseline": stack.enter_context(checkout(args.baseline_rev)), "today": ROOT}
        got: dict[str, float] = {}
        for _ in range(3):  # interleaved: a few children each, the least of all
            for name, tree in trees.items():
                us = periods(tree, args.repeat)
                got[name] = min(got.get(name, us), us)
    if args.json:
        print(json.dumps(got, indent=2))
        return
    for name, us in got.items():
        label = f"baseline {args.baseline_rev}" if name == "baseline" else "today"
        print(f"{label}: {us:.1f} us of Python per servo period (physics taken out)")


if __name__ == "__main__":
    main()
