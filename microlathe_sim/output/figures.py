"""PNG figures of a reproduce run (matplotlib, no display needed), in the spirit of the
paper's Figs. 6-9: response and following error against time, and the circle in the plane."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from microlathe_sim.experiments.reproduce import CONTROLLER_LABELS  # noqa: E402
from microlathe_sim.experiments.trajectories import (  # noqa: E402
    CIRCLE_CENTRE_UM,
    CIRCLE_RADIUS_UM,
    radial_error_um,
)
from microlathe_sim.output.palette import CONTROLLER_COLORS as COLORS  # noqa: E402

CIRCLE_MAGNIFICATION = 20.0


def _labels(summary):
    best = summary["design"]["rm"]["omega_n_best"]
    labels = dict(CONTROLLER_LABELS)
    labels["rm_best"] = f"RM eq. 12, wn = {best:g} (best)"
    return labels


def _error_limits(errors):
    vals = np.concatenate([np.abs(e) for e in errors])
    lim = float(np.percentile(vals, 99.5)) if vals.size else 1.0
    return max(lim * 1.15, 0.2)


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
        top.plot(t, tr.reference_um, "k--", lw=1.0, label="reference")
        top.plot(t, tr.true_um, color=COLORS[c], lw=1.2, label="true position")
        top.set_title(labels[c], fontsize=10)
        top.set_ylabel(f"{axis} position [um]")
        top.grid(alpha=0.3)
        bottom.plot(t, tr.measured_error_um, color="0.6", lw=0.8, label="encoder error")
        bottom.plot(t, tr.error_um, color=COLORS[c], lw=1.2, label="following error (true)")
        bottom.set_ylim(-lim, lim)
        if trajectory == "step":
            bottom.set_title("(initial 100 um error off scale)", fontsize=8)
        bottom.set_xlabel("time [s]")
        bottom.set_ylabel("error [um]")
        bottom.grid(alpha=0.3)
        if j == 0:
            top.legend(fontsize=8, loc="best")
            bottom.legend(fontsize=8, loc="best")
    fig.suptitle(f"{trajectory}: response and following error (simulated micro-lathe)",
                 fontsize=12)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def circle_figure(summary, experiments, path: Path) -> Path:
    labels = _labels(summary)
    ctrls = [c for c in labels if ("circle", c) in experiments]
    fig, axes = plt.subplots(2, len(ctrls), figsize=(4.2 * len(ctrls), 8.0), squeeze=False,
                             gridspec_kw={"height_ratios": [3, 1.4]})
    k = CIRCLE_MAGNIFICATION
    th = np.linspace(0, 2 * np.pi, 400)
    cx, cz, r0 = CIRCLE_CENTRE_UM["x"], CIRCLE_CENTRE_UM["z"], CIRCLE_RADIUS_UM
    for j, c in enumerate(ctrls):
        ex = experiments[("circle", c)]
        x, z = ex.result.axes["x"].true_um, ex.result.axes["z"].true_um
        er = radial_error_um(x, z)
        ang = np.arctan2(z - cz, x - cx)
        ax = axes[0, j]
        ax.plot(cx + r0 * np.cos(th), cz + r0 * np.sin(th), "k--", lw=1.0, label="reference")
        ax.plot(x, z, color=COLORS[c], lw=1.0, label="true path")
        ax.plot(cx + (r0 + k * er) * np.cos(ang), cz + (r0 + k * er) * np.sin(ang),
                color="0.35", lw=0.9, label=f"radial error x{k:g}")
        ax.set_aspect("equal")
        ax.set_title(f"{labels[c]}\nradial error max {np.max(np.abs(er)):.3f} um", fontsize=10)
        ax.set_xlabel("x [um]")
        ax.set_ylabel("z [um]")
        ax.grid(alpha=0.3)
        if j == 0:
            ax.legend(fontsize=8, loc="upper right")
        axes[1, j].plot(ex.result.time_s, er, color=COLORS[c], lw=1.0)
        axes[1, j].set_xlabel("time [s]")
        axes[1, j].set_ylabel("radial error [um]")
        axes[1, j].grid(alpha=0.3)
    fig.suptitle("circle test, 20 um radius, in the x-z plane of the two slides", fontsize=12)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def identification_figure(summary, ident: dict, path: Path) -> Path:
    from controllers.identification import eq10_increment_coefficients

    fig, axes = plt.subplots(len(ident), 1, figsize=(9, 3.0 * len(ident)), squeeze=False)
    for i, (axis, rec) in enumerate(ident.items()):
        t, u, y = rec["_time_s"], rec["_command"], rec["_measured_um"]
        dy = np.diff(y)
        p, b1, b2 = eq10_increment_coefficients(rec["alpha1"], rec["alpha2"], 0.005)
        pred = np.zeros_like(dy)
        pred[1:] = p * dy[:-1] + b1 * u[1:-1] + b2 * u[:-2]
        ax = axes[i, 0]
        n = min(len(dy), 120)
        ax.step(t[:n], dy[:n], where="post", color="k", lw=1.0, label="measured motion per period")
        ax.step(t[:n], pred[:n], where="post", color="#d62728", lw=1.0,
                label="eq. 10 fit, one step ahead")
        ax.set_ylabel(f"{axis}: dy per 5 ms [um]")
        ax.set_title(f"{axis} axis: alpha1 = {rec['alpha1']:.3g}, alpha2 = {rec['alpha2']:.4g} "
                     f"(paper 6.67e-6, 0.0033), fit {100 * rec['fit_ratio']:.1f} %", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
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
    fig.savefig(path, dpi=110)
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
