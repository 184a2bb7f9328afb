"""Benchmark: what writing a rerun recording adds to a run's wall time.

The run is the circle test (both axes, 2 s simulated) with the physics-rate trace window that
``--rrd`` turns on; the recording is written afterwards, columnar. Repeated ``--repeat`` times,
interleaved; the first write of a process (rerun's one-time start-up) is reported apart. Then
one two-axis run of ``--long-s`` seconds (default 10) is recorded once, for the size target
(under 10 MB).

    python benchmarks/bench_recording.py [--repeat 3] [--long-s 10] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from microlathe_sim import Machine  # noqa: E402
from microlathe_sim.experiments.closed_loop import run_trajectory  # noqa: E402
from microlathe_sim.output.recording import RecordedRun, write_recording  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--long-s", type=float, default=10.0)
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    machine = Machine.load()
    runs, writes = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeat + 1):
            t0 = time.perf_counter()
            ex = run_trajectory("circle", "pi", machine=machine,
                                config_overrides={"trace_window_s": (0.1, 0.12)})
            runs.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            write_recording(Path(tmp) / f"r{i}.rrd",
                            [RecordedRun("/run", machine, ex.result, circle=True,
                                         controller="pi")])
            writes.append(time.perf_counter() - t0)
            size = (Path(tmp) / f"r{i}.rrd").stat().st_size
        ex = run_trajectory("circle", "pi", machine=machine, duration_s=args.long_s,
                            config_overrides={"trace_window_s": (0.1, 0.12)})
        write_recording(Path(tmp) / "long.rrd", [RecordedRun("/run", machine, ex.result,
                                                             circle=True, controller="pi")])
        long_size = (Path(tmp) / "long.rrd").stat().st_size
    run_s, write_s = statistics.median(runs[1:]), statistics.median(writes[1:])
    out = {"run_wall_s": run_s, "write_wall_s": write_s, "added_fraction": write_s / run_s,
           "first_write_wall_s": writes[0], "first_added_fraction": writes[0] / runs[0],
           "rrd_bytes": size, "long_s": args.long_s, "long_rrd_bytes": long_size,
           "runs": runs, "writes": writes}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"run (circle, 2 s simulated, trace window)  {run_s:.3f} s  (median of "
              f"{args.repeat})")
        print(f"writing the recording                      {write_s:.4f} s  "
              f"(+{100 * write_s / run_s:.1f} %, target <= 5 %)")
        print(f"first write in the process                 {writes[0]:.4f} s  "
              f"(+{100 * writes[0] / runs[0]:.1f} %: rerun's one-time start-up)")
        print(f"recording size                             {size / 1e6:.2f} MB")
        print(f"recording of a {args.long_s:g} s two-axis run            "
              f"{long_size / 1e6:.2f} MB  (target < 10 MB)")


if __name__ == "__main__":
    main()
