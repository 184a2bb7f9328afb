"""Sensitivity studies: specs, a tiny study end to end, resume, failures, Dask equal to local."""

import csv
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import CHECKOUT, cli_command, cli_env, microlathe, strict_loads

from microlathe_sim import MicrolatheError
from microlathe_sim.study import columns, parse_spec, run_study, sample_matrix

MINIMAL = """\
method = "morris"      # "morris" and "sobol" via SALib; also "oat" (one at a time) and "grid"
samples = 4            # Morris trajectories r (num_levels 4); Sobol base samples N (a power of 2)
seed = 11
trajectory = "step"
controller = "rm"
duration_s = 0.3
metrics = ["max_abs_error_um"]
[parameters]
"guide.friction" = [0.15, 0.35]
"rm.omega_n" = [200.0, 320.0]
"""


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_minimal_spec_parses_and_samples_as_salib_does():
    spec = parse_spec(MINIMAL)
    rows = sample_matrix(spec)
    assert len(rows) == 4 * (2 + 1)  # Morris: r (D + 1)
    assert all(0.15 <= r["guide.friction"] <= 0.35 and 200 <= r["rm.omega_n"] <= 320
               for r in rows)
    assert sample_matrix(parse_spec(MINIMAL)) == rows  # seeded: the same matrix again
    sobol = parse_spec(MINIMAL.replace('"morris"', '"sobol"'))
    assert len(sample_matrix(sobol)) == 4 * (2 * 2 + 2)  # N (2D + 2)


@pytest.mark.parametrize("edit, needle", [
    (('"rm.omega_n" = [200.0, 320.0]', '"rm.wn" = [200.0, 320.0]'), ":10: rm.wn: unknown"),
    (('"guide.friction" = [0.15, 0.35]', '"guide.friction" = [0.0, 0.35]'),
     ":9: guide.friction: bound 0 is outside physical sense"),
    (('"rm.omega_n" = [200.0, 320.0]', '"slide.mass_kg" = [-0.01, 0.02]'),
     ":10: slide.mass_kg: bound -0.01"),
    (('"rm.omega_n" = [200.0, 320.0]', '"rm.omega_n" = [320.0, 200.0]'), ":10: rm.omega_n: low"),
    (('samples = 4 ', 'samples = 0 '), ":2: samples"),
    (('"morris"      #', '"sobol"      #'), None),  # valid: 4 is a power of 2
    (('samples = 4 ', 'samples = 6 '), None),
    (('["max_abs_error_um"]', '["max_error"]'), ":7: metrics: unknown metric 'max_error'"),
    (('duration_s = 0.3', 'duration_s = -1'), ":6: duration_s"),
    (('[parameters]', '[parameters'), "malformed TOML"),
    (('trajectory = "step"', 'trajectory = "square"'), ":4: trajectory"),
    # bounded work: too many samples (Morris r (k + 1) = 3e12), a huge grid (1e10), an
    # endless sample, an infinite bound: refused at once, before any sampling
    (('samples = 4 ', 'samples = 1000000000000 '), ":2: samples: the spec asks for 3,000,"),
    (('"morris"      #', '"grid"      #'), None),
    (('duration_s = 0.3', 'duration_s = 1e12'), ":6: duration_s: must be at most 600"),
    (('"rm.omega_n" = [200.0, 320.0]', '"rm.omega_n" = [200.0, inf]'),
     ":10: rm.omega_n: bound inf is outside physical sense"),
])
def test_bad_specs_are_refused_naming_the_line(edit, needle):
    text = MINIMAL.replace(*edit)
    if needle is None:
        parse_spec(text, "s.toml")
        if "samples = 6" in text:
            with pytest.raises(MicrolatheError, match="power of 2"):
                parse_spec(text.replace('"morris"      #', '"sobol"      #'), "s.toml")
        return
    with pytest.raises(MicrolatheError) as info:
        parse_spec(text, "s.toml")
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_a_huge_grid_is_refused_at_once():
    """100000 levels of each of two parameters: 1e10 samples, refused from the count alone
    (building the grid first would hang)."""
    text = MINIMAL.replace('"morris"      #', '"grid"      #').replace("samples = 4 ",
                                                                       "samples = 100000 ")
    with pytest.raises(MicrolatheError, match=r":2: samples: the spec asks for 10,000,000,000"):
        parse_spec(text, "s.toml")


