"""The compiled machine: the MJCF, its design values, and the named elements of each axis.

Physical values live in ``model/microlathe.xml`` (its ``<custom>`` numerics and the joint and
actuator numbers derived from them). :class:`MachineParams` overrides any of them for a run or a
sensitivity study; every override is applied to the ``MjSpec`` before compiling, so the compiled
model is always self-consistent (joint frictionloss = faces x mu x normal force, and so on).
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from microlathe_sim.errors import MicrolatheError, ModelError
from microlathe_sim.files import input_file
from microlathe_sim.machine.friction import (  # noqa: F401 - re-exported
    PRESLIDING_ELEMENTS,
    PRESLIDING_LAWS,
    FrictionSlots,
    add_presliding,
    element_stiffness,
    exact_friction_rows,
)
from microlathe_sim.parameters import machine_param

AXES = ("x", "z")
"""The two slides: ``x`` (lower, cross slide, world X) and ``z`` (upper, spindle axis, world Y)."""

_MODEL_FILE = "microlathe.xml"


def default_model_path() -> Path:
    """Path of the shipped MJCF: inside the installed package, else the checkout's ``model/``."""
    here = Path(__file__).resolve().parents[1]  # the microlathe_sim package
    for candidate in (here / "model" / _MODEL_FILE, here.parent / "model" / _MODEL_FILE):
        if candidate.is_file():
            return candidate
    raise ModelError(f"model file {_MODEL_FILE} not found beside the package ({here})")


@dataclass(frozen=True)
class MachineParams:
    """Overrides of the model's physical values; ``None`` keeps the value in the MJCF.

    Attributes (SI unless the name says otherwise):
        guide_friction: friction coefficient mu of the guide-ways (both slides and clamps).
        guide_preload_n: guide thrust (preload) P on each main slide [N].
        clamp_force_n: normal force of the engaged clamp PZT [N].
        clamp_release_force_n: residual normal force of the released clamp [N].
        pzt_stiffness_n_per_m: effective axial stiffness of each feed PZT [N/m].
        pzt_damping_n_s_per_m: internal damping of each feed PZT [N s/m].
        pzt_stroke_um: extension swing of a full step [um].
        pzt_hysteresis: ``False`` switches the feed PZT hysteresis off.
        pzt_hysteresis_ratio: loop width over excursion of the full-step hysteresis loop [-].
        slide_mass_kg: mass of each main slide's plate [kg] (the payload it carries is extra).
        encoder_resolution_um: encoder quantum [um].
        timestep_s: physics timestep [s]; must divide a quarter of the cycle period.
        guide_presliding_um: pre-sliding distance of every guide contact (main slides and
            clamping stages): the elastic displacement at the breakaway force [um]; 0 gives a
            rigid Coulomb contact.
        guide_static_ratio: breakaway (static) over kinetic friction [-]; 1 is static = kinetic.
            Simulated by the per-step Stribeck friction mode only (``RunConfig.friction``).
        guide_stribeck_velocity_mm_s: Stribeck velocity of the friction's fall from the
            breakaway to the kinetic level [mm/s].
        guide_presliding_law: the pre-sliding curve's form (``guide.presliding_law``,
            :data:`~microlathe_sim.machine.friction.PRESLIDING_LAWS`); ``None`` = ``maxwell2``.
        preset: ``sim.preset``, the stepping choices (:data:`PRESETS`): ``default``,
            ``reference``, ``coarse`` or ``fast``; ``timestep_s``, ``guide_presliding_um``
            and ``phase_strides`` override it.
        phase_strides: ``sim.phase_strides``, the multiple of ``timestep_s`` each of the drive
            cycle's four phases is stepped at (:data:`PHASE_STRIDES_NUMERIC`), as 4 whole
            numbers or their text ``"1,2,2,2"``; ``None`` = the model's (or the preset's), or
            every phase at ``timestep_s`` when that is given.
    """

    guide_friction: float | None = None
    guide_preload_n: float | None = None
    clamp_force_n: float | None = None
    clamp_release_force_n: float | None = None
    pzt_stiffness_n_per_m: float | None = None
    pzt_damping_n_s_per_m: float | None = None
    pzt_stroke_um: float | None = None
    pzt_hysteresis: bool = True
    pzt_hysteresis_ratio: float | None = None
    slide_mass_kg: float | None = None
    encoder_resolution_um: float | None = None
    timestep_s: float | None = None
    guide_presliding_um: float | None = None
    guide_static_ratio: float | None = None
    guide_stribeck_velocity_mm_s: float | None = None
    guide_presliding_law: str | None = None
    preset: str = "default"
    phase_strides: tuple[int, ...] | str | None = None

    def __post_init__(self) -> None:
        if self.phase_strides is not None:
            object.__setattr__(self, "phase_strides", parse_strides(self.phase_strides))
        if self.guide_presliding_law not in (None, *PRESLIDING_LAWS):
            raise ModelError(f"parameter guide_presliding_law must be one of "
                             f"{', '.join(PRESLIDING_LAWS)}, got {self.guide_presliding_law!r}")
        if self.preset not in PRESETS:
            raise ModelError(f"parameter preset must be one of {', '.join(PRESETS)}, "
                             f"got {self.preset!r}")
        for f in dataclasses.fields(self):
            value, param = getattr(self, f.name), machine_param(f.name)
            if value is None or param is None or param.kind != "float":
                continue
            # the registry's ranges, the command line's and a study's alike
            try:
                param.check_number(value, f"parameter {f.name}")
            except MicrolatheError as err:
                raise ModelError(str(err)) from None

    def replace(self, **changes) -> MachineParams:
        return dataclasses.replace(self, **changes)


