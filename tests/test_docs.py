"""The documentation cannot go stale quietly.

Every measured figure of README.md and ``docs/*.md`` is quoted from a file of ``docs/results/``
(between ``<!-- NAME:begin -->`` / ``<!-- NAME:end -->`` markers, rewritten by
``tools/regenerate_docs.py``), and every results file is rendered again here from the data the
command that measured it wrote (committed beside it). A number changed by hand anywhere along
that chain fails; so does a measured-looking number typed outside a quote, a link to nothing, an
issue number in user-facing text, and a subpackage whose docstring does not name its modules.
None of this runs a simulation: the results' commands are ``tools/regenerate_docs.py``'s.
"""

from __future__ import annotations

import ast
import re
import runpy
import shutil
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import regenerate_docs as rd  # noqa: E402

README = ROOT / "README.md"


def pages(root: Path = ROOT) -> list[Path]:
    """The hand-written pages: README.md and docs/*.md (not the generated docs/results/)."""
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


# --- the results and their quotes -------------------------------------------------------

def results_problems() -> list[str]:
    """Each results file against what its committed data renders."""
    problems, seen = [], set()
    for name, result in rd.RESULTS.items():
        if result.render in seen:  # robustness is compare's file, with one more section
            continue
        seen.add(result.render)
        try:
            files = result.render()
        except FileNotFoundError as err:
            problems.append(f"{name}: its data {err.filename} is missing "
                            f"(python tools/regenerate_docs.py --only {name})")
            continue
        for path, text in files.items():
            rel = path.relative_to(rd.ROOT)
            if not path.exists():
                problems.append(f"{rel}: missing (python tools/regenerate_docs.py --only {name})")
                continue
            have = rd.rendered(path.read_text(encoding="utf-8"), path).splitlines()
            want = rd.rendered(text, path).splitlines()
            if have != want:
                i = next((i for i, (a, b) in enumerate(zip(have, want, strict=False)) if a != b),
                         min(len(have), len(want)))
                problems.append(
                    f"{rel}:{i + 1}: differs from what its data renders "
                    f"(python tools/regenerate_docs.py --only {name}):\n"
                    f"  file:     {have[i] if i < len(have) else '(end)'}\n"
                    f"  rendered: {want[i] if i < len(want) else '(end)'}")
    return problems


def quote_problems() -> list[str]:
    """Each quote of README.md and docs/*.md against the results file it copies."""
    problems = []
    for q in rd.QUOTES:
        have = rd.block_text(rd.ROOT / q.page, q.tag)
        if have is None:
            problems.append(f"{q.page}: no '{q.tag}' block (quoting {q.source})")
            continue
        want = q.lines()
        if have != want:
            i = next((i for i, (a, b) in enumerate(zip(have, want, strict=False)) if a != b),
                     min(len(have), len(want)))
            problems.append(
                f"{q.page}, block '{q.tag}', line {i + 1}: differs from {q.source} "
                "(python tools/regenerate_docs.py --render):\n"
                f"  page:   {have[i] if i < len(have) else '(end)'}\n"
                f"  source: {want[i] if i < len(want) else '(end)'}")
    return problems


def test_every_results_file_is_what_its_data_renders():
    problems = results_problems()
    assert not problems, "\n".join(problems)


def test_every_quote_is_its_results_file():
    problems = quote_problems()
    assert not problems, "\n".join(problems)


def test_every_block_of_the_pages_is_known():
    """A generated block is one that a tool writes: a quote of regenerate_docs or one of the
    blocks of friction_convergence.py and bench_speed.py."""
    others = {("README.md", "presets"), ("docs/development.md", "bench_speed"),
              ("docs/data.md", "trace_columns"), ("docs/data.md", "physics_columns")}
    known = {(q.page, q.tag) for q in rd.QUOTES} | others
    for page in pages():
        rel = page.relative_to(ROOT).as_posix()
        for tag in re.findall(r"<!-- (\w+):begin -->", page.read_text()):
            assert (rel, tag) in known, f"{rel}: block '{tag}' is written by no tool"