def test_bad_spec_from_the_command_line(tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text(MINIMAL.replace('"rm.omega_n"', '"rm.omega"'))
    out = microlathe("study", str(spec), "--out", str(tmp_path / "o"), check=False)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    line = out.stderr.strip()
    assert "bad.toml:10" in line and "rm.omega" in line and "\n" not in line
    assert not (tmp_path / "o" / "results.csv").exists()  # refused before anything ran


@pytest.mark.slow
def test_tiny_study_end_to_end(tmp_path):
    spec = tmp_path / "tiny.toml"
    spec.write_text(MINIMAL.replace("duration_s = 0.3", "duration_s = 0.2").replace(
        '["max_abs_error_um"]', '["rms_error_um", "oscillation_pp_um"]').replace(
        'trajectory = "step"', 'trajectory = "sine"'))
    out_dir = tmp_path / "out"
    proc = microlathe("study", str(spec), "--out", str(out_dir), "--workers", "2")
    rows = _rows(out_dir / "results.csv")
    assert sorted(int(r["sample"]) for r in rows) == list(range(12))
    assert list(rows[0]) == ["sample", "guide.friction", "rm.omega_n", "rms_error_um",
                             "oscillation_pp_um", "status", "error", "wall_s"]
    assert all(r["status"] == "ok" for r in rows)
    indices = _rows(out_dir / "indices.csv")
    assert list(indices[0]) == ["parameter", "metric", "mu_star", "sigma", "mu", "mu_star_conf"]
    assert {(r["parameter"], r["metric"]) for r in indices} == {
        (p, m) for p in ("guide.friction", "rm.omega_n")
        for m in ("rms_error_um", "oscillation_pp_um")}
    assert (out_dir / "indices.png").read_bytes()[:4] == b"\x89PNG"
    summary = strict_loads((out_dir / "summary.json").read_text())
    assert summary["samples_ok"] == 12 and summary["samples_failed"] == 0
    assert "mu_star" in proc.stdout and "12 ok, 0 failed" in proc.stdout
    # mu* recomputed by hand from results.csv: each Morris trajectory changes one parameter
    # per row; the elementary effect is the change of the metric over the change of that
    # parameter in units of its range; mu* is the mean of |EE| over the trajectories
    mu = {(r["parameter"], r["metric"]): float(r["mu_star"]) for r in indices}
    bounds = {"guide.friction": (0.15, 0.35), "rm.omega_n": (200.0, 320.0)}
    by_sample = sorted(rows, key=lambda r: int(r["sample"]))
    for metric in ("rms_error_um", "oscillation_pp_um"):
        effects = {n: [] for n in bounds}
        for t in range(0, len(by_sample), 3):  # D + 1 = 3 rows per trajectory
            traj = by_sample[t:t + 3]
            for a, b in zip(traj[:-1], traj[1:], strict=True):
                changed = [n for n in bounds if float(a[n]) != float(b[n])]
                assert len(changed) == 1
                n = changed[0]
                lo, hi = bounds[n]
                dx = (float(b[n]) - float(a[n])) / (hi - lo)
                effects[n].append((float(b[metric]) - float(a[metric])) / dx)
        for n in bounds:
            assert mu[(n, metric)] == pytest.approx(np.mean(np.abs(effects[n])), rel=1e-9)
    # and wn matters for the RM's tracking: its effect is not zero
    assert mu[("rm.omega_n", "rms_error_um")] > 1e-3


# 24 samples of 0.5 s: long enough to be interrupted after the fourth row, short enough that
# the suite stays quick. The study's mechanics, not the physics, are under test here, so the
# samples run the shipped friction law at 10 us (500 physics steps a cycle; cheaper than rigid
# contacts at 10 us, whose friction rows cost the solver: 24 samples in 4.0 s against 6.1 s).
SLOW = MINIMAL.replace("samples = 4 ", "samples = 8 ").replace("duration_s = 0.3",
                                                                 "duration_s = 0.5") + """\
[settings]
"sim.timestep_s" = 1e-5
"""


def _start_slow_study(tmp_path, *, workers, rows):
    """Start the SLOW study in its own session and wait until ``rows`` lines (the header
    included) are in results.csv. Returns (spec, out_dir, results, process)."""
    spec = tmp_path / "slow.toml"
    spec.write_text(SLOW)
    out_dir = tmp_path / "out"
    results = out_dir / "results.csv"
    cmd = cli_command("study", spec, "--out", out_dir, "--workers", workers, "--no-progress")
    # a shell running us in the background may have set SIGINT to "ignored", which children
    # inherit (and Python then keeps): give the study the default Ctrl-C, as in a terminal
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, env=cli_env(),
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120
    while time.time() < deadline:
        if results.exists() and len(results.read_text().splitlines()) >= rows:
            break
        time.sleep(0.05)
    return spec, out_dir, results, proc


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
@pytest.mark.slow
@pytest.mark.cli
def test_an_interrupted_study_resumes_without_repeating_or_losing_samples(tmp_path, sig):
    spec, out_dir, results, proc = _start_slow_study(tmp_path, workers=2, rows=5)
    os.killpg(proc.pid, sig)
    _, err = proc.communicate(timeout=60)
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and "--resume" in err
    before = {r["sample"]: r for r in _rows(results)}
    assert 4 <= len(before) < 24
    out = microlathe("study", str(spec), "--out", str(out_dir), "--resume", "--workers", "2")
    after = _rows(results)
    samples = [int(r["sample"]) for r in after]
    assert sorted(samples) == list(range(24))  # every sample, each exactly once
    for r in after:  # the rows from before were kept as they were, not run again
        if r["sample"] in before:
            assert r == before[r["sample"]]
    assert f"{24 - len(before)} run now" in out.stdout
    # without --resume the finished study is not overwritten
    again = microlathe("study", str(spec), "--out", str(out_dir), check=False)
    assert again.returncode == 2 and "--resume" in again.stderr


@pytest.mark.slow
def test_failed_samples_are_recorded_and_the_study_goes_on(tmp_path, monkeypatch):
    spec = parse_spec(MINIMAL.replace('"morris"', '"grid"').replace("samples = 4 ", "samples = 2 ")
                      .replace('"rm.omega_n" = [200.0, 320.0]',
                               '"pzt.stiffness_n_per_m" = [1e7, 1e8]')
                      .replace("duration_s = 0.3", "duration_s = 0.05")
                      + '[settings]\n"guide.presliding_um" = 0.0\n"sim.timestep_s" = 1.25e-5\n',
                      "fail.toml")
    monkeypatch.setenv("MICROLATHE_STUDY_CRASH_SAMPLE", "0")  # sample 0's worker dies
    summary = run_study(spec, tmp_path / "o", workers=2, progress=False)
    rows = {int(r["sample"]): r for r in _rows(tmp_path / "o" / "results.csv")}
    assert sorted(rows) == [0, 1, 2, 3]
    assert rows[0]["status"] == "failed" and "worker died" in rows[0]["error"]
    # 1e8 N/m at dt = 12.5 us (rigid contacts): omega dt = 3, beyond the explicit stability
    # limit 2 of the PZT mode on the 1.8 g clamping stage (1e7 N/m: 0.93, stable)
    stiff = [i for i in (1, 3) if float(rows[i]["pzt.stiffness_n_per_m"]) == 1e8]
    assert stiff and all(rows[i]["status"] == "failed" and "diverged" in rows[i]["error"]
                         for i in stiff)
    assert rows[2]["status"] == "ok"
    assert summary["samples_failed"] == 3 and summary["samples_ok"] == 1
    assert list(rows[2]) == columns(spec)
    # with one sample of four, the grid's effects are unknown: null in strict JSON, no NaN
    saved = strict_loads((tmp_path / "o" / "summary.json").read_text())
    effects = [i["main_effect_range"] for i in saved["indices"]]
    assert effects and all(e is None for e in effects)


@pytest.mark.slow
def test_dask_cluster_gives_the_same_numbers_as_the_local_pool(tmp_path):
    distributed = pytest.importorskip("distributed")
    text = MINIMAL.replace("duration_s = 0.3", "duration_s = 0.1").replace(
        '["max_abs_error_um"]', '["rms_error_um"]')
    spec = parse_spec(text, "dask.toml")
    local = run_study(spec, tmp_path / "local", workers=2, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                                  dashboard_address=None, processes=True) as cluster:
        remote = run_study(spec, tmp_path / "dask", scheduler=cluster.scheduler_address,
                           progress=False)
    assert remote["executor"].startswith("dask tcp://127.0.0.1")
    a = {r["sample"]: r for r in _rows(tmp_path / "local" / "results.csv")}
    b = {r["sample"]: r for r in _rows(tmp_path / "dask" / "results.csv")}
    assert set(a) == set(b) == {str(i) for i in range(12)}
    for k in a:
        assert a[k]["rms_error_um"] == b[k]["rms_error_um"]  # bit for bit
        assert a[k]["guide.friction"] == b[k]["guide.friction"]
    np.testing.assert_array_equal([i["mu_star"] for i in local["indices"]],
                                  [i["mu_star"] for i in remote["indices"]])


def test_example_specs_parse():
    for path in sorted(Path(__file__).resolve().parents[1].joinpath("studies").glob("*.toml")):
        spec = parse_spec(path.read_text(), str(path))
        assert sample_matrix(spec)


@pytest.mark.slow
@pytest.mark.cli
def test_two_studies_on_one_folder_cannot_interleave(tmp_path):
    """While a study runs, a second study or a resume on the same --out is refused with one
    line naming the running one's process id; once it has ended, the folder is free again."""
    spec, out_dir, results, first = _start_slow_study(tmp_path, workers=1, rows=2)
    try:
        for extra in ([], ["--resume"]):
            second = microlathe("study", str(spec), "--out", str(out_dir), "--no-progress",
                                *extra, check=False, timeout=60)
            assert second.returncode == 2, second.stderr
            line = second.stderr.strip()
            assert "\n" not in line and f"process {first.pid}" in line and "in use" in line
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.communicate(timeout=60)
    # the killed study's lock died with it: a resume now runs and finishes the study
    done = microlathe("study", str(spec), "--out", str(out_dir), "--resume", "--workers", "2",
                      "--no-progress")
    assert sorted(int(r["sample"]) for r in _rows(results)) == list(range(24))
    assert "0 failed" in done.stdout


@pytest.mark.slow
def test_a_refused_study_leaves_the_folder_as_it_was_and_a_header_alone_does_not_block(tmp_path):
    """A --resume refused for a results.csv of another spec writes no spec.toml; a results.csv
    holding only a header (a study that failed before its first sample, e.g. an unreachable
    scheduler) does not block a plain run."""
    spec = tmp_path / "s.toml"
    spec.write_text(MINIMAL.replace("duration_s = 0.3", "duration_s = 0.02").replace(
        "samples = 4 ", "samples = 1 ") + '[settings]\n"guide.presliding_um" = 0.0\n')
    out_dir = tmp_path / "o"
    out_dir.mkdir()
    (out_dir / "results.csv").write_text("sample,status,something_else\n0,ok,1\n")
    refused = microlathe("study", str(spec), "--out", str(out_dir), "--resume", check=False)
    assert refused.returncode == 2 and "Traceback" not in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1
    assert not (out_dir / "spec.toml").exists()
    # a header alone
    parsed = parse_spec(spec.read_text(), str(spec))
    (out_dir / "results.csv").write_text(",".join(columns(parsed)) + "\n")
    ok = microlathe("study", str(spec), "--out", str(out_dir), "--workers", "1", "--no-progress")
    assert ok.returncode == 0
    assert len(_rows(out_dir / "results.csv")) == len(sample_matrix(parsed))
    # an unreachable scheduler is found before the folder is touched: nothing is created
    fresh = tmp_path / "never"
    gone = microlathe("study", str(spec), "--out", str(fresh), "--scheduler",
                      "tcp://127.0.0.1:1", check=False, timeout=60)
    assert gone.returncode == 2 and "cannot connect" in gone.stderr
    assert len(gone.stderr.strip().splitlines()) == 1 and not fresh.exists()


@pytest.mark.parametrize("delay_s", [0.05, 0.2, 1.0, 2.5])
@pytest.mark.slow
@pytest.mark.cli
def test_ctrl_c_while_a_study_starts_prints_one_line(tmp_path, delay_s):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it) while the command is
    still importing, while the workers are starting and once samples run: one line, exit 130,
    no traceback from the main process or any worker. The delays span those moments on this
    machine (imports ~1.3 s, workers' start-up ~1-2 s more), counted from the moment the
    interpreter's own start-up is done: a Ctrl-C inside ``site`` (a slow ``.pth`` file on a CI
    machine) is Python's fatal error, before any program code runs."""
    cmd = cli_command("study", CHECKOUT / "studies" / "minimal.toml", "--out", tmp_path / "s",
                      "--no-progress")
    started = tmp_path / "started"
    env = cli_env()
    env["PYTHONPATH"] = os.pathsep.join((str(CHECKOUT / "tests" / "data" / "started_marker"),
                                         env["PYTHONPATH"]))
    env["MICROLATHE_TEST_STARTED"] = str(started)
    # the default Ctrl-C, as in a terminal (a background shell's "ignored" is inherited)
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env=env, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    while not started.exists() and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    assert started.exists(), "the interpreter never finished its start-up"
    time.sleep(delay_s)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("microlathe study: interrupted"), err


