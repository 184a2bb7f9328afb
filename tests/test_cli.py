"""Command-line tier: the ``microlathe`` command as a user types it."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import CHECKOUT, cli_env, microlathe, microlathe_subprocess, strict_loads

HEAVY = ("scipy.signal", "matplotlib", "rerun", "mujoco")
"""What ``--help`` and an argument error must not import (each takes a good part of a second)."""


def _imported(*args) -> tuple[subprocess.CompletedProcess, set[str]]:
    """``microlathe ARGS`` in a new interpreter with ``-X importtime``, and every module it
    imported (the interpreter's own list, one stderr line per import)."""
    out = microlathe_subprocess(*args, check=False, timeout=120, python_flags=("-X", "importtime"))
    names = {line.rsplit("|", 1)[1].strip() for line in out.stderr.splitlines()
             if line.startswith("import time:") and "|" in line}
    return out, names


def _heavy(names: set[str]) -> list[str]:
    return sorted(n for n in names if any(n == h or n.startswith(h + ".") for h in HEAVY))


@pytest.mark.cli
@pytest.mark.parametrize("args, code, needle", [
    (["--help"], 0, "usage: microlathe"),
    (["run", "--help"], 0, "drive.sequence {smooth,threshold}"),  # the registry's help
    (["run", "--trajectory", "step", "--controller", "pid"], 2, "unknown controller 'pid'"),
    (["feed", "--axis", "y"], 2, "invalid choice: 'y'"),
])
def test_help_and_argument_errors_start_without_the_heavy_modules(args, code, needle):
    """The entry point itself (``python -m microlathe_sim``, its preload included) answers
    --help and an argument error without importing scipy.signal, matplotlib, rerun or MuJoCo."""
    out, names = _imported(*args)
    assert out.returncode == code, out.stderr
    assert needle in out.stdout + out.stderr
    assert "microlathe_sim.cli" in names  # the list is the interpreter's, and it is complete
    assert _heavy(names) == []


@pytest.mark.cli
def test_preload_imports_the_commands_heavy_modules():
    """``preload`` (run by ``__main__`` while Ctrl-C is held back) imports what the command
    will import: MuJoCo and the controllers for feed (not scipy: the controllers' linear
    algebra is numpy's, tests/test_lti.py), rerun with --rrd; nothing for --help or an
    argument error (``main`` prints them)."""
    code = ("import sys; from microlathe_sim.cli import preload; preload(sys.argv[1:]); "
            "print(' '.join(sorted(m for m in sys.modules if '.' not in m)))")

    def loaded(*args):
        out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True,
                             text=True, env=cli_env(), timeout=120)
        assert out.returncode == 0, out.stderr
        return set(out.stdout.split())

    feed = loaded("feed", "--rrd", "f.rrd")
    assert {"mujoco", "numpy", "controllers", "rerun"} <= feed and "scipy" not in feed
    assert not {"mujoco", "scipy", "numpy", "matplotlib", "rerun"} & loaded("feed", "--help")
    assert not {"mujoco", "scipy", "rerun"} & loaded("feed", "--axis", "y")


def test_the_parsers_names_are_the_simulators():
    """The pure-data names the parser offers (``experiments.names``) are those of the modules
    that run them."""
    from microlathe_sim.experiments import closed_loop, cutting, names, trajectories
    from microlathe_sim.machine import AXES

    assert names.AXES == AXES
    assert names.TRAJECTORY_NAMES == tuple(trajectories.TRAJECTORIES)
    assert closed_loop.CONTROLLERS == names.CONTROLLERS
    assert cutting.CONTROLLERS == names.CUTTING_CONTROLLERS


