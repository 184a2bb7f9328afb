"""A study's --resume never loses a row: results.csv and the folder are checked whole before
anything is written, a refusal leaves the folder byte for byte as it was (lock included), a
torn last line is cut only once every check has passed, and a row that cannot be written
whole is undone.

The folders here are written by hand (a finished study's files, rows from the spec's own
sample matrix): nothing is simulated, so each case takes milliseconds."""

import errno
import hashlib
import os

import pytest
from helpers import TINY_SPEC, microlathe

from microlathe_sim import MicrolatheError
from microlathe_sim.machine import Machine
from microlathe_sim.study import columns, parse_spec, sample_matrix
from microlathe_sim.study.engine import LOCK_FILE, MODEL_FILE, _digest
from microlathe_sim.study.store import MAX_ROW_BYTES, ResultsLost, ResultsWriter, check_results

SPEC = TINY_SPEC


def _row_line(cols, sample, values, metric="1.5", status="ok", error="", wall="0.25"):
    cells = {"sample": str(sample), **{k: repr(v) for k, v in values.items()},
             "max_abs_error_um": metric, "status": status, "error": error, "wall_s": wall}
    return ",".join(cells[c] for c in cols) + "\r\n"


def _folder(tmp_path, samples=None):
    """A study folder as a study stopped after ``samples`` (default: all but the last) left
    it: spec.toml, model.sha256, results.csv, the lock file. Returns (spec file, folder,
    header + rows text, matrix)."""
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text(SPEC)
    spec = parse_spec(SPEC, str(spec_file))
    matrix = sample_matrix(spec)
    cols = columns(spec)
    out = tmp_path / "out"
    out.mkdir()
    (out / "spec.toml").write_text(SPEC)
    (out / MODEL_FILE).write_text(_digest(Machine.load().xml) + "\n")
    (out / LOCK_FILE).write_text("12345")
    upto = len(matrix) - 1 if samples is None else samples
    text = ",".join(cols) + "\r\n" + "".join(
        _row_line(cols, i, matrix[i], metric=repr(0.5 + 0.1 * i)) for i in range(upto))
    (out / "results.csv").write_bytes(text.encode())
    return spec_file, out, text, matrix


def _snapshot(folder):
    """Every entry under ``folder`` (links not followed): its kind and its bytes' digest."""
    seen = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            p = os.path.join(root, name)
            rel = os.path.relpath(p, folder)
            if os.path.islink(p):
                seen[rel] = ("link", os.readlink(p))
            elif os.path.isdir(p):
                seen[rel] = ("folder", None)
            elif not os.path.isfile(p):
                seen[rel] = ("special", None)  # a FIFO: opening it would block
            else:
                with open(p, "rb") as f:
                    seen[rel] = ("file", hashlib.sha256(f.read()).hexdigest())
    return seen


def _extra_line(text, matrix, cols, **cells):
    return text + _row_line(cols, len(matrix) - 1, matrix[-1], **cells)