PRESETS = {
    "default": {},
    "reference": {"timestep_s": 0.625e-6, "phase_strides": (1, 1, 1, 1)},
    "coarse": {"timestep_s": 5e-6, "phase_strides": (1, 1, 1, 1)},
    "fast": {"timestep_s": 1e-5, "guide_presliding_um": 0.0, "solver": "PGS",
             "integrator": "implicitfast", "phase_strides": (1, 1, 1, 1)},
}
"""``sim.preset``: the stepping choices a user makes knowingly (model/README.md, "Timestep and
solver", has each one's measured error). ``default``: the MJCF's own (pre-sliding elements,
Euler, 2.5 us in the release and 5 us in the other phases: its phase strides); ``reference``:
the same law at 0.625 us in every phase (converged); ``coarse``: the same law at 5 us in every
phase (the release's error doubled); ``fast``: rigid Coulomb contacts at
10 us with PGS, for exploratory studies. A setting given explicitly
(``sim.timestep_s``, ``guide.presliding_um``, ``sim.phase_strides``) overrides the preset's."""

PHASE_STRIDES_NUMERIC = "sim_phase_strides"
"""The model file's ``<numeric>`` of the phase strides: phase j of the drive cycle is stepped at
stride[j] x the timestep (model/README.md, "Timestep and solver": the shipped 1 2 2 2 steps the
release, where the clamping stage's elements change state many times a cycle, at 2.5 us and the
other three phases at 5 us). Absent: every phase at the timestep."""

def parse_strides(value) -> tuple[int, ...]:
    """Four phase strides from ``value`` (4 whole numbers >= 1, or their text "1,2,2,2")."""
    items = value.replace(",", " ").split() if isinstance(value, str) else list(value)
    try:
        numbers = [float(v) for v in items]
    except (TypeError, ValueError):
        numbers = []
    if len(numbers) != 4 or any(not n.is_integer() or n < 1 for n in numbers):
        raise ModelError(f"sim.phase_strides must be 4 whole numbers >= 1, one a phase "
                         f"of the drive cycle (e.g. 1,2,2,2), got {value!r}")
    return tuple(int(n) for n in numbers)


