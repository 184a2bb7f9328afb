"""``microlathe fit``: parameters recovered from simulated logs inside their intervals, a
parameter the logs do not excite reported "not identified", FIT.md's validation equal to a
re-run of the fitted machine, and bad input refused."""

from __future__ import annotations

import json
import re
import tomllib

import numpy as np
import pytest
from helpers import microlathe

from microlathe_sim.errors import MicrolatheError
from microlathe_sim.experiments.parallel import TaskPool
from microlathe_sim.fit.excitation import excitation_report, latency_from_split
from microlathe_sim.fit.replay import (
    Replay,
    nominal_values,
    rollout,
    rollout_many,
    write_csv,
)
from microlathe_sim.fit.synthetic import excitation_commands, simulate_log
from microlathe_sim.fit.workflow import fit_logs

TRUTH = {"drive.command_gain_um": 1.415, "drive.command_latency_s": 1.65e-3,
         "guide.friction": 0.25}  # the model: 1.32 um per unit, 1.35 ms, 0.2
TICKS = 61  # 0.3 s of 5 ms ticks: a rollout costs about 0.4 s


def _log(tmp_path, name, seed, *, settings=None, **kw):
    path = tmp_path / name
    write_csv(simulate_log({**TRUTH, **(settings or {})},
                           {"x": excitation_commands(TICKS, seed, **kw)},
                           noise_um=0.01, seed=50 + seed), path)
    return str(path)


STEPPING = {"sim.timestep_s": 1e-5}
"""The fit tests' machine: the shipped friction law stepped at 10 us in every phase (500
physics steps a drive cycle, the default's 1250; stable: the clamping stages' modes with their
elements engaged, sqrt((k_PZT + k_elements) / m), are 15.2 kHz (x, 2.4 g) and 17.6 kHz (z,
1.8 g), omega dt 0.96 and 1.11 against the explicit limit 2). The
logs are made and fitted on it alike, so what is tested, the fit and its intervals, is the
same: on the coarse preset (5 us) every truth was inside every seed's interval too, each
interval 4-6 % wide as here."""


def test_the_latency_split_inverts_the_push_phase():
    """A move whose push ends exactly at the next sample is all seen there (fraction 1 at
    1.25 ms), one that starts there is not (0 at 2.5 ms); half way, half (the 1.25 ms ramp)."""
    assert latency_from_split(1.0) == pytest.approx(1.25e-3)
    assert latency_from_split(0.0) == pytest.approx(2.5e-3)
    assert latency_from_split(0.5) == pytest.approx(1.875e-3)


def test_without_small_moves_or_reversals_presliding_is_not_identified():
    """Steps all one way: no fine move, no reversal; pre-sliding is refused as unexcited,
    the gain (steps below the full step) is identified."""
    u = excitation_commands(TICKS, 4, kinds=("steps",), reversals=False)
    assert np.all(u >= 0)
    r = Replay("steps", 0.005, {"x": np.cumsum(u)}, {"x": u}, {})
    ex = excitation_report([r], ["guide.presliding_um", "drive.command_gain_um"],
                           nominal_values())
    assert ex["total"]["fine"] == 0 and ex["total"]["reversals"] == 0
    assert "guide.presliding_um" in ex["not_identified"]
    assert ex["identified"] == ["drive.command_gain_um"]


def test_batched_rollouts_give_the_arrays_of_single_rollouts():
    """The fit's rollouts run a few to a worker call, stepped together on one
    ``mujoco.batch.Batch``: each candidate's positions equal, bit for bit, its rollout made
    alone (the oracle: the single servo loop); the candidates differ (their arrays do), a
    rigid-contact candidate (another model size) runs in its own batch, and a candidate the
    machine refuses is that job's error while the others finish."""
    u = excitation_commands(21, 3)  # 0.1 s: every phase, fine moves and steps
    replay = Replay("short", 0.005, {"x": np.zeros(21)}, {"x": u}, {})
    fast = {"sim.timestep_s": 1e-5}
    candidates = [{**fast}, {**fast, "drive.command_gain_um": 1.5},
                  {**fast, "guide.friction": 0.3, "drive.command_latency_s": 1.1e-3},
                  {**fast, "guide.presliding_um": 0.0},
                  {**fast, "guide.friction": -1.0}]
    got = rollout_many([(None, c, replay) for c in candidates])
    assert isinstance(got[-1], MicrolatheError) and "guide.friction" in str(got[-1])
    for c, g in zip(candidates[:-1], got[:-1], strict=True):
        np.testing.assert_array_equal(g["x"], rollout(None, c, replay)["x"])
    assert not np.array_equal(got[0]["x"], got[1]["x"])  # the gain really moved the slide
    assert abs(got[0]["x"][-1]) > 0.5  # and it moved (um): fine moves and full steps


