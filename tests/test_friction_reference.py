"""The drive against an independent solver of the same axis (tests/reference_axis.py: rigid
Coulomb friction, scipy phase by phase with stick/slip events; it shares only the design
values with the simulator). Hysteresis off; open loop; no command latency (it only shifts the
cycle in time)."""

import pytest
from reference_axis import Axis, mean_step_um

from controllers import OpenLoop
from microlathe_sim import Machine, MachineParams, RunConfig, ServoLoop
from microlathe_sim.servo import full_stroke_command

CYCLES, SKIP = 20, 4  # mean over cycles 4..20: the first steps start from an unloaded PZT


def design_axis(machine, axis) -> Axis:
    """The design values of one axis, read from the compiled model (masses include what each
    slide carries: the z slide and the spindle ride on the x main slide)."""
    m, d, ids = machine.model, machine.design, machine.axis[axis]
    act = ids.feed_actuator
    return Axis(
        m_main=float(m.body_subtreemass[m.body(f"{axis}_main").id] + m.dof_armature[ids.main_dof]),
        m_stage=float(m.body_subtreemass[m.body(f"{axis}_clamp").id]
                      + m.dof_armature[ids.clamp_dof]),
        k=float(m.actuator_gainprm[act, 0]), c=-float(m.actuator_biasprm[act, 2]),
        friction_main=d.main_friction_n, friction_on=d.clamp_engaged_friction_n,
        friction_off=d.clamp_released_friction_n, phase_s=machine.cycle_period_s / 4)


def simulated_step_um(machine, axis, fraction):
    cfg = RunConfig(duration_s=CYCLES * 0.005, hysteresis=False, command_latency_s=0.0)
    u = fraction * full_stroke_command(machine, cfg)
    tr = ServoLoop(machine, cfg).run({axis: OpenLoop(command=u)}).axes[axis]
    return (tr.true_um[CYCLES] - tr.true_um[SKIP]) / (CYCLES - SKIP), tr.move_um[0] * 1e-6


@pytest.fixture(scope="module")
def shipped():
    return Machine.load(params=MachineParams(pzt_hysteresis=False))


@pytest.fixture(scope="module")
def fine():
    """The shipped model at dt / 4, the friction time constant following it (2 dt)."""
    return Machine.load(params=MachineParams(pzt_hysteresis=False, timestep_s=2.5e-6))


def test_the_friction_time_constant_follows_the_timestep(shipped, fine):
    for mach in (shipped, fine):
        for axis in ("x", "z"):
            for dof in (mach.axis[axis].main_dof, mach.axis[axis].clamp_dof):
                assert mach.model.dof_solref[dof, 0] == pytest.approx(2 * mach.timestep_s)


@pytest.mark.parametrize("axis", ["x", "z"])
@pytest.mark.parametrize("fraction", [0.25, 0.5, 1.0])
def test_the_step_converges_to_the_independent_reference(shipped, fine, axis, fraction):
    """At dt / 4 the mean step agrees with rigid Coulomb friction within 0.1 % (measured
    0.003-0.045 %); at the shipped 10 us it is 0.3-0.6 % long (measured +0.38 % x and +0.49 %
    z at full stroke, +0.45 % and +0.59 % at a quarter stroke). Cause, measured in the
    physics-rate trace: implicitfast integrates the PZT damping implicitly while the friction
    rows are solved against the bare mass matrix, so each step a sticking clamping stage keeps
    dt c / (m + dt c) = 29 % (x) of its velocity and coasts a few nanometres. This test pins
    both figures: a change of the model, the drive or MuJoCo that moves them shows here."""
    coarse, move = simulated_step_um(shipped, axis, fraction)
    refined, move_fine = simulated_step_um(fine, axis, fraction)
    assert move_fine == pytest.approx(move, rel=1e-12)
    ref = mean_step_um(design_axis(shipped, axis), move, CYCLES, SKIP)
    assert refined == pytest.approx(ref, rel=1e-3)
    assert 0.2e-2 < coarse / ref - 1 < 0.7e-2


def test_the_reference_solver_on_cases_with_known_answers():
    """The reference itself. A main slide held by 1000 N never moves. With a frictionless
    main slide and a clamp that never releases (the stage is held by 1000 N), the slide follows
    the extension: the net advance over a whole cycle is zero (release ramp -d, push +d)."""
    held = Axis(m_main=0.04, m_stage=0.002, k=1e7, c=100.0, friction_main=1e3,
                friction_on=1e3, friction_off=0.04, phase_s=1.25e-3)
    assert mean_step_um(held, 1e-6, cycles=6, skip=2) == pytest.approx(0.0, abs=1e-9)
    free = Axis(m_main=0.04, m_stage=0.002, k=1e7, c=100.0, friction_main=0.0,
                friction_on=1e3, friction_off=1e3, phase_s=1.25e-3)
    # 1e-5 um: the ringing of the free slide (2.5 kHz, damping ratio 0.04) decays to that
    assert mean_step_um(free, 1e-6, cycles=6, skip=2) == pytest.approx(0.0, abs=1e-5)
