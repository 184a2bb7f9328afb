"""Benchmark: what limits the controllers' targets, one idealisation of the machine at a time.

    python benchmarks/bench_limits.py [--targets sine,circle,linear] [--variants A,B,...]
                                      [--controllers C,D,...] [--periods 10] [--json]

Each target's controllers (sine and circle: pi_ilc after ``--periods`` periods, and the
feedforward and cross-coupled ones; linear: pi, rm_adaptive and pi_ff; ``--controllers``
picks some) run on the shipped machine (baseline) and with one mechanism removed at a time:
no command latency, a 1 nm encoder, rigid contacts (no pre-sliding), no PZT hysteresis, no
fine mode (every move a step) or a wider one, a 10x stiffer PZT, a tenth of the guide friction;
then the latency and the pre-sliding together, and all of the first four together. The
mechanism whose removal moves a figure most is what limits it. Prints one table per target;
about an hour for everything on one core.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from microlathe_sim.experiments.closed_loop import run_trajectory  # noqa: E402

IDEAL = {"encoder.resolution_um": 0.001, "guide.presliding_um": 0.0, "pzt.hysteresis": False,
         "encoder.noise_um": 0.0}
VARIANTS = {  # name -> (registry settings, RunConfig overrides)
    "baseline": ({}, {}),
    "no latency": ({}, {"command_latency_s": 0.0}),
    "1 nm encoder": ({"encoder.resolution_um": 0.001}, {}),
    "rigid contacts": ({"guide.presliding_um": 0.0}, {}),
    "no hysteresis": ({"pzt.hysteresis": False}, {}),
    "no fine mode": ({"drive.fine_threshold_um": 0.0}, {}),
    "fine mode to 1 um": ({"drive.fine_threshold_um": 1.0}, {}),
    "PZT 1e8 N/m": ({"pzt.stiffness_n_per_m": 1e8}, {}),
    "friction 0.02": ({"guide.friction": 0.02}, {}),
    "no latency + rigid contacts": ({"guide.presliding_um": 0.0}, {"command_latency_s": 0.0}),
    "all four": (dict(IDEAL), {"command_latency_s": 0.0}),
}
TARGETS = {  # trajectory -> (controllers, figure, target [um])
    "sine": (("pi_ilc", "pi_ff", "pi_ff_ilc"), "last-period RMS", 0.0625),
    "circle": (("pi_ilc", "pi_ff_ilc", "ccc_pi", "ccc_pi_ff"), "last-period max radial", 0.1),
    "linear": (("pi", "rm_adaptive", "pi_ff"), "max after 0.1 s", 0.3),
}


def figure(trajectory: str, ex) -> float:
    ax = ex.metrics["axes"]["x"]
    if trajectory == "sine":
        return ax["last_period_rms_error_um"]
    if trajectory == "circle":
        return ex.metrics["last_period_radial_error_max_um"]
    return ax["tracking_max_abs_error_um"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", default="sine,circle,linear")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--controllers", default="")
    ap.add_argument("--periods", type=int, default=10)
    ap.add_argument("--json", action="store_true")
    opts = ap.parse_args()
    picked = [c for c in opts.controllers.split(",") if c]
    targets = [t for t in opts.targets.split(",") if t]
    variants = [v for v in opts.variants.split(",") if v]
    for name in targets:
        if name not in TARGETS:
            ap.error(f"--targets: unknown target {name!r} (choose from {', '.join(TARGETS)})")
    for name in variants:
        if name not in VARIANTS:
            ap.error(f"--variants: unknown variant {name!r} (choose from {', '.join(VARIANTS)})")
    out: dict = {}
    t0 = time.perf_counter()
    for traj in targets:
        ctrls, label, target = TARGETS[traj]
        duration = {"sine": 1.0, "circle": 2.0}.get(traj)
        for c in [c for c in ctrls if not picked or c in picked]:
            rows = out.setdefault(traj, {}).setdefault(c, {})
            for v in variants:
                settings, overrides = VARIANTS[v]
                ex = run_trajectory(traj, c, settings=settings, config_overrides=overrides,
                                    duration_s=duration * opts.periods if duration else None)
                rows[v] = figure(traj, ex)
                if not opts.json:
                    print(f"{traj:<7} {c:<12} {v:<18} {rows[v]:.4f} um", file=sys.stderr,
                          flush=True)
            if not opts.json:
                base = rows.get("baseline")
                print(f"\n{traj}, {c}, {label} [um] (target <= {target:g}):")
                for v, x in rows.items():
                    rel = f"  {100 * (x / base - 1):+5.0f} %" if base and v != "baseline" else ""
                    print(f"  {v:<18} {x:.4f}{rel}")
    out["wall_s"] = time.perf_counter() - t0
    if opts.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"wall {out['wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
