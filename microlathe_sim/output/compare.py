"""COMPARE.md, compare.json and compare.png of ``microlathe compare``."""

from __future__ import annotations

from pathlib import Path

from microlathe_sim.experiments.reproduce import PAPER
from microlathe_sim.files import replace_text, save_figure
from microlathe_sim.output import palette

PAPER_LINES = {
    "linear max after 0.1 s [um]": [
        (f"paper: PI {PAPER['linear']['pi_max_error_um']:g} um",
         PAPER["linear"]["pi_max_error_um"], "--"),
        (f"paper: RM below {PAPER['linear']['rm_max_error_um_below']:g} um (target)",
         PAPER["linear"]["rm_max_error_um_below"], ":")],
    "sine last-period max [um]": [
        (f"paper: RM below {PAPER['sine']['rm_max_error_um_below']:g} um (target)",
         PAPER["sine"]["rm_max_error_um_below"], ":")],
    "step steady-state [um]": [
        (f"paper: PI {PAPER['step']['pi_steady_state_error_um']:g} um",
         PAPER["step"]["pi_steady_state_error_um"], "--"),
        (f"paper: RM below {PAPER['step']['rm_steady_state_error_um_below']:g} um (target)",
         PAPER["step"]["rm_steady_state_error_um_below"], ":")],
}
"""The paper's figures drawn across compare.png's panels: PI's measured value dashed, RM's
bound (the target) dotted."""


def render(result: dict) -> str:
    figs = result["figures"]
    ctrls = result["controllers"]
    names = list(next(iter(figs.values())))
    lines = ["# Every controller on the paper's four tests (simulated micro-lathe)\n",
             f"Made by `microlathe compare` with {result['periods']} periods of the sine "
             f"({result['durations_s']['sine']:g} s) and the circle "
             f"({result['durations_s']['circle']:g} s); linear and step at their own "
             "durations. Each controller with its defaults (PI: the symmetric optimum of the "
             "paper's model; RM: eq. 12 at wn = 320; the learning, adaptive and observer forms "
             "around them), x axis; the circle on both axes. Errors on the true position; "
             "last-period figures are those of the run's last period, after any learning. "
             "n/a: learning needs a periodic reference, cross-coupling a two-axis path. "
             "`compare.json` holds every number.\n",
             "| controller | " + " | ".join(names) + " |",
             "|---|" + "---|" * len(names)]
    for c in ctrls:
        cells = ["n/a" if figs[c][n] is None else f"{figs[c][n]:.3f}" for n in names]
        lines.append(f"| {palette.name(c)} (`{c}`) | " + " | ".join(cells) + " |")
    lines.append("")
    for n in names:
        have = {c: v for c, v in ((c, figs[c][n]) for c in ctrls) if v is not None}
        if len(have) > 1:
            key = abs if "steady-state" in n else float
            best = min(have, key=lambda c: key(have[c]))
            lines.append(f"- {n}: smallest with `{best}` ({have[best]:.3f}).")
    if result.get("robustness"):
        lines += ["", *render_robustness(result)]
    lines.append("\n![compare.png](compare.png)")
    return "\n".join(lines) + "\n"


ROBUSTNESS_FIGURES = {
    "linear": "the linear test's maximum error after 0.1 s",
    "sine": "for the learning controllers the sine's last-period RMS",
    "circle": "for the cross-coupled ones (two axes) the circle's last-period maximum radial "
              "error",
}
"""What each test's robustness figure is (study.robustness.robustness_test picks the test)."""


