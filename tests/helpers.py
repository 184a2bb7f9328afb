"""Helpers shared by the tests."""

import os
import subprocess
import sys
from pathlib import Path

CHECKOUT = Path(__file__).resolve().parents[1]


def cli_env() -> dict:
    """The environment of a CLI subprocess: the checkout's package first on the path, so the
    tests run this checkout's code whatever ``microlathe`` is installed or first on PATH."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(CHECKOUT), env.get("PYTHONPATH")) if p)
    return env


def cli_command(*args) -> list[str]:
    """``microlathe ARGS`` as this checkout runs it (the test's own interpreter)."""
    return [sys.executable, "-m", "microlathe_sim", *map(str, args)]


def microlathe(*args, check=True, timeout=300):
    out = subprocess.run(cli_command(*args), capture_output=True, text=True, timeout=timeout,
                         env=cli_env())
    if check:
        assert out.returncode == 0, out.stderr
    return out


def strict_loads(text: str):
    """``json.loads`` as a strict parser reads JSON: NaN and Infinity are refused."""
    import json

    def refuse(name):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)
