"""The layout: imports point one way only, no import circles, the README's Python example runs.

The layers, bottom to top (ARCHITECTURE.md): a module may import from its own subpackage and
from lower layers, never from a higher layer or from a sibling of its own layer.
"""

import ast
import re
import runpy
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "microlathe_sim"

LAYERS = [
    ("errors", "lazy"),
    ("parameters", "controller_spec", "logs", "files", "interrupts"),
    ("machine", "nc"),
    ("servo", "machining"),
    ("settings",),
    ("experiments",),
    ("output",),
    ("study", "fit"),
    ("commands",),
    ("cli", "__init__"),
    ("__main__",),
]
RANK = {room: i for i, rooms in enumerate(LAYERS) for room in rooms}


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports_of(path: Path, known: dict[str, Path]) -> set[str]:
    """Every package module ``path`` imports, at module level or inside functions."""
    tree = ast.parse(path.read_text(), str(path))
    me = module_name(path)
    is_pkg = path.name == "__init__.py"
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative import
                anchor = me.split(".") if is_pkg else me.split(".")[:-1]
                anchor = anchor[:len(anchor) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base
                     for a in node.names]
        else:
            continue
        out.update(n for n in names if n in known or n.split(".")[0] in ("microlathe_sim",
                                                                           "controllers"))
    out.discard(me)
    return out


def room(name: str) -> str:
    parts = name.split(".")
    if parts[0] == "controllers":
        return "controllers"
    return parts[1] if len(parts) > 1 else "__init__"


def graph():
    known = modules()
    return known, {m: imports_of(p, known) for m, p in known.items()}


def test_the_walker_sees_imports_of_every_form():
    """The walker itself: a module that is known to import lazily and with ``from X import Y``."""
    known, edges = graph()
    # commands.studies imports study and experiments lazily inside functions, the settings at
    # module level; cli imports servo lazily (its dumps)
    assert "microlathe_sim.study" in edges["microlathe_sim.commands.studies"]
    assert "microlathe_sim.experiments.compare" in edges["microlathe_sim.commands.studies"]
    assert "microlathe_sim.settings" in edges["microlathe_sim.commands.studies"]
    assert "microlathe_sim.servo" in edges["microlathe_sim.cli"]
    # ``from microlathe_sim import nc`` is an import of the nc package
    assert "microlathe_sim.nc" in edges["microlathe_sim.experiments.closed_loop"]
    assert len(known) > 30


def test_imports_point_down_the_layers_only():
    _, edges = graph()
    bad = []
    for mod, targets in edges.items():
        src = room(mod)
        for t in targets:
            dst = room(t)
            if dst == "controllers":
                continue  # pure numerics, importable from any layer
            if dst == src:
                own_init = f"microlathe_sim.{src}"
                if t == own_init and mod.startswith(own_init + "."):
                    bad.append(f"{mod} imports its own package's __init__ ({t}): import the "
                               "sibling module instead")
            elif RANK[dst] >= RANK[src]:
                bad.append(f"{mod} ({src}, layer {RANK[src]}) imports {t} "
                           f"({dst}, layer {RANK[dst]})")
    assert not bad, "\n".join(bad)


def test_controllers_are_pure_numerics():
    """controllers/ imports nothing of the simulator and no physics engine."""
    for path in (ROOT / "controllers").rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                         else [node.module or ""])
                for n in names:
                    top = n.split(".")[0]
                    assert top not in ("microlathe_sim", "mujoco", "rerun"), f"{path}: {n}"


def test_no_import_circles():
    _, edges = graph()
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for t in sorted(edges.get(m, ())):
            if t not in edges:
                continue
            if state.get(t) == 1:
                cycles.append(stack[stack.index(t):] + [t])
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m)
    assert not cycles, "\n".join(" -> ".join(c) for c in cycles)


def test_the_checker_catches_an_upward_import(tmp_path, monkeypatch):
    """Plant an upward import (machine -> output) in a copy and watch the rule fire."""
    fake = tmp_path / "microlathe_sim"
    (fake / "machine").mkdir(parents=True)
    (fake / "output").mkdir()
    (fake / "__init__.py").write_text("")
    (fake / "machine" / "__init__.py").write_text("from microlathe_sim.output import x\n")
    (fake / "output" / "__init__.py").write_text("from microlathe_sim.machine import y\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", fake)
    with pytest.raises(AssertionError, match="imports microlathe_sim.output"):
        test_imports_point_down_the_layers_only()
    with pytest.raises(AssertionError, match="microlathe_sim.machine -> microlathe_sim.output"):
        test_no_import_circles()


def test_every_subpackage_says_what_it_holds_and_may_import():
    for init in PACKAGE.glob("*/__init__.py"):
        doc = ast.get_docstring(ast.parse(init.read_text())) or ""
        assert "import" in doc and len(doc) > 200, f"{init}: docstring must say what it holds " \
                                                   "and what it may import"


def test_ci_runs_the_readmes_test_command():
    """.ci/run runs the test command the README gives (both tiers), word for word."""
    ci = [line for line in (ROOT / ".ci" / "run").read_text().splitlines() if "pytest" in line]
    assert len(ci) == 1 and "-m slow" in ci[0] and '-m "not slow"' in ci[0]
    assert ci[0].strip() in (ROOT / "README.md").read_text()


