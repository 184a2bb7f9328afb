"""Benchmark: study samples per second with 1 and with 2 local workers.

The samples are those of a grid study (sine, PI, 0.5 s each, kp x guide friction). Each pool is
started and warmed (one sample per worker) before the clock starts, so the figure is the
steady throughput a long study sees; the cold figure (pool start-up included) is printed too.

    python benchmarks/bench_study.py [--samples 24] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from microlathe_sim import Machine  # noqa: E402
from microlathe_sim.study import LocalRunner, evaluate, parse_spec, sample_matrix  # noqa: E402

SPEC = """
method = "grid"
samples = 5
seed = 1
trajectory = "sine"
controller = "pi"
duration_s = 0.5
metrics = ["rms_error_um"]
[parameters]
"pi.kp" = [0.1, 0.4]
"guide.friction" = [0.15, 0.35]
"""


def throughput(workers: int, jobs: list) -> tuple[float, float]:
    t0 = time.perf_counter()
    ex = LocalRunner(workers)
    try:
        ex.run(evaluate, jobs[:workers], lambda r: None)  # start and warm every worker
        t1 = time.perf_counter()
        ex.run(evaluate, jobs[workers:], lambda r: None)
        t2 = time.perf_counter()
    finally:
        ex.close()
    n = len(jobs) - workers
    return n / (t2 - t1), len(jobs) / (t2 - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=24)
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    spec = parse_spec(SPEC, "bench")
    rows = sample_matrix(spec)
    xml = Machine.load().xml
    w = spec.for_worker()
    jobs = [(xml, w, i, rows[i % len(rows)]) for i in range(args.samples)]
    one, one_cold = throughput(1, jobs)
    two, two_cold = throughput(2, jobs)
    out = {"samples": args.samples, "workers_1_samples_per_s": one,
           "workers_2_samples_per_s": two, "speedup": two / one,
           "cold_workers_1_samples_per_s": one_cold, "cold_workers_2_samples_per_s": two_cold,
           "cold_speedup": two_cold / one_cold}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"1 worker    {one:.2f} samples/s  (cold, pool start-up included: {one_cold:.2f})")
        print(f"2 workers   {two:.2f} samples/s  (cold: {two_cold:.2f})")
        print(f"speedup     {two / one:.2f}x  (target >= 1.8; cold {two_cold / one_cold:.2f}x)")


if __name__ == "__main__":
    main()
