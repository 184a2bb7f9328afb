"""Benchmark: the controllers beyond the paper against their targets, on the simulated
machine (5 ms servo, its latency, 62.5 nm encoders, friction and pre-sliding).

    python benchmarks/bench_controllers.py [--periods 10] [--only sine,circle,linear] [--json]

Prints, measured in this run:
- sine (20 um, 1 Hz), last-period RMS error after ``--periods`` periods of learning (pi_ilc,
  rm_ilc, pi_ff_ilc) beside PI, RM and the feedforward (pi_ff) without learning; target
  <= 0.0625 um (one encoder count);
- circle (20 um, 2 s), last-period max radial error after the same number of periods
  (pi_ilc, pi_ff, pi_ff_ilc, the cross-coupled ccc_pi and ccc_pi_ff); target <= 0.1 um;
- linear (100 um/s, reversal at 1.25 s), max error after 0.1 s for every controller and the
  reversal's peak; target <= 0.3 um, the reversal included; and pi_ff's against its preview.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from microlathe_sim import Machine  # noqa: E402
from microlathe_sim.experiments.closed_loop import run_trajectory  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--periods", type=int, default=10)
    ap.add_argument("--only", default="sine,circle,linear,preview")
    ap.add_argument("--json", action="store_true")
    opts = ap.parse_args()
    only = set(opts.only.split(","))
    out = measure(opts.periods, only)
    if opts.json:
        print(json.dumps(out, indent=2))
        return 0
    print_table(out, opts.periods)
    return 0


SINE = ("pi", "rm", "pi_ilc", "rm_ilc", "pi_hc", "pi_ff", "pi_ff_ilc")
CIRCLE = ("pi", "pi_ilc", "pi_hc", "pi_ff", "pi_ff_ilc", "ccc_pi", "ccc_pi_ff")
LINEAR = ("pi", "rm", "rm_adaptive", "pi_adaptive", "pi_dob", "rm_dob", "pi_hc", "rm_hc",
          "pi_ff", "rm_ff")
PREVIEWS_S = (0.0, 0.0025, None, 0.005, 0.0075)
"""pi_ff's previews on the linear test [s] (None: its default, the latency + half a period)."""


def measure(periods: int, only=("sine", "circle", "linear")) -> dict:
    """The three targets' figures of every controller of :data:`SINE`, :data:`CIRCLE` and
    :data:`LINEAR` (the drive's curve identified once for those that use it)."""
    from microlathe_sim.controller_spec import parse
    from microlathe_sim.experiments.closed_loop import identify_drives
    from microlathe_sim.settings import Settings

    machine = Machine.load()
    drives = identify_drives(parse("pi_hc"), machine, Settings().run_config(machine, 1.0),
                             ("x", "z"))
    out: dict = {"sine": {}, "circle": {}, "linear": {}, "linear_reversal": {},
                 "linear_preview": {}}
    t0 = time.perf_counter()
    if "sine" in only:
        for c in SINE:
            ex = run_trajectory("sine", c, machine=machine, duration_s=1.0 * periods,
                                drives=drives)
            out["sine"][c] = ex.metrics["axes"]["x"]["last_period_rms_error_um"]
    if "circle" in only:
        for c in CIRCLE:
            ex = run_trajectory("circle", c, machine=machine, duration_s=2.0 * periods,
                                drives=drives)
            out["circle"][c] = ex.metrics["last_period_radial_error_max_um"]
    if "linear" in only:
        for c in LINEAR:
            ex = run_trajectory("linear", c, machine=machine, drives=drives)
            ax = ex.metrics["axes"]["x"]
            out["linear"][c] = ax["tracking_max_abs_error_um"]
            out["linear_reversal"][c] = ax["reversal_max_abs_error_um"]
    if "preview" in only:  # pi_ff's linear figure against its preview
        for preview in PREVIEWS_S:
            settings = {} if preview is None else {"ff.preview_s": preview}
            ex = run_trajectory("linear", "pi_ff", machine=machine, drives=drives,
                                settings=settings)
            key = "default" if preview is None else f"{preview:g}"
            out["linear_preview"][key] = ex.metrics["axes"]["x"]["tracking_max_abs_error_um"]
    out["periods"] = periods
    out["wall_s"] = time.perf_counter() - t0
    return out


def print_table(out: dict, periods: int) -> None:
    print(f"sine, last-period RMS error after {periods} periods [um] (target <= 0.0625):")
    for c, v in out["sine"].items():
        print(f"  {c:<12} {v:.4f}")
    print(f"circle, last-period max radial error after {periods} periods [um] "
          "(target <= 0.1):")
    for c, v in out["circle"].items():
        print(f"  {c:<12} {v:.4f}")
    print("linear, max error after 0.1 s [um] (target <= 0.3):")
    for c, v in out["linear"].items():
        print(f"  {c:<12} {v:.3f}   reversal {out['linear_reversal'][c]:.3f}")
    if out["linear_preview"]:
        print("linear, pi_ff's max error against its preview [um]:")
        for p, v in out["linear_preview"].items():
            print(f"  preview {p:<8} {v:.3f}")
    print(f"wall {out['wall_s']:.0f} s")


if __name__ == "__main__":
    sys.exit(main())