RIGID_INTEGRATOR = "implicitfast"
"""Rigid Coulomb contacts (``guide.presliding_um=0``) are stepped with ``implicitfast``: its
implicit PZT damping kept the light clamping stages stable up to 25 us before MuJoCo 4.2, which
integrates that cross-branch damping explicitly (12.5 us runs there; semi-implicit Euler, the
pre-sliding machine's, diverges at 25 us), and the friction rows are corrected for it
(:func:`exact_friction_rows`); model/README.md, "Timestep and solver"."""


@dataclass(frozen=True)
class AxisIds:
    """Indices of one axis's named elements in the compiled model."""

    main_qpos: int
    main_dof: int
    clamp_qpos: int
    clamp_dof: int
    feed_actuator: int
    feed_act: int
    main_friction: FrictionSlots
    clamp_friction: FrictionSlots


@dataclass(frozen=True)
class Design:
    """Resolved design values of the machine (after overrides), SI units."""

    guide_friction: float
    guide_preload_n: float
    guide_faces: float
    clamp_force_n: float
    clamp_release_force_n: float
    pzt_stroke_m: float
    pzt_range_m: float
    pzt_hysteresis_ratio: float
    pzt_stiffness_n_per_m: float
    encoder_resolution_m: float
    cycle_hz: float
    spindle_voltage_v: float
    drive_command_gain_um: float
    drive_command_latency_s: float
    drive_fine_threshold_um: float
    guide_presliding_m: float
    guide_static_ratio: float
    guide_stribeck_velocity_m_s: float
    feed_limit_m_s: float
    command_pulse_m: float
    drive_command_gain_z_um: float
    guide_presliding_law: str = "maxwell2"

    def command_gain_um(self, axis: str) -> float:
        """The calibrated commanded move per unit of u of ``axis``'s drive [um]."""
        return self.drive_command_gain_z_um if axis == "z" else self.drive_command_gain_um

    @property
    def main_friction_n(self) -> float:
        """Friction force that holds a main slide: faces x mu x P [N]."""
        return self.guide_faces * self.guide_friction * self.guide_preload_n

    @property
    def clamp_engaged_friction_n(self) -> float:
        return self.guide_faces * self.guide_friction * self.clamp_force_n

    @property
    def clamp_released_friction_n(self) -> float:
        return self.guide_faces * self.guide_friction * self.clamp_release_force_n

    @property
    def dead_band_m(self) -> float:
        """Half-width of the fine-positioning dead band, main friction / PZT stiffness [m]."""
        return self.main_friction_n / self.pzt_stiffness_n_per_m


_NUMERICS = (
    "guide_friction", "guide_preload_n", "guide_faces", "clamp_force_n", "clamp_release_force_n",
    "pzt_stroke_m", "pzt_range_m", "pzt_hysteresis_ratio", "encoder_resolution_m", "cycle_hz",
    "spindle_voltage_v", "drive_command_gain_um", "drive_command_latency_s",
    "drive_fine_threshold_um",
)
_OPTIONAL_NUMERICS = {  # absent from a model file: rigid Coulomb contacts, static = kinetic,
    # the paper's 0.4 mm/s drive speed and 0.1 um command pulse
    "guide_presliding_m": 0.0, "guide_static_ratio": 1.0, "guide_stribeck_velocity_m_s": 1e-3,
    "feed_limit_m_s": 4e-4, "command_pulse_m": 1e-7,
    "drive_command_gain_z_um": None,  # absent: the z drive has x's gain
}