CHANGES = {  # a file of the documentation, and the value in it to change (None: its first number)
    "docs/results/reproduce/REPORT.md": None,
    "docs/results/reproduce/summary.json": ("identification", "x", "alpha1"),
    "docs/results/reproduce/rigid/summary.json": ("identification", "z", "alpha2"),
    "docs/results/compare/compare.json": ("figures", "pi", "linear max after 0.1 s [um]"),
    "docs/results/compare/COMPARE.md": None,
    "docs/results/machining/MACHINING.md": None,
    "docs/results/drive.json": ("feed_x", "result", "velocity_mm_s"),
    "docs/results/drive.md": None,
    "docs/results/drive_curve/drive_curve.json": ("model", "fine_gain"),
    "docs/results/analysis.md": None,
    "docs/results/studies/wn_discretization/results.csv": None,
    "README.md": "reproduce",  # a number inside the README's quote of REPORT.md
    "docs/controllers.md": "compare",
}


FAST = ("docs/results/reproduce/REPORT.md", "docs/results/drive.json", "README.md")


@pytest.mark.parametrize("target", [t if t in FAST else pytest.param(t, marks=pytest.mark.slow)
                                    for t in CHANGES])
def test_the_check_fails_on_one_changed_number(tmp_path, monkeypatch, target):
    """The check itself: a copy of the documentation with one number changed fails it."""
    import json

    shutil.copy2(README, tmp_path / "README.md")
    shutil.copytree(ROOT / "docs", tmp_path / "docs")
    monkeypatch.setattr(rd, "ROOT", tmp_path)
    monkeypatch.setattr(rd, "RESULTS_DIR", tmp_path / "docs" / "results")
    path, change = tmp_path / target, CHANGES[target]
    text = path.read_text()
    if isinstance(change, tuple):  # a value of the data, 1 % off
        data = json.loads(text)
        *keys, last = change
        d = data
        for k in keys:
            d = d[k]
        d[last] *= 1.01
        path.write_text(json.dumps(data, indent=2))
    else:  # the last digit of the first number with three decimals (in the block ``change``)
        start = text.index(f"<!-- {change}:begin -->") if change else 0
        m = re.compile(r"\d\.\d{3}").search(text, start)
        path.write_text(text[:m.end() - 1] + str((int(m.group()[-1]) + 1) % 10)
                        + text[m.end():])
    assert results_problems() or quote_problems(), f"a changed number in {target} passed"


# --- numbers typed by hand ---------------------------------------------------------------

# Design values, inputs and documented settings (not measured): allowed outside quotes.
DESIGN = {
    "62.5",  # encoder count, nm
    "0.0625",  # the same in um
    "6.67e-6", "6.67e-06", "0.0033",  # the paper's alpha1, alpha2
    "2.604",  # the PZT swing (calibrated, model/README.md)
    "1.32", "1.41",  # drive_command_gain_um, drive_command_gain_z_um (calibrated)
    "1.35",  # drive_command_latency_s, ms
    "0.625", "0.125",  # preset timestep (us), tool sampling (ms)
    "12.5",  # the edge's minimum chip, nm
    "0.235", "35.6", "7.02",  # PI's defaults: the symmetric optimum of the paper's model
    "0.995",  # RLS forgetting factor
    "0.0283", "0.00283",  # LinuxCNC's arc radius tolerance (mm, in)
    "683",  # the spindle bearing's designation
    "5602", "5420", "5422", "5161", "5163", "5181", "5183",  # NC parameter numbers
    "15000", "15,000",  # spindle speed, rpm
    "2009", "2003", "1951", "2005", "2015",  # years of the cited papers
    "1883",  # a cited paper's first page
    "1.43",  # the worked fit example's changed gain (an input, tools/make_example_logs.py)
    "457-464", "457", "464",  # the paper's pages
    "841", "230", "16610", "4288", "3274", "12181",  # ISO standard numbers
    "100,000", "1e9",  # work bounds
    "190",  # clamp.force_n's bound, N
    "320.0",  # rm.omega_n's default, the paper's wn
    "10.5", "22.5",  # the robustness range of the x plate's mass, g
    "1.25",  # one phase of the 5 ms cycle, ms (also the linear test's reversal, s)
    "1.03",  # the rigid step's slope in the swing (model/README.md)
    "1.15", "99.5",  # a recording's error view: 1.15 x the 99.5th percentile
}
NUMBER = re.compile(r"(?<![\w#./$])(?:\d{1,3}(?:,\d{3})+|\d+)(?:\.\d+)?(?:e[-+]?\d+)?"
                    r"(?![\w.]*\d)")


def significant_digits(token: str) -> int:
    mantissa = token.replace(",", "").split("e")[0]
    digits = mantissa.replace(".", "").lstrip("0")
    if "." not in mantissa:
        digits = digits.rstrip("0")
    return len(digits)


