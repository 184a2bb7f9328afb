"""Run data out: ``--trace`` and ``--trace-physics`` files hold exactly a run's arrays, in the
documented schema, with the run's settings in their metadata."""

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from helpers import microlathe

from microlathe_sim.output import trace
from microlathe_sim.output.trace import PHYSICS_COLUMNS, TRACE_COLUMNS

ROOT = Path(__file__).resolve().parents[1]

EXPECTED_UNITS = {  # every column of the schema and its unit, written out by hand
    "time_s": "s",
    **{f"{a}_{q}": u for a in ("x", "z") for q, u in (
        ("reference_um", "um"), ("command", "1"), ("mode", "code"), ("clamp_released", "flag"),
        ("move_um", "um"), ("encoder_um", "um"), ("true_um", "um"), ("error_um", "um"))},
    "spindle_speed_rpm": "rpm", "spindle_voltage_v": "V",
    "main_force_n": "N", "thrust_force_n": "N", "feed_force_n": "N", "run": "index",
}


def test_the_schema_lists_every_column_with_its_unit():
    assert {c: u for c, (u, _) in TRACE_COLUMNS.items()} == EXPECTED_UNITS
    for name, (unit, text) in {**TRACE_COLUMNS, **PHYSICS_COLUMNS}.items():
        assert len(text) > 10, name
        if unit not in ("1", "code", "flag", "index"):  # a physical unit: the name's suffix
            assert name.endswith("_" + unit.lower()), (name, unit)


def test_docs_data_md_holds_the_schema_tables():
    """docs/data.md's tables are the schema constants' (``python tools/regenerate_docs.py
    --render`` writes them)."""
    text = (ROOT / "docs" / "data.md").read_text()
    for tag, schema in (("trace_columns", TRACE_COLUMNS), ("physics_columns", PHYSICS_COLUMNS)):
        m = re.search(rf"<!-- {tag}:begin -->\n<!-- written by [^\n]*-->\n(.*?)\n"
                      rf"<!-- {tag}:end -->", text, re.S)
        assert m, tag
        assert m.group(1) == trace.schema_markdown(schema)


@pytest.fixture(scope="module")
def step_run():
    """A PI run on the step (100 um reached near 0.25 s, so the command changes)."""
    from microlathe_sim.experiments.closed_loop import run_trajectory

    return run_trajectory("step", "pi", duration_s=0.35).result


def _expected(result) -> dict:
    x = result.axes["x"]
    return {"time_s": result.time_s, "x_reference_um": x.reference_um, "x_command": x.command,
            "x_mode": x.mode, "x_move_um": x.move_um, "x_encoder_um": x.measured_um,
            "x_true_um": x.true_um, "x_error_um": x.reference_um - x.true_um,
            "spindle_speed_rpm": result.spindle_speed_rad_s * 60 / (2 * np.pi)}


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_a_trace_reads_back_as_the_runs_arrays(tmp_path, step_run, suffix):
    """Parquet keeps the float64 bits; the CSV's repr text reads back as the same doubles
    (pandas 3 reads them exactly by default): equality, not a tolerance, in both."""
    path = trace.write_trace(tmp_path / f"t{suffix}", trace.trace_columns(step_run),
                             {"settings": {"guide.friction": 0.25}})
    if suffix == ".parquet":
        df = pd.read_parquet(path)
    else:
        df = pd.read_csv(path, comment="#")
    assert list(df.columns) == [c for c in TRACE_COLUMNS if c not in trace.OPTIONAL]
    for name, want in _expected(step_run).items():
        assert np.array_equal(df[name].to_numpy(), want), name
    assert np.ptp(df["x_command"]) > 0 and np.ptp(df["x_encoder_um"]) > 0  # not all zeros
    assert np.array_equal(df["x_clamp_released"], step_run.axes["x"].mode == 2)
    meta = trace.read_meta(path)
    assert meta["settings"] == {"guide.friction": 0.25}
    assert set(meta["versions"]) == {"microlathe_sim", "mujoco", "numpy"}
    assert meta["units"]["x_encoder_um"] == "um"


def test_a_csv_trace_keeps_its_metadata_in_a_comment_line(tmp_path, step_run):
    path = trace.write_trace(tmp_path / "t.csv", trace.trace_columns(step_run), {"a": 1})
    first = path.read_text().splitlines()[0]
    assert first.startswith("# microlathe: ")
    assert json.loads(first.removeprefix("# microlathe: "))["a"] == 1


def test_the_parquet_columns_carry_their_units(tmp_path, step_run):
    path = trace.write_trace(tmp_path / "t.parquet", trace.trace_columns(step_run), {})
    schema = pq.read_schema(path)
    for name in schema.names:
        assert schema.field(name).metadata[b"unit"].decode() == TRACE_COLUMNS[name][0]


