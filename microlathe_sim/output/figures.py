"""PNG figures of a reproduce run (matplotlib, no display needed), in the spirit of the
paper's Figs. 6-9: response and following error against time, and the circle in the plane."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from microlathe_sim.experiments.reproduce import (  # noqa: E402
    CONTROLLER_LABELS,
    PAPER,
    PAPER_OMEGA_N,
    distinct_controllers,
)
from microlathe_sim.experiments.trajectories import (  # noqa: E402
    CIRCLE_CENTRE_UM,
    CIRCLE_RADIUS_UM,
)
from microlathe_sim.files import save_figure
from microlathe_sim.output import palette, views  # noqa: E402


def _labels(summary):
    """Panel titles of the distinct runs, in order (``rm_best`` merged into ``rm`` when the
    scan's best wn is the paper's: one run, one panel)."""
    best = summary["design"]["rm"]["omega_n_best"]
    labels = dict(CONTROLLER_LABELS)
    labels["rm_best"] = f"RM eq. 12, wn = {best:g} (best)"
    if best == PAPER_OMEGA_N:
        labels["rm"] = f"RM eq. 12, wn = {PAPER_OMEGA_N:g} (also the scan's best)"
    return {c: labels[c] for c in distinct_controllers(summary)}


def _error_limits(errors):
    vals = np.concatenate([np.abs(e) for e in errors])
    vals = vals[np.isfinite(vals)]
    if not vals.size:
        return 1.0
    return palette.error_limit_um(float(np.percentile(vals, 99.5)))


def mark_off_scale(ax, t, values, lim: float, unit: str = "um") -> list:
    """Mark where ``values`` leave the axis's +/-``lim``: an arrow at the edge and the peak's
    value and time, for the largest excursion above and the largest below. Returns the
    annotations made (none when everything is on scale)."""
    t, v = np.asarray(t), np.asarray(values)
    notes = []
    for sign in (1.0, -1.0):
        out = np.flatnonzero(np.isfinite(v) & (sign * v > lim))
        if not out.size:
            continue
        k = out[np.argmax(sign * v[out])]
        frac = (t[k] - t[0]) / (t[-1] - t[0]) if t[-1] > t[0] else 0.5
        ha = "left" if frac < 0.2 else "right" if frac > 0.8 else "center"  # stay inside
        notes.append(ax.annotate(
            f"{v[k]:+.3g} {unit} at {t[k]:.3g} s (off scale)", xy=(t[k], sign * lim),
            xytext=(t[k], sign * 0.72 * lim), fontsize=7, ha=ha,
            va="top" if sign > 0 else "bottom", color="0.25",
            arrowprops={"arrowstyle": "->", "color": "0.25", "lw": 0.8}))
    return notes


ERROR_LINES = {
    "linear": [("paper: PI max {:g} um", PAPER["linear"]["pi_max_error_um"], "--"),
               ("paper: RM max below {:g} um (target)",
                PAPER["linear"]["rm_max_error_um_below"], ":")],
    "sine": [("paper: RM max below {:g} um (target)", PAPER["sine"]["rm_max_error_um_below"],
              ":")],
    "step": [("paper: PI steady state {:g} um", PAPER["step"]["pi_steady_state_error_um"], "--"),
             ("paper: RM steady state below {:g} um (target)",
              PAPER["step"]["rm_steady_state_error_um_below"], ":")],
}
"""The paper's figures drawn at +/- their value on the error panels."""


