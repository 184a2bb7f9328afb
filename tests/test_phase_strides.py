"""Phase strides (``sim.phase_strides``): each drive phase stepped at its own multiple of the
timestep. The oracle of the stepping is a replay written here from MuJoCo's own calls (the
drive's plans, the model's timestep set per phase, one ``mj_step`` per phase), sharing nothing
with the servo loop's stepping; the accuracy of the shipped strides against the exact
Maxwell-slip law is tests/test_friction_reference.py's."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from helpers import microlathe

from controllers import OpenLoop
from microlathe_sim import Machine, MachineParams, RunConfig, ServoLoop
from microlathe_sim.errors import ModelError
from microlathe_sim.machine.drive import StepFeedDrive
from microlathe_sim.servo import full_stroke_command

CYCLES = 6


@pytest.fixture(scope="module")
def machine():
    return Machine.load(params=MachineParams(pzt_hysteresis=False))


def test_the_shipped_model_steps_the_release_finely_and_the_rest_at_twice_the_timestep(machine):
    assert machine.phase_strides == (1, 2, 2, 2)
    n = machine.steps_per_phase
    assert machine.physics_steps_per_cycle() == n + 3 * (n // 2)
    # a worker rebuilds the machine from its XML: the strides travel with it, an override too
    assert Machine.from_xml(machine.xml).phase_strides == (1, 2, 2, 2)
    fine = Machine.load(params=MachineParams(phase_strides="1,1,1,1"))
    assert Machine.from_xml(fine.xml).phase_strides == (1, 1, 1, 1)
    # an explicit timestep steps every phase at it; the presets that set one do likewise
    assert Machine.load(params=MachineParams(timestep_s=1.25e-6)).phase_strides == (1, 1, 1, 1)
    for preset in ("reference", "coarse", "fast"):
        assert Machine.load(params=MachineParams(preset=preset)).phase_strides == (1, 1, 1, 1)
    # rigid contacts step every phase at the timestep (their friction rows follow it)
    assert Machine.load(params=MachineParams(guide_presliding_um=0)).phase_strides == (1,) * 4


def _replay(machine: Machine, u: float, cycles: int) -> tuple[np.ndarray, float]:
    """The open-loop run of ``u`` on x (and -u on z), no latency, the spindle at its nominal
    voltage: each phase's PZT rate and clamp friction written, the model's timestep set to
    the phase's stride, one mj_step call."""
    m = machine.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    d.ctrl[machine.spindle_actuator] = machine.design.spindle_voltage_v  # the spindle turns
    drives = {a: StepFeedDrive(machine.design, phase_s=machine.cycle_period_s / 4,
                               command_gain_um=1.32 if a == "x" else 1.41, fine_threshold_um=0.4,
                               hysteresis=False, sequence="threshold") for a in ("x", "z")}
    on, off = machine.design.clamp_engaged_friction_n, machine.design.clamp_released_friction_n
    dt, n = m.opt.timestep, machine.steps_per_phase
    for _ in range(cycles):
        plans = {"x": drives["x"].plan(u), "z": drives["z"].plan(-u)}
        for j, f in enumerate(machine.phase_strides):
            for a, p in plans.items():
                d.ctrl[machine.axis[a].feed_actuator] = p.rates_m_s[j]
                machine.axis[a].clamp_friction.write(m, on if p.clamp[j] else off)
            m.opt.timestep = f * dt
            mujoco.mj_step(m, d, nstep=n // f)
    m.opt.timestep = dt
    machine.axis["x"].clamp_friction.write(m, on)
    machine.axis["z"].clamp_friction.write(m, on)
    return d.qpos.copy(), d.time


def test_the_loop_steps_each_phase_as_a_replay_of_mujoco_calls(machine):
    cfg = RunConfig(duration_s=CYCLES * 0.005, hysteresis=False, command_latency_s=0.0,
                    drive_sequence="threshold", command_gain_um=1.32, command_gain_z_um=1.41,
                    fine_threshold_um=0.4)
    u = full_stroke_command(machine, cfg)
    loop = ServoLoop(machine, cfg)
    result = loop.run({"x": OpenLoop(command=u), "z": OpenLoop(command=-u)})
    qpos, t = _replay(machine, u, CYCLES)
    # the same MuJoCo calls in the same order: the same floating-point numbers
    np.testing.assert_array_equal(result.qpos[-1], qpos)
    assert loop.data.time == t
    # the span of time is the run's: 1250 steps a cycle covered its 5 ms (rounding of the
    # summed steps only: 1e-15 s)
    assert t == pytest.approx(CYCLES * 0.005, abs=1e-12)
    assert result.phase_strides == (1, 2, 2, 2)
    # and the strides matter: the finely stepped replay is another run (by about 0.3 % of a
    # 2 um step: 1 nm and more)
    fine = Machine.load(params=MachineParams(pzt_hysteresis=False, phase_strides="1,1,1,1"))
    q_fine, _ = _replay(fine, u, CYCLES)
    assert np.max(np.abs(q_fine[:4] - qpos[:4])) > 1e-9


def test_a_latency_that_splits_a_phase_unevenly_keeps_the_time(machine):
    """A latency of an odd number of timesteps ends the cycle's first part inside a phase of
    stride 2 at an odd step: the remainder is stepped at the timestep, and the run's physics
    time is still the servo instants' (to rounding)."""
    dt = machine.timestep_s
    cfg = RunConfig(duration_s=0.03, command_latency_s=541 * dt)
    loop = ServoLoop(machine, cfg)
    result = loop.run({"x": OpenLoop(command=0.5)})
    assert loop.data.time == pytest.approx(result.time_s[-1], abs=1e-12)
    assert machine.model.opt.timestep == dt  # the model's own timestep is left as it was


@pytest.mark.parametrize(("value", "needle"), [
    ("1,2,2", "sim.phase_strides"),
    ("1,3,2,2", "stride 3 does not divide the phase's 500 timesteps"),
    ("1,20,2,2", "above 2.5e-05 s"),
])
def test_bad_strides_give_one_line_and_exit_code_2(value, needle):
    out = microlathe("feed", "--duration", "0.01", "--set", f"sim.phase_strides={value}",
                     check=False)
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2 and len(lines) == 1 and needle in lines[0], out.stderr


def test_strides_with_rigid_contacts_are_refused():
    with pytest.raises(ModelError, match="needs pre-sliding contacts"):
        Machine.load(params=MachineParams(guide_presliding_um=0, phase_strides="1,2,2,2"))
