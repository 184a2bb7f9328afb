"""Rerun recordings of runs: the only module that imports rerun.

Compute first, then log: a run fills arrays (:class:`~microlathe_sim.servo.result.RunResult`) and
:func:`write_recording` writes them columnar with ``send_columns``. Layout, for a run under the
entity prefix ``P`` (``/run`` for one run; ``/<trajectory>/<controller>`` in reproduce):

* ``P/scene/<body>/<geom>``: the lathe built from the model's own geoms (boxes, cylinders,
  spheres, with their colours); ``P/scene/<body>`` carries the body's pose over time. Slide
  motion is magnified (by default so that the largest excursion shows as about 3 mm, x1 to
  x1000 in 1-2-5 steps; stated in ``P/scene/magnification`` and the view name).
* ``P/<axis>/{reference,measured,true,error,command}``: servo-rate series per axis [um].
* ``P/spindle/speed_rpm``.
* ``P/cycle/phase``, ``P/cycle/<axis>/{extension_um,clamp_engaged,main_disp_um,
  clamp_stage_disp_um,feed_force_n}``: the clamp/push cycle at physics rate over the trace window
  (the slide displacements relative to the window's start, so they share a scale with the PZT).
* ``P/circle/{reference,actual,radial_error}``: the circle test in the x-z plane [um], the
  radial error magnified; ``P/circle/position`` is the current point over time.

Timelines: ``sim_time`` (a duration) everywhere, ``servo_tick`` (a sequence) on servo-rate data.
A default blueprint is saved in the recording.
"""

from __future__ import annotations

import math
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
    radial_error_um,
)
from microlathe_sim.machine import AXES, Machine
from microlathe_sim.servo.result import RunResult

APPLICATION_ID = "microlathe"
SERIES = ("reference", "measured", "true", "error", "command")
CIRCLE_MAGNIFICATION = 20.0


@dataclass(frozen=True)
class RecordedRun:
    """One run to record: its entity prefix, the machine it ran on and its result."""

    prefix: str
    machine: Machine
    result: RunResult
    label: str = ""
    circle: bool = False
    program: object | None = None  # an nc.Program: its path is logged beside the true path
    cut: object | None = None  # a machining.CutResult: surface and cutting forces


def _times(result: RunResult):
    return [rr.TimeColumn("sim_time", duration=result.time_s),
            rr.TimeColumn("servo_tick", sequence=np.arange(result.time_s.size))]


def _rgba(rgba) -> list[int]:
    return [int(round(255 * float(c))) for c in rgba]


def log_scene_static(rec: rr.RecordingStream, machine: Machine, prefix: str,
                     magnification: float) -> None:
    """The lathe's geoms, static, each under its body's entity with its local pose."""
    m = machine.model
    rec.log(f"{prefix}/scene", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(f"{prefix}/scene/magnification",
            rr.TextDocument(f"Slide displacements are magnified x{magnification:g} in this "
                            "3D view (the spindle's rotation is not). Lengths in metres."),
            static=True)
    for g in range(m.ngeom):
        if m.geom_group[g] > 2:
            continue
        body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g]) or "world"
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        path = f"{prefix}/scene/{body}/{name}"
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


