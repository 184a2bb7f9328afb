"""Outputs of a cut: profile and roundness figures, machining.json, MACHINING.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from microlathe_sim.output import palette

if TYPE_CHECKING:
    from microlathe_sim.experiments.cutting import CutResult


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
    fig = plt.figure(figsize=(5.8, 6.0))
    ax = fig.add_subplot(projection="polar")
    # the reference circle (the section's mean radius) drawn at radius `base`; the deviation
    # around it at 1:1 in nm on the radial axis, so the rings read in nm of deviation
    base = 2 * span
    ax.plot(np.r_[th, th[0]], np.r_[base + dev, base + dev[0]], color=palette.color(
        cut.metrics.get("controller", "rm")), lw=1.2)
    ax.plot(th, np.full_like(th, base), "--", color=palette.REFERENCE_COLOR, lw=0.8)
    ticks = base + np.array([-1.0, -0.5, 0.0, 0.5, 1.0]) * span
    ax.set_ylim(0, base + 1.2 * span)
    ax.set_yticks(ticks, [f"{v - base:+.3g}" if v != base else "0" for v in ticks], fontsize=7)
    ax.set_rlabel_position(90)
    ax.text(np.deg2rad(95), base + 1.25 * span, "deviation [nm]", fontsize=7, ha="left")
    r0_um = float(r.mean())
    mag = r0_um * 1e3 / base  # the mean radius, in nm, over its drawn radius
    ax.set_title(f"roundness at {s.a_um[mid]:.0f} um from the free end: {float(np.ptp(dev)):.2f}"
                 f" nm max-min\nradius {r0_um:.1f} um drawn at the dashed circle; deviation "
                 f"magnified x{mag:.3g} against the radius", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_cut(cut: CutResult, out_dir) -> list:
    from pathlib import Path

    from microlathe_sim.servo import dumps

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    profile_figure(cut, out / "profile.png")
    roundness_figure(cut, out / "roundness.png")
    (out / "machining.json").write_text(dumps(cut.metrics, indent=2))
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
             "(`microlathe_sim/machining/forces.py`).\n",
             "| metric | paper | " + " | ".join(ctrls) + " |",
             "|---|---|" + "---|" * len(ctrls)]
    for label, key, paper in rows:
        lines.append(f"| {label} | {paper} | " +
                     " | ".join(f"{metrics[c][key]:.4f}" for c in ctrls) + " |")
    ra = max(metrics[c]["rz_um"] for c in ctrls)
    rd = max(metrics[c]["roundness_max_um"] for c in ctrls)
    lines.append("")
    lines.append(
        f"- Rz at most {ra:.3f} um against the paper's {PAPER_ROUGHNESS_UM} um ("
        + (f"{PAPER_ROUGHNESS_UM / ra:.0f} times finer" if ra < PAPER_ROUGHNESS_UM
           else "as rough or rougher")
        + f"), roundness at most {rd:.3f} um against {PAPER_ROUNDNESS_UM} um ("
        + (f"{PAPER_ROUNDNESS_UM / rd:.0f} times finer" if rd < PAPER_ROUNDNESS_UM
           else "as large or larger")
        + "). The simulation has only kinematic roughness (the feed marks of the nose, the "
        "step-feed motion, the servo's error) and the cutting-force deflections; the real "
        "machine's surface also carries spindle error motion and runout, tool-edge "
        "roughness and wear, vibration and the material's response, none of which are "
        "modelled. The paper's figures are measurements of all of that.")
    f = max(metrics[c]["max_cutting_force_n"] for c in ctrls)
    hold_n = metrics[ctrls[0]]["slide_friction_n"]
    lines.append(
        f"- Cutting forces peak at {f:.3f} N, "
        + (f"{hold_n / f:.0f} times below" if f < hold_n else "above")
        + f" the {hold_n:g} N of guide friction that holds each slide.")
    if "rm" in metrics and "rm_r1" in metrics:
        keys = ("ra_um", "rz_um", "roundness_um", "diameter_error_um", "contour_error_max_um")
        change = {k: metrics["rm_r1"][k] - metrics["rm"][k] for k in keys}
        big = max(change, key=lambda k: abs(change[k]))
        rel = abs(change[big]) / max(abs(metrics["rm"][big]), 1e-12)
        lines.append(
            f"- R1 (eq. 4) against RM alone: the largest change is {big} by "
            f"{change[big]:+.4f} um ({100 * rel:.1f} % of RM's "
            f"{metrics['rm'][big]:.4f} um); "
            + ("R1 makes a measurable difference on this cut." if rel > 0.05 else
               "on this cut R1 changes the surface by less than 5 % of any figure."))
    return "\n".join(lines) + "\n"