@pytest.mark.slow
def test_a_study_whose_every_sample_fails_exits_non_zero(tmp_path):
    """Every sample diverges (0.9e8-1e8 N/m PZT at 25 us: omega dt 5.6-5.9, beyond the explicit
    limit 2): exit code 3, one line naming the first error, results.csv and summary.json kept."""
    spec = tmp_path / "bad.toml"
    spec.write_text(MINIMAL.replace('"morris"', '"grid"').replace("samples = 4 ", "samples = 2 ")
                    .replace('"rm.omega_n" = [200.0, 320.0]',
                             '"pzt.stiffness_n_per_m" = [9e7, 1e8]')
                    .replace("duration_s = 0.3", "duration_s = 0.05")
                    + '[settings]\n"guide.presliding_um" = 0.0\n"sim.timestep_s" = 2.5e-5\n')
    proc = microlathe("study", spec, "--out", tmp_path / "o", "--workers", 1, "--no-progress",
                      check=False)
    assert proc.returncode == 3, proc.stderr
    assert len(proc.stderr.splitlines()) == 1 and "every sample failed (4 of 4)" in proc.stderr
    assert "diverged" in proc.stderr
    rows = _rows(tmp_path / "o" / "results.csv")
    assert len(rows) == 4 and {r["status"] for r in rows} == {"failed"}
    assert strict_loads((tmp_path / "o" / "summary.json").read_text())["samples_ok"] == 0