def test_feed_json_reports_the_papers_feed_rate():
    out = strict_loads(microlathe("feed", "--axis", "x", "--duration", "0.5", "--json").stdout)
    for key in ("travel_um", "velocity_mm_s", "step_um_mean", "sim_s", "wall_s", "rtf"):
        assert key in out
    # the paper: 0.4 mm/s at 200 Hz full stroke, so 2 um a cycle; 6 %: the swing was
    # calibrated to it as the mean of both axes (model/README.md), and their spring-back differs
    # (x measured 4.4 % fast, z 5.2 % slow); the remainder is the last cycle's latency
    assert out["velocity_mm_s"] == pytest.approx(0.4, rel=0.06)
    assert out["move_um_mean"] == pytest.approx(0.4e3 / 200, rel=0.06)
    assert out["sim_s"] == pytest.approx(0.5)
    # 100 cycles were commanded, steps and fine moves in turn (the PZT's range holds one full
    # fine move after a step); the last push is cut off by the command latency, so the travel
    # lies between 99 and 100 mean moves
    assert out["cycles"] + out["fine_cycles"] == 100
    assert out["cycles"] == 50
    steps = out["travel_um"] / out["move_um_mean"]
    assert 99.0 < steps < 100.0
    assert out["wall_s"] > 0 and out["rtf"] > 0


def test_feed_reverse_is_signed():
    out = json.loads(microlathe("feed", "--axis", "z", "--duration", "0.2", "--reverse",
                                "--json").stdout)
    assert out["velocity_mm_s"] < 0 and out["step_um_mean"] < 0


def test_hold_json_reports_drift_in_nanometres():
    out = json.loads(microlathe("hold", "--axis", "z", "--duration", "0.5", "--json").stdout)
    assert abs(out["drift_nm"]) < 1.0
    assert out["position_um_z"] > 10  # it fed before holding
    # the largest excursion during the hold bounds the end-to-end drift on both axes
    for a in ("x", "z"):
        assert abs(out[f"drift_nm_{a}"]) <= out[f"max_excursion_nm_{a}"] + 1e-9 < 1.0
    assert out["hold_s"] == pytest.approx(0.5)


@pytest.mark.parametrize("args", [[], ["feed"], ["hold"], ["run"], ["reproduce"], ["study"],
                                  ["machine"], ["view"]])
def test_help_on_every_command(args):
    out = microlathe(*args, "--help")
    assert "usage: microlathe" in out.stdout


@pytest.mark.parametrize("args, needle", [
    (["feed", "--axis", "y"], "--axis"),
    (["feed", "--duration", "0"], "--duration"),
    (["feed", "--duration", "-1"], "--duration"),
    (["hold", "--duration", "abc"], "--duration"),
    (["hold", "--duration", "1e-9"], "--duration must be at least one servo period"),
    (["feed", "--duration", "0.001"], "--duration must be at least one servo period"),
    (["feed", "--stroke", "2"], "--stroke"),
    (["hold", "--model", "/nonexistent/lathe.xml"], "/nonexistent/lathe.xml"),
    # the friction parameters: named, with their valid range
    (["feed", "--set", "guide.presliding_um=-1"], "guide.presliding_um must be >= 0"),
    (["hold", "--set", "guide.presliding_um=inf"], "guide.presliding_um must be finite"),
    (["feed", "--set", "guide.presliding_um=50"], "guide.presliding_um must be <= 20"),
    (["feed", "--set", "guide.static_ratio=0.5"], "guide.static_ratio must be >= 1"),
    (["feed", "--set", "guide.static_ratio=1.5"], "sim.friction=stribeck"),
    (["feed", "--set", "sim.friction=stribeck", "--set", "guide.stribeck_velocity_mm_s=0"],
     "guide.stribeck_velocity_mm_s must be > 0"),
    (["feed", "--set", "sim.friction=lugre"], "sim.friction must be one of native, stribeck"),
    (["feed", "--set", "pi.kp=1"], "feed runs no controller"),
    (["hold", "--settle", "-1"], "--settle"),
    (["feed", "--timestep", "2.5e-5"], "timestep 2.5e-05 s too large for the model"),
    (["run", "--trajectory", "step", "--controller", "pi", "--scale", "7"],
     "--scale 7 applies to --program only"),
    (["run", "--program", str(CHECKOUT / "examples/step.ngc"), "--controller", "pi", "--scale",
      "1e300"],
     "--scale must be between 0.001 and 1000"),
    # a diverging run: one line, MuJoCo's own warning folded in, the time of the blow-up
    (["run", "--trajectory", "step", "--controller", "pi", "--duration", "0.05", "--set",
      "pzt.stiffness_n_per_m=1e8", "--set", "sim.timestep_s=2.5e-5", "--set",
      "guide.presliding_um=0"], "simulation diverged at t="),
    (["run", "--trajectory", "step", "--controller", "pi", "--set", "slide.mass_kg=1e-30"],
     "slide.mass_kg must be >= 0.001 (valid range [0.001, 1])"),
    (["run", "--trajectory", "step", "--controller", "rm", "--set", "rm.alpha1=1e-300"],
     "rm.alpha1 must be >= 1e-09"),
    (["reproduce", "--compare", "/nonexistent/run"], "no summary.json"),
])
def test_bad_input_gives_one_line_and_exit_code_2(args, needle):
    out = microlathe(*args, check=False)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0]
    assert "Traceback" not in out.stderr