def _phase_strides(spec, params: MachineParams, given: MachineParams, values: dict,
                   steps_per_phase: int, where: str) -> tuple[int, ...]:
    """The phase strides of this machine, written into the spec (a worker's rebuild from the
    XML steps alike). A timestep given (``sim.timestep_s``) without strides steps every phase
    at it. Rigid contacts step every phase at the timestep: their friction rows' time constant
    is 2 timesteps, which a longer step would halve. A stride's step is bounded as
    ``sim.timestep_s`` is (the registry's range)."""
    num = spec.numeric(PHASE_STRIDES_NUMERIC)
    if params.phase_strides is not None:
        strides = params.phase_strides
    elif num is not None and given.timestep_s is None:
        strides = parse_strides(list(num.data))
    else:
        strides = (1, 1, 1, 1)
    if values["guide_presliding_m"] == 0 and strides != (1, 1, 1, 1):
        if given.phase_strides is not None:
            raise ModelError(f"sim.phase_strides={','.join(map(str, strides))} needs "
                             "pre-sliding contacts (guide.presliding_um > 0): rigid contacts' "
                             "friction rows follow the timestep; use sim.timestep_s")
        strides = (1, 1, 1, 1)
    dt, longest = spec.option.timestep, machine_param("timestep_s").upper
    for j, f in enumerate(strides):
        if f * dt > longest * (1 + 1e-9):
            raise ModelError(f"{where}: sim.phase_strides: phase {j}'s stride {f} makes "
                             f"steps of {f * dt:g} s, above {longest:g} s (sim.timestep_s's "
                             "bound: the feed PZT diverges at 5e-05 s)")
        if steps_per_phase % f:
            raise ModelError(f"{where}: sim.phase_strides: phase {j}'s stride {f} does "
                             f"not divide the phase's {steps_per_phase} timesteps of {dt:g} s")
    if num is None:
        spec.add_numeric(name=PHASE_STRIDES_NUMERIC, data=[float(f) for f in strides])
    else:
        num.data = [float(f) for f in strides]
    return strides


def _one_line(err: Exception) -> str:
    """MuJoCo's multi-line parse message as one line, with its line number as 'line N'."""
    text = "; ".join(line.strip() for line in str(err).splitlines() if line.strip())
    text = re.sub(r"Line number=(\d+)", r"line \1", text)
    return re.sub(r"\s*ErrorID=\d+ \(0x[0-9a-f]+\)", "", text)


