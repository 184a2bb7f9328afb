"""Regenerate the measured results of the documentation: ``docs/results/``, and the quotes of
them in README.md and ``docs/*.md``.

Every figure the documentation gives comes from a file under ``docs/results/``, and every such
file is either written by the command that measures it or rendered here from the data that
command wrote (its JSON or CSV, committed beside it). This script runs the commands, copies
their data into ``docs/results/``, renders the Markdown, then rewrites every quote (the text
between ``<!-- TAG:begin -->`` and ``<!-- TAG:end -->`` markers of README.md and ``docs/*.md``
that ``QUOTES`` lists) from the results. ``tests/test_docs.py`` renders every results file
again from its committed data and every quote from its results file, and fails on any
difference: a number changed by hand in either place, or data regenerated without its text.

    python tools/regenerate_docs.py                  # everything (an hour or so on 2 cores)
    python tools/regenerate_docs.py --only drive     # one result (repeatable), then the quotes
    python tools/regenerate_docs.py --render         # no command run: re-render and re-quote
    python tools/regenerate_docs.py --list           # the results and the commands they run

The results (``RESULTS``): ``reproduce`` (the paper's experiment on the default machine beside
rigid contacts and breakaway friction), ``robustness`` (every controller on the four tests and
each one's worst case, ``compare --robustness``: the better part of the hour), ``compare`` (the
same without the worst cases: minutes, but COMPARE.md then loses its robustness section, so
only when named), ``machining`` (``machine --compare`` of the finishing
pass), ``drive`` (``feed`` and ``hold``), ``drive_curve`` (the hysteresis experiment),
``analysis`` (the linear analysis of RM's discretisations: no simulation), ``contouring`` (the
targets of the feedforward and cross-coupled controllers and what limits them: the
benchmarks ``bench_controllers.py`` and ``bench_limits.py``, most of an hour), ``studies`` (the
specs of ``STUDIES``).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT))

from readme_blocks import write_block  # noqa: E402

RESULTS_DIR = ROOT / "docs" / "results"
RUNS = ROOT / "runs" / "docs"  # the commands' own output folders (not committed)
STUDIES = ("wn_discretization", "friction_preload_pi", "friction_preload_rm", "pi_dead_zone",
           "pi_dead_zone_linear")
REPRODUCE_RUNS = ("runs/rigid", "runs/stribeck", "runs/reproduce")  # as README.md gives them
MADE_BY = re.compile(r"^Made by `microlathe reproduce`.*$", re.M)  # REPORT.md's dated line


# --- running the commands ----------------------------------------------------------------

def microlathe(*args: str, json_out: Path | None = None) -> None:
    """Run ``microlathe ARGS`` from the checkout (``python -m microlathe_sim``)."""
    cmd = [sys.executable, "-m", "microlathe_sim", *args]
    print("$ microlathe", " ".join(args), flush=True)
    if json_out is None:
        subprocess.run(cmd, check=True, cwd=ROOT)
        return
    out = subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.PIPE, text=True).stdout
    json_out.parent.mkdir(parents=True, exist_ok=True)
    json_out.write_text(json.dumps(json.loads(out), indent=2) + "\n")


def run_reproduce() -> None:
    rigid, stribeck, default = REPRODUCE_RUNS
    microlathe("reproduce", "--set", "guide.presliding_um=0", "--out", rigid, "--no-progress")
    microlathe("reproduce", "--set", "sim.friction=stribeck", "--out", stribeck, "--no-progress")
    studies = [f"docs/results/studies/{n}" for n in ("pi_dead_zone", "pi_dead_zone_linear")]
    microlathe("reproduce", "--compare", rigid, "--compare", stribeck, "--out", default,
               *(a for st in studies for a in ("--pi-study", st)), "--no-progress")
    copy_reproduce(ROOT / "runs")


def copy_reproduce(runs: Path) -> None:
    """The default run's REPORT.md, summary.json and figures, and the two compared runs'
    summaries, into docs/results/reproduce/."""
    dest = RESULTS_DIR / "reproduce"
    dest.mkdir(parents=True, exist_ok=True)
    for f in ("REPORT.md", "summary.json", *json.loads(
            (runs / "reproduce" / "summary.json").read_text())["figures"]):
        shutil.copy2(runs / "reproduce" / f, dest / f)
    for name in ("rigid", "stribeck"):
        (dest / name).mkdir(exist_ok=True)
        shutil.copy2(runs / name / "summary.json", dest / name / "summary.json")


def run_compare() -> None:
    microlathe("compare", "--out", "docs/results/compare", "--no-progress")


def run_robustness() -> None:
    out = RUNS / "compare"
    microlathe("compare", "--robustness", "--max-duration", "2400", "--out",
               str(out.relative_to(ROOT)), "--no-progress")
    dest = RESULTS_DIR / "compare"
    for f in ("COMPARE.md", "compare.json", "compare.png"):
        shutil.copy2(out / f, dest / f)
    for study in sorted((out / "robustness").iterdir()):  # the studies COMPARE.md names
        (dest / "robustness" / study.name).mkdir(parents=True, exist_ok=True)
        for f in ("results.csv", "indices.csv", "spec.toml", "summary.json"):
            if (study / f).exists():
                shutil.copy2(study / f, dest / "robustness" / study.name / f)


def run_machining() -> None:
    out = RUNS / "machining"
    microlathe("machine", "--program", "examples/finishing_pass.ngc", "--compare", "--out",
               str(out.relative_to(ROOT)), "--json",
               json_out=RESULTS_DIR / "machining" / "machining.json")
    shutil.copy2(out / "MACHINING.md", RESULTS_DIR / "machining" / "MACHINING.md")
    for png in out.rglob("*.png"):  # the figures MACHINING.md shows inline
        dest = RESULTS_DIR / "machining" / png.relative_to(out)
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(png, dest)


DRIVE_RUNS = {
    "feed_x": ("feed", "--axis", "x", "--duration", "1"),
    "feed_z": ("feed", "--axis", "z", "--duration", "1"),
    "reverse_x": ("feed", "--axis", "x", "--duration", "1", "--reverse"),
    "reverse_z": ("feed", "--axis", "z", "--duration", "1", "--reverse"),
    "hold_x": ("hold", "--axis", "x"),
}


def run_drive() -> None:
    tmp = RUNS / "drive"
    data = {}
    for name, args in DRIVE_RUNS.items():
        microlathe(*args, "--json", json_out=tmp / f"{name}.json")
        data[name] = {"command": "microlathe " + " ".join(args) + " --json",
                      "result": json.loads((tmp / f"{name}.json").read_text())}
    (RESULTS_DIR / "drive.json").write_text(json.dumps(data, indent=2) + "\n")


def run_drive_curve() -> None:
    microlathe("drive-curve", "--axis", "x", "--band", "--out", "docs/results/drive_curve",
               "--json", json_out=RUNS / "drive_curve.json")


CONTOURING_LIMITS = (("linear", "pi_ff", 10), ("circle", "pi_ff_ilc", 10))
"""What ``bench_limits.py`` measures for the contouring results: (target, controller, periods)."""


def _bench(script: str, *args: str) -> dict:
    cmd = [sys.executable, f"benchmarks/{script}", *args, "--json"]
    print("$ python", " ".join(cmd[1:]), flush=True)
    return json.loads(subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.PIPE,
                                     text=True).stdout)


def run_contouring() -> None:
    """The targets (``bench_controllers.py``) and, for the feedforward and cross-coupled
    controllers, what limits them (``bench_limits.py``, one mechanism at a time)."""
    from microlathe_sim.machine import Machine

    data = {"targets": _bench("bench_controllers.py"), "limits": {},
            "latency_s": Machine.load().design.drive_command_latency_s}
    for target, controller, periods in CONTOURING_LIMITS:
        got = _bench("bench_limits.py", "--targets", target, "--controllers", controller,
                     "--periods", str(periods))
        data["limits"].setdefault(target, {})[controller] = {"periods": periods,
                                                             "rows": got[target][controller]}
    (RESULTS_DIR / "contouring").mkdir(parents=True, exist_ok=True)
    (RESULTS_DIR / "contouring" / "contouring.json").write_text(json.dumps(data, indent=2)
                                                                + "\n")


TARGET_UM = {"sine": 0.0625, "circle": 0.1, "linear": 0.3}
FIGURE_NAME = {"sine": "last-period RMS error", "circle": "last-period max radial error",
               "linear": "max error after 0.1 s, reversal included"}
MECHANISMS = {"no latency": "the command latency", "1 nm encoder": "the encoder's count",
              "rigid contacts": "the contacts' pre-sliding (the elastic lag a reversal "
                                "must take up)", "no hysteresis": "the PZT's hysteresis",
              "no fine mode": "the fine mode", "fine mode to 1 um": "the fine mode's threshold",
              "PZT 1e8 N/m": "the PZT's compliance", "friction 0.02": "the guide friction"}
"""The mechanism each of ``bench_limits.py``'s variants removes."""
FEEDBACK_ONLY = ("pi", "rm", "pi_ilc", "rm_ilc", "pi_hc", "rm_hc", "rm_adaptive", "pi_adaptive",
                 "pi_dob", "rm_dob")


