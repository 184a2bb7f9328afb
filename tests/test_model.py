"""Model tier: the MJCF compiles, has the paper's size and mass, names, and steps cleanly."""

import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from microlathe_sim import (
    AXES,
    Machine,
    MachineParams,
    MicrolatheError,
    ModelError,
    RunConfig,
    ServoLoop,
)
from microlathe_sim.machine import default_model_path

REPO = Path(__file__).resolve().parents[1]


def _aabb_mm(model):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    for g in range(model.ngeom):
        if model.geom_group[g] > 2:  # hidden internal parts (the rotor inside the motor)
            continue
        c, h = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        world = (data.geom_xmat[g].reshape(3, 3) @ (corners * h + c).T).T + data.geom_xpos[g]
        lo, hi = np.minimum(lo, world.min(0)), np.maximum(hi, world.max(0))
    return (hi - lo) * 1e3


def test_outer_size_and_mass_match_the_paper(machine):
    # paper: 32.0 mm long (spindle axis, world Y), 25.0 mm wide (X), 30.5 mm high (Z), 100 g
    size = _aabb_mm(machine.model)
    # the model is built to these sizes exactly (model/README.md): 1 um and 0.1 g tolerances
    # are the float rounding of the geoms' half-sizes and the mass sum
    np.testing.assert_allclose(size, [25.0, 32.0, 30.5], atol=1e-3)
    assert machine.total_mass_kg() == pytest.approx(0.09997, abs=1e-4)


def test_named_elements_exist(machine):
    m = machine.model
    for axis in AXES:
        for kind, name in [(mujoco.mjtObj.mjOBJ_BODY, f"{axis}_main"),
                           (mujoco.mjtObj.mjOBJ_BODY, f"{axis}_clamp"),
                           (mujoco.mjtObj.mjOBJ_JOINT, f"{axis}_main"),
                           (mujoco.mjtObj.mjOBJ_ACTUATOR, f"{axis}_feed_pzt"),
                           (mujoco.mjtObj.mjOBJ_GEOM, f"{axis}_clamp_pzt")]:
            assert mujoco.mj_name2id(m, kind, name) >= 0, name
    for kind, name in [(mujoco.mjtObj.mjOBJ_JOINT, "spindle"),
                       (mujoco.mjtObj.mjOBJ_ACTUATOR, "spindle_motor"),
                       (mujoco.mjtObj.mjOBJ_SENSOR, "spindle_speed"),
                       (mujoco.mjtObj.mjOBJ_GEOM, "workpiece"),
                       (mujoco.mjtObj.mjOBJ_GEOM, "diamond_tool")]:
        assert mujoco.mj_name2id(m, kind, name) >= 0, name
    assert (REPO / "model" / "scene.xml").is_file()
    scene = mujoco.MjModel.from_xml_path(str(REPO / "model" / "scene.xml"))
    # the pre-sliding elements are added at load (tendons, no body), not written in the file
    elements = sum("_contact" in m.tendon(i).name for i in range(m.ntendon))
    assert elements == 2 * 2 * len(AXES)  # two under each main slide and clamping stage
    assert scene.ntendon == m.ntendon - elements
    assert scene.nbody == m.nbody and scene.ncam >= 1


def test_friction_values_follow_the_design(machine):
    d, m = machine.design, machine.model
    for axis in AXES:
        ids = machine.axis[axis]
        # countering guide-ways: two faces, each with the preload as normal force
        assert ids.main_friction.read(m) == pytest.approx(2 * d.guide_friction * 3.0)
        assert ids.clamp_friction.read(m) == pytest.approx(
            2 * d.guide_friction * d.clamp_force_n)
        # with pre-sliding the friction sits in the elements' tendons, none on the joints
        assert m.dof_frictionloss[ids.main_dof] == 0.0 and len(ids.main_friction.tendons) == 2
    assert d.guide_preload_n == 3.0 and d.encoder_resolution_m == pytest.approx(62.5e-9)


def test_overrides_are_applied_through_the_spec():
    mach = Machine.load(params=MachineParams(guide_friction=0.3, guide_preload_n=4.0,
                                             pzt_stiffness_n_per_m=2e7, slide_mass_kg=0.02))
    ids = mach.axis["x"]
    assert ids.main_friction.read(mach.model) == pytest.approx(2 * 0.3 * 4.0)
    assert mach.model.actuator_gainprm[ids.feed_actuator, 0] == 2e7
    assert mach.model.actuator_biasprm[ids.feed_actuator, 1] == -2e7
    assert mach.total_mass_kg() == pytest.approx(Machine.load().total_mass_kg() + 2 * 0.02
                                                 - 0.015 - 0.008)
    rebuilt = Machine.from_xml(mach.xml)
    assert rebuilt.axis["x"].main_friction.read(rebuilt.model) == pytest.approx(2.4)
    assert rebuilt.model.ntendon == mach.model.ntendon  # the elements are added once
    rigid = Machine.load(params=MachineParams(guide_presliding_um=0.0))
    assert rigid.model.dof_frictionloss[rigid.axis["x"].main_dof] == pytest.approx(1.2)


