"""Calibration of the drive's command gain and latency against the paper's identified eq. 10.

Runs the identification of ``microlathe reproduce`` (PRBS +/-0.8, 2 s, open loop, each axis)
for a grid of command gains [um per unit u] and command latencies [s] and prints the identified
alpha1, alpha2 beside the paper's 6.67e-6 and 0.0033. model/README.md records the run and the
values chosen.

    python tools/calibrate_drive.py [--gains 1.515 1.70 1.80] [--latencies 0 0.0015 0.00165]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controllers import Playback  # noqa: E402
from controllers.identification import fit_eq10, prbs  # noqa: E402
from microlathe_sim import AXES, Machine, RunConfig, ServoLoop  # noqa: E402


def identify(machine, axis, gain, latency, amplitude=0.8, duration_s=2.0):
    cfg = RunConfig(duration_s=duration_s, command_gain_um=gain, command_latency_s=latency)
    u = prbs(int(round(duration_s / cfg.servo_period_s)), amplitude=amplitude)
    r = ServoLoop(machine, cfg).run({axis: Playback(commands=u)})
    tr = r.axes[axis]
    return fit_eq10(tr.command[:-1], tr.measured_um[:-1], cfg.servo_period_s)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--gains", type=float, nargs="+", default=[1.515, 1.70, 1.80])
    p.add_argument("--latencies", type=float, nargs="+", default=[0.0, 0.0015, 0.00165, 0.0018])
    args = p.parse_args()
    machine = Machine.load()
    print("gain_um  latency_ms  axis  alpha1      alpha2     tau_ms  fit")
    for gain in args.gains:
        for lat in args.latencies:
            for axis in AXES:
                f = identify(machine, axis, gain, lat)
                print(f"{gain:7.3f}  {lat * 1e3:10.2f}  {axis:4}  {f.alpha1:.3e}  {f.alpha2:.5f}"
                      f"  {f.tau_s * 1e3:6.2f}  {f.fit_ratio:.3f}")


if __name__ == "__main__":
    main()