def render_contouring() -> dict[Path, str]:
    """The targets met or their limit: every controller's figure, the best before and with
    the feedforward and cross-coupled controllers, and what limits those one mechanism at a
    time (from ``contouring/contouring.json``)."""
    from microlathe_sim.experiments.trajectories import LINEAR_SPEED_UM_S, reversal_bound_um

    data = _load(RESULTS_DIR / "contouring" / "contouring.json")
    t = data["targets"]
    period = 0.005
    latency = data["latency_s"]
    dv = 2 * LINEAR_SPEED_UM_S
    feedback_bound = reversal_bound_um(dv, period)
    ideal = dv * latency * (period - latency) / period
    lines = [
        "# Contouring: the targets met or their limit",
        "",
        "Rendered by `python tools/regenerate_docs.py --only contouring` from "
        "`contouring/contouring.json`, written by `python benchmarks/bench_controllers.py "
        "--json` and `python benchmarks/bench_limits.py --json` on the shipped machine (5 ms "
        "servo, its command latency, 62.5 nm encoders, friction and pre-sliding); sine and "
        f"circle after {t['periods']} periods.",
        "",
        "| test | figure | target [um] | best without preview | best with feedforward or "
        "cross-coupling | met |",
        "|---|---|---|---|---|---|",
    ]
    for test in ("sine", "circle", "linear"):
        figs = t[test]
        old = {c: v for c, v in figs.items() if c in FEEDBACK_ONLY}
        new = {c: v for c, v in figs.items() if c not in FEEDBACK_ONLY}
        if not old or not new:
            continue
        bo, bn = min(old, key=old.get), min(new, key=new.get)
        met = "yes" if min(figs.values()) <= TARGET_UM[test] else "no"
        lines.append(f"| {test} | {FIGURE_NAME[test]} | {TARGET_UM[test]:g} | `{bo}` "
                     f"{old[bo]:.3f} | `{bn}` {new[bn]:.3f} | {met} |")
    lines += ["", "Every controller measured:", "",
              "| controller | sine RMS [um] | circle radial max [um] | linear max [um] | "
              "linear reversal peak [um] |", "|---|---|---|---|---|"]
    names = list(dict.fromkeys([*t["sine"], *t["circle"], *t["linear"]]))

    def cell(test, c):
        v = t[test].get(c)
        return "" if v is None else f"{v:.3f}"

    for c in names:
        lines.append(f"| `{c}` | {cell('sine', c)} | {cell('circle', c)} | "
                     f"{cell('linear', c)} | {cell('linear_reversal', c)} |")
    lines += ["", f"The linear test's reversal: any loop that only reacts errs there by at "
              f"least dv x T = {feedback_bound:.3f} um (dv = {dv:g} um/s, T = 5 ms); an exact "
              "feedforward on an ideal delayed integrator still errs by dv tau (T - tau) / T = "
              f"{ideal:.3f} um at the sample the reversal falls on (tau = {1e3 * latency:g} ms, "
              "the command latency: the slide moves between the instants tau after each "
              "sample, `tests/test_feedforward.py`).", ""]
    previews = t.get("linear_preview") or {}
    if previews:
        default_s = latency + period / 2
        lines += ["`pi_ff`'s linear figure against its preview (`ff.preview_s`; the default is "
                  f"the latency plus half a period, {1e3 * default_s:g} ms):", "",
                  "| preview [ms] | max error after 0.1 s [um] |", "|---|---|"]
        for key, v in previews.items():
            ms = 1e3 * (default_s if key == "default" else float(key))
            lines.append(f"| {ms:g}{' (default)' if key == 'default' else ''} | {v:.3f} |")
        lines.append("")
    for test, per in data["limits"].items():
        for c, got in per.items():
            rows = got["rows"]
            base = rows["baseline"]
            periods = "" if test == "linear" else f"after {got['periods']} periods, "
            lines += [f"What limits `{c}` on the {test} test ({FIGURE_NAME[test]}; "
                      f"{periods}one mechanism removed at a time):", "",
                      "| machine | figure [um] | change |", "|---|---|---|"]
            for v, x in rows.items():
                rel = "" if v == "baseline" else f"{100 * (x / base - 1):+.0f} %"
                lines.append(f"| {v} | {x:.3f} | {rel} |")
            single = {v: x for v, x in rows.items()
                      if v not in ("baseline", "all four") and " + " not in v}
            pairs = {v: x for v, x in rows.items() if " + " in v}
            worst = min(single, key=single.get)
            target = TARGET_UM[test]
            alone = [v for v, x in single.items() if x <= target]
            verdict = (f"alone it meets the target, so the limit is "
                       f"{MECHANISMS.get(worst, worst)}" if worst in alone else
                       "no single mechanism's removal meets the target: the gap is several "
                       "mechanisms' together")
            lines += ["", f"The largest single gain: {worst}, {base:.3f} -> "
                      f"{single[worst]:.3f} um; {verdict}; all four idealisations together "
                      f"(no latency, a 1 nm encoder, rigid contacts, no hysteresis): "
                      f"{rows.get('all four', float('nan')):.3f} um (target {target:g})."]
            for v, x in pairs.items():
                lines[-1] += (f" Two together, {v}: {x:.3f} um, "
                              + ("which meets it: " + " and ".join(
                                  MECHANISMS.get(m, m) for m in v.split(" + "))
                                 + " are the limit together." if x <= target
                                 else "which does not meet it."))
            lines.append("")
    return {RESULTS_DIR / "contouring.md": "\n".join(lines).rstrip() + "\n"}