def hand_typed_numbers(text: str) -> list[str]:
    """Numbers of three or more significant digits outside generated blocks and code fences."""
    text = re.sub(r"<!-- (\w+):begin -->.*?<!-- \1:end -->", "", text, flags=re.S)
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    return [m.group() for m in NUMBER.finditer(text)
            if significant_digits(m.group()) >= 3 and m.group() not in DESIGN]


def test_no_measured_number_is_typed_by_hand():
    found = {p.relative_to(ROOT).as_posix(): hand_typed_numbers(p.read_text()) for p in pages()}
    found = {p: n for p, n in found.items() if n}
    assert not found, ("numbers that look measured, outside a quote of docs/results/ (quote them, "
                       f"or add a design value to DESIGN): {found}")


def test_the_number_check_sees_a_typed_result():
    assert hand_typed_numbers("RM oscillates by 0.573 um") == ["0.573"]
    assert hand_typed_numbers("<!-- a:begin -->\n0.573\n<!-- a:end -->\nthe 62.5 nm count") == []


# --- links, issue numbers, the README's commands and examples -----------------------------

def _slug(heading: str) -> str:
    s = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return s.replace(" ", "-")


def test_every_link_points_somewhere():
    bad = []
    for page in [*pages(), *sorted((ROOT / "docs" / "results").rglob("*.md"))]:
        text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"[a-z]+://", target):
                continue
            path, _, anchor = target.partition("#")
            dest = (page.parent / path) if path else page
            if not dest.exists():
                bad.append(f"{page.relative_to(ROOT)}: {target}")
            elif anchor and dest.suffix == ".md":
                heads = re.findall(r"(?m)^#+ (.+)$", dest.read_text())
                if anchor not in {_slug(h) for h in heads}:
                    bad.append(f"{page.relative_to(ROOT)}: {target} (no such heading)")
    assert not bad, "\n".join(bad)


ISSUE = re.compile(r"\bissues?\s*#?\d+|#\d+\b(?![\w.])", re.I)


def test_no_issue_numbers_in_the_documentation():
    found = []
    for page in [*pages(), ROOT / "ARCHITECTURE.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        for m in re.finditer(r"\bissues?\s*#?\d+", page.read_text(), flags=re.I):
            found.append(f"{page.relative_to(ROOT)}: {m.group()}")
    assert not found, found


def test_no_issue_numbers_in_the_help():
    from microlathe_sim.cli import build_parser

    parser = build_parser()
    texts = [parser.format_help()]
    for action in parser._subparsers._group_actions:
        texts += [p.format_help() for p in action.choices.values()]
    found = [m.group() for t in texts for m in re.finditer(r"\bissues?\s*#?\d+", t, re.I)]
    assert not found, found


def test_the_readme_gives_the_two_commands_and_stays_short():
    text = README.read_text()
    assert "\n    pip install . && microlathe reproduce\n" in text
    assert ("\n    pip install '.[test]' && python -m pytest -q -m \"not slow\" -n 2 --timeout 600 "
            "&& python -m pytest -q -m slow -n 2 --timeout 600\n") in text
    assert len(text.splitlines()) <= 260, "the README's detail belongs in docs/"


def test_the_python_examples_of_the_docs_pages_run(tmp_path):
    """docs/*.md's examples (the README's run in tests/test_architecture.py)."""
    for page in sorted((ROOT / "docs").glob("*.md")):
        for i, code in enumerate(re.findall(r"```python\n(.*?)```", page.read_text(), re.S)):
            f = tmp_path / f"{page.stem}_{i}.py"
            f.write_text(textwrap.dedent(code))
            runpy.run_path(str(f))


# --- the subpackages' docstrings ---------------------------------------------------------

SUBPACKAGES = sorted([p.parent for p in (ROOT / "microlathe_sim").glob("*/__init__.py")]
                     + [ROOT / "controllers"])


@pytest.mark.parametrize("package", SUBPACKAGES, ids=[p.name for p in SUBPACKAGES])
def test_each_subpackage_docstring_names_its_modules(package):
    """The docstring of each subpackage's __init__.py names every module in it (as ``name``),
    so that a reader finds the right file from the package alone."""
    doc = ast.get_docstring(ast.parse((package / "__init__.py").read_text())) or ""
    modules = [p.stem for p in package.glob("*.py") if p.name != "__init__.py"]
    modules += [p.parent.name for p in package.glob("*/__init__.py")]
    missing = [m for m in sorted(modules) if f"``{m}``" not in doc and f"`{m}`" not in doc]
    assert not missing, f"{package.relative_to(ROOT)}/__init__.py does not name {missing}"
