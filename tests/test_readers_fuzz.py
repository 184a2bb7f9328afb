"""Property test: the readers of user files (a study spec, a study's results.csv, a part
program) given random bytes and random TOML end with their result or one MicrolatheError of
one line, never another exception and never a hang (pytest-timeout stops one).

The examples are derandomized (the same on every run, as CI needs) and kept in no database.
"""

import string

import pytest
from helpers import TINY_SPEC
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from microlathe_sim import MicrolatheError
from microlathe_sim.study import columns, parse_spec, sample_matrix
from microlathe_sim.study.spec import load_spec
from microlathe_sim.study.store import check_results

pytestmark = pytest.mark.timeout(120)

FUZZ = settings(max_examples=150, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

GOOD = TINY_SPEC
SPEC = parse_spec(GOOD)
MATRIX = sample_matrix(SPEC)


def _one_line_or_result(fn, *args):
    try:
        return fn(*args)
    except MicrolatheError as err:
        assert "\n" not in str(err), str(err)
        return None


# -- a TOML document of spec-like keys and values ------------------------------------------------
KEYS = ["method", "samples", "seed", "trajectory", "controller", "duration_s", "metrics",
        "parameters", "settings", "axis", "num_levels", "guide.friction", "rm.order",
        "ilc.lead", "servo.period_s", "sim.timestep_s", "x"]
scalars = st.one_of(
    st.integers(min_value=-(2**70), max_value=2**70), st.floats(allow_nan=True),
    st.booleans(), st.sampled_from(["morris", "sobol", "grid", "oat", "step", "sine", "rm", "pi",
                                    "pi_ilc", "mylaw:Law", "shelve:Shelf", "x", ""]),
    st.text(alphabet=string.printable, max_size=12))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4), max_leaves=12)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(repr(v), repr(v))
    if isinstance(v, str):
        return '"' + v.encode("unicode_escape").decode("ascii").replace('"', '\\"') + '"'
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


@st.composite
def toml_documents(draw) -> str:
    top = draw(st.dictionaries(st.sampled_from(KEYS[:11]), values, max_size=11))
    lines = [f"{k} = {_toml_value(v)}" for k, v in top.items() if k not in ("parameters",
                                                                          "settings")]
    for table in ("parameters", "settings"):
        if draw(st.booleans()):
            lines.append(f"[{table}]")
            entries = draw(st.dictionaries(st.sampled_from(KEYS[11:]), values, max_size=4))
            lines += [f'"{k}" = {_toml_value(v)}' for k, v in entries.items()]
    return "\n".join(lines) + "\n"


@FUZZ
@given(toml_documents())
def test_random_toml_gives_a_spec_or_one_line(text):
    spec = _one_line_or_result(parse_spec, text, "s.toml")
    assert spec is None or spec.text == text


@FUZZ
@given(st.binary(max_size=2000))
def test_random_bytes_as_a_spec_file_give_one_line(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("spec") / "s.toml"
    path.write_bytes(data)
    _one_line_or_result(load_spec, path)


@FUZZ
@given(st.binary(max_size=2000))
def test_random_bytes_as_a_good_spec_with_noise_give_one_line(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("spec") / "s.toml"
    cut = len(data) % len(GOOD)
    path.write_bytes(GOOD[:cut].encode() + data + GOOD[cut:].encode())
    _one_line_or_result(load_spec, path)


HEADER = ",".join(columns(SPEC)) + "\r\n"


@FUZZ
@given(st.binary(max_size=3000), st.booleans())
def test_random_bytes_as_results_give_rows_or_one_line(tmp_path_factory, data, header):
    """With or without the right header in front; a result's rows are samples of the spec,
    and reading never changes the file."""
    path = tmp_path_factory.mktemp("results") / "results.csv"
    content = (HEADER.encode() if header else b"") + data
    path.write_bytes(content)
    checked = _one_line_or_result(check_results, path, SPEC, MATRIX)
    assert path.read_bytes() == content
    if checked is not None:
        assert all(0 <= k < len(MATRIX) for k in checked.rows)
        assert checked.good_bytes <= len(content)


@FUZZ
@given(st.lists(st.sampled_from([
    "G21 G90", "G0 X10 Z0", "G1 X20 F100", "M3 S1000", "G4 P0.5", "G71 U0.1 R0.1",
    "o<sub> call", "#1 = 5", "G1 X#1", "(comment", "O100 sub", "M2", "%", "G76", "X1e308",
    "G1 X" + "9" * 40, "[", "]", ";", "\x00", "\xff", "G91 G1 X0.0000001 F0.0001",
]), max_size=12), st.binary(max_size=200))
def test_random_programs_give_a_program_or_one_line(tmp_path_factory, lines, noise):
    """The part-program reader: G-code words in random order, with random bytes after."""
    from microlathe_sim import nc

    path = tmp_path_factory.mktemp("nc") / "p.ngc"
    path.write_bytes("\n".join(lines).encode("utf-8", "surrogateescape") + b"\n" + noise)
    _one_line_or_result(nc.load, path)