FIT_ARGS = ("examples/logs/fit_a.csv", "examples/logs/fit_b.csv", "--params",
            "guide.friction,drive.command_latency_s,drive.command_gain_um", "--validate",
            "examples/logs/validate.csv")
"""The README's worked example of ``microlathe fit``."""


def run_fit() -> None:
    microlathe("fit", *FIT_ARGS, "--out", "docs/results/fit", "--no-progress")


def render_fit() -> dict[Path, str]:
    from microlathe_sim.fit.report import render_markdown, render_toml

    summary = _load(RESULTS_DIR / "fit" / "fit.json")
    return {RESULTS_DIR / "fit" / "FIT.md": render_markdown(summary),
            RESULTS_DIR / "fit" / "fitted.toml": render_toml(summary)}


def run_studies() -> None:
    for name in STUDIES:
        out = RUNS / "study" / name
        if out.exists():
            shutil.rmtree(out)
        microlathe("study", f"studies/{name}.toml", "--out", str(out.relative_to(ROOT)),
                   "--no-progress", "--json", json_out=out / "summary.stdout.json")
        copy_study(out, name)


def copy_study(out: Path, name: str) -> None:
    dest = RESULTS_DIR / "studies" / name
    dest.mkdir(parents=True, exist_ok=True)
    for f in ("spec.toml", "results.csv", "indices.csv", "summary.json", "grid.png",
              "indices.png"):
        if (out / f).exists():
            shutil.copy2(out / f, dest / f)


