"""Rerun recordings of runs: the only module that imports rerun.

Compute first, then log: a run fills arrays (:class:`~microlathe_sim.servo.result.RunResult`) and
:func:`write_recording` writes them columnar with ``send_columns``. Layout, for a run under the
entity prefix ``P`` (``/run`` for one run; ``/<trajectory>/<controller>`` in reproduce):

* ``P/scene/<body>/<geom>``: the lathe built from the model's own geoms (boxes, cylinders,
  spheres, with their colours); ``P/scene/<body>`` carries the body's pose over time at 1:1.
  ``P/scene/z_main/{commanded_path,tool_tip_trail,tool_tip}``: the tool tip's error magnified
  (1-2-5, by default its 99.5th percentile as about 0.3 mm; stated in ``P/scene/magnification``
  and the view names). ``P/closeup/world/...``: the work, the chuck, the tool and the trail
  drawn x10 about the tool's tip, for the close-up view.
* ``P/<axis>/{reference,measured,true,error,encoder_error,command}``,
  ``P/<axis>/command_limit/{upper,lower}`` and ``P/<axis>/events/{saturation,reversal}``:
  servo-rate series of each driven axis [um] (open-loop runs have no reference and no errors).
* ``P/spindle/speed_rpm``.
* ``P/cycle/phase``, ``P/cycle/<axis>/{extension_um,clamp_engaged,main_disp_um,
  clamp_stage_disp_um,feed_force_n}``: the clamp/push cycle at physics rate over the trace window
  (the slide displacements relative to the window's start).
* ``P/circle/{reference,guide_rings,actual,band,radial_error,scale_bar,scale,position}``: the
  circle test, x across and z up (stored as -z: rerun's 2D y axis points down), the radial
  error magnified by one gain per tab (:func:`views.circle_gain`); ``P/circle/radial_error_um``.
* ``P/program/{feeds,rapids,stock,spindle_axis,part,actual,position,dro,contour_error_um}``
  and ``P/program/events/line``: the program view in program X/Z [mm] (:mod:`.views`);
  ``P/cutting/...`` and the skin for a cut; ``<tab>/figures``: the tab's figures.

Every series carries its style (colour, width, legend name) from :mod:`.palette`.
Timelines: ``sim_time`` (a duration) everywhere, ``servo_tick`` (a sequence) on servo-rate data.
A default blueprint is saved in the recording.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from microlathe_sim.experiments.trajectories import (
    CIRCLE_CENTRE_UM,
    CIRCLE_RADIUS_UM,
)
from microlathe_sim.files import replacing
from microlathe_sim.machine import AXES, Machine
from microlathe_sim.output import palette, views
from microlathe_sim.servo.result import RunResult

APPLICATION_ID = "microlathe"
SERIES = ("reference", "measured", "true", "error", "command")


@dataclass(frozen=True)
class RecordedRun:
    """One run to record: its entity prefix, the machine it ran on and its result."""

    prefix: str
    machine: Machine
    result: RunResult
    label: str = ""
    circle: bool = False
    controller: str = ""  # palette key (pi, rm, rm_tustin, ...); "" or "none": open loop
    program: object | None = None  # an nc.Program: its path is logged beside the true path
    motion: object | None = None  # the program's nc.Motion (its planned spindle speed)
    cut: object | None = None  # a machining.CutResult: surface and cutting forces
    error_from_s: float = 0.1  # the error view's scale from here on (a step: once arrived)
    error_percentile: float = 99.5  # ... and of which percentile of |error| (programs: 95,
    # their rapids' large following errors are then named as off scale)


def _times(result: RunResult):
    return [rr.TimeColumn("sim_time", duration=result.time_s),
            rr.TimeColumn("servo_tick", sequence=np.arange(result.time_s.size))]


def _rgba(rgba) -> list[int]:
    return [int(round(255 * float(c))) for c in rgba]


def log_scene_static(rec: rr.RecordingStream, machine: Machine, prefix: str,
                     magnification: float) -> None:
    """The lathe's geoms, static, each under its body's entity with its local pose."""
    rec.log(f"{prefix}/scene", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(f"{prefix}/scene/magnification",
            rr.TextDocument(f"The lathe moves at 1:1 (its true kinematics). The tool tip's "
                            f"error (tool tip minus commanded path) is magnified x"
                            f"{magnification:g} and drawn as the tool-tip trail, beside the "
                            "commanded path (grey). Lengths in metres."),
            static=True)
    _log_geoms(rec, machine, f"{prefix}/scene")


def _log_geoms(rec: rr.RecordingStream, machine: Machine, base: str,
               bodies: Sequence[str] | None = None, geoms: Sequence[str] | None = None) -> None:
    """The visible geoms (of ``bodies``, or only ``geoms``), each under ``base/<body>``."""
    m = machine.model
    for g in range(m.ngeom):
        if m.geom_group[g] > 2:
            continue
        body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g]) or "world"
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        if (bodies is not None and body not in bodies) or (geoms is not None
                                                            and name not in geoms):
            continue
        path = f"{base}/{body}/{name}"
        q = m.geom_quat[g]
        rec.log(path, rr.Transform3D(translation=m.geom_pos[g],
                                     quaternion=[q[1], q[2], q[3], q[0]]), static=True)
        size, color = m.geom_size[g], [_rgba(m.geom_rgba[g])]
        kind = m.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_BOX:
            rec.log(path, rr.Boxes3D(half_sizes=[size], colors=color, fill_mode="solid"),
                    static=True)
        elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
            rec.log(path, rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=color,
                                         fill_mode="solid"), static=True)
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            rec.log(path, rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=color,
                                          fill_mode="solid"), static=True)
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            rec.log(path, rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], colors=color),
                    static=True)


CLOSEUP_SCALE = 10.0
"""The close-up's copy of the cut is drawn x10 about the tool's tip (the viewer clips what is
nearer its eye than about 1 cm); seen from 10 x 3 mm it looks as a camera 3 mm away sees it."""
CLOSEUP_GEOMS = ("workpiece", "chuck", "chuck_jaw", "diamond_tool", "tool_shank")


def tool_tip_world(machine: Machine) -> np.ndarray:
    tip, _ = tool_tip_local(machine)
    m = machine.model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    zm = m.body("z_main").id
    return d.xpos[zm] + d.xmat[zm].reshape(3, 3) @ tip


def log_closeup(rec: rr.RecordingStream, run: RecordedRun, idx, trans, quat) -> None:
    """``P/closeup``: the work, the chuck and the tool at their true poses, drawn x10 about
    the tool's tip (``P/closeup/world`` carries the scale), with the trail and the commanded
    path beside the work."""
    m = run.machine.model
    base = f"{run.prefix}/closeup/world"
    tip = tool_tip_world(run.machine)
    rec.log(base, rr.Transform3D(translation=-CLOSEUP_SCALE * tip, scale=CLOSEUP_SCALE),
            static=True)
    _log_geoms(rec, run.machine, base, geoms=CLOSEUP_GEOMS)
    for name in ("z_main", "spindle", "tool_holder"):
        b = m.body(name).id
        rec.send_columns(f"{base}/{name}", indexes=[idx[0]],
                         columns=rr.Transform3D.columns(translation=trans[:, b],
                                                        quaternion=quat[:, b]))


def body_poses(machine: Machine, qpos: np.ndarray, magnification: float):
    """World poses of every body for each row of ``qpos``, slide joints magnified.

    Returns (translation, quaternion_xyzw) of shapes (n, nbody, 3) and (n, nbody, 4).
    """
    m = machine.model
    d = mujoco.MjData(m)
    slide = np.array([m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE for j in range(m.njnt)])
    scale = np.ones(m.nq)
    for j in np.flatnonzero(slide):
        scale[m.jnt_qposadr[j]] = magnification
    n = qpos.shape[0]
    trans = np.zeros((n, m.nbody, 3))
    quat = np.zeros((n, m.nbody, 4))
    for k in range(n):
        d.qpos[:] = qpos[k] * scale
        mujoco.mj_kinematics(m, d)
        trans[k] = d.xpos
        quat[k] = d.xquat[:, [1, 2, 3, 0]]
    return trans, quat


def _hex(c: str) -> list[int]:
    return list(palette.rgb(c))


def _line(rec, path: str, color: str, label: str, width: float) -> None:
    """The series' own style and legend name, static on its entity (never the viewer's
    automatic colours)."""
    rec.log(path, rr.SeriesLines(colors=[_hex(color)], names=[label], widths=[width]),
            static=True)


def _points(rec, path: str, color: str, label: str, size: float = 2.0) -> None:
    rec.log(path, rr.SeriesPoints(colors=[_hex(color)], names=[label], marker_sizes=[size],
                                  markers=["circle"]), static=True)


def saturation_onsets(run: RecordedRun, axis: str) -> np.ndarray:
    """The ticks where the command reaches the drive's limit (the first of each run)."""
    sat = np.abs(run.result.axes[axis].command) >= command_limit(run) - 1e-9
    return np.flatnonzero(np.diff(sat.astype(int), prepend=0) > 0)


