"""Turning on the simulated lathe: cutting forces, the machined surface, and its metrics.

Geometry (from the model): the diamond tool is fixed to the base; the 2 mm brass workpiece turns
with the spindle on the stacked slides. In the workpiece's frame the tool tip is at radius
``r_t = r0 - x`` (``r0`` = 1.005 mm at the start pose: 5 um clear of the surface; the x slide
moves the workpiece towards the tool) and at axial position ``a_t = a0 + z`` measured from the
free end towards the chuck (``a0`` = -0.1 mm: the tool starts just beyond the end). The tool
nose is a circle of radius ``nose_radius_um`` (0.1 mm, a common single-crystal diamond tool for
micro-turning); it cuts the surface ``r(theta, a)`` wherever its profile
``r_t + r_n - sqrt(r_n^2 - (a - a_t)^2)`` lies inside it.

Cutting forces (diamond turning of brass at micrometre depths): the specific cutting energy grows
as the uncut chip thickness h shrinks (the size effect; Lucca, Rhorer and Komanduri, CIRP Annals
40 (1991) 69; Moriwaki and Okuda, CIRP Annals 38 (1989) 115):
``Kc(h) = Kc_ref (h / h_ref)^-x`` with Kc_ref = 800 N/mm^2 at h_ref = 10 um (brass, the
macroscopic value of machining handbooks) and x = 0.35, capped at 8000 N/mm^2 (h below about
0.14 um). The main (tangential) force is Kc times the chip area; thrust (radial) and feed (axial)
forces are 0.7 and 0.3 of it (ploughing raises the thrust ratio at these depths). The chip area
and thickness come from the material actually removed: during each chunk of the simulation the
tool sweeps an angle of the workpiece, and the volume it removes divided by the swept arc length
is the chip area. Forces act on the slides (thrust on x, feed on z) and as a torque on the
spindle (speed droop), piecewise constant over a chunk (half a phase, 0.625 ms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from microlathe_sim.errors import MicrolatheError

MAX_DEPTH_UM = 20.0
"""Deepest cut per pass the model is documented for (finishing and light roughing)."""
CHUCK_CLEARANCE_UM = 50.0


@dataclass(frozen=True)
class CuttingModel:
    """Specific-energy cutting force model with the size effect (see module docstring).

    Attributes:
        kc_ref_n_mm2: specific cutting energy at ``h_ref_um`` [N/mm^2].
        h_ref_um: reference uncut chip thickness [um].
        size_exponent: x in Kc = Kc_ref (h/h_ref)^-x (0 switches the size effect off).
        kc_max_n_mm2: cap of Kc at vanishing chip thickness [N/mm^2].
        thrust_ratio: radial / main force.
        feed_ratio: axial / main force.
    """

    kc_ref_n_mm2: float = 800.0
    h_ref_um: float = 10.0
    size_exponent: float = 0.35
    kc_max_n_mm2: float = 8000.0
    thrust_ratio: float = 0.7
    feed_ratio: float = 0.3

    def specific_energy_n_mm2(self, h_um: float) -> float:
        if h_um <= 0:
            return self.kc_max_n_mm2 if self.size_exponent > 0 else self.kc_ref_n_mm2
        kc = self.kc_ref_n_mm2 * (h_um / self.h_ref_um) ** (-self.size_exponent)
        return float(min(kc, self.kc_max_n_mm2))

    def forces_n(self, area_um2: float, h_um: float) -> tuple[float, float, float]:
        """(main, thrust, feed) forces [N] for a chip of area [um^2] and thickness [um]."""
        if area_um2 <= 0:
            return 0.0, 0.0, 0.0
        fc = self.specific_energy_n_mm2(h_um) * area_um2 * 1e-6  # N/mm^2 * mm^2
        return fc, self.thrust_ratio * fc, self.feed_ratio * fc


def nose_profile(a_um: np.ndarray, a_tool: float, r_tool: float, nose_um: float) -> np.ndarray:
    """Radius swept by the tool nose at axial positions ``a_um`` (inf outside the nose)."""
    da = np.asarray(a_um) - a_tool
    inside = np.abs(da) < nose_um
    out = np.full(np.shape(da), np.inf)
    out[inside] = r_tool + nose_um - np.sqrt(nose_um ** 2 - da[inside] ** 2)
    return out


@dataclass
class Surface:
    """The workpiece surface r(theta, a) on a grid [um]: ``r[i_theta, i_a]``."""

    a0_um: float
    da_um: float
    n_a: int
    n_theta: int = 360
    r0_um: float = 1000.0
    r: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.r = np.full((self.n_theta, self.n_a), self.r0_um)

    @property
    def a_um(self) -> np.ndarray:
        return self.a0_um + self.da_um * np.arange(self.n_a)

    @property
    def dtheta(self) -> float:
        return 2 * math.pi / self.n_theta

    def cut(self, theta: np.ndarray, a_tool: np.ndarray, r_tool: np.ndarray,
            nose_um: float) -> tuple[float, float]:
        """Sweep the nose at the given angles [rad] and positions [um]; return the removed
        volume [um^3] and the engaged width [um] (the widest cut of the sweep)."""
        theta, a_tool, r_tool = (np.atleast_1d(np.asarray(v, dtype=float))
                                 for v in (theta, a_tool, r_tool))
        span = np.abs(theta - theta[0]) if theta.size else theta
        if theta.size and span.max() >= 2 * math.pi - self.dtheta:
            # more than a revolution: cut one revolution at a time, in order
            group = np.floor(span / (2 * math.pi - self.dtheta)).astype(int)
            removed, width = 0.0, 0.0
            for g in np.unique(group):
                sel = group == g
                v, w = self.cut(theta[sel], a_tool[sel], r_tool[sel], nose_um)
                removed, width = removed + v, max(width, w)
            return removed, width
        live = r_tool < self.r0_um
        if not np.any(live):
            return 0.0, 0.0
        theta, a_tool, r_tool = theta[live], a_tool[live], r_tool[live]
        # the nose reaches into the stock only within its footprint half-width
        depth = min(self.r0_um - float(r_tool.min()), nose_um)
        half = math.sqrt(max(nose_um ** 2 - (nose_um - depth) ** 2, 0.0)) + self.da_um
        lo = int(max(0, math.floor((a_tool.min() - half - self.a0_um) / self.da_um)))
        hi = int(min(self.n_a, math.ceil((a_tool.max() + half - self.a0_um) / self.da_um) + 1))
        if hi <= lo:
            return 0.0, 0.0
        rows_i = np.floor(np.mod(theta, 2 * math.pi) / self.dtheta).astype(int) % self.n_theta
        # one sample per angle bin (the last one wins if a sweep visits a bin twice)
        rows_i, first = np.unique(rows_i[::-1], return_index=True)
        pick = len(theta) - 1 - first
        a = self.a0_um + self.da_um * np.arange(lo, hi)
        da = a[None, :] - a_tool[pick, None]
        inside = np.abs(da) < nose_um
        prof = np.where(inside, r_tool[pick, None] + nose_um -
                        np.sqrt(np.maximum(nose_um ** 2 - da ** 2, 0.0)), np.inf)
        rows = self.r[rows_i, lo:hi]
        cut = np.maximum(rows - prof, 0.0)
        if not np.any(cut > 0):
            return 0.0, 0.0
        removed = float(np.sum(cut * (rows - cut / 2))) * self.dtheta * self.da_um
        width = float(np.max(np.count_nonzero(cut > 0, axis=1))) * self.da_um
        self.r[rows_i, lo:hi] = np.minimum(rows, prof)
        return removed, width


@dataclass
class SurfaceMetrics:
    ra_um: float
    rz_um: float
    roundness_um: float
    roundness_max_um: float
    diameter_error_um: float
    evaluated_from_um: float
    evaluated_to_um: float


def surface_metrics(surface: Surface, nominal_um: np.ndarray, cut_range: tuple[float, float],
                    *, margin_um: float) -> SurfaceMetrics:
    """Roughness along the feed direction, roundness and diameter error over the cut length.

    ``nominal_um`` is the programmed surface (shape (n_a,)): the envelope of the tool nose swept
    continuously along the programmed path. The roughness profile at each angle is the surface
    minus the nominal, its mean removed: Ra = mean |e|, Rz = max - min over the evaluation length
    (the single-length Rt; ISO's Rz averages five lengths); both averaged over the angles.
    Roundness: max minus min radius over a revolution, the median over the evaluated sections
    (and the maximum). Diameter error: twice the mean radius deviation from the nominal.
    """
    a = surface.a_um
    lo, hi = max(cut_range[0], 0.0) + margin_um, cut_range[1] - margin_um
    sel = (a >= lo) & (a <= hi)
    if np.count_nonzero(sel) < 5:
        raise MicrolatheError("the cut is too short to evaluate a surface (less than the nose "
                              "radius away from its ends)")
    r = surface.r[:, sel]
    dev = r - nominal_um[sel][None, :]
    e = dev - dev.mean(axis=1, keepdims=True)
    ra = float(np.mean(np.abs(e)))
    rz = float(np.mean(e.max(axis=1) - e.min(axis=1)))
    rnd = r.max(axis=0) - r.min(axis=0)
    return SurfaceMetrics(ra_um=ra, rz_um=rz, roundness_um=float(np.median(rnd)),
                          roundness_max_um=float(np.max(rnd)),
                          diameter_error_um=float(2 * np.mean(dev)),
                          evaluated_from_um=float(lo), evaluated_to_um=float(hi))


def nominal_surface(program, surface: Surface, r0_tool_um: float, a0_tool_um: float,
                    nose_um: float, step_um: float = 0.05) -> np.ndarray:
    """The programmed surface: the nose swept continuously along the programmed path."""
    nominal = np.full(surface.n_a, surface.r0_um)
    a = surface.a_um
    for seg in program.segments:
        if seg.kind == "dwell" or seg.length == 0:
            pts = np.atleast_2d(seg.start)
        else:
            pts = seg.point(np.linspace(0, seg.length, int(seg.length / step_um) + 2))
        for x, z in pts:
            rt, at = r0_tool_um - x, a0_tool_um + z
            if rt >= surface.r0_um:
                continue
            lo = int(max(0, math.floor((at - nose_um - surface.a0_um) / surface.da_um)))
            hi = int(min(surface.n_a, math.ceil((at + nose_um - surface.a0_um) /
                                                surface.da_um) + 1))
            if hi > lo:
                nominal[lo:hi] = np.minimum(nominal[lo:hi],
                                            nose_profile(a[lo:hi], at, rt, nose_um))
    return nominal


class Cutting:
    """The cutting process inside the servo loop: called around each chunk of physics steps.

    It reads the slides and the spindle, sweeps the tool over the surface, computes the forces
    and applies them (``qfrc_applied``) for the next chunk; it records a force history.
    """

    chunks_per_phase = 2

    def __init__(self, machine, surface: Surface, *, nose_um: float = 100.0,
                 model: CuttingModel | None = None) -> None:
        self.machine = machine
        self.surface = surface
        self.nose_um = nose_um
        self.model = model or CuttingModel()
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
        self.records: list[tuple] = []
        self._last = None
        self._forces = (0.0, 0.0, 0.0)

    def tool_position(self, d) -> tuple[float, float, float]:
        """(angle [rad], axial a_t [um], radial r_t [um]) of the tool in the workpiece frame."""
        return (float(d.qpos[self.spindle_qpos]),
                self.a0_tool_um + d.qpos[self.z.main_qpos] * 1e6,
                self.r0_tool_um - d.qpos[self.x.main_qpos] * 1e6)

    def before(self, m, d) -> None:
        if self._last is None:
            self._last = (d.time, *self.tool_position(d))
        fc, ft, ff = self._forces
        d.qfrc_applied[self.x.main_dof] = -ft  # pushes the workpiece away from the tool
        d.qfrc_applied[self.z.main_dof] = ff
        d.qfrc_applied[self.spindle_dof] = -fc * self._last[3] * 1e-6

    def after(self, m, d) -> None:
        t0, th0, a0, r0 = self._last
        th1, a1, r1 = self.tool_position(d)
        dth = th1 - th0
        n = max(1, int(math.ceil(abs(dth) / self.surface.dtheta)))
        f = (np.arange(n) + 0.5) / n
        removed, width = self.surface.cut(th0 + f * dth, a0 + f * (a1 - a0), r0 + f * (r1 - r0),
                                          self.nose_um)
        arc = abs(dth) * max(0.5 * (r0 + r1), 1.0)
        if removed > 0 and arc > 0:
            area = removed / arc  # um^2 of chip cross-section
            h = area / max(width, self.surface.da_um)
            fc, ft, ff = self.model.forces_n(area, h)
            da = a1 - a0
            ff = -math.copysign(ff, da) if abs(da) > 1e-9 else 0.0
        else:
            area = h = 0.0
            fc = ft = ff = 0.0
        self._forces = (fc, ft, ff)
        omega = d.qvel[self.spindle_dof]
        self.records.append((d.time, fc, ft, ff, area, h, a1, r1, omega))
        self._last = (d.time, th1, a1, r1)

    def end(self, m, d) -> None:
        d.qfrc_applied[self.x.main_dof] = 0.0
        d.qfrc_applied[self.z.main_dof] = 0.0
        d.qfrc_applied[self.spindle_dof] = 0.0

    def history(self) -> dict[str, np.ndarray]:
        arr = np.array(self.records, dtype=float).reshape(-1, 9)
        keys = ("time_s", "main_force_n", "thrust_force_n", "feed_force_n", "chip_area_um2",
                "chip_thickness_um", "tool_axial_um", "tool_radius_um", "spindle_speed_rad_s")
        return {k: arr[:, i] for i, k in enumerate(keys)}


# -- a cut: program checks, the run, the surface -------------------------------------------------
CONTROLLERS = ("pi", "rm", "rm_r1", "none")


@dataclass
class CutResult:
    experiment: object
    surface: Surface
    nominal_um: np.ndarray
    metrics: dict
    forces: dict
    cutting: Cutting


def check_program(program, motion, cutting: Cutting) -> dict:
    """Refuse what cannot be cut: too deep a pass, the chuck in the way, the spindle stopped.

    Returns the predicted steady cutting (depth, feed per revolution, forces) per sample.
    """
    nose = cutting.nose_um
    r_stock, L = cutting.r_stock_um, cutting.stickout_um
    grid = np.arange(-nose - 10.0, L + nose, 1.0)
    left = np.full(grid.size, r_stock)  # the programmed surface, pass by pass
    n = motion.time_s.size
    depth = np.zeros(n)
    rt = cutting.r0_tool_um - motion.x_um
    at = cutting.a0_tool_um + motion.z_um
    before = left.copy()  # the material at the start of the current pass
    for k in range(n):
        lo = np.searchsorted(grid, at[k] - nose)
        hi = np.searchsorted(grid, at[k] + nose)
        cutting_now = False
        if hi > lo and rt[k] < r_stock:
            prof = nose_profile(grid[lo:hi], at[k], rt[k], nose)
            on_part = (grid[lo:hi] >= 0) & (grid[lo:hi] <= L)
            cutting_now = bool(np.any(on_part & (left[lo:hi] - prof > 1e-9)))
            d = float(np.max(np.where(on_part, before[lo:hi] - prof, 0.0)))
        if not cutting_now:
            before = left.copy()  # between passes
            continue
        depth[k] = d
        line = motion.line[k]
        if d > MAX_DEPTH_UM + 1e-6:
            raise MicrolatheError(f"{program.path}:{line}: the cut is {d:.1f} um deep; the "
                                  f"cutting model is documented up to {MAX_DEPTH_UM:g} um a "
                                  "pass: split it into passes")
        if abs(motion.spindle_rpm[k]) < 1.0:
            raise MicrolatheError(f"{program.path}:{line}: the tool engages the workpiece "
                                  "while the spindle is stopped (M3/M4 with S first)")
        if at[k] + nose > L - CHUCK_CLEARANCE_UM:
            raise MicrolatheError(f"{program.path}:{line}: the tool would reach the chuck "
                                  f"(axial {at[k] / 1000:.3f} mm of a {L / 1000:g} mm "
                                  "stick-out)")
        left[lo:hi] = np.where(on_part, np.minimum(left[lo:hi], prof), left[lo:hi])
    # steady chip: depth x feed per revolution
    va = np.gradient(at, motion.time_s) if n > 1 else np.zeros(n)
    rev_s = np.abs(motion.spindle_rpm) / 60.0
    f_rev = np.where(rev_s > 0, np.abs(va) / np.maximum(rev_s, 1e-9), 0.0)
    forces = np.array([cutting.model.forces_n(depth[k] * f_rev[k], f_rev[k])
                       for k in range(n)])
    feed_force = -np.sign(va) * forces[:, 2]
    return {"depth_um": depth, "feed_per_rev_um": f_rev, "main_force_n": forces[:, 0],
            "feed_force_n": feed_force, "engaged": depth > 0}


def machine_program(path, controller: str = "rm", *, settings=None, machine=None,
                    scale: float = 1.0, da_um: float = 0.1, nose_um: float = 100.0,
                    tail_s: float = 0.05, model: CuttingModel | None = None) -> CutResult:
    """Cut the part program ``path`` with ``controller`` (pi, rm, rm_r1 or none)."""
    from controllers import WithRejection
    from microlathe_sim import nc
    from microlathe_sim.experiment import program_setup
    from microlathe_sim.machine import AXES
    from microlathe_sim.servo import ServoLoop

    if controller not in CONTROLLERS:
        raise MicrolatheError(f"unknown controller '{controller}' (choose from "
                              f"{', '.join(CONTROLLERS)})")
    base = "rm" if controller == "rm_r1" else controller
    setup = program_setup(path, base, scale=scale, settings=settings, machine=machine,
                          tail_s=tail_s)
    program, machine, motion, config, controllers = (
        setup.program, setup.machine, setup.motion, setup.config, setup.controllers)
    probe = Cutting(machine, Surface(0.0, 1.0, 1, 1), nose_um=nose_um, model=model)
    a_min = probe.a0_tool_um + float(np.min(motion.z_um)) - nose_um - 5
    a_max = probe.a0_tool_um + float(np.max(motion.z_um)) + nose_um + 5
    a_lo, a_hi = max(0.0, a_min), min(probe.stickout_um, a_max)
    if a_hi <= a_lo:
        raise MicrolatheError(f"program {path} never reaches the workpiece")
    surface = Surface(a_lo, da_um, int(math.ceil((a_hi - a_lo) / da_um)) + 1,
                      r0_um=probe.r_stock_um)
    cutting = Cutting(machine, surface, nose_um=nose_um, model=model)
    predicted = check_program(program, motion, cutting)
    if controller == "rm_r1":
        # R1 = G1/G for the z slide: each step is shortened by F/k (the feed PZT's compliance),
        # G1 = (1/k)/(D s) [um/N] while stepping; its static part alpha2/(k D) [command/N].
        # The x slide is held by friction far above the cutting forces: G1 = 0, no R1.
        rm = controllers["z"]
        k_um = machine.design.pzt_stiffness_n_per_m * 1e-6
        gain = rm.alpha2 / (k_um * config.servo_period_s)
        controllers["z"] = WithRejection(rm, gain, schedule=predicted["feed_force_n"])
    volts = motion.spindle_rpm / 15000.0 * machine.design.spindle_voltage_v
    result = ServoLoop(machine, config).run(
        controllers, references={"x": motion.x_ref_um, "z": motion.z_ref_um},
        spindle_voltage_v=volts, process=cutting)
    nominal = nominal_surface(program, surface, cutting.r0_tool_um, cutting.a0_tool_um,
                              nose_um)
    hist = cutting.history()
    cut_a = hist["tool_axial_um"][hist["chip_area_um2"] > 0]
    if cut_a.size == 0:
        raise MicrolatheError(f"program {path}: the tool never cut the workpiece")
    sm = surface_metrics(surface, nominal, (float(cut_a.min()), float(cut_a.max())),
                         margin_um=nose_um * 0.5)
    resultant = np.sqrt(hist["main_force_n"] ** 2 + hist["thrust_force_n"] ** 2 +
                        hist["feed_force_n"] ** 2)
    ce = nc.contour_error_um(program, result.axes["x"].true_um, result.axes["z"].true_um)
    rpm = result.spindle_speed_rpm
    eng = np.interp(result.time_s, hist["time_s"], (hist["chip_area_um2"] > 0).astype(float))
    metrics = {
        "ra_um": sm.ra_um, "rz_um": sm.rz_um, "roundness_um": sm.roundness_um,
        "roundness_max_um": sm.roundness_max_um, "diameter_error_um": sm.diameter_error_um,
        "max_cutting_force_n": float(np.max(resultant)),
        "max_main_force_n": float(np.max(hist["main_force_n"])),
        "max_thrust_force_n": float(np.max(hist["thrust_force_n"])),
        "max_feed_force_n": float(np.max(np.abs(hist["feed_force_n"]))),
        "spindle_droop_rpm": float(np.max((np.abs(motion.spindle_rpm) - np.abs(rpm))[eng > 0.5])
                                   if np.any(eng > 0.5) else 0.0),
        "contour_error_max_um": float(np.max(ce)),
        "contour_error_rms_um": float(np.sqrt(np.mean(ce ** 2))),
        "evaluated_axial_um": [sm.evaluated_from_um, sm.evaluated_to_um],
        "nose_radius_um": nose_um, "grid_um": da_um, "program_duration_s": motion.duration_s,
        "sim_s": result.sim_s, "wall_s": result.wall_s, "rtf": result.rtf,
        "warnings": setup.warnings,
        "controller": controller,
    }
    from microlathe_sim.experiment import Experiment
    from microlathe_sim.experiment import metrics as run_metrics

    ex = Experiment(trajectory=str(path), controller=controller, axes=AXES, result=result,
                    metrics=run_metrics(result, "program", AXES),
                    controller_repr={a: repr(c) for a, c in controllers.items()},
                    machine=machine)
    ex.program = program
    ex.motion = motion
    return CutResult(ex, surface, nominal, metrics, hist, cutting)


# -- outputs ---------------------------------------------------------------------------------------
def profile_figure(cut: CutResult, path) -> None:
    """The profile along the axis: surface and programmed surface, and the deviation."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = cut.surface
    a = s.a_um
    lo, hi = cut.metrics["evaluated_axial_um"]
    fig, (top, bot) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    top.plot(a, s.r[0], color="#1f77b4", lw=1.0, label="machined, at 0 deg")
    top.plot(a, cut.nominal_um, "k--", lw=0.8, label="programmed")
    top.set_ylabel("radius [um]")
    top.legend(fontsize=8)
    top.grid(alpha=0.3)
    sel = (a >= lo) & (a <= hi)
    dev = s.r[0] - cut.nominal_um
    bot.plot(a[sel], 1e3 * (dev[sel] - dev[sel].mean()), color="#d62728", lw=0.8)
    bot.set_xlabel("axial position from the free end [um]")
    bot.set_ylabel("roughness profile [nm]")
    m = cut.metrics
    bot.set_title(f"Ra {1e3 * m['ra_um']:.1f} nm, Rz {1e3 * m['rz_um']:.1f} nm "
                  f"(evaluated {lo:.0f}-{hi:.0f} um)", fontsize=10)
    bot.grid(alpha=0.3)
    fig.suptitle(f"machined profile along the axis ({m['controller']})", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def roundness_figure(cut: CutResult, path) -> None:
    """Polar plot of the radius deviation over a revolution at the middle of the cut."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = cut.surface
    lo, hi = cut.metrics["evaluated_axial_um"]
    mid = int(np.argmin(np.abs(s.a_um - 0.5 * (lo + hi))))
    r = s.r[:, mid]
    dev = (r - r.mean()) * 1e3
    span = max(float(np.ptp(dev)), 1e-3)
    th = np.linspace(0, 2 * np.pi, s.n_theta, endpoint=False)
    fig = plt.figure(figsize=(5.5, 5.5))
    ax = fig.add_subplot(projection="polar")
    base = 2 * span
    ax.plot(np.r_[th, th[0]], np.r_[base + dev, base + dev[0]], color="#1f77b4")
    ax.plot(th, np.full_like(th, base), "k:", lw=0.8)
    ax.set_yticklabels([])
    ax.set_title(f"roundness at {s.a_um[mid]:.0f} um: {float(np.ptp(dev)):.2f} nm "
                 f"(deviation magnified, reference circle dotted)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_cut(cut: CutResult, out_dir) -> list:
    import json
    from pathlib import Path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    profile_figure(cut, out / "profile.png")
    roundness_figure(cut, out / "roundness.png")
    (out / "machining.json").write_text(json.dumps(cut.metrics, indent=2))
    return [out / "machining.json", out / "profile.png", out / "roundness.png"]


PAPER_ROUGHNESS_UM = 1.5
PAPER_ROUNDNESS_UM = 2.5


def compare_report(metrics: dict, program: str) -> str:
    """MACHINING.md: PI, RM and RM+R1 on one cut beside the paper's 1.5 um and 2.5 um."""
    rows = [("Ra [um]", "ra_um", ""), ("Rz (single length) [um]", "rz_um", "1.5 (roughness)"),
            ("roundness, median section [um]", "roundness_um", "2.5"),
            ("roundness, worst section [um]", "roundness_max_um", ""),
            ("diameter error [um]", "diameter_error_um", ""),
            ("max cutting force [N]", "max_cutting_force_n", ""),
            ("spindle droop while cutting [rpm]", "spindle_droop_rpm", ""),
            ("contour error, max [um]", "contour_error_max_um", "")]
    ctrls = list(metrics)
    lines = [f"# Machining: {program}\n",
             "Made by `microlathe machine --compare`. Surface from the tool nose "
             f"(radius {metrics[ctrls[0]]['nose_radius_um']:g} um) swept along the true "
             "simulated tool path; forces from the specific-energy model "
             "(`microlathe_sim/machining.py`).\n",
             "| metric | paper | " + " | ".join(ctrls) + " |",
             "|---|---|" + "---|" * len(ctrls)]
    for label, key, paper in rows:
        lines.append(f"| {label} | {paper} | " +
                     " | ".join(f"{metrics[c][key]:.4f}" for c in ctrls) + " |")
    ra = max(metrics[c]["rz_um"] for c in ctrls)
    rd = max(metrics[c]["roundness_max_um"] for c in ctrls)
    lines.append("")
    lines.append(
        f"- The simulated surface is far finer than the paper's: Rz at most {ra:.3f} um against "
        f"{PAPER_ROUGHNESS_UM} um, roundness at most {rd:.3f} um against {PAPER_ROUNDNESS_UM} "
        "um. The simulation has only kinematic roughness (the feed marks of the nose, the "
        "step-feed motion, the servo's error) and the cutting-force deflections; the real "
        "machine's surface also carries spindle error motion and runout, tool-edge "
        "roughness and wear, vibration and the material's response, none of which are "
        "modelled. The paper's figures are measurements of all of that.")
    f = max(metrics[c]["max_cutting_force_n"] for c in ctrls)
    lines.append(
        f"- Cutting forces stay below {f:.3f} N, far under the 1.2 N that holds each slide: "
        "they do not move the slides, they only shorten the steps by F/k (nanometres). R1 "
        "(eq. 4) therefore has almost nothing to reject here; the RM+R1 column shows how "
        "little it changes.")
    return "\n".join(lines) + "\n"