def test_a_log_with_references_replays_its_controller_on_them():
    """A closed-loop log without commands is replayed through the controller its metadata
    names, on its references: the rollout is the closed-loop run itself (the oracle: the
    servo loop run directly with that controller and reference, true position from 0), and
    the controller really acts (the slide reaches the 2 um step)."""
    from microlathe_sim import Machine, MachineParams, RunConfig, ServoLoop
    from microlathe_sim.experiments.closed_loop import make_controller

    n = 41  # 0.2 s of 5 ms ticks
    ref = np.full(n, 2.0)
    replay = Replay("closed", 0.005, {"x": np.zeros(n)}, {}, {"x": ref}, controller="pi")
    got = rollout(None, dict(STEPPING), replay)["x"]
    machine = Machine.load(params=MachineParams(timestep_s=1e-5))
    cfg = RunConfig(duration_s=replay.duration_s, encoder_noise_um=0.0)
    direct = ServoLoop(machine, cfg).run({"x": make_controller("pi", machine, cfg, axis="x")},
                                         {"x": ref}).axes["x"].true_um
    np.testing.assert_array_equal(got, direct - direct[0])
    assert got[-1] == pytest.approx(2.0, abs=0.3)  # a 2 um step, within a few counts


def test_a_rollout_rounds_the_latency_to_whole_timesteps_and_keeps_the_logs_period():
    """The servo loop takes the command latency in whole timesteps, so a candidate between two
    is the nearer one (1.1012 ms runs as 1.10 ms, which differs from the model's 1.35 ms);
    and a log at 10 ms (two drive cycles a tick) is replayed at its own period: the same
    commands move the slide about twice as far as at 5 ms."""
    u = np.r_[0.0, np.full(20, 1.0)]  # full-step commands
    replay = Replay("r", 0.005, {"x": np.zeros(u.size)}, {"x": u}, {})

    def run(latency_s, rep=replay):
        return rollout(None, {**STEPPING, "drive.command_latency_s": latency_s}, rep)["x"]

    between, whole = run(1.1012e-3), run(1.10e-3)
    np.testing.assert_array_equal(between, whole)
    assert not np.array_equal(whole, run(1.35e-3))  # the latency shifts the record
    slow = Replay("r10", 0.010, {"x": np.zeros(u.size)}, {"x": u}, {})
    ratio = run(1.10e-3, slow)[-1] / whole[-1]
    assert ratio == pytest.approx(2.0, rel=0.1)  # 2 cycles a tick; the first differs a bit


@pytest.mark.slow
def test_recovery_truth_inside_the_intervals(tmp_path):
    """Three noise seeds (each its own command sequences and 10 nm noise): the truth inside the
    reported 95 % interval in at least 2 of 3 for every identified parameter, and pre-sliding
    "not identified" from a log with neither small moves nor reversals."""
    inside = {n: 0 for n in TRUTH}
    with TaskPool(2) as pool:
        for seed in (1, 2, 3):
            # two logs a seed: one 0.3 s log alone left 2 of 3 seeds in a local minimum
            logs = [_log(tmp_path, f"s{seed}.csv", seed, settings=STEPPING),
                    _log(tmp_path, f"t{seed}.csv", seed + 10, settings=STEPPING)]
            # validate on a log of the fit: two rollouts, not the leave-one-log-out refits
            # (a fifth of the time) that the intervals tested here do not use
            summary, _ = fit_logs(logs, dict.fromkeys(TRUTH), pool=pool, max_evaluations=12,
                                  seed=seed, settings=STEPPING, validate=logs[1:])
            assert set(summary["params"]) == set(TRUTH), summary["not_identified"]
            for n, truth in TRUTH.items():
                lo, hi = summary["params"][n]["interval_95"]
                inside[n] += lo <= truth <= hi
                # an interval that says nothing would contain anything: at most 10 % wide
                assert hi - lo < 0.1 * truth, (n, lo, hi)
        steps = _log(tmp_path, "steps.csv", 4, kinds=("steps",), reversals=False)
        summary, _ = fit_logs([steps], {"guide.presliding_um": None}, pool=pool)
    assert all(v >= 2 for v in inside.values()), inside
    assert "guide.presliding_um" in summary["not_identified"]
    assert summary["params"] == {}