def reversals(run: RecordedRun, axis: str) -> np.ndarray:
    """The ticks where the reference's direction reverses (none for an open loop)."""
    if is_open_loop(run):
        return np.zeros(0, dtype=int)
    sign = np.sign(np.diff(run.result.axes[axis].reference_um))
    nz = np.flatnonzero(sign)
    if nz.size < 2:
        return np.zeros(0, dtype=int)
    return nz[1:][np.diff(sign[nz]) != 0] + 1


def line_changes(pv) -> np.ndarray:
    return np.flatnonzero(np.diff(pv.line, prepend=pv.line[:1]) != 0)


def _log_events(rec, path: str, res: RunResult, ticks: np.ndarray, values: np.ndarray,
                color: str, label: str) -> None:
    """Events as marks: points at the ticks where they happen, on the series ``values``."""
    ticks = np.asarray(ticks, dtype=int)
    if not ticks.size:
        return
    _points(rec, path, color, label, 5.0)
    rec.send_columns(path, indexes=[rr.TimeColumn("sim_time", duration=res.time_s[ticks]),
                                    rr.TimeColumn("servo_tick", sequence=ticks)],
                     columns=rr.Scalars.columns(scalars=np.asarray(values)[ticks]))


def active_axes(run: RecordedRun) -> list[str]:
    """The axes the run drove (a controller or a command on them), in AXES order."""
    driven = set(run.result.meta.get("controllers", run.result.axes))
    return [a for a in AXES if a in run.result.axes and a in driven]


def is_open_loop(run: RecordedRun) -> bool:
    """Open-loop runs (feed, hold, --controller none) have no reference and no error."""
    return run.controller in ("none", "")


def command_limit(run: RecordedRun) -> float:
    """|u| at which the drive saturates (a full step) in the run, as its loop computed it (its
    own command gain: a --set drive.command_gain_um moves it)."""
    return run.result.meta["command_limit"]


def _group(prefix: str) -> str:
    """The tab a run's prefix belongs to (``/sine/pi`` -> ``/sine``; ``/run`` alone)."""
    return prefix.rsplit("/", 1)[0] if prefix.count("/") > 1 else prefix


@dataclass
class Scales:
    """What the views of a recording share, computed once from all its runs."""

    error_k: float  # the 3D view's error magnification
    circle: dict  # group -> (radial-error gain k, largest |radial error| [um])
    programs: dict  # prefix -> views.ProgramView


def scales(runs: Sequence[RecordedRun], magnification: float | None = None) -> Scales:
    circle: dict[str, list] = {}
    for r in runs:
        if r.circle:
            circle.setdefault(_group(r.prefix), []).append(
                (r.result.axes["x"].true_um, r.result.axes["z"].true_um))
    gains = {}
    for g, xz in circle.items():
        peak = views.max_radial_error_um(xz)
        gains[g] = (views.circle_gain(peak), peak)
    programs = {}
    for r in runs:
        if r.program is not None:
            programs[r.prefix] = views.program_view(r.program, r.result.axes["x"].reference_um,
                                                    r.result.axes["z"].reference_um)
    if magnification is None:
        errs = []
        for r in runs:
            if is_open_loop(r):
                continue
            keep = _settled(r, programs.get(r.prefix))
            errs += [np.hypot(*[r.result.axes[a].error_um[keep] for a in active_axes(r)]
                              + ([np.zeros(keep.sum())] if len(active_axes(r)) == 1 else []))]
        magnification = views.error_magnification(errs)
    return Scales(float(magnification), gains, programs)


def _settled(run: RecordedRun, pv=None) -> np.ndarray:
    """The samples an error scale is taken from: after ``error_from_s`` (a step once arrived)
    and, in a program, on cutting (feed) moves only."""
    t = run.result.time_s
    keep = t >= min(run.error_from_s, t[-1])
    if pv is not None and (~pv.rapid & keep).any():
        keep &= ~pv.rapid
    return keep


def tool_tip_local(machine: Machine) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The diamond's cutting point in the frame of ``z_main`` (the body that carries the
    spindle, translated by both slides) at the start pose [m], and each slide's direction of
    motion in that frame."""
    m = machine.model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    g = m.geom("diamond_tool").id
    tip = d.geom_xpos[g] - d.geom_xmat[g].reshape(3, 3)[:, 0] * m.geom_size[g][0]
    zm = m.body("z_main").id
    rot = d.xmat[zm].reshape(3, 3)
    local = rot.T @ (tip - d.xpos[zm])
    dirs = {a: rot.T @ d.xaxis[m.joint(f"{a}_main").id] for a in AXES}
    return local, dirs


def tool_tip_paths(run: RecordedRun, k: float):
    """The commanded, true and magnified tool tip (n, 3) [m] in the frame of ``z_main``: the
    tool is fixed and the work moves, so the tip relative to the work is the start pose minus
    the slides' displacement. Magnified = commanded + k (true - commanded) = commanded + k e,
    e the error (reference minus true) of each axis (0 on an axis not driven)."""
    tip0, dirs = tool_tip_local(run.machine)
    n = run.result.time_s.size
    ref, true = np.zeros((n, 3)), np.zeros((n, 3))
    for a in AXES:
        if a not in run.result.axes:
            continue
        tr = run.result.axes[a]
        t_um = tr.true_um
        r_um = tr.reference_um if a in active_axes(run) and not is_open_loop(run) else t_um
        ref += np.outer(r_um * 1e-6, dirs[a])
        true += np.outer(t_um * 1e-6, dirs[a])
    cmd, tru = tip0 - ref, tip0 - true
    return cmd, tru, cmd + k * (tru - cmd)


def log_tool_trail(rec: rr.RecordingStream, run: RecordedRun, idx, k: float, base: str
                   ) -> None:
    """The commanded path (grey) and the tool tip with its error magnified x``k`` (a trail and
    a point over time) in the moving work's frame, from ``error_from_s`` on."""
    cmd, _, mag = tool_tip_paths(run, k)
    keep = run.result.time_s >= min(run.error_from_s, run.result.time_s[-1])
    col = palette.color(run.controller or "none")
    rec.log(f"{base}/commanded_path", rr.LineStrips3D(
        [cmd[keep]], colors=[_hex(palette.REFERENCE_COLOR)], radii=[rr.Radius.ui_points(1.0)]),
        static=True)
    rec.log(f"{base}/tool_tip_trail", rr.LineStrips3D(
        [mag[keep]], colors=[_hex(col)], radii=[rr.Radius.ui_points(1.5)]), static=True)
    rec.send_columns(f"{base}/tool_tip", indexes=idx,
                     columns=rr.Points3D.columns(positions=mag))
    rec.log(f"{base}/tool_tip", rr.Points3D.from_fields(
        colors=[_hex(col)], radii=[rr.Radius.ui_points(5.0)]), static=True)