class Machine:
    """A compiled micro-lathe model with its design values and named element indices.

    Use :meth:`load`; the ``xml`` attribute holds the model text (with overrides applied), which
    is what a worker process needs to rebuild the same machine.
    """

    def __init__(self, model: mujoco.MjModel, design: Design, params: MachineParams,
                 xml: str, path: Path | None, phase_strides: tuple[int, ...] = (1, 1, 1, 1)
                 ) -> None:
        self.model = model
        self.phase_strides = tuple(phase_strides)
        self.design = design
        self.params = params
        self.xml = xml
        self.path = path
        self.axis = {a: self._axis_ids(a) for a in AXES}
        self.spindle_actuator = self._id(mujoco.mjtObj.mjOBJ_ACTUATOR, "spindle_motor")
        self.spindle_dof = int(model.jnt_dofadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, "spindle")])
        self.spindle_qpos = int(model.jnt_qposadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, "spindle")])
        self.spindle_speed_sensor = int(
            model.sensor_adr[self._id(mujoco.mjtObj.mjOBJ_SENSOR, "spindle_speed")])

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def load(cls, path: str | Path | None = None, params: MachineParams | None = None) -> Machine:
        """Load and compile the MJCF at ``path`` (default: the shipped model) with ``params``.

        Raises:
            ModelError: the file is missing or does not parse or compile; one-line message.
        """
        params = params or MachineParams()
        p = input_file(path if path is not None else default_model_path(), "model file",
                       ModelError)
        try:
            spec = mujoco.MjSpec.from_file(str(p))
        except ValueError as err:
            raise ModelError(f"model file {p}: {_one_line(err)}") from None
        return cls._from_spec(spec, params, p)

    @classmethod
    def from_xml(cls, xml: str, params: MachineParams | None = None) -> Machine:
        """Build from MJCF text (as sent to worker processes)."""
        params = params or MachineParams()
        try:
            spec = mujoco.MjSpec.from_string(xml)
        except ValueError as err:
            raise ModelError(f"model XML: {_one_line(err)}") from None
        return cls._from_spec(spec, params, None)

    @classmethod
    def _from_spec(cls, spec: mujoco.MjSpec, params: MachineParams, path: Path | None) -> Machine:
        where = str(path) if path else "model XML"
        preset = PRESETS[params.preset]
        given = params
        params = dataclasses.replace(params, **{
            k: v for k, v in preset.items()
            if k in ("timestep_s", "guide_presliding_um", "phase_strides")
            and getattr(params, k) is None})
        integrator = preset.get("integrator")
        if "solver" in preset:
            spec.option.solver = getattr(mujoco.mjtSolver, f"mjSOL_{preset['solver'].upper()}")
        values = {}
        for name in _NUMERICS:
            num = spec.numeric(name)
            if num is None or len(num.data) < 1:
                raise ModelError(f"{where}: missing <numeric name=\"{name}\"> in <custom>")
            values[name] = float(num.data[0])
        for name, default in _OPTIONAL_NUMERICS.items():
            num = spec.numeric(name)
            values[name] = float(num.data[0]) if num is not None and len(num.data) else default
        if values["drive_command_gain_z_um"] is None:
            values["drive_command_gain_z_um"] = values["drive_command_gain_um"]
        mapping = {
            "guide_friction": params.guide_friction,
            "guide_preload_n": params.guide_preload_n,
            "clamp_force_n": params.clamp_force_n,
            "clamp_release_force_n": params.clamp_release_force_n,
            "pzt_hysteresis_ratio": params.pzt_hysteresis_ratio,
            "guide_static_ratio": params.guide_static_ratio,
        }
        for key, value in mapping.items():
            if value is not None:
                values[key] = float(value)
        if params.pzt_stroke_um is not None:
            values["pzt_stroke_m"] = params.pzt_stroke_um * 1e-6
        if params.encoder_resolution_um is not None:
            values["encoder_resolution_m"] = params.encoder_resolution_um * 1e-6
        if params.guide_presliding_um is not None:
            values["guide_presliding_m"] = params.guide_presliding_um * 1e-6
        if params.guide_stribeck_velocity_mm_s is not None:
            values["guide_stribeck_velocity_m_s"] = params.guide_stribeck_velocity_mm_s * 1e-3
        if not params.pzt_hysteresis:
            values["pzt_hysteresis_ratio"] = 0.0
        if values["pzt_stroke_m"] > values["pzt_range_m"]:
            raise ModelError(
                f"parameter pzt_stroke_um={values['pzt_stroke_m'] * 1e6:g} exceeds the PZT range "
                f"{values['pzt_range_m'] * 1e6:g} um")
        for name, value in values.items():
            num = spec.numeric(name)
            if num is None:
                spec.add_numeric(name=name, data=[value])
            else:
                num.data = [value]

        faces, mu = values["guide_faces"], values["guide_friction"]
        stiffness = None
        for axis in AXES:
            main = _need(spec.joint(f"{axis}_main"), f"joint {axis}_main", where)
            clamp = _need(spec.joint(f"{axis}_clamp"), f"joint {axis}_clamp", where)
            main.frictionloss = faces * mu * values["guide_preload_n"]
            clamp.frictionloss = faces * mu * values["clamp_force_n"]
            act = _need(spec.actuator(f"{axis}_feed_pzt"), f"actuator {axis}_feed_pzt", where)
            if params.pzt_stiffness_n_per_m is not None:
                act.gainprm[0] = params.pzt_stiffness_n_per_m
                act.biasprm[1] = -params.pzt_stiffness_n_per_m
            if params.pzt_damping_n_s_per_m is not None:
                act.biasprm[2] = -params.pzt_damping_n_s_per_m
            act.actrange = [-values["pzt_range_m"] / 2, values["pzt_range_m"] / 2]
            stiffness = float(act.gainprm[0])
            if params.slide_mass_kg is not None:
                plate = _need(spec.geom(f"{axis}_main_slide"), f"geom {axis}_main_slide", where)
                plate.mass = params.slide_mass_kg
        # friction rows whose time constant is the model's 2 dt follow the timestep (below)
        model_dt = spec.option.timestep
        following = {j.name for j in spec.joints
                     if j.frictionloss > 0 and abs(j.solref_friction[0] - 2 * model_dt)
                     <= 1e-9 * model_dt}
        if params.timestep_s is not None:
            spec.option.timestep = params.timestep_s
            for joint in spec.joints:  # keeps the XML handed to workers self-consistent
                if joint.name in following:
                    joint.solref_friction = [2 * params.timestep_s, joint.solref_friction[1]]
        quarter = 0.25 / values["cycle_hz"]
        n = quarter / spec.option.timestep
        if abs(n - round(n)) > 1e-6 or round(n) < 1:
            raise ModelError(
                f"timestep {spec.option.timestep:g} s does not divide the cycle's quarter period "
                f"{quarter:g} s")
        strides = _phase_strides(spec, params, given, values, round(n), where)
        if integrator is None and values["guide_presliding_m"] == 0:
            integrator = RIGID_INTEGRATOR
        if integrator is not None:
            spec.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
        law = params.guide_presliding_law or "maxwell2"
        xml = spec.to_xml()  # before the elements: a worker's rebuild adds them again
        if values["guide_presliding_m"] > 0:
            for axis in AXES:
                for role in ("main", "clamp"):
                    name = f"{axis}_{role}"
                    add_presliding(spec, _need(spec.joint(name), f"joint {name}", where),
                                   values["guide_presliding_m"], law)
        try:
            model = spec.compile()
        except ValueError as err:
            raise ModelError(f"{where}: {_one_line(err)}") from None
        dofs = [model.jnt_dofadr[model.joint(n).id] for n in following
                if model.dof_frictionloss[model.jnt_dofadr[model.joint(n).id]] > 0]
        exact_friction_rows(model, dofs)
        design = Design(pzt_stiffness_n_per_m=stiffness, guide_presliding_law=law, **values)
        return cls(model, design, given, xml, path, strides)

    # -- lookup -------------------------------------------------------------------------------
    def _id(self, kind: mujoco.mjtObj, name: str) -> int:
        i = mujoco.mj_name2id(self.model, kind, name)
        if i < 0:
            raise ModelError(f"model lacks {kind.name[6:].lower()} '{name}'")
        return i

    def _axis_ids(self, axis: str) -> AxisIds:
        m = self.model
        jm = self._id(mujoco.mjtObj.mjOBJ_JOINT, f"{axis}_main")
        jc = self._id(mujoco.mjtObj.mjOBJ_JOINT, f"{axis}_clamp")
        act = self._id(mujoco.mjtObj.mjOBJ_ACTUATOR, f"{axis}_feed_pzt")
        if m.actuator_actadr[act] < 0:
            raise ModelError(f"actuator {axis}_feed_pzt must have activation dynamics (integrator)")
        return AxisIds(
            main_qpos=int(m.jnt_qposadr[jm]), main_dof=int(m.jnt_dofadr[jm]),
            clamp_qpos=int(m.jnt_qposadr[jc]), clamp_dof=int(m.jnt_dofadr[jc]),
            feed_actuator=act, feed_act=int(m.actuator_actadr[act]),
            main_friction=self._friction_slots(f"{axis}_main"),
            clamp_friction=self._friction_slots(f"{axis}_clamp"),
        )

    def _friction_slots(self, joint: str) -> FrictionSlots:
        """The contact of ``joint``: its pre-sliding elements' tendons, or the joint itself."""
        m = self.model
        tendons = []
        while (i := mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON,
                                      f"{joint}_contact{len(tendons) + 1}")) >= 0:
            tendons.append(i)
        if tendons:
            levels = [float(m.tendon_springyield[i] * m.tendon_stiffness[i]) for i in tendons]
            shares = tuple(f / sum(levels) for f in levels)
            return FrictionSlots(tendons=tuple(tendons), shares=shares,
                                 stiffness=tuple(float(m.tendon_stiffness[i]) for i in tendons))
        dof = int(m.jnt_dofadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, joint)])
        return FrictionSlots(dofs=(dof,))

    # -- derived figures ----------------------------------------------------------------------
    @property
    def timestep_s(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def cycle_period_s(self) -> float:
        return 1.0 / self.design.cycle_hz

    @property
    def steps_per_phase(self) -> int:
        """Timesteps in one phase of the drive cycle (a phase of stride f takes 1/f of them,
        each f timesteps long)."""
        return int(round(0.25 * self.cycle_period_s / self.timestep_s))

    def physics_steps_per_cycle(self) -> int:
        """The physics steps of one drive cycle, strides counted."""
        return sum(self.steps_per_phase // f for f in self.phase_strides)

    def total_mass_kg(self) -> float:
        return float(np.sum(self.model.body_mass))

    def spindle_inertia_kg_m2(self) -> float:
        """Moment of inertia about the spindle hinge: rotor body plus armature [kg m^2]."""
        m = self.model
        body = m.dof_bodyid[self.spindle_dof]
        data = mujoco.MjData(m)
        mujoco.mj_forward(m, data)
        axis = data.xaxis[m.dof_jntid[self.spindle_dof]]
        r = data.ximat[body].reshape(3, 3)
        inertia_world = r @ np.diag(m.body_inertia[body]) @ r.T
        return float(axis @ inertia_world @ axis + m.dof_armature[self.spindle_dof])

    @property
    def spindle_rated_rpm(self) -> float:
        """The spindle's rated speed: the motor's no-load speed at its nominal voltage
        (gain / back-EMF damping x ``spindle_voltage_v``; the paper's 15,000 rpm) [rpm]."""
        gain = float(self.model.actuator_gainprm[self.spindle_actuator, 0])
        damping = -float(self.model.actuator_biasprm[self.spindle_actuator, 2])
        return gain / damping * self.design.spindle_voltage_v * 60.0 / (2.0 * math.pi)

    @property
    def travel_m(self) -> float:
        """Each main slide's travel either side of its start pose: the smallest half-range of
        the slide joints' ``range`` in the MJCF [m]."""
        m = self.model
        spans = [float(np.max(np.abs(m.jnt_range[m.joint(f"{a}_main").id]))) for a in AXES]
        return min(spans)

    def spindle_voltage_for(self, rpm):
        """The motor voltage whose no-load speed is ``rpm`` (a number or an array) [V]."""
        return np.asarray(rpm) / self.spindle_rated_rpm * self.design.spindle_voltage_v

    def spindle_motor(self) -> dict[str, float]:
        """Motor constants read back from the actuator: gain Kt/R, back-EMF term Kt Ke/R."""
        gain = float(self.model.actuator_gainprm[self.spindle_actuator, 0])
        damping = -float(self.model.actuator_biasprm[self.spindle_actuator, 2])
        return {
            "gain_nm_per_v": gain,
            "back_emf_damping_nm_s": damping,
            "no_load_speed_rad_s": gain / damping * self.design.spindle_voltage_v,
            "time_constant_s": self.spindle_inertia_kg_m2() / damping,
        }


def _need(obj, what: str, where: str):
    if obj is None:
        raise ModelError(f"{where}: missing {what}")
    return obj
