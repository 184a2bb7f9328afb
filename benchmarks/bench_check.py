"""How long `microlathe check` takes: LinuxCNC's lathe samples (tests/data/linuxcnc), and
generated programs of 1k, 10k and 100k lines (is planning linear in the program's length?);
and the guards: an endless `while`, `repeat [1000000000]`, a G71 of a 0.1 nm layer, a program
of 150,000 lines (under the file bound) and one of 1,000,000 (refused with its size), each in
a fresh interpreter, its wall time and peak memory.

    python benchmarks/bench_check.py [--repeat 3]
    python benchmarks/bench_check.py --baseline REV [--rounds 5] [--repeat 3]

Prints, for each program, the best of --repeat wall times of check() (interpret and plan, no
simulation) and, for the generated ones, the time per line and the ratio of the per-line times
of each size to the 1k program's (1.0 = linear). Times on this shared machine vary; the ratios,
measured in the same run, are what to compare.

With ``--baseline REV``: the same measurements of this tree's ``microlathe_sim`` and of REV's
(``git archive`` of REV into a temporary folder), each in its own interpreter, alternating
(which goes first swaps every round) for --rounds rounds; prints the best time of each program
in each tree and their ratio (this tree over REV's).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "linuxcnc"
SAMPLES = ["lathe_pawn.ngc", "lathecomp.ngc", "threading.ngc", "G71test1.ngc",
           "lathe_g70_71_demo.ngc",
           "lathe_g7x_quadrants.ngc", "lathe_g7x_face_boring.ngc"]


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def generated(lines: int) -> str:
    """A zig-zag of G1 moves of 2 um along Z at 0.2 mm/s, 0.01 s each, with a loop-free body."""
    out = ["G18 G21 G90 G94", "M3 S12000", "G0 X1.0 Z0.05"]
    for k in range(lines):
        out.append(f"G1 X{1.0 - 0.002 * (k % 2):.3f} Z{0.05 - 0.0001 * (k % 1000):.4f} F12")
    out.append("M30")
    return "\n".join(out) + "\n"


def measure(repeat: int, report: bool) -> dict[str, float]:
    """The best times [s] of check() of each program, by name (printed with ``report``)."""
    from microlathe_sim.nc.check import check

    out = {}
    if report:
        print(f"{'program':32s} {'moves':>7s} {'planned [s]':>12s} {'check [s]':>10s}")
    for name in SAMPLES:
        path = DATA / name
        res = check(path, scale=0.015, tool_table=DATA / "lathe.tbl", max_duration_s=1e9)
        t = best(lambda p=path: check(p, scale=0.015, tool_table=DATA / "lathe.tbl",
                                      max_duration_s=1e9), repeat)
        out[name] = t
        if report:
            print(f"{name:32s} {res['moves']:7d} {res['duration_s']:12.1f} {t:10.3f}")
    base = None
    with tempfile.TemporaryDirectory() as tmp:
        for n in (1_000, 10_000, 100_000):
            path = Path(tmp) / f"gen{n}.ngc"
            path.write_text(generated(n))
            res = check(path, max_duration_s=1e9)
            t = best(lambda p=path: check(p, max_duration_s=1e9), max(1, repeat if n < 1e5
                                                                       else 1))
            out[f"generated {n} lines"] = t
            per = t / n
            base = base or per
            if report:
                print(f"{f'generated {n} lines':32s} {res['moves']:7d} "
                      f"{res['duration_s']:12.1f} {t:10.3f}   {1e6 * per:.1f} us/line, "
                      f"x{per / base:.2f} of the 1k program's")
    return out


GUARDS = {
    "endless while": "G21 G18\n#1=0\no1 while [1]\n#1=[#1+1]\no1 endwhile\nM2\n",
    "repeat 1e9": "G21 G18\no1 repeat [1000000000]\n#1=1\no1 endrepeat\nM2\n",
    "G71 0.1 nm layer": "G21 G18 G8\nG0 X1.2 Z0.1\no1 sub\nG1 X1 Z0\nG1 X1.1 Z-1\no1 endsub\n"
                        "G71 Q1 X1.2 Z0.1 D0 I0.0000001 R0.05 F10\nM2\n",
}
_CHILD = ("import resource, sys, time; t = time.perf_counter()\n"
          "from microlathe_sim.nc.check import check\n"
          "r = check(sys.argv[1], max_duration_s=1e9)\n"
          "print(time.perf_counter() - t, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,"
          " len(r['problems']), r['moves'])")


def guards() -> None:
    """Each guard case in a fresh interpreter: wall time (imports included) and peak memory."""
    print(f"\n{'guard case':32s} {'time [s]':>9s} {'peak [MB]':>10s} {'problems':>9s} "
          f"{'moves':>8s}")
    with tempfile.TemporaryDirectory() as tmp:
        cases = dict(GUARDS)
        for n in (150_000, 1_000_000):
            cases[f"{n} lines"] = generated(n)
        for name, text in cases.items():
            path = Path(tmp) / "case.ngc"
            path.write_text(text)
            done = subprocess.run([sys.executable, "-c", _CHILD, str(path)], cwd=ROOT,
                                  capture_output=True, text=True, check=True)
            t, kb, problems, moves = done.stdout.split()
            print(f"{name:32s} {float(t):9.2f} {int(kb) / 1024:10.0f} {problems:>9s} "
                  f"{moves:>8s}")


def _run_in(tree: Path, repeat: int) -> dict[str, float]:
    """:func:`measure` in a new interpreter importing ``microlathe_sim`` from ``tree``."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    done = subprocess.run([sys.executable, __file__, "--measure", "--repeat", str(repeat)],
                          env=env, cwd=tree, check=True, capture_output=True, text=True)
    return json.loads(done.stdout.splitlines()[-1])


def compare(rev: str, rounds: int, repeat: int) -> None:
    """This tree against REV's, alternating, best of the rounds."""
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "microlathe_sim"],
                                 check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        trees = {"this tree": ROOT, rev: Path(tmp)}
        times: dict[str, dict[str, float]] = {k: {} for k in trees}
        for r in range(rounds):
            order = list(trees) if r % 2 == 0 else list(trees)[::-1]
            for key in order:
                for name, t in _run_in(trees[key], repeat).items():
                    times[key][name] = min(t, times[key].get(name, float("inf")))
    mine, theirs = times["this tree"], times[rev]
    print(f"best of {rounds} alternating rounds (each the best of {repeat}), [s]")
    print(f"{'program':32s} {'this tree':>10s} {rev[:10]:>10s} {'ratio':>7s}")
    for name in mine:
        n = int(name.split()[1].replace(",", "")) if name.startswith("generated") else 0
        per = f"   {1e6 * mine[name] / n:.1f} vs {1e6 * theirs[name] / n:.1f} us/line" if n \
            else ""
        print(f"{name:32s} {mine[name]:10.3f} {theirs[name]:10.3f} "
              f"{mine[name] / theirs[name]:7.3f}{per}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", metavar="REV", help="compare with the code of git REV")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.measure:  # one side of --baseline: the times as one JSON line
        print(json.dumps(measure(args.repeat, report=False)))
    elif args.baseline:
        compare(args.baseline, args.rounds, args.repeat)
    else:
        measure(args.repeat, report=True)
        guards()


if __name__ == "__main__":
    main()