def log_run(rec: rr.RecordingStream, run: RecordedRun, *, magnification: float,
            shared: Scales | None = None) -> None:
    """Every array of one run, columnar, under ``run.prefix``, each series with its style.
    The lathe moves at 1:1; ``magnification`` is the tool-tip error's in the 3D view."""
    shared = shared or scales([run], magnification)
    p, res, mach = run.prefix, run.result, run.machine
    idx = _times(res)
    log_scene_static(rec, mach, p, magnification)
    trans, quat = body_poses(mach, res.qpos, 1.0)
    m = mach.model
    for b in range(1, m.nbody):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
        rec.send_columns(f"{p}/scene/{name}", indexes=[idx[0]],
                         columns=rr.Transform3D.columns(translation=trans[:, b],
                                                        quaternion=quat[:, b]))
    log_closeup(rec, run, idx, trans, quat)
    if not is_open_loop(run):
        for base in (f"{p}/scene/z_main", f"{p}/closeup/world/z_main"):
            log_tool_trail(rec, run, idx, magnification, base)
    col, who = palette.color(run.controller or "none"), palette.name(run.controller or "none")
    lim = command_limit(run)
    for axis in active_axes(run):
        tr = res.axes[axis]
        values = {"reference": tr.reference_um, "measured": tr.measured_um, "true": tr.true_um,
                  "error": tr.error_um, "encoder_error": tr.measured_error_um,
                  "command": tr.command}
        style = {"reference": (palette.REFERENCE_COLOR, palette.WIDTHS["reference"]),
                 "measured": (palette.light(col), palette.WIDTHS["encoder"]),
                 "true": (col, palette.WIDTHS["true"]),
                 "error": (col, palette.WIDTHS["true"]),
                 "encoder_error": (palette.light(col), palette.WIDTHS["encoder"]),
                 "command": (col, palette.WIDTHS["true"] * 0.75)}
        for key, arr in values.items():
            if is_open_loop(run) and key in ("reference", "error", "encoder_error"):
                continue  # an open-loop run follows no reference
            label = palette.SIGNAL_NAMES[key]
            _line(rec, f"{p}/{axis}/{key}", *style[key][:1],
                  label if key == "reference" else f"{who} {label}", style[key][1])
            rec.send_columns(f"{p}/{axis}/{key}", indexes=idx,
                             columns=rr.Scalars.columns(scalars=arr))
        _log_events(rec, f"{p}/{axis}/events/saturation", res, saturation_onsets(run, axis),
                    tr.command, "#ffd000", f"{who} {axis} saturation onset")
        _log_events(rec, f"{p}/{axis}/events/reversal", res, reversals(run, axis),
                    tr.reference_um, "#ffffff", f"{axis} reference reversal")
        ends = [rr.TimeColumn("sim_time", duration=res.time_s[[0, -1]])]
        for side, sign in (("upper", 1.0), ("lower", -1.0)):
            path = f"{p}/{axis}/command_limit/{side}"
            _line(rec, path, palette.REFERENCE_COLOR, f"saturation {'+' if sign > 0 else '-'}"
                  f"{lim:.3g}", 1.0)
            rec.send_columns(path, indexes=ends, columns=rr.Scalars.columns(
                scalars=np.full(2, sign * lim)))
    _line(rec, f"{p}/spindle/speed_rpm", col, f"{who} spindle [rpm]", palette.WIDTHS["true"])
    rec.send_columns(f"{p}/spindle/speed_rpm", indexes=idx,
                     columns=rr.Scalars.columns(scalars=res.spindle_speed_rpm))
    if res.trace is not None and res.trace.time_s.size:
        log_cycle(rec, p, res)
    if run.circle:
        log_circle(rec, run, idx, *shared.circle[_group(p)])
    if run.program is not None:
        log_program(rec, run, idx, shared.programs[p])
    if run.cut is not None:
        log_cut(rec, p, run.cut, magnification=magnification, color=col, who=who)


PHASES = ("release", "settle", "push", "dwell")
"""The four phases of a cycle (drive.py), as the cycle views name them."""
AXIS_COLORS = {"x": "#1f77b4", "z": "#ff7f0e"}
"""The cycle views draw the two axes (not controllers): x blue, z orange."""


def log_cycle(rec: rr.RecordingStream, p: str, res: RunResult) -> None:
    tr = res.trace
    tidx = [rr.TimeColumn("sim_time", duration=tr.time_s)]
    _line(rec, f"{p}/cycle/phase", "#bbbbbb",
          "phase: " + ", ".join(f"{i} {n}" for i, n in enumerate(PHASES)), 1.5)
    rec.send_columns(f"{p}/cycle/phase", indexes=tidx,
                     columns=rr.Scalars.columns(scalars=tr.phase.astype(float)))
    for axis in AXES:
        c = AXIS_COLORS[axis]
        main, stage = tr.main_um[axis], tr.clamp_stage_um[axis]
        series = (("extension_um", tr.extension_um[axis], c, f"{axis} feed PZT extension", 2.0),
                  ("main_disp_um", main - main[0], palette.light(c, 0.3),
                   f"{axis} main slide", 1.2),
                  ("clamp_stage_disp_um", stage - stage[0], palette.light(c, 0.6),
                   f"{axis} clamping stage", 0.8),
                  ("feed_force_n", tr.feed_force_n[axis], c, f"{axis} feed PZT force [N]", 1.5))
        for key, arr, color, label, width in series:
            _line(rec, f"{p}/cycle/{axis}/{key}", color, label, width)
            rec.send_columns(f"{p}/cycle/{axis}/{key}", indexes=tidx,
                             columns=rr.Scalars.columns(scalars=arr))
        # the two clamps in their axis colours; z as points so that x's line never hides it
        path = f"{p}/cycle/{axis}/clamp_engaged"
        if axis == "x":
            _line(rec, path, c, "x clamp engaged (1) / released (0)", 2.5)
        else:
            _points(rec, path, c, "z clamp engaged (1) / released (0)", 2.0)
        rec.send_columns(path, indexes=tidx, columns=rr.Scalars.columns(
            scalars=tr.clamp_engaged[axis].astype(float)))
        # the phase boundaries as marks on the extension: where each phase begins
        starts = phase_starts(tr.phase)
        if starts.size:
            path = f"{p}/cycle/{axis}/events/phase"
            _points(rec, path, "#ffffff", f"{axis} phase boundary (release, settle, push, "
                                          "dwell begin)", 4.0)
            rec.send_columns(path, indexes=[rr.TimeColumn("sim_time",
                                                          duration=tr.time_s[starts])],
                             columns=rr.Scalars.columns(scalars=tr.extension_um[axis][starts]))


