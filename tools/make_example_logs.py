"""Write the worked example's encoder logs: examples/logs/*.csv, simulated on a machine whose
friction, latency and gain differ from the model's (the truth is in each log's metadata line),
for ``microlathe fit`` to recover (docs/fit.md).

    python tools/make_example_logs.py [--out examples/logs]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from microlathe_sim.fit.replay import write_csv  # noqa: E402
from microlathe_sim.fit.synthetic import excitation_commands, simulate_log  # noqa: E402

TRUTH = {"guide.friction": 0.26, "drive.command_latency_s": 1.6e-3,
         "drive.command_gain_um": 1.43}
"""The changed machine (the model: friction 0.2, latency 1.35 ms, gain 1.32 um per unit)."""

LOGS = {"fit_a.csv": 1, "fit_b.csv": 2, "validate.csv": 3}
"""Each log and the seed of its command sequence (and of its encoder noise)."""

TICKS, NOISE_UM = 81, 0.01
"""0.4 s of 5 ms servo ticks each, 10 nm of encoder noise on top of the 62.5 nm count."""


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "examples" /
                                        "logs"))
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for name, seed in LOGS.items():
        log = simulate_log(TRUTH, {"x": excitation_commands(TICKS, seed)}, noise_um=NOISE_UM,
                           seed=100 + seed)
        write_csv(log, out / name)
        print(f"wrote {out / name}")


if __name__ == "__main__":
    main()
