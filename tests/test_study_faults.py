"""Studies under faults: the local workers end with their main process (even when it is
killed by SIGKILL, which it cannot pass on); an unreadable scheduler address is one line."""

import os
import signal
import time

import pytest
from helpers import CHECKOUT, microlathe
from test_study import _start_slow_study


def _children(pid: int) -> list[int]:
    """The pool's worker processes of ``pid`` (multiprocessing's spawned ones)."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                cmd = f.read()
        except OSError:
            continue
        if ppid == pid and b"spawn_main" in cmd:
            out.append(int(entry))
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.cli
def test_workers_end_with_their_main_process(tmp_path):
    """SIGKILL to the study's main process alone (not its group): its two workers notice
    within their watch's period and exit; 30 s is a bound far above that 0.5 s period, not a
    timing the test depends on."""
    _, _, _, proc = _start_slow_study(tmp_path, workers=2, rows=2)
    workers = []
    try:
        workers = _children(proc.pid)
        assert len(workers) == 2, workers
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=60)
        deadline = time.monotonic() + 30
        while any(map(_alive, workers)) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(map(_alive, workers)), [w for w in workers if _alive(w)]
    finally:  # (this test's own processes, by their ids)
        for w in [*workers, *_children(proc.pid)]:
            if _alive(w):
                os.kill(w, signal.SIGKILL)


@pytest.mark.parametrize("address, needle", [
    ("tcp://[::1", "cannot connect (invalid address"),
    ("[::1", "must look like tcp://HOST:PORT"),
])
def test_an_unreadable_scheduler_address_is_one_line(tmp_path, address, needle):
    spec = CHECKOUT / "studies" / sorted(os.listdir(CHECKOUT / "studies"))[0]
    r = microlathe("study", spec, "--scheduler", address, "--out", tmp_path / "o", check=False)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and needle in lines[0], r.stderr
    assert not (tmp_path / "o").exists()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
@pytest.mark.cli
def test_a_lost_scheduler_is_one_line_and_resume_runs_what_it_did_not_finish(tmp_path):
    """The scheduler killed after a few samples: exit code 3, one line, the finished samples
    saved as they were and no row for the others (no "failed" row that --resume would skip);
    a local --resume then runs exactly those. The waits are bounds (120 s), not timings."""
    import subprocess
    import sys

    from helpers import cli_env
    from test_study import SLOW, _rows

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = cli_env()
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                                  "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                                 **quiet)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                               "--nworkers", "1", "--nthreads", "1", "--no-dashboard"], **quiet)
    spec = tmp_path / "slow.toml"
    spec.write_text(SLOW)
    out = tmp_path / "out"
    results = out / "results.csv"
    try:
        study = subprocess.Popen([sys.executable, "-m", "microlathe_sim", "study", str(spec),
                                  "--out", str(out), "--scheduler", address, "--no-progress"],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                 env=env)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and study.poll() is None:
            if results.exists() and len(results.read_text().splitlines()) >= 3:
                break
            time.sleep(0.1)
        scheduler.kill()
        _, err = study.communicate(timeout=120)
    finally:
        for p in (scheduler, worker):
            if p.poll() is None:
                p.kill()
            p.wait(timeout=30)
    lines = err.strip().splitlines()
    assert study.returncode == 3, err
    assert len(lines) == 1 and "Dask scheduler lost" in lines[0] and "--resume" in lines[0], err
    saved = _rows(results)
    assert saved and all(r["status"] == "ok" for r in saved), saved
    done = microlathe("study", spec, "--out", out, "--resume", "--workers", "2", "--no-progress")
    assert f"{24 - len(saved)} run now, {len(saved)} from before" in done.stdout, done.stdout
    assert sorted(int(r["sample"]) for r in _rows(results)) == list(range(24))