def phase_starts(phase: np.ndarray) -> np.ndarray:
    """The samples at which a new phase of the cycle begins (the first sample is no
    boundary: the window starts there)."""
    phase = np.asarray(phase)
    return np.flatnonzero(phase[1:] != phase[:-1]) + 1


HIDDEN_SKINS = ("form_surface", "roughness_surface")
"""The skins the 3D view hides until the user switches them on (the texture shows)."""
SKIN_GRID = (90, 300)
"""Angles and axial positions of the surface skin's mesh."""


def skin_scale(cut, n_theta: int = SKIN_GRID[0], n_axial: int = SKIN_GRID[1]):
    """The skin's grid and scale: (angle indices, axial indices, the surface's texture there
    [um] (the sections' circle offsets and the mean diameter removed: no runout, no diameter
    error), the
    colour range +/-h [um] (half the cut's Rz), the magnification k). The skin sits 20 um
    outside the stock (the pin's cylinder would hide the real radius); the texture is
    magnified so that h shows as about 5 um (a 1-2-5 factor) and clipped at +/-2 h, so that
    the skin never dips into the pin."""
    s = cut.surface
    ti = np.linspace(0, s.n_theta - 1, n_theta).astype(int)
    ai = np.linspace(0, s.n_a - 1, min(n_axial, s.n_a)).astype(int)
    dev_um = s.r[np.ix_(ti, ai)] - cut.nominal_um[ai][None, :]
    texture = views.surface_residual_um(dev_um, ti * s.dtheta)
    rz = cut.metrics.get("rz_um") if cut.metrics.get("sampling_lengths", 1) else None
    h = views.skin_range_um(texture, rz)
    return ti, ai, texture, h, palette.nice_factor(5.0 / h)


def form_skin(cut, ai, texture: np.ndarray) -> tuple[np.ndarray, float, float]:
    """The form skin from the skin's texture: its Gaussian mean line along the axis (ISO
    16610-21, the cut's lambda_c), what is left of the surface above the roughness (taper,
    waviness), its colour range +/-h [um] (half its 1-99 % span) and magnification k (h as
    about 5 um, a 1-2-5 factor)."""
    from microlathe_sim.machining.metrology import gaussian_mean_line

    s = cut.surface
    dx_um = float(np.mean(np.diff(s.a_um[ai]))) if len(ai) > 1 else s.da_um
    form = gaussian_mean_line(texture, dx_um, _lambda_c_um(cut))
    lo, hi = np.percentile(form, [1, 99])
    h = max(0.5 * float(hi - lo), 1e-6)
    return form, h, palette.nice_factor(5.0 / h)


def _lambda_c_um(cut) -> float:
    """The cut's lambda_c [um] (its metrics'; ISO 4288's 0.8 mm without one)."""
    return 1e3 * float(cut.metrics.get("lambda_c_mm") or 0.8)


def _skin_mesh(cut, ti, ai, values: np.ndarray, h: float, k: float) -> rr.Mesh3D:
    """A skin: ``values`` [um] on the grid, clipped at +/-2 h, magnified k, 20 um outside the
    stock, coloured blue (-h and below), white, red (+h and above)."""
    s = cut.surface
    shown = np.clip(values, -2 * h, 2 * h)
    r_vis = (s.r0_um + 20.0 + k * shown) * 1e-6  # m
    th = ti * s.dtheta
    # spindle body frame: axis +y, free end at y = 8 mm, the cut's angle psi = spindle angle
    m = cut.experiment.machine.model
    wp = m.geom("workpiece").id
    y_end = m.geom_pos[wp][1] + m.geom_size[wp][1]
    y = y_end - s.a_um[ai] * 1e-6
    xs = r_vis * np.cos(th)[:, None]
    zs = r_vis * np.sin(th)[:, None]
    ys = np.broadcast_to(y[None, :], xs.shape)
    verts = np.stack([xs, ys, zs], axis=-1).reshape(-1, 3)
    n_theta, na = len(ti), len(ai)
    i = np.arange(n_theta)[:, None]
    j = np.arange(na - 1)[None, :]
    a0, a1 = i * na + j, ((i + 1) % n_theta) * na + j
    tris = np.stack([np.stack([a0, a1, a0 + 1], -1), np.stack([a1, a1 + 1, a0 + 1], -1)],
                    axis=2).reshape(-1, 3)
    u = np.clip(shown.reshape(-1) / h, -1, 1)  # blue below, white, red above
    colors = np.stack([np.where(u > 0, 255, 255 * (1 + u)), 255 * (1 - np.abs(u)),
                       np.where(u < 0, 255, 255 * (1 - u))], axis=-1).astype(np.uint8)
    return rr.Mesh3D(vertex_positions=verts, triangle_indices=tris, vertex_colors=colors)


def log_cut(rec: rr.RecordingStream, prefix: str, cut, *, magnification: float,
            n_theta: int = SKIN_GRID[0], n_axial: int = SKIN_GRID[1], color: str = "#1f77b4",
            who: str = "") -> None:
    """The machined surface as a mesh on the spindle (its texture magnified and coloured),
    and the cutting forces over time."""
    ti, ai, texture, h, k = skin_scale(cut, n_theta, n_axial)
    rec.log(f"{prefix}/scene/spindle/machined_surface", _skin_mesh(cut, ti, ai, texture, h, k),
            static=True)
    form, hf, kf = form_skin(cut, ai, texture)
    rec.log(f"{prefix}/scene/spindle/form_surface", _skin_mesh(cut, ti, ai, form, hf, kf),
            static=True)
    rec.log(f"{prefix}/scene/spindle/roughness_surface",  # the texture less its form
            _skin_mesh(cut, ti, ai, texture - form, h, k), static=True)
    legend = (f"Surface skin ({who or 'the cut'}): the texture (the sections' least-squares "
              f"circle offsets and the mean diameter removed: no runout, no diameter error), "
              f"magnified x{k:g}, 20 um outside "
              f"the pin.\n\n- red: +{h:.3f} um and above\n- white: at the mean diameter\n"
              f"- blue: -{h:.3f} um and below\n\n+/-{h:.3f} um is half the cut's "
              + ("Rz" if cut.metrics.get("sampling_lengths", 1) else
                 "texture's 1-99 % span (Rz undefined: 0 of 5 sampling lengths)") + "."
              f"\n\nForm skin (`form_surface`, hidden: switch it on with its eye in the 3D "
              f"view, the texture's off): the texture's Gaussian mean line along the axis "
              f"(lambda_c {1e-3 * _lambda_c_um(cut):g} mm), what remains above the "
              f"roughness (taper, waviness), magnified x{kf:g}; red +{hf:.3f} um and above, "
              f"blue -{hf:.3f} um and below (half its 1-99 % span). Roughness skin "
              f"(`roughness_surface`, hidden): the texture less its form, at the texture's "
              f"scale.")
    rec.log(f"{prefix}/scene/spindle/machined_surface/note", rr.TextDocument(legend),
            static=True)
    rec.log(f"{prefix}/scene/skin_legend", rr.TextDocument(legend, media_type="text/markdown"),
            static=True)
    f = cut.forces
    tidx = [rr.TimeColumn("sim_time", duration=f["time_s"])]
    styles = {"main_force_n": (color, "main force [N]", 2.0),
              "thrust_force_n": (palette.light(color, 0.35), "thrust force [N]", 1.2),
              "feed_force_n": (palette.light(color, 0.65), "feed force [N]", 0.8),
              "chip_area_um2": (palette.light(color, 0.35), "chip area [um^2]", 1.2),
              "chip_thickness_um": (color, "chip thickness [um]", 1.5)}
    for key, (c, label, width) in styles.items():
        _line(rec, f"{prefix}/cutting/{key}", c, f"{who} {label}".strip(), width)
        rec.send_columns(f"{prefix}/cutting/{key}", indexes=tidx,
                         columns=rr.Scalars.columns(scalars=f[key]))
    _line(rec, f"{prefix}/cutting/spindle_rpm", color, f"{who} spindle [rpm]".strip(), 1.5)
    rec.send_columns(f"{prefix}/cutting/spindle_rpm", indexes=tidx,
                     columns=rr.Scalars.columns(scalars=f["spindle_speed_rad_s"] * 60 /
                                                (2 * np.pi)))