# --- rendering the results from their committed data ---------------------------------------

def _load(path: Path):
    return json.loads(path.read_text(encoding="utf-8"))


def _without_date(text: str) -> str:
    return MADE_BY.sub("Made by `microlathe reproduce` (date and wall time left out)", text)


def render_reproduce() -> dict[Path, str]:
    """REPORT.md as ``microlathe reproduce`` renders it from the committed summaries (the dated
    line, which holds the run's wall time, is compared without them)."""
    from microlathe_sim.output import report

    d = RESULTS_DIR / "reproduce"
    compared = [(f"runs/{n}", _load(d / n / "summary.json")) for n in ("rigid", "stribeck")]
    return {d / "REPORT.md": report.render(_load(d / "summary.json"), compared)}


def render_compare() -> dict[Path, str]:
    from microlathe_sim.output import compare

    d = RESULTS_DIR / "compare"
    return {d / "COMPARE.md": compare.render(_load(d / "compare.json"))}


def render_machining() -> dict[Path, str]:
    from microlathe_sim.output import machining

    d = RESULTS_DIR / "machining"
    r = _load(d / "machining.json")
    names = [*r["controllers"], *(f"sources/{n}" for n in r["error_sources"])]
    figures = {n: n for n in names if (d / n / "profile.png").exists()}
    if (d / machining.OVERLAY).exists():
        figures[machining.OVERLAY] = machining.OVERLAY
    return {d / "MACHINING.md": machining.compare_report(
        r["controllers"], r["program"], sources=r["error_sources"], controller=r["controller"],
        figures=figures)}


def render_drive() -> dict[Path, str]:
    data = _load(RESULTS_DIR / "drive.json")
    r = {k: v["result"] for k, v in data.items()}
    x, z, h = r["feed_x"], r["feed_z"], r["hold_x"]
    lines = [
        "# The drive, open loop: feed and hold",
        "",
        "Rendered by `python tools/regenerate_docs.py --only drive` from `drive.json`, the "
        "`--json` output of the commands below on the shipped machine.",
        "",
        "| what | command | result |",
        "|---|---|---|",
        f"| full-stroke feed, x | `{data['feed_x']['command']}` | `velocity_mm_s` "
        f"{x['velocity_mm_s']:.4f}, `move_um_mean` {x.get('move_um_mean', 0):.4f}, "
        f"`step_um_mean` {x['step_um_mean']:.4f}, `step_um_std` {x['step_um_std']:.4f}, "
        f"`cycles` {x['cycles']}, `fine_cycles` {x.get('fine_cycles', 0)} |",
        f"| full-stroke feed, z | `{data['feed_z']['command']}` | `velocity_mm_s` "
        f"{z['velocity_mm_s']:.4f}, `move_um_mean` {z.get('move_um_mean', 0):.4f}, "
        f"`step_um_mean` {z['step_um_mean']:.4f} |",
        f"| reverse | `... --reverse` | `velocity_mm_s` {r['reverse_x']['velocity_mm_s']:.4f} "
        f"(x), {r['reverse_z']['velocity_mm_s']:.4f} (z) |",
        f"| holding, 1 s after 10 cycles | `{data['hold_x']['command']}` | `drift_nm` "
        f"{h['drift_nm_x']:.3g} (x), {h['drift_nm_z']:.3g} (z); `settle_nm_x` "
        f"{h['settle_nm_x']:.3g} (the ring-down in the {1e3 * h['settle_s']:g} ms before the "
        "hold) |",
        "",
        "The swing is calibrated so that the mean of x and z feeds at 0.4 mm/s "
        "(`model/README.md`, \"Calibration\"). At the full command the drive steps every "
        "other cycle (`cycles`) and moves the PZT alone in between (`fine_cycles`: the PZT's "
        "range holds one full move after a step); `step_um_mean` is the steps' mean move, "
        "`move_um_mean` every cycle's. The travel over 1 s is a little less than 200 mean "
        "moves: the first command's cycle starts after the command latency, so the last push "
        "is not finished when the run ends.",
    ]
    return {RESULTS_DIR / "drive.md": "\n".join(lines) + "\n"}