@pytest.mark.parametrize("bad", [{"guide_friction": 0.0}, {"slide_mass_kg": -1.0},
                                 {"pzt_stiffness_n_per_m": float("nan")},
                                 {"pzt_hysteresis_ratio": 0.7},
                                 {"pzt_hysteresis_ratio": 0.47}, {"timestep_s": 3e-5}])
def test_unphysical_parameters_are_refused(bad):
    with pytest.raises(ModelError, match=next(iter(bad))):
        MachineParams(**bad)


def test_missing_and_broken_model_files(tmp_path):
    with pytest.raises(ModelError, match="does not exist"):
        Machine.load(tmp_path / "nope.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco>\n<worldbody>\n<bogus/>\n</worldbody>\n</mujoco>\n")
    with pytest.raises(ModelError, match="line 3") as info:
        Machine.load(bad)
    assert "\n" not in str(info.value)
    with pytest.raises(ModelError, match="does not divide"):
        Machine.load(params=MachineParams(timestep_s=2.4e-6))  # 1.25 ms / 2.4 us = 520.8


class _Random:
    def __init__(self, rng):
        self.rng = rng

    def reset(self):
        pass

    def update(self, reference_um, measured_um):
        return float(self.rng.uniform(-3, 3))


def test_steps_under_random_commands_without_warnings(machine):
    rng = np.random.default_rng(5)
    data = mujoco.MjData(machine.model)
    mujoco.mj_forward(machine.model, data)
    result = ServoLoop(machine, RunConfig(duration_s=0.3)).run(
        {a: _Random(rng) for a in AXES}, data=data)
    assert [int(w.number) for w in data.warning] == [0] * len(data.warning)
    assert np.all(np.isfinite(result.qpos))
    assert set(np.unique(result.axes["x"].mode[:-1])) >= {1, 2}  # fine and step cycles both ran


@pytest.mark.cli
def test_model_ships_with_the_installed_package(tmp_path):
    """From outside the checkout, the importable package finds, compiles and steps its model."""
    code = ("import microlathe_sim, mujoco; from microlathe_sim.machine import default_model_path;"
            "p = default_model_path(); m = mujoco.MjModel.from_xml_path(str(p));"
            "d = mujoco.MjData(m); mujoco.mj_step(m, d, nstep=10);"
            "print(microlathe_sim.__file__); print(p)")
    out = subprocess.run([sys.executable, "-I", "-c", code], cwd=tmp_path,
                         capture_output=True, text=True)
    if out.returncode != 0 and "No module named" in out.stderr:
        pytest.skip("microlathe is not installed in this environment")
    assert out.returncode == 0, out.stderr
    pkg_file, model_path = (Path(s) for s in out.stdout.split())
    if REPO not in pkg_file.parents:  # a real (non-editable) install: model inside the package
        assert pkg_file.parent in model_path.parents
    assert model_path.name == "microlathe.xml"
    assert default_model_path().is_file()


@pytest.mark.parametrize("preset, dt, integrator, solver, presliding", [
    ("default", 2.5e-6, "EULER", "NEWTON", 0.5e-6),
    ("reference", 0.625e-6, "EULER", "NEWTON", 0.5e-6),
    ("coarse", 5e-6, "EULER", "NEWTON", 0.5e-6),
    ("fast", 1e-5, "IMPLICITFAST", "PGS", 0.0)])
def test_each_preset_compiles_the_stepping_it_documents(preset, dt, integrator, solver,
                                                        presliding):
    """sim.preset as model/README.md ("Timestep and solver") documents it, read back from
    MuJoCo's compiled options; an explicit timestep or pre-sliding distance overrides it, and
    rigid contacts are stepped with implicitfast whatever the preset."""
    mach = Machine.load(params=MachineParams(preset=preset))
    opt = mach.model.opt
    assert opt.timestep == pytest.approx(dt, rel=1e-12)
    assert opt.integrator == getattr(mujoco.mjtIntegrator, f"mjINT_{integrator}")
    assert opt.solver == getattr(mujoco.mjtSolver, f"mjSOL_{solver}")
    assert mach.design.guide_presliding_m == pytest.approx(presliding)
    assert mach.params.preset == preset
    own = Machine.load(params=MachineParams(preset=preset, timestep_s=1.25e-6,
                                            guide_presliding_um=0.0))
    assert own.model.opt.timestep == pytest.approx(1.25e-6, rel=1e-12)
    assert own.model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert own.design.guide_presliding_m == 0.0