def log_program(rec: rr.RecordingStream, run: RecordedRun, idx, pv) -> None:
    """The program view in the program's own coordinates, as LinuxCNC's Axis preview: program
    Z across (Z+ to the right) and X down (a front-tool lathe) in mm, X a diameter under G7;
    feeds solid and rapids dashed as separate entities; the stock and the finished part's
    outlines; the true tool path and its position over time; the DRO per servo tick; the
    contour error (distance from the programmed path) over time."""
    from microlathe_sim.nc import contour_error_um

    prefix, res, program = run.prefix, run.result, run.program
    feeds, rapids = [], []
    for seg, dia in zip(program.segments, pv.seg_diameter, strict=True):
        if seg.kind == "dwell":
            continue
        xz = views.program_mm(views.segment_points(seg), dia)
        (rapids if seg.rapid else feeds).append(np.c_[xz[:, 1], xz[:, 0]])
    lo, hi = program_bounds_mm(run, pv)
    dash = 0.012 * float(np.max(hi - lo))
    grey = _hex(palette.REFERENCE_COLOR)
    rec.log(f"{prefix}/program/feeds", rr.LineStrips2D(
        feeds, colors=[grey], radii=[rr.Radius.ui_points(1.2)],
        labels=None), static=True)
    rec.log(f"{prefix}/program/rapids", rr.LineStrips2D(
        [d for r in rapids for d in views.dashes(r, dash)], colors=[_hex("#d9a300")],
        radii=[rr.Radius.ui_points(0.8)]), static=True)
    r_mm, length_mm = stock_mm(run.machine)
    dia = bool(np.any(pv.seg_diameter))
    sx = 2.0 if dia else 1.0
    stock = np.array([[0.0, 0.0], [0.0, sx * r_mm], [-length_mm, sx * r_mm],
                      [-length_mm, 0.0]])
    rec.log(f"{prefix}/program/stock", rr.LineStrips2D(
        [stock], colors=[_hex("#b08d57")], radii=[rr.Radius.ui_points(1.0)],
        labels=[f"stock, {2 * r_mm:g} mm pin"]), static=True)
    rec.log(f"{prefix}/program/spindle_axis", rr.LineStrips2D(
        views.dashes(np.array([[-length_mm, 0.0], [0.0, 0.0]]), dash),
        colors=[_hex("#666666")], radii=[rr.Radius.ui_points(0.6)]), static=True)
    outline = views.part_outline_mm(program, pv.seg_diameter, r_mm, length_mm)
    rec.log(f"{prefix}/program/part", rr.LineStrips2D(
        [outline], colors=[_hex("#e8c07a")], radii=[rr.Radius.ui_points(1.5)],
        labels=["finished part"]), static=True)
    x, z = res.axes["x"].true_um, res.axes["z"].true_um
    xz = views.program_mm(np.c_[x, z], pv.diameter)
    col = palette.color(run.controller or "none")
    rec.log(f"{prefix}/program/actual", rr.LineStrips2D(
        [np.c_[xz[:, 1], xz[:, 0]]], colors=[_hex(col)], radii=[rr.Radius.ui_points(1.0)]),
        static=True)
    rec.send_columns(f"{prefix}/program/position", indexes=idx,
                     columns=rr.Points2D.columns(positions=np.c_[xz[:, 1], xz[:, 0]]))
    rec.log(f"{prefix}/program/position", rr.Points2D.from_fields(
        colors=[_hex(col)], radii=[rr.Radius.ui_points(4.0)]), static=True)
    rpm = res.spindle_speed_rpm
    motion = run.motion
    planned = None if motion is None else np.asarray(motion.spindle_rpm)
    texts = ["```text\n" + views.dro_text(
        pv, k, xz[k, 0], xz[k, 1], program, float(rpm[k]),
        None if planned is None else float(planned[min(k, planned.size - 1)])) + "\n```"
        for k in range(x.size)]
    rec.send_columns(f"{prefix}/program/dro", indexes=idx,
                     columns=rr.TextDocument.columns(text=texts,
                                                     media_type=["text/markdown"] * len(texts)))
    _line(rec, f"{prefix}/program/contour_error_um", col,
          f"{palette.name(run.controller or 'none')} contour error", palette.WIDTHS["true"])
    ce = contour_error_um(program, x, z)
    rec.send_columns(f"{prefix}/program/contour_error_um", indexes=idx,
                     columns=rr.Scalars.columns(scalars=ce))
    _log_events(rec, f"{prefix}/program/events/line", res, line_changes(pv), ce, "#ffffff",
                "G-code line change")


def stock_mm(machine: Machine) -> tuple[float, float]:
    """The pin's radius and stick-out [mm], from the model's workpiece cylinder."""
    size = machine.model.geom_size[machine.model.geom("workpiece").id]
    return 1e3 * float(size[0]), 2e3 * float(size[1])


def program_bounds_mm(run: RecordedRun, pv) -> tuple[np.ndarray, np.ndarray]:
    """The program view's fixed bounds, (Z, X) [mm] low and high: the whole path (rapids and
    feeds) and the start pose, with a margin of a tenth of the larger extent."""
    pts = [views.program_mm(np.zeros(2), bool(pv.diameter[0]) if pv.diameter.size else False)]
    for seg, dia in zip(run.program.segments, pv.seg_diameter, strict=True):
        if seg.kind != "dwell":
            pts.append(views.program_mm(views.segment_points(seg, 5.0), dia))
    allp = np.vstack([np.atleast_2d(p) for p in pts])[:, ::-1]  # (Z, X)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    pad = 0.1 * max(float(np.max(hi - lo)), 0.01)
    return lo - pad, hi + pad