def log_run(rec: rr.RecordingStream, run: RecordedRun, *, magnification: float) -> None:
    """Every array of one run, columnar, under ``run.prefix``."""
    p, res, mach = run.prefix, run.result, run.machine
    idx = _times(res)
    log_scene_static(rec, mach, p, magnification)
    trans, quat = body_poses(mach, res.qpos, magnification)
    m = mach.model
    for b in range(1, m.nbody):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
        rec.send_columns(f"{p}/scene/{name}", indexes=[idx[0]],
                         columns=rr.Transform3D.columns(translation=trans[:, b],
                                                        quaternion=quat[:, b]))
    for axis, tr in res.axes.items():
        values = {"reference": tr.reference_um, "measured": tr.measured_um, "true": tr.true_um,
                  "error": tr.error_um, "command": tr.command}
        for key in SERIES:
            rec.send_columns(f"{p}/{axis}/{key}", indexes=idx,
                             columns=rr.Scalars.columns(scalars=values[key]))
    rec.send_columns(f"{p}/spindle/speed_rpm", indexes=idx,
                     columns=rr.Scalars.columns(scalars=res.spindle_speed_rpm))
    if res.trace is not None and res.trace.time_s.size:
        tr = res.trace
        tidx = [rr.TimeColumn("sim_time", duration=tr.time_s)]
        rec.send_columns(f"{p}/cycle/phase", indexes=tidx,
                         columns=rr.Scalars.columns(scalars=tr.phase.astype(float)))
        for axis in AXES:
            main, stage = tr.main_um[axis], tr.clamp_stage_um[axis]
            for key, arr in (("extension_um", tr.extension_um[axis]),
                             ("clamp_engaged", tr.clamp_engaged[axis].astype(float)),
                             ("main_disp_um", main - main[0]),
                             ("clamp_stage_disp_um", stage - stage[0]),
                             ("feed_force_n", tr.feed_force_n[axis])):
                rec.send_columns(f"{p}/cycle/{axis}/{key}", indexes=tidx,
                                 columns=rr.Scalars.columns(scalars=arr))
    if run.circle:
        log_circle(rec, p, res, idx)
    if run.program is not None:
        log_program(rec, p, res, run.program, idx)
    if run.cut is not None:
        log_cut(rec, p, run.cut, magnification=magnification)


def log_cut(rec: rr.RecordingStream, prefix: str, cut, *, magnification: float,
            n_theta: int = 90, n_axial: int = 300) -> None:
    """The machined surface as a mesh on the spindle (deviation from the programmed surface
    magnified), and the cutting forces over time."""
    s = cut.surface
    ti = np.linspace(0, s.n_theta - 1, n_theta).astype(int)
    ai = np.linspace(0, s.n_a - 1, min(n_axial, s.n_a)).astype(int)
    r = s.r[np.ix_(ti, ai)]
    nominal = cut.nominal_um[ai]
    dev_um = r - nominal[None, :]
    # a skin 20 um outside the stock (the pin's cylinder would hide the real radius); the
    # deviation from the programmed surface magnified so that its 99th percentile shows as
    # 10 um, and clipped there, so that the skin never dips into the pin
    p99 = max(float(np.percentile(np.abs(dev_um), 99)), 1e-6)
    k = 10.0 / p99
    k = float(10 ** math.floor(math.log10(k)))
    shown = np.clip(dev_um, -1.5 * p99, 1.5 * p99)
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
    na = len(ai)
    tris = []
    for i in range(n_theta):
        i2 = (i + 1) % n_theta
        for j in range(na - 1):
            a0, a1 = i * na + j, i2 * na + j
            tris.append([a0, a1, a0 + 1])
            tris.append([a1, a1 + 1, a0 + 1])
    u = np.clip(shown.reshape(-1) / (1.5 * p99), -1, 1)  # blue below, white, red above
    colors = np.stack([np.where(u > 0, 255, 255 * (1 + u)), 255 * (1 - np.abs(u)),
                       np.where(u < 0, 255, 255 * (1 - u))], axis=-1).astype(np.uint8)
    rec.log(f"{prefix}/scene/spindle/machined_surface",
            rr.Mesh3D(vertex_positions=verts, triangle_indices=np.array(tris),
                      vertex_colors=colors), static=True)
    rec.log(f"{prefix}/scene/spindle/machined_surface/note",
            rr.TextDocument(f"Machined surface, drawn as a skin 20 um outside the 2 mm pin: its "
                            f"deviation from the programmed surface magnified x{k:g} and "
                            f"clipped at +/-{1.5 * p99:.3g} um (red: above, white: as "
                            "programmed, blue: below)."), static=True)
    f = cut.forces
    tidx = [rr.TimeColumn("sim_time", duration=f["time_s"])]
    for key in ("main_force_n", "thrust_force_n", "feed_force_n", "chip_area_um2",
                "chip_thickness_um"):
        rec.send_columns(f"{prefix}/cutting/{key}", indexes=tidx,
                         columns=rr.Scalars.columns(scalars=f[key]))
    rec.send_columns(f"{prefix}/cutting/spindle_rpm", indexes=tidx,
                     columns=rr.Scalars.columns(scalars=f["spindle_speed_rad_s"] * 60 /
                                                (2 * np.pi)))