@pytest.mark.parametrize("params", [
    *({"preset": p} for p in ("default", "reference", "coarse", "fast")),
    *({"timestep_s": dt} for dt in (6.25e-6, 1.25e-5, 2.5e-5))])
def test_the_models_latency_is_whole_timesteps_at_every_preset(params):
    """The servo loop splits a cycle at the command latency, so the model's latency must be a
    whole number of steps of every preset's timestep and of the common larger ones (those that
    divide 50 us; model/README.md: why it is 1.35 ms and not a finer fit): a latency of
    1.345 ms loads, but the fast preset's loop refuses it. A timestep that only divides the
    quarter cycle (15.625 us: 86.4 steps of latency) is refused by the loop, naming both."""
    machine = Machine.load(params=MachineParams(**params))
    latency = machine.design.drive_command_latency_s
    steps = latency / machine.timestep_s
    assert steps == pytest.approx(round(steps), abs=1e-6), (latency, machine.timestep_s)
    ServoLoop(machine, RunConfig(duration_s=machine.cycle_period_s))  # the loop accepts it


def test_a_timestep_the_models_latency_is_not_whole_steps_of_is_refused_naming_both():
    machine = Machine.load(params=MachineParams(timestep_s=15.625e-6))
    with pytest.raises(MicrolatheError) as info:
        ServoLoop(machine, RunConfig(duration_s=machine.cycle_period_s))
    msg = str(info.value)
    assert "command_latency_s=0.00135" in msg and "1.5625e-05" in msg and "\n" not in msg


def test_an_unknown_preset_is_refused():
    with pytest.raises(ModelError, match="preset must be one of default, reference"):
        MachineParams(preset="turbo")


def test_the_python_api_and_the_registry_refuse_the_same_machine_values():
    """One source of bounds: every machine setting of the registry (what --set and a study
    check) and MachineParams (what Python builds) accept its range's ends and refuse a value
    just beyond them, alike (the hysteresis ratio's upper end once differed: 0.45 and 0.5)."""
    import math
    import re

    from microlathe_sim.settings import REGISTRY

    checked = 0
    for p in REGISTRY.values():
        if p.target != "machine" or p.kind != "float":
            continue
        inside = [v for v in (p.lower, p.upper) if v is not None
                  and not (v == p.lower and p.lower_open)]
        outside = ([p.upper * (1 + 1e-9)] if p.upper is not None else []) + (
            [p.lower - max(abs(p.lower), 1.0) * 1e-9] if p.lower is not None else [])
        if p.lower is not None and p.lower_open:
            outside.append(p.lower)
        for v in inside:
            MachineParams(**{p.field: v})
            p.parse(str(v))
        for v in outside:
            with pytest.raises(ModelError, match=p.field):
                MachineParams(**{p.field: v})
            with pytest.raises(Exception, match=re.escape(p.name)):
                p.parse(repr(v))
        assert math.isfinite(p.upper)
        checked += 1
    assert checked >= 12


def test_the_rated_spindle_speed_is_the_motors_no_load_speed():
    """The one rated speed (what a programmed rpm is turned into volts by): the motor's
    no-load speed at its nominal voltage, gain/damping x V, which the paper gives as 15,000
    rpm; run at that voltage the spindle settles there (its time constant is tens of ms)."""
    import mujoco

    mach = Machine.load()
    motor = mach.spindle_motor()
    assert mach.spindle_rated_rpm == pytest.approx(
        motor["no_load_speed_rad_s"] * 60 / (2 * np.pi), rel=1e-12)
    assert mach.spindle_rated_rpm == pytest.approx(15000.0, rel=1e-4)  # the paper's figure
    m, d = mach.model, mujoco.MjData(mach.model)
    d.ctrl[mach.spindle_actuator] = float(mach.spindle_voltage_for(mach.spindle_rated_rpm))
    mujoco.mj_step(m, d, int(round(10 * motor["time_constant_s"] / m.opt.timestep)))
    rpm = d.qvel[mach.spindle_dof] * 60 / (2 * np.pi)
    assert rpm == pytest.approx(mach.spindle_rated_rpm, rel=1e-3)  # e^-10 of the way left