def log_circle(rec: rr.RecordingStream, run: RecordedRun, idx, k: float, peak_um: float
               ) -> None:
    """The circle in the x-z plane of the slides, x across and z up as in circle.png (rerun's
    2D y axis points down, so z is drawn negated): the reference, the true path, the radial
    error magnified by ``k`` as a band about the reference (one segment per sample from the
    reference out to R + k e, and its outline), guide rings at +/-0.5 and +/-1 um (where
    they fit), a scale bar; the radial error over time."""
    prefix, res = run.prefix, run.result
    col = palette.color(run.controller or "none")
    r0 = CIRCLE_RADIUS_UM

    def up(xz):
        return np.c_[xz[:, 0], -xz[:, 1]]

    rec.log(f"{prefix}/circle/reference", rr.LineStrips2D(
        [up(views.ring_xz(r0))], colors=[_hex(palette.REFERENCE_COLOR)],
        radii=[rr.Radius.ui_points(1.0)]), static=True)
    rings = []
    for e in views.guide_rings_um(k):
        for sign in (1.0, -1.0):
            rings.append(up(views.ring_xz(r0 + sign * k * e)))
    rec.log(f"{prefix}/circle/guide_rings", rr.LineStrips2D(
        rings, colors=[_hex("#b0b0b0")], radii=[rr.Radius.ui_points(0.5)]), static=True)
    x, z = res.axes["x"].true_um, res.axes["z"].true_um
    rec.log(f"{prefix}/circle/actual", rr.LineStrips2D(
        [up(np.c_[x, z])], colors=[_hex(palette.light(col, 0.6))],
        radii=[rr.Radius.ui_points(0.5)]), static=True)
    _, ring, outer, er = views.circle_band(x, z, k)
    rec.log(f"{prefix}/circle/band", rr.LineStrips2D(
        np.stack([up(ring), up(outer)], axis=1), colors=[_hex(palette.light(col, 0.5))],
        radii=[rr.Radius.ui_points(0.5)]), static=True)
    rec.log(f"{prefix}/circle/radial_error", rr.LineStrips2D(
        [up(outer)], colors=[_hex(col)], radii=[rr.Radius.ui_points(1.2)]), static=True)
    bar = views.scale_bar_um(k)
    cx, cz = CIRCLE_CENTRE_UM["x"], CIRCLE_CENTRE_UM["z"]
    bz = cz - 1.56 * r0  # below the outer ring, centred: its label inside the bounds
    rec.log(f"{prefix}/circle/scale_bar", rr.LineStrips2D(
        [up(np.array([[cx - 0.5 * k * bar, bz], [cx + 0.5 * k * bar, bz]]))],
        colors=[_hex("#dddddd")],
        radii=[rr.Radius.ui_points(2.0)], labels=[f"{bar:g} um error"]), static=True)
    rec.log(f"{prefix}/circle/scale", rr.TextDocument(
        f"{palette.name(run.controller or 'none')}: {views.circle_note(k, peak_um)}; this "
        f"run's max |e| {np.max(np.abs(er)):.2f} um.\n\ngain: {k:g}"), static=True)
    rec.send_columns(f"{prefix}/circle/position", indexes=idx,
                     columns=rr.Points2D.columns(positions=up(np.c_[x, z])))
    rec.log(f"{prefix}/circle/position", rr.Points2D.from_fields(
        colors=[_hex(col)], radii=[rr.Radius.ui_points(4.0)]), static=True)
    _line(rec, f"{prefix}/circle/radial_error_um", col,
          f"{palette.name(run.controller or 'none')} radial error", palette.WIDTHS["true"])
    rec.send_columns(f"{prefix}/circle/radial_error_um", indexes=idx,
                     columns=rr.Scalars.columns(scalars=er))


def figures_text(members: Sequence[RecordedRun], shared: Scales | None = None) -> str:
    """The tab's figures per run (Markdown): per driven axis the largest |error| after the
    run's settling (a program's on its cutting moves), the RMS error, the steady-state error
    (the mean over the last 0.2 s), the overshoot of a step, and the circle's largest
    radial error; nm resolution."""
    rows = ["| run | axis | max [um] | RMS [um] | steady state [um] | overshoot [um] |",
            "|---|---|---|---|---|---|"]
    notes = []
    for r in members:
        who = palette.name(r.controller or "none")
        if is_open_loop(r):
            notes.append(f"{who}: open loop (no reference, no error)")
            continue
        t = r.result.time_s
        keep = _settled(r, shared.programs.get(r.prefix) if shared else None)
        late = t >= t[-1] - 0.2 + 1e-12
        for a in active_axes(r):
            tr = r.result.axes[a]
            e = tr.error_um
            ref = tr.reference_um
            shoot = "-"
            start = float(tr.true_um[0])
            if t.size > 4 and np.ptp(ref[t >= t[-1] / 2]) == 0 and ref[-1] != start:
                target = float(ref[-1])  # a step: the reference stands still at its end
                over = np.sign(target - start) * (tr.true_um - target)
                shoot = f"{max(0.0, float(over.max())):.3f}"
            rows.append(f"| {who} | {a} | {np.max(np.abs(e[keep])):.3f} | "
                        f"{np.sqrt(np.mean(e ** 2)):.3f} | {np.mean(e[late]):+.3f} | {shoot} |")
        if r.circle:
            er = views.circle_band(r.result.axes["x"].true_um, r.result.axes["z"].true_um, 1.0)[3]
            notes.append(f"{who}: radial error max {np.max(np.abs(er)):.3f} um, RMS "
                         f"{np.sqrt(np.mean(er ** 2)):.3f} um")
    out = "\n".join(rows) + "\n"
    if notes:
        out += "\n" + "\n".join(f"- {n}" for n in notes) + "\n"
    return out + ("\nmax: after the start (a step's once arrived; a program's on its cutting "
                  "moves); RMS: the whole run; steady state: the mean error of the last 0.2 s.")


# -- the default layout ------------------------------------------------------------------------
def _error_axis(members: Sequence[RecordedRun], axis: str,
                shared: Scales | None = None) -> tuple[float, float]:
    """(half-range, peak) of the error view: the errors after each run's ``error_from_s``
    (tracking, or a step once arrived; in a program, on cutting moves only) at their own
    scale; the peak, if larger, is named."""
    errs, peak = [], 0.0
    for r in members:
        if is_open_loop(r) or axis not in active_axes(r):
            continue
        tr = r.result.axes[axis]
        keep = _settled(r, shared.programs.get(r.prefix) if shared else None)
        errs += [tr.error_um[keep], tr.measured_error_um[keep]]
        whole = np.abs(np.r_[tr.error_um, tr.measured_error_um])  # the peak: the whole run
        peak = max(peak, float(np.max(whole[np.isfinite(whole)], initial=0.0)))
    if not errs:
        return 1.0, 0.0
    v = np.abs(np.concatenate(errs))
    v = v[np.isfinite(v)]
    if not v.size:
        return 1.0, peak
    q = min(r.error_percentile for r in members)
    return palette.error_limit_um(float(np.percentile(v, q))), peak


def _top(arrays) -> float:
    """An axis's top: 1.15 x the largest finite value (the view's own scale, never a lone 0
    tick), at least a tiny positive number."""
    v = np.concatenate([np.abs(np.ravel(a)) for a in arrays]) if arrays else np.zeros(1)
    v = v[np.isfinite(v)]
    return max(1.15 * float(v.max(initial=0.0)), 1e-9)


def _legend():
    """Legends hidden: pinned in a corner they hid the y ticks and the traces' start; each
    series names itself on hover (and in the entity tree), in its controller's colour."""
    return rrb.PlotLegend(visible=False)


def _linked() -> rrb.TimeAxis:
    """The run tabs' time axes zoom and pan together (the cycle tab's 20 ms window keeps its
    own)."""
    return rrb.TimeAxis(link=rrb.components.LinkAxis.LinkToGlobal)


def scene_camera(machine: Machine) -> rrb.EyeControls3D:
    """The 3D view's eye on the operator's side: beyond the workpiece's free end, above and to
    the side away from the tool post, looking at the point between the diamond's tip and the
    workpiece's end, so the cut is in view and nothing stands in front of it."""
    m = machine.model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    tip = d.geom_xpos[m.geom("diamond_tool").id]
    wp = m.geom("workpiece").id
    axis = d.geom_xmat[wp].reshape(3, 3)[:, 2]  # the cylinder's axis (towards its free end)
    end = d.geom_xpos[wp] + m.geom_size[wp][1] * axis
    end = end if end[1] > d.geom_xpos[wp][1] else d.geom_xpos[wp] - m.geom_size[wp][1] * axis
    target = 0.5 * (tip + end)
    post = d.geom_xpos[m.geom("tool_post").id]
    away = np.sign(target[0] - post[0]) or -1.0  # x side opposite the tool post
    # 45 mm away, from above the free end: the tool's tip beside the workpiece, the lathe whole
    eye = target + np.array([away * 0.008, 0.028, 0.034])
    return rrb.EyeControls3D(position=eye.tolist(), look_target=target.tolist(),
                             eye_up=[0.0, 0.0, 1.0])