def trajectory_figure(summary, experiments, trajectory: str, path: Path) -> Path:
    labels = _labels(summary)
    ctrls = [c for c in labels if (trajectory, c) in experiments]
    fig, axes = plt.subplots(2, len(ctrls), figsize=(4.2 * len(ctrls), 6.0), sharex=True,
                             squeeze=False)
    errs = []
    # the error axis shows tracking (after 0.1 s) or, for the step, the settled part (after
    # the slide has arrived: the initial 100 um error is off scale)
    t_from = 0.4 if trajectory == "step" else 0.1
    for c in ctrls:
        ex = experiments[(trajectory, c)]
        tr = ex.result.axes[ex.axes[0]]
        t = ex.result.time_s
        errs.append(tr.error_um[t >= min(t_from, t[-1])])
    lim = _error_limits(errs)
    for j, c in enumerate(ctrls):
        ex = experiments[(trajectory, c)]
        axis = ex.axes[0]
        tr = ex.result.axes[axis]
        t = ex.result.time_s
        top, bottom = axes[0, j], axes[1, j]
        top.plot(t, tr.reference_um, "--", color=palette.REFERENCE_COLOR,
                 lw=palette.WIDTHS["reference"], label="reference")
        top.plot(t, tr.true_um, color=palette.color(c), lw=palette.WIDTHS["true"] * 0.6,
                 label="true position")
        top.set_title(labels[c], fontsize=10)
        top.set_ylabel(f"{axis} position [um]")
        top.grid(alpha=0.3)
        bottom.plot(t, tr.measured_error_um, color=palette.light(palette.color(c)),
                    lw=palette.WIDTHS["encoder"], label="encoder error")
        bottom.plot(t, tr.error_um, color=palette.color(c), lw=palette.WIDTHS["true"] * 0.6,
                    label="following error (true)")
        for label, value, style in ERROR_LINES.get(trajectory, []):
            for sign in (1, -1):
                bottom.axhline(sign * value, color="0.2", lw=0.8, ls=style,
                               label=label.format(value) if sign > 0 else None)
        bottom.set_ylim(-lim, lim)
        mark_off_scale(bottom, t, tr.error_um, lim)
        bottom.set_xlabel("time [s]")
        bottom.set_ylabel("error [um]")
        bottom.grid(alpha=0.3)
        if j == 0:
            top.legend(fontsize=8, loc="best")
            bottom.legend(fontsize=8, loc="best")
    fig.suptitle(f"{trajectory}: response and following error (simulated micro-lathe)",
                 fontsize=12)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def circle_figure(summary, experiments, path: Path) -> Path:
    """The circle per controller, on shared axes and at one radial-error scale: the error
    magnified by the largest 1-2-5 factor k with max|e| k <= 0.3 R over every controller,
    drawn as a band about the reference with +/-0.5 and +/-1 um guide rings and a scale bar;
    below, the radial error against time on one shared axis."""
    from matplotlib.collections import LineCollection

    labels = _labels(summary)
    ctrls = [c for c in labels if ("circle", c) in experiments]
    paths = {c: (experiments[("circle", c)].result.axes["x"].true_um,
                 experiments[("circle", c)].result.axes["z"].true_um) for c in ctrls}
    peak = views.max_radial_error_um(paths.values())
    k = views.circle_gain(peak)
    fig, axes = plt.subplots(2, len(ctrls), figsize=(3.6 * len(ctrls), 6.6), squeeze=False,
                             gridspec_kw={"height_ratios": [3, 1.2]}, sharey="row")
    cx, cz, r0 = CIRCLE_CENTRE_UM["x"], CIRCLE_CENTRE_UM["z"], CIRCLE_RADIUS_UM
    half = views.CIRCLE_HALF_VIEW * r0
    bar = views.scale_bar_um(k)
    for j, c in enumerate(ctrls):
        x, z = paths[c]
        _, ring, outer, er = views.circle_band(x, z, k)
        col = palette.color(c)
        ax = axes[0, j]
        for i, e in enumerate(views.guide_rings_um(k)):
            for sign in (1, -1):
                g = views.ring_xz(r0 + sign * k * e)
                ax.plot(g[:, 0], g[:, 1], ":", color="0.6", lw=0.7)
            at = np.deg2rad(50 - 22 * i)  # the labels apart, outside the rings
            ax.text(cx + (r0 + k * e) * np.cos(at), cz + (r0 + k * e) * np.sin(at),
                    f" +/-{e:g} um", fontsize=6, color="0.35", va="bottom")
        g = views.ring_xz(r0)
        ax.plot(g[:, 0], g[:, 1], "--", color=palette.REFERENCE_COLOR,
                lw=palette.WIDTHS["reference"], label="reference")
        ax.add_collection(LineCollection(np.stack([ring, outer], axis=1),
                                         colors=palette.light(col, 0.5), lw=0.6))
        ax.plot(outer[:, 0], outer[:, 1], color=col, lw=1.0, label=f"radial error x{k:g}")
        ax.plot([cx - 1.45 * r0] * 2, [cz - 1.45 * r0, cz - 1.45 * r0 + k * bar], color="k",
                lw=2.5, solid_capstyle="butt")
        ax.text(cx - 1.40 * r0, cz - 1.45 * r0 + 0.5 * k * bar, f"{bar:g} um error",
                fontsize=7, va="center")
        ax.set_xlim(cx - half, cx + half)
        ax.set_ylim(cz - half, cz + half)
        ax.set_aspect("equal")
        ax.set_title(f"{labels[c]}\nradial error max {np.max(np.abs(er)):.2f} um",
                     fontsize=9)
        ax.set_xlabel("x [um]")
        ax.grid(alpha=0.3)
        if j == 0:
            ax.set_ylabel("z [um]")
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.12), ncol=2,
                      frameon=False)
        low = axes[1, j]
        low.plot(experiments[("circle", c)].result.time_s, er, color=col, lw=0.8)
        low.axhline(0.0, color=palette.REFERENCE_COLOR, lw=0.6)
        low.set_xlabel("time [s]")
        if j == 0:
            low.set_ylabel("radial error [um]")
        low.grid(alpha=0.3)
    fig.suptitle("circle test, 20 um radius, in the x-z plane of the two slides; one scale: "
                 + views.circle_note(k, peak), fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def free_run_um(alpha1: float, alpha2: float, u: np.ndarray, y0: float,
               period_s: float = 0.005) -> np.ndarray:
    """The identified eq. 10 model driven by the recorded command alone (a free-run
    simulation, no measured output fed back): y[k] with y[0] = ``y0``."""
    from controllers.identification import eq10_increment_coefficients

    p, b1, b2 = eq10_increment_coefficients(alpha1, alpha2, period_s)
    dy = np.zeros(len(u) - 1)
    dy[0] = b1 * u[0]  # from rest: no motion and no command before the record
    for j in range(1, dy.size):  # the one-step predictor's recursion on its own output
        dy[j] = p * dy[j - 1] + b1 * u[j] + b2 * u[j - 1]
    return y0 + np.r_[0.0, np.cumsum(dy)]


def drive_curve_figure(model, path: Path, axis: str = "x", curve: dict | None = None) -> Path:
    """The drive's move per cycle against the commanded move: the ladder's measurements, the
    fitted per-cycle model, and what the compensation (pi_hc, rm_hc) asks for and makes.
    ``curve`` (the drive-curve command's output) adds the band over the pre-sliding laws, the
    threshold sequence's curve and the moves the paper's tests ask for."""
    curve = curve or {}
    d = np.asarray(model.ladder["d_um"])
    moves = np.asarray(model.ladder["move_um"])
    grid = np.linspace(0.0, model.full_step_um, 400)
    fig, (ax, ax_c) = plt.subplots(1, 2, figsize=(11, 4.2))
    ax.plot(grid, grid, color=palette.REFERENCE_COLOR, lw=1.0, ls="--", label="move = d")
    if "band" in curve:
        band = curve["band"]
        ax.fill_between(band["d_um"], band["lower_um"], band["upper_um"], color="#9467bd",
                        alpha=0.25, lw=0,
                        label="band over the pre-sliding laws (" + ", ".join(band["laws"])
                        + ")")
    if "threshold_move_um" in curve:
        ax.plot(d, curve["threshold_move_um"], "s-", color="#ff7f0e", ms=3, lw=1.0,
                label="threshold sequence (the earlier drive)")
    ax.plot(grid, model.target_gain * grid, color="#2ca02c", lw=1.2, ls=":",
            label=f"compensated: {model.target_gain:.3f} d (the full step's secant)")
    ax.plot(grid, [model.move_um(v) for v in grid], color="#d62728", lw=1.5,
            label="fitted model (fine gain, steps as a PI loading curve)")
    sequence = curve.get("sequence", "threshold")
    ax.plot(d, moves, "ko", ms=4, label=f"measured, {sequence} sequence (encoder, mean "
            "per cycle)")
    if sequence == "threshold":
        ax.axvline(model.fine_threshold_um, color="0.6", lw=0.8)
        ax.text(model.fine_threshold_um, ax.get_ylim()[1] * 0.5, "fine | step ", fontsize=8,
                ha="center", va="bottom", rotation=90, color="0.4")
    tests = curve.get("test_moves_um", {})
    if tests:  # below the curves: the commands that make the moves the tests ask for
        top = ax.get_ylim()[1]
        strip = 0.06 * top
        order = np.argsort(moves)
        for i, (name, mv) in enumerate(tests.items()):
            y = -strip * (i + 1)
            lo, hi = (float(np.interp(v, moves[order], d[order]))
                      for v in (mv["median_um"], mv["max_um"]))
            ax.plot([lo, hi], [y, y], "-|", color="0.35", lw=2, ms=6)
            ax.text(hi + 0.03, y, f"{name}: its moves per cycle, median to largest"
                    if i == 0 else name, fontsize=7, va="center", color="0.25")
        ax.set_ylim(-strip * (len(tests) + 1), top)
    ax.set_xlabel("commanded move d = u x command gain [um]")
    ax.set_ylabel("move per cycle [um]")
    ax.set_title(f"{axis} axis: the drive's move per 5 ms cycle, steady commands", fontsize=10)
    ax.legend(fontsize=7, loc="upper left")
    wanted = np.linspace(0.0, model.full_step_um, 400)
    asked = [model.command_for(w / model.command_gain_um) * model.command_gain_um
             for w in wanted]
    ax_c.plot(wanted, wanted, color=palette.REFERENCE_COLOR, lw=1.0, ls="--",
              label="uncompensated")
    ax_c.plot(wanted, asked, color="#1f77b4", lw=1.5, label="compensated (per-cycle inverse)")
    ax_c.set_xlabel("controller's move u x command gain [um]")
    ax_c.set_ylabel("move sent to the drive [um]")
    ax_c.set_title("the compensation: fine moves scaled, steps past the dead zone",
                   fontsize=10)
    ax_c.legend(fontsize=8, loc="upper left")
    for a in (ax, ax_c):
        a.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)
    return path


