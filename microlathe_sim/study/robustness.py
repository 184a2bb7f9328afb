"""Each controller's worst case (``microlathe compare --robustness``), through the study engine.

:func:`robustness` runs one study per controller (one parameter at a time over the
plant's ranges, ``ROBUSTNESS_RANGES``) and gives its worst case beside its nominal (the shipped
machine, from :func:`~microlathe_sim.experiments.compare.compare`'s own run of the same test).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from microlathe_sim.experiments.compare import applies
from microlathe_sim.experiments.trajectories import TRAJECTORIES
from microlathe_sim.study.engine import run_study
from microlathe_sim.study.spec import parse_spec
from microlathe_sim.study.store import read_results

ROBUSTNESS_RANGES = {
    "guide.friction": (0.15, 0.35),
    "slide.mass_kg": (0.0105, 0.0225),  # the x plate, 15 g nominal, x0.7-x1.5
    "pzt.stiffness_n_per_m": (5e6, 2e7),  # 1e7 N/m nominal, x0.5-x2
    "encoder.noise_um": (0.0, 0.02),
}
"""The plant's ranges: guide friction, moving mass, PZT stiffness, encoder noise."""
ROBUSTNESS_LEVELS = 3
"""Levels per parameter besides the centre (OAT: 1 + 4 x 3 = 13 samples per controller)."""


def robustness_test(controller: str, periods: int) -> tuple[str, str, float]:
    """The test, metric and duration of a controller's robustness study: the linear test's
    maximum error after 0.1 s, for a learning controller the sine's last-period RMS after
    ``periods`` periods, for one that couples two axes the circle's last-period radial maximum
    (the same figures :func:`compare` reports)."""
    from microlathe_sim import controller_spec

    if controller_spec.parse(controller).two_axis:
        return ("circle", "last_period_radial_error_max_um",
                TRAJECTORIES["circle"].period_s * periods)
    if not applies(controller, "linear"):
        return "sine", "last_period_rms_error_um", TRAJECTORIES["sine"].period_s * periods
    return "linear", "tracking_max_abs_error_um", TRAJECTORIES["linear"].default_duration_s


def simulated_seconds(controllers, periods: int) -> float:
    """Simulated seconds of the robustness studies of ``controllers`` (13 samples each)."""
    n = 1 + ROBUSTNESS_LEVELS * len(ROBUSTNESS_RANGES)
    return sum(n * robustness_test(c, periods)[2] for c in controllers)


def robustness_spec_text(controller: str, periods: int, settings: dict | None = None) -> str:
    """A study spec (TOML) that ``microlathe study`` runs as it is."""
    test, metric, duration = robustness_test(controller, periods)
    lines = [f"# Robustness of {controller} (microlathe compare --robustness): {metric} on the",
             "# " + test + " test, one parameter at a time over the plant's ranges.",
             'method = "oat"', f"samples = {ROBUSTNESS_LEVELS}", "seed = 1",
             f'trajectory = "{test}"', f'controller = "{controller}"',
             f"duration_s = {duration!r}", f'metrics = ["{metric}"]', "[parameters]"]
    lines += [f'"{n}" = [{lo!r}, {hi!r}]' for n, (lo, hi) in ROBUSTNESS_RANGES.items()]
    settings = {n: v for n, v in (settings or {}).items() if n not in ROBUSTNESS_RANGES}
    if settings:
        lines.append("[settings]")
        lines += [f'"{n}" = {_toml(v)}' for n, v in settings.items()]
    return "\n".join(lines) + "\n"


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace('"', '\\"') + '"'
    return repr(v)


def robustness(machine, result: dict, out_dir: Path, *, workers: int | None = None,
               progress: bool = True, settings: dict | None = None) -> dict:
    """Each controller's worst case over the ranges, one study each in ``out_dir/<controller>``
    (results.csv, indices.csv, spec.toml: rerun with ``microlathe study``); ``result`` is
    :func:`compare`'s, whose runs give the nominal."""
    out: dict = {}
    ctrls = result["controllers"]
    for i, c in enumerate(ctrls):
        test, metric, _ = robustness_test(c, result["periods"])
        folder = out_dir / c
        if folder.exists():  # this command's own earlier output: a study refuses to overwrite
            shutil.rmtree(folder)
        spec = parse_spec(robustness_spec_text(c, result["periods"], settings),
                          str(folder / "spec.toml"))
        if progress:
            print(f"robustness {i + 1}/{len(ctrls)}: {c}", file=sys.stderr, flush=True)
        run_study(spec, folder, workers=workers, progress=progress, machine_xml=machine.xml)
        out[c] = summarise(folder, spec, nominal_figure(result, c, test, metric))
    return out


def nominal_figure(result: dict, controller: str, test: str, metric: str) -> float | None:
    """The figure of :func:`compare`'s run of ``controller`` on ``test``: the x axis's
    ``metric``, or the run's own for a figure of both axes (the circle's radial error)."""
    run = result["runs"][test].get(controller, {})
    if metric in run:
        return run[metric]
    return run.get("axes", {}).get("x", {}).get(metric)


def summarise(folder: Path, spec, nominal: float | None) -> dict:
    """The worst case of one robustness study's ``results.csv`` beside ``nominal``."""
    metric = spec.metrics[0]
    rows = read_results(folder / "results.csv", spec)
    ok = {k: r for k, r in rows.items() if r["status"] == "ok"}
    vals = {k: abs(float(r[metric])) for k, r in ok.items()}
    entry = {"test": spec.trajectory, "metric": metric, "samples": len(rows),
             "failed": len(rows) - len(ok), "folder": str(folder),
             "nominal_um": None if nominal is None else abs(float(nominal)),
             "centre_um": vals.get(0), "worst_um": None, "worst_at": None}
    if vals:
        k = max(vals, key=vals.get)
        entry["worst_um"] = vals[k]
        entry["worst_at"] = _where(k, rows[k], rows.get(0))
    if entry["worst_um"] is not None and entry["nominal_um"]:
        entry["worst_over_nominal"] = entry["worst_um"] / entry["nominal_um"]
    return entry


def _where(k: int, row: dict, centre: dict | None) -> str:
    """The parameter a one-at-a-time sample moved away from the centre, and its value; a
    sample at the centre's values differs from it only by its noise seed."""
    if k == 0:
        return "centre of the ranges"
    moved = [n for n in ROBUSTNESS_RANGES
             if centre is not None and float(row[n]) != float(centre[n])]
    return (", ".join(f"{n} = {float(row[n]):.4g}" for n in moved)
            or f"the centre's values, sample {k} (another noise seed)")
