"""Physics tier: holding, feed rate, timestep convergence, fine positioning, spindle."""

import numpy as np
import pytest

from controllers import OpenLoop, Playback
from microlathe_sim import AXES, RunConfig, ServoLoop
from microlathe_sim.machine.drive import FINE, STEP
from microlathe_sim.servo import full_stroke_command

PAPER_FEED_MM_S = 0.4  # [paper] 200 Hz cycle, 0.4 mm/s


def _full_command(machine, cfg):
    return full_stroke_command(machine, cfg)


@pytest.mark.parametrize("friction", ["native", "stribeck"])
@pytest.mark.slow
def test_holding_drift_below_one_nanometre(machine, friction):
    """Drive idle, clamps engaged: after some steps (the feed PZTs still loaded by the last
    push, the spindle running up) the true position drifts by less than 1 nm in 1 s, with the
    shipped pre-sliding contacts, and with breakaway on too (the Stribeck mode)."""
    assert machine.design.guide_presliding_m > 0
    cfg = RunConfig(duration_s=1.1, friction=friction)
    u = _full_command(machine, cfg)
    fine = 0.2 / cfg.resolve(machine).command_gain_um
    pushes = [u] * 10 + [-u] * 3 + [fine]  # end on a fine move
    r = ServoLoop(machine, cfg).run({a: Playback(commands=pushes) for a in AXES})
    # the last command's cycle ends one latency (1.75 ms) into the next period, and the slide
    # then settles on its contacts' elements (no damping of their own: measured 0.85 nm on x,
    # 2.9 nm with breakaway on, done within 15 ms); the drift is measured from 10 ms later
    start = len(pushes) + 3
    assert r.time_s[-1] - r.time_s[start] >= 1.0
    for axis in AXES:
        x = r.axes[axis].true_um[start:]
        assert abs(x[0]) > 10.0  # it really moved before holding
        assert abs(x[-1] - x[0]) * 1e3 < 1.0, axis
        assert np.max(np.abs(x - x[0])) * 1e3 < 1.0, axis


@pytest.mark.parametrize("axis", AXES)
@pytest.mark.parametrize("sign", [1, -1])
@pytest.mark.parametrize("sequence", ["smooth", "threshold"])
def test_full_stroke_feeds_at_the_papers_rate(machine, axis, sign, sequence):
    cfg = RunConfig(duration_s=0.5, drive_sequence=sequence)
    u = sign * full_stroke_command(machine, cfg, axis)
    r = ServoLoop(machine, cfg).run({axis: OpenLoop(command=u)})
    x = r.axes[axis].true_um
    velocity_mm_s = (x[-1] - x[0]) * 1e-3 / r.sim_s
    # 6 %: the swing is calibrated to the paper's feed as the mean of both axes under the
    # smooth sequence (model/README: x 4.8 % fast, z 4.8 % slow); the threshold sequence's full
    # step is the same swing, one step a cycle, not calibrated: 12 % (measured x +8.9 %)
    band = 0.06 if sequence == "smooth" else 0.12
    assert sign * velocity_mm_s == pytest.approx(PAPER_FEED_MM_S, rel=band)
    modes = r.axes[axis].mode[:-1]
    if sequence == "threshold":
        assert np.all(modes == STEP)
    else:  # a fine move of the full move fits in the PZT's range after each step
        assert set(modes) == {FINE, STEP} and np.all(modes[1:] != modes[:-1])
    # no back-slip: the slide never moves against the feed direction between samples
    assert np.all(sign * np.diff(x) > 0)
    other = r.axes["z" if axis == "x" else "x"].true_um
    assert np.max(np.abs(other)) < 1e-3  # the idle axis stays put (below 1 nm)


@pytest.mark.parametrize("move_um", [0.05, 0.2, 0.3, 0.39])
def test_fine_positioning_ends_within_the_dead_band(machine_rigid, move_um):
    """Rigid contacts (pre-sliding off): the dead band of the force balance, F / k."""
    mach = machine_rigid
    cfg = RunConfig(duration_s=0.1, hysteresis=False)
    u = move_um / cfg.resolve(mach).command_gain_um
    r = ServoLoop(mach, cfg).run({"x": Playback(commands=[u] + [0.0] * 9 + [-u] + [0.0] * 9)})
    x = r.axes["x"].true_um
    band_um = mach.design.dead_band_m * 1e6  # main friction / PZT stiffness = 0.12 um
    assert r.axes["x"].mode[0] == 1 and r.axes["x"].mode[10] == 1  # fine mode, clamp engaged
    assert abs(x[10] - move_um) <= band_um + 0.01  # forward move
    assert abs(x[20] - 0.0) <= band_um + 0.01  # back again, after a reversal
    assert x[10] <= move_um + 0.01  # friction only ever shortens the move
    if move_um < band_um:  # inside the band the slide does not move at all
        assert abs(x[10]) < 1e-3


def test_shorter_commands_give_proportionally_shorter_steps(machine_rigid):
    """Rigid contacts, no hysteresis: the step is affine in the commanded move, slope ~1,
    offset -F/k (the spring-back of the PZT). With pre-sliding the offset grows by the
    contacts' spring-back (tests/test_presliding.py)."""
    mach = machine_rigid
    cfg = RunConfig(duration_s=0.1, hysteresis=False, drive_sequence="threshold")
    full = _full_command(mach, cfg)
    moves, steps = [], []
    for fraction in (0.3, 0.5, 0.75, 1.0):
        r = ServoLoop(mach, cfg).run({"x": OpenLoop(command=fraction * full)})
        moves.append(r.axes["x"].move_um[0])
        steps.append(np.mean(np.diff(r.axes["x"].true_um)[2:]))
    slope, offset = np.polyfit(moves, steps, 1)
    residual = np.array(steps) - (slope * np.array(moves) + offset)
    assert np.max(np.abs(residual)) < 0.01
    assert slope == pytest.approx(1.0, abs=0.06)
    assert -offset == pytest.approx(mach.design.dead_band_m * 1e6, rel=0.3)


def test_spindle_runs_up_to_15000_rpm_with_the_motor_time_constant(machine):
    motor = machine.spindle_motor()
    tau = motor["time_constant_s"]
    r = ServoLoop(machine, RunConfig(duration_s=8 * tau // 0.005 * 0.005 + 0.005)).run({})
    w_inf = motor["no_load_speed_rad_s"]
    assert r.spindle_speed_rpm[-1] == pytest.approx(15000, rel=0.05)
    expected = w_inf * (1 - np.exp(-r.time_s / tau))
    assert np.max(np.abs(r.spindle_speed_rad_s - expected)) < 0.01 * w_inf
    # the mechanical time constant J R / (Kt Ke) is that of a 1.2 W class coreless motor
    assert 0.005 < tau < 0.05
