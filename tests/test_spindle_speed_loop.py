"""The spindle's speed loop: it holds the programmed speed under a cutting torque that stalls
the bare motor. Oracle: the motor's own torque-speed line (the constants read back from the
compiled actuator), and MuJoCo's spindle joint velocity."""

import numpy as np
import pytest

from controllers import OpenLoop
from microlathe_sim import Machine, RunConfig, ServoLoop

RPM = 600.0
FORCE_N = 1.0  # tangential, at the 1 mm radius of the 2 mm pin
RADIUS_M = 1e-3


ON_S = 0.1  # the cut starts once the spindle has run up (as after a program's G4 dwell)


class Torque:
    """A process that loads the spindle with a constant torque against its rotation from
    ``ON_S`` on (a chip resists the turning; it cannot drive the spindle)."""

    chunks_per_phase = 1

    def __init__(self, machine, torque_nm):
        self.dof, self.torque = machine.spindle_dof, torque_nm

    def before(self, m, d):
        on = d.time >= ON_S and d.qvel[self.dof] > 0
        d.qfrc_applied[self.dof] = -self.torque if on else 0.0

    def after(self, m, d):
        pass

    def end(self, m, d):
        d.qfrc_applied[self.dof] = 0.0


def _run(machine, loop_on: bool):
    cfg = RunConfig(duration_s=0.6, spindle_speed_loop=loop_on)
    n = int(round(cfg.duration_s / cfg.servo_period_s)) + 1
    volts = np.full(n, float(machine.spindle_voltage_for(RPM)))
    res = ServoLoop(machine, cfg).run({"x": OpenLoop(command=0.0)}, spindle_voltage_v=volts,
                                      process=Torque(machine, FORCE_N * RADIUS_M))
    return res.time_s, res.spindle_speed_rad_s * 60 / (2 * np.pi), res


@pytest.fixture(scope="module")
def machine():
    return Machine.load()


def test_the_speed_loop_holds_600_rpm_under_a_1_newton_cutting_force(machine):
    """The load as a step: it decelerates the spindle's 5e-8 kg m^2 at F r / J = 2e4 rad/s^2,
    which stops it within 3 ms, less than one 5 ms servo period, so no loop at the servo rate
    can prevent the dip (a real chip's force builds up as the tool engages); what the loop
    gives is the speed held once the load is steady, where the motor alone stalls."""
    t, rpm, res = _run(machine, True)
    # the load's step is rejected through the motor's own pole (tau = J / b, 26 ms), which
    # the PI's zero cancels: settled 0.3 s after the cut starts
    late = t >= ON_S + 0.3
    assert np.all(np.abs(rpm[late] / RPM - 1) < 0.02)
    # it needs T / g more than the no-load voltage, inside the motor's 6 V
    motor = machine.spindle_motor()
    need = (FORCE_N * RADIUS_M + motor["back_emf_damping_nm_s"] * RPM * 2 * np.pi / 60) \
        / motor["gain_nm_per_v"]
    applied = res.meta["spindle_voltage_v"][late]
    assert np.median(applied) == pytest.approx(need, rel=0.05)


def test_without_the_loop_the_motor_stalls_by_its_torque_speed_line(machine):
    """Voltage alone: the torque F r exceeds what the motor makes at 600 rpm, so it settles
    where g V - b w = F r, w = (g V - F r) / b < 0: it stops (and would turn backwards; the
    chip cannot drive it, so here it runs backwards at that speed)."""
    t, rpm, _ = _run(machine, False)
    motor = machine.spindle_motor()
    v = float(machine.spindle_voltage_for(RPM))
    w = (motor["gain_nm_per_v"] * v - FORCE_N * RADIUS_M) / motor["back_emf_damping_nm_s"]
    assert w < 0
    assert rpm[-1] < 0.1 * RPM  # lost: the chip stops it (it cannot drive it backwards)


@pytest.mark.slow
def test_a_coarse_feed_cut_at_600_rpm_leaves_the_noses_cusps(tmp_path):
    """examples/coarse_feed.ngc, 30 um a revolution at 600 rpm, with PI: with the speed loop
    the spindle turns through the cut and the surface is the nose's cusps, Rt = f^2 / (8 r)
    (1.125 um for the 0.1 mm nose) and Ra = 4 Rt / (9 sqrt 3) of that parabola: the measured
    profile within the servo's own ripple (10 %); the feed made per turn of the spindle joint
    is the programmed 30 um. Without the loop the motor stalls in the chip."""
    from pathlib import Path

    from microlathe_sim.experiments.cutting import machine_program

    prog = Path(__file__).resolve().parents[1] / "examples" / "coarse_feed.ngc"
    m = machine_program(prog, "pi").metrics
    assert m["feed_per_rev_um"] == pytest.approx(30.0, rel=0.02)
    assert m["kinematic_rt_um"] == pytest.approx(30.0 ** 2 / (8 * 100.0), rel=0.05)
    assert m["rt_um"] == pytest.approx(m["kinematic_rt_um"], rel=0.1)
    assert m["ra_um"] == pytest.approx(m["kinematic_ra_um"], rel=0.1)
    stalled = machine_program(prog, "pi", settings={"spindle.speed_loop": False}).metrics
    assert stalled["spindle_droop_rpm"] > 0.9 * 600
