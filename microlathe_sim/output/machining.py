"""Outputs of a cut: profile and roundness figures, machining.json, MACHINING.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from microlathe_sim.files import replace_text, replacing, save_figure
from microlathe_sim.output import palette

if TYPE_CHECKING:
    from microlathe_sim.experiments.cutting import CutResult


def profile_figure(cut: CutResult, path) -> None:
    """One generatrix: the primary profile (radius minus programmed), its waviness (the
    lambda-c mean line) and roughness, over the traverse, the evaluation length marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from microlathe_sim.machining.metrology import profile_parameters

    sm, m = cut.measured, cut.metrics
    a = sm.profile_a_um
    da = cut.surface.da_um
    primary = sm.profiles_um[0]
    p = profile_parameters(primary, da, lambda_c_um=1000 * sm.lambda_c_mm,
                           lambda_s_um=sm.lambda_s_um)
    trim = (primary.size - p.roughness_um.size) // 2
    ae = a[trim:trim + p.roughness_um.size]
    z = -a / 1000.0  # ISO 841: Z = 0 at the face, negative towards the chuck
    ze = -ae / 1000.0
    fig, (top, bot) = plt.subplots(2, 1, figsize=(9, 6.2), sharex=True)
    top.plot(z, 1e3 * primary, color="0.35", lw=0.8, label="primary profile (radius minus "
             f"programmed), at {sm.generatrix_deg[0]:.0f} deg")
    form = np.polyval(np.polyfit(a, primary, 1), ae)
    top.plot(ze, 1e3 * (form + p.waviness_um), color="#1f77b4", lw=1.4,
             label=f"form + waviness (lambda_c {sm.lambda_c_mm:g} mm mean line)")
    top.set_ylabel("deviation [nm]")
    top.legend(fontsize=8, loc="best")
    top.grid(alpha=0.3)
    bot.plot(ze, 1e3 * p.roughness_um, color="#d62728", lw=0.8)
    bot.set_xlabel("Z [mm] (0 at the free end's face, negative towards the chuck)")
    bot.set_ylabel("roughness profile [nm]")
    short = "" if sm.standard_length else (f"; {sm.sampling_lengths} of the standard 5 "
                                           "sampling lengths: the cut is shorter")
    rz = (f"Rz {1e3 * m['rz_um']:.1f} nm" if rz_defined(m) else
          "Rz undefined (0 of 5 sampling lengths)")
    bot.set_title(f"Ra {1e3 * m['ra_um']:.1f} nm, Rq {1e3 * m['rq_um']:.1f} nm, {rz}, "
                  f"Wt {1e3 * m['wt_um']:.1f} nm (means of "
                  f"{len(sm.generatrix_deg)} generatrices)\nlambda_s {sm.lambda_s_um:g} um, "
                  f"evaluation {sm.evaluation_length_mm:.3f} mm{short}", fontsize=9)
    bot.grid(alpha=0.3)
    fig.suptitle(f"machined profile along the axis, ISO 21920 ({m['controller']})", fontsize=11)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def roundness_figure(cut: CutResult, path) -> None:
    """Polar plot of the median section's deviation from its LSCI, through the UPR filter."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from microlathe_sim.machining.metrology import roundness_parameters

    sm = cut.measured
    ront = [roundness_parameters(r + 0.0, upr=sm.roundness_upr).ront_um
            for r in sm.sections_um]
    k = int(np.argsort(ront)[len(ront) // 2])
    q = roundness_parameters(sm.sections_um[k], upr=sm.roundness_upr)
    dev = q.filtered_um * 1e3
    n = dev.size
    span = max(float(np.ptp(dev)), 1e-3)
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    fig = plt.figure(figsize=(5.8, 6.0))
    ax = fig.add_subplot(projection="polar")
    # the LSCI drawn at radius `base`; the deviation around it at 1:1 in nm on the radial
    # axis, so the rings read in nm of deviation
    base = 2 * span
    ax.plot(np.r_[th, th[0]], np.r_[base + dev, base + dev[0]], color=palette.color(
        cut.metrics.get("controller", "rm")), lw=1.2)
    ax.plot(th, np.full_like(th, base), "--", color=palette.REFERENCE_COLOR, lw=0.8)
    ticks = base + np.array([-1.0, -0.5, 0.0, 0.5, 1.0]) * span
    ax.set_ylim(0, base + 1.2 * span)
    ax.set_yticks(ticks, [f"{v - base:+.3g}" if v != base else "0" for v in ticks], fontsize=7)
    ax.set_rlabel_position(90)
    ax.text(np.deg2rad(95), base + 1.25 * span, "deviation [nm]", fontsize=7, ha="left")
    z_mm = -sm.section_a_um[k] / 1000.0
    ax.set_title(f"roundness at Z {z_mm:.3f} mm (median section): RONt {q.ront_um * 1e3:.2f} nm"
                 f"\nLSCI, {q.upr} UPR Gaussian filter; eccentricity "
                 f"{q.eccentricity_um * 1e3:.2f} nm removed", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def write_profiles(cut: CutResult, out) -> list:
    """``profile.csv`` (angle_deg,z_mm,deviation_um: the primary profile of each measured
    generatrix) and ``roundness.csv`` (z_mm,angle_deg,deviation_um: each measured section),
    deviation = radius minus the programmed radius, Z as ISO 841 (0 at the face)."""
    sm = cut.measured
    z = -sm.profile_a_um / 1000.0
    with replacing(out / "profile.csv", "w") as f:
        f.write("angle_deg,z_mm,deviation_um\n")
        for ang, row in zip(sm.generatrix_deg, sm.profiles_um, strict=True):
            f.writelines(f"{ang:.3f},{zi:.7f},{v:.7f}\n" for zi, v in zip(z, row, strict=True))
    n = sm.sections_um.shape[1]
    with replacing(out / "roundness.csv", "w") as f:
        f.write("z_mm,angle_deg,deviation_um\n")
        for a_um, row in zip(sm.section_a_um, sm.sections_um, strict=True):
            f.writelines(f"{-a_um / 1000.0:.7f},{360.0 * i / n:.3f},{v:.7f}\n"
                         for i, v in enumerate(row))
    return [out / "profile.csv", out / "roundness.csv"]


def write_cut(cut: CutResult, out_dir) -> list:
    from pathlib import Path

    from microlathe_sim.servo import dumps

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    profile_figure(cut, out / "profile.png")
    roundness_figure(cut, out / "roundness.png")
    replace_text(out / "machining.json", dumps(cut.metrics, indent=2))
    return [out / "machining.json", out / "profile.png", out / "roundness.png",
            *write_profiles(cut, out)]


PAPER_ROUGHNESS_UM = 1.5
PAPER_ROUNDNESS_UM = 2.5


def _f(v, digits=4) -> str:
    return "n/a" if v is None else f"{v:.{digits}f}"


ROWS = [("Ra [um]", "ra_um", "1.5 *"), ("Rq [um]", "rq_um", ""), ("Rz [um]", "rz_um", "1.5 *"),
        ("Wa [um]", "wa_um", ""), ("Wt [um]", "wt_um", ""),
        ("roundness RONt, median section [um]", "roundness_um", "2.5"),
        ("roundness RONt, worst section [um]", "roundness_max_um", ""),
        ("eccentricity (LSCI) [um]", "eccentricity_um", ""),
        ("diameter error [um]", "diameter_error_um", ""),
        ("feed per revolution, made [um]", "feed_per_rev_um", ""),
        ("kinematic Rt = f^2 / (8 r) [um]", "kinematic_rt_um", ""),
        ("kinematic Ra of those cusps [um]", "kinematic_ra_um", "")]
FORCE_ROWS = [("max cutting force [N]", "max_cutting_force_n", ""),
              ("spindle droop while cutting [rpm]", "spindle_droop_rpm", ""),
              ("contour error, max [um]", "contour_error_max_um", "")]


def rz_defined(m: dict) -> bool:
    """ISO 21920's Rz is the mean over whole sampling lengths: undefined with none (a
    traverse of at most 1.5 cut-offs, evaluated whole)."""
    return m.get("sampling_lengths", 1) >= 1


UNDEFINED_RZ = "undefined: 0 of 5 sampling lengths (a traverse of at most 1.5 cut-offs)"


DIGITS = {"spindle_droop_rpm": 1, "max_cutting_force_n": 3}
"""Decimals of the figures not in um (um to 4: 0.1 nm): rpm to 0.1, forces to the mN."""


def _cell(m: dict, key: str) -> str:
    if key == "rz_um" and not rz_defined(m):
        return UNDEFINED_RZ
    return _f(m.get(key), DIGITS.get(key, 4))


def _table(columns: dict, rows) -> list[str]:
    names = list(columns)
    out = ["| metric | paper | " + " | ".join(f"`{n}`" for n in names) + " |",
           "|---|---|" + "---|" * len(names)]
    for label, key, paper in rows:
        out.append(f"| {label} | {paper} | " +
                   " | ".join(_cell(columns[n], key) for n in names) + " |")
    return out


def _figures(figures: dict | None, names) -> list[str]:
    """Each cut's profile.png and roundness.png, inline, for the cuts named (``figures``: cut
    name -> its folder, relative to MACHINING.md)."""
    if not figures:
        return []
    out = []
    for n in names:
        if n in figures:
            d = figures[n]
            out.append(f"`{n}`: ![profile of {n}]({d}/profile.png) "
                       f"![roundness of {n}]({d}/roundness.png)\n")
    return out


def profiles_overlay_figure(cuts: dict, path) -> None:
    """The first generatrix's primary profile (radius minus programmed) of each cut, on one
    axis: the error sources' cuts beside each other."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 3.6))
    styles = {"none": ("0.2", "-"), "spindle": ("#1f77b4", "-"),
              "compliance": ("#ff7f0e", "--"), "all": ("#d62728", "-")}
    for name, cut in cuts.items():
        sm = cut.measured
        colour, ls = styles.get(name, ("0.5", ":"))
        ax.plot(-sm.profile_a_um / 1000.0, 1e3 * sm.profiles_um[0], color=colour, ls=ls,
                lw=0.9, label=name)
    ax.set_xlabel("Z [mm] (0 at the free end's face)")
    ax.set_ylabel("radius minus programmed [nm]")
    ax.set_title("primary profiles, first generatrix: error sources off, alone and all on",
                 fontsize=10)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


