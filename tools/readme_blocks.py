"""The generated blocks of README.md, model/README.md and docs/*.md: text between
``<!-- TAG:begin -->`` and ``<!-- TAG:end -->`` that a command of this repository writes, never
a hand.

Used by ``tools/regenerate_docs.py`` (the quotes of ``docs/results/``; also through
``tools/readme_results.py``), ``tools/friction_convergence.py --write`` and
``benchmarks/bench_speed.py --write``."""

from __future__ import annotations

import re
from pathlib import Path


def write_block(path: Path, tag: str, lines: list[str], writer: str) -> None:
    """Replace the ``tag`` block of ``path`` by ``lines``, saying which command wrote them.
    Exits naming the file when it does not hold exactly one such block."""
    begin, end = f"<!-- {tag}:begin -->", f"<!-- {tag}:end -->"
    block = "\n".join([begin, f"<!-- written by {writer} -->", *lines, end])
    text = path.read_text(encoding="utf-8")
    new, n = re.subn(re.escape(begin) + ".*?" + re.escape(end), lambda _: block, text,
                     flags=re.S)
    if n != 1:
        raise SystemExit(f"{path}: expected one {begin} ... {end} block, found {n}")
    path.write_text(new, encoding="utf-8")
