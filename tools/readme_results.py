"""Regenerate the reproduction results and the drive figures that README.md and ``docs/`` quote.

The part of ``tools/regenerate_docs.py`` that this script used to be on its own (kept for the
name: ``python tools/readme_results.py`` is what a stale identification in the README asks
for). It runs the three reproductions of ``docs/reproduce.md`` (rigid contacts, breakaway on,
then the default machine compared with both) and ``microlathe feed`` / ``hold``, copies the
default run's REPORT.md, summary.json and figures and the two compared summaries into
``docs/results/reproduce/``, renders ``docs/results/drive.md``, and rewrites every quote of
them (README.md's ``reproduce`` and ``findings`` blocks, ``docs/reproduce.md``,
``docs/machine.md``).

    python tools/readme_results.py [--runs runs] [--reuse]

``--reuse`` takes the reproductions already in ``--runs`` (``rigid/``, ``stribeck/``,
``reproduce/``) instead of running them again; the drive's runs take seconds and always run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import regenerate_docs as rd  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", default="runs")
    p.add_argument("--reuse", action="store_true")
    args = p.parse_args()
    if args.reuse:
        rd.copy_reproduce(ROOT / args.runs)
    elif args.runs == "runs":
        rd.run_reproduce()
    else:
        raise SystemExit("--runs other than runs/ needs --reuse (the reports name runs/rigid "
                         "and runs/stribeck)")
    rd.run_drive()
    rd.write_rendered(["reproduce", "drive"])
    rd.write_quotes()


if __name__ == "__main__":
    main()