def render_drive_curve() -> dict[Path, str]:
    d = _load(RESULTS_DIR / "drive_curve" / "drive_curve.json")
    m = d["model"]
    band, old = d.get("band"), d.get("threshold_move_um")
    lines = [
        "# The drive's mean move per cycle: its curve, the band over the contact laws, the "
        "earlier drive's hole",
        "",
        "Rendered by `python tools/regenerate_docs.py --only drive_curve` from "
        "`drive_curve/drive_curve.json`, written by `microlathe drive-curve --axis "
        f"{d['axis']} --band --out docs/results/drive_curve` (with `drive_curve.png`). A ladder "
        "of steady open-loop commands, each held for a while; the move per cycle is the slope of "
        "the encoder's reading. The drive's sequence here: "
        f"`{d.get('sequence', 'threshold')}`; the contacts' pre-sliding law: "
        f"`{d.get('presliding_law', 'maxwell2')}`. `model_move_um` is the fitted per-cycle "
        "model (`controllers/hysteresis.py`, `StepFeedModel`) that `pi_hc` and `rm_hc` invert.",
        "",
    ]
    head = "| commanded move d [um] | measured move per cycle [um] | model [um] |"
    rule = "|---|---|---|"
    if band:
        head += " band over the laws [um] |"
        rule += "---|"
    if old:
        head += " threshold sequence [um] |"
        rule += "---|"
    lines += [head, rule]

    def um(v):
        return f"{0.0 if abs(v) < 5e-7 else v:.3f}"

    for i, (c, mv, mm) in enumerate(zip(d["commanded_move_um"], d["move_um"],
                                        d["model_move_um"], strict=True)):
        row = f"| {c:.3f} | {um(mv)} | {um(mm)} |"
        if band:
            row += f" {um(band['lower_um'][i])} - {um(band['upper_um'][i])} |"
        if old:
            row += f" {um(old[i])} |"
        lines.append(row)
    if "design" in d:
        g = d["design"]
        lines += ["", "The smooth sequence's design (`microlathe_sim/machine/drive.py`): a step "
                  f"adds the mechanism's spring-back, {g['spring_back_um']:.3f} um, to the PZT's "
                  f"rise gain ({g['rise_gain']:.3f}) times d; the full move is "
                  f"{g['full_move_um']:.3f} um, the d whose step swings by the full-step swing "
                  f"({g['pzt_stroke_um']:.3f} um)."]
    if "test_moves_um" in d:
        lines += ["", "The moves per cycle the paper's tests ask of this axis (the reference's "
                  "increments over each servo period):", "",
                  "| test | median [um] | largest [um] |", "|---|---|---|"]
        for name, mv in d["test_moves_um"].items():
            lines.append(f"| {name} | {mv['median_um']:.3f} | {mv['max_um']:.3f} |")
    lines += ["", "| model | value |", "|---|---|"]
    for k, v in m.items():
        if isinstance(v, list):
            v = ", ".join(f"{x:.3g}" for x in v)
        elif isinstance(v, float):
            v = f"{v:.4g}"
        lines.append(f"| `{k}` | {v} |")
    if "compensated_gain" in d:
        lines.append(f"| `compensated_gain` | {d['compensated_gain']:.4g} |")
    lines += ["", "![drive_curve.png](drive_curve/drive_curve.png)"]
    return {RESULTS_DIR / "drive_curve.md": "\n".join(lines) + "\n"}