def identification_figure(summary, ident: dict, path: Path) -> Path:
    """Per axis: the PRBS command, the measured position beside the identified model's
    free-run simulation, the motion per period beside the one-step prediction, and the
    one-step residual (measured minus predicted) with its RMS against the motion's: what a
    high fit ratio leaves. The whole record; the legends beside the axes, off the data."""
    from controllers.identification import eq10_increment_coefficients

    fig, axes = plt.subplots(4 * len(ident), 1, figsize=(11, 2.2 * 4 * len(ident)),
                             squeeze=False, sharex=True)
    outside = {"fontsize": 8, "loc": "upper left", "bbox_to_anchor": (1.01, 1.0),
               "frameon": False}
    for i, (axis, rec) in enumerate(ident.items()):
        t, u, y = rec["_time_s"], rec["_command"], rec["_measured_um"]
        a1, a2 = rec["alpha1"], rec["alpha2"]
        dy = np.diff(y)
        p, b1, b2 = eq10_increment_coefficients(a1, a2, 0.005)
        pred = np.zeros_like(dy)
        pred[0] = b1 * u[0]  # from rest: no motion and no command before the record
        pred[1:] = p * dy[:-1] + b1 * u[1:-1] + b2 * u[:-2]
        sim = free_run_um(a1, a2, u, float(y[0]))
        res = dy - pred
        ax_u, ax_y, ax_d, ax_r = (axes[4 * i + j, 0] for j in range(4))
        ax_u.step(t, u, where="post", color="0.3", lw=0.8)
        ax_u.set_ylabel(f"{axis}: command u")
        ax_u.set_title(f"{axis} axis: alpha1 = {a1:.3g}, alpha2 = {a2:.4g} (paper 6.67e-6, "
                       f"0.0033; the drive calibrated to them), one-step fit "
                       f"{100 * rec['fit_ratio']:.1f} %", fontsize=10)
        ax_y.plot(t, y, color="k", lw=1.0, label="measured (encoder)")
        ax_y.plot(t, sim, color="#d62728", lw=1.0, label="identified model, free run")
        ax_y.set_ylabel(f"{axis} position [um]")
        ax_y.legend(**outside)
        ax_d.step(t[:-1], dy, where="post", color="k", lw=0.8, label="measured motion per 5 ms")
        ax_d.step(t[:-1], pred, where="post", color="#d62728", lw=0.8,
                  label="eq. 10, one step ahead")
        ax_d.set_ylabel(f"{axis}: dy [um]")
        ax_d.legend(**outside)
        rms_r, rms_d = float(np.sqrt(np.mean(res ** 2))), float(np.sqrt(np.mean(dy ** 2)))
        ax_r.step(t[:-1], res, where="post", color="#9467bd", lw=0.8,
                  label=f"residual, RMS {rms_r:.3f} um ({100 * rms_r / rms_d:.0f} % of the "
                        "motion's RMS)")
        ax_r.axhline(0.0, color=palette.REFERENCE_COLOR, lw=0.6)
        ax_r.set_ylabel(f"{axis}: measured - predicted [um]")
        ax_r.legend(**outside)
        for ax in (ax_u, ax_y, ax_d, ax_r):
            ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)
    return path