@pytest.mark.slow
def test_a_dask_cluster_without_workers_stops_the_study_and_resume_runs_the_rest(tmp_path):
    """No worker for worker_timeout_s: every sample recorded failed with the reason, the study
    raises StudyIncomplete (exit code 3 on the command line); once a worker is there,
    --resume runs exactly those samples."""
    distributed = pytest.importorskip("distributed")
    from microlathe_sim.study import StudyIncomplete

    spec = parse_spec(MINIMAL.replace("samples = 4 ", "samples = 1 ")
                      .replace("duration_s = 0.3", "duration_s = 0.05"), "nw.toml")
    out = tmp_path / "o"
    with distributed.LocalCluster(n_workers=0, threads_per_worker=1, host="127.0.0.1",
                                  dashboard_address=None, processes=True) as cluster:
        t0 = time.monotonic()
        with pytest.raises(StudyIncomplete, match=r"no Dask worker alive .* for 2 s.*3 samples"):
            run_study(spec, out, scheduler=cluster.scheduler_address, progress=False,
                      worker_timeout_s=2.0)
        assert time.monotonic() - t0 < 30  # it stopped, it did not hang
        rows = _rows(out / "results.csv")
        assert sorted(int(r["sample"]) for r in rows) == [0, 1, 2]
        assert all(r["status"] == "failed" and "no Dask worker alive" in r["error"] for r in rows)
        cluster.scale(1)
        cluster.wait_for_workers(1, timeout=60)
        summary = run_study(spec, out, scheduler=cluster.scheduler_address, progress=False,
                            resume=True)
    assert summary["ran_now"] == 3 and summary["samples_ok"] == 3