def render_analysis() -> dict[Path, str]:
    """The linear analysis of RM (no simulation: ``controllers.closed_loop`` on eq. 10 with the
    paper's alpha1, alpha2)."""
    import warnings

    from controllers import ReferenceModel, closed_loop

    def rm(**kw):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return ReferenceModel(**kw)

    lines = [
        "# The linear analysis of the reference-model controller",
        "",
        "Rendered by `python tools/regenerate_docs.py --only analysis` (no simulation: "
        "`controllers.closed_loop` of each RM in the loop around the ZOH-sampled eq. 10 with "
        "the paper's alpha1 = 6.67e-6 and alpha2 = 0.0033, servo period 5 ms); "
        "`tests/test_docs.py` computes it again.",
        "",
        "| RM, order 2, wn = 320 | largest closed-loop pole | stable | gain margin | "
        "phase margin [deg] |",
        "|---|---|---|---|---|",
    ]
    for method in ("paper", "forward", "backward", "tustin", "zoh", "matched"):
        cl = closed_loop(rm(discretization=method))
        gm = f"{cl.gain_margin:.3g}" if cl.stable else "(unstable)"
        pm = f"{cl.phase_margin_deg:.1f}" if cl.stable else ""
        lines.append(f"| `{method}` | {cl.max_pole_magnitude:.3f} | "
                     f"{'yes' if cl.stable else 'no'} | {gm} | {pm} |")
    lines += ["", "Eq. 12 (`paper`) against wn:", "", "| wn | largest closed-loop pole |",
              "|---|---|"]
    for wn in (200, 240, 280, 290, 295, 300, 320, 350, 380):
        lines.append(f"| {wn} | {closed_loop(rm(omega_n=float(wn))).max_pole_magnitude:.3f} |")
    return {RESULTS_DIR / "analysis.md": "\n".join(lines) + "\n"}


def _num(v: str) -> float | None:
    try:
        return float(v)
    except ValueError:
        return None


def _cell(v) -> str:
    if v is None or v == "":
        return "n/a"
    x = _num(v) if isinstance(v, str) else v
    if x is None:
        return str(v)
    return "0.000" if abs(x) < 5e-4 else f"{x:.3f}"


def render_study(name: str) -> dict[Path, str]:
    """A study's table: for a two-parameter grid every sample, one row per level of the first
    parameter and a column per level of the second; else the indices."""
    import tomllib

    d = RESULTS_DIR / "studies" / name
    spec = tomllib.loads((d / "spec.toml").read_text())
    rows = list(csv.DictReader((d / "results.csv").open()))
    summary = _load(d / "summary.json")
    params, metrics = list(spec["parameters"]), list(spec["metrics"])
    lines = [f"# Study `{name}`", "",
             f"Written by `microlathe study studies/{name}.toml` (its `spec.toml`, "
             f"`results.csv`, `indices.csv` and `summary.json` are in [`{name}/`]({name}/)); the "
             f"table is rendered from them by `python tools/regenerate_docs.py --only studies`. "
             f"Method `{spec['method']}`, {spec['trajectory']} trajectory, controller "
             f"`{spec['controller']}`, {spec['duration_s']:g} s a run; "
             f"{summary['samples_ok']} of {summary['samples_total']} samples ok.", ""]
    if spec["method"] == "grid" and len(params) == 2:
        first, second = params
        a_levels = sorted({float(r[first]) for r in rows})
        b_levels = list(dict.fromkeys(r[second] for r in rows))
        if all(_num(b) is not None for b in b_levels):  # numeric levels: in order, short
            b_levels.sort(key=float)
        else:
            b_levels = [b for b in spec["parameters"][second] if b in b_levels] or b_levels
        cell = {(float(r[first]), r[second]): r for r in rows}
        lines.append("Each cell: " + " / ".join(f"`{m}`" for m in metrics) + ".")
        lines += ["", f"| `{first}` | " + " | ".join(
            f"`{float(b):.4g}`" if _num(b) is not None else f"`{b}`" for b in b_levels) + " |",
                  "|---|" + "---|" * len(b_levels)]
        for a in a_levels:
            cells = []
            for b in b_levels:
                r = cell.get((a, b))
                cells.append("missing" if r is None else " / ".join(
                    _cell(r[m]) if r["status"] == "ok" else "failed" for m in metrics))
            lines.append(f"| {a:g} | " + " | ".join(cells) + " |")
        if (d / "grid.png").exists():
            lines += ["", f"![grid.png]({name}/grid.png)"]
    else:
        idx = list(csv.DictReader((d / "indices.csv").open()))
        cols = [c for c in idx[0] if c not in ("parameter", "metric", "levels")]
        lines += ["| parameter | metric | " + " | ".join(cols) + " |",
                  "|---|---|" + "---|" * len(cols)]
        for r in idx:
            lines.append(f"| `{r['parameter']}` | `{r['metric']}` | "
                         + " | ".join(_cell(r[c]) for c in cols) + " |")
        if (d / "indices.png").exists():
            lines += ["", f"![indices.png]({name}/indices.png)"]
    return {RESULTS_DIR / "studies" / f"{name}.md": "\n".join(lines) + "\n"}


def render_studies() -> dict[Path, str]:
    out = {}
    for name in STUDIES:
        if (RESULTS_DIR / "studies" / name / "results.csv").exists():
            out.update(render_study(name))
    return out