def _fit_md_row(text: str) -> list[float]:
    row = next(line for line in text.splitlines() if line.startswith("| validate.csv |"))
    return [float(c) for c in row.strip("|").split("|")[2:]]


@pytest.mark.slow
def test_fit_md_validation_is_a_rerun_of_the_fitted_machine(tmp_path):
    """The 'after' columns of FIT.md's validation equal the fitted.toml machine re-run on the
    validation log, its metrics computed here from their definitions."""
    # 10 us steps, on the logs and held fixed in the fit (--set): the validation's
    # agreement with a re-run does not depend on the timestep
    fit = _log(tmp_path, "fit.csv", 5, settings=STEPPING)
    val = _log(tmp_path, "validate.csv", 6, settings=STEPPING)
    out = tmp_path / "out"
    r = microlathe("fit", fit, "--params", "drive.command_gain_um", "--validate", val,
                   "--out", str(out), "--workers", "2", "--no-progress",
                   "--set", "sim.timestep_s=1e-5", check=False)
    assert r.returncode == 0, r.stderr
    assert {p.name for p in out.iterdir()} == {"fitted.toml", "FIT.md", "fit.json", "fit.png"}
    fitted = tomllib.loads((out / "fitted.toml").read_text())
    assert set(fitted) == {"drive.command_gain_um"}
    replay = Replay.of(__import__("microlathe_sim.fit.replay", fromlist=["read_log"])
                       .read_log(val), "validate.csv")
    y = replay.measured_um["x"]
    s = rollout(None, {**fitted, **STEPPING}, replay)["x"]
    err = s - y
    fit_pct = 100 * (1 - np.sqrt(np.sum(err ** 2)) / np.sqrt(np.sum((y - y.mean()) ** 2)))
    row = _fit_md_row((out / "FIT.md").read_text())
    # FIT.md prints 4 significant digits: agreement to that rounding
    assert row[1] == pytest.approx(fit_pct, rel=1e-3)
    assert row[3] == pytest.approx(np.max(np.abs(err)), rel=1e-3)
    data = json.loads((out / "fit.json").read_text())
    assert data["validation"]["rows"][0]["after"]["nrmse_fit_pct"] == pytest.approx(fit_pct,
                                                                                   rel=1e-9)
    assert data["provenance"]["logs"][0]["sha256"]
    assert data["settings"] == STEPPING
    assert "`sim.timestep_s` = 1e-05" in (out / "FIT.md").read_text()


@pytest.mark.parametrize("params, message", [
    ("guide.frction", "unknown parameter 'guide.frction'"),
    ("guide.friction=5", "guide.friction must be <= 2"),
    ("pi.kp", "pi.kp is not seen in an encoder log"),
    ("guide.friction --set guide.friction=0.3", "--set guide.friction: it is fitted"),
    ("guide.friction --set sim.preset=quick", "sim.preset"),
])
def test_bad_parameters_are_one_line_exit_2(tmp_path, params, message):
    log = tmp_path / "l.csv"
    log.write_text("time_s,x_command,x_encoder_um\n0,1,0\n0.005,0,1\n0.01,0,2\n")
    params, *more = params.split(" ")
    r = microlathe("fit", str(log), "--params", params, *more, "--out", str(tmp_path / "o"),
                   check=False)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_a_fit_that_does_not_converge_exits_3_with_its_report(tmp_path):
    """One evaluation for the joint refinement cannot converge: exit 3, FIT.md says so."""
    fit = _log(tmp_path, "fit.csv", 7, settings=STEPPING)  # the exit code, whatever the physics
    out = tmp_path / "out"
    r = microlathe("fit", fit, "--params", "drive.command_gain_um", "--max-evaluations", "1",
                   "--out", str(out), "--workers", "1", "--no-progress",
                   "--set", "sim.timestep_s=1e-5", check=False)
    assert r.returncode == 3, r.stderr
    assert "did not converge" in r.stderr
    assert re.search(r"did NOT converge", (out / "FIT.md").read_text())
    assert json.loads((out / "fit.json").read_text())["converged"] is False
