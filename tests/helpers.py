"""Helpers shared by the tests."""

import contextlib
import io
import os
import signal
import subprocess
import sys
import time
import traceback
import warnings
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
    """``microlathe ARGS`` run in this process: ``microlathe_sim.cli.main`` with stdout and
    stderr captured, as a :class:`subprocess.CompletedProcess` (``returncode``, ``stdout``,
    ``stderr``). ``SystemExit`` becomes the return code; an unexpected exception return code 1
    with its traceback on stderr, as the interpreter would print it. Python warnings go to the
    captured stderr under a fresh interpreter's filters. The process state a run may change
    (``sys.path``, the working folder, the environment, SIGINT's handler and mask, open
    figures) is put back afterwards. ``timeout`` cannot stop a run in this process: a run
    longer than it fails afterwards with :class:`subprocess.TimeoutExpired`, as it would in a
    subprocess (pytest-timeout stops a run that hangs).

    Tests of the real process (the entry point, Ctrl-C, a fresh interpreter, the exit) use
    :func:`microlathe_subprocess`."""
    from microlathe_sim import cli

    argv = [str(a) for a in args]
    out, err = _Stream(), _Stream()
    saved = _ProcessState()
    start = time.monotonic()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
                warnings.catch_warnings():
            _fresh_warnings()
            try:
                code = cli.main(argv)
            except SystemExit as exc:
                code = _exit_code(exc, err)
            except Exception:  # what the interpreter prints for an uncaught exception
                err.write(traceback.format_exc())
                code = 1
    finally:
        saved.restore()
    elapsed = time.monotonic() - start
    result = subprocess.CompletedProcess(["microlathe", *argv], code, out.text(), err.text())
    if elapsed > timeout:
        raise subprocess.TimeoutExpired(result.args, timeout, result.stdout, result.stderr)
    if check:
        assert result.returncode == 0, result.stderr
    return result


def microlathe_subprocess(*args, check=True, timeout=300, env=None, cwd=None,
                          python_flags=()):
    """``microlathe ARGS`` in a new interpreter (``python [FLAGS] -m microlathe_sim``), for
    what only a real process shows: the entry point, signals, the exit, a fresh start."""
    cmd = [sys.executable, *python_flags, *cli_command(*args)[1:]]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                         env=cli_env() if env is None else env, cwd=cwd)
    if check:
        assert out.returncode == 0, out.stderr
    return out


class _Stream(io.TextIOWrapper):
    """A text stream with a ``buffer`` (as ``sys.stdout`` has) that keeps what is written."""

    def __init__(self) -> None:
        super().__init__(io.BytesIO(), encoding="utf-8", errors="backslashreplace",
                         write_through=True)

    def text(self) -> str:
        self.flush()
        return self.buffer.getvalue().decode("utf-8", errors="replace")


def _exit_code(exc: SystemExit, err) -> int:
    """The process's exit status for ``sys.exit(code)``, as the interpreter computes it."""
    if exc.code is None:
        return 0
    if isinstance(exc.code, int):
        return exc.code
    print(exc.code, file=err)
    return 1


def _fresh_warnings() -> None:
    """A new interpreter's warning filters, and warnings printed on (the captured) stderr."""
    warnings.resetwarnings()
    warnings.filterwarnings("default", category=DeprecationWarning, module="__main__")
    for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning,
                     ResourceWarning):
        warnings.filterwarnings("ignore", category=category)

    def show(message, category, filename, lineno, file=None, line=None):
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))

    warnings.showwarning = show


class _ProcessState:
    """What an in-process run could leave changed for the tests that follow it."""

    def __init__(self) -> None:
        self.path = list(sys.path)
        self.cwd = os.getcwd()
        self.environ = dict(os.environ)
        self.sigint = signal.getsignal(signal.SIGINT)
        self.mask = signal.pthread_sigmask(signal.SIG_BLOCK, ())

    def restore(self) -> None:
        sys.path[:] = self.path
        os.chdir(self.cwd)
        if dict(os.environ) != self.environ:
            os.environ.clear()
            os.environ.update(self.environ)
        signal.signal(signal.SIGINT, self.sigint)
        signal.pthread_sigmask(signal.SIG_SETMASK, self.mask)
        if "matplotlib.pyplot" in sys.modules:  # figures a failed run left open
            sys.modules["matplotlib.pyplot"].close("all")


def strict_loads(text: str):
    """``json.loads`` as a strict parser reads JSON: NaN and Infinity are refused."""
    import json

    def refuse(name):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


TINY_SPEC = """\
method = "morris"
samples = 2
seed = 3
trajectory = "step"
controller = "rm"
duration_s = 0.02
metrics = ["max_abs_error_um"]
[parameters]
"guide.friction" = [0.15, 0.35]
"rm.omega_n" = [200.0, 320.0]
"""
"""A two-trajectory Morris study of a 20 ms step: the smallest real spec (the study readers'
and resume tests' own)."""


def make_mujoco_warn() -> None:
    """Make MuJoCo itself raise one warning (a non-finite velocity stepped: "... unstable"),
    through whatever warning handler is installed: to check that a handler is in place."""
    import mujoco

    m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><joint type="slide"/>'
                                       '<geom size=".1"/></body></worldbody></mujoco>')
    d = mujoco.MjData(m)
    d.qvel[0] = float("nan")
    mujoco.mj_step(m, d)