@dataclass(frozen=True)
class Result:
    run: Callable[[], None] | None  # runs the commands and copies their data (None: nothing)
    render: Callable[[], dict[Path, str]]  # the Markdown files, from the committed data
    commands: str


RESULTS: dict[str, Result] = {
    "reproduce": Result(run_reproduce, render_reproduce,
                        "microlathe reproduce, three times (rigid, stribeck, default)"),
    "compare": Result(run_compare, render_compare, "microlathe compare"),
    "robustness": Result(run_robustness, render_compare,
                         "microlathe compare --robustness --max-duration 2400"),
    "machining": Result(run_machining, render_machining,
                        "microlathe machine --program examples/finishing_pass.ngc --compare"),
    "drive": Result(run_drive, render_drive, "microlathe feed (4 runs), microlathe hold"),
    "drive_curve": Result(run_drive_curve, render_drive_curve, "microlathe drive-curve"),
    "analysis": Result(None, render_analysis, "(no command: controllers.closed_loop)"),
    "contouring": Result(run_contouring, render_contouring,
                         "python benchmarks/bench_controllers.py, bench_limits.py"),
    "fit": Result(run_fit, render_fit, "microlathe fit (the README's worked example)"),
    "studies": Result(run_studies, render_studies,
                      "microlathe study studies/{" + ",".join(STUDIES) + "}.toml"),
}
DEFAULT = [n for n in RESULTS if n != "compare"]  # robustness is compare and more
DEFAULT.sort(key=lambda n: n != "studies")  # reproduce's REPORT.md shows two of the studies


def rendered(text: str, path: Path) -> str:
    """A results file as the check compares it (REPORT.md without its date)."""
    return _without_date(text) if path.name == "REPORT.md" else text


# --- the quotes of the results in README.md and docs/*.md -----------------------------------

def md_sections(text: str, level: int = 2) -> dict[str, str]:
    """A Markdown file's sections of ``level`` by heading, each body stripped."""
    out = {}
    mark = "#" * level + " "
    for part in re.split(rf"(?m)^{mark}", text)[1:]:
        heading, _, body = part.partition("\n")
        body = re.split(rf"(?m)^#{{1,{level}}} ", body)[0]
        out[heading.strip()] = body.strip()
    return out


def _without_figures(body: str) -> str:
    """``body`` without its figures (a line that starts with one) and their captions (the
    italic line after one): a figure stays in its source, the text is quoted."""
    out, after_figure = [], False
    for line in body.splitlines():
        if line.startswith("!["):
            after_figure = True
            continue
        if after_figure and not line.strip():
            continue
        if after_figure and line.startswith("*") and line.rstrip().endswith("*"):
            after_figure = False
            continue
        after_figure = False
        out.append(line)
    return re.sub(r"\n{3,}", "\n\n", "\n".join(out)).rstrip()


def section(path: Path, heading: str, bullets: tuple[str, ...] = ()) -> list[str]:
    """The body of the section of ``path`` whose heading starts with ``heading`` (``""``: the
    whole file but its title), or only its bullets that start with ``bullets``."""
    text = path.read_text(encoding="utf-8")
    if heading:
        found = [b for h, b in md_sections(text).items() if h.startswith(heading)]
        if len(found) != 1:
            raise SystemExit(f"{path}: {len(found)} sections '{heading}'")
        body = found[0]
    else:
        body = text.split("\n", 1)[1].strip()
    body = _without_figures(body)
    if bullets:
        items = [line for line in body.splitlines()
                 if any(line.startswith(f"- {b}") for b in bullets)]
        if len(items) != len(bullets):
            raise SystemExit(f"{path}, '{heading}': bullets {bullets} not all found")
        return items
    return body.splitlines()


@dataclass(frozen=True)
class Quote:
    """A block of ``page`` (tag ``tag``) that copies ``parts`` of ``source``: (heading,
    bullets) pairs, see :func:`section`."""

    page: str
    tag: str
    source: str
    parts: tuple[tuple[str, tuple[str, ...]], ...]
    label: bool = True  # each part headed by its section's name and a link to the source

    def lines(self) -> list[str]:
        src = ROOT / self.source
        rel = Path(os.path.relpath(ROOT / self.source, (ROOT / self.page).parent))
        out = [""]
        for heading, bullets in self.parts:
            if heading and self.label:
                out += [f"**{heading}** ([{rel.name}]({rel.as_posix()})):", ""]
            out += [self._relink(line) for line in section(src, heading, bullets)] + [""]
        return out

    def _relink(self, line: str) -> str:
        """A relative link of the source, made relative to the page that quotes it."""
        src_dir, page_dir = (ROOT / self.source).parent, (ROOT / self.page).parent

        def fix(m):
            target = m.group(1)
            if re.match(r"[a-z]+://|#", target):
                return m.group(0)
            return "](" + os.path.relpath(src_dir / target, page_dir).replace(os.sep, "/") \
                + ("/" if target.endswith("/") else "") + ")"

        return re.sub(r"\]\(([^)\s]+)\)", fix, line)

    def writer(self) -> str:
        return f"python tools/regenerate_docs.py from {self.source}"


