"""Benchmark: the worked example's fit (examples/logs/, the README's command) on 2 cores, and
one 6-parameter Jacobian against one plain run of the same log, measured in the same process.

    python benchmarks/bench_fit.py [--workers 2] [--skip-example]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from microlathe_sim.experiments.parallel import TaskPool  # noqa: E402
from microlathe_sim.fit.estimate import Problem  # noqa: E402
from microlathe_sim.fit.replay import Replay, nominal_values, read_log  # noqa: E402
from microlathe_sim.fit.workflow import fit_logs  # noqa: E402

LOGS = ROOT / "examples" / "logs"
PARAMS = ("guide.friction", "drive.command_latency_s", "drive.command_gain_um")
JACOBIAN = ("drive.command_gain_um", "pzt.stroke_um", "drive.command_latency_s",
            "guide.friction", "guide.presliding_um", "pzt.hysteresis_ratio")


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--skip-example", action="store_true")
    args = p.parse_args(argv)
    nominal = nominal_values()
    replay = Replay.of(read_log(LOGS / "fit_a.csv"), "fit_a.csv")
    with TaskPool(args.workers) as pool:
        problem = Problem([replay], {}, pool)
        base = {n: nominal[n] for n in JACOBIAN}
        problem.residuals([base, base])  # warm every worker
        t0 = time.perf_counter()
        problem.residuals([base])
        one = time.perf_counter() - t0
        trial = [{**base, n: base[n] * 1.01} for n in JACOBIAN]
        t0 = time.perf_counter()
        problem.residuals(trial)
        jac = time.perf_counter() - t0
        print(f"one run of {replay.duration_s:g} s: {one:.2f} s wall; a {len(JACOBIAN)}-parameter "
              f"Jacobian on {args.workers} workers: {jac:.2f} s wall = {jac / one:.2f} runs "
              f"({len(JACOBIAN) / args.workers:g} ideal)")
        if args.skip_example:
            return
        t0 = time.perf_counter()
        summary, _ = fit_logs([str(LOGS / "fit_a.csv"), str(LOGS / "fit_b.csv")],
                              dict.fromkeys(PARAMS), pool=pool,
                              validate=[str(LOGS / "validate.csv")])
        wall = time.perf_counter() - t0
    print(f"worked example ({', '.join(PARAMS)}; 2 logs, --validate): {wall:.1f} s wall on "
          f"{args.workers} workers, {summary['runs']} rollouts, converged "
          f"{summary['converged']}")
    for n, v in summary["params"].items():
        print(f"  {n} = {v['value']:.6g}  [{v['interval_95'][0]:.6g}, "
              f"{v['interval_95'][1]:.6g}]")


if __name__ == "__main__":
    main()
