"""A cut: a part program turned on the simulated lathe with the cutting process in the loop.

Joins the program set-up of :mod:`~microlathe_sim.experiments.closed_loop`, the cutting process
and the surface metrics into a :class:`CutResult`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from controllers import WithRejection
from microlathe_sim import controller_spec, nc
from microlathe_sim.errors import MicrolatheError
from microlathe_sim.experiments.closed_loop import (
    Experiment,
    program_setup,
    spindle_follower,
)
from microlathe_sim.experiments.closed_loop import metrics as run_metrics
from microlathe_sim.experiments.names import CUTTING_CONTROLLERS
from microlathe_sim.machine import AXES
from microlathe_sim.machining import (
    Cutting,
    CuttingModel,
    ErrorSources,
    Surface,
    check_program,
    nominal_surface,
    surface_metrics,
)
from microlathe_sim.machining.passes import nose_radius_um
from microlathe_sim.servo import ServoLoop

CONTROLLERS = CUTTING_CONTROLLERS  # (the name the command line reads, light)


@dataclass
class CutResult:
    experiment: object
    surface: Surface
    nominal_um: np.ndarray
    metrics: dict
    forces: dict
    cutting: Cutting
    measured: object = None  # the SurfaceMetrics, with the profiles and sections


def machine_program(path, controller="rm", *, settings=None, machine=None,
                    scale: float = 1.0, da_um: float = 0.1, nose_um: float | None = None,
                    tail_s: float = 0.05, model: CuttingModel | None = None,
                    max_duration_s: float = nc.MAX_DURATION_S,
                    lambda_c_mm: float | None = None, upr: int = 50,
                    sources: ErrorSources | None = None,
                    nc_options: dict | None = None) -> CutResult:
    """Cut the part program ``path`` with ``controller`` (a name of :data:`CONTROLLERS`, a
    user's ``module:Name``, or a spec; ``rm_r1`` adds eq. 4's force rejection); measure the
    surface by ISO 21920 and ISO 12181 (``lambda_c_mm``: the roughness cut-off, default by ISO
    4288's table; ``upr``: the roundness filter). ``sources``: the error sources on (default
    none: kinematics, the servo's error and the cutting forces on the slides and spindle).
    ``nose_um``: the tool's nose radius; default the tool table's (:func:`nose_radius_um`)."""
    spec = controller_spec.parse(controller, "controller", cutting=True)
    r1 = "r1" in spec.wrappers
    base = dataclasses.replace(spec, name=spec.base, wrappers=()) if r1 else spec
    setup = program_setup(path, base, scale=scale, settings=settings, machine=machine,
                          tail_s=tail_s, max_duration_s=max_duration_s, nc_options=nc_options)
    program, machine, motion, config, controllers = (
        setup.program, setup.machine, setup.motion, setup.config, setup.controllers)
    if nose_um is None:
        nose_um = nose_radius_um(program, (nc_options or {}).get("tool_table"), scale)
    probe = Cutting(machine, Surface(0.0, 1.0, 1, 1), nose_um=nose_um, model=model)
    a_min = probe.a0_tool_um + float(np.min(motion.z_um)) - nose_um - 5
    a_max = probe.a0_tool_um + float(np.max(motion.z_um)) + nose_um + 5
    a_lo, a_hi = max(0.0, a_min), min(probe.stickout_um, a_max)
    if a_hi <= a_lo:
        raise MicrolatheError(f"program {path} never reaches the workpiece")
    surface = Surface(a_lo, da_um, int(math.ceil((a_hi - a_lo) / da_um)) + 1,
                      r0_um=probe.r_stock_um)
    if sources is not None and sources.spindle is not None:
        # the bearing's defect frequencies follow the programmed spindle speed (else the
        # motor's rated speed)
        rpm = (float(np.max(np.abs(motion.spindle_rpm))) if np.any(motion.spindle_rpm)
               else machine.spindle_rated_rpm)
        sources = dataclasses.replace(sources, spindle=dataclasses.replace(
            sources.spindle, nominal_rpm=rpm))
    cutting = Cutting(machine, surface, nose_um=nose_um, model=model, sources=sources,
                      duration_s=float(motion.time_s[-1]))
    predicted = check_program(program, motion, cutting)
    if r1:
        # R1 = G1/G for the z slide: each step is shortened by F/k (the feed PZT's compliance),
        # G1 = (1/k)/(D s) [um/N] while stepping; its static part alpha2/(k D) [command/N].
        # The x slide is held by friction far above the cutting forces: G1 = 0, no R1.
        rm = controllers["z"]
        k_um = machine.design.pzt_stiffness_n_per_m * 1e-6
        gain = rm.alpha2 / (k_um * config.servo_period_s)
        controllers["z"] = WithRejection(rm, gain, schedule=predicted["feed_force_n"])
    volts = machine.spindle_voltage_for(motion.spindle_rpm)
    result = ServoLoop(machine, config).run(
        controllers, references={"x": motion.x_ref_um, "z": motion.z_ref_um},
        spindle_voltage_v=volts, process=cutting,
        reference_warp=spindle_follower(motion, config, volts, setup.limits))
    nominal = nominal_surface(program, surface, cutting.r0_tool_um, cutting.a0_tool_um,
                              nose_um)
    hist = cutting.history()
    cut_a = hist["tool_axial_um"][hist["chip_area_um2"] > 0]
    if cut_a.size == 0:
        raise MicrolatheError(f"program {path}: the tool never cut the workpiece")
    cut_range = (float(cut_a.min()), float(cut_a.max()))
    sm = (surface_metrics(surface, nominal, cut_range, margin_um=nose_um * 0.5,
                          lambda_c_mm=lambda_c_mm, upr=upr)
          if measurable(surface, cut_range, nose_um * 0.5) else None)
    resultant = np.sqrt(hist["main_force_n"] ** 2 + hist["thrust_force_n"] ** 2 +
                        hist["feed_force_n"] ** 2)
    ce = nc.contour_error_um(program, result.axes["x"].true_um, result.axes["z"].true_um)
    rpm = result.spindle_speed_rpm
    eng = np.interp(result.time_s, hist["time_s"], (hist["chip_area_um2"] > 0).astype(float))
    f_rev = _feed_per_rev_um(result, eng)
    metrics = {
        **(sm.summary() if sm is not None else {}),
        "surface_measured": sm is not None,
        "cut_depth_um": cut_depth_um(surface, probe.r_stock_um),
        "max_cutting_force_n": float(np.max(resultant)),
        "max_main_force_n": float(np.max(hist["main_force_n"])),
        "median_main_force_n": float(np.median(hist["main_force_n"][hist["chip_area_um2"] > 0])),
        "max_thrust_force_n": float(np.max(hist["thrust_force_n"])),
        "max_feed_force_n": float(np.max(np.abs(hist["feed_force_n"]))),
        "spindle_droop_rpm": float(np.max((np.abs(motion.spindle_rpm) - np.abs(rpm))[eng > 0.5])
                                   if np.any(eng > 0.5) else 0.0),
        "contour_error_max_um": float(np.max(ce)),
        "contour_error_rms_um": float(np.sqrt(np.mean(ce ** 2))),
        "feed_per_rev_um": f_rev,
        # the nose's cusps alone: peak to valley f^2 / (8 r), and Ra = 4 Rt / (9 sqrt 3) of
        # that parabolic profile (a circle's arc at f << r: y = x^2 / 2r over one feed)
        "kinematic_rt_um": f_rev ** 2 / (8 * nose_um),
        "kinematic_ra_um": 4 * f_rev ** 2 / (8 * nose_um) / (9 * np.sqrt(3)),
        "evaluated_axial_um": ([sm.evaluated_from_um, sm.evaluated_to_um] if sm is not None
                               else None),
        "slide_friction_n": machine.design.main_friction_n,
        "nose_radius_um": nose_um, "grid_um": da_um, "program_duration_s": motion.duration_s,
        "sim_s": result.sim_s, "wall_s": result.wall_s, "rtf": result.rtf,
        "warnings": setup.warnings,
        "controller": spec.name,
        "error_sources": cutting.sources.names,
        "toolpost_stiffness_n_per_um": _toolpost_stiffness(machine),
        "min_chip_um": cutting.min_chip_um,
    }
    ex = Experiment(trajectory=str(path), controller=spec.name, axes=AXES, result=result,
                    metrics=run_metrics(result, "program", AXES),
                    controller_repr={a: repr(c) for a, c in controllers.items()},
                    machine=machine)
    ex.program = program
    ex.motion = motion
    return CutResult(ex, surface, nominal, metrics, hist, cutting, measured=sm)


def measurable(surface: Surface, cut_range: tuple[float, float], margin_um: float) -> bool:
    """Whether the cut has a generatrix to measure (``surface_metrics``' own bound: five grid
    points at least between the cut's axial ends less the margin). A facing pass or a plunge
    has none: its cut is reported by its depth alone (``cut_depth_um``)."""
    a = surface.a_um
    lo, hi = max(cut_range[0], 0.0) + margin_um, cut_range[1] - margin_um
    return int(np.count_nonzero((a >= lo) & (a <= hi))) >= 5


def cut_depth_um(surface: Surface, r_stock_um: float) -> float:
    """How deep the cut went into the stock [um]: the largest distance of the machined
    surface from the stock's nearest face, its radius (``r_stock_um``) or its free end (axial
    0): the radial depth of a turned or grooved surface, the axial depth of a faced one."""
    a = surface.a_um[None, :]
    cut = surface.r < r_stock_um - 1e-9
    if not np.any(cut):
        return 0.0
    return float(np.max(np.where(cut, np.minimum(r_stock_um - surface.r, np.maximum(a, 0.0)),
                                 0.0)))


def _feed_per_rev_um(result, engaged) -> float:
    """The feed per revolution the cut made [um]: the feeding slide's travel over the
    spindle's turns while the tool cut (z turning, x facing or plunging: the one that
    travelled further; both summed over the servo periods of the cut: the drive's moves per
    period alternate between steps and fine moves, so a per-period median would take one
    kind), from the true motion."""
    turns = result.qpos[:, int(result.meta["spindle_qpos"])] / (2 * np.pi)
    dturn = np.abs(np.diff(turns))
    cut = (engaged[1:] > 0.5) & (dturn > 1e-9)
    if not cut.any():
        return 0.0
    travel = max(float(np.sum(np.abs(np.diff(result.axes[a].true_um))[cut])) for a in AXES)
    return travel / float(np.sum(dturn[cut]))


COMPARED_CONTROLLERS = ("pi", "rm", "rm_r1")
"""The controllers ``microlathe machine --compare`` cuts with (the paper's PI and RM, and RM
with eq. 4's force rejection)."""


def cut_plan(controller, sources: ErrorSources, *, compare: bool = False,
             seed: int = 0) -> list[tuple[str, object, ErrorSources]]:
    """The cuts of ``microlathe machine``, as (folder, controller, error sources): the one cut
    asked for; with ``compare``, :data:`COMPARED_CONTROLLERS` with ``sources``, then
    ``controller`` with every error source off, each alone and all on (``sources/<name>``).
    The same cut asked twice is cut once (:func:`run_cuts`)."""
    spec = controller_spec.parse(controller, "controller", cutting=True)
    if not compare:
        return [(spec.name, spec, sources)]
    from microlathe_sim.machining import SOURCES

    plan = [(c, controller_spec.parse(c, cutting=True), sources) for c in COMPARED_CONTROLLERS]
    for name in ("none", *SOURCES, "all"):
        plan.append((f"sources/{name}", spec, ErrorSources.parse(name, seed=seed)))
    return plan


def run_cuts(path, plan, *, done=None, **kwargs):
    """Each cut of ``plan`` (:func:`cut_plan`) by :func:`machine_program` with ``kwargs``, as
    a generator of (folder, CutResult), so that each cut's files can be written as soon as it
    is done; a cut equal to an earlier one (same controller and sources) is not cut again."""
    seen: dict = {}
    for folder, controller, sources in plan:
        key = (controller.name, tuple(sources.names))
        if key not in seen:
            seen[key] = machine_program(path, controller, sources=sources, **kwargs)
        yield folder, seen[key]


def _toolpost_stiffness(machine) -> float | None:
    import mujoco

    jid = mujoco.mj_name2id(machine.model, mujoco.mjtObj.mjOBJ_JOINT, "tool_post")
    return None if jid < 0 else float(machine.model.jnt_stiffness[jid]) * 1e-6