OVERLAY = "profiles_sources.png"
"""The error sources' profiles on one axis, beside MACHINING.md."""


def _ratio(x: float) -> str:
    return f"{x:.1f}" if x < 2 else f"{x:.0f}"


def _times(value: float, paper: float, word: str) -> str:
    """How ``value`` compares with the paper's ``paper`` um, as a phrase."""
    if value <= 0:
        return f"none at all, against the paper's {paper} um"
    if value < paper:
        return f"{_ratio(paper / value)} times finer than the paper's {paper} um"
    return f"{_ratio(value / paper)} times the paper's {paper} um of {word}"


def compare_report(metrics: dict, program: str, *, sources: dict | None = None,
                   controller: str = "rm", figures: dict | None = None) -> str:
    """MACHINING.md: the error sources off, each alone and all on (with ``controller``), and
    PI, RM and RM+R1 on one cut, beside the paper's 1.5 um and 2.5 um. Every sentence that
    compares or names a cause is computed from the table's numbers. ``figures``: the cuts'
    folders (cut name -> folder relative to MACHINING.md; ``sources/<name>`` for the error
    sources'), whose figures are shown inline; ``OVERLAY`` under the sources' table when
    ``figures`` has it."""
    from microlathe_sim.machining.sources import (
        PLAUSIBLE,
        SpindleErrorMotion,
        ToolEdge,
        spindle_amplitude_um,
    )

    ctrls = list(metrics)
    first = metrics[ctrls[0]]
    lines = [f"# Machining: {program}\n",
             "Made by `microlathe machine --compare`. Surface from the tool nose "
             f"(radius {first['nose_radius_um']:g} um) swept along the true simulated tool "
             "path; forces from the specific-energy model "
             "(`microlathe_sim/machining/forces.py`). Roughness by ISO 21920 (least-squares "
             f"form removal, Gaussian filters lambda_c {first['lambda_c_mm']:g} mm and "
             f"lambda_s {first['lambda_s_um']:g} um, evaluation length "
             f"{first['evaluation_length_mm']:.3f} mm"
             + ("" if first["standard_length"] else
                f", {first['sampling_lengths']} sampling lengths instead of the standard 5: "
                "the cut is shorter")
             + "), means over the measured generatrices; roundness by ISO 12181 (LSCI, "
             f"{first['roundness_upr']} UPR Gaussian filter). * The paper gives 1.5 um of "
             "roughness in the feed direction without naming the parameter.\n"]
    if sources:
        lines += _sources_section(sources, controller, PLAUSIBLE, SpindleErrorMotion(),
                                  ToolEdge(), spindle_amplitude_um)
        if figures and OVERLAY in figures:
            lines.append(f"![the error sources' profiles]({figures[OVERLAY]})\n")
        lines += _figures({k.split("/", 1)[1]: v for k, v in (figures or {}).items()
                           if k.startswith("sources/")}, sources)
    on = "+".join(first.get("error_sources") or []) or "none"
    lines += [f"## Controllers (error sources: {on})\n", *_table(metrics, ROWS + FORCE_ROWS), ""]
    lines += _figures(figures, ctrls)
    if "pi" in metrics:
        pi = metrics["pi"]
        rz_word = (f"Rz {pi['rz_um']:.4f} um" if rz_defined(pi) else
                   f"Rz {UNDEFINED_RZ.replace(':', ' (')}), Rt {pi['rt_um']:.4f} um,")
        height, hname = ("rz_um", "Rz") if rz_defined(pi) else ("rt_um", "Rt")
        lines.append(
            f"- The paper's {PAPER_ROUGHNESS_UM:g} um of roughness and {PAPER_ROUNDNESS_UM:g} um "
            "of roundness were cut under PI: beside them, PI's cut here gives Ra "
            f"{pi['ra_um']:.4f} um, {rz_word} and RONt {pi['roundness_um']:.4f} um "
            f"({_times(pi[height], PAPER_ROUGHNESS_UM, 'roughness')} in {hname}). The paper does "
            "not give its cutting conditions (feed per revolution, depth of cut, spindle "
            "speed, tool nose radius, the brass's grade, the instrument and its filter), so "
            "this cut's are this program's own.")
    f = max(metrics[c]["max_cutting_force_n"] for c in ctrls)
    hold_n = first["slide_friction_n"]
    lines.append(
        f"- Cutting forces peak at {f:.3f} N, "
        + (f"{hold_n / f:.0f} times below" if f < hold_n else "above")
        + f" the {hold_n:g} N of guide friction that holds each slide.")
    key, hname = (("rz_um", "Rz") if all(rz_defined(metrics[c]) for c in ctrls)
                  else ("rt_um", "Rt"))
    rz = {c: metrics[c][key] for c in ctrls}
    best = min(rz, key=rz.get)
    lines.append(f"- The smoothest cut ({hname}) is `{best}`'s ({rz[best]:.4f} um); the roundest "
                 f"(RONt) `{min(ctrls, key=lambda c: metrics[c]['roundness_um'])}`'s.")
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