def test_the_cutting_forces_are_the_ones_in_effect_at_each_sample():
    """The process sets a force for the chunk after it: at a sample, the last one set at or
    before it; none set yet: 0."""
    forces = {"time_s": np.array([0.001, 0.004, 0.006]),
              "main_force_n": np.array([1.0, 2.0, 3.0]),
              "thrust_force_n": np.array([4.0, 5.0, 6.0]),
              "feed_force_n": np.array([7.0, 8.0, 9.0])}
    got = trace._at_samples(np.array([0.0, 0.004, 0.005, 0.01]), forces)
    assert got["main_force_n"].tolist() == [0.0, 2.0, 2.0, 3.0]
    assert got["feed_force_n"].tolist() == [0.0, 8.0, 8.0, 9.0]


def test_feed_writes_its_trace_and_settings(tmp_path):
    """The command's file: the same arrays as the API's run of the same settings (the
    simulation is deterministic), the --set values and options in the metadata."""
    from microlathe_sim.experiments.open_loop import feed
    from microlathe_sim.settings import Settings

    out = tmp_path / "feed.parquet"
    microlathe("feed", "--duration", "0.05", "--set", "guide.friction=0.25", "--trace", out)
    settings = Settings.parse(["guide.friction=0.25"])
    machine = settings.load_machine()
    _, result = feed(machine, settings.run_config(machine, 0.05), "x")
    df = pd.read_parquet(out)
    assert np.array_equal(df["x_true_um"], result.axes["x"].true_um)
    meta = trace.read_meta(out)
    assert meta["command"] == "feed" and meta["settings"] == {"guide.friction": 0.25}
    assert meta["options"]["duration"] == 0.05


def test_a_physics_trace_covers_its_window(tmp_path):
    out = tmp_path / "p.csv"
    microlathe("feed", "--duration", "0.03", "--trace-physics", out, "--trace-window",
               "0.01:0.02")
    df = pd.read_csv(out, comment="#")
    assert list(df.columns) == list(PHYSICS_COLUMNS)
    run = trace.read_meta(out)["run"]
    dt, strides = run["timestep_s"], np.array(run["phase_strides"])
    # one row per physics step of the 10 ms window (the bounds within a step), each step the
    # timestep times its phase's stride
    t = df["time_s"].to_numpy()
    np.testing.assert_allclose(np.diff(t), dt * strides[df["phase"].to_numpy()[1:]], rtol=1e-6)
    assert 0.01 <= t.min() < 0.01 + 2 * dt and 0.02 - 2 * dt < t.max() <= 0.02 + dt
    # at full stroke the drive steps every other cycle (a fine move fits between): the step
    # releases the clamp
    assert set(df["x_clamp_engaged"]) == {0, 1}


@pytest.mark.parametrize("args, needle", [
    (["feed", "--trace", "out.txt"], "--trace out.txt: unknown format '.txt'"),
    (["hold", "--trace-physics", "p"], "--trace-physics p: unknown format '(none)'"),
    (["feed", "--trace-window", "0.1:0.5"], "longer than 0.2 s"),
    (["feed", "--duration", "0.05", "--trace-physics", "p.csv", "--trace-window", "0.2:0.21"],
     "after the run's end"),
])
def test_a_bad_trace_option_is_one_line_before_any_work(tmp_path, monkeypatch, args, needle):
    monkeypatch.chdir(tmp_path)
    out = microlathe(*args, check=False)
    assert out.returncode == 2 and needle in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_drive_curve_traces_its_ladder(tmp_path):
    out = tmp_path / "d.parquet"
    res = json.loads(microlathe("drive-curve", "--trace", out, "--json").stdout)
    df = pd.read_parquet(out)
    runs = trace.read_meta(out)["runs"]
    assert [r["commanded_move_um"] for r in runs] == res["commanded_move_um"]
    assert sorted(set(df["run"])) == list(range(len(runs)))
    assert (df.groupby("run")["time_s"].min() == 0).all()  # each run from its own start


@pytest.mark.slow
def test_compare_writes_one_trace_per_run(tmp_path):
    out = tmp_path / "cmp"
    # the fast preset: a trace equals its run's figures whatever the physics
    microlathe("compare", "--controllers", "pi", "--periods", "1", "--out", out, "--trace",
               "csv", "--no-progress", "--workers", "1", "--set", "sim.preset=fast")
    files = sorted(p.name for p in (out / "traces").iterdir())
    assert files == ["circle_pi.csv", "linear_pi.csv", "sine_pi.csv", "step_pi.csv"]
    summary = json.loads((out / "compare.json").read_text())
    df = pd.read_csv(out / "traces" / "step_pi.csv", comment="#")
    # the run's own figure recovered from its trace: the step's max |error| after 0.1 s
    err = df.loc[df["time_s"] >= 0.1, "x_error_um"].abs().max()
    fig = summary["runs"]["step"]["pi"]["axes"]["x"]
    assert any(np.isclose(err, v, rtol=0, atol=1e-12) for v in fig.values()
               if isinstance(v, float))


@pytest.mark.parametrize("command", ["feed", "hold", "run", "machine", "drive-curve",
                                     "reproduce", "compare"])
def test_every_simulating_command_takes_trace(command):
    from microlathe_sim.cli import build_parser

    sub = build_parser()._subparsers._group_actions[0].choices[command]
    options = {o for a in sub._actions for o in a.option_strings}
    assert "--trace" in options
    assert ("--trace-physics" in options) == (command in ("feed", "hold", "run", "machine"))