CASES = {
    # name: (edit of results.csv's text -> bytes, or None; needle of the one-line refusal)
    "utf16 with its BOM": (lambda t, m, c: t.encode("utf-16"), "NUL byte"),
    "latin-1 text": (lambda t, m, c: _extra_line(t, m, c, status="failed",
                                                 error="caf\xe9").encode("latin-1"),
                     "not UTF-8"),
    "utf16 without a BOM": (lambda t, m, c: t.encode("utf-16-le"), "NUL byte"),
    "an unbalanced quote": (lambda t, m, c: (t + '5,"0.2,250.0,1.0,ok,,0.1\r\n').encode(),
                            "unbalanced quote"),
    "a metric cell garbage": (lambda t, m, c: _extra_line(t, m, c, metric="garbage").encode(),
                              "max_abs_error_um 'garbage' is not a number"),
    "an empty metric cell": (lambda t, m, c: _extra_line(t, m, c, metric="").encode(),
                             "max_abs_error_um '' is not a number"),
    "a field over 131,072 bytes": (
        lambda t, m, c: _extra_line(t, m, c, error="x" * 140_000).encode(),
        f"more than a row ever holds ({MAX_ROW_BYTES:,})"),
    "a missing field": (lambda t, m, c: (t + "1,0.2,250.0,1.0,ok,0.1\r\n").encode(),
                        "6 fields, the header has 7"),
    "a sample outside the spec": (
        lambda t, m, c: (t + _row_line(c, 99, m[0])).encode(), "sample '99' is not a sample"),
    "a status neither ok nor failed": (
        lambda t, m, c: _extra_line(t, m, c, status="maybe").encode(), "neither ok nor failed"),
    "values of another spec": (
        lambda t, m, c: (t + _row_line(c, 1, {k: v * 1.01 for k, v in m[1].items()})).encode(),
        "these results are not this spec's"),
    "a binary last line": (lambda t, m, c: t.encode() + b"\xff\xfe\x00garbage", "NUL byte"),
    "a last line that is no row's start": (lambda t, m, c: t.encode() + b"\xff\xfegarbage",
                                           "its last line is not a row cut short"),
    "another spec's columns": (lambda t, m, c: t.replace("rm.omega_n", "rm.order", 1).encode(),
                               ":1: its columns do not match the spec"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_bad_results_file_is_refused_and_the_folder_left_byte_for_byte(tmp_path, case):
    """Each bad results.csv: exit code 2, one line naming the file, its line and the reason,
    no traceback, and the folder exactly as it was (results.csv, spec.toml, the lock)."""
    edit, needle = CASES[case]
    spec_file, out, text, matrix = _folder(tmp_path)
    cols = columns(parse_spec(SPEC))
    (out / "results.csv").write_bytes(edit(text, matrix, cols))
    before = _snapshot(out)
    r = microlathe("study", spec_file, "--out", out, "--resume", "--no-progress", check=False)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert needle in lines[0] and "results.csv" in lines[0], lines[0]
    assert _snapshot(out) == before


def _make_folder(path):
    path.mkdir()


def _make_link(path):
    target = path.parent.parent / "outside.txt"
    target.write_text("precious\n")
    path.unlink(missing_ok=True)
    path.symlink_to(target)


def _make_fifo(path):
    path.unlink(missing_ok=True)
    os.mkfifo(path)


def _replace(maker):
    def edit(path):
        if path.is_file():
            path.unlink()
        maker(path)
    return edit


FOLDER_CASES = [
    # (file of the study folder, what is put there, needle)
    ("results.csv", _replace(_make_folder), "results.csv is a folder"),
    ("spec.toml", _replace(_make_folder), "spec.toml is a folder"),
    (LOCK_FILE, _replace(_make_folder), ".study.lock is a folder"),
    ("summary.json", _make_folder, "summary.json is a folder"),
    ("indices.png", _make_folder, "indices.png is a folder"),
    ("results.csv", _make_link, "results.csv is a symbolic link"),
    (LOCK_FILE, _make_link, ".study.lock is a symbolic link"),
    ("summary.json", _make_fifo, "summary.json is not a regular file (a FIFO)"),
    ("spec.toml", lambda p: p.unlink(), "spec.toml is missing"),
    ("spec.toml", lambda p: p.write_bytes(b"\x00\xff binary"), "differs from the spec"),
    (MODEL_FILE, lambda p: p.write_text("0" * 64 + "\n"), "was run on another model"),
    (MODEL_FILE, lambda p: p.unlink(), "model.sha256 is missing"),
]


@pytest.mark.parametrize("name, edit, needle", FOLDER_CASES,
                         ids=[f"{n}: {w}" for n, _, w in FOLDER_CASES])
def test_a_study_folder_out_of_order_is_refused_as_it_is(tmp_path, name, edit, needle):
    """A folder, a symbolic link or a FIFO where a study file belongs, a missing or foreign
    spec.toml, another model: one line, exit code 2, nothing changed (the link's target
    neither)."""
    spec_file, out, _, _ = _folder(tmp_path)
    edit(out / name)
    outside = tmp_path / "outside.txt"
    before = _snapshot(out), outside.read_bytes() if outside.exists() else None
    r = microlathe("study", spec_file, "--out", out, "--resume", "--no-progress", check=False)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert needle in lines[0], lines[0]
    assert (_snapshot(out), outside.read_bytes() if outside.exists() else None) == before


def test_a_refused_plain_study_creates_no_lock_and_no_folder(tmp_path):
    """A study refused before its first sample (results of a finished study, no --resume)
    leaves no .study.lock behind; one whose results are another spec's creates nothing."""
    spec_file, out, _, _ = _folder(tmp_path)
    (out / LOCK_FILE).unlink()
    before = _snapshot(out)
    r = microlathe("study", spec_file, "--out", out, "--no-progress", check=False)
    assert r.returncode == 2 and "already holds results" in r.stderr, r.stderr
    assert _snapshot(out) == before and not (out / LOCK_FILE).exists()


def test_a_torn_last_line_is_cut_only_when_the_resume_goes_on(tmp_path):
    """Every sample saved but a last line torn mid-write (a kill): the check leaves the file
    as it is, the resume cuts the torn line, runs nothing (every sample is there) and keeps
    every row byte for byte."""
    spec_file, out, text, matrix = _folder(tmp_path, samples=len(parse_spec(SPEC).names) * 0)
    cols = columns(parse_spec(SPEC))
    full = text + "".join(_row_line(cols, i, matrix[i], metric=repr(0.5 + 0.1 * i))
                          for i in range(len(matrix)))
    torn = full.encode() + _row_line(cols, 0, matrix[0]).encode()[:9]
    (out / "results.csv").write_bytes(torn)
    checked = check_results(out / "results.csv", parse_spec(SPEC), matrix)
    assert (out / "results.csv").read_bytes() == torn  # reading writes nothing
    assert sorted(checked.rows) == list(range(len(matrix))) and checked.good_bytes == len(full)
    r = microlathe("study", spec_file, "--out", out, "--resume", "--no-progress", "--workers",
                   "1")
    assert "0 run now" in r.stdout, r.stdout
    assert (out / "results.csv").read_bytes() == full.encode()


def test_a_row_that_cannot_be_written_whole_is_undone(tmp_path, monkeypatch):
    """The disk fills half-way through a row: the half is cut again (no torn row), the rows
    before it stay, and the error says so in one line."""
    spec = parse_spec(SPEC)
    path = tmp_path / "results.csv"
    writer = ResultsWriter(path, spec)
    row = {"sample": 0, **sample_matrix(spec)[0], "max_abs_error_um": 1.0, "status": "ok",
           "error": "", "wall_s": 0.1}
    writer.write(row)
    saved = path.read_bytes()
    real = os.write

    def half_then_full(fd, data):
        if fd == writer.fd and len(data) > 4:
            real(fd, data[: len(data) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd, data)

    monkeypatch.setattr(os, "write", half_then_full)
    with pytest.raises(ResultsLost, match="No space left on device.*--resume"):
        writer.write({**row, "sample": 1})
    writer.close()
    assert path.read_bytes() == saved
    assert isinstance(ResultsLost("x"), MicrolatheError)


def test_the_checker_reads_back_what_the_writer_writes(tmp_path):
    """The two agree: every row the writer appends, with failed rows' NaN and an error text
    holding commas and quotes, is read back as written."""
    spec = parse_spec(SPEC)
    matrix = sample_matrix(spec)
    path = tmp_path / "results.csv"
    writer = ResultsWriter(path, spec)
    for i, values in enumerate(matrix):
        writer.write({"sample": i, **values, "max_abs_error_um": float("nan") if i % 2 else 0.1 * i,
                      "status": "failed" if i % 2 else "ok",
                      "error": 'ValueError: a "quoted", odd one' if i % 2 else "", "wall_s": 0.5})
    writer.close()
    rows = check_results(path, spec, matrix).rows
    assert sorted(rows) == list(range(len(matrix)))
    assert rows[1]["error"] == 'ValueError: a "quoted", odd one' and rows[1]["status"] == "failed"
    assert float(rows[2]["max_abs_error_um"]) == 0.2
