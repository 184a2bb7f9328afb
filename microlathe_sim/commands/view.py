"""The ``view`` command: a recording opened in the rerun viewer."""

from __future__ import annotations

import sys
from pathlib import Path

from microlathe_sim.commands.base import Command
from microlathe_sim.errors import MicrolatheError


class NoDisplay(MicrolatheError):
    """The viewer cannot open a window here (exit code 1: not a usage error)."""

    exit_code = 1
    label = ""


def _arguments(p) -> None:
    p.add_argument("path", metavar="PATH", help="the .rrd recording")
    p.add_argument("--web", action="store_true",
                   help="serve the web viewer on localhost instead of opening a window")


def run_view(args, outcome) -> dict:
    import os
    import shutil
    import subprocess

    path = Path(args.path)
    if not path.is_file():
        raise MicrolatheError(f"recording {path} does not exist")
    exe = shutil.which("rerun")
    cmd = [exe] if exe else [sys.executable, "-m", "rerun"]
    if args.web:
        cmd += ["--web-viewer", str(path)]
    else:
        has_display = sys.platform in ("darwin", "win32") or bool(
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
        if not has_display:
            raise NoDisplay(
                f"no display here (DISPLAY and WAYLAND_DISPLAY are unset); open the recording "
                f"on a machine with one: rerun {path}  (or here, in a browser: "
                f"microlathe view --web {path})")
        cmd += [str(path)]
    subprocess.run(cmd, check=False)
    return {}


VIEW = Command(
    "view", "open a recording in the rerun viewer",
    "Open a .rrd recording in the rerun viewer. Without a display, say so and print the "
    "command to open it elsewhere.", _arguments, run_view, prints="none",
    preload=("rerun",))