REPORT = "docs/results/reproduce/REPORT.md"
QUOTES = [
    Quote("README.md", "reproduce", REPORT,
          (("Identified plant", ()), ("Results beside the paper", ()))),
    Quote("README.md", "findings", REPORT,
          (("Discussion", ("**Linear", "**Sine", "**Step", "**Circle")),)),
    Quote("docs/reproduce.md", "reproduce_design", REPORT,
          (("Controllers designed from the identified models", ()),), False),
    Quote("docs/reproduce.md", "reproduce_discussion", REPORT, (("Discussion", ()),), False),
    Quote("docs/reproduce.md", "reproduce_others", REPORT, (("This run beside others", ()),),
          False),
    Quote("docs/reproduce.md", "reproduce_friction", REPORT,
          (("Friction and fine positioning", ()),), False),
    Quote("README.md", "controllers", "docs/results/compare/COMPARE.md",
          (("Nominal and worst case", ()),)),
    Quote("docs/controllers.md", "compare", "docs/results/compare/COMPARE.md", (("", ()),)),
    Quote("docs/controllers.md", "analysis", "docs/results/analysis.md", (("", ()),)),
    Quote("docs/controllers.md", "contouring", "docs/results/contouring.md", (("", ()),)),
    Quote("docs/machine.md", "drive", "docs/results/drive.md", (("", ()),)),
    Quote("docs/machine.md", "drive_curve", "docs/results/drive_curve.md", (("", ()),)),
    Quote("docs/fit.md", "fit", "docs/results/fit/FIT.md", (("Values", ()), ("Validation", ()))),
    Quote("docs/machining.md", "machining", "docs/results/machining/MACHINING.md",
          (("", ()),)),
    Quote("docs/studies.md", "wn_discretization", "docs/results/studies/wn_discretization.md",
          (("", ()),)),
]


def block_text(page: Path, tag: str) -> list[str] | None:
    """The lines of a generated block (without its markers and writer line), None if absent."""
    text = page.read_text(encoding="utf-8")
    m = re.search(rf"<!-- {re.escape(tag)}:begin -->\n<!-- written by [^\n]*-->\n(.*?)\n?"
                  rf"<!-- {re.escape(tag)}:end -->", text, flags=re.S)
    return None if m is None else m.group(1).split("\n")


def write_quotes() -> None:
    for q in QUOTES:
        page = ROOT / q.page
        if not page.exists() or f"<!-- {q.tag}:begin -->" not in page.read_text():
            print(f"{q.page}: no {q.tag} block, skipped")
            continue
        if not (ROOT / q.source).exists():
            print(f"{q.source}: missing, {q.page}'s {q.tag} block left as it is")
            continue
        write_block(page, q.tag, q.lines(), q.writer())


def write_rendered(names) -> None:
    for name in names:
        try:
            files = RESULTS[name].render()
        except FileNotFoundError as err:
            print(f"{name}: no data ({err.filename}); run python tools/regenerate_docs.py "
                  f"--only {name}")
            continue
        for path, text in files.items():
            if path.name == "REPORT.md" or path.name in ("COMPARE.md", "MACHINING.md"):
                if not path.exists():
                    path.write_text(text)
                continue  # written by the command itself; the check compares them
            path.write_text(text)
            print(f"wrote {path.relative_to(ROOT)}")


def write_schema() -> None:
    """docs/data.md's tables of the trace files' columns, from the code's schema constants."""
    from readme_blocks import write_block

    from microlathe_sim.output.trace import PHYSICS_COLUMNS, TRACE_COLUMNS, schema_markdown

    for tag, schema in (("trace_columns", TRACE_COLUMNS), ("physics_columns", PHYSICS_COLUMNS)):
        write_block(ROOT / "docs" / "data.md", tag, schema_markdown(schema).split("\n"),
                    "tools/regenerate_docs.py from microlathe_sim/output/trace.py")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", action="append", choices=list(RESULTS), metavar="NAME",
                   help="regenerate only NAME (repeatable): " + ", ".join(RESULTS))
    p.add_argument("--render", action="store_true",
                   help="run no command: render the results from their data, rewrite quotes")
    p.add_argument("--list", action="store_true", help="list the results and their commands")
    args = p.parse_args()
    if args.list:
        for name, r in RESULTS.items():
            print(f"{name:12s} {r.commands}")
        return
    names = sorted(args.only, key=lambda n: n != "studies") if args.only else DEFAULT
    if not args.render:
        for name in names:
            if RESULTS[name].run is not None:
                RESULTS[name].run()
    write_rendered(names if args.only else list(RESULTS))
    write_quotes()
    write_schema()


if __name__ == "__main__":
    main()