def _sources_section(sources: dict, controller: str, plausible: dict, spindle, edge,
                     spindle_amplitude_um) -> list[str]:
    none, alone = sources.get("none"), {k: v for k, v in sources.items()
                                        if k not in ("none", "all")}
    allon = sources.get("all")
    lines = [f"## Error sources (controller `{controller}`)\n",
             "Each source alone and all together, with the values of model/README.md (\"Error "
             "sources\"): spindle error motion (ISO 230-7; a 2 um runout, 2-5 UPR bearing "
             "form, the 683 bearing's defect frequencies, noise; axial), the tool post's "
             "compliance in MuJoCo, the diamond edge's minimum chip thickness.\n",
             *_table(sources, ROWS), ""]
    if none is None or allon is None:
        return lines
    height = "rz_um" if all(rz_defined(m) for m in sources.values()) else "rt_um"
    for key, paper, word in ((height, PAPER_ROUGHNESS_UM, "roughness"),
                             ("roundness_um", PAPER_ROUNDNESS_UM, "roundness")):
        name = {"rz_um": "Rz", "rt_um": "Rt (Rz is undefined here)"}.get(key, "RONt")
        v0, v = none[key], allon[key]
        gain = {s: m[key] - v0 for s, m in alone.items()}
        top = max(gain, key=gain.get) if gain else None
        text = (f"- {name}: {v0:.4f} um with no source, {v:.4f} um with all "
                f"({_times(v, paper, word)})")
        rise = v - v0
        if top is None or gain[top] <= 0:
            text += "; no source alone raises it."
        elif rise <= 0:
            text += (f"; `{top}` alone raises it most (+{gain[top]:.4f} um), but all sources "
                     "together do not raise it.")
        elif gain[top] > rise:
            text += (f"; the largest share is `{top}`'s (+{gain[top]:.4f} um alone, more than "
                     f"all sources together, +{rise:.4f} um: they do not add).")
        else:
            text += (f"; the largest share is `{top}`'s (+{gain[top]:.4f} um alone, "
                     f"{100 * gain[top] / rise:.0f} % of all sources' rise).")
        lines.append(text)
        need = (paper - v0) / gain[top] if top is not None and gain[top] > 0 else None
        if v < paper and need is not None and need <= 1:
            lines.append(f"  `{top}` alone would reach the paper's {paper} um; only their sum "
                         "falls short.")
        elif v < paper and need is not None:
            if top == "spindle":
                amp = need * spindle_amplitude_um(spindle)
                ok = amp <= plausible["spindle_um"]
                what = (f"{_ratio(need)} times its amplitudes ({amp:.2f} um of form, asynchronous "
                        f"error and noise together, against {spindle_amplitude_um(spindle):.2f}"
                        f" um), which is {'within' if ok else 'beyond'} the bearing's "
                        f"{plausible['spindle_um']:g} um radial clearance")
            elif top == "compliance":
                k = allon.get("toolpost_stiffness_n_per_um") or 1.0
                ok = k / need >= plausible["stiffness_n_per_um"]
                what = (f"a tool post {_ratio(need)} times softer ({k / need:.3g} N/um), "
                        f"{'within' if ok else 'below'} the {plausible['stiffness_n_per_um']:g}"
                        " N/um low end assumed for desktop machine tools")
            else:
                h = need * edge.min_chip_um
                ok = h <= plausible["min_chip_um"]
                what = (f"a minimum chip {_ratio(need)} times thicker ({1e3 * h:.0f} nm), "
                        f"{'within' if ok else 'beyond'} what a new diamond edge leaves "
                        f"({1e3 * plausible['min_chip_um']:.0f} nm)")
            lines.append(f"  To reach the paper's {paper} um by `{top}` alone (a linear "
                         f"extrapolation of its own contribution) it would need {what}: "
                         + ("plausible by that measure." if ok else
                            "not plausible for this machine class."))
    lines.append("")
    return lines
