"""Calibration of the drive's command gain and latency against the paper's identified eq. 10.

Runs the identification of ``microlathe reproduce`` (PRBS +/-0.8, 2 s, open loop, each axis)
for a grid of command gains [um per unit u] and command latencies [s] and prints the identified
alpha1, alpha2 beside the paper's 6.67e-6 and 0.0033. model/README.md records the run and the
values chosen.

    python tools/calibrate_drive.py [--gains 1.515 1.70 1.80] [--latencies 0 0.0015 0.00165]

With ``--stroke`` it first finds the full-step swing that gives the paper's open-loop feed,
0.4 mm/s at 200 Hz, as the mean of the x and z axes (a root of the feed's error in the swing,
scipy's brentq), and prints the feed of each axis at that swing.

    python tools/calibrate_drive.py --stroke [--set guide.presliding_um=0]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from scipy.optimize import brentq  # noqa: E402

from controllers import OpenLoop, Playback  # noqa: E402
from controllers.identification import fit_eq10, prbs  # noqa: E402
from microlathe_sim import AXES, Machine, RunConfig, ServoLoop, Settings  # noqa: E402
from microlathe_sim.servo import full_stroke_command  # noqa: E402

PAPER_FEED_MM_S = 0.4


def feed_mm_s(settings, stroke_um, axis, duration_s=0.3):
    """Open-loop full-stroke feed of ``axis`` with the swing ``stroke_um`` [mm/s], over the
    cycles after the first two (the PZT starts unloaded)."""
    machine = Machine.load(params=settings.machine.replace(pzt_stroke_um=stroke_um))
    cfg = settings.run_config(machine, duration_s)
    r = ServoLoop(machine, cfg).run({axis: OpenLoop(command=full_stroke_command(machine, cfg))})
    x = r.axes[axis].true_um
    return (x[-1] - x[2]) / ((len(x) - 3) * cfg.servo_period_s) * 1e-3


def calibrate_stroke(settings) -> float:
    def error(stroke_um):
        return np.mean([feed_mm_s(settings, stroke_um, a) for a in AXES]) - PAPER_FEED_MM_S

    stroke = brentq(error, 1.0, 6.4, xtol=1e-3)
    feeds = {a: feed_mm_s(settings, stroke, a, duration_s=1.0) for a in AXES}
    print(f"stroke_um {stroke:.3f}  feed_mm_s x {feeds['x']:.4f}  z {feeds['z']:.4f}")
    return stroke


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
    p.add_argument("--stroke", action="store_true",
                   help="first find the full-step swing for the paper's 0.4 mm/s feed")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="machine settings of the calibration (e.g. guide.presliding_um=0)")
    args = p.parse_args()
    settings = Settings.parse(args.set)
    if args.stroke:
        stroke = calibrate_stroke(settings)
        settings = Settings.parse(args.set, machine=settings.machine.replace(
            pzt_stroke_um=round(stroke, 3)))
    machine = settings.load_machine()
    print("gain_um  latency_ms  axis  alpha1      alpha2     tau_ms  fit")
    for gain in args.gains:
        for lat in args.latencies:
            for axis in AXES:
                f = identify(machine, axis, gain, lat)
                print(f"{gain:7.3f}  {lat * 1e3:10.4f}  {axis:4}  {f.alpha1:.3e}  {f.alpha2:.5f}"
                      f"  {f.tau_s * 1e3:6.2f}  {f.fit_ratio:.3f}")


if __name__ == "__main__":
    main()
