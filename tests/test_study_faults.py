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