def closeup_camera(machine: Machine, distance_m: float = 0.003) -> rrb.EyeControls3D:
    """The close-up's eye, ``distance_m`` from the tool's tip (in the close-up's x10 drawing),
    above and beyond the workpiece's free end on the operator's side, looking at the tip."""
    direction = np.array([0.35, 0.55, 0.75])
    eye = CLOSEUP_SCALE * distance_m * direction / np.linalg.norm(direction)
    return rrb.EyeControls3D(position=eye.tolist(), look_target=[0.0, 0.0, 0.0],
                             eye_up=[0.0, 0.0, 1.0])


def blueprint(runs: Sequence[RecordedRun], *, magnification: float | None = None,
              shared: Scales | None = None, active_tab: str | None = None) -> rrb.Blueprint:
    """The default layout, one tab per group of runs (one group for a single run; one per
    trajectory in reproduce, its controllers overlaid in their colours), plus a tab for the
    clamp/push cycle of each run of the first tab that has one. Only views with data are made:
    the axes a run drove, error views for closed loops, circle or program views where there is
    one, the cut's views for a cut."""
    shared = shared or scales(runs, magnification)
    magnification = shared.error_k
    groups: dict[str, list[RecordedRun]] = {}
    for r in runs:
        groups.setdefault(_group(r.prefix), []).append(r)
    tabs, cycle_tabs = [], []
    for group, members in groups.items():
        first = members[0]
        title = group.strip("/") or "run"
        axes = [a for a in AXES if any(a in active_axes(r) for r in members)]
        closed = [r for r in members if not is_open_loop(r)]
        middle = []
        # overlaid controllers: their true series only, so the legend stays short (the
        # encoder's series are in the recording, one click away in the entity tree)
        solo = len(members) == 1
        pos_keys, err_keys = (("measured", "true"), ("error", "encoder_error")) if solo else \
            (("true",), ("error",))
        also = "" if solo else " (true; encoder series in the tree)"
        for a in axes:
            ref = next((r for r in closed if a in active_axes(r)), None)
            pos = ([f"+ {ref.prefix}/{a}/reference"] if ref else []) + [
                f"+ {r.prefix}/{a}/{k}" for r in members if a in active_axes(r)
                for k in pos_keys]
            if ref is not None and reversals(ref, a).size:  # events as marks
                pos.append(f"+ {ref.prefix}/{a}/events/reversal")
            marks = "; dots: reversals" if ref is not None and reversals(ref, a).size else ""
            middle.append(rrb.TimeSeriesView(origin=group, axis_x=_linked(),
                                             name=f"{title}: {a} position [um]{also}{marks}",
                                             contents=pos, plot_legend=_legend()))
            if ref:
                lim, peak = _error_axis(members, a, shared)
                note = f", peaks to {peak:.3g} off scale" if peak > lim else ""
                if any(r.program is not None for r in closed):
                    note += ", scaled from cutting moves only"
                middle.append(rrb.TimeSeriesView(
                    origin=group, axis_x=_linked(),
                    name=f"{title}: {a} error, reference - position [um] (+/-{lim:.3g}{note})",
                    contents=[f"+ {r.prefix}/{a}/{k}" for r in closed if a in active_axes(r)
                              for k in err_keys],
                    axis_y=rrb.ScalarAxis(range=(-lim, lim)), plot_legend=_legend()))
        lim_u = command_limit(first)
        right = [rrb.TimeSeriesView(
            origin=group, axis_x=_linked(),
            name=f"{title}: command u (saturates at +/-{lim_u:.3g}; dots: saturation onsets)",
            # the busiest command first, so that it is drawn behind: RM's full-scale bang-bang
            # no longer buries PI's small one
            contents=[f"+ {r.prefix}/{a}/command" for r in sorted(
                members, key=lambda r: -float(np.mean([np.std(r.result.axes[a].command)
                                                       for a in active_axes(r)] or [0.0])))
                for a in active_axes(r)] +
                     [f"+ {first.prefix}/{axes[0]}/command_limit/**"] +
                     [f"+ {r.prefix}/{a}/events/saturation" for r in members
                      for a in active_axes(r) if saturation_onsets(r, a).size]
            if axes else [],
            plot_legend=_legend())]
        if any(np.any(r.result.spindle_speed_rad_s != 0) for r in members):
            # one line per distinct speed record: the controllers of a tab share the spindle
            distinct = []
            for r in members:
                w = r.result.spindle_speed_rad_s
                if not any(d.result.spindle_speed_rad_s.shape == w.shape and
                           np.allclose(d.result.spindle_speed_rad_s, w) for d in distinct):
                    distinct.append(r)
            same = " (the same for every controller)" if len(distinct) < len(members) else ""
            right.append(rrb.TimeSeriesView(
                origin=group, axis_x=_linked(), name=f"{title}: spindle speed [rpm]{same}",
                contents=[f"+ {r.prefix}/spindle/speed_rpm" for r in distinct],
                plot_legend=_legend()))
        circles = [r for r in members if r.circle]
        circle_views = []
        if circles:
            k, peak = shared.circle[group]
            c, half = CIRCLE_CENTRE_UM, views.CIRCLE_HALF_VIEW * CIRCLE_RADIUS_UM
            bounds = rrb.VisualBounds2D(x_range=[c["x"] - half, c["x"] + half],
                                        y_range=[-c["z"] - half, -c["z"] + half])
            for r in circles:
                circle_views.append(rrb.Spatial2DView(
                    origin=group, name=f"{title}: {palette.name(r.controller or 'none')} "
                                       f"circle, x across, z up [um]; radial error x{k:g}",
                    contents=[f"+ {r.prefix}/circle/{q}" for q in
                              ("reference", "guide_rings", "actual", "band", "radial_error",
                               "scale_bar", "position")],
                    visual_bounds=bounds))
            right.append(rrb.TimeSeriesView(
                origin=group, axis_x=_linked(), name=f"{title}: radial error [um]",
                contents=[f"+ {r.prefix}/circle/radial_error_um" for r in circles],
                plot_legend=_legend()))
            right.append(rrb.TextDocumentView(
                origin=group, name=f"{title}: circle scale",
                contents=[f"+ {circles[0].prefix}/circle/scale"]))
        programs = [r for r in members if r.program is not None]
        program_views = []
        if programs:
            for r in programs:
                pv = shared.programs[r.prefix]
                lo, hi = program_bounds_mm(r, pv)
                mode = "X diameter (G7)" if np.any(pv.seg_diameter) else "X radius"
                program_views.append(rrb.Spatial2DView(
                    origin=group, name=f"{title}: program, Z across (Z+ right), {mode} down "
                                       "[mm]; feeds solid, rapids dashed",
                    contents=[f"+ {r.prefix}/program/{q}" for q in
                              ("stock", "spindle_axis", "part", "feeds", "rapids", "actual",
                               "position")],
                    visual_bounds=rrb.VisualBounds2D(x_range=[lo[0], hi[0]],
                                                     y_range=[lo[1], hi[1]])))
                program_views.append(rrb.TextDocumentView(
                    origin=group, name=f"{title}: DRO ({palette.name(r.controller or 'none')})",
                    contents=[f"+ {r.prefix}/program/dro"]))
            right.append(rrb.TimeSeriesView(
                origin=group, axis_x=_linked(), name=f"{title}: contour error [um]",
                contents=[f"+ {r.prefix}/program/contour_error_um" for r in programs] +
                         [f"+ {r.prefix}/program/events/line" for r in programs
                          if line_changes(shared.programs[r.prefix]).size],
                plot_legend=_legend()))
        right.append(rrb.TextDocumentView(origin=group, name=f"{title}: the run's figures",
                                          contents=[f"+ {group}/figures"]))
        cuts = [r for r in members if r.cut is not None]
        if cuts:
            right.append(rrb.TextDocumentView(origin=group, name=f"{title}: surface skin key",
                                              contents=[f"+ {cuts[0].prefix}/scene/skin_legend"]))
            keys = ("main_force_n", "thrust_force_n", "feed_force_n")
            top_n = _top([r.cut.forces[k] for r in cuts for k in keys])
            right.append(rrb.TimeSeriesView(
                origin=group, axis_x=_linked(),
                name=f"{title}: cutting forces [N] (0 to {top_n:.3g}; main, thrust, feed)",
                contents=[f"+ {r.prefix}/cutting/{k}" for r in cuts for k in keys],
                axis_y=rrb.ScalarAxis(range=(0.0, top_n)), plot_legend=_legend()))
            top_h = _top([r.cut.forces["chip_thickness_um"] for r in cuts])
            right.append(rrb.TimeSeriesView(
                origin=group, axis_x=_linked(),
                name=f"{title}: chip thickness [um] (0 to {top_h:.3g})",
                contents=[f"+ {r.prefix}/cutting/chip_thickness_um" for r in cuts],
                axis_y=rrb.ScalarAxis(range=(0.0, top_h)), plot_legend=_legend()))
        skin = f"; {_skin_name(cuts[0])}" if cuts else ""
        closed_first = next((r for r in members if not is_open_loop(r)), None)
        trail = (f"true motion 1:1; tool-tip error x{magnification:g} as a trail"
                 if closed_first is not None else "true motion 1:1")
        scene = rrb.Spatial3DView(
            origin=f"{first.prefix}/scene", name=f"{title}: lathe 3D ({trail}{skin})",
            eye_controls=scene_camera(first.machine),
            overrides={f"{r.prefix}/scene/spindle/{skin_name}": rrb.EntityBehavior(
                visible=False) for r in cuts for skin_name in HIDDEN_SKINS})
        close = rrb.Spatial3DView(
            origin=f"{first.prefix}/closeup",
            name=f"{title}: the cut, 3 mm from the tool tip ({trail})",
            eye_controls=closeup_camera(first.machine))
        left = rrb.Vertical(scene, close, *program_views, row_shares=[
            1.0, 1.0, *[1.4 if i % 2 == 0 else 0.6 for i in range(len(program_views))]])
        cols = [left, rrb.Vertical(*middle), rrb.Vertical(*right)]
        shares = [1.0, 1.3, 1.1]
        if circle_views:
            cols.append(rrb.Grid(*circle_views, grid_columns=2 if len(circle_views) > 2
                                 else 1))
            shares.append(1.3 if len(circle_views) > 2 else 1.0)
        tabs.append(rrb.Horizontal(*cols, column_shares=shares, name=title))
        traced = [r for r in members if r.result.trace is not None
                  and r.result.trace.time_s.size]
        if not cycle_tabs and traced:  # the first traced tab's runs: each controller's cycle
            cycle_tabs = [_cycle_tab(r, title) for r in traced]
    tabs += cycle_tabs
    if active_tab is not None:  # a tab to open on (by its name): tools/screenshots
        names = [str(t.name) for t in tabs]  # (rerun finds a container tab by its index)
        active_tab = next((i for i, n in enumerate(names) if n.startswith(active_tab)), None)
    root = tabs[0] if len(tabs) == 1 else rrb.Tabs(*tabs, active_tab=active_tab)
    return rrb.Blueprint(root, collapse_panels=False)