def test_samples_run_together_give_the_rows_of_samples_run_one_at_a_time(tmp_path):
    """A worker runs its samples as one mujoco.batch.Batch (run_study's ``batch``): the rows,
    sample for sample, are those of one run per sample (the batch is bit-identical), whatever
    the split; pre-sliding on in some samples and off in others (models of other sizes) is
    stepped in two batches."""
    spec = parse_spec(MINIMAL.replace('"morris"', '"grid"').replace("samples = 4 ", "samples = 2 ")
                      .replace('"rm.omega_n" = [200.0, 320.0]',
                               '"guide.presliding_um" = [0.0, 0.5]')
                      .replace("duration_s = 0.3", "duration_s = 0.05")
                      .replace('["max_abs_error_um"]', '["rms_error_um", "final_error_um"]'),
                      "batch.toml")
    together = run_study(spec, tmp_path / "b4", workers=1, progress=False, batch=4)
    alone = run_study(spec, tmp_path / "b1", workers=1, progress=False, batch=1)
    assert together["batch"] == 4 and alone["batch"] == 1
    a = {r["sample"]: r for r in _rows(tmp_path / "b4" / "results.csv")}
    b = {r["sample"]: r for r in _rows(tmp_path / "b1" / "results.csv")}
    assert sorted(a) == sorted(b) and len(a) == 4
    for s in a:
        assert a[s]["status"] == "ok", a[s]["error"]
        for m in ("rms_error_um", "final_error_um"):
            assert a[s][m] == b[s][m]  # the same digits in the file


@pytest.mark.parametrize("n, batch, workers", [(12, 4, 2), (13, 4, 2), (40, 4, 2), (3, 4, 2),
                                               (100, 4, 3), (7, 4, 1), (5, 1, 2), (1, 4, 8)])
def test_batches_share_the_samples_evenly_among_the_workers(n, batch, workers):
    """Every sample once, in order; no batch above ``batch``; sizes within one of each other;
    as many batches as a multiple of the workers (unless there are fewer samples), so that no
    worker runs a batch more than another (12 samples on 2 workers: 4 batches of 3)."""
    from microlathe_sim.experiments.parallel import even_chunks

    chunks = even_chunks(list(range(n)), batch, workers)
    assert [i for c in chunks for i in c] == list(range(n))
    sizes = [len(c) for c in chunks]
    assert max(sizes) <= batch and max(sizes) - min(sizes) <= 1
    assert len(chunks) % workers == 0 or len(chunks) == n
    # no fewer batches than the size cap needs, and no more than one round of the workers more
    assert -(-n // batch) <= len(chunks) < -(-n // batch) + workers
