"""Outputs and inputs that are not what they should be, refused up front in one line that says
what they are: an empty or over-long name, a FIFO, a device, a symbolic link, a folder where a
file belongs; --compare's summary.json read as REPORT.md will read it; view --web on this
machine only unless --bind says otherwise. Each case: exit code 2, one line, no traceback,
nothing created (and nothing blocks: a FIFO is never opened)."""

import json
import os
import subprocess
from pathlib import Path

import pytest
from helpers import CHECKOUT, microlathe

PROGRAM = str(CHECKOUT / "examples" / "step.ngc")
SPEC = str(CHECKOUT / "studies" / sorted(os.listdir(CHECKOUT / "studies"))[0])


def _setup(tmp):
    """The odd files of the cases, in ``tmp/odd`` (outside the folder whose contents are
    compared before and after)."""
    odd = tmp / "odd"
    odd.mkdir()
    os.mkfifo(odd / "fifo")
    (odd / "folder.rrd").mkdir()
    (odd / "target.csv").write_text("precious\n")
    (odd / "link.csv").symlink_to(odd / "target.csv")
    for name, text in (("runs5", '{"runs": 5}'), ("nan", "NaN"),
                       ("badrun", '{"runs": [{"trajectory": "linear", "controller": "pi", '
                                  '"axes": {"x": 5}}]}'),
                       ("friction", '{"runs": [], "friction": {"mode": 3}}')):
        (odd / name).mkdir()
        (odd / name / "summary.json").write_text(text)
    real = json.loads((CHECKOUT / "docs" / "results" / "reproduce" / "summary.json").read_text())
    run = next(r for r in real["runs"] if (r["trajectory"], r["controller"]) == ("linear", "pi"))
    run["axes"]["x"]["tracking_max_abs_error_um"] = "fast"  # a real summary, one cell text
    (odd / "textrun").mkdir()
    (odd / "textrun" / "summary.json").write_text(json.dumps(real))
    return odd


CASES = [
    # (argv with {odd} for the odd files' folder, needle)
    (["feed", "--rrd", ""], "--rrd: an empty name"),
    (["drive-curve", "--out", ""], "--out: an empty name"),
    (["study", SPEC, "--out", ""], "--out: an empty name"),
    (["feed", "--trace", ""], "--trace: an empty name"),
    (["feed", "--rrd", "{odd}/fifo"], "is not a regular file (a FIFO)"),
    (["run", "--trajectory", "step", "--controller", "pi", "--rrd", "{odd}/fifo"],
     "is not a regular file (a FIFO)"),
    (["feed", "--rrd", "/dev/null"], "is not a regular file (a device)"),
    (["feed", "--trace", "{odd}/link.csv"], "is a symbolic link"),
    (["feed", "--rrd", "{odd}/" + "a" * 300 + ".rrd"], "a name of 304 bytes, more than the 255"),
    (["drive-curve", "--out", "{odd}/" + "d" * 256], "more than the 255"),
    (["study", SPEC, "--out", "{odd}/" + "d" * 256], "more than the 255"),
    (["feed", "--rrd", "{odd}/folder.rrd"], "is a folder"),
    (["compare", "--controllers", ""], "--controllers names no controller"),
    (["feed", "--model", "{odd}"], "model file {odd} is a folder, not a file"),
    (["feed", "--model", "/dev/zero"], "model file /dev/zero is not a regular file"),
    (["feed", "--model", "{odd}/fifo"], "is not a regular file"),
    (["run", "--program", "{odd}", "--controller", "pi"], "program {odd} is a folder"),
    (["run", "--program", "{odd}/fifo", "--controller", "pi"], "is not a regular file"),
    (["run", "--program", PROGRAM, "--controller", "pi", "--tool-table", "{odd}"],
     "--tool-table {odd} is a folder"),
    (["machine", "--program", "/dev/zero"], "program /dev/zero is not a regular file"),
    (["study", "{odd}"], "study spec {odd} is a folder"),
    (["study", "{odd}/fifo"], "study spec {odd}/fifo is not a regular file"),
    (["study", "/dev/zero"], "is not a regular file"),
    (["view", "{odd}"], "recording {odd} is a folder"),
    (["view", "{odd}/fifo"], "is not a regular file"),
    (["feed", "--params-file", "{odd}"], "--params-file {odd} is a folder"),
    (["reproduce", "--compare", "{odd}/runs5"], "not a reproduce summary (no list 'runs')"),
    (["reproduce", "--compare", "{odd}/nan"], "not a reproduce summary"),
    (["reproduce", "--compare", "{odd}/badrun"], "not a reproduce summary this version reads"),
    (["reproduce", "--compare", "{odd}/textrun"], "is 'fast', not a number"),
    (["reproduce", "--compare", "{odd}/friction"], "not a reproduce summary this version reads"),
]


