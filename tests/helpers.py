"""Helpers shared by the tests."""

import shutil
import subprocess
import sys


def microlathe(*args, check=True):
    exe = shutil.which("microlathe")
    cmd = [exe, *args] if exe else [sys.executable, "-m", "microlathe_sim.cli", *args]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    if check:
        assert out.returncode == 0, out.stderr
    return out
