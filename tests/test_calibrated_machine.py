"""The shipped machine as a whole: hysteresis reaches the slides, identification lands on the
calibration target. Each test fails when the behaviour it names is broken."""

from pathlib import Path

import numpy as np
import pytest

from controllers import OpenLoop, Playback
from controllers.identification import fit_eq10, prbs
from microlathe_sim import RunConfig, ServoLoop
from microlathe_sim.machine import STEP
from microlathe_sim.servo import full_stroke_command

PAPER_ALPHA1, PAPER_ALPHA2 = 6.67e-6, 0.0033  # the calibration target (model/README.md)


def steady_step_um(machine, fraction, *, hysteresis, axis="x"):
    """Mean slide step of repeated partial steps, after the first 4 cycles (the hysteresis
    operator starts demagnetised; by then every play operator runs on the periodic loop). The
    threshold sequence: every cycle a step of the commanded swing, centred on the PZT's zero."""
    cfg = RunConfig(duration_s=0.1, hysteresis=hysteresis, drive_sequence="threshold")
    u = fraction * full_stroke_command(machine, cfg)
    tr = ServoLoop(machine, cfg).run({axis: OpenLoop(command=u)}).axes[axis]
    steps = np.diff(tr.true_um)[4:-1]
    assert np.all(tr.mode[4:-2] == STEP)
    return float(np.mean(steps)), float(np.std(steps))


def play_swing(a_m, r_m):
    """Output swing of a play operator of radius r on a periodic input of half swing a."""
    return np.maximum(0.0, 2 * a_m - 2 * r_m)


def test_hysteresis_shortens_a_partial_step_by_the_loops_predicted_amount(machine):
    """The PZT hysteresis must reach the slide: a half-stroke step is shorter with it.

    Prediction, computed here from the documented model (model/README.md: Prandtl-Ishlinskii,
    8 play operators with radii A i/8 over the full-step half swing A, a linear one plus equal
    weights, loop width at mid-swing = 12 % of the excursion, unit end-to-end gain): on a
    periodic swing of half amplitude a, the extension swing is sum w_i max(0, 2a - 2 r_i), so
    the push is shorter than without hysteresis by 2a minus that. The slide follows the
    extension with the drive's own slope, measured here without hysteresis.
    """
    d = machine.design
    big_a = d.pzt_stroke_m / 2
    ratio, n = d.pzt_hysteresis_ratio, 8
    r = big_a * np.arange(n) / n
    gap = 2 * np.minimum(r, big_a - r)[1:].sum()
    exc = 2 * (big_a - r)[1:].sum()
    w_h = ratio * 2 * big_a / gap
    w0 = 1 - w_h * exc / (2 * big_a)
    a = big_a / 2  # half stroke
    swing = w0 * 2 * a + w_h * play_swing(a, r[1:]).sum()
    shortening_ext_um = (2 * a - swing) * 1e6
    assert shortening_ext_um == pytest.approx(0.12 * big_a * 1e6, rel=1e-9)  # 0.124 um
    lo, _ = steady_step_um(machine, 0.4, hysteresis=False)
    hi, _ = steady_step_um(machine, 0.6, hysteresis=False)
    slope = (hi - lo) / (0.2 * 2 * big_a * 1e6)  # slide step per um of extension swing
    off, sd_off = steady_step_um(machine, 0.5, hysteresis=False)
    on, sd_on = steady_step_um(machine, 0.5, hysteresis=True)
    predicted = slope * shortening_ext_um
    # 10 %: the steps repeat to within nanometres (sd below), the prediction ignores only the
    # second-order change of the clamp's spring-back with the push force
    assert sd_off < 0.005 and sd_on < 0.005
    assert off - on == pytest.approx(predicted, rel=0.10)


def test_full_steps_are_not_shortened_by_hysteresis(machine):
    """The model's loop has unit end-to-end gain: a full step is the same with and without."""
    off, _ = steady_step_um(machine, 1.0, hysteresis=False)
    on, _ = steady_step_um(machine, 1.0, hysteresis=True)
    assert on == pytest.approx(off, abs=0.002)  # 2 nm: one part in 1000 of a 2 um step


def identify(machine, axis, duration_s=2.0):
    cfg = RunConfig(duration_s=duration_s)
    u = prbs(int(round(duration_s / cfg.servo_period_s)), amplitude=0.8)
    tr = ServoLoop(machine, cfg).run({axis: Playback(commands=u)}).axes[axis]
    return fit_eq10(tr.command[:-1], tr.measured_um[:-1], cfg.servo_period_s)


@pytest.mark.slow
def test_identification_of_the_shipped_machine_lands_on_the_calibration_target(machine):
    """The drive's gains (one per axis) and its latency (one: one servo computer) were
    calibrated (tools/calibrate_drive.py) so that the reproduce identification gives the
    paper's alpha1, alpha2; 5 % is the acceptance band where a value was fitted (a 10 % gain
    error moves alpha2 by 9 %; measured on x alpha1 +4.9 %, alpha2 0.0 %, on z alpha2 -0.6 %,
    every phase stepped at 2.5 us). x's alpha1 is fitted by the latency alone, which must be
    a whole number of steps of every preset's timestep and of those that divide 50 us
    (model/README.md): a 50 us grid, whose 1.30 and 1.40 ms give -8.0 % and +15.9 %. Under the
    shipped phase strides its best value, 1.35 ms, gives +5.4 %, so x's alpha1 band is 6 %.
    z's alpha1 follows from x's latency: its lighter slide settles sooner (measured -14.8 %),
    so its band is 25 %."""
    fx = identify(machine, "x")
    assert fx.alpha1 == pytest.approx(PAPER_ALPHA1, rel=0.06)
    assert fx.alpha2 == pytest.approx(PAPER_ALPHA2, rel=0.05)
    fz = identify(machine, "z")
    assert fz.alpha1 == pytest.approx(PAPER_ALPHA1, rel=0.25)
    assert fz.alpha2 == pytest.approx(PAPER_ALPHA2, rel=0.05)
    # the README quotes reproduce's identification (tools/readme_results.py copies REPORT.md's
    # table, which prints 4 significant digits): it must be this machine's
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = readme.split("<!-- reproduce:begin -->")[1].split("<!-- reproduce:end -->")[0]
    for axis, fit in (("x", fx), ("z", fz)):
        row = next(line for line in block.splitlines() if line.startswith(f"| {axis} |"))
        quoted = [c.strip() for c in row.strip("| ").split("|")][1:3]
        assert quoted == [f"{fit.alpha1:.4g}", f"{fit.alpha2:.4g}"], (
            f"README.md's identified {axis} values are stale: run tools/readme_results.py")