def log_program(rec: rr.RecordingStream, prefix: str, res: RunResult, program, idx) -> None:
    """The programmed path and the true tool path in the x-z plane [um]."""
    strips = []
    for seg in program.segments:
        if seg.kind == "dwell":
            continue
        n = max(2, int(np.ceil(seg.length / 0.5)) + 1) if seg.kind == "arc" else 2
        strips.append(seg.point(np.linspace(0.0, seg.length, n)))
    rec.log(f"{prefix}/program/path", rr.LineStrips2D(strips, colors=[[120, 120, 120]]),
            static=True)
    x, z = res.axes["x"].true_um, res.axes["z"].true_um
    rec.log(f"{prefix}/program/actual", rr.LineStrips2D([np.c_[x, z]], colors=[[31, 119, 180]]),
            static=True)
    rec.send_columns(f"{prefix}/program/position", indexes=idx,
                     columns=rr.Points2D.columns(positions=np.c_[x, z]))


def log_circle(rec: rr.RecordingStream, prefix: str, res: RunResult, idx) -> None:
    th = np.linspace(0, 2 * np.pi, 361)
    cx, cz, r0 = CIRCLE_CENTRE_UM["x"], CIRCLE_CENTRE_UM["z"], CIRCLE_RADIUS_UM
    rec.log(f"{prefix}/circle/reference",
            rr.LineStrips2D([np.c_[cx + r0 * np.cos(th), cz + r0 * np.sin(th)]],
                            colors=[[120, 120, 120]]), static=True)
    x, z = res.axes["x"].true_um, res.axes["z"].true_um
    rec.log(f"{prefix}/circle/actual", rr.LineStrips2D([np.c_[x, z]], colors=[[31, 119, 180]]),
            static=True)
    er = radial_error_um(x, z)
    ang = np.arctan2(z - cz, x - cx)
    k = CIRCLE_MAGNIFICATION
    rec.log(f"{prefix}/circle/radial_error",
            rr.LineStrips2D([np.c_[cx + (r0 + k * er) * np.cos(ang),
                                   cz + (r0 + k * er) * np.sin(ang)]],
                            colors=[[214, 39, 40]]), static=True)
    rec.send_columns(f"{prefix}/circle/position", indexes=idx,
                     columns=rr.Points2D.columns(positions=np.c_[x, z]))
    rec.send_columns(f"{prefix}/circle/radial_error_um", indexes=idx,
                     columns=rr.Scalars.columns(scalars=er))