def _tree(folder):
    return sorted((str(p.relative_to(folder)), p.is_symlink() or p.is_dir() or
                   p.is_fifo() or p.read_bytes()) for p in folder.rglob("*"))


@pytest.mark.parametrize("argv, needle", CASES, ids=[" ".join(a)[:60] for a, _ in CASES])
def test_odd_inputs_and_outputs_are_refused_saying_what_they_are(tmp_path, monkeypatch, argv,
                                                                 needle):
    odd = _setup(tmp_path)
    here = tmp_path / "here"  # the folder the command runs from: nothing appears there
    here.mkdir()
    monkeypatch.chdir(here)
    argv = [a.replace("{odd}", str(odd)) for a in argv]
    before = _tree(tmp_path)
    r = microlathe(*argv, check=False)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert needle.replace("{odd}", str(odd)) in lines[0], lines[0]
    assert "does not exist" not in lines[0]
    assert _tree(tmp_path) == before and list(here.iterdir()) == []  # no MUJOCO_LOG.TXT


def test_the_compare_check_passes_a_real_summary(tmp_path):
    """The other side: the shipped reproduce summary passes --compare's check."""
    from microlathe_sim.commands.studies import _load_summary

    shipped = CHECKOUT / "docs" / "results" / "reproduce"
    folder, summary = _load_summary(str(shipped))
    assert folder == str(shipped) and isinstance(summary["runs"], list)
    assert json.loads((shipped / "summary.json").read_text()) == summary


@pytest.mark.parametrize("extra, bound", [([], "127.0.0.1"), (["--bind", "0.0.0.0"], "0.0.0.0"),
                                          (["--bind", "::1"], "::1")])
def test_view_web_listens_on_this_machine_unless_bind_says_otherwise(tmp_path, monkeypatch,
                                                                     extra, bound):
    """The rerun command ``view --web`` starts carries --bind 127.0.0.1 (rerun's own default
    is 0.0.0.0, every interface); --bind passes another address on."""
    seen = []
    monkeypatch.setattr(subprocess, "run", lambda cmd, **kw: seen.append(cmd))
    rec = tmp_path / "r.rrd"
    rec.write_bytes(b"RRF2" + bytes(16))  # an .rrd header
    microlathe("view", "--web", rec, *extra)
    (cmd,) = seen
    assert cmd[cmd.index("--bind") + 1] == bound and "--web-viewer" in cmd


@pytest.mark.parametrize("content", [b"junk\n", b"", b"RRFx1234"])
def test_view_refuses_a_file_that_is_no_recording(tmp_path, content):
    """Not an .rrd (rerun's files start with RRF and a version digit, as the recordings this
    package writes do): one line, exit 2, the viewer never started on it."""
    rec = tmp_path / "r.rrd"
    rec.write_bytes(content)
    r = microlathe("view", "--web", rec, check=False)
    assert r.returncode == 2 and "is not a rerun recording" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_view_bind_takes_an_address_only(tmp_path):
    rec = tmp_path / "r.rrd"
    rec.write_bytes(b"RRF2" + bytes(16))  # an .rrd header
    r = microlathe("view", "--web", rec, "--bind", "localhost; rm -rf /", check=False)
    assert r.returncode == 2 and "--bind must be an IP address" in r.stderr


@pytest.mark.parametrize("argv", [["drive-curve", "--out", "{out}"],
                                  ["study", SPEC, "--out", "{out}"],
                                  ["reproduce", "--quick", "--out", "{out}"]],
                         ids=["drive-curve", "study", "reproduce"])
def test_a_symbolic_link_planted_in_an_output_folder_is_never_written_through(tmp_path, argv):
    """A link inside --out to a file outside it (where a command writes, or anywhere in the
    folder): refused before any work, the target untouched; a link within the folder is
    fine for the check."""
    out = tmp_path / "out"
    (out / "sub").mkdir(parents=True)
    target = tmp_path / "precious.txt"
    target.write_text("keep me\n")
    (out / "sub" / "summary.json").symlink_to(target)
    r = microlathe(*[a.replace("{out}", str(out)) for a in argv], check=False)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "is a symbolic link out of the folder" in lines[0], r.stderr
    assert target.read_text() == "keep me\n"