def render_robustness(result: dict) -> list[str]:
    """The worst case of each controller over the ranges, beside its nominal."""
    rob = result["robustness"]
    lines = ["## Robustness: each controller's worst case\n",
             "One study per controller (`robustness/<controller>/`: results.csv, spec.toml, "
             "which `microlathe study` reruns): one parameter at a time over guide friction "
             "0.15-0.35, the x plate's mass 10.5-22.5 g (x0.7-x1.5), PZT stiffness 5e6-2e7 N/m "
             "(x0.5-x2) and encoder noise 0-20 nm, three levels each (the middle one repeats "
             "the centre of the ranges with another noise seed) and the centre (13 samples). "
             "Nominal: the shipped machine, the same test in the table above. Figure: "
             + "; ".join(ROBUSTNESS_FIGURES.get(t, t) for t in
                         dict.fromkeys(e["test"] for e in rob.values())) + ".\n",
             "| controller | figure | nominal [um] | centre [um] | worst [um] | worst / nominal "
             "| worst at | failed |",
             "|---|---|---|---|---|---|---|---|"]

    def f(v):
        return "n/a" if v is None else f"{v:.3f}"

    for c, e in rob.items():
        ratio = e.get("worst_over_nominal")
        lines.append(f"| {palette.name(c)} (`{c}`) | {e['test']} {e['metric']} | "
                     f"{f(e['nominal_um'])} | {f(e['centre_um'])} | {f(e['worst_um'])} | "
                     f"{'n/a' if ratio is None else f'{ratio:.2f}'} | {e['worst_at'] or 'n/a'} "
                     f"| {e['failed']} of {e['samples']} |")
    have = {c: e for c, e in rob.items() if e.get("worst_over_nominal") is not None}
    if have:
        lines.append("")
        steady = min(have, key=lambda c: have[c]["worst_over_nominal"])
        lines.append(f"- Least sensitive (worst / nominal): `{steady}` "
                     f"({have[steady]['worst_over_nominal']:.2f}).")
        lin = {c: e for c, e in have.items() if e["test"] == "linear"}
        if lin:
            best = min(lin, key=lambda c: lin[c]["worst_um"])
            lines.append(f"- Smallest worst case on the linear test: `{best}` "
                         f"({lin[best]['worst_um']:.3f} um).")
        within = [c for c, e in have.items() if e["worst_over_nominal"] <= 1.2]
        lines.append(f"- Within 1.2 x their nominal: "
                     f"{', '.join(f'`{c}`' for c in within) or 'none'}.")
    lines += ["", *render_nominal_worst(result)]
    return lines


FIGURE_NAMES = {"tracking_max_abs_error_um": "max after 0.1 s",
                "last_period_rms_error_um": "last-period RMS",
                "last_period_radial_error_max_um": "last-period max radial"}
"""The robustness figures' short names (the README's table)."""


def render_nominal_worst(result: dict) -> list[str]:
    """Each controller's figure at the nominal machine and at its worst over the ranges, in
    one short table (the README quotes it)."""
    def f(v):
        return "n/a" if v is None else f"{v:.3f}"

    lines = ["## Nominal and worst case\n",
             "| controller | test: figure | nominal [um] | worst [um] | worst at |",
             "|---|---|---|---|---|"]
    for c, e in result["robustness"].items():
        figure_name = FIGURE_NAMES.get(e["metric"], e["metric"])
        lines.append(f"| {palette.name(c)} (`{c}`) | {e['test']}: {figure_name} | "
                     f"{f(e['nominal_um'])} | {f(e['worst_um'])} | {e['worst_at'] or 'n/a'} |")
    return lines


def figure(result: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    figs, ctrls = result["figures"], result["controllers"]
    names = list(next(iter(figs.values())))
    fig, axes = plt.subplots(2, (len(names) + 1) // 2, figsize=(3.2 * ((len(names) + 1) // 2),
                                                               6.5), squeeze=False)
    for ax, n in zip(axes.ravel(), names, strict=False):
        vals = [figs[c][n] for c in ctrls]
        x = np.arange(len(ctrls))
        ax.bar(x, [0 if v is None else abs(v) for v in vals],
               color=[palette.color(c) for c in ctrls])
        for label, value, style in PAPER_LINES.get(n, []):
            ax.axhline(value, color="0.25", lw=0.9, ls=style, label=label)
        for xi, v in zip(x, vals, strict=True):
            if v is None:  # not run: said so, never a missing bar
                ax.text(xi, 0, "n/a", ha="center", va="bottom", fontsize=7)
            elif abs(v) < 5e-4:  # zero to the table's digits: a mark, never a missing bar
                ax.plot([xi], [0.0], marker="_", ms=10, color=palette.color(ctrls[xi]))
                ax.text(xi, 0, "0", ha="center", va="bottom", fontsize=7)
        if n in PAPER_LINES:
            ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(0.0, -0.45),
                      frameon=False)
        ax.set_xticks(x, [palette.name(c) for c in ctrls], rotation=60, fontsize=7)
        ax.set_title(n.replace(" [um]", ""), fontsize=8)
        ax.set_ylabel("|error| [um]", fontsize=8)
        ax.grid(alpha=0.3, axis="y")
    for ax in axes.ravel()[len(names):]:
        ax.axis("off")
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)
    return path


def write(result: dict, out_dir: Path) -> list[Path]:
    from microlathe_sim.servo import dumps

    out_dir.mkdir(parents=True, exist_ok=True)
    replace_text(out_dir / "compare.json", dumps(result, indent=2))
    replace_text(out_dir / "COMPARE.md", render(result))
    return [out_dir / "compare.json", out_dir / "COMPARE.md",
            figure(result, out_dir / "compare.png")]
