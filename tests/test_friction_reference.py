"""The drive against an independent solver of the same axis (tests/reference_axis.py: rigid
Coulomb friction, or massless Maxwell-slip elements, scipy phase by phase between stick/slip
events, no timestep; it shares only the design values with the simulator). Hysteresis off;
open loop; no command latency (it only shifts the cycle in time)."""

from pathlib import Path

import mujoco
import pytest
from reference_axis import Axis, mean_step_um, presliding_mean_step_um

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
        friction_off=d.clamp_released_friction_n, phase_s=machine.cycle_period_s / 4,
        presliding_m=d.guide_presliding_m)


def simulated_step_um(machine, axis, fraction):
    cfg = RunConfig(duration_s=CYCLES * 0.005, hysteresis=False, command_latency_s=0.0,
                    drive_sequence="threshold")  # every cycle a step of the commanded swing
    u = fraction * full_stroke_command(machine, cfg)
    tr = ServoLoop(machine, cfg).run({axis: OpenLoop(command=u)}).axes[axis]
    return (tr.true_um[CYCLES] - tr.true_um[SKIP]) / (CYCLES - SKIP), tr.move_um[0] * 1e-6


@pytest.fixture(scope="module")
def shipped():
    return Machine.load(params=MachineParams(pzt_hysteresis=False, guide_presliding_um=0.0))


@pytest.fixture(scope="module")
def refined():
    """The shipped model at dt / 2 and dt / 4, its friction settings following the timestep."""
    dt = Machine.load().timestep_s
    return {n: Machine.load(params=MachineParams(pzt_hysteresis=False, guide_presliding_um=0.0,
                                                 timestep_s=dt / n))
            for n in (2, 4)}


def test_a_sticking_friction_row_stops_its_dof_in_one_step(shipped, refined):
    """The friction time constant is set so that a sticking row stops its dof in one step,
    whatever MuJoCo integrates implicitly: semi-implicit Euler (the shipped integrator) and
    implicitfast (the ``fast`` preset; MuJoCo 4.2 integrates the feed PZT's cross-branch
    damping explicitly there, earlier releases partly implicitly). The oracle is the step
    itself: a slide or stage given a velocity far below what its friction can stop keeps
    only 1 - dmax = 1e-4 of it (solimpfriction's dmax 0.9999); a time constant 10 % long
    leaves about 9 %, so the bound 1e-3 separates the two by two orders of magnitude."""
    fast = Machine.load(params=MachineParams(pzt_hysteresis=False, preset="fast"))
    assert fast.model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for mach in (shipped, *refined.values(), fast):
        m = mach.model
        for axis in ("x", "z"):
            ids = mach.axis[axis]
            for dof in (ids.main_dof, ids.clamp_dof):
                d = mujoco.MjData(m)
                mujoco.mj_forward(m, d)
                d.qvel[dof] = 1e-5  # m/s: m v / dt is under 0.2 N, far below the friction
                mujoco.mj_step(m, d)
                assert abs(d.qvel[dof]) < 1e-3 * 1e-5, (axis, dof, mach.timestep_s)


@pytest.mark.parametrize("axis", ["x", "z"])
@pytest.mark.parametrize("fraction", [0.25, 0.5, 1.0])
def test_the_step_converges_to_the_independent_reference(shipped, refined, axis, fraction):
    """Rigid contacts: the mean step at the shipped timestep, at dt / 2 and at dt / 4 agrees
    with rigid Coulomb friction within 0.1 % (tools/friction_convergence.py prints the table,
    model/README.md records it)."""
    coarse, move = simulated_step_um(shipped, axis, fraction)
    ref = mean_step_um(design_axis(shipped, axis), move, CYCLES, SKIP)
    assert coarse == pytest.approx(ref, rel=1e-3)
    for mach in refined.values():
        finer, move_fine = simulated_step_um(mach, axis, fraction)
        assert move_fine == pytest.approx(move, rel=1e-12)
        assert finer == pytest.approx(ref, rel=1e-3)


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


# -- pre-sliding: the elasto-plastic elements against the exact Maxwell-slip law --------------

@pytest.fixture(scope="module")
def presliding():
    return Machine.load(params=MachineParams(pzt_hysteresis=False))