def test_a_link_inside_the_folder_passes_the_check(tmp_path):
    from microlathe_sim.commands.base import links_out

    out = tmp_path / "out"
    out.mkdir()
    (out / "a.txt").write_text("x")
    (out / "b.txt").symlink_to(out / "a.txt")
    links_out(out, "--out")  # no error


def test_a_recording_on_a_full_disk_is_one_line_and_leaves_no_torn_file(tmp_path, monkeypatch,
                                                                         capsys):
    """The recording is written by Python from rerun's encoded stream: the kernel's own ENOSPC
    (a file descriptor on /dev/full, which fails every write with it) is the one error line's
    reason, the recording is rescued whole, and the folder holds no partial file. Oracle: the
    kernel's errno text and rerun's own reader on the rescued file."""
    import tempfile

    import rerun.chunk as rc

    import microlathe_sim.files as files
    from microlathe_sim import cli

    real = tempfile.mkstemp

    def full(*args, dir=None, **kw):  # noqa: A002 (tempfile's own name)
        if Path(dir) == tmp_path:
            return os.open("/dev/full", os.O_WRONLY), str(tmp_path / ".never-made.part")
        return real(*args, dir=dir, **kw)

    monkeypatch.setattr(files.tempfile, "mkstemp", full)
    code = cli.main(["run", "--trajectory", "step", "--controller", "pi", "--duration", "0.05",
                     "--rrd", str(tmp_path / "a.rrd"), "--json"])
    out = capsys.readouterr()
    assert code == 2
    lines = [line for line in out.err.splitlines() if line.strip()]
    assert len(lines) == 1 and "No space left on device" in lines[0], out.err
    rescued = Path(lines[0].rsplit(" saved in ", 1)[1].removesuffix(" instead"))
    entities = {str(c.entity_path) for c in rc.RrdReader(str(rescued)).store().stream()}
    assert any(e.startswith("/run/x/") for e in entities), sorted(entities)[:20]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("writer", ["text", "figure"])
def test_an_output_replaces_a_planted_link_and_never_writes_through_it(tmp_path, writer):
    """A symbolic link planted at an output's name after the outputs were checked (here: before
    the write) is replaced by the file; the link's target outside keeps its bytes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from microlathe_sim.files import replace_text, save_figure

    outside = tmp_path / "outside.txt"
    outside.write_text("secret\n")
    folder = tmp_path / "out"
    folder.mkdir()
    target = folder / ("REPORT.md" if writer == "text" else "figure.png")
    target.symlink_to(outside)
    if writer == "text":
        replace_text(target, "# report\n")
    else:
        fig, ax = plt.subplots()
        ax.plot([0, 1], [0, 1])
        save_figure(fig, target, dpi=50)
        plt.close(fig)
    assert outside.read_text() == "secret\n"
    assert target.is_file() and not target.is_symlink()
    head = target.read_bytes()[:8]
    assert head == (b"# report" if writer == "text" else b"\x89PNG\r\n\x1a\n")
    assert sorted(p.name for p in folder.iterdir()) == [target.name]  # no part file left


def test_rrd_tab_names_the_tab_the_recording_opens_on(tmp_path, monkeypatch, capsys):
    """--rrd-tab reaches the recording's blueprint: its Tabs container opens on the tab whose
    name starts with it (the cycle tab: index 1 of a run's two tabs)."""
    import microlathe_sim.output.recording as recording
    from microlathe_sim import cli

    seen = {}
    real = recording.blueprint

    def spy(runs, **kw):
        bp = real(runs, **kw)
        seen["tab"] = kw.get("active_tab")
        seen["names"] = [str(t.name) for t in bp.root_container.contents]
        seen["active"] = bp.root_container.active_tab
        return bp

    monkeypatch.setattr(recording, "blueprint", spy)
    code = cli.main(["run", "--trajectory", "circle", "--controller", "pi", "--duration",
                     "0.15", "--rrd", str(tmp_path / "a.rrd"), "--rrd-tab", "cycle", "--json"])
    capsys.readouterr()
    assert code == 0 and seen["tab"] == "cycle"
    assert seen["names"][1].startswith("cycle") and seen["active"] == 1
