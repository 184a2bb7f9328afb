"""Outputs: what a person reads or opens, made from the results of experiments.

Holds ``palette`` (controller colours shared by figures and recordings), ``figures`` (the
reproduce figures, after the paper's Figs. 6-9), ``report`` (REPORT.md), ``compare``
(COMPARE.md, compare.json and compare.png of ``microlathe compare``), ``machining`` (a cut's
figures, machining.json and MACHINING.md), ``trace`` (a run's arrays as a Parquet or CSV trace,
the column schema), ``views`` (the geometry the views share: the circle's radial-error scale,
the 3D error magnification, the program view's coordinates and DRO) and ``recording`` (rerun
recordings and their blueprints), and :func:`write_reproduce_outputs`. It sits above the
experiments: it may import ``microlathe_sim.experiments``, ``servo``, ``machine`` and
``errors``, never the study engine or the command line.
"""

from __future__ import annotations

from pathlib import Path

from microlathe_sim.files import replace_text


def write_reproduce_outputs(summary: dict, data: dict, out_dir: Path,
                            compared=()) -> list[Path]:
    """Write summary.json, REPORT.md and the PNG figures of a reproduce run into ``out_dir``;
    ``compared``: (folder, summary) of earlier runs that REPORT.md shows beside this one."""
    from microlathe_sim.output import figures, report
    from microlathe_sim.servo import dumps

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = figures.reproduce_figures(summary, data, out_dir)
    for study in summary.get("pi_studies", []):  # the study's grid beside the report
        import shutil

        src = study.pop("_figure", None)
        if src:
            dest = out_dir / f"study_{study['name']}.png"
            shutil.copyfile(src, dest)
            study["figure"] = dest.name
            paths.append(dest)
    summary["figures"] = [p.name for p in paths]
    replace_text(out_dir / "summary.json", dumps(summary, indent=2))
    replace_text(out_dir / "REPORT.md", report.render(summary, compared))
    return [out_dir / "summary.json", out_dir / "REPORT.md", *paths]