def test_unparsable_model_names_file_and_line(tmp_path):
    bad = tmp_path / "broken.xml"
    bad.write_text("<mujoco>\n  <worldbody>\n    <body><geom type='box' size='1'/>\n"
                   "  </worldbody>\n</mujoco>\n")
    out = microlathe("feed", "--model", str(bad), check=False)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    line = out.stderr.strip()
    assert "broken.xml" in line and "line" in line and "\n" not in line


@pytest.mark.parametrize("args, needle", [
    (["feed", "--duration", "0.05", "--rrd", "/proc/x.rrd"], "--rrd /proc/x.rrd"),
    (["feed", "--duration", "0.05", "--rrd", "{file}/x.rrd"], "is a file, not a folder"),
    (["hold", "--duration", "0.05", "--rrd", "{dir}"], "is a folder; give a file name"),
    (["run", "--trajectory", "step", "--controller", "pi", "--rrd", "{file}/r.rrd"], "--rrd"),
    (["reproduce", "--quick", "--out", "{file}/sub"], "--out"),
    (["study", str(CHECKOUT / "studies/minimal.toml"), "--out", "{file}"],
     "exists and is not a folder"),
    (["machine", "--program", str(CHECKOUT / "examples/finishing_pass.ngc"), "--out", "/proc/m"],
     "--out"),
])
def test_outputs_are_checked_before_any_work(tmp_path, args, needle):
    """An output that cannot be written is refused at once (one line, exit 2), before the run
    whose results it would lose; nothing is created."""
    afile = tmp_path / "afile"
    afile.write_text("x")
    before = sorted(tmp_path.rglob("*"))
    args = [a.format(file=afile, dir=tmp_path) for a in args]
    out = microlathe(*args, check=False, timeout=60)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in out.stderr
    assert sorted(tmp_path.rglob("*")) == before


@pytest.mark.parametrize("args, needle", [
    (["feed", "--duration", "1e12"], "--max-duration"),
    (["hold", "--feed-first", "1000000000000"], "--max-duration"),
    (["feed", "--timestep", "1e-12"], "--timestep 1e-12"),
    (["run", "--trajectory", "step", "--controller", "pi", "--seed", "-1"], "--seed"),
    (["run", "--trajectory", "step", "--controller", "pi", "--set", "sim.timestep_s=1e-12"],
     "--set sim.timestep_s"),
    (["run", "--program", "{dwell}", "--controller", "pi"], "dwell.ngc:2:4: the program runs"),
    (["machine", "--program", "{slow}"], "slow.ngc:2:4: the program runs"),
    (["run", "--program", "{slow}", "--controller", "pi", "--duration", "0.05"], "--duration"),
    (["run", "--program", "{latin}", "--controller", "pi"], "latin.ngc:2:5: not UTF-8"),
    (["run", "--trajectory", "linear", "--controller", "pi_adaptive", "--set", "pi.kp=1"],
     "pi.kp does not apply"),
    (["compare", "--robustness", "--periods", "100"], "with --robustness"),
])
def test_unbounded_or_undecodable_input_is_refused_at_once(tmp_path, args, needle):
    """Work beyond the documented limits is refused before anything is allocated: one line,
    exit 2, within seconds (the timeout), naming the option or the file and line."""
    (tmp_path / "dwell.ngc").write_text("G21 G90\nG4 P100000000\nM30\n")
    (tmp_path / "slow.ngc").write_text("G21 G90\nG1 X0.001 F0.000001\nM30\n")
    (tmp_path / "latin.ngc").write_bytes(b"G21 G90\n(caf\xe9)\nG1 X0.01 F10\nM30\n")
    args = [a.format(dwell=tmp_path / "dwell.ngc", slow=tmp_path / "slow.ngc",
                     latin=tmp_path / "latin.ngc") for a in args]
    out = microlathe(*args, check=False, timeout=60)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in out.stderr


