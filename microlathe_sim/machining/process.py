"""The cutting process inside the servo loop, and the checks of a program before it cuts.

:class:`Cutting` is the servo loop's process strategy: it acts on the MuJoCo model between
chunks of physics steps (never inside one). It may import the machining modules below it,
``microlathe_sim.errors`` and mujoco; the machine it acts on is passed in.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from microlathe_sim.errors import MicrolatheError
from microlathe_sim.machining.forces import CuttingModel
from microlathe_sim.machining.passes import StockGeometry, passes
from microlathe_sim.machining.sources import ErrorSources, SpindleErrorSignal
from microlathe_sim.machining.surface import Surface
from microlathe_sim.nc.tools import DIAMOND


class Cutting:
    """The cutting process inside the servo loop: called around each chunk of physics steps.

    It reads the slides and the spindle, sweeps the tool over the surface, computes the forces
    and applies them (``qfrc_applied``) for the next chunk; it records a force history.
    """

    chunks_per_phase = 2

    def __init__(self, machine, surface: Surface, *, nose_um: float | None = None,
                 model: CuttingModel | None = None, sources: ErrorSources | None = None,
                 duration_s: float = 1.0) -> None:
        self.machine = machine
        self.surface = surface
        self.nose_um = nose_um if nose_um is not None else DIAMOND.nose_radius_mm * 1e3
        self.model = model or CuttingModel()
        self.sources = sources or ErrorSources()
        if self.sources.spindle is not None and self.sources.spindle.nominal_rpm is None:
            self.sources = dataclasses.replace(self.sources, spindle=dataclasses.replace(
                self.sources.spindle, nominal_rpm=machine.spindle_rated_rpm))
        self.spindle_error = (SpindleErrorSignal(self.sources.spindle, duration_s)
                              if self.sources.spindle else None)
        self.min_chip_um = self.sources.edge.min_chip_um if self.sources.edge else 0.0
        # the sweep samples the tool at chunk ends: with the tool post's 1.7 kHz mode loaded,
        # a tenth of a phase (0.125 ms, 4.7 samples a period), else half a phase; either way
        # the surface is swept, and the chip's forces set, every half phase. The force's
        # update rate moves the figures within their own spread (model/README.md, "Error
        # sources": Ra 0.045-0.052 um, RONt 0.315-0.325 um for 0.125-0.625 ms)
        self.chunks_per_phase = 10 if self.sources.compliance else 2
        self.sweep_every = self.chunks_per_phase // 2
        self._path: list = []
        self._chip = (0.0, 0.0)
        m = machine.model
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        tool = m.geom("diamond_tool").id
        wp = m.geom("workpiece").id
        # radial distance of the tool's face from the spindle axis, at the start pose [um]
        self.r0_tool_um = (d.geom_xpos[tool][0] - m.geom_size[tool][0] -
                           d.geom_xpos[wp][0]) * 1e6
        self.r_stock_um = m.geom_size[wp][0] * 1e6
        free_end_y = d.geom_xpos[wp][1] + m.geom_size[wp][1]
        self.a0_tool_um = (free_end_y - d.geom_xpos[tool][1]) * 1e6
        self.stickout_um = 2 * m.geom_size[wp][1] * 1e6
        self.x = machine.axis["x"]
        self.z = machine.axis["z"]
        self.spindle_qpos = machine.spindle_qpos
        self.spindle_dof = machine.spindle_dof
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "tool_post")
        if self.sources.compliance and jid < 0:
            raise MicrolatheError("the compliance error source needs the model's tool_post "
                                  "joint (model/microlathe.xml)")
        self.tool_dof = int(m.jnt_dofadr[jid]) if jid >= 0 else None
        self.tool_qpos = int(m.jnt_qposadr[jid]) if jid >= 0 else None
        self.records: list[tuple] = []
        self._last = None
        self._forces = (0.0, 0.0, 0.0)

    @property
    def stock(self) -> StockGeometry:
        """The tool and the pin at the start pose, as the compiled model has them."""
        return StockGeometry(self.r0_tool_um, self.a0_tool_um, self.r_stock_um,
                             self.stickout_um)

    def tool_position(self, d) -> tuple[float, float, float]:
        """(angle [rad], axial a_t [um], radial r_t [um]) of the tool in the workpiece frame,
        from the slides and the tool post's deflection (the spindle's error motion is added
        along each sweep, see :meth:`after`)."""
        post = d.qpos[self.tool_qpos] * 1e6 if self.tool_qpos is not None else 0.0
        return (float(d.qpos[self.spindle_qpos]),
                self.a0_tool_um + d.qpos[self.z.main_qpos] * 1e6,
                self.r0_tool_um - d.qpos[self.x.main_qpos] * 1e6 + post)

    def before(self, m, d) -> None:
        if self._last is None:
            self._last = (d.time, *self.tool_position(d))
            self._path = [self._last]
        fc, ft, ff = self._forces
        d.qfrc_applied[self.x.main_dof] = -ft  # pushes the workpiece away from the tool
        if self.sources.compliance:
            d.qfrc_applied[self.tool_dof] = ft  # and the tool away from the workpiece
        d.qfrc_applied[self.z.main_dof] = ff
        # the cut's torque opposes the rotation, whichever way the spindle turns (M3 or M4)
        turning = math.copysign(1.0, d.qvel[self.spindle_dof]) if d.qvel[self.spindle_dof] \
            else 0.0
        d.qfrc_applied[self.spindle_dof] = -turning * fc * self._last[3] * 1e-6

    def after(self, m, d) -> None:
        """Note where the tool is; every ``sweep_every`` chunks, sweep it along the path of
        the chunk ends since the last sweep (piecewise linear), and set the forces the chip
        makes for what follows."""
        th1, a1, r1 = self.tool_position(d)
        self._path.append((d.time, th1, a1, r1))
        omega = d.qvel[self.spindle_dof]
        post = d.qpos[self.tool_qpos] * 1e6 if self.tool_qpos is not None else 0.0
        if len(self._path) <= self.sweep_every:
            fc, ft, ff = self._forces
            self.records.append((d.time, fc, ft, ff, *self._chip, a1, r1, omega, post))
            return
        path = np.array(self._path)
        self._path = [self._path[-1]]
        self._last = (d.time, th1, a1, r1)
        reach = self.spindle_error.bound_um if self.spindle_error is not None else 0.0
        if path[:, 3].min() - reach >= self.surface.r0_um:  # nowhere near the stock
            self._forces, self._chip = (0.0, 0.0, 0.0), (0.0, 0.0)
            self.records.append((d.time, 0.0, 0.0, 0.0, 0.0, 0.0, a1, r1, omega, post))
            return
        parts = []
        for (t0, th0, a0, r0), (t_1, th_1, a_1, r_1) in zip(path[:-1], path[1:], strict=True):
            n = max(1, int(math.ceil(abs(th_1 - th0) / self.surface.dtheta)))
            f = (np.arange(n) + 0.5) / n
            parts.append(np.stack([t0 + f * (t_1 - t0), th0 + f * (th_1 - th0),
                                   a0 + f * (a_1 - a0), r0 + f * (r_1 - r0)]))
        ts, th, a, r = np.concatenate(parts, axis=1)
        if self.spindle_error is not None:  # the axis moves towards the tool: less radius
            r = r - self.spindle_error.radial_um(th, ts)
            a = a - self.spindle_error.axial_um(th, ts)
        removed, width = self.surface.cut(th, a, r, self.nose_um, self.min_chip_um)
        dth = path[-1, 1] - path[0, 1]
        arc = abs(dth) * max(float(np.mean(path[:, 3])), 1.0)
        if removed > 0 and arc > 0:
            area = removed / arc  # um^2 of chip cross-section
            h = area / max(width, self.surface.da_um)
            fc, ft, ff = self.model.forces_n(area, h)
            da = path[-1, 2] - path[0, 2]
            ff = -math.copysign(ff, da) if abs(da) > 1e-9 else 0.0
        else:
            area = h = 0.0
            fc = ft = ff = 0.0
        self._forces, self._chip = (fc, ft, ff), (area, h)
        self.records.append((d.time, fc, ft, ff, area, h, a1, r1, omega, post))

    def end(self, m, d) -> None:
        d.qfrc_applied[self.x.main_dof] = 0.0
        d.qfrc_applied[self.z.main_dof] = 0.0
        d.qfrc_applied[self.spindle_dof] = 0.0
        if self.tool_dof is not None:
            d.qfrc_applied[self.tool_dof] = 0.0

    def history(self) -> dict[str, np.ndarray]:
        arr = np.array(self.records, dtype=float).reshape(-1, 10)
        keys = ("time_s", "main_force_n", "thrust_force_n", "feed_force_n", "chip_area_um2",
                "chip_thickness_um", "tool_axial_um", "tool_radius_um", "spindle_speed_rad_s",
                "toolpost_deflection_um")
        return {k: arr[:, i] for i, k in enumerate(keys)}


def check_program(program, motion, cutting: Cutting) -> dict:
    """Refuse what cannot be cut: too deep a pass (along the tool's engagement,
    :mod:`~microlathe_sim.machining.passes`), the chuck in the way, the spindle stopped; the
    first such pass, as ``microlathe check`` warns of every one.

    Returns the predicted steady cutting (depth, feed per revolution, forces) per sample."""
    found, refused = passes(program, motion, cutting.stock, cutting.nose_um)
    if refused:
        raise MicrolatheError(refused[0].message)
    depth = found["depth_um"]
    n = motion.time_s.size
    # steady chip: depth x feed per revolution, the feed along the path (axial when turning,
    # radial when facing)
    at = cutting.a0_tool_um + motion.z_um
    rt = cutting.r0_tool_um - motion.x_um
    va = np.gradient(at, motion.time_s) if n > 1 else np.zeros(n)
    vr = np.gradient(rt, motion.time_s) if n > 1 else np.zeros(n)
    speed = np.hypot(va, vr)
    rev_s = np.abs(motion.spindle_rpm) / 60.0
    f_rev = np.where(rev_s > 0, speed / np.maximum(rev_s, 1e-9), 0.0)
    forces = np.array([cutting.model.forces_n(depth[k] * f_rev[k], f_rev[k])
                       for k in range(n)]).reshape(n, 3)
    # the feed force opposes the motion: its axial part loads the z slide
    axial = np.where(speed > 0, va / np.maximum(speed, 1e-300), 0.0)
    feed_force = -axial * forces[:, 2]
    return {"depth_um": depth, "feed_per_rev_um": f_rev, "main_force_n": forces[:, 0],
            "feed_force_n": feed_force, "engaged": found["engaged"]}