def test_the_readme_python_example_runs():
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has no Python example"
    for code in blocks:
        ns = runpy.run_path(_write(code), run_name="readme_example")
        if "result" in ns:
            x = ns["result"].axes["x"]
            # both examples command a positive u open loop, at least 0.85 um per 5 ms cycle in
            # step mode, for 0.2 s or more: the slide moves forward by well over 10 um
            assert np.all(np.isfinite(x.true_um)) and x.true_um[-1] > 10.0


def _write(code: str) -> str:
    import tempfile

    f = tempfile.NamedTemporaryFile("w", suffix=".py", delete=False)
    f.write(textwrap.dedent(code))
    f.close()
    return f.name


def test_the_cli_holds_no_experiment_logic():
    """cli.py parses, dispatches and prints: it imports neither MuJoCo nor numpy nor any
    simulating layer (those are the commands' and the experiments'), lists no command by name
    (each is one record in microlathe_sim.commands) and keeps no run state in module
    globals (a command's exit code and rescued outputs are its Outcome)."""
    path = PACKAGE / "cli.py"
    tree = ast.parse(path.read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add(node.module or "")
    heavy = {m for m in imported if m.split(".")[0] in ("mujoco", "numpy", "scipy", "controllers")
             or m.startswith(("microlathe_sim.experiments", "microlathe_sim.machine",
                              "microlathe_sim.study", "microlathe_sim.output",
                              "microlathe_sim.machining", "microlathe_sim.nc"))}
    assert not heavy, heavy
    names = {c for c in ("feed", "hold", "check", "drive-curve", "run", "reproduce", "compare",
                         "study", "machine", "view")}
    literals = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
                and isinstance(n.value, str)}
    assert not names & literals, names & literals
    mutable = [t.id for n in tree.body if isinstance(n, ast.Assign | ast.AnnAssign)
               for t in (n.targets if isinstance(n, ast.Assign) else [n.target])
               if isinstance(t, ast.Name) and isinstance(n.value, ast.Dict | ast.List | ast.Set)]
    assert not mutable, mutable
    assert len(path.read_text().splitlines()) <= 400


NC_MAX_LINES, NC_MAX_COMPLEXITY, NC_MAX_POSITIONAL = 80, 15, 6


def cyclomatic_complexity(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """McCabe's number of ``fn``'s own body (nested functions and classes are counted on their
    own): 1, plus one for each if/elif, for, while, except, conditional expression and
    comprehension ``for``/``if``, plus one for each further operand of ``and``/``or``."""
    count = 1

    def visit(node: ast.AST) -> None:
        nonlocal count
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda |
                          ast.ClassDef):
                continue
            if isinstance(child, ast.If | ast.For | ast.AsyncFor | ast.While | ast.IfExp |
                          ast.ExceptHandler):
                count += 1
            elif isinstance(child, ast.BoolOp):
                count += len(child.values) - 1
            elif isinstance(child, ast.comprehension):
                count += 1 + len(child.ifs)
            visit(child)

    visit(fn)
    return count


def oversized_functions(folder: Path) -> list[str]:
    """Every function in ``folder``'s modules over the limits: lines from ``def`` to its last
    line (docstring included), complexity, positional parameters."""
    bad = []
    for path in sorted(folder.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            lines = node.end_lineno - node.lineno + 1
            cc = cyclomatic_complexity(node)
            positional = len(node.args.posonlyargs) + len(node.args.args)
            if lines > NC_MAX_LINES or cc > NC_MAX_COMPLEXITY or positional > NC_MAX_POSITIONAL:
                bad.append(f"{path.name}:{node.lineno} {node.name}: {lines} lines, complexity "
                           f"{cc}, {positional} positional parameters")
    return bad


def test_the_complexity_counter_counts_what_it_says():
    fn = ast.parse(textwrap.dedent("""
        def f(a, b):
            if a and b or a:                # if, two more operands
                return [x for x in a if x]  # for, if
            elif b:                         # elif
                pass
            for _ in a:                     # for
                while b:                    # while
                    try:
                        pass
                    except ValueError:      # except
                        pass
            def inner():                    # not counted here
                if a:
                    pass
            return 1 if a else 2            # conditional expression
        """)).body[0]
    assert cyclomatic_complexity(fn) == 1 + 1 + 2 + 2 + 1 + 1 + 1 + 1 + 1


def test_nc_functions_stay_small():
    """No function in microlathe_sim/nc/ over 80 lines, over complexity 15, or with more than
    6 positional parameters (the parser was one 357-line function of complexity ~100)."""
    bad = oversized_functions(PACKAGE / "nc")
    assert not bad, "\n".join(bad)


# the ways a controller's name was decoded outside the registry before it existed
DECODING = re.compile(r"""partition\(["']_["']\)|endswith\(\(?["'][_+](ilc|dob|hc|r1)|"""
                      r"""removesuffix\(["'][_+](ilc|dob|hc|r1)|== ["']rm_r1["']|"""
                      r"""["']\+ilc["'] (not )?in """)


def test_controller_names_are_decoded_only_in_the_registry():
    """A grep-level check: no module but the registry takes a controller's name apart."""
    hits = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.name == "controller_spec.py":
            continue
        for i, line in enumerate(path.read_text().splitlines(), 1):
            if DECODING.search(line):
                hits.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not hits, "\n".join(hits)


def test_the_decoding_check_sees_the_old_forms():
    """The pattern above is not blind: it flags each form the old decoders used."""
    for line in ('base, _, extra = controller.partition("_")', 'if name.endswith("_hc"):',
                 'name.endswith(("_ilc", "+ilc"))', 'if controller == "rm_r1":',
                 'name.removesuffix("_dob")', '"+ilc" not in text'):
        assert DECODING.search(line), line