def _rescued_path(err: str) -> Path:
    """The one error line of an output written elsewhere: '... saved in PATH instead'."""
    lines = [line for line in err.splitlines() if "error" in line]
    assert len(lines) == 1 and "could not be written" in lines[0], err
    return Path(lines[0].rsplit(" saved in ", 1)[1].removesuffix(" instead"))


def test_an_output_that_fails_after_the_run_is_saved_elsewhere(tmp_path, monkeypatch, capsys):
    """The check before the run passed, but writing fails at the end (a disk that filled): the
    results still reach stdout, the recording lands in a rescue folder that the one error line
    names, exit code 2. Oracle: the rescued file is a complete rerun recording (its RRF2 magic
    and more than the header), and the JSON is the run's."""
    import microlathe_sim.output.recording as recording
    from microlathe_sim import cli

    real = recording.write_recording

    def full_disk(path, runs, **kw):
        if Path(path).parent == tmp_path:
            raise RuntimeError("Failed to create file: No space left on device")
        return real(path, runs, **kw)

    monkeypatch.setattr(recording, "write_recording", full_disk)
    code = cli.main(["feed", "--duration", "0.05", "--rrd", str(tmp_path / "x.rrd"), "--json"])
    out = capsys.readouterr()
    assert code == 2
    assert strict_loads(out.out)["travel_um"] > 10  # the results were not lost (~2 um a cycle)
    rescued = _rescued_path(out.err)
    assert "--rrd" in out.err and "No space left" in out.err and rescued.name == "x.rrd"
    data = rescued.read_bytes()
    assert data[:4] == b"RRF2" and len(data) > 10_000
    assert not (tmp_path / "x.rrd").exists()


@pytest.mark.slow
def test_a_cut_whose_folder_fails_at_the_end_is_saved_elsewhere(tmp_path, monkeypatch, capsys):
    from test_machining import PASS

    from microlathe_sim import cli
    from microlathe_sim.output import machining

    real = machining.write_cut

    def removed(cut, out_dir):
        if str(out_dir).startswith(str(tmp_path / "o")):
            raise FileNotFoundError(2, "No such file or directory")
        return real(cut, out_dir)

    monkeypatch.setattr(machining, "write_cut", removed)
    prog = tmp_path / "pass.ngc"
    prog.write_text(PASS.format(x="0.995"))
    code = cli.main(["machine", "--program", str(prog), "--out", str(tmp_path / "o"), "--json"])
    out = capsys.readouterr()
    assert code == 2
    metrics = strict_loads(out.out)
    rescued = _rescued_path(out.err)
    assert strict_loads((rescued / "machining.json").read_text())["ra_um"] == metrics["ra_um"]
    assert (rescued / "profile.png").stat().st_size > 0


def test_a_morris_study_preloads_salib_while_ctrl_c_waits(tmp_path):
    """SALib imports pandas (seconds in a fresh environment): for a Morris or Sobol spec it is
    among the modules loaded while Ctrl-C is held back, for a grid it is not, and a FIFO named
    as the spec is not opened (it would block before the command refuses it)."""
    import os

    from helpers import TINY_SPEC

    from microlathe_sim.cli import COMMANDS, build_parser

    spec = tmp_path / "s.toml"
    spec.write_text(TINY_SPEC)
    grid = tmp_path / "g.toml"
    grid.write_text(TINY_SPEC.replace('"morris"', '"grid"'))
    fifo = tmp_path / "f.toml"
    os.mkfifo(fifo)

    def modules(path):
        return COMMANDS["study"].modules(build_parser().parse_args(["study", str(path)]))

    assert {"SALib.sample.morris", "SALib.analyze.morris"} <= set(modules(spec))
    assert not any(m.startswith("SALib") for m in modules(grid) + modules(fifo))