def scan_figure(summary, path: Path) -> Path:
    scan = summary["design"]["rm"]["scan"]
    wn = [s["omega_n"] for s in scan]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(wn, [s["score_um"] for s in scan], "o-", color="#2ca02c", label="score (um)")
    ax.set_xlabel("omega_n [rad/s]")
    ax.set_ylabel("mean tracking max-abs error [um]")
    ax.axvline(320, color="0.5", ls=":", label="paper's wn = 320")
    ax.axvline(summary["design"]["rm"]["omega_n_best"], color="#2ca02c", ls="--", label="best")
    ax2 = ax.twinx()
    ax2.plot(wn, [s["max_pole_magnitude"] for s in scan], "s-", color="#d62728", ms=4,
             label="largest closed-loop pole |z|")
    ax2.axhline(1.0, color="#d62728", lw=0.8, ls=":")
    ax2.set_ylabel("largest |z| (linear analysis)", color="#d62728")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=8, loc="upper left")
    ax.set_title("RM (eq. 12) scan of omega_n on the simulated machine, x axis", fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def reproduce_figures(summary, data, out_dir: Path) -> list[Path]:
    ex = data["experiments"]
    paths = [identification_figure(summary, data["identification"], out_dir / "identification.png"),
             scan_figure(summary, out_dir / "scan.png")]
    for traj in ("linear", "sine", "step"):
        paths.append(trajectory_figure(summary, ex, traj, out_dir / f"{traj}.png"))
    paths.append(circle_figure(summary, ex, out_dir / "circle.png"))
    return paths
