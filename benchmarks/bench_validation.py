"""Benchmark: what the checks before any work add to a command's start (target: under 50 ms).

Each command's validation, as ``microlathe`` runs it before the first physics step, is timed
in this process (imports already done, as they are once a command has started): argument
parsing, the output checks (``--rrd``, ``--out``: a temporary file created in the folder),
``--set`` parsing against the registry's ranges, the controller check, the work bound (it reads
the model's timestep), a study spec's parse and sample count, a part program's parse and plan.
The baseline, measured in the same run, is the command's first unavoidable step of real work:
compiling the machine (``Machine.load``). Median of --repeat runs.

    python benchmarks/bench_validation.py [--repeat 20] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from microlathe_sim import Machine, Settings  # noqa: E402
from microlathe_sim.cli import build_parser, check_outputs  # noqa: E402
from microlathe_sim.commands.base import bounded  # noqa: E402
from microlathe_sim.study import load_spec, sample_matrix  # noqa: E402

SETS = ["guide.friction=0.3", "pi.kp=0.5", "sim.timestep_s=5e-6", "guide.presliding_um=0.5"]


def _median_ms(fn, repeat: int) -> float:
    fn()  # warm: first-use caches (MjSpec parser, regexes)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--json", action="store_true")
    opts = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-validation-"))
    parser = build_parser()
    sets = [w for s in SETS for w in ("--set", s)]

    def run_checks():
        args = parser.parse_args(["run", "--trajectory", "sine", "--controller", "pi", *sets,
                                  "--rrd", str(tmp / "x.rrd")])
        check_outputs(args)
        settings = Settings.parse(args.set, seed=args.seed)
        settings.check_controller(args.controller)
        bounded(1.0, args, "--duration", settings.machine.timestep_s)

    def study_checks():
        args = parser.parse_args(["study", str(ROOT / "studies" / "friction_preload_pi.toml"),
                                  "--out", str(tmp / "study")])
        check_outputs(args)
        sample_matrix(load_spec(args.spec))

    def program_checks():
        from microlathe_sim import nc

        args = parser.parse_args(["machine", "--program", str(ROOT / "examples" / "turning.ngc"),
                                  "--out", str(tmp / "cut")])
        check_outputs(args)
        nc.plan(nc.load(args.program))

    figures = {"run_validation_ms": _median_ms(run_checks, opts.repeat),
               "study_validation_ms": _median_ms(study_checks, opts.repeat),
               "program_validation_ms": _median_ms(program_checks, opts.repeat),
               "baseline_machine_load_ms": _median_ms(Machine.load, max(3, opts.repeat // 4))}
    figures["target_ms"] = 50.0
    if opts.json:
        print(json.dumps(figures, indent=2))
    else:
        for key, value in figures.items():
            print(f"{key:<26} {value:8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