def blueprint(runs: Sequence[RecordedRun], *, magnification: float) -> rrb.Blueprint:
    """Default layout: 3D view, a time-series view per axis, the circle view, the cycle view.

    With several runs (reproduce), one tab per trajectory whose series views overlay its runs.
    """
    groups: dict[str, list[RecordedRun]] = {}
    for r in runs:
        groups.setdefault(r.prefix.rsplit("/", 1)[0] if r.prefix.count("/") > 1 else r.prefix,
                          []).append(r)
    tabs = []
    for group, members in groups.items():
        first = members[0].prefix
        title = group.strip("/") or "run"
        axes = [a for a in AXES if any(a in r.result.axes for r in members)]
        series = [rrb.TimeSeriesView(origin=group, name=f"{title}: {a} axis [um]",
                                     contents=[f"+ {r.prefix}/{a}/**" for r in members] +
                                              [f"- {r.prefix}/{a}/command" for r in members])
                  for a in axes]
        if any(r.program is not None for r in members):
            circle = rrb.Spatial2DView(origin=group, name=f"{title}: program path, x-z [um]",
                                       contents=[f"+ {r.prefix}/program/**" for r in members])
        else:
            circle = rrb.Spatial2DView(origin=group,
                                       name=f"{title}: circle [um], radial error x"
                                            f"{CIRCLE_MAGNIFICATION:g}",
                                       contents=[f"+ {r.prefix}/circle/**" for r in members])
        c = f"{first}/cycle"
        has_trace = any(r.result.trace is not None for r in members)
        cycle = rrb.Vertical(
            rrb.TimeSeriesView(origin=c, name=f"{title}: clamp/push cycle, PZT and slides [um]",
                               contents=[f"+ {c}/{a}/{k}" for a in AXES
                                         for k in ("extension_um", "main_disp_um",
                                                   "clamp_stage_disp_um")]),
            rrb.TimeSeriesView(origin=c, name=f"{title}: clamp/push cycle, phase and clamp",
                               contents=[f"+ {c}/phase"] +
                                        [f"+ {c}/{a}/clamp_engaged" for a in AXES]),
            rrb.TimeSeriesView(origin=c, name=f"{title}: clamp/push cycle, feed force [N]",
                               contents=[f"+ {c}/{a}/feed_force_n" for a in AXES]))
        scene = rrb.Spatial3DView(
            origin=f"{first}/scene", name=f"{title}: lathe 3D (slides x{magnification:g})",
            eye_controls=rrb.EyeControls3D(position=[0.030, -0.004, 0.036],
                                           look_target=[0.002, 0.013, 0.020],
                                           eye_up=[0.0, 0.0, 1.0]))
        right = [circle, cycle] if has_trace else [circle]
        if any(r.cut is not None for r in members):
            right.insert(1, rrb.TimeSeriesView(
                origin=group, name=f"{title}: cutting forces [N]",
                contents=[f"+ {r.prefix}/cutting/{k}" for r in members
                          for k in ("main_force_n", "thrust_force_n", "feed_force_n")]))
        tabs.append(rrb.Horizontal(scene, rrb.Vertical(*series), rrb.Vertical(*right),
                                   name=title))
    root = tabs[0] if len(tabs) == 1 else rrb.Tabs(*tabs)
    return rrb.Blueprint(root, collapse_panels=False)


def auto_magnification(runs: Sequence[RecordedRun], *, target_mm: float = 3.0) -> float:
    """A 1-2-5 magnification that shows the largest slide excursion as about ``target_mm``
    (between x1 and x1000): large enough to see, small enough that the lathe holds together."""
    reach_um = max((float(np.max(np.abs(tr.true_um))) for r in runs
                    for tr in r.result.axes.values()), default=0.0)
    if reach_um <= 0:
        return 1000.0
    k = min(max(target_mm * 1e3 / reach_um, 1.0), 1000.0)
    decade = 10 ** math.floor(math.log10(k))
    return float(max(m * decade for m in (1, 2, 5) if m * decade <= k))


def write_recording(path: str | Path, runs: Sequence[RecordedRun], *,
                    magnification: float | None = None, recording_id: str | None = None) -> Path:
    """Write ``runs`` into one .rrd file with a default blueprint; return its path.

    ``magnification`` of the slides in the 3D view: default :func:`auto_magnification`.
    """
    if magnification is None:
        magnification = auto_magnification(runs)
    path = Path(path)
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    try:
        rec.save(str(path), default_blueprint=blueprint(runs, magnification=magnification))
        for run in runs:
            log_run(rec, run, magnification=magnification)
        rec.flush()
    finally:
        rec.disconnect()
    return path
