"""Benchmark: what the checks before any work add to a command's start (target: under 50 ms).

Each command's validation, as ``microlathe`` runs it before the first physics step, is timed
in this process (imports already done, as they are once a command has started): argument
parsing, the output checks (``--rrd``, ``--out``: a temporary file created in the folder),
``--set`` parsing against the registry's ranges, the controller check, the work bound (it reads
the model's timestep), a study spec's parse and sample count, a part program's parse and plan.
The baseline, measured in the same run, is the command's first unavoidable step of real work:
compiling the machine (``Machine.load``). Median of --repeat runs.

The largest study the limits allow (``MAX_SAMPLES`` Morris samples) is timed apart, with its
peak memory (``tracemalloc``): its spec's parse and checks (``check_as_run``), its sample
matrix, and the check of its complete results.csv that a ``--resume`` makes before writing.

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


LARGEST = {"guide.friction": (0.15, 0.35), "guide.preload_n": (2.0, 4.0),
           "clamp.force_n": (20.0, 60.0), "slide.mass_kg": (0.05, 0.2),
           "encoder.noise_um": (0.0, 0.02), "pzt.stroke_um": (3.0, 6.0),
           "rm.omega_n": (200.0, 400.0), "rm.alpha1": (5e-6, 8e-6), "rm.alpha2": (0.002, 0.004)}


def largest_study(tmp: Path, memory: bool) -> dict:
    """Time (``memory`` False) or peak memory (True: ``tracemalloc``, which slows Python
    several times over) of validating the largest study: spec, matrix, full results."""
    import tracemalloc
    import types

    if not memory:  # the times, without tracemalloc's overhead
        tracemalloc = types.SimpleNamespace(start=lambda: None, stop=lambda: None,  # noqa: F811
                                            get_traced_memory=lambda: (0, 0))

    from microlathe_sim.study import columns, parse_spec
    from microlathe_sim.study.spec import MAX_SAMPLES
    from microlathe_sim.study.store import check_results

    r = MAX_SAMPLES // (len(LARGEST) + 1)
    text = (f'method = "morris"\nsamples = {r}\nseed = 1\ntrajectory = "step"\n'
            'controller = "rm"\nduration_s = 0.3\nmetrics = ["max_abs_error_um"]\n'
            "[parameters]\n" + "".join(f'"{k}" = [{lo!r}, {hi!r}]\n'
                                       for k, (lo, hi) in LARGEST.items()))
    t0 = time.perf_counter()
    tracemalloc.start()
    spec = parse_spec(text, "largest.toml")
    t_spec = time.perf_counter()
    matrix = sample_matrix(spec)
    t_matrix = time.perf_counter()
    _, peak_spec = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    cols = columns(spec)
    path = tmp / "results.csv"
    with open(path, "w", newline="") as f:
        f.write(",".join(cols) + "\r\n")
        for i, row in enumerate(matrix):
            f.write(",".join([str(i), *(repr(row[n]) for n in spec.names), "1.5", "ok", "",
                              "0.25"]) + "\r\n")
    tracemalloc.start()
    t1 = time.perf_counter()
    checked = check_results(path, spec, matrix)
    t_results = time.perf_counter()
    _, peak_results = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert len(checked.rows) == len(matrix)
    return {"largest_study_samples": len(matrix),
            "largest_spec_check_ms": 1e3 * (t_spec - t0),
            "largest_sample_matrix_ms": 1e3 * (t_matrix - t_spec),
            "largest_spec_peak_mib": peak_spec / 2**20,
            "largest_results_check_ms": 1e3 * (t_results - t1),
            "largest_results_mib": path.stat().st_size / 2**20,
            "largest_results_check_peak_mib": peak_results / 2**20}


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
    figures.update(largest_study(tmp, memory=False))
    figures.update({k: v for k, v in largest_study(tmp, memory=True).items() if "mib" in k})
    figures["target_ms"] = 50.0
    if opts.json:
        print(json.dumps(figures, indent=2))
    else:
        for key, value in figures.items():
            print(f"{key:<26} {value:8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