@pytest.mark.parametrize("axis", ["x", "z"])
def test_the_pre_sliding_machine_steps_as_the_exact_maxwell_slip_law(presliding, axis):
    """The shipped machine (2 elements per contact, the default preset: 2.5 us in the release,
    5 us in the other phases): a full step within 0.3 % and a quarter step within 5 nm of the
    same law solved exactly, issue 25's targets (measured at the 2.604 um swing -0.285 % /
    -0.005 % full on x / z, +2.00 nm / 0.00 nm quarter; the error is first order in the
    timestep, and stepping the release at 5 us too puts x at -0.48 %, beyond the band). Both
    directions: the reverse full step is the forward one mirrored (the machine is symmetric
    along its axis)."""
    design = design_axis(presliding, axis)
    assert design.presliding_m == pytest.approx(0.5e-6)
    full, move = simulated_step_um(presliding, axis, 1.0)
    assert full == pytest.approx(presliding_mean_step_um(design, move, CYCLES, SKIP), rel=3e-3)
    back, _ = simulated_step_um(presliding, axis, -1.0)
    assert back == pytest.approx(-full, rel=1e-9)
    quarter, move_q = simulated_step_um(presliding, axis, 0.25)
    exact_q = presliding_mean_step_um(design, move_q, CYCLES, SKIP)
    assert quarter == pytest.approx(exact_q, abs=5e-3)
    # the law is not the rigid one: the elements' spring-back takes 15-25 % of a full step
    assert full < 0.9 * mean_step_um(design, move, CYCLES, SKIP)
    # model/README.md quotes these errors (tools/friction_convergence.py --write): the quoted
    # row must be this run's, to its printed digits
    exact_full = presliding_mean_step_um(design, move, CYCLES, SKIP)
    cells = _readme_row("preset default")
    col = {"x": 0, "z": 3}[axis]
    assert cells[col] == f"{(quarter - exact_q) * 1e3:+.2f} nm"
    assert cells[col + 2] == f"{(full / exact_full - 1) * 100:+.3f} %"
    # and README.md's presets table (the same tool writes it) the same figures
    main = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = main.split("<!-- presets:begin -->")[1].split("<!-- presets:end -->")[0]
    row = next(line for line in block.splitlines() if line.startswith("| `default`"))
    full_cell, quarter_cell = [c.strip() for c in row.strip("| ").split("|")][2:4]
    side = {"x": 0, "z": 1}[axis]
    assert full_cell.split(" / ")[side] == cells[col + 2]
    assert quarter_cell.split(" / ")[side] == cells[col]


def _readme_row(label: str) -> list[str]:
    """The cells of the row of model/README.md's timestep table that starts with ``label``."""
    text = (Path(__file__).resolve().parents[1] / "model" / "README.md").read_text()
    block = text.split("<!-- friction_convergence:begin -->")[1].split(
        "<!-- friction_convergence:end -->")[0]
    for line in block.splitlines():
        if line.startswith(f"| {label}"):
            return [c.strip() for c in line.strip().strip("|").split("|")][1:]
    raise AssertionError(f"model/README.md has no row '{label}' in its timestep table")


def test_the_maxwell_slip_reference_on_cases_with_known_answers():
    """The pre-sliding reference itself. A main slide held by 1000 N never slides: it only
    deflects elastically and returns, so the net step is zero. As the pre-sliding distance
    shrinks the law tends to rigid Coulomb friction: the elements' spring-back, of the order of
    the distance, falls with it (measured 8.3 nm at 40 nm, 3.3 nm at 10 nm)."""
    held = Axis(m_main=0.04, m_stage=0.002, k=1e7, c=100.0, friction_main=1e3,
                friction_on=1e3, friction_off=0.04, phase_s=1.25e-3, presliding_m=0.5e-6)
    assert presliding_mean_step_um(held, 1e-6, cycles=6, skip=2) == pytest.approx(0.0, abs=1e-6)
    gaps = []
    for delta in (40e-9, 10e-9):
        ax = Axis(m_main=0.042, m_stage=0.0024, k=1e7, c=100.0, friction_main=1.2,
                  friction_on=4.0, friction_off=0.04, phase_s=1.25e-3, presliding_m=delta)
        rigid = mean_step_um(ax, 2.5e-6, cycles=8, skip=4)
        gaps.append(rigid - presliding_mean_step_um(ax, 2.5e-6, cycles=8, skip=4))
    assert 0 < gaps[1] < gaps[0] and gaps[1] < 5e-3  # um