def _skin_name(run: RecordedRun) -> str:
    *_, h, k = skin_scale(run.cut)  # the same grid and scale as the skin drawn
    return f"surface texture x{k:g}, red +{h:.3f} um / blue -{h:.3f} um"


def _cycle_tab(run: RecordedRun, title: str):
    """The clamp/push cycle of one run: the feed PZT's extension, the slides, the phase and
    clamps, the PZT's force, each at its own scale, for the axes the run drove."""
    c = f"{run.prefix}/cycle"
    who = palette.name(run.controller or "none")
    t0, t1 = run.result.trace.time_s[[0, -1]]
    span = f"{title}, {who} run, {t0:.3f}-{t1:.3f} s"
    axes = active_axes(run) or list(AXES)
    return rrb.Vertical(
        rrb.TimeSeriesView(origin=c, name=f"clamp/push cycle ({span}): feed PZT extension [um]; "
                                          "dots: phase boundaries",
                           contents=[f"+ {c}/{a}/{k}" for a in axes
                                     for k in ("extension_um", "events/phase")],
                           plot_legend=_legend()),
        rrb.TimeSeriesView(origin=c, name=f"clamp/push cycle ({span}): main slide and clamping "
                                          "stage from the window's start [um]",
                           contents=[f"+ {c}/{a}/{k}" for a in axes
                                     for k in ("main_disp_um", "clamp_stage_disp_um")],
                           plot_legend=_legend()),
        rrb.TimeSeriesView(origin=c, name=f"clamp/push cycle ({span}): phase (0 release, 1 "
                                          "settle, 2 push, 3 dwell) and clamps (1 engaged)",
                           contents=[f"+ {c}/phase"] +
                                    [f"+ {c}/{a}/clamp_engaged" for a in axes],
                           plot_legend=_legend()),
        rrb.TimeSeriesView(origin=c, name=f"clamp/push cycle ({span}): feed PZT force [N]",
                           contents=[f"+ {c}/{a}/feed_force_n" for a in axes],
                           plot_legend=_legend()),
        name=f"cycle ({who})")


def write_recording(path: str | Path, runs: Sequence[RecordedRun], *,
                    magnification: float | None = None, recording_id: str | None = None,
                    active_tab: str | None = None) -> Path:
    """Write ``runs`` into one .rrd file with a default blueprint; return its path.

    ``magnification`` of the tool tip's error in the 3D view (the lathe itself moves at
    1:1): default :func:`views.error_magnification` of the runs' tracking errors.
    """
    shared = scales(runs, magnification)
    path = Path(path)
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    # the encoded stream is read back and written by Python, not by rerun's file sink: a
    # write that fails (the disk full) is an OSError here, with its reason, and leaves no torn
    # file (files.replacing), where rerun's own sink logs its failure and may never return
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    stream = rec.binary_stream()
    try:
        rec.send_blueprint(blueprint(runs, shared=shared, active_tab=active_tab),
                           make_active=False, make_default=True)
        for run in runs:
            log_run(rec, run, magnification=shared.error_k, shared=shared)
        groups: dict[str, list[RecordedRun]] = {}
        for run in runs:
            groups.setdefault(_group(run.prefix), []).append(run)
        for group, members in groups.items():
            rec.log(f"{group}/figures", rr.TextDocument(figures_text(members, shared),
                                                        media_type="text/markdown"),
                    static=True)
        rec.flush()
    finally:
        rec.disconnect()  # ends the stream (its footer)
    with replacing(path, "wb") as f:
        f.write(stream.read() or b"")  # read once: reads in pieces break the footer's CRC
    return path
